"""Smoke tests of the example scripts: each runs to completion with tiny settings on a tiny scenario."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: A 300 m road with sparse traffic and one simulation step per decision: fast.
TINY_ENV = (
    "{traffic_density: 5.0, onramp_flow: 0.0, upstream_flow: 0.0, distance_to_exit: 300.0, onramp_position: 0.0, "
    "onramp_length: 40.0, duration: 30.0, simulation_frequency: 2, policy_frequency: 2}"
)


def run(script: str, *args: str, cwd: Path) -> str:
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args], cwd=cwd, capture_output=True, text=True, timeout=240
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("examples")
    out = tmp / "model.zip"
    stdout = run(
        "train_sb3.py",
        "--timesteps",
        "128",
        "--n-envs",
        "2",
        "--n-steps",
        "64",
        "--env",
        TINY_ENV,
        "--out",
        str(out),
        cwd=tmp,
    )
    assert "saved" in stdout and out.is_file()
    return out


def test_train_sb3(model_file):
    from stable_baselines3 import PPO

    assert PPO.load(model_file, device="cpu").num_timesteps == 128


def test_evaluate_model(model_file, tmp_path):
    stdout = run("evaluate_model.py", str(model_file), "--episodes", "2", "--env", TINY_ENV, cwd=tmp_path)
    assert "seed 20000000" in stdout and "success rate" in stdout and "collision rate" in stdout


def test_render_gif(model_file, tmp_path):
    import imageio.v2 as imageio

    gif = tmp_path / "episode.gif"
    stdout = run(
        "render_gif.py",
        "--policy",
        str(model_file),
        "--out",
        str(gif),
        "--env",
        TINY_ENV,
        "--max-seconds",
        "2",
        cwd=tmp_path,
    )
    assert "wrote" in stdout
    frames = imageio.mimread(gif)
    assert len(frames) >= 2 and np.mean(frames[0]) > 10  # drawn, not black
