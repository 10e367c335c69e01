"""The ``highway-lc`` CLI: evaluate, compare, sweep-baseline, render; bad input gives one line and exit 2."""

from __future__ import annotations

import json
import sys
from itertools import pairwise

import imageio.v2 as imageio
import numpy as np
import pytest
import yaml

from highway_lc.cli import main
from highway_lc.experiments.comparisons.comparison import parse_policy_entry
from highway_lc.policies.loading import EvaluationError

QUICK = {"traffic_density": 10.0, "onramp_flow": 200.0, "duration": 10.0, "fast_simulation": True}


@pytest.fixture
def quick_config(tmp_path):
    path = tmp_path / "quick.yaml"
    path.write_text(yaml.safe_dump({"env": QUICK}))
    return str(path)


def error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_evaluate_writes_json(tmp_path, quick_config, capsys):
    out = tmp_path / "sub" / "gap.json"
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "gap",
                "--threshold",
                "12",
                "--config",
                quick_config,
                "--episodes",
                "2",
                "--seed",
                "5",
                "--json",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "success rate" in printed and "gap(12)" in printed
    data = json.loads(out.read_text())
    assert data["episodes"] == 2 and data["seed"] == 5 and data["policy"] == "gap(12)"
    for key in (
        "success_rate",
        "collision_rate",
        "average_return",
        "success_rate_ci95",
        "collision_rate_ci95",
        "mean_episode_time",
        "shield_intervention_rate",
        "reward_components",
    ):
        assert key in data
    assert set(data["reward_components"]) == {"comfort", "efficiency", "safety"}


