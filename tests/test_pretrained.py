"""The shipped Safe PPO policy: it loads, fits the spaces and drives an episode."""

from pathlib import Path

import gymnasium as gym
import numpy as np

from highway_lc.experiments.evaluation.rollouts import evaluate_policy
from highway_lc.policies.loading import PRETRAINED_MODEL, resolve_policy


def test_shipped_model_loads_and_acts():
    assert PRETRAINED_MODEL.is_file()
    model = resolve_policy("pretrained")
    env = gym.make("highway_lc:exit-lane-change-light-v0")
    obs, _ = env.reset(seed=20_000_000)
    action, _ = model.predict(obs, deterministic=True)
    assert model.observation_space.shape == (21,) and model.action_space.n == 6
    assert 0 <= int(action) < 6
    batch, _ = model.predict(np.stack([obs, obs]), deterministic=True)
    assert batch.shape == (2,)


def test_shipped_model_behind_the_shield_completes_an_episode():
    metrics = evaluate_policy("pretrained", {"traffic_density": 10.0}, episodes=1, seed=20_000_001, shield=True)
    assert metrics["episodes"] == 1 and np.isfinite(metrics["average_return"])


def test_shipped_model_acts_as_recorded_on_fixed_observations():
    # tests/data/make_pretrained_actions.py recorded the shipped model's deterministic actions on 1,000 fixed
    # observations: loading (its pickle's class paths, the replaced schedules) must not change a single one.
    # The smallest gap between the best two logits over them is 0.003, far above float32 rounding between machines.

    recorded = np.load(Path(__file__).parent / "data" / "pretrained_actions.npz")
    assert recorded["observations"].shape == (1000, 21)
    assert len(np.unique(recorded["actions"])) >= 3  # the check covers more than the lane-keeping action
    actions, _ = resolve_policy("pretrained").predict(recorded["observations"], deterministic=True)
    mismatched = np.flatnonzero(actions != recorded["actions"])
    assert not len(mismatched), f"{len(mismatched)} of 1000 actions differ, first at {mismatched[:5]}"


def test_the_shipped_robust_model_is_the_one_its_stress_table_measured():
    """``pretrained-robust`` is the file results/stress/robust/ evaluated (the docs' robust table), byte for
    byte, and it drives an episode by that name on the command line."""
    from highway_lc.cli import main
    from highway_lc.policies.loading import model_file

    measured = Path(__file__).resolve().parent.parent / "results" / "stress" / "robust" / "safe_ppo_robust.zip"
    assert model_file("pretrained-robust").read_bytes() == measured.read_bytes()
    model = resolve_policy("pretrained-robust")
    assert model.observation_space.shape == (21,) and model.action_space.n == 6
    argv = ["evaluate", "--policy", "pretrained-robust", "--episodes", "1", "--seed", "20000001", "--no-progress"]
    assert main(argv) == 0
