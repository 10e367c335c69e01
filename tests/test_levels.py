"""The difficulty ladder (``configs/levels/``) and ``sweep-baseline --backend batched``, which tunes the rules on it."""

from __future__ import annotations

import json

import pytest
from test_cli import error_line  # (the tests directory is on sys.path)

from highway_lc.cli import load_env_config, main
from highway_lc.config import resolve_config_path
from highway_lc.envs.backend_config import validate_overrides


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


# ------------------------------------------------------------------------------------------ the ladder's table
def test_ladder_table_reads_the_levels_results(tmp_path, short_config, capsys):
    """The files scripts/levels.sh writes (here: 3 short batched episodes), summarised with missed exits."""
    from highway_lc.experiments.comparisons import levels

    level = tmp_path / "short"
    run = ["--config", short_config, "--episodes", "3", "--seed", "30000000", "--backend", "batched", "--no-progress"]
    assert (
        main(["compare", "--policies", "keep", "change", "change+shield", *run, "--out", str(level / "references")])
        == 0
    )
    sweep(["ttc", "--thresholds", "1", "3", *run[:-1]], level / "ttc.json")
    sweep(["gap", "--thresholds", "5", "30", *run[:-1]], level / "gap.json")
    capsys.readouterr()
    summary = levels.level_summary(level)
    assert summary["episodes"] == 3 and summary["backend"] == "batched" and set(summary["best"]) == {"ttc", "gap"}
    assert set(summary["policies"]) == {"keep", "change", "change+shield", "ttc(1)", "ttc(3)", "gap(5)", "gap(30)"}
    for shares in summary["policies"].values():  # every episode ends one of three ways
        assert shares["success"] + shares["collision"] + shares["missed_exit"] == pytest.approx(100.0)
    assert summary["policies"]["keep"]["missed_exit"] == 100.0  # keep never changes: it always misses the exit
    best_single = max(p["success"] for p in summary["policies"].values())
    assert best_single <= summary["solved_by_any"] and summary["solved_by_rule"] <= summary["solved_by_any"]

    assert levels.main([str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("| level |") and "| short | 3 |" in printed
    assert (tmp_path / "ladder.md").read_text() == printed
    assert json.loads((tmp_path / "ladder.json").read_text())["short"]["best"] == summary["best"]
    (level / "gap.json").unlink()
    assert levels.main([str(tmp_path)]) == 2
    assert "evaluation file not found" in capsys.readouterr().err
