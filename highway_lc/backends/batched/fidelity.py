"""Fidelity of the batched backend: the same seed on both backends, every vehicle compared step by step.

``python -m highway_lc.backends.batched.fidelity`` prints, per seed, the largest position difference of
any vehicle over the run and where it first exceeded the tolerance (the issue's check: inflows off,
the ego keeping its lane, 10 s, 20 seeds).

``python -m highway_lc.backends.batched.fidelity --episodes --densities 25 35`` runs whole episodes with
the default inflows and seeded random actions, compares every vehicle after every *simulation step*
(not only every decision) and prints, per seed, the decisions until a vehicle first parted by more than
the tolerance and the discrete event at the first step where the backends differed at all (beyond
``ONSET`` m, or in a vehicle count, a lane, a target lane or a crash flag).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from highway_lc.backends.batched import simulation
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.envs.env import ExitLaneChangeEnv

#: The issue's fidelity setting: no inflow (the scene of the seed is all there is).
NO_INFLOW = {"upstream_flow": 0.0, "onramp_flow": 0.0}
#: A difference beyond this [m] is no longer rounding: where an episode's divergence starts.
ONSET = 1e-9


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


@dataclass
class EpisodeFidelity:
    """One whole episode's comparison, step by step.

    :param seed: the episode's seed (also of its random actions)
    :param density: traffic density [veh/km/lane]
    :param decisions: decisions run (the episode's end, or where the backends parted)
    :param parted: decision during which a vehicle first parted by more than the tolerance, or None
    :param onset: (decision, step) of the first difference beyond :data:`ONSET` or in a discrete state, or None
    :param event: what differed first: ``count`` (inflow / culling), ``target lane`` (a lane-change
        decision), ``lane`` (lane assignment), ``crash``, or ``continuous`` (a position, speed or heading
        beyond :data:`ONSET` with every discrete state equal); None if nothing differed
    :param vehicle: index in ``road.vehicles`` of the vehicle that differed first (-1: the count)
    :param max_position_error: largest position difference of any vehicle before parting [m]
    """

    seed: int
    density: float
    decisions: int
    parted: int | None
    onset: tuple[int, int] | None
    event: str | None
    vehicle: int
    max_position_error: float


def _first_difference(reference: list, batch: list) -> tuple[str | None, int, float]:
    """(event, vehicle index, largest position difference) between two step records (see :func:`_record`)."""
    if len(reference) != len(batch):
        return "count", -1, np.inf
    worst, event, vehicle = 0.0, None, -1
    for n, (a, b) in enumerate(zip(reference, batch, strict=True)):
        position = max(abs(a[0] - b[0]), abs(a[1] - b[1]))
        worst = max(worst, position)
        if event is not None:
            continue
        if a[6] != b[6]:
            event, vehicle = "crash", n
        elif a[5] != b[5]:
            event, vehicle = "target lane", n
        elif a[4] != b[4]:
            event, vehicle = "lane", n
        elif max(position, abs(a[2] - b[2]), abs(a[3] - b[3])) > ONSET:
            event, vehicle = "continuous", n
    return event, vehicle, worst


def _record(env) -> list:
    """Every vehicle of a highway-env backend env: x, y, heading, speed, lane, target lane, crashed."""
    return [
        (v.position[0], v.position[1], v.heading, v.speed, v.lane_index, v.target_lane_index, v.crashed)
        for v in env.road.vehicles
    ]


class _RecordingEnv(ExitLaneChangeEnv):
    """The highway-env backend, every vehicle recorded (:func:`_record`) after each simulation step."""

    def __init__(self, config: dict) -> None:
        self.records: list = []
        super().__init__(config=config)

    def _advance(self, dt: float) -> None:
        super()._advance(dt)
        self.records.append(_record(self))


def _batch_record(sim: BatchSimulator) -> list:
    """:func:`_record` of env 0 of a batch."""
    s, lanes = sim.state, sim.table.indexes
    return [
        (
            s.x[0, i],
            s.y[0, i],
            s.heading[0, i],
            s.speed[0, i],
            lanes[s.lane[0, i]],
            lanes[s.target_lane[0, i]],
            s.crashed[0, i],
        )
        for i in s.order[0, : s.count[0]]
    ]


def batch_decision(sim: BatchSimulator, action: int, on_step) -> None:
    """One decision of env 0, step by step (``simulation.decide_env``'s parts), ``on_step(k)`` after each."""
    s = sim.state
    simulation.begin_decision(sim.episode, 0)
    for k in range(sim.frames):
        simulation.frame(
            sim.cfg,
            sim.road,
            sim.ids,
            s.vehicles(),
            s.ego(),
            s.traffic(),
            sim.rates,
            sim.rngs[0],
            s.drivers(),
            sim.driver_rngs[0],
            sim.scratch,
            sim.episode,
            0,
            action if k == 0 else -1,
        )
        on_step(k)
    simulation.end_decision(
        sim.cfg,
        sim.weights,
        sim.ids,
        s.vehicles(),
        s.ego(),
        sim.episode,
        sim.scales,
        0,
        action,
        sim.obs_si,
        sim.obs,
        sim.rewards,
    )


def shielded_actions(seed: int, density: float) -> list[int]:
    """The actions the batched shield executes in a whole episode of uniform random proposals from
    ``default_rng(seed)`` (the ego then survives most episodes: long, dense scenes to replay).

    :param seed: the episode's seed
    :param density: ``traffic_density`` [veh/km/lane]
    """
    sim = BatchSimulator(1, {"traffic_density": float(density)}, shield=True)
    sim.reset_envs([0], [seed])
    proposals, executed = np.random.default_rng(seed), []
    while True:
        sim.step(np.array([proposals.integers(0, 6)], dtype=np.int64))
        executed.append(int(sim.last_actions[0]))
        if sim.terminated()[0] or sim.truncated()[0]:
            return executed


def compare_episode(
    seed: int,
    density: float,
    tolerance: float = 1e-6,
    sim: BatchSimulator | None = None,
    actions: list[int] | None = None,
) -> EpisodeFidelity:
    """A whole episode (default inflows) on both backends, every vehicle compared after every simulation step.

    :param seed: the episode's seed
    :param density: ``traffic_density`` [veh/km/lane]
    :param tolerance: position difference at which the episodes have parted [m]
    :param sim: a one-env batch with ``{"traffic_density": density}``, to reuse
    :param actions: the ego's actions, replayed without a shield on both (default: uniform random from
        ``default_rng(seed)``); the episode ends when they run out or the episode does
    """
    config = {"traffic_density": float(density)}
    sim = BatchSimulator(1, config) if sim is None else sim
    env = _RecordingEnv(config=dict(config))
    env.reset(seed=seed)
    sim.reset_envs([0], [seed])
    steps = env.records
    result = EpisodeFidelity(seed, float(density), 0, None, None, None, -1, 0.0)

    def check(k: int) -> None:  # after step k of decision result.decisions, on both
        event, vehicle, worst = _first_difference(steps[k], _batch_record(sim))
        if event is not None and result.onset is None:
            result.onset, result.event, result.vehicle = (result.decisions, k), event, vehicle
        if worst > tolerance and result.parted is None:
            result.parted = result.decisions
        elif result.parted is None:
            result.max_position_error = max(result.max_position_error, worst)

    rng = np.random.default_rng(seed)
    ego_actions = iter(actions) if actions is not None else iter(lambda: int(rng.integers(0, 6)), None)
    for action in ego_actions:
        steps.clear()
        _, _, terminated, truncated, _ = env.step(action)
        batch_decision(sim, action, check)
        result.decisions += 1
        if terminated or truncated or result.parted is not None:
            break
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--decisions", type=int, default=20, help="2 Hz: 20 decisions are 10 s")
    parser.add_argument("--tolerance", type=float, default=None, help="[m] (default 1e-3; 1e-6 with --episodes)")
    parser.add_argument(
        "--episodes", action="store_true", help="whole episodes with inflows and random actions, step by step"
    )
    parser.add_argument("--densities", type=float, nargs="+", default=[25.0, 35.0], help="with --episodes")
    parser.add_argument(
        "--actions",
        choices=("shielded", "random"),
        default="shielded",
        help="with --episodes: uniform random actions, or those the batched shield executes for them (default)",
    )
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error(f"--seeds must be >= 1, got {args.seeds}")
    if args.episodes:
        seeds = range(args.first_seed, args.first_seed + args.seeds)
        episodes_table(args.densities, seeds, args.tolerance or 1e-6, args.actions == "shielded")
        return
    args.tolerance = 1e-3 if args.tolerance is None else args.tolerance
    sim = BatchSimulator(1, NO_INFLOW)
    results = [
        compare(seed, args.decisions, tolerance=args.tolerance, sim=sim)
        for seed in range(args.first_seed, args.first_seed + args.seeds)
    ]
    print("| seed | max position error (m) | first decision over tolerance | same vehicles |")
    print("|---:|---:|---:|---|")
    for r in results:
        print(
            f"| {r.seed} | {r.max_position_error:.2e} | {'-' if r.first_divergence is None else r.first_divergence} | "
            f"{r.same_vehicles} |"
        )
    agree = sum(r.first_divergence is None for r in results)
    print(f"\n{agree} of {len(results)} seeds agree within {args.tolerance:g} m over {args.decisions / 2:g} s")


def episodes_table(densities, seeds, tolerance: float, shielded: bool = True) -> list[EpisodeFidelity]:
    """Print :func:`compare_episode` for every density and seed (one line per episode, as it finishes).

    :param densities: traffic densities [veh/km/lane]
    :param seeds: episode seeds
    :param tolerance: position tolerance [m]
    :param shielded: replay :func:`shielded_actions` (else uniform random actions)
    """
    print(
        "| density | seed | decisions | parted at decision | first difference (decision, step) | event | vehicle | "
        "max position error before (m) |"
    )
    print("|---:|---:|---:|---:|---|---|---:|---:|")
    results = []
    for density in densities:
        sim = BatchSimulator(1, {"traffic_density": float(density)})
        for seed in seeds:
            actions = shielded_actions(seed, density) if shielded else None
            r = compare_episode(seed, density, tolerance, sim, actions)
            results.append(r)
            print(
                f"| {r.density:g} | {r.seed} | {r.decisions} | {'-' if r.parted is None else r.parted} | "
                f"{'-' if r.onset is None else r.onset} | {r.event or '-'} | {r.vehicle if r.event else '-'} | "
                f"{r.max_position_error:.1e} |",
                flush=True,
            )
    for density in densities:
        mine = [r for r in results if r.density == float(density)]
        together = sum(r.parted is None for r in mine)
        print(
            f"\n{density:g} veh/km/lane: {together} of {len(mine)} whole episodes never parted by more than "
            f"{tolerance:g} m ({sum(r.decisions for r in mine)} decisions)"
        )
    return results


if __name__ == "__main__":
    main()
