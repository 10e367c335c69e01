"""The scenario as a gymnasium env: API, determinism, termination, success and info."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import make_empty_env
from gymnasium.utils.env_checker import check_env

import highway_lc
from highway_lc import ExitLaneChangeEnv

ENV_ID = "highway_lc:exit-lane-change-v0"


def test_check_env_passes():
    env = gym.make(ENV_ID, config={"traffic_density": 10.0})
    check_env(env.unwrapped, skip_render_check=True)


def test_registration_is_idempotent_and_exports_the_class():
    highway_lc.register_envs()
    highway_lc.register_envs()
    assert gym.spec("exit-lane-change-v0").entry_point == "highway_lc.envs.env:ExitLaneChangeEnv"
    assert isinstance(gym.make(ENV_ID).unwrapped, ExitLaneChangeEnv)


def test_make_works_in_a_fresh_interpreter():
    code = (
        "import gymnasium as gym; env = gym.make('highway_lc:exit-lane-change-v0'); "
        "obs, info = env.reset(seed=1); print(obs.shape, info['distance_to_exit'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(21,) 800.0"


def _make_light():
    return gym.make("highway_lc:exit-lane-change-light-v0")


def test_make_works_in_subproc_vec_env_workers():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    vec = SubprocVecEnv([_make_light, _make_light], start_method="spawn")
    try:
        vec.seed(3)
        obs = vec.reset()
        assert obs.shape == (2, 21)
        obs, rewards, dones, infos = vec.step(np.array([0, 2]))
        assert obs.shape == (2, 21) and np.all(np.isfinite(rewards))
        assert "is_success" in infos[0] and "distance_to_exit" in infos[1]
    finally:
        vec.close()


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return np.concatenate(trace), [v.position.copy() for v in env.unwrapped.road.vehicles]


def test_same_seed_same_episode_and_other_seed_differs(light_env):
    actions = [0, 1, 2, 3, 4, 2, 2, 5, 0, 2] * 2
    a, positions_a = _rollout(light_env, 7, actions)
    b, positions_b = _rollout(light_env, 7, actions)
    c, _ = _rollout(light_env, 8, actions)
    np.testing.assert_array_equal(a, b)
    assert len(positions_a) == len(positions_b)
    for p, q in zip(positions_a, positions_b, strict=True):
        np.testing.assert_array_equal(p, q)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_info_at_reset(light_env):
    obs, info = light_env.reset(seed=0)
    assert info["distance_to_exit"] == pytest.approx(800.0)
    assert info["is_success"] is False and info["crashed"] is False
    assert set(info["rewards"]) >= {"comfort", "efficiency", "safety"}
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs))


def test_ego_starts_offset_from_the_target_lane():
    env = make_empty_env(lanes_count=4, start_lane_offset=3)
    assert env.vehicle.origin_lane == 0 and env.geometry.target_lane == 3
    assert env.vehicle.position[0] == 0.0


def test_empty_road_change_succeeds_at_the_exit():
    env = make_empty_env(ego_initial_speed=25.0)
    info, terminated, steps = {}, False, 0
    while not terminated:
        _, _, terminated, truncated, info = env.step(2)
        steps += 1
        assert not truncated
    assert info["is_success"] and not info["crashed"]
    assert info["distance_to_exit"] <= 0.0  # terminated because it passed the exit point
    assert env.vehicle.in_exit_lane and info["completed_changes"] == 1


def test_keep_lane_reaches_the_exit_without_success():
    env = make_empty_env(ego_initial_speed=25.0)
    terminated = False
    while not terminated:
        _, _, terminated, truncated, info = env.step(0)
    assert not info["is_success"] and not info["crashed"] and info["distance_to_exit"] <= 0.0


def test_collision_terminates_without_success():
    env = make_empty_env(ego_initial_speed=20.0)
    env.add_vehicle(lane_id=env.geometry.target_lane, x=0.0, speed=20.0)  # right beside the ego
    for _ in range(20):
        _, reward, terminated, _, info = env.step(2)  # change into it
        if terminated:
            break
    assert terminated and info["crashed"] and not info["is_success"]
    assert info["rewards"]["collision"] == -100.0
    assert reward <= -100.0


def test_truncation_at_the_time_limit():
    env = make_empty_env(ego_initial_speed=0.0, ego_desired_speed=5.0, duration=10.0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(0)
        steps += 1
        assert not terminated
    assert steps == 20  # 10 s at 2 decisions per second


def test_terminate_on_success_ends_the_episode_at_the_completed_change():
    env = make_empty_env(ego_initial_speed=25.0, terminate_on_success=True)
    steps, terminated = 0, False
    while not terminated:
        _, _, terminated, _, info = env.step(2)
        steps += 1
    assert info["is_success"] and info["distance_to_exit"] > 600.0 and steps <= 9
