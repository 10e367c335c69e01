"""The difficulty ladder (``configs/levels/``) and ``sweep-baseline --backend batched``, which tunes the rules on it."""

from __future__ import annotations

import json

import pytest
import yaml
from test_cli import error_line  # (the tests directory is on sys.path)

from highway_lc.cli import load_env_config, main
from highway_lc.config import resolve_config_path, validate_overrides

#: Default density, 10 s episodes: dense traffic, short runs (as tests/test_batched_cli.py).
SHORT = {"duration": 10.0}


@pytest.fixture
def short_config(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump({"env": SHORT}))
    return str(path)


def sweep(argv: list[str], out) -> dict:
    assert main(["sweep-baseline", *argv, "--no-progress", "--json", str(out)]) == 0
    return json.loads(out.read_text())


# ------------------------------------------------------------------------------------------ sweep-baseline --backend
def test_batched_sweep_default_path(tmp_path, capsys):
    """As a user types it: the default scenario (whole 100 s episodes), the default first seed."""
    data = sweep(["ttc", "--thresholds", "2", "4", "--backend", "batched", "--episodes", "3"], tmp_path / "s.json")
    printed = capsys.readouterr().out
    assert "best threshold:" in printed and "(best)" in printed
    assert data["backend"] == "batched" and set(data["thresholds"]) == {"2.0", "4.0"}
    for metrics in data["thresholds"].values():
        assert metrics["backend"] == "batched" and metrics["num_envs"] == 3
        assert [e["seed"] for e in metrics["per_episode"]] == [20_000_000, 20_000_001, 20_000_002]
        assert all(e["decisions"] > 20 for e in metrics["per_episode"])  # whole episodes


@pytest.mark.parametrize("rule, thresholds", [("ttc", ["1", "3"]), ("gap", ["5", "20"])])
def test_batched_sweep_equals_the_highway_env_sweep(tmp_path, short_config, rule, thresholds):
    """Per threshold, the same episodes: outcomes equal, returns within 1e-6 (the kernels' float tolerance)."""
    argv = [rule, "--thresholds", *thresholds, "--config", short_config, "--episodes", "4", "--seed", "30000000"]
    batched = sweep([*argv, "--backend", "batched", "--num-envs", "3"], tmp_path / "b.json")
    reference = sweep(argv, tmp_path / "h.json")
    assert reference["backend"] == "highway-env" and batched["backend"] == "batched"
    assert batched["best_threshold"] == reference["best_threshold"]
    assert set(batched["thresholds"]) == set(reference["thresholds"]) == {f"{float(t)}" for t in thresholds}
    outcomes = set()
    for t, expected in reference["thresholds"].items():
        got = batched["thresholds"][t]
        for key in ("success_rate", "collision_rate", "episodes"):
            assert got[key] == expected[key], (t, key)
        assert got["average_return"] == pytest.approx(expected["average_return"], abs=1e-6)
        for b, h in zip(got["per_episode"], expected["per_episode"], strict=True):
            for key in ("seed", "success", "collision", "decisions", "aborts"):
                assert b[key] == h[key], (t, key, b["seed"])
            assert b["episode_return"] == pytest.approx(h["episode_return"], abs=1e-6)
            outcomes.add((b["success"], b["aborts"] > 0))
    assert len(outcomes) > 1  # the thresholds and seeds do not all play out alike


def test_batched_sweep_refuses_jobs_and_num_envs_without_batched(capsys):
    base = ["sweep-baseline", "ttc", "--thresholds", "2", "--episodes", "2", "--no-progress"]
    assert main([*base, "--backend", "batched", "--jobs", "2"]) == 2
    assert "--jobs must be 1 with the batched backend" in error_line(capsys)
    assert main([*base, "--num-envs", "4"]) == 2
    assert "--num-envs is an option of the batched backend only" in error_line(capsys)
    assert main([*base, "--backend", "batched", "--num-envs", "0"]) == 2
    assert "--num-envs must be in [1, 4096], got 0" in error_line(capsys)


# ------------------------------------------------------------------------------------------ the levels
LEVEL_FILES = sorted(p.stem for p in resolve_config_path("configs/levels/default.yaml").parent.glob("*.yaml"))


@pytest.mark.parametrize("level", LEVEL_FILES)
def test_every_level_loads_validates_and_says_why_it_is_hard(level):
    path = resolve_config_path(f"configs/levels/{level}.yaml")
    header = [line for line in path.read_text().splitlines() if line.startswith("#")]
    assert header and f'level "{level}"' in header[0], "the header comment names the level"
    config = load_env_config(str(path))
    for backend in ("highway-env", "batched"):  # tuned on batched, checked on highway-env
        validate_overrides(config, backend)
