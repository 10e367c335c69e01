"""``--backend batched`` on the command line and in the experiment API: evaluate, compare, sim-to-sim, train, render.

The kernels compile once per installation (Numba's cache, about 30 s cold); these tests share one
compile with tests/test_batched.py. The default-sized runs use 64 envs, i.e. the parallel kernel.
"""

from __future__ import annotations

import json
from itertools import pairwise

import imageio.v2 as imageio
import numpy as np
import pytest
from test_cli import error_line  # (the tests directory is on sys.path)

from highway_lc.cli import main
from highway_lc.experiments.evaluation.rollouts import EvaluationInterrupted, evaluate_policy
from highway_lc.policies.baselines import GapBaseline, TTCBaseline

#: Default density, 10 s episodes: dense traffic, short runs (conftest's ``short_config`` as a file).
SHORT = {"duration": 10.0}


# ------------------------------------------------------------------------------------------ evaluate
def test_evaluate_default_path_writes_the_highway_env_backends_fields(tmp_path, short_config, capsys):
    batched, reference = tmp_path / "batched.json", tmp_path / "highway.json"
    argv = ["evaluate", "--policy", "ttc", "--backend", "batched", "--episodes", "3", "--json", str(batched)]
    assert main(argv) == 0  # the default scenario (100 s episodes), as a user types it
    assert "success rate" in capsys.readouterr().out
    argv = ["evaluate", "--policy", "ttc", "--config", short_config, "--episodes", "1", "--no-progress"]
    assert main([*argv, "--json", str(reference)]) == 0
    data, expected = json.loads(batched.read_text()), json.loads(reference.read_text())
    assert set(data) == set(expected) | {"num_envs"} and data["num_envs"] == 3
    assert set(data["per_episode"][0]) == set(expected["per_episode"][0])
    assert data["backend"] == "batched" and [e["seed"] for e in data["per_episode"]] == [
        20_000_000 + k for k in range(3)
    ]
    assert all(e["decisions"] > 20 for e in data["per_episode"])  # whole episodes, not 10 s
    assert data["decisions"] == sum(e["decisions"] for e in data["per_episode"])


def test_results_do_not_depend_on_the_number_of_envs():
    """Every episode is reset with its own seed, whichever env runs it and whenever it starts."""
    for policy in (TTCBaseline(2.0), GapBaseline(5.0)):
        runs = [
            evaluate_policy(policy, SHORT, episodes=5, seed=20_000_040, backend="batched", num_envs=n)
            for n in (1, 2, 5)
        ]
        assert [r["num_envs"] for r in runs] == [1, 2, 5]
        assert runs[0]["per_episode"] == runs[1]["per_episode"] == runs[2]["per_episode"]
        assert len({e["episode_return"] for e in runs[0]["per_episode"]}) == 5  # five different episodes


def test_batched_episodes_agree_with_the_highway_env_backend():
    """The same model: per-episode outcomes equal, returns within 1e-6 (the kernels' float tolerance), on 6 seeds."""
    batched = evaluate_policy(TTCBaseline(2.0), SHORT, episodes=6, seed=20_000_000, backend="batched")
    reference = evaluate_policy(TTCBaseline(2.0), SHORT, episodes=6, seed=20_000_000)
    assert any(e["aborts"] for e in reference["per_episode"]) and not all(
        e["success"] for e in reference["per_episode"]
    )
    for b, h in zip(batched["per_episode"], reference["per_episode"], strict=True):
        for key in ("seed", "success", "collision", "decisions", "interventions", "aborts", "episode_time"):
            assert b[key] == h[key], (key, b["seed"])
        assert b["episode_return"] == pytest.approx(h["episode_return"], abs=1e-6)
        assert b["rewards"] == pytest.approx(h["rewards"], abs=1e-6)


