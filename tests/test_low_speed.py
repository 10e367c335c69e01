"""Feasible low-speed motion of the ego (issue 18): the heading bound and the time-scaled quintic."""

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import make_empty_env

from highway_lc import SafetyShield
from highway_lc.vehicle import CHANGING, IDLE
from highway_lc.vehicle.lateral import QuinticProfile, progress_rate, time_scaled_step

W = 3.75
BOUND = 0.3  # the default max_heading
DT = 0.1


def _trace(env, actions, steps_per_decision=5):
    """Decisions at 2 Hz, recording the ego after every 0.1 s simulation step."""
    ego, rows = env.vehicle, []
    for action in actions:
        env.action_type.act(action)
        for _ in range(steps_per_decision):
            env.road.act()
            env.road.step(DT)
            rows.append((ego.speed, ego.position[1], ego.heading, ego.lateral_speed, ego.mode))
    speed, y, heading, vy = (np.array([r[k] for r in rows]) for k in range(4))
    return speed, y, heading, vy, [r[4] for r in rows]


def test_rate_is_one_where_speed_allows_and_zero_at_standstill():
    assert progress_rate(1.76, 25.0, math.tan(BOUND)) == 1.0
    assert progress_rate(1.76, 0.0, math.tan(BOUND)) == 0.0
    assert progress_rate(0.0, 0.0, math.tan(BOUND)) == 1.0  # nothing to scale
    assert progress_rate(1.76, 2.0, math.tan(BOUND)) == pytest.approx(2.0 * math.tan(BOUND) / 1.76)


def test_time_scaled_step_is_the_quintic_at_speed():
    p = QuinticProfile.between(0.0, 4.0, 0.0, 0.0, 0.0, W)
    clock, vy, ay = 0.0, 0.0, 0.0
    for k in range(1, 41):
        clock, y, vy, ay, jy, heading = p.step(clock, 20.0, DT, math.tan(BOUND), vy, ay)
        assert (clock, y, vy, ay, jy) == pytest.approx((k * DT, *p.state(k * DT)), abs=1e-12)
        assert heading == pytest.approx(math.atan2(vy, 20.0))


def test_time_scaled_step_bounds_the_heading_at_any_speed():
    rng = np.random.default_rng(0)
    tan_max = math.tan(BOUND)
    for _ in range(200):
        p = QuinticProfile.between(
            0.0, float(rng.uniform(1.0, 6.0)), 0.0, float(rng.uniform(-2, 2)), float(rng.uniform(-3, 3)), W
        )
        clock, vy, ay, speed = 0.0, 0.0, 0.0, float(rng.uniform(0.0, 8.0))
        for _ in range(80):
            clock, y, vy, ay, jy, heading = time_scaled_step(
                *p.coefficients, p.t0, p.duration, clock, speed, DT, tan_max, vy, ay
            )
            assert abs(vy) <= speed * tan_max + 1e-12 and abs(heading) <= BOUND + 1e-12
            speed = max(0.0, speed + float(rng.uniform(-4.5, 2.5)) * DT)


def test_heading_bounded_over_random_decisions_of_the_vehicle_model():
    # The ego's own step under random commands and random accelerations (stops and starts included):
    # the heading bound holds for every simulation step, whatever the speed profile. (10^4 decisions in
    # whole episodes, traffic included, on both backends: the slow tests below.)
    env = make_empty_env(ego_initial_speed=0.0)
    ego, rng = env.vehicle, np.random.default_rng(1)
    worst, stopped_steps, decisions = 0.0, 0, 0
    while decisions < 2_000:
        if ego.position[0] > 400.0 or decisions % 400 == 0:  # restart: slow or stopped, anywhere in a lane
            ego.position = np.array([0.0, ego.position[1]])
            ego.speed = float(rng.choice([0.0, rng.uniform(0.0, 8.0)]))
        ego.command(int(rng.integers(3)), int(rng.integers(2)))
        decisions += 1
        acceleration = float(rng.uniform(-4.5, 2.5))
        for _ in range(5):
            ego.action = {"steering": 0.0, "acceleration": acceleration}  # instead of act()'s IDM
            ego.step(DT)
            worst = max(worst, abs(ego.heading))
            stopped_steps += ego.speed == 0.0
    assert worst <= BOUND + 1e-12
    assert worst > BOUND - 0.01  # the bound is reached: the test exercises it
    assert stopped_steps > 200


def test_episode_from_standstill_keeps_the_heading_bound():
    env = make_empty_env(ego_initial_speed=0.0)
    speed, y, heading, vy, _ = _trace(env, [2] * 12)
    assert speed[0] < 0.5 and np.abs(heading).max() <= BOUND + 1e-12
    assert env.vehicle.in_exit_lane  # the change completes once the ego has speed


def test_change_from_standstill_waits_for_forward_motion():
    env = make_empty_env(ego_initial_speed=0.0)
    ego = env.vehicle
    leader = env.add_vehicle(1, x=9.0, speed=0.0)  # stopped at jam distance: the ego stays stopped
    y0 = ego.position[1]
    speed, y, heading, vy, modes = _trace(env, [2] * 4)
    assert ego.mode == CHANGING and np.all(speed == 0.0)
    assert np.all(y == y0) and np.all(heading == 0.0) and np.all(vy == 0.0)  # not a millimetre sideways
    env.road.vehicles.remove(leader)  # the car moves: the change proceeds, slower than 4 s
    speed, y, heading, vy, modes = _trace(env, [0] * 20)
    assert np.abs(heading).max() <= BOUND + 1e-12
    assert np.all(np.abs(vy) <= speed * math.tan(BOUND) + 1e-9)  # lateral speed limited by speed
    done = modes.index(IDLE)
    assert done * DT > 4.0 and ego.origin_lane == 2 and ego.position[1] == pytest.approx(2 * W)


