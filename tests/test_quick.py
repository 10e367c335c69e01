"""Quick mode (HIGHWAY_LC_QUICK): caps what the CLI reads, says so in one line, changes nothing when off."""

from __future__ import annotations

import argparse

import pytest

from highway_lc import quick
from highway_lc.cli import build_parser
from highway_lc.experiments.campaigns.spec import load_spec


def parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


def test_off_changes_nothing(monkeypatch, capsys) -> None:
    monkeypatch.delenv(quick.ENV_VAR, raising=False)
    args = quick.apply(parse("evaluate", "--policy", "ttc", "--episodes", "500"))
    assert args.episodes == 500 and capsys.readouterr().err == ""
    monkeypatch.setenv(quick.ENV_VAR, "0")
    assert quick.apply(parse("train", "--timesteps", "9000")).timesteps == 9000


def test_on_caps_evaluate_and_says_so_once(monkeypatch, capsys) -> None:
    monkeypatch.setenv(quick.ENV_VAR, "1")
    args = quick.apply(parse("evaluate", "--policy", "ttc", "--episodes", "500"))
    assert args.episodes == quick.CAPS["episodes"]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "episodes 500 -> 2" in err[0]
    assert quick.apply(parse("evaluate", "--policy", "ttc", "--episodes", "1")).episodes == 1  # smaller stays


def test_on_caps_training_and_keeps_the_users_sets(monkeypatch) -> None:
    monkeypatch.setenv(quick.ENV_VAR, "1")
    args = quick.apply(parse("train", "--set", "n_steps=32"))
    assert args.timesteps == quick.CAPS["timesteps"] and args.n_envs == quick.CAPS["n_envs"]
    assert "n_steps=32" in args.set and "n_steps=128" not in args.set and "eval_episodes=1" in args.set


def test_on_shrinks_an_experiment_spec(monkeypatch) -> None:
    monkeypatch.setenv(quick.ENV_VAR, "1")
    full = load_spec("configs/experiments/small.yaml")
    spec = quick.cap_spec(load_spec("configs/experiments/small.yaml"))
    assert len(full.levels) > 1 and list(spec.levels.items()) == list(full.levels.items())[:1]
    assert quick.cap_spec(load_spec("configs/experiments/small.yaml"), ["hard"]).levels == full.levels  # --levels
    assert spec.timesteps <= quick.CAPS["timesteps"]
    assert all(len(group["seeds"]) == 1 for group in spec.groups.values())
    assert max(e.episodes for e in (spec.validation, spec.test, *spec.reference)) <= quick.CAPS["episodes"]


@pytest.mark.parametrize("value", ["", "0"])
def test_enabled_only_when_set(monkeypatch, value: str) -> None:
    monkeypatch.setenv(quick.ENV_VAR, value)
    assert not quick.enabled()


def test_on_shortens_the_default_episode_only(monkeypatch, capsys) -> None:
    from highway_lc.config import default_config
    from highway_lc.envs.env import ExitLaneChangeEnv

    nominal = default_config()["duration"]
    monkeypatch.setenv(quick.ENV_VAR, "1")
    assert default_config()["duration"] == quick.ENV_DEFAULTS["duration"] < nominal
    env = ExitLaneChangeEnv()
    assert env.config["duration"] == quick.ENV_DEFAULTS["duration"]
    env.configure({"duration": 50.0})  # a config that gives the key keeps its value
    assert env.config["duration"] == 50.0
    quick.apply(parse("evaluate", "--policy", "ttc"))
    assert "env duration default -> 20" in capsys.readouterr().err
    monkeypatch.setenv(quick.ENV_VAR, "0")
    assert default_config()["duration"] == nominal