def test_ctrl_c_keeps_the_finished_episodes():
    class Interrupting(TTCBaseline):
        calls = 0

        def predict(self, observation, *args, **kwargs):
            self.calls += 1
            if self.calls == 25:  # 10 s episodes: 20 decisions; the first two have ended, two are running
                raise KeyboardInterrupt
            return super().predict(observation, *args, **kwargs)

    with pytest.raises(EvaluationInterrupted) as stop:
        evaluate_policy(Interrupting(2.0), SHORT, episodes=6, seed=20_000_000, backend="batched", num_envs=2)
    metrics = stop.value.metrics
    assert metrics["interrupted"] is True and metrics["episodes"] == 2 and metrics["episodes_planned"] == 6
    assert [e["seed"] for e in metrics["per_episode"]] == [20_000_000, 20_000_001]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--backend", "batched", "--jobs", "2"], "--jobs must be 1 with the batched backend"),
        (["--backend", "batched", "--jobs", "0"], "--jobs must be 1 with the batched backend"),
        (["--backend", "batched", "--executor", "ray"], "--executor 'ray' does not run the batched backend"),
        (["--backend", "batched", "--num-envs", "0"], "--num-envs must be in [1, 4096], got 0"),
        (["--num-envs", "4"], "--num-envs is an option of the batched backend only"),
        (
            ["--backend", "batched", "--config", "show.yaml"],
            "'show_trajectories' = True is not supported by the batched",
        ),
    ],
)
def test_bad_batched_options_are_one_line_errors(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "show.yaml").write_text("show_trajectories: true\n")
    assert main(["evaluate", "--policy", "keep", "--episodes", "2", *argv]) == 2
    assert message in error_line(capsys)


def test_evaluate_with_the_batched_shield_agrees_with_safety_shield(tmp_path, capsys):
    out = tmp_path / "change.json"
    argv = ["evaluate", "--policy", "change", "--shield", "--backend", "batched", "--episodes", "3", "--json", str(out)]
    assert main(argv) == 0  # the default scenario, as a user types it
    assert "shield" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["shield"] is True and data["shield_interventions"] == sum(
        e["interventions"] for e in data["per_episode"]
    )
    # "Change at once" behind the shield, 10 s of default traffic: the batched shield replaces the same decisions.
    batched = evaluate_policy("change", SHORT, episodes=4, seed=20_000_000, shield=True, backend="batched")
    reference = evaluate_policy("change", SHORT, episodes=4, seed=20_000_000, shield=True)
    assert reference["shield_interventions"] > 0
    for b, h in zip(batched["per_episode"], reference["per_episode"], strict=True):
        for key in ("success", "collision", "decisions", "interventions", "aborts"):
            assert b[key] == h[key], (key, b["seed"])
        assert b["episode_return"] == pytest.approx(h["episode_return"], abs=1e-6)


