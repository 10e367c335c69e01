"""Training under faults: the default command as typed, earlier outputs, damaged run dirs, signals, kill -9.

The runs use the tiny scenario of test_training.py. Subprocess runs go through tests/fault_driver.py,
which injects one fault (a SIGKILL mid-write or mid-rollout, a SIGTERM) into ``highway-lc train``.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from test_training import TINY, write_config

from highway_lc.cli import main
from highway_lc.experiments import training

ROOT = Path(__file__).resolve().parent.parent
DRIVER = Path(__file__).resolve().parent / "fault_driver.py"
HIGHWAY_LC = Path(sys.executable).parent / "highway-lc"
#: Every boundary checkpointed, a 1-episode evaluation every other update, so every fault hits some write;
#: the default progress bar.
FAULT_RUN = {
    **{k: v for k, v in TINY.items() if k != "progress_bar"},
    "total_timesteps": 320,
    "checkpoint_freq": 64,
    "eval_freq": 128,
    "eval_episodes": 1,
}


def run_driver(fault: str, k: int, args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(DRIVER), fault, str(k), "train", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def assert_no_half_written_file(out: Path) -> None:
    """Every output (not the hidden temporary files of an interrupted write) is complete."""
    for path in out.rglob("[!.]*.json"):
        json.loads(path.read_text())
    for path in out.rglob("[!.]*.zip"):
        with zipfile.ZipFile(path) as archive:
            assert archive.testzip() is None, path
    for path in (out / "plots").glob("[!.]*.png"):
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[-8:-4] == b"IEND", path


def assert_run_consistent(out: Path, total: int, evaluated: bool = True, rollout: int = 64) -> None:
    """A finished run: exact step count, every update and every episode exactly once, no half-written file."""
    assert not [p for p in out.rglob(".*.tmp*")], "temporary files left"
    assert_no_half_written_file(out)
    state = json.loads((out / "checkpoint.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    assert state["num_timesteps"] == metrics["timesteps"] == total and state["finished"] and metrics["finished"]
    assert [r["timesteps"] for r in state["rollouts"]] == list(range(rollout, total + 1, rollout))
    episodes = training.load_checkpoint(out)[0].episodes  # the rows of episodes.jsonl that the state counts
    assert metrics["rollouts"] == state["rollouts"] and metrics["episodes"] == state["episodes"] == len(episodes)
    assert len((out / training.EPISODES_FILE).read_text().splitlines()) == len(episodes)  # no row left over
    steps = [e["timesteps"] for e in episodes]
    assert steps == sorted(steps) and all(0 < t <= total for t in steps)
    previous = 0
    for row in state["rollouts"]:  # each finished episode in exactly one rollout row
        assert row["episodes"] == sum(previous < t <= row["timesteps"] for t in steps), row
        previous = row["timesteps"]
    evaluations = [e["timesteps"] for e in state["evaluations"]]
    assert evaluations == sorted(set(evaluations)) and (evaluations[-1] == total if evaluated else evaluations == [])


# ------------------------------------------------------------------------------ the default command
def test_train_command_as_typed_with_its_progress_bar(tmp_path):
    """``highway-lc train`` with the default progress bar (the issue: it needed rich, not a dependency)."""
    config = {k: v for k, v in TINY.items() if k != "progress_bar"}
    write_config(tmp_path, {**config, "total_timesteps": 64, "eval_freq": 0})
    done = subprocess.run(
        [str(HIGHWAY_LC), "train", "--config", "train.yaml", "--out", "run"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "no progress bar" not in done.stderr
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["timesteps"] == 64


# ------------------------------------------------------------------------------ earlier outputs
def test_out_with_an_earlier_runs_files_is_refused_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "checkpoints").mkdir(parents=True)
    (out / "config.yaml").write_text("old: run\n")
    (out / "final_model.zip").write_bytes(b"old model")
    (out / "checkpoints" / "model_000009999.zip").write_bytes(b"old checkpoint")
    (out / "notes.txt").write_text("mine")
    config = write_config(tmp_path, {**TINY, "total_timesteps": 64, "eval_freq": 0})
    assert main(["train", "--config", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "config.yaml" in err and "--overwrite" in err
    assert (out / "final_model.zip").read_bytes() == b"old model"  # untouched
    # An input is never an output: --config pointing at the run's own config.yaml.
    for extra in ([], ["--overwrite"], ["--resume"]):
        assert main(["train", "--config", str(out / "config.yaml"), "--out", str(out), *extra]) == 2
        assert "would overwrite it" in capsys.readouterr().err
    assert (out / "config.yaml").read_text() == "old: run\n"
    assert main(["train", "--config", str(config), "--out", str(out), "--overwrite", "--resume"]) == 2
    assert "cannot be combined" in capsys.readouterr().err
    # --overwrite: the old run's files go first (no old checkpoint mixed in); other files stay.
    assert main(["train", "--config", str(config), "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in (out / "checkpoints").glob("*.zip")) == ["model_000000064.zip"]
    assert (out / "notes.txt").read_text() == "mine" and (out / "final_model.zip").read_bytes() != b"old model"
    assert "highway-lc: --overwrite: removed the earlier run's" in capsys.readouterr().err


# ------------------------------------------------------------------------------ damaged run dirs
@pytest.fixture(scope="module")
def two_checkpoints(tmp_path_factory):
    """A finished 128-step run with checkpoints at 64 and 128."""
    tmp = tmp_path_factory.mktemp("damaged")
    out = tmp / "run"
    config = write_config(tmp, {**TINY, "total_timesteps": 128, "checkpoint_freq": 64, "eval_freq": 0})
    assert main(["train", "--config", str(config), "--out", str(out)]) == 0
    return out


def _edit_state(out: Path, edit) -> None:
    path = out / "checkpoint.json"
    data = json.loads(path.read_text())
    path.write_text(json.dumps(edit(data)))


def _keep_episodes_up_to(out: Path, steps: int) -> None:
    """Cut the episode log after the rows of the checkpoint at ``steps`` (rows the newer ones count are lost)."""
    path = out / training.EPISODES_FILE
    lines = path.read_text().splitlines(keepends=True)
    kept = [line for line in lines if json.loads(line)["timesteps"] <= steps]
    assert 0 < len(kept) < len(lines)  # an episode ends in every 60 steps of the tiny scenario
    path.write_text("".join(kept))


DAMAGE = {
    "empty": (lambda out: (out / "checkpoint.json").write_text(""), "checkpoint.json is empty", 128),
    "truncated": (
        lambda out: (out / "checkpoint.json").write_text((out / "checkpoint.json").read_text()[:500]),
        "is not valid JSON",
        128,
    ),
    "list": (
        lambda out: (out / "checkpoint.json").write_text("[1, 2]"),
        "must hold a JSON object, got a JSON list",
        128,
    ),
    "no config": (
        lambda out: _edit_state(out, lambda d: {k: v for k, v in d.items() if k != "config"}),
        "missing the key 'config'",
        128,
    ),
    "segment str": (
        lambda out: _edit_state(out, lambda d: {**d, "segment": "1"}),
        "key 'segment' must be a count >= 0, got str '1'",
        128,
    ),
    "zip deleted": (
        lambda out: (out / "checkpoints" / "model_000000128.zip").unlink(),
        "model_000000128.zip is missing",
        64,
    ),
    "zip truncated": (
        lambda out: (out / "checkpoints" / "model_000000128.zip").write_bytes(
            (out / "checkpoints" / "model_000000128.zip").read_bytes()[:3000]
        ),
        "model_000000128.zip is not a complete zip archive",
        64,
    ),
    "episode rows lost": (lambda out: _keep_episodes_up_to(out, 64), "complete episode rows, fewer than counted", 64),
    "episode log deleted": (
        lambda out: (out / "episodes.jsonl").unlink(),
        "episodes.jsonl: No such file or directory",
        None,
    ),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_damaged_run_dir_on_resume(two_checkpoints, tmp_path, capsys, damage):
    """One line naming the file and the problem, exit 2; with an intact earlier checkpoint, a fallback to it."""
    apply, words, fallback_steps = DAMAGE[damage]
    out = tmp_path / "run"
    shutil.copytree(two_checkpoints, out)
    apply(out)
    copies = tmp_path / "copies"
    copies.mkdir()
    for path in (out / "checkpoints").glob("*.json"):
        path.rename(copies / path.name)
    assert main(["train", "--resume", "--out", str(out)]) == 2  # no intact checkpoint left
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err and ".zip.zip" not in err, err
    if fallback_steps is None:  # every checkpoint counts episodes of the lost log
        return
    for path in copies.iterdir():
        path.rename(out / "checkpoints" / path.name)
    assert main(["train", "--resume", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert (
        words in err and f"falling back to the checkpoint {out / 'checkpoints'}/model_{fallback_steps:09d}.json" in err
    )
    assert json.loads((out / "checkpoint.json").read_text())["num_timesteps"] == 128
    assert_run_consistent(out, 128, evaluated=False)


# ------------------------------------------------------------------------------ the episode log
def _history(out: Path) -> tuple[list[dict], list[dict]]:
    """A run's episodes (as its checkpoint counts them) and its update rows without their timings."""
    timing = ("wall_time", "collect_s", "update_s", "boundary_s")
    state = json.loads((out / "checkpoint.json").read_text())
    rollouts = [{k: v for k, v in row.items() if k not in timing} for row in state["rollouts"]]
    return training.load_checkpoint(out)[0].episodes, rollouts