def test_evaluate_with_shield(quick_config, capsys):
    assert (
        main(
            ["evaluate", "--policy", "change", "--shield", "--config", quick_config, "--episodes", "1", "--no-progress"]
        )
        == 0
    )
    assert "change+shield" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--policy", "nope"], "unknown policy 'nope'"),
        (["evaluate", "--policy", "gap", "--episodes", "0"], "--episodes must be in [1,"),
        (["evaluate", "--policy", "gap", "--episodes", "-3"], "--episodes must be in [1,"),
        (["evaluate", "--policy", "gap", "--jobs", "-1"], "--jobs must be in [0,"),
        (["evaluate", "--policy", "missing.zip"], "model file not found"),
        (["evaluate", "--policy", "gap", "--threshold", "-1"], "threshold must be"),
        (["evaluate", "--policy", "gap", "--config", "missing.yaml"], "config file not found"),
        (["render", "--policy", "gap", "--out", "x.mp4"], "must be a .gif"),
        (["render", "--policy", "gap", "--out", "x.gif", "--max-seconds", "0"], "--max-seconds"),
        (["compare", "--policies", "gap:abc", "--out", "cmp"], "bad threshold"),
        (["compare", "--policies", "gap", "gap", "--out", "cmp"], "listed twice"),
        (["sweep-baseline", "ttc", "--thresholds", "2", "-1", "--episodes", "1"], "threshold must be"),
    ],
)
def test_bad_input_is_one_line(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    line = error_line(capsys)
    assert line.startswith("highway-lc: error:") and message in line


def test_pretrained_missing(monkeypatch, capsys, tmp_path):
    import highway_lc.policies.loading as loading  # where resolve_policy looks it up

    monkeypatch.setattr(loading, "PRETRAINED_MODEL", tmp_path / "safe_ppo.zip")
    assert main(["evaluate", "--policy", "pretrained", "--episodes", "1"]) == 2
    assert "no pretrained model" in error_line(capsys)


def test_incompatible_and_corrupt_models(tmp_path, capsys):
    from test_evaluation import save_ppo

    bad_spaces = save_ppo(tmp_path / "cartpole_like.zip", obs_size=4, n_actions=2)
    assert main(["evaluate", "--policy", bad_spaces, "--episodes", "1"]) == 2
    assert "shape" in error_line(capsys)
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    assert main(["evaluate", "--policy", str(corrupt), "--episodes", "1"]) == 2
    assert "Stable-Baselines3" in error_line(capsys)


def test_unwritable_outputs_fail_before_running(tmp_path, capsys, monkeypatch):
    import highway_lc.experiments.comparisons.comparison as comparison
    import highway_lc.experiments.evaluation.rollouts as evaluation

    def must_not_run(*args, **kwargs):
        raise AssertionError("episodes ran before the output path was checked")

    monkeypatch.setattr(evaluation, "evaluate_policy", must_not_run)
    monkeypatch.setattr(comparison, "evaluate_policy", must_not_run)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    assert main(["evaluate", "--policy", "gap", "--json", str(a_file / "out.json")]) == 2
    assert "not a directory" in error_line(capsys)
    assert main(["evaluate", "--policy", "gap", "--json", str(tmp_path)]) == 2
    assert "is a directory" in error_line(capsys)
    assert main(["compare", "--policies", "gap", "--out", str(a_file)]) == 2
    assert "cannot write to output directory" in error_line(capsys)
    assert main(["render", "--policy", "gap", "--out", str(a_file / "x.gif")]) == 2
    assert "not a directory" in error_line(capsys)


def test_parse_policy_entry():
    assert parse_policy_entry("gap") == ("gap", None, False)
    assert parse_policy_entry("ttc:2.5+shield") == ("ttc", 2.5, True)
    assert parse_policy_entry("pretrained+shield") == ("pretrained", None, True)
    assert parse_policy_entry("runs/model.zip") == ("runs/model.zip", None, False)
    with pytest.raises(EvaluationError, match="empty policy entry"):
        parse_policy_entry("+shield")
    with pytest.raises(EvaluationError, match="'x' is not a number"):
        parse_policy_entry("gap:x")


def test_compare_writes_table_two(tmp_path, quick_config, capsys):
    out = tmp_path / "table"
    argv = [
        "compare",
        "--policies",
        "gap:10",
        "keep",
        "--shield-for",
        "keep",
        "--config",
        quick_config,
        "--episodes",
        "1",
        "--seed",
        "2",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "| gap(10) |" in printed and "| keep+shield |" in printed
    assert (out / "table2.md").read_text().count("\n|") >= 3
    csv_lines = (out / "table2.csv").read_text().splitlines()
    assert csv_lines[0].startswith("policy,episodes,average_return") and len(csv_lines) == 3
    results = json.loads((out / "results.json").read_text())["results"]
    assert results["keep+shield"]["shield"] is True


def test_compare_from_saved_evaluations(tmp_path, quick_config, capsys):
    common = ["--config", quick_config, "--episodes", "1", "--seed", "2", "--no-progress"]
    for policy, name in (("gap", "a.json"), ("keep", "b.json")):
        assert main(["evaluate", "--policy", policy, *common, "--json", str(tmp_path / name)]) == 0
    assert main(["compare", "--policies", "gap:10", "keep", *common, "--out", str(tmp_path / "run")]) == 0
    assert (
        main(
            [
                "compare",
                "--from-json",
                str(tmp_path / "a.json"),
                str(tmp_path / "b.json"),
                "--out",
                str(tmp_path / "saved"),
            ]
        )
        == 0
    )
    capsys.readouterr()
    # The table from saved evaluations is the one a compare run of the same episodes writes.
    assert (tmp_path / "saved" / "table2.md").read_text() == (tmp_path / "run" / "table2.md").read_text()
    assert (tmp_path / "saved" / "table2.csv").read_text() == (tmp_path / "run" / "table2.csv").read_text()
    # Evaluations of other episodes do not mix.
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "keep",
                "--config",
                quick_config,
                "--episodes",
                "1",
                "--seed",
                "3",
                "--no-progress",
                "--json",
                str(tmp_path / "c.json"),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert (
        main(
            ["compare", "--from-json", str(tmp_path / "a.json"), str(tmp_path / "c.json"), "--out", str(tmp_path / "x")]
        )
        == 2
    )
    assert "different episodes: seed 3 != 2" in error_line(capsys)
    assert (
        main(
            ["compare", "--from-json", str(tmp_path / "a.json"), str(tmp_path / "a.json"), "--out", str(tmp_path / "x")]
        )
        == 2
    )
    assert "in two files" in error_line(capsys)
    (tmp_path / "bad.json").write_text("[1, 2]")
    assert main(["compare", "--from-json", str(tmp_path / "bad.json"), "--out", str(tmp_path / "x")]) == 2
    assert "not an evaluate --json file" in error_line(capsys)
    assert main(["compare", "--from-json", str(tmp_path / "nope.json"), "--out", str(tmp_path / "x")]) == 2
    assert "evaluation file not found" in error_line(capsys)


def test_sweep_baseline(tmp_path, quick_config, capsys):
    out = tmp_path / "sweep.json"
    assert (
        main(
            [
                "sweep-baseline",
                "gap",
                "--thresholds",
                "5",
                "20",
                "--config",
                quick_config,
                "--episodes",
                "1",
                "--json",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "best threshold:" in printed and "(best)" in printed
    data = json.loads(out.read_text())
    assert data["best_threshold"] in (5.0, 20.0) and set(data["thresholds"]) == {"5.0", "20.0"}


def test_render_gif(tmp_path, quick_config, capsys):
    out = tmp_path / "episode.gif"
    assert (
        main(
            [
                "render",
                "--policy",
                "ttc",
                "--shield",
                "--config",
                quick_config,
                "--seed",
                "1",
                "--out",
                str(out),
                "--max-seconds",
                "1.5",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 3 and summary["fps"] == 10
    frames = [np.asarray(f)[..., :3] for f in imageio.mimread(out)]
    assert len(frames) >= 10 and all(f.std() > 10 for f in frames)
    assert any(np.any(a != b) for a, b in pairwise(frames))


def test_cli_logging_shows_info_and_up_on_stderr_once(capsys):
    import logging

    from highway_lc.cli import configure_logging

    configure_logging()
    configure_logging()  # idempotent: one handler
    logging.getLogger("highway_lc.some.module").info("a note")
    logging.getLogger("highway_lc.some.module").debug("hidden")
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == "highway-lc: a note\n"


def test_messages_printed_once_when_a_library_adds_a_root_handler(tmp_path, capsys):
    """absl (imported by rliable) puts a handler on the root logger: the command's lines must not double."""
    import logging

    root_handler = logging.StreamHandler(sys.stderr)
    logging.getLogger().addHandler(root_handler)
    try:
        source = tmp_path / "keep.json"
        assert main(["evaluate", "--policy", "keep", "--episodes", "1", "--no-progress", "--json", str(source)]) == 0
        capsys.readouterr()
        assert main(["compare", "--from-json", str(source), "--out", str(tmp_path / "cmp")]) == 0
        err = capsys.readouterr().err
    finally:
        logging.getLogger().removeHandler(root_handler)
    wrote = [line for line in err.splitlines() if "table2.md" in line]
    assert wrote == [f"highway-lc: wrote {tmp_path / 'cmp' / 'table2.md'}"]


# ------------------------------------------------------------------------------ the shield's penalty at test
def _evaluate_json(tmp_path, name: str, *argv: str) -> dict:
    out = tmp_path / f"{name}.json"
    assert (
        main(["evaluate", "--episodes", "2", "--seed", str(SHIELDED_SEED), "--no-progress", "--json", str(out), *argv])
        == 0
    )
    return json.loads(out.read_text())


#: Episodes of ``change`` behind the shield on the quick scenario where the shield intervenes.
SHIELDED_SEED = 3


def test_evaluate_shield_penalty_enters_the_returns_and_the_json(tmp_path, quick_config, capsys):
    """R_p comes from --shield-penalty, else the --config file's shield_penalty, else train's default (-1)."""
    base = ["--policy", "change", "--shield", "--config", quick_config]
    default = _evaluate_json(tmp_path, "default", *base)
    asked = _evaluate_json(tmp_path, "asked", *base, "--shield-penalty", "-10")
    assert default["shield_penalty"] == -1.0 and asked["shield_penalty"] == -10.0
    assert "(penalty R_p = -10 each)" in capsys.readouterr().out
    interventions = [e["interventions"] for e in default["per_episode"]]
    assert sum(interventions) > 0 and interventions == [e["interventions"] for e in asked["per_episode"]]
    # the same actions; each one costs 9 more
    for a, b in zip(default["per_episode"], asked["per_episode"], strict=True):
        assert b["episode_return"] - a["episode_return"] == pytest.approx(-9.0 * a["interventions"], abs=1e-6)
        assert b["rewards"]["safety"] - a["rewards"]["safety"] == pytest.approx(-9.0 * a["interventions"], abs=1e-6)
    # A training config (env keys under env:, as a run's config.yaml) gives its shield_penalty; the flag wins.
    run_config = tmp_path / "run_config.yaml"
    run_config.write_text(yaml.safe_dump({"shield_penalty": -10.0, "n_steps": 64, "env": QUICK}))
    from_config = _evaluate_json(tmp_path, "from_config", "--policy", "change", "--shield", "--config", str(run_config))
    assert from_config["shield_penalty"] == -10.0 and from_config["average_return"] == asked["average_return"]
    flag = _evaluate_json(
        tmp_path, "flag", "--policy", "change", "--shield", "--config", str(run_config), "--shield-penalty", "-1"
    )
    assert flag["shield_penalty"] == -1.0 and flag["average_return"] == default["average_return"]


def test_evaluate_warns_when_the_model_was_trained_with_another_shield_penalty(
    tmp_path, quick_config, capsys, monkeypatch
):
    from highway_lc.policies.loading import PRETRAINED_MODEL

    run = tmp_path / "run"
    run.mkdir()
    (run / "final_model.zip").write_bytes(PRETRAINED_MODEL.read_bytes())
    (run / "config.yaml").write_text(yaml.safe_dump({"shield_penalty": -10.0, "env": {}}))
    model = str(run / "final_model.zip")
    argv = ["evaluate", "--policy", model, "--config", quick_config, "--episodes", "1", "--no-progress", "--shield"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert (
        f"{model} was trained with shield_penalty=-10" in err and "the shield at test uses -1 (train's default)" in err
    )
    assert main([*argv, "--shield-penalty", "-10"]) == 0
    assert "was trained with" not in capsys.readouterr().err
    # A policy name is no model file: a config.yaml in the working directory is not its training run.
    monkeypatch.chdir(run)
    assert main(["evaluate", "--policy", "change", *argv[3:]]) == 0
    assert "was trained with" not in capsys.readouterr().err


def test_compare_and_sweep_record_the_shield_penalty(tmp_path, quick_config):
    common = ["--config", quick_config, "--episodes", "1", "--seed", str(SHIELDED_SEED), "--no-progress"]
    out = tmp_path / "table"
    assert (
        main(["compare", "--policies", "change+shield", "keep", "--shield-penalty", "-3", "--out", str(out), *common])
        == 0
    )
    results = json.loads((out / "results.json").read_text())["results"]
    assert results["change+shield"]["shield_penalty"] == -3.0 and results["keep"]["shield_penalty"] is None
    sweep = tmp_path / "sweep.json"
    argv = ["sweep-baseline", "ttc", "--thresholds", "3", "--shield", "--shield-penalty", "-3", "--json", str(sweep)]
    assert main([*argv, *common]) == 0
    data = json.loads(sweep.read_text())
    assert data["shield_penalty"] == -3.0 and data["thresholds"]["3.0"]["shield_penalty"] == -3.0


@pytest.mark.parametrize(
    "argv, config, message",
    [
        (["--shield", "--shield-penalty", "1"], None, "--shield-penalty = 1.0 is out of range; allowed: [-1e+06, 0]"),
        (["--shield", "--shield-penalty", "nan"], None, "--shield-penalty = nan is not a finite number"),
        (["--shield", "--shield-penalty=-2e6"], None, "--shield-penalty = -2000000.0 is out of range"),
        (["--shield-penalty", "-5"], None, "--shield-penalty sets the penalty of the shield: give --shield"),
        (["--shield"], {"shield_penalty": "high", "env": {}}, "key 'shield_penalty' must be of type int/float"),
        (["--shield"], {"shield_penalty": 5, "env": {}}, "key 'shield_penalty' = 5 is out of range"),
    ],
)
def test_bad_shield_penalty_is_one_line(argv, config, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    if config is not None:
        (tmp_path / "train.yaml").write_text(yaml.safe_dump(config))
        argv = [*argv, "--config", "train.yaml"]
    assert main(["evaluate", "--policy", "change", "--episodes", "1", *argv]) == 2
    line = error_line(capsys)
    assert line.startswith("highway-lc: error:") and message in line, line


def test_compare_refuses_a_shield_penalty_without_a_shielded_policy(tmp_path, capsys):
    assert main(["compare", "--policies", "keep", "gap", "--shield-penalty", "-5", "--out", str(tmp_path / "t")]) == 2
    assert "give --shield (compare: NAME+shield)" in error_line(capsys)


def test_evaluate_policy_refuses_a_bad_shield_penalty():
    from highway_lc.experiments.evaluation.rollouts import evaluate_policy

    with pytest.raises(ValueError, match="shield_penalty = 0.5 is out of range"):
        evaluate_policy("keep", QUICK, episodes=1, shield=True, shield_penalty=0.5)
