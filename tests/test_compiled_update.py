"""The compiled PPO update (``learner: compiled``) against SB3's own ``PPO.train``: from the same parameters, rollout
buffer and NumPy generator, the same parameters, Adam moments and logged values after the update, within
float32 roundings, over network shapes, activations, coefficients, a ragged last minibatch and a KL stop."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from highway_lc.experiments.training.compiled_ppo import CompiledPPO, layer_table


class Flat(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (21,), np.float32)
    action_space = gym.spaces.Discrete(6)

    def reset(self, seed=None, options=None):
        return np.zeros(21, np.float32), {}

    def step(self, action):
        return np.zeros(21, np.float32), 0.0, False, False, {}


def filled(cls, n_envs: int = 4, n_steps: int = 64, seed: int = 0, **kwargs) -> PPO:
    """A model whose rollout buffer holds a reproducible rollout (its own log-probabilities, perturbed)."""
    kwargs.setdefault("policy_kwargs", {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh})
    model = cls("MlpPolicy", DummyVecEnv([Flat] * n_envs), n_steps=n_steps, seed=seed, device="cpu", **kwargs)
    buffer, rng = model.rollout_buffer, np.random.default_rng(seed)
    buffer.observations[:] = rng.uniform(-1, 1, buffer.observations.shape)
    buffer.actions[:] = rng.integers(0, 6, buffer.actions.shape)
    with torch.no_grad():
        obs = torch.as_tensor(buffer.observations.reshape(-1, 21))
        values, log_prob, _ = model.policy.evaluate_actions(obs, torch.as_tensor(buffer.actions.reshape(-1)).long())
    buffer.log_probs[:] = log_prob.numpy().reshape(buffer.log_probs.shape) + rng.normal(0, 0.2, buffer.log_probs.shape)
    buffer.values[:] = values.numpy().reshape(buffer.values.shape)
    buffer.advantages[:] = rng.standard_normal(buffer.advantages.shape) * 3
    buffer.returns[:] = rng.standard_normal(buffer.returns.shape)
    buffer.full, buffer.generator_ready = True, False
    model.set_logger(configure(None, [""]))
    model._current_progress_remaining = 0.7
    return model


def trained(cls, updates: int = 1, **kwargs) -> tuple[PPO, list[dict]]:
    model, logs = filled(cls, **kwargs), []
    np.random.seed(5)
    for _ in range(updates):
        buffer = model.rollout_buffer
        if buffer.generator_ready:  # a second update: the flattened arrays back into (steps, envs) to be drawn again
            for name in ("observations", "actions", "values", "log_probs", "advantages", "returns"):
                array = buffer.__dict__[name]
                buffer.__dict__[name] = array.reshape(model.n_steps, model.n_envs, *array.shape[1:])
            buffer.generator_ready = False
        model.train()
        logs.append(dict(model.logger.name_to_value))
    return model, logs


CASES = {
    "paper": dict(batch_size=64, n_epochs=3),
    "two updates": dict(batch_size=64, n_epochs=2, updates=2),
    "ragged minibatch, entropy, no normalisation": dict(
        batch_size=96, n_epochs=2, ent_coef=0.05, normalize_advantage=False
    ),
    "relu, other widths": dict(
        batch_size=32,
        n_epochs=2,
        policy_kwargs={"net_arch": {"pi": [32], "vf": [16, 24]}, "activation_fn": torch.nn.ReLU},
        clip_range=0.1,
        vf_coef=1.0,
        max_grad_norm=0.05,
        learning_rate=3e-4,
    ),
    "stopped by the target KL": dict(batch_size=64, n_epochs=4, target_kl=0.05, learning_rate=1e-2),  # in epoch 3
}


@pytest.mark.parametrize("case", CASES)
def test_the_compiled_update_is_sb3s(case):
    kwargs = dict(CASES[case])
    updates = kwargs.pop("updates", 1)
    ours, our_logs = trained(CompiledPPO, updates, **kwargs)
    theirs, their_logs = trained(PPO, updates, **kwargs)
    assert layer_table(ours) is not None  # (the compiled path ran, not SB3's)
    moved = max(
        float((p - q).abs().max())
        for p, q in zip(theirs.policy.parameters(), filled(PPO, **kwargs).policy.parameters(), strict=True)
    )
    assert moved > 1e-4  # the update changed the parameters
    # Both compute in float32, summing in other orders: their roundings differ, and Adam's steps carry them on
    # (a few float32 ulps a step; 1.2e-5 of the change after 16 steps at lr 1e-2, the KL case, measured).
    for p, q in zip(ours.policy.parameters(), theirs.policy.parameters(), strict=True):
        np.testing.assert_allclose(p.detach().numpy(), q.detach().numpy(), rtol=0, atol=2e-5 * moved + 1e-7)
        a, b = ours.policy.optimizer.state[p], theirs.policy.optimizer.state[q]
        assert float(a["step"]) == float(b["step"])
        np.testing.assert_allclose(a["exp_avg"].numpy(), b["exp_avg"].numpy(), rtol=1e-3, atol=1e-7)
        np.testing.assert_allclose(a["exp_avg_sq"].numpy(), b["exp_avg_sq"].numpy(), rtol=1e-3, atol=1e-10)
    if "target_kl" in kwargs:
        assert their_logs[-1]["train/n_updates"] < kwargs["n_epochs"]  # (it did stop early)
    for mine, sb3 in zip(our_logs, their_logs, strict=True):
        assert mine.keys() == sb3.keys()
        for key, value in sb3.items():
            assert mine[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key


def test_the_same_generator_state_after_the_update():
    # The permutations come from NumPy's global generator, as SB3's: the next rollout's draws are the same.
    draws = []
    for cls in (CompiledPPO, PPO):
        trained(cls, batch_size=64, n_epochs=3)
        draws.append(np.random.random(4))
    np.testing.assert_array_equal(*draws)


def test_a_policy_it_does_not_cover_runs_sb3s_update():
    ours, _ = trained(CompiledPPO, batch_size=64, n_epochs=1, clip_range_vf=0.2)
    theirs, _ = trained(PPO, batch_size=64, n_epochs=1, clip_range_vf=0.2)
    assert layer_table(ours) is None
    for p, q in zip(ours.policy.parameters(), theirs.policy.parameters(), strict=True):
        np.testing.assert_array_equal(p.detach().numpy(), q.detach().numpy())


def test_compare_learners_finds_where_two_runs_part(tmp_path, capsys):
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import compare_learners

    rollout = {"timesteps": 32768, "episodes": 240, "episode_success_mean": 0.8, "episode_return_mean": -265.6}
    rollout.update(value_loss=690.15, approx_kl=0.0108)
    evaluation = {"timesteps": 0, "success_rate": 1.0, "collision_rate": 0.0, "average_return": -207.2}
    evaluation["shield_interventions"] = 16
    runs = {}
    for learner, episodes in (("torch", 250), ("compiled", 251)):
        second = {**rollout, "timesteps": 65536, "episodes": episodes}
        state = {"config": {"seed": 0, "learner": learner}, "rollouts": [rollout, second], "evaluations": [evaluation]}
        runs[learner] = tmp_path / learner
        runs[learner].mkdir()
        (runs[learner] / "checkpoint.json").write_text(json.dumps(state))
    result = compare_learners.main([str(runs["torch"]), str(runs["compiled"]), "--json", str(tmp_path / "cmp.json")])
    assert result["first_different_episodes"] == 1 and result["evaluations_identical"] == 1
    assert "the episodes first differ at rollout 2" in capsys.readouterr().out
    assert json.loads((tmp_path / "cmp.json").read_text())["first_different_rollout"] == 1


def test_compare_to_record_finds_the_first_rollout_that_differs(tmp_path, capsys):
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import compare_to_record

    rollout = {"timesteps": 32768, "episodes": 240, "episode_success_mean": 0.8, "episode_return_mean": -265.6}
    rollout.update(value_loss=690.15, approx_kl=0.0108)
    second = {**rollout, "timesteps": 65536}
    evaluation = {"timesteps": 0, "success_rate": 1.0, "collision_rate": 0.0, "average_return": -207.2}
    evaluation["shield_interventions"] = 16
    record = tmp_path / "compare.json"
    record.write_text(json.dumps({"compiled": {"rollouts": [rollout, second], "evaluations": [evaluation]}}))
    run = tmp_path / "run"
    run.mkdir()
    timed = [{"timesteps": t, "collect_s": 4.0, "update_s": 1.0, "boundary_s": 0.1} for t in (32768, 65536)]
    metrics = {"timesteps": 65536, "wall_time_s": 12.0, "time_split_s": {"collect_s": 8.0, "update_s": 2.0}}
    (run / "metrics.json").write_text(json.dumps({**metrics, "rollouts": timed}))
    changed = {**second, "value_loss": 690.16}  # (one logged loss off in its last digits)
    state = {"config": {"seed": 0}, "rollouts": [rollout, changed], "evaluations": [evaluation]}
    (run / "checkpoint.json").write_text(json.dumps(state))
    result = compare_to_record.main([str(run), str(record), "--json", str(tmp_path / "out.json")])
    assert result["rollouts"]["identical"] == 1 and result["rollouts"]["first_different"] == 1
    assert result["evaluations"]["first_different"] is None and result["timing"]["steps_per_s_training"] == 6553.6
    assert "rollouts: 1 of 2 identical" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        compare_to_record.main([str(run), str(record), "--json", str(record)])
    assert stop.value.code == 2 and json.loads(record.read_text())["compiled"]["rollouts"][1] == second
    capsys.readouterr()
    other = tmp_path / "other.json"  # a record of another command (its learner may differ, its timesteps not)
    other.write_text(json.dumps({"compiled": {}, "config": {"seed": 0, "learner": "torch", "total_timesteps": 9}}))
    with pytest.raises(SystemExit) as stop:
        compare_to_record.main([str(run), str(other)])
    assert stop.value.code == 2 and "differs from the record's in total_timesteps" in capsys.readouterr().err


def test_the_compiled_tanh_is_tanh_to_float32_precision():
    from highway_lc.experiments.training import compiled_update as cu

    tanh = cu._tanh.py_func  # (the same arithmetic as compiled: float32 throughout)
    x = np.linspace(-12, 12, 48_001, dtype=np.float32)
    y = np.array([tanh(v) for v in x], dtype=np.float32)
    np.testing.assert_allclose(y, np.tanh(x.astype(np.float64)), rtol=0, atol=3.5e-7)
    assert y.dtype == np.float32 and np.all(np.abs(y) <= 1) and np.array_equal(y, -y[::-1])  # bounded, odd
    compiled = np.array([cu._tanh(v) for v in x[::97]])
    np.testing.assert_array_equal(compiled, y[::97])


def test_a_first_update_in_a_cold_cache_is_announced_then_marked_warm(monkeypatch, tmp_path, caplog):
    import logging

    import numba

    from highway_lc.backends.batched import kernel_cache
    from highway_lc.experiments.training import compiled_update as cu

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "key"))
    monkeypatch.setattr(kernel_cache, "_announced", {})
    with caplog.at_level(logging.INFO, logger="highway_lc"):
        trained(CompiledPPO, batch_size=64, n_epochs=1)
    assert [r.getMessage() for r in caplog.records if "compiling" in r.getMessage()] != []
    assert kernel_cache.is_warm(cu.VARIANT)  # the next process announces nothing


def test_the_update_ab_benchmark_against_itself(capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import ab_update

    tree = str(Path(__file__).resolve().parents[1])
    result = ab_update.main(["--baseline", tree, "--repeats", "1", "--n-envs", "1", "--threads", "2"])
    assert result["params_max_difference"] == 0.0 and result["ratios"][0] > 0  # the same update, bit for bit
    assert result["wall_ratios"][0] > 0 and "80 minibatches" in capsys.readouterr().out


@pytest.mark.slow(reason="two compiles of the update, ~25 s")
def test_the_update_compiled_for_the_generic_cpu_computes_the_hosts_bits(capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import ab_update

    result = ab_update.main(["--portable", "--repeats", "1", "--n-envs", "1"])
    assert result["params_max_difference"] == 0.0 and result["ratios"][0] > 0  # no FMA, no reassociation: same bits
    assert "portable CPU / host compile's" in capsys.readouterr().out


def test_the_contended_update_benchmark_runs_both_settings(capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import update_contended

    result = update_contended.main(["--rounds", "1", "--n-envs", "1"])
    assert [len(rs) for rs in result["runs"].values()] == [2, 2]
    assert all(r["wall_s"] > 0 for rs in result["runs"].values() for r in rs)
    assert "2 threads each: wall" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        update_contended.main(["--tree", str(Path(__file__).parent)])  # (tests/ holds no highway_lc package)
    assert stop.value.code == 2 and "holds no highway_lc package" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["paper", "ragged minibatch, entropy, no normalisation", "stopped by the target KL"])
def test_two_update_threads_compute_the_bits_of_one(monkeypatch, case):
    # With two threads each net runs on its own and they meet once a minibatch for the gradient norm (and the
    # policy's target-KL stop): the parameters, Adam's moments and every logged value are the one-thread bits.
    from highway_lc.experiments.training import compiled_ppo

    kwargs = dict(CASES[case])
    runs = []
    for threads in (1, 2):
        monkeypatch.setattr(compiled_ppo, "update_threads", lambda threads=threads: threads)
        runs.append(trained(CompiledPPO, 2, **kwargs))
    (one, one_logs), (two, two_logs) = runs
    for p, q in zip(one.policy.parameters(), two.policy.parameters(), strict=True):
        np.testing.assert_array_equal(p.detach().numpy(), q.detach().numpy())
        a, b = one.policy.optimizer.state[p], two.policy.optimizer.state[q]
        np.testing.assert_array_equal(a["exp_avg_sq"].numpy(), b["exp_avg_sq"].numpy())
        assert float(a["step"]) == float(b["step"])
    assert one_logs == two_logs
    if "target_kl" in kwargs:
        assert one_logs[0]["train/n_updates"] < kwargs["n_epochs"]  # (the stop came mid-update)


def test_the_handoff_passes_each_value_to_the_other_thread():
    # Two compiled threads pass 20,000 values through one slot, each after a release store of its counter; the
    # reader that sees counter i by an acquire load must read value i. (x86 does not reorder these stores; what
    # this catches is an intrinsic on the wrong element or a wait the compiler hoisted out of its loop, which
    # would never end: hence the timeout.)
    from concurrent.futures import ThreadPoolExecutor

    from numba import njit

    from highway_lc.backends.batched.atomics import load_acquire, store_release, yield_cpu

    @njit(nogil=True)
    def write(counter, slot, n):
        for i in range(1, n + 1):
            while load_acquire(counter, 1) < i - 1:  # the reader took the previous value
                pass
            slot[0] = i * 3
            store_release(counter, 0, i)

    @njit(nogil=True)
    def read(counter, slot, n, seen):
        for i in range(1, n + 1):
            while load_acquire(counter, 0) < i:
                yield_cpu()  # (the C library's sched_yield, called from compiled code)
            seen[i - 1] = slot[0]
            store_release(counter, 1, i)

    n = 20_000
    counter, slot, seen = np.zeros(2, np.int64), np.zeros(1, np.int64), np.zeros(n, np.int64)
    write(np.array([0, n], np.int64), slot, 1), read(np.array([1, 0], np.int64), slot, 1, seen)  # (compiled first)
    pool = ThreadPoolExecutor(2)
    writer, reader = pool.submit(write, counter, slot, n), pool.submit(read, counter, slot, n, seen)
    writer.result(timeout=60), reader.result(timeout=60)
    pool.shutdown()
    np.testing.assert_array_equal(seen, np.arange(1, n + 1) * 3)
    assert counter.tolist() == [n, n]