def test_checkpoint_counts_the_episodes_of_an_append_only_log(two_checkpoints):
    """checkpoint.json holds a count, not the episodes: it stays small however many episodes a run has."""
    out = two_checkpoints
    state = json.loads((out / "checkpoint.json").read_text())
    episodes, _ = _history(out)
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert state["episodes"] == len(episodes) == len(lines) > 1 and episodes == [json.loads(line) for line in lines]
    assert isinstance(state["episodes"], int)  # a count: no episode row inside
    copy = json.loads((out / "checkpoints" / "model_000000064.json").read_text())
    assert copy["episodes"] == sum(e["timesteps"] <= 64 for e in episodes)  # a prefix of the same log


def test_interrupted_then_resumed_run_keeps_the_uninterrupted_history(tmp_path, monkeypatch):
    """A run interrupted mid-rollout and resumed has, up to its checkpoint, exactly the episodes and updates
    of the same run uninterrupted (floats round-trip the log exactly); after it, every episode once.
    (The resumed segment has its own env seeds by design, so the curves part there.)"""
    from stable_baselines3.common.vec_env import DummyVecEnv

    config = {**TINY, "total_timesteps": 192, "checkpoint_freq": 64, "eval_freq": 0}
    whole = tmp_path / "whole"
    training.train(training.resolve_run_config(whole, False, [config])[0], whole)
    real, calls = DummyVecEnv.step_wait, [0]

    def interrupting(self):
        calls[0] += 1
        if calls[0] == 150:  # inside the third rollout: the checkpoint is the one at 128
            raise KeyboardInterrupt
        return real(self)

    monkeypatch.setattr(DummyVecEnv, "step_wait", interrupting)
    out = tmp_path / "run"
    with pytest.raises(training.TrainingInterrupted):
        training.train(training.resolve_run_config(out, False, [config])[0], out)
    monkeypatch.undo()
    before = _history(out)
    whole_episodes, whole_rollouts = _history(whole)
    assert before[0] == [e for e in whole_episodes if e["timesteps"] <= 128] and before[1] == whole_rollouts[:2]
    training.train(training.resolve_run_config(out, True, [])[0], out, resume=True)
    episodes, rollouts = _history(out)
    assert episodes[: len(before[0])] == before[0] and rollouts[:2] == before[1]
    assert_run_consistent(out, 192, evaluated=False)


