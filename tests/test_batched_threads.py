"""The batched backend's thread count (``num_threads``) changes nothing but the speed, and the info
read-outs of one env and of every env are the same dicts."""

from __future__ import annotations

import math
import threading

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


def test_the_env_queue_gives_every_env_to_exactly_one_of_the_threads():
    # Two threads at once take 5,000 envs one at a time, 20 rounds over: each env once a round, by one thread,
    # and both threads took some (an env taken twice or by none would show as a count other than 1).
    from numba import njit

    from highway_lc.backends.batched.atomics import fetch_add
    from highway_lc.backends.batched.threads import EnvQueue

    @njit(nogil=True)
    def kernel(taken, by, work, queue):
        me = fetch_add(by, 0, 1)  # (which thread this call is: 0 or 1)
        while True:
            e = fetch_add(queue, 0, 1)
            if e >= taken.shape[0]:
                break
            taken[e] += 1
            by[1 + me] += 1
            x = 0.0
            for k in range(e % 7 * 100):  # uneven work (~40 ms in all: the pool's thread starts meanwhile)
                x = math.sin(x + k)
            work[e] = x

    for threads in (1, 2):
        envs = EnvQueue(threads)
        for _ in range(20):
            taken, by = np.zeros(5_000, dtype=np.int64), np.zeros(3, dtype=np.int64)
            envs.run(kernel, (taken, by, np.zeros(5_000)))
            np.testing.assert_array_equal(taken, 1)
            assert by[0] == threads and by[1] + by[2] == 5_000 and (threads == 1 or by[2] > 0)


def test_a_kernel_error_on_a_pool_thread_is_raised_after_every_call_returned():
    from highway_lc.backends.batched.threads import EnvQueue

    calls = []

    def kernel(queue):
        calls.append(threading.current_thread().name)
        if threading.current_thread() is not threading.main_thread():
            raise ValueError("on the pool")

    with pytest.raises(ValueError, match="on the pool"):
        EnvQueue(2).run(kernel, ())
    assert len(calls) == 2
