"""Domain-randomised training: the ``domain_randomization`` training key reaches the batch's envs, one level
per env (round-robin), and is checked as the batch checks it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from highway_lc.backends.batched import drivers
from highway_lc.backends.batched.accepts import batched_config
from highway_lc.experiments.training.loop import make_vec_env
from highway_lc.experiments.training.train_config import (
    RESUME_FIXED,
    TrainConfig,
    TrainConfigError,
    config_from_dict,
    load_config_file,
)

ROBUST = Path(__file__).resolve().parent.parent / "configs" / "ppo_robust.yaml"


def test_robust_config_is_the_paper_run_with_the_ladders_middle_levels():
    cfg = config_from_dict(load_config_file(ROBUST))
    assert (cfg.total_timesteps, cfg.n_envs, cfg.backend, cfg.shield) == (2_000_000, 64, "batched", False)
    assert (cfg.n_steps, cfg.batch_size, cfg.learning_rate) == (64, 256, 4e-4)
    levels = cfg.domain_randomization
    assert levels[0] == {} and len(levels) == 7
    assert sorted(lv.get("traffic_reaction_delay", 0.0) for lv in levels) == [0.0] * 5 + [0.3, 0.6]
    assert sorted(lv.get("brake_check_rate", 0.0) for lv in levels) == [0.0] * 5 + [0.02, 0.05]
    assert sorted(lv.get("idm_spread", 0.0) for lv in levels) == [0.0] * 5 + [0.1, 0.2]


def test_each_training_env_gets_its_assigned_level():
    cfg = config_from_dict(load_config_file(ROBUST))
    vec_env = make_vec_env(cfg)
    sim = vec_env.venv.sim
    base = batched_config(cfg.env)
    levels = cfg.domain_randomization
    expected = [{**base, **levels[e % len(levels)]} for e in range(64)]
    assert sim.env_configs == expected
    np.testing.assert_array_equal(sim.state.driver_params, drivers.level_parameters(expected))
    assert (sim.state.driver_params[1::7, drivers.D_DELAY] == 3).all()  # 0.3 s at 10 Hz
    assert (sim.state.driver_params[0::7] == sim.state.driver_params[0]).all()
    assert sim.state.driver_params[0, drivers.D_BRAKE_PROBABILITY] == 0.0 == sim.state.driver_params[0, 0]
    assert "domain_randomization" in RESUME_FIXED


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"domain_randomizaton": [{}]}, "did you mean 'domain_randomization'"),
        ({"domain_randomization": [{"idm_sprad": 0.1}]}, "did you mean 'idm_spread'"),
        ({"domain_randomization": [{"brake_check_rate": 5.0}]}, "brake_check_rate"),
        ({"domain_randomization": [{"traffic_politeness": 0.5}]}, "cannot differ between the envs"),
        ({"domain_randomization": {"idm_spread": 0.1}}, "domain_randomization"),
        ({"domain_randomization": [{}], "backend": "highway-env"}, "needs backend: batched"),
    ],
)
def test_bad_domain_randomization_is_refused_by_name(data, message):
    with pytest.raises(TrainConfigError, match=message):
        config_from_dict(data)


def test_shielded_training_batch_takes_the_levels_too():
    cfg = config_from_dict({"n_envs": 2, "shield": True, "domain_randomization": [{}, {"idm_spread": 0.1}]})
    sim = make_vec_env(cfg).venv.sim
    assert sim.shield and list(sim.state.driver_params[:, drivers.D_SPREAD]) == [0.0, 0.1]


def test_no_randomization_by_default():
    assert TrainConfig().domain_randomization == []
    sim = make_vec_env(config_from_dict({"n_envs": 2})).venv.sim
    assert not sim.state.driver_params[:, [drivers.D_DELAY, drivers.D_BRAKE_PROBABILITY, drivers.D_SPREAD]].any()


def test_robust_config_trains_resumes_and_keeps_its_levels(tmp_path, capsys):
    from highway_lc.cli import main

    out = tmp_path / "run"
    tiny = ["--no-progress", "--set", "n_steps=8", "--set", "batch_size=64", "--set", "eval_episodes=2"]
    tiny += ["--set", "env.duration=20", "--set", "eval_freq=0", "--set", "checkpoint_freq=0"]
    assert main(["train", "--config", str(ROBUST), "--out", str(out), "--timesteps", "512", *tiny]) == 0
    saved = load_config_file(out / "config.yaml")
    assert saved["domain_randomization"] == config_from_dict(load_config_file(ROBUST)).domain_randomization
    assert main(["train", "--out", str(out), "--resume", "--timesteps", "1024", "--no-progress"]) == 0
    capsys.readouterr()
    changed = ["--set", "domain_randomization=[{}]"]
    assert main(["train", "--out", str(out), "--resume", "--timesteps", "2048", "--no-progress", *changed]) == 2
    assert "--resume cannot change domain_randomization" in capsys.readouterr().err


WORST_CASE = ROBUST.parent / "ppo_worst_case_shield.yaml"


def test_worst_case_config_trains_behind_the_worst_case_shield_and_keeps_its_mode(tmp_path, capsys):
    from highway_lc.cli import main

    cfg = config_from_dict(load_config_file(WORST_CASE))
    assert (cfg.backend, cfg.shield, cfg.shield_mode, cfg.init_model) == ("batched", True, "worst-case", "pretrained")
    out = tmp_path / "run"
    tiny = ["--no-progress", "--set", "n_steps=8", "--set", "batch_size=64", "--set", "eval_episodes=2"]
    tiny += ["--set", "env.duration=20", "--set", "eval_freq=0", "--set", "checkpoint_freq=0"]
    assert main(["train", "--config", str(WORST_CASE), "--out", str(out), "--timesteps", "512", *tiny]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["shield_mode"] == "worst-case"
    assert cfg.shield_argument == "worst-case"  # what the env factory and the evaluations are given
    assert config_from_dict({"shield": False, "shield_mode": "worst-case"}).shield_argument is False
    capsys.readouterr()
    changed = ["--set", "shield_mode=model"]
    assert main(["train", "--out", str(out), "--resume", "--timesteps", "1024", "--no-progress", *changed]) == 2
    assert "--resume cannot change shield_mode" in capsys.readouterr().err


def test_a_bad_shield_mode_is_refused_by_name(tmp_path, capsys):
    from highway_lc.cli import main

    argv = ["train", "--out", str(tmp_path / "run"), "--set", "shield_mode=robust", "--timesteps", "64"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "shield_mode" in err and "worst-case" in err and len(err.strip().splitlines()) == 1
