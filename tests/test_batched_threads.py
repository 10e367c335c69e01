"""The batched backend's thread count (``num_threads``) changes nothing but the speed, and the info
read-outs of one env and of every env are the same dicts."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numba
import numpy as np
import pytest

import highway_lc  # noqa: F401  (registers the envs)
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.info import env_info, env_infos, info_columns


def _rollout(num_threads: int, num_envs: int, steps: int, shield: bool | str = False) -> list[np.ndarray]:
    env = gym.make_vec(
        "highway_lc:exit-lane-change-batched-v0", num_envs=num_envs, num_threads=num_threads, shield=shield
    )
    assert env.unwrapped.sim.parallel  # the threaded kernel, whatever the thread count
    obs, _ = env.reset(seed=7)
    rng = np.random.default_rng(3)
    out = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.integers(0, 6, num_envs))
        out += [obs, reward, terminated, truncated, info["vehicles_count"]]
    return out


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 of Numba's threads")
def test_one_and_two_threads_give_identical_episodes():
    # Each env is simulated by one thread with its own generator and no reduction across envs, so the
    # results are the same bits whichever thread runs it.
    one, two = _rollout(1, 64, 200), _rollout(2, 64, 200)
    assert len(one) == len(two)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)
    ended = sum(int(np.sum(t)) for t in one[3::5])
    assert ended > 0  # autoresets happened within the compared steps


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 of Numba's threads")
def test_the_shield_on_one_and_two_threads_gives_identical_episodes():
    # The shield's scores run on the step's chunks and threads too (each env writes its own rows).
    one, two = _rollout(1, 32, 40, shield="worst-case"), _rollout(2, 32, 40, shield="worst-case")
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_thread_counts_are_refused_by_name():
    for bad in (0, -1, numba.config.NUMBA_NUM_THREADS + 1, 1.5, True):
        with pytest.raises(ValueError, match="num_threads"):
            BatchSimulator(16, num_threads=bad)


def test_num_threads_is_restored_after_a_step():
    sim = BatchSimulator(16, num_threads=1)
    sim.reset_envs(range(16), range(16))
    before = numba.get_num_threads()
    sim.step(np.zeros(16, dtype=np.int64))
    assert numba.get_num_threads() == before


def test_every_env_info_equals_one_env_info():
    sim = BatchSimulator(8, shield=True)
    sim.reset_envs(range(8), range(8))
    sim.step(np.arange(8) % 6)
    columns = info_columns(sim)
    many = env_infos(columns)
    for e in range(8):
        single = env_info(columns, e)
        assert many[e] == single == sim.info(e)
        assert [type(v) for v in many[e].values()] == [type(v) for v in single.values()]
        assert [type(v) for v in many[e]["rewards"].values()] == [type(v) for v in single["rewards"].values()]


def test_env_chunks_cover_every_env_once_and_pass_only_active_ones():
    from highway_lc.backends.batched.threads import EnvChunks

    assert len(EnvChunks(256, 2).bounds) == 16 and len(EnvChunks(64, 2).bounds) == 4  # chunks of >= 16 envs...
    chunks = EnvChunks(37, 2)
    assert len(chunks.bounds) == 2 and chunks.bounds[0][0] == 0 and chunks.bounds[-1][1] == 37  # ...one a thread
    assert all(a[1] == b[0] for a, b in itertools.pairwise(chunks.bounds))
    seen = np.zeros(37, dtype=np.int64)

    def kernel(tag, active):  # the pool's threads write disjoint entries
        seen[active] += 1

    active = np.arange(37) % 3 != 0
    chunks.run(kernel, ("tag", active), 1)
    np.testing.assert_array_equal(seen, active.astype(np.int64))
    assert len(EnvChunks(37, 1).bounds) == 1