# ------------------------------------------------------------------------------- compare, sim-to-sim
def test_compare_and_sim_to_sim_between_highway_env_and_batched(tmp_path, short_config, capsys):
    common = ["--policies", "ttc:2", "gap:5", "--config", short_config, "--episodes", "4", "--no-progress"]
    assert main(["compare", *common, "--out", str(tmp_path / "highway")]) == 0
    assert main(["compare", *common, "--backend", "batched", "--out", str(tmp_path / "batched")]) == 0
    assert "| ttc(2) |" in capsys.readouterr().out
    highway, batched = str(tmp_path / "highway" / "results.json"), str(tmp_path / "batched" / "results.json")
    out = tmp_path / "table"
    assert main(["sim-to-sim", "--highway-env", highway, "--batched", batched, "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "success % highway-env | success % batched" in lines[0]
    assert lines[2].startswith("| ttc(2) | 4 |") and "+0.0 [" in lines[2]  # the same episodes on both backends
    rows = json.loads((out / "sim_to_sim.json").read_text())["rows"]
    assert rows[0]["backends"] == ["highway-env", "batched"] and rows[0]["success"]["only_batched"] == 0
    # the generic flags read the backends from the files, in the order given
    assert main(["sim-to-sim", "--first", batched, "--second", highway]) == 0
    assert "success % batched | success % highway-env" in capsys.readouterr().out.splitlines()[0]
    assert main(["sim-to-sim", "--first", batched, "--second", batched]) == 2
    assert "both runs are batched runs" in error_line(capsys)
    assert main(["sim-to-sim", "--highway-env", highway]) == 2
    assert "two backends" in error_line(capsys)
    assert main(["sim-to-sim", "--highway-env", batched, "--batched", highway]) == 2
    assert "is a batched run, expected highway-env" in error_line(capsys)


# -------------------------------------------------------------------------------------------- train
def _train(out, *extra) -> int:
    # The default batch (64 envs), a tiny rollout: 8 steps x 64 envs per update.
    return main(["train", "--backend", "batched", "--out", str(out), "--no-progress", "--set", "n_steps=8", *extra])


def test_train_batched_evaluates_checkpoints_and_resumes(tmp_path):
    out = tmp_path / "run"
    assert _train(out, "--no-shield", "--timesteps", "512", "--set", "eval_episodes=2", "--set", "env.duration=20") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_envs"] == 64 and metrics["backend"] == "batched" and metrics["timesteps"] == 512
    assert metrics["steps_per_second"] > 0 and metrics["wall_time_s"] > 0
    split = metrics["time_split_s"]
    assert split["rollouts_timed"] == 1 and split["collect_s"] > 0 and split["update_s"] > 0
    assert metrics["final_evaluation"]["backend"] == "batched" and metrics["final_evaluation"]["episodes"] == 2
    assert (out / "final_model.zip").is_file() and (out / "checkpoint.json").is_file()
    assert _train(out, "--resume", "--timesteps", "1024") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["timesteps"] == 1024 and metrics["segments"] == 2 and metrics["finished"]
    assert metrics["seeds"]["training_first_reset"] == [0, 100]


def test_train_default_path_trains_behind_the_batched_shield(tmp_path):
    out = tmp_path / "run"
    assert _train(out, "--timesteps", "512", "--set", "eval_episodes=2", "--set", "env.duration=20") == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["shield"] is True and metrics["final_evaluation"]["shield"] is True
    assert 0 < metrics["final_evaluation"]["decisions"] <= 80  # 2 episodes of at most 20 s at 2 Hz


# ------------------------------------------------------------------------------------------- render
def test_render_default_path_draws_the_batch_like_the_highway_env_backend(tmp_path, capsys):
    gifs = {backend: tmp_path / f"{backend}.gif" for backend in ("highway-env", "batched")}
    for backend, gif in gifs.items():
        argv = ["render", "--policy", "change", "--shield", "--seed", "3", "--out", str(gif), "--max-seconds", "2"]
        assert main([*argv, "--backend", backend]) == 0
    summaries = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert summaries[0] == {**summaries[1], "out": summaries[0]["out"]}  # interventions included
    assert summaries[1]["interventions"] > 0  # "change at once": the banner shows the shield's replacements
    frames = {
        backend: [np.asarray(f)[..., :3].astype(int) for f in imageio.mimread(gif)] for backend, gif in gifs.items()
    }
    batched, reference = frames["batched"], frames["highway-env"]
    assert len(batched) == len(reference) >= 20 and all(f.std() > 10 for f in batched)
    assert any(np.any(a != b) for a, b in pairwise(batched))  # it moves
    # The same picture: the same renderer on the same positions (up to the kernels' 1e-6 m).
    assert max(np.abs(a - b).mean() for a, b in zip(batched, reference, strict=True)) < 0.5


def test_mirrored_vehicles_are_the_batchs():
    from highway_lc.backends.batched.mirror import BatchedMirror

    mirror = BatchedMirror(SHORT)
    mirror.reset(seed=8)
    for action in (0, 2, 2, 5, 0):
        obs, reward, terminated, truncated, info = mirror.step(action)
        s = mirror.sim.state  # (the intermediate frames restore the batch from copies)
        slots = s.order[0, : s.count[0]]
        road = mirror.unwrapped.road
        positions = np.array([v.position for v in road.vehicles])
        np.testing.assert_array_equal(positions, np.stack([s.x[0, slots], s.y[0, slots]], axis=1))
        assert [v.speed for v in road.vehicles] == s.speed[0, slots].tolist()
        assert road.vehicles.index(mirror.unwrapped.vehicle) == list(slots).index(s.ego_slot[0])
        assert mirror.unwrapped.vehicle.mode == info["lane_change_mode"]
    assert mirror.unwrapped.time == pytest.approx(2.5)
    mirror.close()


def test_training_benchmark_times_collection_and_updates():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_training

    result = bench_training.measure(["n_envs=2", "n_steps=16", "batch_size=16"], rollouts=1)
    assert result["env_steps"] == 32 and result["settings"]["batch_size"] == 16
    assert result["collect_cpu_s"] > 0 and result["update_cpu_s"] > 0 and result["steps_per_s"] > 0