def _as_written_before_the_log(out: Path) -> list[dict]:
    """Rewrite a run as runs were saved before episodes.jsonl: every state JSON holds its episode rows."""
    log = out / training.EPISODES_FILE
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    for path in [out / "checkpoint.json", *(out / "checkpoints").glob("model_*.json")]:
        data = json.loads(path.read_text())
        data["episodes"] = rows[: data["episodes"]]
        path.write_text(json.dumps(data, indent=1) + "\n")
    log.unlink()
    return rows


def test_a_run_saved_before_the_episode_log_resumes(two_checkpoints, tmp_path, capsys):
    """The old layout (episodes inside checkpoint.json) resumes: its rows move into the log, in order."""
    out = tmp_path / "run"
    shutil.copytree(two_checkpoints, out)
    old = _as_written_before_the_log(out)
    assert isinstance(json.loads((out / "checkpoint.json").read_text())["episodes"], list)
    assert main(["train", "--resume", "--out", str(out), "--timesteps", "192"]) == 0
    assert isinstance(json.loads((out / "checkpoint.json").read_text())["episodes"], int)
    assert _history(out)[0][: len(old)] == old
    assert_run_consistent(out, 192, evaluated=False)
    # ... and so does one whose checkpoint.json is damaged, from an old-layout copy.
    out = tmp_path / "fallback"
    shutil.copytree(two_checkpoints, out)
    old = _as_written_before_the_log(out)
    (out / "checkpoint.json").write_text("")
    assert main(["train", "--resume", "--out", str(out)]) == 0
    assert "falling back to the checkpoint" in capsys.readouterr().err
    assert _history(out)[0] == old
    assert_run_consistent(out, 128, evaluated=False)


