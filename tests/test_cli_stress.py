"""``highway-lc stress`` end to end in quick mode, its ladders, and its one-line refusals."""

from __future__ import annotations

import json

import pytest
import yaml

from highway_lc import config as schema
from highway_lc.cli import main
from highway_lc.envs.backend_config import validate_overrides
from highway_lc.experiments.stress.ladders import AXES, default_axes, ladder_table_markdown
from highway_lc.experiments.stress.runner import ego_at_fault

SHORT = {"traffic_density": 10.0, "onramp_flow": 200.0, "duration": 10.0}


@pytest.fixture
def short_config(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump({"env": SHORT}))
    return str(path)


def test_every_ladder_has_four_levels_from_nominal_and_valid_overrides():
    for axis in AXES.values():
        assert len(axis.levels) >= 4 and len(axis.values) == len(axis.levels), axis.name
        assert axis.levels[0] == {}, axis.name  # level 0: the nominal scenario
        for level in axis.levels[1:]:
            assert level and validate_overrides(level, axis.backends[0]) == level
        keys = schema.ALL_KEYS | {"sumo_car_follow_model": None}
        assert axis.parameter in keys
    assert ladder_table_markdown().count("\n") == len(AXES) + 1


def test_at_fault_reads_the_record_or_counts_every_collision():
    assert ego_at_fault({"collision": True}) and not ego_at_fault({"collision": False})
    assert not ego_at_fault({"collision": True, "ego_at_fault": False})


def test_stress_end_to_end_and_resume(tmp_path, short_config, capsys, monkeypatch):
    monkeypatch.setenv("HIGHWAY_LC_QUICK", "1")
    out = tmp_path / "stress"
    argv = ["stress", "--policies", "ttc", "--axes", "actuation_delay", "obs_noise", "--levels", "0", "2"]
    argv += ["--config", short_config, "--out", str(out), "--no-progress"]
    assert main([*argv, "--episodes", "1", "--dry-run"]) == 0  # the plan, and nothing run
    assert "3 cells" in capsys.readouterr().out and not (out / "cells").exists()
    assert main([*argv, "--episodes", "1"]) == 0
    captured = capsys.readouterr()
    assert "ran 3 episodes" in captured.out  # the nominal cell once for both axes, + 2 levels
    assert "3 cells" in captured.err and "0 finished, up to 3 episodes to run" in captured.err
    assert main(argv) == 0  # 2 episodes (quick mode's cap): each cell keeps its first and runs the second
    assert "ran 3 episodes" in capsys.readouterr().out
    for name in ("results.json", "stress.md", "stress.png"):
        assert (out / name).stat().st_size > 0
    table = (out / "stress.md").read_text()
    assert "## actuation_delay" in table and "| 2: 2 |" in table and "| 2: 1 |" in table
    data = json.loads((out / "results.json").read_text())
    cell = data["results"]["obs_noise"][1]["policies"]["ttc(3)"]
    assert cell["episodes"] == 2 and set(cell) >= {"success", "collision", "ego_at_fault"}
    cells = sorted((out / "cells").rglob("*.json"))
    assert len(cells) == 3 and not list((out / "cells").rglob("*.partial.jsonl"))
    mtimes = [path.stat().st_mtime_ns for path in cells]
    assert main([*argv, "--dry-run"]) == 0
    assert "3 finished, up to 0 episodes" in capsys.readouterr().out
    assert main(argv) == 0  # finished cells are read, not run again
    assert "ran 0 episodes" in capsys.readouterr().out
    assert [path.stat().st_mtime_ns for path in cells] == mtimes


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--levels", "9"], "--levels 9: axis actuation_delay has levels 0 to 3"),
        (["--seed", "5"], "training seed"),
        (["--axes", "sumo_car_follow"], "runs on --backend sumo"),
        (["--policies", "nosuchpolicy"], "nosuchpolicy"),
    ],
)
def test_bad_input_is_one_line(extra, message, tmp_path, capsys):
    argv = ["stress", "--policies", "ttc", "--axes", "actuation_delay", "--out", str(tmp_path / "o"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize(
    "entry, parsed",
    [
        ("pretrained+worst-case", ("pretrained", None, "worst-case")),
        ("ttc:3+shield", ("ttc", 3.0, True)),
        ("gap:5", ("gap", 5.0, False)),
    ],
)
def test_policy_entries_name_their_shield(entry, parsed):
    from highway_lc.experiments.comparisons.comparison import parse_policy_entry

    assert parse_policy_entry(entry) == parsed


def test_stress_on_the_batched_backend_runs_its_axes_only(tmp_path, short_config, capsys, monkeypatch):
    monkeypatch.setenv("HIGHWAY_LC_QUICK", "1")
    out = tmp_path / "stress"
    argv = ["stress", "--backend", "batched", "--policies", "ttc", "pretrained+shield", "--levels", "0", "3"]
    argv += ["--config", short_config, "--out", str(out), "--no-progress", "--episodes", "2"]
    assert main(argv) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["backend"] == "batched" and set(data["results"]) == set(default_axes("batched"))
    assert {"density", "speed_spread"} <= set(data["results"])
    cell = data["results"]["density"][1]["policies"]["ttc(3)"]
    assert cell["episodes"] == 2 and data["results"]["density"][1]["value"] == 43.75
    assert "every collision counts (an upper bound)" in (out / "stress.md").read_text()
    capsys.readouterr()
    assert main([*argv[:-2], "--axes", "obs_noise", "--out", str(tmp_path / "x")]) == 2
    assert "runs on --backend highway-env or sumo, not batched" in capsys.readouterr().err
