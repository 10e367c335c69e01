"""Fidelity of the batched backend: the same seed on both backends, every vehicle compared step by step.

``python -m highway_lc.backends.batched.fidelity`` prints, per seed, the largest position difference of
any vehicle over the run and where it first exceeded the tolerance (the issue's check: inflows off,
the ego keeping its lane, 10 s, 20 seeds).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.envs.env import ExitLaneChangeEnv

#: The issue's fidelity setting: no inflow (the scene of the seed is all there is).
NO_INFLOW = {"upstream_flow": 0.0, "onramp_flow": 0.0}


@dataclass
class Fidelity:
    """One seed's comparison.

    :param seed: the seed
    :param max_position_error: largest |position difference| of any vehicle over the run [m]
    :param first_divergence: decision after which it first exceeded the tolerance, or None
    :param same_vehicles: whether both backends always had the same vehicles
    """

    seed: int
    max_position_error: float
    first_divergence: int | None
    same_vehicles: bool


def compare(
    seed: int,
    decisions: int = 20,
    action: int = 0,
    config: dict | None = None,
    tolerance: float = 1e-3,
    sim: BatchSimulator | None = None,
) -> Fidelity:
    """Run one seed on both backends with a constant action and compare every vehicle's position.

    :param seed: the episode's seed
    :param decisions: decisions to run (2 Hz: 20 are 10 s)
    :param action: the action at every decision
    :param config: config overrides (default :data:`NO_INFLOW`)
    :param tolerance: position tolerance [m]
    :param sim: a one-env batch with the same config, to reuse
    """
    config = NO_INFLOW if config is None else config
    sim = BatchSimulator(1, config) if sim is None else sim
    env = ExitLaneChangeEnv(config=dict(config))
    env.reset(seed=seed)
    sim.reset_envs([0], [seed])
    worst, first, same = 0.0, None, True
    for k in range(decisions):
        _, _, terminated, truncated, _ = env.step(action)
        sim.step(np.array([action], dtype=np.int64))
        s = sim.state
        slots = s.order[0, : s.count[0]]
        reference = np.array([v.position for v in env.road.vehicles])
        if len(reference) != len(slots):
            same = False
            first = k if first is None else first
            break
        error = float(np.max(np.hypot(reference[:, 0] - s.x[0, slots], reference[:, 1] - s.y[0, slots])))
        worst = max(worst, error)
        if error > tolerance and first is None:
            first = k
        if terminated or truncated:
            break
    return Fidelity(seed, worst, first, same)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--decisions", type=int, default=20, help="2 Hz: 20 decisions are 10 s")
    parser.add_argument("--tolerance", type=float, default=1e-3, help="[m]")
    args = parser.parse_args(argv)
    sim = BatchSimulator(1, NO_INFLOW)
    results = [
        compare(seed, args.decisions, tolerance=args.tolerance, sim=sim)
        for seed in range(args.first_seed, args.first_seed + args.seeds)
    ]
    print("| seed | max position error (m) | first decision over tolerance | same vehicles |")
    print("|---:|---:|---:|---|")
    for r in results:
        print(
            f"| {r.seed} | {r.max_position_error:.2e} | {'-' if r.first_divergence is None else r.first_divergence} | {r.same_vehicles} |"
        )
    agree = sum(r.first_divergence is None for r in results)
    print(f"\n{agree} of {len(results)} seeds agree within {args.tolerance:g} m over {args.decisions / 2:g} s")


if __name__ == "__main__":
    main()