def test_kill_while_appending_to_the_episode_log_then_resume(tmp_path):
    """kill -9 half-way through appending the second checkpoint's episodes: the rows of the first stay, the
    half-written ones are cut on resume, and the finished run counts every episode once."""
    out, runs = _fault_run(tmp_path, [("kill-write=episodes.jsonl", 2)])
    assert f"SIGKILL while writing {out}/episodes.jsonl" in runs[0].stderr
    assert_run_consistent(out, FAULT_RUN["total_timesteps"])


# ------------------------------------------------------------------------------ interrupts
@pytest.mark.parametrize("where", ["rollout", "update", "compiled update", "sigterm"])
def test_interrupt_rewinds_to_the_last_complete_update(tmp_path, monkeypatch, where):
    """Ctrl-C mid-rollout or mid-update (SB3's, or the compiled one), or SIGTERM mid-rollout: the checkpoint is the
    model after the last complete update, at its step count; --resume ends at exactly total_timesteps with every
    episode counted once."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from highway_lc.experiments.training import compiled_ppo

    calls, captured = [0], {}
    if where in ("rollout", "sigterm"):  # the 100th env step: inside the second rollout (64..128)
        real = DummyVecEnv.step_wait

        def patched(self):
            calls[0] += 1
            if calls[0] == 100:
                if where == "sigterm":
                    os.kill(os.getpid(), signal.SIGTERM)  # what `timeout` or a scheduler sends
                else:
                    raise KeyboardInterrupt
            return real(self)

        monkeypatch.setattr(DummyVecEnv, "step_wait", patched)
    elif where == "compiled update":  # one compiled epoch a call, 2 epochs an update: Ctrl-C during the second
        real_epochs = compiled_ppo.run_epoch  # update's first epoch (Python raises it when the call returns)

        def epochs(args, threads):
            calls[0] += 1
            if calls[0] == 3:
                captured["params"] = args[0].copy()
            done = real_epochs(args, threads)  # (its steps taken on the arrays, not yet in the policy)
            if calls[0] == 3:
                raise KeyboardInterrupt
            return done

        monkeypatch.setattr(compiled_ppo, "run_epoch", epochs)
    else:  # 4 minibatch steps per update: capture the params entering the second update, interrupt it half-way
        real = torch.nn.utils.clip_grad_norm_

        def patched(parameters, *args, **kwargs):
            parameters = list(parameters)
            calls[0] += 1
            if calls[0] == 5:
                captured["params"] = [p.detach().clone() for p in parameters]
            if calls[0] == 7:
                raise KeyboardInterrupt
            return real(parameters, *args, **kwargs)

        monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", patched)
    out = tmp_path / "run"
    learner = "torch" if where == "update" else "compiled"
    cfg, _ = training.resolve_run_config(
        out, False, [{**TINY, "total_timesteps": 192, "checkpoint_freq": 0, "eval_freq": 0, "learner": learner}]
    )
    with pytest.raises(training.TrainingInterrupted) as interrupt:
        training.train(cfg, out)
    assert interrupt.value.signum == (signal.SIGTERM if where == "sigterm" else signal.SIGINT)
    state = json.loads((out / "checkpoint.json").read_text())
    assert state["num_timesteps"] == 64 and state["model"] == "checkpoints/model_000000064.zip"
    episodes = training.load_checkpoint(out)[0].episodes
    assert [r["timesteps"] for r in state["rollouts"]] == [64] and all(e["timesteps"] <= 64 for e in episodes)
    assert state["episodes"] == len(episodes) == state["rollouts"][0]["episodes"]
    if where == "update":
        from stable_baselines3 import PPO

        saved = list(PPO.load(out / state["model"], device="cpu").policy.parameters())
        # not the half-updated params
        assert all(torch.equal(a, b) for a, b in zip(saved, captured["params"], strict=True))
    if where == "compiled update":
        from stable_baselines3 import PPO

        model = PPO.load(out / state["model"], device="cpu")
        saved = compiled_ppo.layer_table(model)[2]  # the parameters in the compiled update's flat order
        # the params entering the interrupted update, not those its steps reached
        np.testing.assert_array_equal(np.concatenate([p.detach().numpy().ravel() for p in saved]), captured["params"])
    monkeypatch.undo()
    cfg, _ = training.resolve_run_config(out, True, [])
    training.train(cfg, out, resume=True)
    assert_run_consistent(out, 192, evaluated=False)


# ------------------------------------------------------------------------------ kill -9 and SIGTERM
def _fault_run(tmp_path: Path, faults: list[tuple[str, int]]) -> tuple[Path, list[subprocess.CompletedProcess]]:
    """Start the run, hit it with each fault in turn (resuming after each), then finish it as a user would."""
    write_config(tmp_path, FAULT_RUN)
    out = tmp_path / "run"
    runs = []
    for fault, k in faults:
        args = _next_args(tmp_path, out)
        done = run_driver(fault, k, args)
        runs.append(done)
        expected = 143 if fault == "sigterm-step" else -9
        assert done.returncode in (expected, 0), (fault, k, done.returncode, done.stderr[-2000:])
        assert "Traceback" not in done.stderr, done.stderr[-2000:]
        if out.exists():
            assert_no_half_written_file(out)
        if fault == "sigterm-step" and done.returncode == 143:
            assert "checkpoint saved at the last complete update" in done.stdout
            assert json.loads((out / "checkpoint.json").read_text())["num_timesteps"] % 64 == 0
        if done.returncode == 0:  # the fault point lay beyond the end of the run
            break
    done = subprocess.run(
        [str(HIGHWAY_LC), "train", *_next_args(tmp_path, out)], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return out, runs


def _next_args(tmp_path: Path, out: Path) -> list[str]:
    """--resume when a checkpoint survived, else start again (--overwrite: a kill may leave outputs but no
    checkpoint)."""
    if training.checkpoint_exists(out):
        return ["--out", str(out), "--resume"]
    return ["--out", str(out), "--config", str(tmp_path / "train.yaml"), "--overwrite"]


def test_kill_during_a_checkpoint_write_then_resume(tmp_path):
    """kill -9 while checkpoint.json is half-written (its second write: the 128-step checkpoint), then
    ``highway-lc train --resume``: the finished run is consistent."""
    out, runs = _fault_run(tmp_path, [("kill-write=checkpoint.json", 2)])
    assert f"SIGKILL while writing {out}/.checkpoint.json.tmp" in runs[0].stderr
    assert json.loads((out / "checkpoint.json").read_text())["num_timesteps"] == 320  # (the resumed, finished run)
    assert_run_consistent(out, FAULT_RUN["total_timesteps"])


@pytest.mark.slow(reason="twelve trainings killed at random points and resumed (many minutes)")
def test_kill_at_random_points_then_resume(tmp_path):
    """Twelve faults at seeded random points (file writes, rollout steps; SIGKILL or SIGTERM), each then resumed."""
    rng = random.Random(16)
    faults = [(rng.choice(["kill-write", "kill-step", "sigterm-step"]), rng.randint(1, 40)) for _ in range(12)]
    out, _ = _fault_run(tmp_path, faults)
    assert_run_consistent(out, FAULT_RUN["total_timesteps"])


@pytest.mark.slow(reason="a training stopped by SIGTERM once its first checkpoint exists, then resumed (minutes)")
def test_sigterm_by_timing_then_resume(tmp_path):
    """SIGTERM from outside, as `timeout` sends it, once the first checkpoint exists: exit 143, then resume."""
    import time

    write_config(tmp_path, {**FAULT_RUN, "total_timesteps": 2048})
    out = tmp_path / "run"
    process = subprocess.Popen(
        [str(HIGHWAY_LC), "train", "--config", "train.yaml", "--out", "run"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 300
    while not (out / "checkpoint.json").exists() and time.time() < deadline and process.poll() is None:
        time.sleep(0.2)
    time.sleep(random.Random(6).uniform(0.0, 2.0))
    process.send_signal(signal.SIGTERM)
    stdout, stderr = process.communicate(timeout=300)
    assert process.returncode == 143 and "checkpoint saved" in stdout and "Traceback" not in stderr, stderr[-2000:]
    done = subprocess.run(
        [str(HIGHWAY_LC), "train", "--resume", "--out", "run"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert_run_consistent(out, 2048)
