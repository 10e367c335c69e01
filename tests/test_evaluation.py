"""Evaluation: statistics, seeded episodes, model loading and its errors, tables and sweeps."""

from __future__ import annotations

import csv
import zipfile

import gymnasium as gym
import numpy as np
import pytest

from highway_lc.experiments.analysis.reports import table_markdown, write_table_csv
from highway_lc.experiments.evaluation.rollouts import evaluate_policy
from highway_lc.experiments.evaluation.statistics import wilson_interval
from highway_lc.experiments.evaluation.sweeps import best_threshold, sweep_baseline
from highway_lc.policies.baselines import GapBaseline, KeepPolicy
from highway_lc.policies.loading import EvaluationError, load_model, resolve_policy

#: Light traffic, 10 s episodes (20 decisions): a few seconds per evaluation.
QUICK = {"traffic_density": 10.0, "onramp_flow": 200.0, "duration": 10.0, "fast_simulation": True}


class SpacesEnv(gym.Env):
    """Stand-in env with given spaces, to build SB3 models without the scenario."""

    def __init__(self, obs_size: int = 21, n_actions: int = 6):
        self.observation_space = gym.spaces.Box(-5, 5, (obs_size,), np.float32)
        self.action_space = gym.spaces.Discrete(n_actions)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, True, False, {}


def save_ppo(path, obs_size: int = 21, n_actions: int = 6) -> str:
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", SpacesEnv(obs_size, n_actions), n_steps=64, batch_size=64, seed=0, device="cpu")
    model.save(path)
    return str(path)


