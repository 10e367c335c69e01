"""Simulation speed of the two backends (highway-env with FastRoad, SUMO through libsumo), side by side.

Prints a Markdown table of simulation steps/s and policy steps/s (env.step calls, 5 simulation steps
each) for ``exit-lane-change-v0`` and ``exit-lane-change-sumo-v0`` at the same traffic densities, with
the same seeds and the same random actions::

    python benchmarks/bench_backends.py                          # about a minute on 2 cores
    python benchmarks/bench_backends.py --steps 20 --seeds 1 --densities 25 --json bench.json

For every seed the two backends alternate, so background load affects both alike. Resets are not
timed; an episode that ends early is reset with the next seed (timing: ``bench_simulation._run``).
Needs the sumo extra (``pip install "highway-lc[sumo]"``).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import gymnasium as gym
from bench_simulation import Totals, _run, markdown_table, report  # the FastRoad benchmark's timing loop and table

import highway_lc  # noqa: F401  (registers the envs)
from highway_lc.envs.registration import BACKEND_IDS

#: The two backends this benchmark compares (the batched one has its own: bench_batched.py).
COMPARED = ("highway-env", "sumo")


@dataclass
class Result:
    """One density's measurement.

    :param density: traffic density [veh/km/lane]
    :param highway_vehicles: mean number of vehicles on the highway-env road
    :param sumo_vehicles: mean number of vehicles on the SUMO env's mirror road
    :param highway_sim_per_s: highway-env simulation steps per second
    :param sumo_sim_per_s: SUMO backend simulation steps per second
    :param highway_policy_per_s: highway-env policy steps per second
    :param sumo_policy_per_s: SUMO backend policy steps per second
    """

    density: float
    highway_vehicles: float
    sumo_vehicles: float
    highway_sim_per_s: float
    sumo_sim_per_s: float
    highway_policy_per_s: float
    sumo_policy_per_s: float


def measure(density: float, steps: int, seeds: int) -> Result:
    """Both backends, alternating, on the same seeds and actions."""
    totals = {backend: Totals() for backend in COMPARED}
    for seed in range(seeds):
        for backend in COMPARED:
            env_id = BACKEND_IDS[backend]
            totals[backend].add(
                _run(
                    lambda _fast, env_id=env_id: gym.make(env_id, config={"traffic_density": density}),
                    True,
                    seed,
                    steps,
                ),
                steps,
            )
    highway, sumo = totals["highway-env"], totals["sumo"]
    return Result(
        density=density,
        highway_vehicles=highway.mean_vehicles,
        sumo_vehicles=sumo.mean_vehicles,
        highway_sim_per_s=highway.sim_per_s,
        sumo_sim_per_s=sumo.sim_per_s,
        highway_policy_per_s=highway.policy_per_s,
        sumo_policy_per_s=sumo.policy_per_s,
    )


def markdown(results: list[Result]) -> str:
    rows = [
        [
            f"{r.density:g}",
            f"{r.highway_vehicles:.0f} / {r.sumo_vehicles:.0f}",
            f"{r.highway_sim_per_s:.1f}",
            f"{r.sumo_sim_per_s:.1f}",
            f"{r.highway_policy_per_s:.2f}",
            f"{r.sumo_policy_per_s:.2f}",
            f"{r.sumo_sim_per_s / r.highway_sim_per_s:.1f}x",
        ]
        for r in results
    ]
    return markdown_table(
        "traffic density (veh/km/lane) | vehicles (highway-env / SUMO mirror) | highway-env sim steps/s | SUMO sim "
        "steps/s "
        "| highway-env policy steps/s | SUMO policy steps/s | SUMO / highway-env",
        rows,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40, help="policy steps per run (default 40)")
    parser.add_argument("--seeds", type=int, default=2, help="seeds per density (default 2)")
    parser.add_argument(
        "--densities", type=float, nargs="+", default=[10.0, 25.0], help="traffic densities (default 10 25)"
    )
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    results = []
    for density in args.densities:
        results.append(measure(density, args.steps, args.seeds))
        print(f"measured: {density:g} veh/km/lane", flush=True)
    report(results, markdown, args.json, steps=args.steps, seeds=args.seeds)


if __name__ == "__main__":
    main()
