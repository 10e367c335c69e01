"""Ray: evaluation episodes on Ray workers, and ``highway-lc tune``, on a real local Ray (2 CPUs, no mock)."""

from __future__ import annotations

import json

import pytest

ray = pytest.importorskip("ray", reason='Ray is not installed (pip install -e ".[ray]")')

from test_training import TINY_ENV  # noqa: E402  (the tests directory is on sys.path)

from highway_lc.cli import main  # noqa: E402
from highway_lc.experiments.evaluation import evaluate_policy, resolve_policy  # noqa: E402
from highway_lc.experiments.training import FINAL_EVAL_SEED  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_episodes_are_those_of_a_serial_run_and_of_jobs(local_ray):
    policy = resolve_policy("pretrained")
    runs = {
        name: evaluate_policy(policy, TINY_ENV, 5, FINAL_EVAL_SEED, shield=True, **kwargs)
        for name, kwargs in {"serial": {}, "jobs": {"jobs": 2}, "ray": {"executor": "ray"}}.items()
    }
    assert [e["seed"] for e in runs["ray"]["per_episode"]] == list(range(FINAL_EVAL_SEED, FINAL_EVAL_SEED + 5))
    # Same machine, so the same floating-point results: every episode identical, whatever ran it.
    assert runs["ray"]["per_episode"] == runs["serial"]["per_episode"] == runs["jobs"]["per_episode"]
    assert runs["ray"]["decisions"] > 0


def test_cli_evaluate_and_compare_with_the_ray_executor(local_ray, tmp_path, capsys):
    env_file = tmp_path / "env.yaml"
    env_file.write_text(json.dumps({"env": TINY_ENV}))  # JSON is YAML
    common = ["--episodes", "3", "--config", str(env_file), "--no-progress"]
    assert main(["evaluate", "--policy", "ttc", "--threshold", "2", "--json", str(tmp_path / "ray.json"), "--executor", "ray", *common]) == 0
    assert main(["evaluate", "--policy", "ttc", "--threshold", "2", "--json", str(tmp_path / "serial.json"), *common]) == 0
    on_ray, serial = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("ray", "serial"))
    assert on_ray["per_episode"] == serial["per_episode"] and on_ray["episodes"] == 3
    assert main(["compare", "--policies", "gap:5", "pretrained+shield", "--out", str(tmp_path / "table"), "--executor", "ray", *common]) == 0
    assert "pretrained+shield" in (tmp_path / "table" / "table2.md").read_text()
    capsys.readouterr()
    assert main(["evaluate", "--policy", "keep", "--address", "localhost:1", *common]) == 2
    assert "--address needs --executor ray" in capsys.readouterr().err
