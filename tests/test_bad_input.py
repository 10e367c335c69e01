"""Bad input never ends in a traceback, outputs never overwrite inputs, interrupted evaluations keep their episodes.

One test per case of issue 16 (items 2, 4, 5, 6 on the evaluation side); each failed before its fix.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from highway_lc import SafetyShield
from highway_lc import config as schema
from highway_lc.cli import json_text, main
from highway_lc.envs.env import brakable_speed
from highway_lc.experiments.training import MAX_ROLLOUT_SAMPLES, TrainConfigError, config_from_dict, parse_override

QUICK = {"traffic_density": 10.0, "onramp_flow": 200.0, "duration": 10.0}
FLOAT_KEYS = [name for name, key in schema.ALL_KEYS.items() if float in key.kind]


def error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.fixture
def quick_config(tmp_path) -> str:
    path = tmp_path / "quick.yaml"
    path.write_text(yaml.safe_dump({"env": QUICK}))
    return str(path)


# --- config values (item 4, 5)
@pytest.mark.parametrize("name", FLOAT_KEYS)
@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan])
def test_non_finite_numbers_are_refused_for_every_float_key(name, value):
    with pytest.raises(ValueError, match=f"config key '{name}' = {value!r} is not a finite number"):
        schema.validate_config({**schema.default_config(), name: value})


@pytest.mark.parametrize("name", ["comfort_lateral_weight", "time_weight", "near_collision_weight"])
def test_reward_weights_are_bounded(name):
    with pytest.raises(ValueError, match=f"'{name}' = 1e\\+300 is out of range"):
        schema.validate_config({**schema.default_config(), name: 1e300})
    with pytest.raises(ValueError, match="'collision_reward' = -1e\\+300 is out of range"):
        schema.validate_config({**schema.default_config(), "collision_reward": -1e300})


def test_numpy_scalars_are_accepted_and_stored_as_python_numbers():
    config = {
        "lanes_count": np.int64(4),
        "traffic_density": np.float32(10.0),
        "terminate_on_success": np.bool_(True),
        "centering_position": [np.float64(0.4), np.float32(0.5)],
    }
    env = gym.make("highway_lc:exit-lane-change-v0", config=config)
    env.reset(seed=0)
    stored = env.unwrapped.config
    assert type(stored["lanes_count"]) is int and stored["lanes_count"] == 4
    assert type(stored["traffic_density"]) is float and type(stored["terminate_on_success"]) is bool
    assert [type(c) for c in stored["centering_position"]] == [float, float]
    env.close()


@pytest.mark.parametrize(
    "override, message",
    [
        ({1: 2}, "config key 1 must be a string"),
        ({"centering_position": ["a", "b"]}, "'centering_position' must be a pair"),
        ({"centering_position": [0.5]}, "'centering_position' must be a pair"),
        ({"centering_position": [1.5, 0.5]}, "'centering_position' must be a pair"),
        ({"centering_position": [math.nan, 0.5]}, "'centering_position' must be a pair"),
        ({"other_vehicles_type": "no.such.Class"}, "'other_vehicles_type' = 'no.such.Class'"),
    ],
)
def test_bad_values_name_their_key(override, message):
    with pytest.raises(ValueError, match=message):
        gym.make("highway_lc:exit-lane-change-v0", config=override)


def test_a_fast_initial_speed_gives_a_feasible_scene():
    # 45 m/s used to crash the ego into its leader within 15 decisions on 10 of 10 seeds.
    crashed = 0
    env = gym.make("highway_lc:exit-lane-change-v0", config={"ego_initial_speed": 45.0})
    for seed in range(10):
        env.reset(seed=seed)
        for _ in range(15):
            _, _, terminated, truncated, info = env.step(0)
            if terminated or truncated:
                break
        crashed += info["crashed"]
    env.close()
    assert crashed == 0
    # The cap only acts near a leader: far from one, the ego starts at the speed asked for.
    assert brakable_speed(1000.0, 20.0, 4.5) > 45.0
    assert brakable_speed(10.0, 20.0, 4.5) == pytest.approx(20.0)


# --- YAML as a user writes it (item 5)
def test_yaml_numbers_are_read_as_written():
    assert schema.load_yaml("a: 3e-4\nb: 1e5\nc: -.inf\nd: 1_000\ne: 0.5\nf: '3e-4'") == {
        "a": 3e-4,
        "b": 1e5,
        "c": -math.inf,
        "d": 1000,
        "e": 0.5,
        "f": "3e-4",
    }
    assert parse_override("learning_rate=3e-4") == {"learning_rate": 3e-4}
    assert config_from_dict(parse_override("learning_rate=3e-4")).learning_rate == 3e-4


def test_yaml_errors_are_one_line_naming_file_and_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("traffic_density: 10\nlanes_count: [3,\nduration: 20\n")
    assert main(["evaluate", "--policy", "keep", "--config", str(bad), "--episodes", "1"]) == 2
    line = error_line(capsys)
    assert str(bad) in line and "is not valid YAML (line 4" in line
    latin = tmp_path / "latin.yaml"
    latin.write_bytes("duration: 20 # \xe9t\xe9\n".encode("latin-1"))
    assert main(["evaluate", "--policy", "keep", "--config", str(latin), "--episodes", "1"]) == 2
    line = error_line(capsys)
    assert str(latin) in line and "is not UTF-8" in line


def test_integer_yaml_key_is_one_line(tmp_path, capsys):
    path = tmp_path / "int.yaml"
    path.write_text("1: 2\n")
    assert main(["evaluate", "--policy", "keep", "--config", str(path), "--episodes", "1"]) == 2
    assert "config key 1 must be a string" in error_line(capsys)


# --- training keys (item 4: the schema's finiteness and memory bounds)
@pytest.mark.parametrize(
    "override, message",
    [
        ({"ent_coef": math.inf}, "'ent_coef' = inf is not a finite number"),
        ({"vf_coef": math.inf}, "'vf_coef' = inf is not a finite number"),
        ({"max_grad_norm": -math.inf}, "'max_grad_norm' = -inf is not a finite number"),
        ({"shield_penalty": -math.inf}, "'shield_penalty' = -inf is not a finite number"),
        ({"n_steps": 10**10}, "'n_steps' = 10000000000 is out of range"),
        ({"batch_size": 10**10}, "'batch_size' = 10000000000 is out of range"),
        ({"n_epochs": 10**9}, "'n_epochs' = 1000000000 is out of range"),
        ({"n_steps": MAX_ROLLOUT_SAMPLES // 2, "n_envs": 4}, "'n_steps' \\* 'n_envs'"),
        ({"env": {"time_weight": math.inf}}, "env: config key 'time_weight' = inf is not a finite number"),
    ],
)
def test_training_keys_are_finite_and_bounded(override, message):
    with pytest.raises(TrainConfigError, match=message):
        config_from_dict(override)


# --- command line (items 2, 4, 5)
@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--policy", "keep", "--seed", "-5"], "--seed must be in [0,"),
        (["run", "--seed", "-5"], "--seed must be in [0,"),
        (["evaluate", "--policy", "keep", "--episodes", "10000000"], "--episodes must be in [1, 1,000,000]"),
        (["evaluate", "--policy", "keep", "--jobs", "100000"], "--jobs must be in [0, 256]"),
        (
            ["render", "--policy", "keep", "--out", "x.gif", "--max-seconds", "nan"],
            "--max-seconds must be a finite number",
        ),
        (["sweep-baseline", "gap", "--thresholds", "inf"], "threshold must be a finite number"),
    ],
)
def test_bad_cli_numbers_are_one_line(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in error_line(capsys)


@pytest.mark.parametrize("target", ["model", "config"])
def test_evaluate_never_overwrites_its_inputs(target, tmp_path, quick_config, capsys):
    model = tmp_path / "m.zip"
    model.write_bytes(b"not really a model")
    out = model if target == "model" else Path(quick_config)
    before = out.read_bytes()
    argv = [
        "evaluate",
        "--policy",
        str(model) if target == "model" else "keep",
        "--config",
        quick_config,
        "--episodes",
        "1",
        "--json",
        str(out),
    ]
    assert main(argv) == 2
    assert "it would be overwritten" in error_line(capsys)
    assert out.read_bytes() == before


def test_compare_and_sweep_never_overwrite_their_inputs(tmp_path, quick_config, capsys):
    saved = tmp_path / "results.json"
    saved.write_text("{}")
    assert main(["compare", "--from-json", str(saved), "--out", str(tmp_path)]) == 2
    assert "results.json is the input file" in error_line(capsys)
    assert saved.read_text() == "{}"
    assert main(["sweep-baseline", "gap", "--thresholds", "10", "--config", quick_config, "--json", quick_config]) == 2
    assert "is the --config file" in error_line(capsys)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_failed_json_write_keeps_the_results(quick_config, capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # re-read TMPDIR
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
                "--no-progress",
                "--json",
                "/dev/full",
            ]
        )
        == 2
    )
    line = error_line(capsys)
    assert not Path("/dev/full.partial.jsonl").exists()  # no episode log next to a device
    assert "cannot write /dev/full (no space left on device); the results are saved in" in line
    fallback = Path(line.rsplit(" ", 1)[1])
    assert fallback.parent == tmp_path and json.loads(fallback.read_text())["episodes"] == 1


def test_json_output_is_strict():
    text = json_text({"a": math.nan, "b": [math.inf, 1.5], "c": np.float32(2.5), "d": np.int64(3)})
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}")) == {
        "a": None,
        "b": [None, 1.5],
        "c": 2.5,
        "d": 3,
    }


# --- Ctrl-C and lifecycle (item 6)
def test_ctrl_c_writes_the_finished_episodes(tmp_path, quick_config, capsys, monkeypatch):
    import highway_lc.experiments.evaluation.rollouts as rollouts  # where the episodes are run

    calls = []
    real = rollouts.run_episode

    def interrupted_third(env, policy, seed):
        calls.append(seed)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(env, policy, seed)

    monkeypatch.setattr(rollouts, "run_episode", interrupted_third)
    out = tmp_path / "part.json"
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "keep",
                "--config",
                quick_config,
                "--episodes",
                "5",
                "--no-progress",
                "--json",
                str(out),
            ]
        )
        == 130
    )
    assert "interrupted after 2 of 5 episodes: writing those" in capsys.readouterr().err
    data = json.loads(out.read_text())
    assert data["interrupted"] and data["episodes"] == 2 and data["episodes_planned"] == 5
    assert [e["seed"] for e in data["per_episode"]] == calls[:2]


@pytest.mark.slow(
    reason="a parallel evaluation in real processes, interrupted by SIGINT (about a minute); "
    "the serial Ctrl-C paths are fast tests"
)
def test_ctrl_c_stops_a_parallel_evaluation_promptly(tmp_path, quick_config):
    out = tmp_path / "part.json"
    command = [
        sys.executable,
        "-m",
        "highway_lc.cli",
        "evaluate",
        "--policy",
        "keep",
        "--config",
        quick_config,
        "--episodes",
        "400",
        "--jobs",
        "2",
        "--json",
        str(out),
    ]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err = []
    reader = threading.Thread(target=lambda: err.extend(iter(lambda: process.stderr.read(1), "")), daemon=True)
    reader.start()
    deadline = time.monotonic() + 300
    while "| 3/400" not in "".join(err):  # the progress bar: 3 episodes finished
        assert time.monotonic() < deadline and process.poll() is None, "".join(err)
        time.sleep(0.1)
    start = time.monotonic()
    process.send_signal(signal.SIGINT)
    process.wait(60)
    assert time.monotonic() - start < 10, "Ctrl-C took too long"
    assert process.returncode == 130
    data = json.loads(out.read_text())
    assert data["interrupted"] and 3 <= data["episodes"] < 400 and len(data["per_episode"]) == data["episodes"]


def test_shield_masks_need_a_reset():
    shield = SafetyShield(gym.make("highway_lc:exit-lane-change-light-v0"))
    with pytest.raises(RuntimeError, match=r"action_masks\(\) needs a scene: call reset\(\) first"):
        shield.action_masks()
    shield.reset(seed=0)
    assert shield.action_masks().any()
    shield.close()


def test_sumo_step_after_close_is_a_clear_error():
    pytest.importorskip("libsumo")
    env = gym.make("highway_lc:exit-lane-change-sumo-v0", config=QUICK)
    env.reset(seed=0)
    env.step(0)
    env.close()
    with pytest.raises(RuntimeError, match="closed, or never reset"):
        env.step(0)
