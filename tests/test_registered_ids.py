"""Every registered id passes gymnasium's and SB3's env checkers, and ``gym.make_vec`` works on it in the
``sync`` and ``async`` modes: every info key present for every env with one dtype, episode ends included."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

from highway_lc.envs.registration import ENV_IDS

IDS = [f"highway_lc:{env_id}" for env_id in ENV_IDS]
#: Short episodes (10 s: at most 20 decisions) on a short road, so that the sync runs see episode ends.
SHORT = {"duration": 10.0, "distance_to_exit": 200.0, "onramp_position": 50.0, "onramp_length": 60.0}


def make_kwargs(env_id: str) -> dict:
    """The id's config (the light id's traffic kept) with the short episodes."""
    return {"config": {**ENV_IDS[env_id.split(":", 1)[1]], **SHORT}}


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_check_env(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, **make_kwargs(env_id))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a checker's warning fails the test
            # Its close check makes a second env: libsumo runs one simulation a process (checked below instead).
            check_env(env.unwrapped, skip_render_check=True, skip_close_check=True)
            sb3_check_env(env.unwrapped, warn=True, skip_render_check=True)
    finally:
        env.close()
    env.close()  # closing twice is allowed


def info_layout(info: dict) -> dict:
    return {k: info_layout(v) if isinstance(v, dict) else (v.dtype, v.shape) for k, v in info.items()}


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_sync_runs_through_episode_ends_with_one_info_layout(env_id):
    # libsumo runs one simulation a process: one SUMO env in a sync vector env (async: one a worker).
    num_envs = 1 if "sumo" in env_id else 2
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", **make_kwargs(env_id))
    try:
        _, info = envs.reset(seed=3)
        layout, ends = info_layout(info), 0
        for _ in range(22):  # 10 s at 2 Hz: every env ends an episode by then
            _, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
            finals = {k: info.pop(k) for k in ("final_obs", "_final_obs", "final_info", "_final_info") if k in info}
            assert info_layout(info) == layout
            assert all(mask.all() for key, mask in info.items() if key.startswith("_"))
            if finals:
                assert info_layout(finals["final_info"]) == layout
            ends += int((terminated | truncated).sum())
        assert ends >= num_envs and rewards.dtype == np.float64
    finally:
        envs.close()


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_async_steps(env_id):
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode="async", **make_kwargs(env_id))
    try:
        obs, info = envs.reset(seed=4)
        assert obs.shape == (2, 21) and info["_distance_to_exit"].all()
        for _ in range(3):
            obs, rewards, terminated, truncated, info = envs.step(np.array([0, 3]))
        assert obs.dtype == np.float32 and (info["action"] == [0, 3]).all()
    finally:
        envs.close()
