"""Collision responsibility: the rule on records, and on collisions built in a highway-env road."""

import math

import gymnasium as gym
import pytest
from conftest import make_empty_env
from highway_env.vehicle.objects import Obstacle

from highway_lc.envs.responsibility import CUT_IN_WINDOW, Party, responsibility

KEEP, CHANGE = 0, 2  # keep lane / change lane, following the current-lane leader


def _drive(env, action: int, seconds: float = 12.0) -> dict:
    info: dict = {}
    for _ in range(int(seconds * env.config["policy_frequency"])):
        _, _, terminated, truncated, info = env.step(action)
        assert isinstance(info["ego_at_fault"], bool)
        if not info["crashed"]:
            assert info["ego_at_fault"] is False  # only on the collision's step
        if terminated or truncated:
            break
    return info


def _ego_lane(env) -> int:
    return env.vehicle.origin_lane


def test_rear_end_with_the_ego_behind_blames_the_ego():
    env = make_empty_env(ego_initial_speed=25.0)
    env.add_vehicle(_ego_lane(env), x=14.0, speed=0.0)  # a stopped car the ego cannot stop for
    info = _drive(env, KEEP)
    assert info["crashed"] and info["ego_at_fault"] is True


def test_rear_end_with_the_other_behind_does_not_blame_the_ego():
    env = make_empty_env(ego_initial_speed=5.0)
    env.vehicle.target_speed = 5.0
    env.add_vehicle(_ego_lane(env), x=-14.0, speed=30.0)  # too fast to brake in time
    info = _drive(env, KEEP)
    assert info["crashed"] and info["ego_at_fault"] is False


def test_the_ego_cutting_in_is_at_fault():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(env.vehicle.target_lane, x=2.0, speed=20.0)  # right beside the ego
    info = _drive(env, CHANGE)
    assert info["crashed"] and info["ego_at_fault"] is True


def test_the_ego_cutting_in_front_of_a_fast_follower_is_at_fault():
    env = make_empty_env(ego_initial_speed=15.0)
    env.vehicle.target_speed = 15.0
    env.add_vehicle(env.vehicle.target_lane, x=-25.0, speed=25.0, target_speed=25.0)  # hits its rear
    info = _drive(env, CHANGE)
    assert info["crashed"] and info["ego_at_fault"] is True


def test_another_vehicle_cutting_in_is_at_fault():
    env = make_empty_env(ego_initial_speed=20.0)
    lane = _ego_lane(env)
    other = env.add_vehicle(lane - 1, x=1.0, speed=20.0)  # beside the ego, on its left
    other.enable_lane_change = False  # a forced cut-in: MOBIL would not take it, nor abandon it
    other.target_lane_index = env.geometry.main_lane_index(other.position[0], lane)
    info = _drive(env, KEEP)
    assert info["crashed"] and info["ego_at_fault"] is False


def test_an_obstacle_blames_the_ego():
    env = make_empty_env(ego_initial_speed=25.0)
    ego = env.vehicle
    env.road.objects.append(Obstacle(env.road, [ego.position[0] + 20.0, ego.position[1]]))  # as the ramp's end
    info = _drive(env, KEEP)
    assert info["crashed"] and info["ego_at_fault"] is True


def test_info_key_is_a_bool_at_reset_and_every_step():
    env = gym.make("highway_lc:exit-lane-change-v0")
    _, info = env.reset(seed=3)
    assert info["ego_at_fault"] is False
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(CHANGE)
        assert type(info["ego_at_fault"]) is bool
        if terminated or truncated:
            break
    env.close()


# --- the rule on records
def _party(x=0.0, y=0.0, speed=20.0, vy=0.0, lane=1, to=None, age=math.inf, static=False):
    return Party(x, y, speed, vy, lane, lane if to is None else to, age, static=static)


@pytest.mark.parametrize(
    ("ego", "other", "verdict"),
    [
        # rear-end, ego behind / other behind, both keeping their lanes
        (_party(), _party(x=4.6), (True, False, "rear-end")),
        (_party(), _party(x=-4.6), (False, True, "rear-end")),
        # the ego changed into the other's lane 1 s ago and is hit from behind: the ego
        (_party(y=3.6, lane=2, to=2, age=1.0), _party(x=-4.6, y=3.75, lane=2), (True, False, "rear-end")),
        # ... but long enough ago, the follower had time to react: the follower
        (
            _party(y=3.75, lane=2, to=2, age=CUT_IN_WINDOW + 1),
            _party(x=-4.6, y=3.75, lane=2),
            (False, True, "rear-end"),
        ),
        # an aborted change back into the origin lane, 0.5 s after the abort: the ego
        (_party(y=0.5, vy=-0.8, lane=0, to=0, age=0.5), _party(x=-4.6, lane=0), (True, False, "rear-end")),
        # a side swipe, the other moving laterally into the ego; both moving toward each other
        (_party(), _party(x=1.0, y=2.0, vy=-1.0, lane=2, to=1), (False, True, "side")),
        (_party(vy=1.0, to=2), _party(x=1.0, y=2.0, vy=-1.0, lane=2, to=1), (True, True, "side")),
        # a stopped ego hit from behind; a stopped vehicle the ego runs into
        (_party(speed=0.0), _party(x=-4.6), (False, True, "rear-end")),
        (_party(), _party(x=4.6, speed=0.0), (True, False, "rear-end")),
        # a stopped vehicle half in the ego's lane, its change started long ago: the ego ran into it
        (_party(), _party(x=4.6, y=1.5, speed=0.0, lane=2, to=1, age=8.0), (True, False, "rear-end")),
        # an obstacle
        (_party(), _party(x=4.0, speed=0.0, static=True), (True, False, "static")),
    ],
)
def test_rule_on_records(ego, other, verdict):
    v = responsibility(ego, other)
    assert (v.ego, v.other, v.case) == verdict


# --- the episode results
def test_summary_reports_the_ego_at_fault_rate_and_unknown_for_old_results():
    from highway_lc.envs.reward import REWARD_COMPONENTS
    from highway_lc.experiments.analysis.reports import format_summary
    from highway_lc.experiments.evaluation.statistics import EpisodeResult, summarize

    def result(seed, crashed, fault):
        rewards = dict.fromkeys(REWARD_COMPONENTS, 0.0)
        return EpisodeResult(seed, 0.0, not crashed, crashed, 10.0, 10, 0, rewards=rewards, ego_at_fault=fault)

    m = summarize([result(0, True, True), result(1, True, False), result(2, False, False), result(3, False, False)])
    assert m["collision_rate"] == 0.5 and m["ego_at_fault_rate"] == 0.25
    assert m["ego_at_fault_rate_ci95"][0] < 0.25 < m["ego_at_fault_rate_ci95"][1]
    # A row saved before the field loads with it unknown: the rate is None, neither 0 nor the collision rate.
    old = {"seed": 4, "episode_return": 0.0, "success": False, "collision": True, "episode_time": 3.0}
    old_result = EpisodeResult(**old, decisions=3, interventions=0, rewards=dict.fromkeys(REWARD_COMPONENTS, 0.0))
    assert old_result.ego_at_fault is None
    m = summarize([result(0, True, True), old_result])
    assert m["ego_at_fault_rate"] is None and m["ego_at_fault_rate_ci95"] is None
    text = format_summary("x", {**m, "seed": 0, "episodes_planned": 2})
    assert "the ego at fault" in text and "not recorded" in text
