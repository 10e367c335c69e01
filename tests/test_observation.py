"""The 21 features on hand-built scenes, placeholders for missing vehicles, normalisation."""

import numpy as np
import pytest
from conftest import make_empty_env

from highway_lc.envs.observation import FEATURE_NAMES, OBSERVATION_SIZE


def test_names_and_space(empty_env):
    assert OBSERVATION_SIZE == 21 and len(FEATURE_NAMES) == 21
    space = empty_env.observation_space
    assert space.shape == (21,) and space.dtype == np.float32


def test_hand_built_scene_matches_si_values():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(1, x=30.0, speed=22.0)  # C0
    env.add_vehicle(2, x=18.0, speed=19.0)  # C1
    env.add_vehicle(1, x=-25.0, speed=21.0)  # C2
    env.add_vehicle(2, x=-12.0, speed=24.0)  # C3
    env.add_vehicle(0, x=5.0, speed=30.0)  # another lane: not observed
    env.vehicle.observe_surroundings()
    si = env.observation_type.observe_si()
    assert si[0] == pytest.approx(800.0) and si[1] == pytest.approx(20.0)
    assert si[3] == pytest.approx(3.75)  # one lane left of the target lane centre
    assert si[4] == pytest.approx(0.0)
    expected = {"C0": (30.0, 22.0, 3.75), "C1": (18.0, 19.0, 0.0), "C2": (-25.0, 21.0, 3.75), "C3": (-12.0, 24.0, 0.0)}
    for name, (dx, v, lateral) in expected.items():
        k = 5 + 4 * ["C0", "C1", "C2", "C3"].index(name)
        assert si[k] == pytest.approx(dx) and si[k + 1] == pytest.approx(v) and si[k + 3] == pytest.approx(lateral)
    obs = env.observation_type.observe()
    np.testing.assert_allclose(obs, si / env.observation_type.scales(), rtol=1e-6)
    assert obs[0] == pytest.approx(1.0) and obs[5] == pytest.approx(0.3)


def test_missing_neighbours_are_far_and_comoving(empty_env):
    env = empty_env
    si = env.observation_type.observe_si()
    speed = env.vehicle.speed
    for k, sign, lateral in [(5, 1, 3.75), (9, 1, 0.0), (13, -1, 3.75), (17, -1, 0.0)]:
        assert si[k] == sign * 100.0 and si[k + 1] == speed and si[k + 2] == 0.0 and si[k + 3] == lateral
    obs = env.observation_type.observe()
    assert obs[5] == 1.0 and obs[9] == 1.0 and obs[13] == -1.0 and obs[17] == -1.0


def test_vehicles_beyond_perception_are_missing():
    env = make_empty_env()
    env.add_vehicle(1, x=150.0, speed=20.0)
    env.vehicle.observe_surroundings()
    assert env.vehicle.surroundings.current_leader is None
    assert env.observation_type.observe()[5] == 1.0


def test_in_target_lane_the_target_neighbours_are_the_current_ones():
    env = make_empty_env(start_lane_offset=1, ego_initial_speed=25.0)
    for _ in range(9):
        env.step(2)
    env.add_vehicle(2, x=env.vehicle.position[0] + 20.0, speed=25.0)
    obs = env.observation_type.observe()
    np.testing.assert_array_equal(obs[5:9], obs[9:13])
    assert obs[3] == pytest.approx(0.0)


def test_always_finite_and_in_bounds(light_env):
    obs, _ = light_env.reset(seed=4)
    for action in [2] * 30:
        obs, _, terminated, truncated, _ = light_env.step(action)
        assert np.all(np.isfinite(obs)) and light_env.observation_space.contains(obs)
        if terminated or truncated:
            break
