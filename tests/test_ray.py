"""Ray: evaluation episodes on Ray workers, and ``highway-lc tune``, on a real local Ray (2 CPUs, no mock)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason='Ray is not installed (pip install -e ".[ray]")')

from test_training import TINY_ENV  # noqa: E402  (the tests directory is on sys.path)

from highway_lc.cli import main  # noqa: E402
from highway_lc.experiments.evaluation.rollouts import evaluate_policy  # noqa: E402
from highway_lc.experiments.training import FINAL_EVAL_SEED  # noqa: E402
from highway_lc.integrations.ray_executor import RayExecutor  # noqa: E402
from highway_lc.policies.loading import resolve_policy  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_episodes_are_those_of_a_serial_run_and_of_jobs(local_ray):
    policy = resolve_policy("pretrained")
    runs = {
        name: evaluate_policy(policy, TINY_ENV, 5, FINAL_EVAL_SEED, shield=True, **kwargs)
        for name, kwargs in {"serial": {}, "jobs": {"jobs": 2}, "ray": {"executor": RayExecutor()}}.items()
    }
    assert [e["seed"] for e in runs["ray"]["per_episode"]] == list(range(FINAL_EVAL_SEED, FINAL_EVAL_SEED + 5))
    # Same machine, so the same floating-point results: every episode identical, whatever ran it.
    assert runs["ray"]["per_episode"] == runs["serial"]["per_episode"] == runs["jobs"]["per_episode"]
    assert runs["ray"]["decisions"] > 0


def test_cli_evaluate_and_compare_with_the_ray_executor(local_ray, tmp_path, capsys):
    env_file = tmp_path / "env.yaml"
    env_file.write_text(json.dumps({"env": TINY_ENV}))  # JSON is YAML
    common = ["--episodes", "3", "--config", str(env_file), "--no-progress"]
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "ttc",
                "--threshold",
                "2",
                "--json",
                str(tmp_path / "ray.json"),
                "--executor",
                "ray",
                *common,
            ]
        )
        == 0
    )
    assert (
        main(["evaluate", "--policy", "ttc", "--threshold", "2", "--json", str(tmp_path / "serial.json"), *common]) == 0
    )
    on_ray, serial = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("ray", "serial"))
    assert on_ray["per_episode"] == serial["per_episode"] and on_ray["episodes"] == 3
    assert (
        main(
            [
                "compare",
                "--policies",
                "gap:5",
                "pretrained+shield",
                "--out",
                str(tmp_path / "table"),
                "--executor",
                "ray",
                *common,
            ]
        )
        == 0
    )
    assert "pretrained+shield" in (tmp_path / "table" / "table2.md").read_text()
    capsys.readouterr()
    assert main(["evaluate", "--policy", "keep", "--address", "localhost:1", *common]) == 2
    assert "--address needs --executor ray" in capsys.readouterr().err


#: Two tiny trials: 64 steps each, one evaluation episode at the end.
TUNE = {
    "backend": "highway-env",
    "total_timesteps": 64,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "eval_freq": 64,
    "eval_at_start": False,
    "eval_episodes": 1,
    "checkpoint_freq": 64,
    "tensorboard": True,
    "env": TINY_ENV,
}


def test_tune_runs_train_trials_summarises_and_restores(local_ray, tmp_path, capsys):
    config = tmp_path / "tune.yaml"
    config.write_text(json.dumps(TUNE))
    out = tmp_path / "exp"
    command = [
        "tune",
        "--config",
        str(config),
        "--seeds",
        "0",
        "1",
        "--grid",
        "env.traffic_density=5",
        "--out",
        str(out),
    ]
    assert main(command) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [t["seed"] for t in summary["trials"]] == [0, 1] and all(t["error"] is None for t in summary["trials"])
    for trial in summary["trials"]:
        run = Path(trial["run"])
        metrics = json.loads((run / "metrics.json").read_text())  # a complete train run in the trial's directory
        assert (
            metrics["timesteps"] == 64
            and metrics["config"]["seed"] == trial["seed"]
            and metrics["config"]["env"]["traffic_density"] == 5
        )
        assert trial["success_rate"] == metrics["final_evaluation"]["success_rate"]
        assert (run / "final_model.zip").is_file() and list((run / "tensorboard").iterdir())
        assert list(run.parent.glob("events.out.tfevents.*"))  # Tune's own TensorBoard log of the trial
    (entry,) = summary["aggregate"]
    assert (
        entry["seeds"] == [0, 1] and entry["success_rate_mean"] == sum(t["success_rate"] for t in summary["trials"]) / 2
    )
    assert (
        "mean +- std" in (out / "summary.md").read_text() and len((out / "summary.csv").read_text().splitlines()) == 3
    )
    # Restoring a finished experiment runs nothing again and rewrites the same summary.
    # (Tune syncs the trial directories again, so compare contents, not modification times.)
    runs = {t["run"]: (Path(t["run"]) / "metrics.json").read_text() for t in summary["trials"]}
    assert main(["tune", "--resume", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["trials"] == summary["trials"]
    assert runs == {run: (Path(run) / "metrics.json").read_text() for run in runs}
    capsys.readouterr()
    assert main(command) == 2
    assert "already holds a tune experiment" in capsys.readouterr().err


def test_tune_input_errors_are_one_line_before_ray(tmp_path, capsys):
    for args, words in [
        (["--grid", "lerning_rate=1e-4"], "unknown training config key 'lerning_rate'"),
        (["--grid", "env.traffic_density=5,-1"], "traffic_density"),
        (["--grid", "n_epochs"], "KEY=V1,V2"),
        (["--resume"], "nothing to resume"),
        (["--max-concurrent", "-1"], "--max-concurrent must be >= 0"),
        (["--cpus-per-trial", "0"], "--cpus-per-trial must be >= 1"),
    ]:
        assert main(["tune", "--out", str(tmp_path / "exp"), *args]) == 2
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.slow(reason="two sequential Ray Tune trials and a real Ctrl-C (Ray's start-up alone takes about a minute)")
def test_tune_resumes_after_an_interrupt(tmp_path):
    """Ctrl-C during the second of two sequential trials, then --resume: the first trial is kept, the second
    completes."""
    import signal
    import subprocess
    import sys
    import time

    config = tmp_path / "tune.yaml"
    config.write_text(json.dumps({**TUNE, "total_timesteps": 256, "checkpoint_freq": 32}))
    out = tmp_path / "exp"
    command = [
        sys.executable,
        "-m",
        "highway_lc.cli",
        "tune",
        "--config",
        str(config),
        "--seeds",
        "0",
        "1",
        "--max-concurrent",
        "1",
        "--out",
        str(out),
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 500
    while time.time() < deadline and not any(p.is_file() for p in out.glob("*seed=1*/run/checkpoint.json")):
        time.sleep(0.5)
    process.send_signal(signal.SIGINT)
    process.wait(timeout=300)
    first = [p for p in out.glob("*seed=0*/run/metrics.json")]
    assert len(first) == 1 and json.loads(first[0].read_text())["finished"]
    kept = first[0].read_text()
    done = subprocess.run(
        [sys.executable, "-m", "highway_lc.cli", "tune", "--resume", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert [t["seed"] for t in summary["trials"]] == [0, 1] and all(
        t["error"] is None and t["timesteps"] == 256 for t in summary["trials"]
    )
    assert first[0].read_text() == kept  # the finished trial did not run again
