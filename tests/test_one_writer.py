"""One writer per output, and inputs are never outputs (issue 28): real processes, real symlinks, and
what is on disk afterwards.

A second command writing an output another one is writing is refused (exit 2, naming the holder); a lock
left by a killed process is taken over; the shipped model, a model behind a symlink or an episode log's
symlink are never written through.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from cli_process import CLI, one_error_line, run_cli  # the tests directory is on sys.path
from test_training import TINY  # a training run of a few seconds

from highway_lc.experiments.seeds import FINAL_EVAL_SEED
from highway_lc.output_lock import OutputLock, lock_path
from highway_lc.outputs import file_sha256
from highway_lc.policies.loading import PRETRAINED_MODEL, SHIPPED_NAMES, model_file

QUICK = {"traffic_density": 10.0, "onramp_flow": 200.0, "duration": 10.0}


def start_holding(args: list[str], lock: Path, timeout: float = 300) -> subprocess.Popen:
    """Start a CLI process and return once it holds ``lock`` (its PID is recorded there)."""
    process = subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout
    while not (lock.is_file() and lock.read_text().startswith(f"{process.pid} ")):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the first process never took the lock"
        time.sleep(0.1)
    return process


@pytest.fixture
def quick_config(tmp_path) -> str:
    path = tmp_path / "quick.yaml"
    path.write_text(yaml.safe_dump({"env": QUICK}))
    return str(path)


# --- one writer per output
@pytest.mark.slow(
    reason="two real trainings racing for one --out (minutes); the fast tests race real evaluate processes"
)
def test_two_trains_into_one_out(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "run"
    first = start_holding(["train", "--config", str(config), "--out", str(out)], lock_path(out, True))
    second = run_cli("train", "--config", str(config), "--out", str(out))
    assert first.poll() is None, "the first run ended before the second was refused: the test proves nothing"
    line = one_error_line(second)
    assert f"--out {out} is in use by PID {first.pid} on {socket.gethostname()}" in line
    assert first.wait(600) == 0, first.communicate()
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]  # every line parses
    state = json.loads((out / "checkpoint.json").read_text())
    assert len(rows) == state["episodes"] > 0 and state["num_timesteps"] >= 256
    assert not (out / ".highway-lc.lock").exists()  # released cleanly: nothing left
    resumed = run_cli("train", "--resume", "--out", str(out), "--timesteps", "320", timeout=600)
    assert resumed.returncode == 0 and "stale" not in resumed.stderr, resumed.stderr


def test_two_evaluations_into_one_json(tmp_path, quick_config):
    out = tmp_path / "eval.json"
    common = ["--config", quick_config, "--json", str(out), "--no-progress"]
    first = start_holding(["evaluate", "--policy", "keep", "--episodes", "5000", *common], lock_path(out, False))
    second = run_cli("evaluate", "--policy", "ttc", "--episodes", "2", *common)
    assert first.poll() is None, "the first evaluation ended before the second was refused"
    assert f"--json {out} is in use by PID {first.pid}" in one_error_line(second)
    first.send_signal(signal.SIGINT)  # Ctrl-C: it writes its finished episodes, and releases the lock
    assert first.wait(120) == 130, first.communicate()
    data = json.loads(out.read_text())
    assert data["policy"] == "keep" and len(data["per_episode"]) == data["episodes"]
    log = out.with_name(out.name + ".partial.jsonl")
    identity, *episodes = [json.loads(line) for line in log.read_text().splitlines()]  # whole lines only
    assert identity["evaluation"]["policy"] == "keep" and len(episodes) == data["episodes"]
    after = run_cli("evaluate", "--policy", "ttc", "--episodes", "2", *common)  # the lock went with Ctrl-C
    assert after.returncode == 0 and "stale" not in after.stderr, after.stderr
    data = json.loads(out.read_text())
    seeds = [e["seed"] for e in data["per_episode"]]
    assert data["policy"] == "ttc(3)" and seeds == [FINAL_EVAL_SEED, FINAL_EVAL_SEED + 1]


def test_a_killed_writer_leaves_a_lock_that_is_taken_over(tmp_path, quick_config):
    out = tmp_path / "eval.json"
    common = ["--config", quick_config, "--json", str(out), "--no-progress"]
    lock = lock_path(out, False)
    first = start_holding(["evaluate", "--policy", "keep", "--episodes", "5000", *common], lock)
    first.kill()  # kill -9: no cleanup at all
    first.wait(60)
    assert lock.read_text().startswith(f"{first.pid} ")  # its record stays; the kernel released the lock
    after = run_cli("evaluate", "--policy", "keep", "--episodes", "2", *common)
    assert after.returncode == 0, after.stderr
    notice = [line for line in after.stderr.splitlines() if "stale lock" in line]
    assert notice == [
        f"highway-lc: --json {out}: taking over the stale lock of PID {first.pid} on {socket.gethostname()} "
        "(no longer running)"
    ]
    assert json.loads(out.read_text())["episodes"] == 2 and not lock.exists()


def test_a_lock_held_by_another_process_refuses_in_one_line(tmp_path):
    out = tmp_path / "table"
    lock = OutputLock(out, "--out", is_dir=True)
    lock.acquire()  # this test's process holds it; the command runs in another one
    try:
        result = run_cli("compare", "--policies", "keep", "--episodes", "1", "--out", str(out))
    finally:
        lock.release()
    line = one_error_line(result)
    assert f"is in use by PID {os.getpid()} on {socket.gethostname()}" in line
    assert list(out.iterdir()) == []  # nothing written by the refused one, and the lock file went with release()


# --- inputs are never outputs
@pytest.mark.parametrize("through", ["path", "symlink"])
def test_evaluate_never_writes_over_the_shipped_model(tmp_path, through):
    before = file_sha256(PRETRAINED_MODEL)
    target = PRETRAINED_MODEL
    if through == "symlink":
        target = tmp_path / "model.json"
        target.symlink_to(PRETRAINED_MODEL)
    result = run_cli("evaluate", "--policy", "pretrained", "--episodes", "1", "--json", str(target))
    assert "is the model pretrained: it would be overwritten" in one_error_line(result)
    assert file_sha256(PRETRAINED_MODEL) == before
    shipped = sorted(model_file(name).name for name in SHIPPED_NAMES)
    assert sorted(p.name for p in PRETRAINED_MODEL.parent.iterdir()) == shipped  # no lock left there


def test_a_symlinked_episode_log_is_never_written_through(tmp_path, quick_config):
    victim = tmp_path / "model.zip"
    victim.write_bytes(PRETRAINED_MODEL.read_bytes())
    out = tmp_path / "eval.json"
    log = out.with_name(out.name + ".partial.jsonl")
    log.symlink_to(victim)
    result = run_cli("evaluate", "--policy", "keep", "--episodes", "1", "--config", quick_config, "--json", str(out))
    assert "is a symlink" in one_error_line(result)
    assert file_sha256(victim) == file_sha256(PRETRAINED_MODEL) and not out.exists() and log.is_symlink()


def test_a_symlinked_json_output_is_refused(tmp_path, quick_config):
    victim = tmp_path / "other.json"
    victim.write_text("{}\n")
    out = tmp_path / "eval.json"
    out.symlink_to(victim)
    result = run_cli("evaluate", "--policy", "keep", "--episodes", "1", "--config", quick_config, "--json", str(out))
    assert f"--json file {out} is a symlink (to {victim})" in one_error_line(result)
    assert victim.read_text() == "{}\n"


def test_a_run_whose_episode_log_links_to_another_run_is_refused(tmp_path):
    other = tmp_path / "other_episodes.jsonl"
    other.write_text('{"timesteps": 1}\n')
    out = tmp_path / "run"
    out.mkdir()
    (out / "episodes.jsonl").symlink_to(other)
    result = run_cli("train", "--out", str(out), "--timesteps", "64")
    assert f"run output {out / 'episodes.jsonl'} is a symlink" in one_error_line(result)
    assert other.read_text() == '{"timesteps": 1}\n'
