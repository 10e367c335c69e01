"""Simulation speed of the stock highway-env Road vs FastRoad, measured side by side on the same seeds.

Prints a Markdown table of simulation steps/s and policy steps/s, and the speedups, for our exit
scenario at three traffic densities and for highway-v0 (through ``highway_lc.backends.fast_road.accelerate``)::

    python benchmarks/bench_simulation.py                 # about 3-5 minutes on 2 cores
    python benchmarks/bench_simulation.py --steps 10 --seeds 1 --json bench.json

For every seed the stock and fast runs alternate, so background load affects both alike. Resets are
not timed; an episode that ends early is reset with the next seed and the run continues.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-env's envs)
import numpy as np

import highway_lc  # noqa: F401  (registers our env)
from highway_lc.backends.fast_road import accelerate


@dataclass
class Result:
    """One scenario's measurement.

    :param scenario: name
    :param vehicles: mean number of vehicles on the road
    :param stock_sim_per_s: stock simulation steps per second
    :param fast_sim_per_s: FastRoad simulation steps per second
    :param stock_policy_per_s: stock policy steps (env.step calls) per second
    :param fast_policy_per_s: FastRoad policy steps per second
    :param speedup: fast / stock
    """

    scenario: str
    vehicles: float
    stock_sim_per_s: float
    fast_sim_per_s: float
    stock_policy_per_s: float
    fast_policy_per_s: float
    speedup: float


def _ours(density: float) -> Callable[[bool], gym.Env]:
    def make(fast: bool) -> gym.Env:
        return gym.make("highway_lc:exit-lane-change-v0", config={"fast_simulation": fast, "traffic_density": density})

    return make


def _highway(vehicles: int) -> Callable[[bool], gym.Env]:
    def make(fast: bool) -> gym.Env:
        env = gym.make("highway-v0", config={"vehicles_count": vehicles, "duration": 1000})
        return accelerate(env) if fast else env

    return make


def _run(make: Callable[[bool], gym.Env], fast: bool, seed: int, steps: int) -> tuple[float, int, float]:
    """Time ``steps`` policy steps; return (seconds, simulation steps, mean vehicle count)."""
    env = make(fast)
    env.reset(seed=seed)
    base = env.unwrapped
    frames = int(base.config["simulation_frequency"] // base.config["policy_frequency"])
    actions = np.random.default_rng(seed).integers(0, env.action_space.n, size=steps).tolist()
    elapsed, counts, next_seed = 0.0, [], seed + 10_000
    for action in actions:
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        elapsed += time.perf_counter() - t0
        counts.append(len(base.road.vehicles))
        if terminated or truncated:
            env.reset(seed=next_seed)
            next_seed += 1
    env.close()
    return elapsed, steps * frames, float(np.mean(counts))


@dataclass
class Totals:
    """Timed runs of one variant added up: seconds, simulation and policy steps, mean vehicle counts."""

    seconds: float = 0.0
    sim_steps: int = 0
    policy_steps: int = 0
    vehicles: list[float] = field(default_factory=list)

    def add(self, run: tuple[float, int, float], policy_steps: int) -> None:
        """Add one :func:`_run` result of ``policy_steps`` steps."""
        elapsed, sim_steps, mean_vehicles = run
        self.seconds += elapsed
        self.sim_steps += sim_steps
        self.policy_steps += policy_steps
        self.vehicles.append(mean_vehicles)

    @property
    def sim_per_s(self) -> float:
        return self.sim_steps / self.seconds

    @property
    def policy_per_s(self) -> float:
        return self.policy_steps / self.seconds

    @property
    def mean_vehicles(self) -> float:
        return float(np.mean(self.vehicles))


def markdown_table(header: str, rows: list[list[str]]) -> str:
    """A Markdown table: ``header`` cells separated by ``|``, the first column left-aligned, the others right."""
    cells = [cell.strip() for cell in header.split("|")]
    lines = ["| " + " | ".join(cells) + " |", "|" + "---|" + "---:|" * (len(cells) - 1)]
    return "\n".join([*lines, *("| " + " | ".join(row) + " |" for row in rows)])


def report(results: list, markdown: Callable[[list], str], json_file: str | None, **settings) -> None:
    """Print the table; with ``json_file``, write the settings and results there too."""
    print()
    print(markdown(results))
    if json_file:
        with open(json_file, "w") as f:
            json.dump({**settings, "results": [asdict(r) for r in results]}, f, indent=2)


def measure(name: str, make: Callable[[bool], gym.Env], steps: int, seeds: int) -> Result:
    """Stock and fast runs, alternating, on the same seeds."""
    totals = {False: Totals(), True: Totals()}
    for seed in range(seeds):
        for fast in (False, True):
            totals[fast].add(_run(make, fast, seed, steps), steps)
    stock, fast = totals[False], totals[True]
    return Result(
        scenario=name,
        vehicles=float(np.mean(stock.vehicles + fast.vehicles)),
        stock_sim_per_s=stock.sim_per_s,
        fast_sim_per_s=fast.sim_per_s,
        stock_policy_per_s=stock.policy_per_s,
        fast_policy_per_s=fast.policy_per_s,
        speedup=stock.seconds / fast.seconds,
    )


def markdown(results: list[Result]) -> str:
    rows = [
        [
            r.scenario,
            f"{r.vehicles:.0f}",
            f"{r.stock_sim_per_s:.1f}",
            f"{r.fast_sim_per_s:.1f}",
            f"{r.stock_policy_per_s:.2f}",
            f"{r.fast_policy_per_s:.2f}",
            f"{r.speedup:.1f}x",
        ]
        for r in results
    ]
    return markdown_table(
        "scenario | vehicles | stock sim steps/s | fast sim steps/s | stock policy steps/s | fast policy steps/s | "
        "speedup",
        rows,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=12, help="policy steps per run (default 12)")
    parser.add_argument("--seeds", type=int, default=2, help="seeds per scenario (default 2)")
    parser.add_argument("--highway-vehicles", type=int, default=50, help="vehicles_count of highway-v0 (default 50)")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    scenarios = [
        ("exit-lane-change, light (10 veh/km/lane)", _ours(10.0)),
        ("exit-lane-change, default (25 veh/km/lane)", _ours(25.0)),
        ("exit-lane-change, heavy (35 veh/km/lane)", _ours(35.0)),
        (f"highway-v0, vehicles_count {args.highway_vehicles}", _highway(args.highway_vehicles)),
    ]
    results = []
    for name, make in scenarios:
        results.append(measure(name, make, args.steps, args.seeds))
        print(f"measured: {name}", flush=True)
    report(results, markdown, args.json, steps=args.steps, seeds=args.seeds)


if __name__ == "__main__":
    main()
