"""How far the ego's sideways motion per simulation step exceeds what its speed and heading bound allow.

A car moves sideways only by moving forward: over a step of ``dt`` at speeds ``v0`` (start) and ``v1``
(end) with ``|heading| <= max_heading`` its lateral displacement is at most
``max(v0, v1) * dt * tan(max_heading)``. :func:`worst_excess` drives episodes with random actions on a
backend, records the ego after every simulation step, and returns the step where ``|dy|`` exceeds that
bound the most (negative: the bound holds everywhere with that margin).

``python -m highway_lc.experiments.comparisons.lateral_bound`` prints the worst excess per backend over a few
episodes from standstill (``ego_initial_speed: 0``) and from the default start.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from highway_lc.vehicle.ego import ABORTING, CHANGING, IDLE

#: The ego after a simulation step: lateral position [m], speed [m/s], mode, crashed.
EgoRow = tuple[float, float, str, bool]
#: Backend names as :func:`~highway_lc.experiments.env_factory.make_env` takes them.
BACKENDS = ("highway-env", "batched", "sumo")
ACTIONS_COUNT = 6


@dataclass(frozen=True)
class WorstStep:
    """The simulation step whose sideways motion exceeds the bound the most.

    :param excess: ``|dy| - max(v0, v1) dt tan(max_heading)`` [m] (<= 0: within the bound)
    :param dy: lateral displacement of the step [m]
    :param speeds: speeds at the step's start and end [m/s]
    :param mode: the ego's lateral mode after the step
    :param crashed: the ego had crashed by the step's end
    :param seed: the episode's seed
    :param step: simulation step number in the episode (1 is the first)
    """

    excess: float
    dy: float
    speeds: tuple[float, float]
    mode: str
    crashed: bool
    seed: int
    step: int


def step_excess(y0: float, y1: float, v0: float, v1: float, dt: float, tan_max_heading: float) -> float:
    """``|y1 - y0| - max(v0, v1) dt tan(max_heading)`` [m].

    :param y0: lateral position at the step's start [m] (``y1`` at its end)
    :param v0: speed at the step's start [m/s] (``v1`` at its end)
    :param dt: step [s]
    :param tan_max_heading: tan of the heading bound
    """
    return abs(y1 - y0) - max(v0, v1, 0.0) * dt * tan_max_heading


def worst_in_trace(rows: Sequence[EgoRow], dt: float, tan_max_heading: float, seed: int) -> WorstStep | None:
    """The worst step of one episode's trace (the state at reset first), or None for a trace of one row."""
    worst = None
    for k in range(1, len(rows)):
        (y0, v0, _, _), (y1, v1, mode, crashed) = rows[k - 1], rows[k]
        excess = step_excess(y0, y1, v0, v1, dt, tan_max_heading)
        if worst is None or excess > worst.excess:
            worst = WorstStep(excess, y1 - y0, (v0, v1), mode, crashed, seed, k)
    return worst


def _env_trace(backend: str, config: dict, seed: int, actions: Callable[[], int]) -> list[EgoRow]:
    """One episode of the highway-env or SUMO backend, the ego recorded after every simulation step."""
    from highway_lc.experiments.env_factory import make_env

    env = make_env(backend, config)
    try:
        core = env.unwrapped
        core.reset(seed=seed)
        rows: list[EgoRow] = []
        advance = core._advance

        def recording_advance(dt: float) -> None:
            advance(dt)
            rows.append(_ego_row(core.vehicle))

        rows.append(_ego_row(core.vehicle))
        core._advance = recording_advance  # the instance's one simulation step, recorded
        done = False
        while not done:
            _, _, terminated, truncated, _ = core.step(actions())
            done = terminated or truncated
        return rows
    finally:
        env.close()


def _ego_row(ego) -> EgoRow:
    return float(ego.position[1]), float(ego.speed), str(ego.mode), bool(ego.crashed)


def _batched_trace(config: dict, seed: int, actions: Callable[[], int]) -> list[EgoRow]:
    """One episode of the batched backend (env 0 of a batch of one), step by step."""
    from highway_lc.backends.batched import state as batch_state
    from highway_lc.backends.batched.batch import BatchSimulator
    from highway_lc.backends.batched.fidelity import batch_decision

    names = {batch_state.IDLE: IDLE, batch_state.CHANGING: CHANGING, batch_state.ABORTING: ABORTING}
    sim = BatchSimulator(1, config)
    sim.reset_envs([0], [seed])
    s = sim.state

    def row() -> EgoRow:
        q = s.ego_slot[0]
        return float(s.y[0, q]), float(s.speed[0, q]), names[int(s.mode[0])], bool(s.crashed[0, q])

    rows = [row()]
    while not (sim.terminated()[0] or sim.truncated()[0]):
        batch_decision(sim, actions(), lambda _k: rows.append(row()))
    return rows


def ego_trace(backend: str, config: dict, seed: int) -> list[EgoRow]:
    """The ego after reset and after every simulation step of an episode of uniformly random actions.

    :param backend: ``highway-env``, ``batched`` or ``sumo``
    :param config: env config overrides
    :param seed: the episode's seed (also seeds the actions)
    """
    rng = np.random.default_rng(seed)

    def actions() -> int:
        return int(rng.integers(ACTIONS_COUNT))

    if backend == "batched":
        return _batched_trace(config, seed, actions)
    return _env_trace(backend, config, seed, actions)


def worst_excess(backend: str, config: dict, seeds: Sequence[int]) -> WorstStep:
    """The worst step over episodes of random actions on ``backend`` (see :func:`ego_trace`).

    :param backend: ``highway-env``, ``batched`` or ``sumo``
    :param config: env config overrides (``simulation_frequency`` and ``max_heading`` are read for the bound)
    :param seeds: one episode per seed
    """
    from highway_lc.config import default_config

    full = {**default_config(), **config}
    dt = 1.0 / float(full["simulation_frequency"])
    tan_max = math.tan(float(full["max_heading"]))
    worst = None
    for seed in seeds:
        candidate = worst_in_trace(ego_trace(backend, config, int(seed)), dt, tan_max, int(seed))
        if candidate is not None and (worst is None or candidate.excess > worst.excess):
            worst = candidate
    if worst is None:
        raise ValueError("no simulation step to measure: give at least one seed")
    return worst


#: The two starts the issue measures: from standstill and the default (equilibrium) speed.
STARTS = {"standstill": {"ego_initial_speed": 0.0}, "default": {}}


def main(argv: list[str] | None = None) -> None:
    """Print the worst excess per backend and start (``--backends``, ``--episodes``, ``--seed``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=list(BACKENDS), choices=BACKENDS)
    parser.add_argument("--episodes", type=int, default=6, help="episodes per start")
    parser.add_argument("--seed", type=int, default=93000, help="first seed")
    args = parser.parse_args(argv)
    seeds = range(args.seed, args.seed + args.episodes)
    for backend in args.backends:
        for start, config in STARTS.items():
            w = worst_excess(backend, config, seeds)
            print(
                f"{backend:12s} {start:10s} worst excess {w.excess * 1000:8.2f} mm  (dy {w.dy:+.4f} m at "
                f"{w.speeds[0]:.2f} -> {w.speeds[1]:.2f} m/s, {w.mode}, crashed={w.crashed}, seed {w.seed} step "
                f"{w.step})"
            )


if __name__ == "__main__":
    main()
