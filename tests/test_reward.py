"""Reward terms on hand-built scenes, including each row of the paper's Table III."""

import pytest
from conftest import make_empty_env

from highway_lc.envs.reward import JerkAccumulator, near_collision_penalty, near_collision_term, reward_components


def test_F_is_the_papers_formula():
    assert near_collision_term(0.0, 4.9) == pytest.approx(-1 / 5.0)
    assert near_collision_term(10.0, 10.0) == pytest.approx(-10.0)


def _scene():
    env = make_empty_env(ego_initial_speed=20.0)
    cars = {
        "C0": env.add_vehicle(1, x=8.0, speed=20.0),
        "C1": env.add_vehicle(2, x=6.0, speed=20.0),
        "C2": env.add_vehicle(1, x=-7.0, speed=20.0),
        "C3": env.add_vehicle(2, x=-9.0, speed=20.0),
    }
    env.vehicle.observe_surroundings()
    return env, cars


@pytest.mark.parametrize(
    "lateral, expected",
    [
        (0, -1 / 8.1),  # keep: C0 (our reading of Table III)
        (1, min(-1 / 6.1, -1 / 9.1)),  # change: min over C1, C3
        (2, min(-1 / 8.1, -1 / 7.1)),  # abort: min over C0, C2
    ],
)
def test_table_iii_rows(lateral, expected):
    env, _ = _scene()
    assert near_collision_penalty(env.vehicle, lateral, 10.0) == pytest.approx(expected)


def test_no_penalty_beyond_d_s():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(1, x=10.5, speed=20.0)
    env.vehicle.observe_surroundings()
    assert near_collision_penalty(env.vehicle, 0, 10.0) == 0.0
    assert near_collision_penalty(env.vehicle, 0, 11.0) == pytest.approx(-1 / 10.6)


def test_efficiency_terms():
    env = make_empty_env(ego_initial_speed=20.0)
    r = reward_components(env, 0, JerkAccumulator())
    assert r["time"] == -0.5 and r["lane"] == pytest.approx(-3.75) and r["speed"] == pytest.approx(-5.0)
    cfg = env.config
    assert r["efficiency"] == pytest.approx(
        -0.5 * cfg["time_weight"] - 3.75 * cfg["lane_weight"] - 5.0 * cfg["speed_weight"]
    )
    assert r["safety"] == 0.0 and r["comfort"] == 0.0


def test_comfort_uses_mean_squared_jerks():
    env = make_empty_env()
    jerks = JerkAccumulator()
    jerks.add(2.0, 1.0)
    jerks.add(0.0, 3.0)
    r = reward_components(env, 0, jerks)
    cfg = env.config
    assert r["comfort"] == pytest.approx(
        -cfg["comfort_lateral_weight"] * 2.0 - cfg["comfort_longitudinal_weight"] * 5.0
    )


def test_collision_reward_and_shield_penalty():
    env = make_empty_env()
    env.vehicle.crashed = True
    r = reward_components(env, 1, JerkAccumulator(), shield_penalty=-2.0)
    assert r["collision"] == -100.0 and r["safety"] == -102.0


def test_step_reward_is_the_sum_of_the_three_parts(light_env):
    light_env.reset(seed=2)
    for action in [2, 2, 3, 0, 4, 5]:
        _, reward, terminated, _, info = light_env.step(action)
        r = info["rewards"]
        assert reward == pytest.approx(r["comfort"] + r["efficiency"] + r["safety"])
        if terminated:
            break


def test_missed_exit_reward_is_paid_once_the_ego_passes_the_exit_without_the_change():
    env = make_empty_env(missed_exit_reward=-50.0)
    assert reward_components(env, 0, JerkAccumulator())["missed_exit"] == 0.0  # before the exit point
    env.vehicle.position[0] = env.geometry.x_exit + 0.5
    r = reward_components(env, 0, JerkAccumulator())
    assert r["missed_exit"] == -50.0
    assert r["efficiency"] == pytest.approx(
        -50.0
        + make_empty_env().config["time_weight"] * r["time"]
        + env.config["lane_weight"] * r["lane"]
        + env.config["speed_weight"] * r["speed"]
    )
    env._reached_target = True  # the change was completed before the exit: a success, nothing to pay
    assert reward_components(env, 0, JerkAccumulator())["missed_exit"] == 0.0
    paper = make_empty_env()  # the paper's reward (default 0) has no such term
    paper.vehicle.position[0] = paper.geometry.x_exit + 0.5
    assert reward_components(paper, 0, JerkAccumulator())["missed_exit"] == 0.0
