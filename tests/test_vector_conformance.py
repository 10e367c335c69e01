"""The batched vector envs equal gymnasium's and SB3's own vectorisations of the single batched env.

``gym.make_vec`` on the batched id against ``SyncVectorEnv(..., autoreset_mode=SAME_STEP)`` over single
batched envs (seeds ``seed + i``, the same actions), step by step: observations, rewards, terminations,
truncations and the whole info (keys, masks, dtypes, values, ``final_obs`` / ``final_info``); and
``BatchedSB3VecEnv`` against SB3's ``DummyVecEnv``. Short episodes (a 200 m road, 10 s) end everywhere.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from highway_lc.backends.batched.batch import BatchSimulator

ID = "highway_lc:exit-lane-change-batched-v0"
#: Episodes of at most 20 decisions, some ended by passing the exit or a collision.
SHORT = {"duration": 10.0, "distance_to_exit": 200.0, "onramp_position": 50.0, "onramp_length": 60.0}
ATOL = 1e-5
#: The long run: segments of steps of 64 envs (10,000 steps in all), 4 envs shadowed in each.
SEGMENTS, SEGMENT_STEPS = 10, 1000


def sync_reference(num_envs: int, shield: bool | str, config: dict = SHORT) -> SyncVectorEnv:
    """gymnasium's own vectorisation of the single batched env."""
    return SyncVectorEnv(
        [lambda: gym.make(ID, config=dict(config), shield=shield) for _ in range(num_envs)],
        autoreset_mode=AutoresetMode.SAME_STEP,
    )


def rows(value, envs):
    """The entries of some envs in a vector info (recursively)."""
    if isinstance(value, dict):
        return {key: rows(v, envs) for key, v in value.items()}
    return value[envs]


def assert_info_equal(got: dict, expected: dict, where: str = "info") -> None:
    """Same keys, dtypes and shapes; exact masks, integers, booleans and strings; floats within ATOL."""
    assert sorted(got) == sorted(expected), where
    for key, value in expected.items():
        name = f"{where}[{key!r}]"
        if isinstance(value, dict):
            assert_info_equal(got[key], value, name)
            continue
        assert got[key].dtype == value.dtype and got[key].shape == value.shape, name
        if key == "final_obs":
            assert [o is None for o in got[key]] == [o is None for o in value], name
            for a, b in zip(got[key], value, strict=True):
                if b is not None:
                    np.testing.assert_allclose(a, b, rtol=0, atol=ATOL, err_msg=name)
        elif value.dtype.kind == "f":
            np.testing.assert_allclose(got[key], value, rtol=0, atol=ATOL, err_msg=name)
        else:
            np.testing.assert_array_equal(got[key], value, err_msg=name)


def assert_step_equal(got: tuple, expected: tuple) -> None:
    obs, rewards, terminated, truncated, info = got
    np.testing.assert_allclose(obs, expected[0], rtol=0, atol=ATOL)
    assert obs.dtype == expected[0].dtype == np.float32
    np.testing.assert_allclose(rewards, expected[1], rtol=0, atol=ATOL)
    assert rewards.dtype == expected[1].dtype
    np.testing.assert_array_equal(terminated, expected[2])
    np.testing.assert_array_equal(truncated, expected[3])
    assert_info_equal(info, expected[4])


def linear_policy(num_actions: int = 6) -> Callable[[np.ndarray], np.ndarray]:
    """A fixed policy of the observations (argmax of a seeded linear map): actions that depend on the scene."""
    weights = np.random.default_rng(7).normal(size=(21, num_actions))
    return lambda obs: np.argmax(obs @ weights, axis=1).astype(np.int64)


def info_layout(info: dict) -> dict:
    """Each key's dtype and shape (masks included), recursively."""
    return {k: info_layout(v) if isinstance(v, dict) else (v.dtype, v.shape) for k, v in info.items()}


@pytest.mark.parametrize("shield", [False, True, "worst-case"])
def test_64_envs_600_random_steps_end_many_episodes_with_one_info_layout(shield):
    envs = gym.make_vec(ID, num_envs=64, config=SHORT, shield=shield)
    _, info = envs.reset(seed=100)
    layout = info_layout(info)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(600):
        _, _, terminated, truncated, info = envs.step(rng.integers(0, 6, size=64))
        done = terminated | truncated
        ends += int(done.sum())
        final = {k: info.pop(k) for k in ("final_obs", "_final_obs", "final_info", "_final_info") if k in info}
        assert info_layout(info) == layout  # every key, every env, one dtype: reset or step
        assert all(mask.all() for key, mask in info.items() if key.startswith("_"))
        if done.any():
            np.testing.assert_array_equal(final["_final_obs"], done)
            assert info_layout(final["final_info"]) == layout
        np.testing.assert_array_equal(info["action"] == -1, done)  # a reset env's info is its reset's
    assert ends >= 64 and terminated.dtype == np.bool_


@pytest.mark.parametrize("shield", [False, True, "worst-case"])
def test_6_env_batch_equals_sync_vector_env_over_single_envs(shield):
    batch = gym.make_vec(ID, num_envs=6, config=SHORT, shield=shield)
    reference = sync_reference(6, shield)
    assert batch.metadata["autoreset_mode"] == reference.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert batch.single_observation_space == reference.single_observation_space
    assert batch.action_space == reference.action_space
    got, expected = batch.reset(seed=40), reference.reset(seed=40)
    np.testing.assert_allclose(got[0], expected[0], rtol=0, atol=ATOL)
    assert_info_equal(got[1], expected[1])
    rng, policy = np.random.default_rng(1), linear_policy()
    obs, ends = got[0], 0
    for step in range(160):
        actions = rng.integers(0, 6, size=6) if step % 2 else policy(obs)
        got, expected = batch.step(actions), reference.step(actions)
        assert_step_equal(got, expected)
        obs, ends = got[0], ends + int((got[2] | got[3]).sum())
    assert ends >= 12  # every env ended episodes (at most 20 decisions each)


