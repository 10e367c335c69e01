"""The ego's sideways motion per simulation step is bounded by its speed and heading (issue 29).

On every backend, in every mode and at every speed: ``|dy| <= max(v0, v1) dt tan(max_heading) + 1 mm``.
The time-scaled plan keeps the bound by construction; a crash's impact used to translate the ego by
half the footprints' overlap in one step (0.2 m sideways at 1.3 m/s on SUMO), which the bound forbids.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.fidelity import batch_decision
from highway_lc.experiments.comparisons.lateral_bound import ego_trace, step_excess, worst_excess, worst_in_trace
from highway_lc.vehicle.lateral import QuinticProfile, time_scaled_step
from tests.conftest import EMPTY_ROAD, make_empty_env

try:
    import libsumo  # noqa: F401

    HAVE_SUMO = True
except ImportError:
    HAVE_SUMO = False

needs_sumo = pytest.mark.skipif(not HAVE_SUMO, reason='needs the sumo extra: pip install "highway-lc[sumo]"')
DT, TAN_MAX = 0.1, math.tan(0.3)
TOLERANCE = 1e-3  # the 1 mm
#: Short episodes of the default traffic: the default suite's part stays within a minute.
SHORT = {"duration": 10.0}
STARTS = [{"ego_initial_speed": 0.0}, {}]


def test_step_excess():
    assert step_excess(0.0, 0.1, 1.0, 2.0, DT, TAN_MAX) == pytest.approx(0.1 - 0.2 * TAN_MAX)
    assert step_excess(0.0, -0.1, 0.0, 0.0, DT, TAN_MAX) == pytest.approx(0.1)  # sliding at standstill
    rows = [(0.0, 1.0, "idle", False), (0.01, 1.0, "changing", False), (0.3, 1.0, "changing", True)]
    worst = worst_in_trace(rows, DT, TAN_MAX, seed=7)
    assert (worst.step, worst.crashed, worst.seed) == (2, True, 7)
    assert worst.excess == pytest.approx(0.29 - DT * TAN_MAX)


def test_time_scaled_step_keeps_the_bound_while_speed_changes():
    """Random plans (changes, aborts, resumes from any lateral state), speeds from 0, accelerating or braking."""
    rng = np.random.default_rng(29)
    worst = -np.inf
    for _ in range(300):
        p = QuinticProfile.between(
            0.0, float(rng.uniform(1.0, 6.0)), 0.0, float(rng.uniform(-2, 2)), float(rng.uniform(-3, 3)), 3.75
        )
        clock, y, vy, ay, speed = 0.0, 0.0, 0.0, 0.0, float(rng.choice([0.0, rng.uniform(0.0, 10.0)]))
        acceleration = float(rng.uniform(-4.5, 2.5))
        for _ in range(80):
            clock, y_new, vy, ay, _, heading = time_scaled_step(
                *p.coefficients, p.t0, p.duration, clock, speed, DT, TAN_MAX, vy, ay
            )
            new_speed = max(speed + acceleration * DT, 0.0)
            worst = max(worst, step_excess(y, y_new, speed, new_speed, DT, TAN_MAX))
            y, speed = y_new, new_speed
    assert worst <= TOLERANCE


def _impact_scene(speed: float):
    """An empty road, the ego at ``speed`` with a pending impact of 0.3 m to the right (a side hit)."""
    env = make_empty_env()
    env.vehicle.speed = speed
    env.vehicle.impact = np.array([0.05, 0.3])
    return env


@pytest.mark.parametrize("speed", [0.0, 1.3, 10.0])
def test_an_impact_crashes_the_ego_without_sliding_it(speed):
    env = _impact_scene(speed)
    try:
        ego = env.vehicle
        x0, y0 = ego.position
        env.step(0)
        assert ego.crashed and ego.impact is None
        # Every step moves the ego along its heading (0) only: no sideways translation at all.
        assert ego.position[1] == pytest.approx(y0, abs=1e-12)
        assert ego.position[0] >= x0
    finally:
        env.close()


@pytest.mark.parametrize("speed", [0.0, 1.3])
def test_batched_impact_agrees_with_highway_env(speed):
    env = _impact_scene(speed)
    sim = BatchSimulator(1, EMPTY_ROAD)
    try:
        sim.load_scene(0, env)
        s = sim.state
        q = s.ego_slot[0]
        rows = []
        batch_decision(sim, 0, lambda _k: rows.append((s.x[0, q], s.y[0, q], s.speed[0, q], s.crashed[0, q])))
        trace = []
        advance = env._advance

        def recording(dt: float) -> None:
            advance(dt)
            ego = env.vehicle
            trace.append((ego.position[0], ego.position[1], ego.speed, ego.crashed))

        env._advance = recording
        env.step(0)
        np.testing.assert_allclose(np.array(rows, dtype=float), np.array(trace, dtype=float), rtol=0, atol=1e-9)
        assert all(crashed for *_, crashed in rows)
        assert max(abs(y - env.geometry.lane_center(env.vehicle.origin_lane)) for _, y, _, _ in rows) < 1e-12
    finally:
        env.close()


@needs_sumo
def test_sumo_impact_crashes_the_ego_without_sliding_it():
    import gymnasium as gym

    env = gym.make("highway_lc:exit-lane-change-sumo-v0", config=EMPTY_ROAD).unwrapped
    try:
        env.reset(seed=0)
        env.clear_traffic()
        ego = env.vehicle
        ego.speed, ego.impact = 1.3, np.array([0.0, -0.3])
        y0 = float(ego.position[1])
        env.step(0)
        assert ego.crashed and ego.position[1] == pytest.approx(y0, abs=1e-12)
    finally:
        env.close()


def _assert_bound(backend: str, seeds, config: dict) -> None:
    for start in STARTS:
        worst = worst_excess(backend, {**config, **start}, seeds)
        assert worst.excess <= TOLERANCE, worst


@pytest.mark.parametrize("backend", ["highway-env", "batched"])
def test_random_actions_keep_the_bound(backend):
    _assert_bound(backend, range(29000, 29002), SHORT)


@needs_sumo
def test_random_actions_keep_the_bound_on_sumo():
    _assert_bound("sumo", [29000], SHORT)


@pytest.mark.slow(reason="six whole episodes from standstill and six from the default start per backend (minutes)")
@pytest.mark.parametrize("backend", ["highway-env", "batched", pytest.param("sumo", marks=needs_sumo)])
def test_random_actions_keep_the_bound_full_episodes(backend):
    """The issue's check: 6 full episodes from standstill and 6 from the default start (seeds 93000+)."""
    _assert_bound(backend, range(93000, 93006), {})


@pytest.mark.parametrize("backend", ["highway-env", "batched"])
def test_trace_starts_at_reset_and_records_every_simulation_step(backend):
    rows = ego_trace(backend, {**EMPTY_ROAD, **SHORT, "ego_initial_speed": 0.0}, seed=3)
    assert len(rows) == 1 + 10 * 10  # reset, then 10 s at 10 Hz (no traffic: nothing ends it earlier)
    assert rows[0][1] == 0.0 and rows[-1][1] > 0.0
