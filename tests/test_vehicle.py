"""The abort-capable ego: every cell of the command table, aborts, resumes, bounds, modified IDM."""

import numpy as np
import pytest
from conftest import make_empty_env

from highway_lc.vehicle.ego import ABORTING, CHANGING, FOLLOW_CURRENT, FOLLOW_TARGET, IDLE

W = 3.75


def _env(**kw):
    return make_empty_env(ego_initial_speed=25.0, **kw)


def _decide(env, action, times=1):
    for _ in range(times):
        env.step(action)


def _state(env):
    ego = env.vehicle
    return ego.mode, ego.origin_lane, ego.target_lane


# --- the command table: (mode before, lateral command) -> mode after, for each longitudinal command
@pytest.mark.parametrize("longitudinal", [0, 1])
def test_idle_cells(longitudinal):
    env = _env()
    y0 = env.vehicle.position[1]
    _decide(env, 0 * 2 + longitudinal)  # keep
    assert _state(env) == (IDLE, 1, 2) and env.vehicle.position[1] == y0
    _decide(env, 2 * 2 + longitudinal)  # abort when idle: no-op
    assert _state(env) == (IDLE, 1, 2) and env.vehicle.position[1] == y0
    _decide(env, 1 * 2 + longitudinal)  # change: starts
    assert _state(env) == (CHANGING, 1, 2) and env.vehicle.position[1] > y0
    assert env.vehicle.longitudinal_command == longitudinal


@pytest.mark.parametrize("longitudinal", [0, 1])
def test_changing_cells(longitudinal):
    for lateral, expected in [(0, CHANGING), (1, CHANGING), (2, ABORTING)]:
        env = _env()
        _decide(env, 2)
        plan = env.vehicle.plan
        _decide(env, 2 * lateral + longitudinal)
        assert env.vehicle.mode == expected
        assert (env.vehicle.plan is plan) == (lateral != 2)  # keep/change continue the same plan


@pytest.mark.parametrize("longitudinal", [0, 1])
def test_aborting_cells(longitudinal):
    for lateral, expected in [(0, ABORTING), (1, CHANGING), (2, ABORTING)]:
        env = _env()
        _decide(env, 2, 2)
        _decide(env, 4)
        plan = env.vehicle.plan
        _decide(env, 2 * lateral + longitudinal)
        assert env.vehicle.mode == expected
        assert (env.vehicle.plan is plan) == (lateral != 1)  # change resumes: a new plan


@pytest.mark.parametrize("action", range(6))
def test_in_target_lane_cells(action):
    env = _env(start_lane_offset=1)
    _decide(env, 2, 10)
    assert env.vehicle.in_exit_lane
    y = env.vehicle.position[1]
    _decide(env, action, 2)  # nothing moves the ego out of the exit lane
    assert env.vehicle.in_exit_lane and env.vehicle.position[1] == pytest.approx(y)
    assert _state(env) == (IDLE, 2, 2)


def test_change_completes_in_the_nominal_duration_and_becomes_current_lane():
    env = _env()
    _decide(env, 2, 8)  # 4 s
    ego = env.vehicle
    assert ego.mode == IDLE and ego.origin_lane == 2 and ego.completed_changes == 1
    assert ego.position[1] == pytest.approx(2 * W)


def test_two_lane_changes_in_sequence():
    env = _env(lanes_count=4, start_lane_offset=2)
    _decide(env, 2, 8)
    assert _state(env) == (IDLE, 2, 3)
    _decide(env, 2, 9)
    assert _state(env) == (IDLE, 3, 3) and env.vehicle.in_exit_lane


def _lateral_trace(env, actions):
    ys, accs, jerks = [], [], []
    ego = env.vehicle
    for action in actions:
        env.action_type.act(action)
        for _ in range(5):
            env.road.act()
            env.road.step(0.1)
            ys.append(ego.position[1])
            accs.append(ego.lateral_acceleration)
            jerks.append(ego.lateral_jerk)
    return np.array(ys), np.array(accs), np.array(jerks)


@pytest.mark.parametrize("fraction", [0.25, 0.5, 0.75])
def test_abort_returns_to_origin_centre_clear_of_target_follower(fraction):
    env = _env()
    g = env.geometry
    # A faster target-lane follower that would hit the ego if the change went on.
    follower = env.add_vehicle(g.target_lane, x=-14.0, speed=27.0)
    decisions = int(round(fraction * 8))  # 8 decisions make a 4 s change
    ys, accs, jerks = _lateral_trace(env, [2] * decisions + [4] * 14)
    ego = env.vehicle
    y_abort = ys[decisions * 5 - 1]
    assert ego.mode == IDLE and ego.completed_aborts == 1 and ego.origin_lane == 1
    assert ego.position[1] == pytest.approx(g.lane_center(1), abs=1e-9)
    # Bounded overshoot after the abort (the lateral speed must be braked first), never reaching the
    # target lane's centre, where the follower drives; then back.
    assert ys[decisions * 5 :].max() <= y_abort + 1.0
    assert ys.max() < g.lane_center(g.target_lane)
    assert not ego.crashed and not follower.crashed
    assert np.abs(accs).max() <= 3.0 + 1e-6 and np.abs(jerks).max() <= 8.0 + 1e-6


def test_change_resumed_after_abort_completes():
    env = _env()
    _lateral_trace(env, [2, 2, 2, 4, 4, 2])
    assert env.vehicle.mode == CHANGING
    _lateral_trace(env, [0] * 12)
    assert env.vehicle.in_exit_lane


def test_lateral_motion_is_human_like_and_continuous():
    env = _env()
    ys, accs, jerks = _lateral_trace(env, [2, 2, 2, 4, 4, 3, 3, 5, 2, 2, 2, 2, 2, 2, 2, 2])
    assert np.abs(accs).max() <= 3.0 + 1e-6 and np.abs(jerks).max() <= 8.0 + 1e-6
    # Acceleration is continuous across re-plans: no step larger than jerk bound x dt.
    assert np.abs(np.diff(accs)).max() <= 8.0 * 0.1 + 1e-6
    assert np.abs(np.diff(ys)).max() <= 0.25  # no lateral jump


def test_modified_idm_follows_the_chosen_leader():
    env = _env()
    g = env.geometry
    env.add_vehicle(1, x=60.0, speed=25.0)  # C0 far enough: free road
    env.add_vehicle(g.target_lane, x=15.0, speed=15.0)  # slow C1, close
    ego = env.vehicle
    ego.command(0, FOLLOW_CURRENT)
    ego.act()
    a_current = ego.action["acceleration"]
    ego.command(0, FOLLOW_TARGET)
    ego.act()
    a_target = ego.action["acceleration"]
    assert a_target < a_current  # slowing down to slot in behind the target-lane leader
    assert a_target >= -4.5 and a_current <= 2.5


def test_modified_idm_respects_the_vehicle_physically_ahead():
    env = _env()
    env.add_vehicle(1, x=12.0, speed=10.0)  # slow, right ahead in the ego's lane
    ego = env.vehicle
    ego.command(0, FOLLOW_TARGET)  # no target-lane leader: free road for the chosen leader
    ego.act()
    assert ego.action["acceleration"] == pytest.approx(-4.5)  # but it still brakes for the car ahead
