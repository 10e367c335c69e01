"""Safe PPO training pipeline: config validation, end-to-end runs, checkpoints, resume, interrupt, plots.

The runs use a tiny scenario (300 m, sparse traffic, one simulation step per decision) and tiny PPO
settings so the whole file stays well under a minute and a half.
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from highway_lc.cli import main
from highway_lc.config import CONFIGS_DIR
from highway_lc.experiments import training
from highway_lc.experiments.training import (
    EVAL_SEED,
    FINAL_EVAL_SEED,
    LinearAnneal,
    TrainConfig,
    TrainConfigError,
    config_from_dict,
    load_config_file,
    parse_override,
    resolve_run_config,
    training_seed,
)
from highway_lc.outputs import file_sha256

ROOT = Path(__file__).resolve().parent.parent

#: A scenario that simulates ~10x faster than the default one.
TINY_ENV = {
    "traffic_density": 5.0,
    "onramp_flow": 0.0,
    "upstream_flow": 0.0,
    "distance_to_exit": 300.0,
    "onramp_position": 0.0,
    "onramp_length": 40.0,
    "upstream_length": 50.0,
    "downstream_length": 50.0,
    "duration": 30.0,
    "simulation_frequency": 2,
    "policy_frequency": 2,
}
TINY = {
    "backend": "highway-env",  # (train's default is batched: these tests are about the loop, not the kernels)
    "total_timesteps": 256,
    "n_envs": 1,
    "n_steps": 64,
    "batch_size": 32,
    "n_epochs": 2,
    "eval_freq": 128,
    "eval_episodes": 2,
    "checkpoint_freq": 128,
    "progress_bar": False,
    "tensorboard": False,
    "env": TINY_ENV,
}


def write_config(tmp_path: Path, data: dict, name: str = "train.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


# ------------------------------------------------------------------------------------------ config
def test_paper_yaml_is_the_default_config():
    cfg = config_from_dict(load_config_file(ROOT / "highway_lc" / "configs" / "ppo_paper.yaml"))
    assert cfg == training.validate_train_config(TrainConfig())
    # Table I
    assert (cfg.n_steps, cfg.batch_size, cfg.n_epochs, cfg.learning_rate) == (512, 64, 10, 1e-4)
    assert (cfg.gamma, cfg.gae_lambda, cfg.clip_range, cfg.lr_schedule) == (0.99, 0.95, 0.2, "linear")
    assert cfg.shield and cfg.shield_penalty == -1.0


def test_docs_config_paths_name_the_shipped_configs_from_any_directory(tmp_path, monkeypatch):
    """``--config configs/ppo_paper.yaml`` (the README's) works outside the repo, as from a wheel;
    a local file of that name wins, and other missing paths stay an error."""
    monkeypatch.chdir(tmp_path)
    assert load_config_file("configs/ppo_paper.yaml") == load_config_file(CONFIGS_DIR / "ppo_paper.yaml")
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "ppo_paper.yaml").write_text("seed: 7\n")
    assert load_config_file("configs/ppo_paper.yaml") == {"seed": 7}
    with pytest.raises(TrainConfigError, match="not found: configs/nope.yaml"):
        load_config_file("configs/nope.yaml")


@pytest.mark.parametrize(
    "data, words",
    [
        ({"n_step": 64}, ["unknown training config key 'n_step'", "did you mean 'n_steps'"]),
        ({"batch_size": "64"}, ["'batch_size'", "integer"]),
        ({"learning_rate": -1.0}, ["'learning_rate'", "out of range"]),
        ({"lr_schedule": "cosine"}, ["'lr_schedule'", "'linear'"]),
        ({"shield": "yes"}, ["'shield'", "true or false"]),
        ({"shield_penalty": 1.0}, ["'shield_penalty'"]),
        ({"seed": 1000}, ["'seed'", "out of range"]),
        ({"eval_seed": 5}, ["'eval_seed'"]),
        ({"eval_seed": FINAL_EVAL_SEED - 3, "eval_episodes": 10}, ["reserved for final evaluations"]),
        ({"net_arch": {"pi": [64]}}, ["'net_arch'"]),
        ({"n_envs": 1, "n_steps": 16, "batch_size": 64}, ["'batch_size'"]),
        ({"env": {"traffic_densty": 5}}, ["env: unknown config key 'traffic_densty'", "traffic_density"]),
        ({"env": {"traffic_density": -5}}, ["env: config key 'traffic_density'", "out of range"]),
        ({"env": [1, 2]}, ["'env' must be a mapping"]),
        ({"backend": "carla"}, ["'backend'", "'sumo'"]),
        ({"env": {"sumo_lateral_resolution": 0.5}}, ["env: unknown config key 'sumo_lateral_resolution'"]),
        (
            {"backend": "sumo", "env": {"sumo_lateral_resolution": 50.0}},
            ["env: config key 'sumo_lateral_resolution'", "out of range"],
        ),
    ],
)
def test_bad_config_names_the_key(data, words):
    with pytest.raises(TrainConfigError) as error:
        config_from_dict(data)
    for word in words:
        assert word in str(error.value)


def test_overrides_and_env_merge():
    assert parse_override("n_steps=256") == {"n_steps": 256}
    assert parse_override("env.traffic_density=10") == {"env": {"traffic_density": 10}}
    assert parse_override("net_arch=[32, 32]") == {"net_arch": [32, 32]}
    with pytest.raises(TrainConfigError, match="KEY=VALUE"):
        parse_override("n_steps")
    cfg = config_from_dict({"env": {"lanes_count": 4}}, config_from_dict({"env": {"traffic_density": 10.0}}))
    assert cfg.env == {"traffic_density": 10.0, "lanes_count": 4}
    assert config_from_dict({"net_arch": [32]}).net_arch == {"pi": [32], "vf": [32]}


def test_sumo_backend_takes_its_own_env_keys():
    cfg = config_from_dict({"backend": "sumo", "env": {"sumo_lateral_resolution": 0.5, "traffic_density": 10.0}})
    assert cfg.backend == "sumo" and cfg.env["sumo_lateral_resolution"] == 0.5
    assert "backend" in training.RESUME_FIXED  # a run does not switch simulators half-way


def test_a_total_that_is_not_a_whole_number_of_rollouts_is_announced(tmp_path, caplog):
    """`train --backend batched --timesteps 4096` collects one whole 64 x 512 rollout: it says so before training."""
    cfg, _ = resolve_run_config(tmp_path / "run", False, [{"backend": "batched", "total_timesteps": 4096}])
    assert cfg.final_timesteps == 32768
    assert "total_timesteps 4096 is not a multiple of a rollout (n_steps * n_envs = 512 * 64)" in caplog.text
    assert "the run ends at 32768 timesteps" in caplog.text
    caplog.clear()
    cfg, _ = resolve_run_config(tmp_path / "run", False, [{"n_envs": 2, "n_steps": 64, "total_timesteps": 256}])
    assert cfg.final_timesteps == 256 and "not a multiple" not in caplog.text


def test_seed_ranges_are_disjoint():
    # The largest training seed stays below the evaluation seeds, which stay below the reserved range.
    assert training_seed(999, 99, 99) < EVAL_SEED < FINAL_EVAL_SEED
    assert training_seed(3, 1, 2) == 30102


def test_linear_anneal_is_a_function_of_global_progress():
    schedule = LinearAnneal(1e-4)
    assert schedule(1.0) == pytest.approx(1e-4) and schedule(0.0) == 0.0 and schedule(0.25) == pytest.approx(2.5e-5)


def test_cli_config_errors_are_one_line(tmp_path, capsys):
    bad = write_config(tmp_path, {"n_epoch": 3})
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'n_epoch'" in err
    assert main(["train", "--set", "env.lanes=4", "--out", str(tmp_path / "run")]) == 2
    assert "unknown config key 'lanes'" in capsys.readouterr().err
    assert main(["train", "--config", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "run")]) == 2
    assert main(["train", "--resume", "--out", str(tmp_path / "nothing")]) == 2
    assert "nothing to resume" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ runs
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A 256-step run, then resumed to 384 steps (n_envs 1)."""
    tmp = tmp_path_factory.mktemp("train")
    config = write_config(tmp, TINY)
    out = tmp / "run"
    logged = io.StringIO()  # the CLI's log handler writes to the current sys.stderr
    system_tmp, tempfile.tempdir = tempfile.tempdir, str(tmp / "system_tmp")
    (tmp / "system_tmp").mkdir()
    try:
        with contextlib.redirect_stderr(logged):
            assert main(["train", "--config", str(config), "--out", str(out), "--seed", "3"]) == 0
            first = json.loads((out / "metrics.json").read_text())
            assert main(["train", "--resume", "--out", str(out), "--timesteps", "384"]) == 0
    finally:
        tempfile.tempdir = system_tmp
    FINISHED_RUN_LOG.append(logged.getvalue())
    return out, first, json.loads((out / "metrics.json").read_text())


#: What the CLI showed of the finished_run fixture's two runs on stderr.
FINISHED_RUN_LOG: list[str] = []


def test_a_run_leaves_nothing_in_the_temporary_directory(finished_run):
    # (SB3 alone leaves an empty SB3-<date> folder there for each run without TensorBoard.)
    assert list((finished_run[0].parent / "system_tmp").glob("SB3-*")) == []


def test_train_shows_its_progress_messages_through_logging(finished_run):
    out = finished_run[0]
    lines = FINISHED_RUN_LOG[-1].splitlines()
    assert len(lines) == 4, lines
    assert lines[0].startswith("highway-lc: trained 256 timesteps in ") and lines[0].endswith(f" s; outputs in {out}")
    assert lines[1:3] == [
        "highway-lc: resuming with changed settings: total_timesteps",
        f"highway-lc: resuming {out} at 256 timesteps (segment 1)",
    ]
    assert lines[3].startswith("highway-lc: trained 384 timesteps in ")


def test_run_writes_every_output(finished_run):
    out, first, _ = finished_run
    assert first["timesteps"] == 256 and first["finished"]
    for name in (
        "final_model.zip",
        "best_model.zip",
        "checkpoint.json",
        "config.yaml",
        "metrics.json",
        "plots/rewards.png",
        "plots/training.png",
    ):
        assert (out / name).is_file(), name
    assert (out / "plots" / "rewards.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert first["wall_time_s"] > 0 and first["best_evaluation"] is not None
    # Evaluations: the untrained policy, then every 128 steps; on the evaluation seeds, with the shield.
    assert [e["timesteps"] for e in first["evaluations"]] == [0, 128, 256]
    assert all(e["seed"] == EVAL_SEED and e["shield"] for e in first["evaluations"])
    assert first["seeds"]["training_first_reset"] == [30000]
    # Per-rollout history with SB3's loss, and per-episode reward components summed from info["rewards"].
    assert [r["timesteps"] for r in first["rollouts"]] == [64, 128, 192, 256]
    assert all(np.isfinite(r["loss"]) for r in first["rollouts"])
    episode = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    assert episode["return"] == pytest.approx(episode["comfort"] + episode["efficiency"] + episode["safety"], abs=1e-3)


def test_resume_continues_steps_schedule_and_history(finished_run):
    out, first, second = finished_run
    assert second["timesteps"] == 384 and second["segments"] == 2
    assert second["seeds"]["training_first_reset"] == [30000, 30100]  # a new segment never replays the first's seeds
    assert second["rollouts"][: len(first["rollouts"])] == first["rollouts"]
    assert second["evaluations"][: len(first["evaluations"])] == first["evaluations"]
    assert [e["timesteps"] for e in second["evaluations"]][-1] == 384
    assert second["wall_time_s"] > first["wall_time_s"]
    # The learning rate continues from the global progress (t / total_timesteps), it does not restart.
    for row in second["rollouts"][len(first["rollouts"]) :]:
        assert row["learning_rate"] == pytest.approx(1e-4 * (1 - row["timesteps"] / 384))
    for row in first["rollouts"]:
        assert row["learning_rate"] == pytest.approx(1e-4 * (1 - row["timesteps"] / 256))
    checkpoints = sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
    assert checkpoints[-1] == "model_000000384.zip"


def test_model_loads_and_acts(finished_run):
    import gymnasium as gym
    from stable_baselines3 import PPO

    out, _, _ = finished_run
    model = PPO.load(out / "final_model.zip", device="cpu")
    assert model.num_timesteps == 384
    env = gym.make("highway_lc:exit-lane-change-v0", config=TINY_ENV)
    obs, _ = env.reset(seed=FINAL_EVAL_SEED)
    action, _ = model.predict(obs, deterministic=True)
    env.step(int(action))
    env.close()


def test_run_guards(finished_run, capsys):
    out, _, _ = finished_run
    # A fresh run never overwrites one; a resume cannot change what defines the experiment.
    assert main(["train", "--out", str(out)]) == 2
    assert "already holds a training run" in capsys.readouterr().err
    assert main(["train", "--out", str(out), "--resume", "--no-shield"]) == 2
    assert "cannot change shield" in capsys.readouterr().err
    # Resuming a finished run is a no-op that rewrites the outputs.
    cfg, changed = resolve_run_config(out, True, [])
    assert changed == [] and cfg.total_timesteps == 384
    assert main(["train", "--out", str(out), "--resume"]) == 0
    state = json.loads((out / "checkpoint.json").read_text())
    assert state["num_timesteps"] == 384 and state["model"].endswith("model_000000384.zip") and state["finished"]
    assert not (out / "checkpoints" / "model_000000000.zip").exists()


def test_interrupt_saves_a_checkpoint_and_resume_continues(tmp_path, monkeypatch):
    """Ctrl-C during training: a checkpoint at the current step, from which --resume continues."""
    calls = []
    real = training.callback.evaluate  # where the callback looks it up

    def interrupting(policy, cfg):
        calls.append(policy.num_timesteps)
        if calls.count(128) == 1 and policy.num_timesteps == 128:
            raise KeyboardInterrupt
        return real(policy, cfg)

    monkeypatch.setattr(training.callback, "evaluate", interrupting)
    out = tmp_path / "run"
    cfg, _ = resolve_run_config(out, False, [{**TINY, "eval_episodes": 1, "n_steps": 64, "total_timesteps": 192}])
    with pytest.raises(KeyboardInterrupt):
        training.train(cfg, out)
    state = json.loads((out / "checkpoint.json").read_text())
    assert state["num_timesteps"] == 128 and (out / state["model"]).is_file() and not state["finished"]
    assert (out / "plots" / "training.png").is_file()
    cfg, _ = resolve_run_config(out, True, [])
    metrics = training.train(cfg, out, resume=True)
    assert metrics["timesteps"] == 192 and metrics["finished"]
    assert [e["timesteps"] for e in metrics["evaluations"]] == [0, 128, 192]  # the interrupted evaluation is redone
    assert calls == [0, 128, 128, 192]


def test_a_run_can_start_from_another_runs_networks(finished_run, tmp_path):
    """``--init-model``: the new run's first evaluation (of the untrained... here: the loaded networks) is
    the earlier run's last one, on the same seeds; the file's digest is recorded; a resume keeps it."""
    import hashlib

    source, _, earlier = finished_run
    model = source / "final_model.zip"
    config = write_config(tmp_path, {**TINY, "total_timesteps": 64})
    out = tmp_path / "curriculum"
    assert main(["train", "--config", str(config), "--out", str(out), "--init-model", str(model)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    start, last = metrics["evaluations"][0], earlier["evaluations"][-1]
    assert start["timesteps"] == 0 and last["timesteps"] == 384
    for key in ("success_rate", "collision_rate", "average_return", "decisions", "shield_interventions"):
        assert start[key] == pytest.approx(last[key]), key
    digest = hashlib.sha256(model.read_bytes()).hexdigest()
    assert metrics["init_model"] == {"path": str(model), "sha256": digest}
    assert json.loads((out / "init_model.json").read_text())["sha256"] == digest
    assert metrics["config"]["init_model"] == str(model)
    # A resume continues from its checkpoint: it may not swap the model it started from.
    assert main(["train", "--out", str(out), "--resume", "--init-model", str(tmp_path / "other.zip")]) == 2
    assert main(["train", "--out", str(out), "--resume", "--timesteps", "128"]) == 0
    assert json.loads((out / "metrics.json").read_text())["init_model"]["sha256"] == digest


def test_init_model_pretrained_is_the_shipped_model(finished_run, tmp_path, monkeypatch):
    """``--init-model pretrained`` fine-tunes the shipped model (here a stand-in with this run's networks)."""
    import highway_lc.policies.loading as loading

    model = finished_run[0] / "final_model.zip"
    monkeypatch.setattr(loading, "PRETRAINED_MODEL", model)
    config = write_config(tmp_path, {**TINY, "total_timesteps": 64})
    out = tmp_path / "fine_tuned"
    assert main(["train", "--config", str(config), "--out", str(out), "--init-model", "pretrained"]) == 0
    recorded = json.loads((out / "metrics.json").read_text())["init_model"]
    assert recorded == {"path": "pretrained", "sha256": file_sha256(model)}


def test_a_bad_init_model_is_a_one_line_error(finished_run, tmp_path, capsys):
    model = finished_run[0] / "final_model.zip"
    config = write_config(tmp_path, {**TINY, "total_timesteps": 64})
    text = tmp_path / "notes.zip"
    text.write_text("not a model")
    for path, extra, words in (
        (tmp_path / "missing.zip", [], "No such file"),
        (text, [], "is not a saved SB3 model"),
        (model, ["--set", "net_arch=[32]"], "do not fit this run's net_arch"),
    ):
        out = tmp_path / f"run_{len(words)}"
        assert main(["train", "--config", str(config), "--out", str(out), "--init-model", str(path), *extra]) == 2
        err = capsys.readouterr().err
        assert "init_model" in err and words in err and len(err.strip().splitlines()) == 1, err
        assert not (out / "checkpoint.json").exists() and not (out / "config.yaml").exists()
        # ... so the same directory takes a run once the model is right
        assert main(["train", "--config", str(config), "--out", str(out), "--init-model", str(model)]) == 0
        capsys.readouterr()
    assert main(["train", "--config", str(config), "--out", str(tmp_path / "empty"), "--set", "init_model=' '"]) == 2
    assert "'init_model' must be the path" in capsys.readouterr().err


def test_two_envs_without_shield(tmp_path):
    """The ablation on SubprocVecEnv workers: no shield in training nor in evaluation."""
    config = write_config(tmp_path, {**TINY, "n_envs": 2, "total_timesteps": 128, "eval_freq": 0, "tensorboard": True})
    out = tmp_path / "run"
    assert main(["train", "--config", str(config), "--out", str(out), "--no-shield"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["timesteps"] == 128 and metrics["n_envs"] == 2 and not metrics["shield"]
    assert metrics["seeds"]["training_first_reset"] == [0]  # workers 0 and 1: seeds 0 and 1
    assert metrics["evaluations"] == [] and (out / "best_model.zip").is_file()
    pytest.importorskip("tensorboard")  # TensorBoard logs are written when it is installed (the test extra has it)
    assert list((out / "tensorboard").glob("PPO_*/events.*"))


def test_training_on_the_sumo_backend(tmp_path):
    """One SUMO env (in a worker process: libsumo runs one simulation per process) and a periodic evaluation on SUMO."""
    pytest.importorskip("libsumo")
    config = write_config(tmp_path, {**TINY, "total_timesteps": 128, "eval_episodes": 1})
    out = tmp_path / "run"
    assert main(["train", "--config", str(config), "--out", str(out), "--backend", "sumo"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["timesteps"] == 128 and metrics["config"]["backend"] == "sumo"
    assert [e["backend"] for e in metrics["evaluations"]] == ["sumo", "sumo"]  # at step 0 and at step 128


@pytest.mark.slow(reason="a statistical check: a short training must beat the untrained policy (minutes)")
def test_training_improves_success_over_untrained(tmp_path):
    """A short run on the light scenario beats the untrained policy (evaluation at step 0)."""
    env = {"terminate_on_success": True, "traffic_density": 10.0, "onramp_flow": 200.0}
    cfg, _ = resolve_run_config(
        tmp_path / "run",
        False,
        [
            {
                "total_timesteps": 30_000,
                "n_envs": 2,
                "shield": False,
                "eval_freq": 30_000,
                "eval_episodes": 30,
                "progress_bar": False,
                "tensorboard": False,
                "env": env,
            }
        ],
    )
    metrics = training.train(cfg, tmp_path / "run")
    start, end = metrics["evaluations"][0], metrics["evaluations"][-1]
    assert end["success_rate"] - end["collision_rate"] > start["success_rate"] - start["collision_rate"]


def test_seed_ranges_are_disjoint_and_ordered():
    from highway_lc.experiments import seeds

    assert training_seed(seeds.MAX_RUN_SEEDS - 1, seeds.SEGMENT_STRIDE - 1, seeds.SEGMENT_STRIDE - 1) < seeds.EVAL_SEED
    assert seeds.EVAL_SEED < seeds.FINAL_EVAL_SEED < seeds.TUNING_SEED
    assert TrainConfig().eval_seed == seeds.EVAL_SEED