def test_change_while_braking_to_a_stop():
    env = make_empty_env(ego_initial_speed=6.0)
    g = env.geometry
    env.add_vehicle(1, x=18.0, speed=0.0)  # a stopped car ahead in the ego's lane
    speed, y, heading, vy, modes = _trace(env, [2] * 10)
    ego = env.vehicle
    assert not ego.crashed and speed[-1] == 0.0 and np.all(speed >= 0.0)
    assert np.abs(heading).max() <= BOUND + 1e-12
    # The change progressed while the ego moved and froze when it stopped.
    stopped = np.flatnonzero(speed == 0.0)
    assert y[stopped[0]] > g.lane_center(1) + 0.05
    assert np.all(y[stopped] == y[stopped[0]])
    assert np.all(heading[stopped[1:]] == 0.0)  # (the first stopped step still moved at the speed before it)


def test_abort_at_one_metre_per_second():
    env = make_empty_env(ego_initial_speed=1.0)
    ego = env.vehicle
    ego.target_speed = 1.0  # IDM holds 1 m/s
    g = env.geometry
    speed, y, heading, vy, _ = _trace(env, [2] * 4)  # 2 s of change at 1 m/s
    y_abort = y[-1]
    assert g.lane_center(1) < y_abort < g.lane_center(1) + 0.6  # much less progress than the 4 s plan's
    speed, y, heading, vy, modes = _trace(env, [4] * 80)
    assert ego.completed_aborts == 1 and ego.mode == IDLE
    assert ego.position[1] == pytest.approx(g.lane_center(1), abs=1e-9)
    assert (
        np.abs(heading).max() <= BOUND + 1e-12 and y.max() <= y_abort + 0.5
    )  # the real, small lateral speed is braked
    assert np.all(np.abs(vy) <= 1.0 * math.tan(BOUND) + 1e-9)


@pytest.mark.parametrize("max_heading", [0.1, 0.5])
def test_the_bound_is_the_config_key(max_heading):
    env = make_empty_env(ego_initial_speed=2.0, max_heading=max_heading)
    env.vehicle.target_speed = 2.0
    _, _, heading, _, _ = _trace(env, [2] * 8)
    assert np.abs(heading).max() == pytest.approx(max_heading, abs=1e-9)


def _seed_4249_scene():
    """Issue 18's SUMO seed 4249, rebuilt: the ego stopped in a jam behind C0, a target-lane car beside it."""
    env = make_empty_env(ego_initial_speed=0.0)
    g = env.geometry
    env.add_vehicle(1, x=9.0, speed=0.0)  # C0, stopped at jam distance
    env.add_vehicle(g.target_lane, x=0.5, speed=0.5)  # crawling alongside in the target lane
    env.vehicle.observe_surroundings()
    return env


@pytest.mark.parametrize("shielded", [False, True])
def test_seed_4249_scene_change_at_standstill_does_not_collide(shielded):
    env = _seed_4249_scene()
    runner = SafetyShield(env) if shielded else env
    ego, y0 = env.vehicle, env.vehicle.position[1]
    for _ in range(6):
        _, _, terminated, _, info = runner.step(2)
        assert not info["crashed"] and not terminated
        assert abs(ego.heading) <= BOUND + 1e-12
    assert ego.speed == 0.0 and ego.position[1] == y0  # no sideways motion without forward motion


def _random_decisions_worst_heading(env_id: str, decisions: int, seed: int) -> tuple[float, int, int]:
    """Random actions in whole episodes, every other one starting at standstill; the largest |heading| at
    any simulation step, the steps the ego spent below 0.5 m/s, and the episodes."""
    rng = np.random.default_rng(seed)
    worst, slow, episodes, done = 0.0, 0, 0, 0
    while done < decisions:
        config = {"ego_initial_speed": 0.0} if episodes % 2 == 0 else {}
        env = gym.make(env_id, config=config).unwrapped
        env.reset(seed=int(rng.integers(2**31)))
        headings, advance = [], env._advance

        def record(dt, advance=advance, env=env, headings=headings):
            advance(dt)
            headings.append((env.vehicle.heading, env.vehicle.speed))

        env._advance = record
        terminated = truncated = False
        while not (terminated or truncated) and done < decisions:
            _, _, terminated, truncated, _ = env.step(int(rng.integers(6)))
            done += 1
        env.close()
        episodes += 1
        h = np.array(headings)
        worst = max(worst, float(np.abs(h[:, 0]).max()))
        slow += int(np.sum(h[:, 1] < 0.5))
    return worst, slow, episodes


@pytest.mark.slow(reason="10,000 random decisions on the highway-env backend (minutes)")
def test_heading_bounded_over_10k_random_decisions_highway_env():
    worst, slow, episodes = _random_decisions_worst_heading("highway_lc:exit-lane-change-v0", 10_000, seed=18)
    assert worst <= BOUND + 1e-12 and slow > 0 and episodes >= 10


@pytest.mark.slow(reason="10,000 random decisions on SUMO (minutes)")
def test_heading_bounded_over_10k_random_decisions_sumo():
    pytest.importorskip("libsumo", reason='needs the sumo extra: pip install "highway-lc[sumo]"')
    worst, slow, episodes = _random_decisions_worst_heading("highway_lc:exit-lane-change-sumo-v0", 10_000, seed=18)
    assert worst <= BOUND + 1e-12 and slow > 0 and episodes >= 10