def test_wilson_interval():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1.959964**2 / (10 + 1.959964**2))  # 0.278 for 0/10
    lo, hi = wilson_interval(45, 50)
    assert lo == pytest.approx(0.7864, abs=1e-3) and hi == pytest.approx(0.9565, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_evaluate_policy_metrics_and_determinism():
    first = evaluate_policy(GapBaseline(10.0, QUICK), QUICK, episodes=2, seed=3)
    again = evaluate_policy("gap", QUICK, episodes=2, seed=3)
    for key in (
        "episodes",
        "success_rate",
        "collision_rate",
        "average_return",
        "success_rate_ci95",
        "collision_rate_ci95",
        "mean_episode_time",
        "shield_intervention_rate",
        "reward_components",
    ):
        assert key in first
    assert first["episodes"] == 2 and [e["seed"] for e in first["per_episode"]] == [3, 4]
    assert first["average_return"] == again["average_return"]
    assert first["shield_intervention_rate"] == 0.0
    assert first["episodes_with_abort"] == sum(e["aborts"] > 0 for e in first["per_episode"])
    assert 0 < first["mean_episode_time"] <= 10.0
    # The components are the episode sums of info["rewards"], so they add up to the return.
    total = sum(first["reward_components"].values())
    assert total == pytest.approx(first["average_return"], rel=1e-6)


def test_parallel_evaluation_gives_the_same_episodes(tmp_path):
    serial = evaluate_policy("change", QUICK, episodes=3, seed=7, shield=True)
    parallel = evaluate_policy("change", QUICK, episodes=3, seed=7, shield=True, jobs=2)
    assert parallel["per_episode"] == serial["per_episode"]  # same seeds, same order, same outcomes
    # An SB3 model travels to the workers as its save file.
    model = load_model(save_ppo(tmp_path / "m.zip"))
    assert (
        evaluate_policy(model, QUICK, episodes=2, seed=0, jobs=2)["per_episode"]
        == evaluate_policy(model, QUICK, episodes=2, seed=0)["per_episode"]
    )
    with pytest.raises(ValueError, match="jobs"):
        evaluate_policy("keep", QUICK, episodes=1, jobs=-1)


def test_evaluate_with_the_shield_reports_interventions():
    metrics = evaluate_policy("change", QUICK, episodes=1, seed=0, shield=True)
    assert metrics["shield"] is True
    assert 0.0 <= metrics["shield_intervention_rate"] <= 1.0
    assert metrics["shield_interventions"] == round(metrics["shield_intervention_rate"] * metrics["decisions"])


def test_evaluate_rejects_no_episodes():
    with pytest.raises(ValueError, match="episodes"):
        evaluate_policy(KeepPolicy(), QUICK, episodes=0)


def test_resolve_policy_errors(tmp_path):
    with pytest.raises(EvaluationError, match="unknown policy"):
        resolve_policy("nope")
    with pytest.raises(EvaluationError, match="not found"):
        resolve_policy(str(tmp_path / "missing.zip"))
    not_zip = tmp_path / "model.zip"
    not_zip.write_text("hello")
    with pytest.raises(EvaluationError, match="not a zip"):
        resolve_policy(str(not_zip))
    foreign = tmp_path / "foreign.zip"
    with zipfile.ZipFile(foreign, "w") as archive:
        archive.writestr("readme.txt", "not a model")
    with pytest.raises(EvaluationError, match="not a loadable Stable-Baselines3"):
        load_model(foreign)


def test_pretrained_missing_is_a_clear_error(monkeypatch, tmp_path):
    import highway_lc.policies.loading as loading  # where resolve_policy looks it up

    monkeypatch.setattr(loading, "PRETRAINED_MODEL", tmp_path / "safe_ppo.zip")
    with pytest.raises(EvaluationError, match="no pretrained model"):
        resolve_policy("pretrained")


def test_model_loading_checks_spaces(tmp_path):
    good = load_model(save_ppo(tmp_path / "good.zip"))
    action, _ = good.predict(np.zeros(21, np.float32), deterministic=True)
    assert 0 <= int(action) < 6
    with pytest.raises(EvaluationError, match="shape"):
        load_model(save_ppo(tmp_path / "obs.zip", obs_size=4))
    with pytest.raises(EvaluationError, match="Discrete"):
        load_model(save_ppo(tmp_path / "act.zip", n_actions=3))


def test_a_model_file_evaluates(tmp_path):
    metrics = evaluate_policy(save_ppo(tmp_path / "m.zip"), QUICK, episodes=1, seed=0)
    assert metrics["episodes"] == 1


def test_tables(tmp_path):
    metrics = {
        "gap": evaluate_policy("gap", QUICK, episodes=1, seed=0),
        "keep": evaluate_policy("keep", QUICK, episodes=1, seed=0),
    }
    markdown = table_markdown(metrics)
    assert markdown.splitlines()[0].startswith(
        "| policy | average return | average return to the change (paper's episode) | collision rate (%)"
    )
    assert "| gap |" in markdown and "| keep |" in markdown
    write_table_csv(metrics, tmp_path / "t.csv")
    rows = list(csv.DictReader(open(tmp_path / "t.csv")))
    assert [r["policy"] for r in rows] == ["gap", "keep"]
    assert float(rows[1]["success_rate_pct"]) == 0.0


def test_best_threshold_rule():
    def m(success, collision):
        return {"success_rate": success, "collision_rate": collision}

    # The paper's case: 10 m (90.5% / 7.1%) beats a collision-free but unsuccessful large threshold.
    assert best_threshold({10.0: m(0.905, 0.071), 30.0: m(0.68, 0.0)}) == 10.0
    assert best_threshold({5.0: m(0.9, 0.2), 15.0: m(0.8, 0.0)}) == 15.0
    assert best_threshold({5.0: m(0.5, 0.0), 15.0: m(0.5, 0.0)}) == 5.0  # tie: smaller threshold


def test_sweep_baseline():
    sweep = sweep_baseline("ttc", [2.0, 4.0], QUICK, episodes=1, seed=0)
    assert set(sweep["thresholds"]) == {2.0, 4.0} and sweep["best_threshold"] in (2.0, 4.0)
    with pytest.raises(EvaluationError):
        sweep_baseline("keep", [1.0], QUICK, episodes=1)


def test_a_maskable_model_gets_the_shield_mask(tmp_path, monkeypatch):
    from sb3_contrib import MaskablePPO

    path = tmp_path / "maskable.zip"
    MaskablePPO("MlpPolicy", SpacesEnv(), n_steps=64, batch_size=64, seed=0, device="cpu").save(path)
    model = load_model(path)
    assert type(model).__name__ == "MaskablePPO"
    seen = []
    predict = model.predict

    def spy(obs, **kwargs):
        seen.append(kwargs.get("action_masks"))
        return predict(obs, **kwargs)

    monkeypatch.setattr(model, "predict", spy)
    evaluate_policy(model, {**QUICK, "duration": 10.0}, episodes=1, seed=0, shield=True)
    assert seen and all(m is not None and m.shape == (6,) for m in seen)