def test_a_reset_mask_resets_those_envs_as_sync_vector_env_does():
    batch, reference = gym.make_vec(ID, num_envs=3, config=SHORT), sync_reference(3, False)
    batch.reset(seed=5), reference.reset(seed=5)
    for _ in range(3):
        assert_step_equal(batch.step(np.array([0, 2, 4])), reference.step(np.array([0, 2, 4])))
    mask = np.array([False, True, False])
    got, expected = (
        batch.reset(seed=[None, 9, None], options={"reset_mask": mask}),
        reference.reset(seed=[None, 9, None], options={"reset_mask": mask.copy()}),
    )
    np.testing.assert_allclose(got[0], expected[0], rtol=0, atol=ATOL)
    assert_info_equal(got[1], expected[1])
    assert_step_equal(batch.step(np.array([1, 1, 1])), reference.step(np.array([1, 1, 1])))
    with pytest.raises(ValueError, match="reset_mask"):
        batch.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


@pytest.mark.parametrize("num_envs", [0, -1, BatchSimulator.MAX_NUM_ENVS + 1, 100_000])
def test_num_envs_out_of_bounds_is_refused_at_once(num_envs):
    start = time.perf_counter()
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(ID, num_envs=num_envs)
    assert time.perf_counter() - start < 2.0  # before building anything


@pytest.mark.parametrize("shield", [False, True, "worst-case"])
def test_sb3_vec_env_equals_dummy_vec_env_over_single_envs(shield):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from highway_lc.backends.batched.sb3 import BatchedSB3VecEnv

    batch = BatchedSB3VecEnv(4, config=SHORT, seed=20, shield=shield)
    reference = DummyVecEnv([lambda: gym.make(ID, config=dict(SHORT), shield=shield) for _ in range(4)])
    reference.seed(20)
    np.testing.assert_allclose(batch.reset(), reference.reset(), rtol=0, atol=ATOL)
    _approx_equal(dict(enumerate(batch.reset_infos)), dict(enumerate(reference.reset_infos)))
    rng, ends = np.random.default_rng(2), 0
    for _ in range(60):
        actions = rng.integers(0, 6, size=4)
        obs, rewards, dones, infos = batch.step(actions)
        expected = reference.step(actions)
        np.testing.assert_allclose(obs, expected[0], rtol=0, atol=ATOL)
        np.testing.assert_allclose(rewards, expected[1], rtol=0, atol=ATOL)
        assert rewards.dtype == expected[1].dtype
        np.testing.assert_array_equal(dones, expected[2])
        for info, other in zip(infos, expected[3], strict=True):
            assert sorted(info) == sorted(other)
            if "terminal_observation" in other:
                np.testing.assert_allclose(info.pop("terminal_observation"), other.pop("terminal_observation"))
            _approx_equal(info, other)
        _approx_equal(dict(enumerate(batch.reset_infos)), dict(enumerate(reference.reset_infos)))
        ends += int(dones.sum())
    assert ends >= 8


def _approx_equal(a: dict, b: dict) -> None:
    """Same keys and types; floats within ATOL, everything else equal."""
    assert sorted(a) == sorted(b)
    for key, value in b.items():
        assert type(a[key]) is type(value), key
        if isinstance(value, dict):
            _approx_equal(a[key], value)
        elif isinstance(value, float):
            assert a[key] == pytest.approx(value, abs=ATOL), key
        else:
            assert a[key] == value, key


@pytest.mark.slow(
    reason="10,000 steps x 64 envs against SyncVectorEnv, six ways (10-20 min each); the fast tests run 600 steps"
)
@pytest.mark.parametrize("shield", [False, True, "worst-case"])
@pytest.mark.parametrize("actions", ["random", "policy"])
def test_10000_steps_of_64_envs_equal_sync_vector_env_on_shadowed_envs(shield, actions):
    """:data:`SEGMENTS` segments of :data:`SEGMENT_STEPS` steps; in each, 4 of the 64 envs (others each segment)
    are shadowed by single envs in a ``SyncVectorEnv`` with their seeds and actions."""
    batch = gym.make_vec(ID, num_envs=64, config=SHORT, shield=shield)
    rng, policy = np.random.default_rng(3), linear_policy()
    for segment in range(SEGMENTS):
        shadowed = np.sort(rng.choice(64, size=4, replace=False))
        seed = 1000 * segment
        reference = sync_reference(4, shield)
        obs, info = batch.reset(seed=seed)
        expected = reference.reset(seed=[seed + int(e) for e in shadowed])
        np.testing.assert_allclose(obs[shadowed], expected[0], rtol=0, atol=ATOL)
        assert_info_equal(rows(info, shadowed), expected[1])
        for _ in range(SEGMENT_STEPS):
            chosen = rng.integers(0, 6, size=64) if actions == "random" else policy(obs)
            got = batch.step(chosen)
            want = reference.step(chosen[shadowed])
            obs = got[0]
            sub = {k: v for k, v in got[4].items() if k not in ("final_obs", "_final_obs", "final_info", "_final_info")}
            sub = rows(sub, shadowed)
            if "final_obs" in want[4]:
                sub["final_obs"], sub["_final_obs"] = got[4]["final_obs"][shadowed], got[4]["_final_obs"][shadowed]
                sub["final_info"] = rows(got[4]["final_info"], shadowed)
                sub["_final_info"] = got[4]["_final_info"][shadowed]
            assert_step_equal((obs[shadowed], got[1][shadowed], got[2][shadowed], got[3][shadowed], sub), want)
