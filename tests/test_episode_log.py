"""The episode log: an evaluation killed, crashed or interrupted resumes where it stopped, with the episodes
of an uninterrupted run."""

from __future__ import annotations

import json

import pytest
import yaml

import highway_lc.experiments.evaluation.rollouts as rollouts  # where the episodes are run
from highway_lc.cli import main
from highway_lc.experiments.evaluation.episode_log import SUFFIX, EpisodeLog
from highway_lc.experiments.evaluation.rollouts import evaluate_policy
from highway_lc.experiments.evaluation.statistics import EpisodeResult
from highway_lc.policies.baselines import TTCBaseline

QUICK = {"traffic_density": 10.0, "onramp_flow": 200.0, "duration": 10.0}


def result(seed: int, episode_return: float = -1.5) -> EpisodeResult:
    return EpisodeResult(seed, episode_return, True, False, 10.0, 20, 1, {"comfort": -0.25}, actions={"keep": 20})


def test_a_log_keeps_its_evaluation_s_episodes_and_replaces_another_s(tmp_path):
    path = tmp_path / "out" / ("e.json" + SUFFIX)
    log = EpisodeLog(path, {"policy": "ttc:3", "config": {"x": (1, 2)}})
    assert log.open() == {} and not log.replaced
    log.append(result(5, -0.1 + 0.2))  # a float that needs all its digits
    log.append(result(3))
    log.close()
    again = EpisodeLog(path, {"policy": "ttc:3", "config": {"x": [1, 2]}})  # the same, as JSON
    assert again.open() == {5: result(5, -0.1 + 0.2), 3: result(3)} and not again.replaced
    again.close()
    other = EpisodeLog(path, {"policy": "gap:10", "config": {"x": [1, 2]}})
    assert other.open() == {} and other.replaced
    other.remove()
    assert not path.exists()
    with pytest.raises(RuntimeError, match="needs open"):
        other.append(result(1))


def test_a_line_cut_short_by_a_kill_is_dropped_and_the_log_goes_on(tmp_path):
    path = tmp_path / ("e.json" + SUFFIX)
    log = EpisodeLog(path, {"policy": "keep"})
    log.open()
    log.append(result(1))
    log.close()
    with open(path, "a") as file:
        file.write('{"seed": 2, "episode_ret')  # killed mid-write
    log = EpisodeLog(path, {"policy": "keep"})
    assert sorted(log.open()) == [1]
    log.append(result(3))
    log.close()
    assert sorted(EpisodeLog(path, {"policy": "keep"}).open()) == [1, 3]


def test_evaluate_policy_runs_only_the_missing_seeds_and_returns_the_whole_evaluation():
    full = evaluate_policy(TTCBaseline(2.0), QUICK, episodes=4, seed=7)
    ran = []
    finished = {e["seed"]: EpisodeResult(**e) for e in full["per_episode"][1:3]}  # seeds 8 and 9
    resumed = evaluate_policy(TTCBaseline(2.0), QUICK, episodes=4, seed=7, finished=finished, on_episode=ran.append)
    assert [r.seed for r in ran] == [7, 10]
    assert resumed == full


def test_a_resumed_batched_evaluation_has_fewer_envs_than_seeds_left():
    config = {"duration": 10.0}
    full = evaluate_policy(TTCBaseline(2.0), config, episodes=5, seed=20_000_000, backend="batched", num_envs=4)
    finished = {e["seed"]: EpisodeResult(**e) for e in full["per_episode"][:4]}
    resumed = evaluate_policy(
        TTCBaseline(2.0), config, episodes=5, seed=20_000_000, backend="batched", num_envs=4, finished=finished
    )
    assert resumed["per_episode"] == full["per_episode"]


def evaluate_argv(config: str, out, policy: str = "keep") -> list[str]:
    return ["evaluate", "--policy", policy, "--config", config, "--episodes", "5", "--seed", "40", "--json", str(out)]


@pytest.fixture
def config(tmp_path) -> str:
    path = tmp_path / "quick.yaml"
    path.write_text(yaml.safe_dump({"env": QUICK}))
    return str(path)


def record_episodes(monkeypatch, fail_at: int | None = None, error: BaseException | None = None) -> list[int]:
    """The seeds ``run_episode`` is called with, from now on; the ``fail_at``-th call raises ``error``."""
    real, calls = rollouts.run_episode, []

    def recorded(env, policy, seed):
        calls.append(seed)
        if len(calls) == fail_at:
            raise error
        return real(env, policy, seed)

    monkeypatch.setattr(rollouts, "run_episode", recorded)
    return calls


def test_the_cli_resumes_a_crashed_evaluation_from_its_log(tmp_path, config, capsys, monkeypatch):
    out, log = tmp_path / "e.json", tmp_path / ("e.json" + SUFFIX)
    record_episodes(monkeypatch, fail_at=3, error=RuntimeError("the machine went away"))
    with pytest.raises(RuntimeError, match="went away"):
        main(evaluate_argv(config, out))  # the default path: with the progress bar
    assert not out.exists() and len(log.read_text().splitlines()) == 1 + 2  # identity + two episodes

    monkeypatch.undo()
    calls = record_episodes(monkeypatch)
    assert main(evaluate_argv(config, out)) == 0
    assert "resuming: 2 of 5 episodes are in" in capsys.readouterr().err
    assert calls == [42, 43, 44] and not log.exists()
    resumed = json.loads(out.read_text())
    assert main(evaluate_argv(config, tmp_path / "whole.json")) == 0
    whole = json.loads((tmp_path / "whole.json").read_text())
    assert resumed["per_episode"] == whole["per_episode"] and resumed["average_return"] == whole["average_return"]


def test_ctrl_c_keeps_the_log_and_another_policy_starts_afresh(tmp_path, config, capsys, monkeypatch):
    out, log = tmp_path / "e.json", tmp_path / ("e.json" + SUFFIX)
    record_episodes(monkeypatch, fail_at=2, error=KeyboardInterrupt())
    assert main(evaluate_argv(config, out) + ["--no-progress"]) == 130
    assert f"the same command resumes from {log}" in capsys.readouterr().err
    assert json.loads(out.read_text())["episodes"] == 1 and log.exists()

    monkeypatch.undo()
    assert main(evaluate_argv(config, out, policy="change") + ["--no-progress"]) == 0
    assert "was of another evaluation: starting afresh" in capsys.readouterr().err
    assert json.loads(out.read_text())["episodes"] == 5 and not log.exists()


def test_a_refused_evaluation_leaves_no_log(tmp_path, capsys):
    (tmp_path / "show.yaml").write_text("show_trajectories: true\n")  # refused by the batched backend
    out = tmp_path / "e.json"
    argv = ["evaluate", "--policy", "keep", "--backend", "batched", "--config", str(tmp_path / "show.yaml")]
    assert main(argv + ["--episodes", "2", "--json", str(out)]) == 2
    assert "not supported by the batched" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["show.yaml"]


def test_the_module_example_runs():
    import doctest

    import highway_lc.experiments.evaluation.episode_log as episode_log

    assert doctest.testmod(episode_log).failed == 0


def test_an_evaluation_runs_without_a_log_it_cannot_keep(tmp_path, config, capsys, monkeypatch):
    def refused(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(EpisodeLog, "open", refused)  # (a read-only directory: root may write anywhere)
    out = tmp_path / "e.json"
    assert main(evaluate_argv(config, out) + ["--no-progress"]) == 0
    assert "cannot keep the episode log" in capsys.readouterr().err and json.loads(out.read_text())["episodes"] == 5
