"""MaskablePPO (``highway-lc train --algo maskable-ppo``): the shield's masks instead of its replacements.

Same outputs and resume as PPO runs; evaluate and compare load the model and, behind the shield, give
it the masks, so the shield never has to replace an action.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

pytest.importorskip("sb3_contrib")

from test_training import TINY, write_config  # noqa: E402  (the tests directory is on sys.path)

from highway_lc.cli import main  # noqa: E402
from highway_lc.experiments.training import FINAL_EVAL_SEED, resolve_run_config  # noqa: E402
from highway_lc.experiments.training.run_files import EPISODES_FILE, read_episode_log  # noqa: E402

#: The tiny scenario with dense traffic: masks that exclude actions are frequent.
DENSE = {
    **TINY,
    "total_timesteps": 128,
    "eval_freq": 64,
    "checkpoint_freq": 64,
    "env": {**TINY["env"], "traffic_density": 25.0},
}


@pytest.fixture(scope="module")
def maskable_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("maskable")
    out = tmp / "run"
    assert (
        main(
            [
                "train",
                "--config",
                str(write_config(tmp, DENSE)),
                "--out",
                str(out),
                "--algo",
                "maskable-ppo",
                "--seed",
                "2",
            ]
        )
        == 0
    )
    first = json.loads((out / "metrics.json").read_text())
    assert main(["train", "--resume", "--out", str(out), "--timesteps", "192"]) == 0
    env_file = tmp / "env.yaml"
    env_file.write_text(yaml.safe_dump({"env": DENSE["env"]}))
    return out, first, json.loads((out / "metrics.json").read_text()), env_file


def test_maskable_run_has_the_outputs_of_a_ppo_run_and_resumes(maskable_run):
    out, first, second, _ = maskable_run
    assert first["config"]["algo"] == "maskable-ppo" and first["timesteps"] == 128 and first["finished"]
    for name in (
        "final_model.zip",
        "best_model.zip",
        "checkpoint.json",
        "config.yaml",
        "plots/rewards.png",
        "plots/training.png",
    ):
        assert (out / name).is_file(), name
    assert [e["timesteps"] for e in first["evaluations"]] == [0, 64, 128]
    assert all(np.isfinite(r["loss"]) for r in first["rollouts"])
    # Resume: the steps, the learning-rate schedule and the histories continue.
    assert second["timesteps"] == 192 and second["segments"] == 2
    assert second["rollouts"][: len(first["rollouts"])] == first["rollouts"]
    for row in second["rollouts"][len(first["rollouts"]) :]:
        assert row["learning_rate"] == pytest.approx(1e-4 * (1 - row["timesteps"] / 192))
    # Masked actions are never sampled: the shield never replaced one, in training nor in evaluation.
    count = json.loads((out / "checkpoint.json").read_text())["episodes"]  # the episodes live in episodes.jsonl
    episodes, _ = read_episode_log(out / EPISODES_FILE, count)
    assert episodes and sum(e["interventions"] for e in episodes) == 0
    assert all(e["shield_interventions"] == 0 for e in second["evaluations"])


def test_maskable_model_loads_as_maskable_and_its_masks_bind(maskable_run):
    from sb3_contrib import MaskablePPO

    from highway_lc.experiments.env_factory import make_env
    from highway_lc.experiments.evaluation.rollouts import act
    from highway_lc.policies.loading import load_model

    out, _, _, _ = maskable_run
    model = load_model(out / "final_model.zip")
    assert isinstance(model, MaskablePPO) and model.num_timesteps == 192
    env = make_env(config=DENSE["env"], shield=True)
    restricted = interventions = 0
    for seed in range(FINAL_EVAL_SEED, FINAL_EVAL_SEED + 3):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            mask = env.action_masks()
            restricted += int(not mask.all())
            action = act(model, obs, env)
            assert mask[action]
            obs, _, terminated, truncated, info = env.step(action)
            interventions += info["shield"]["intervened"]
            done = terminated or truncated
    env.close()
    assert restricted > 0 and interventions == 0  # the masks excluded actions, and the policy obeyed them


def test_evaluate_and_compare_take_a_maskable_model(maskable_run, tmp_path, capsys):
    out, _, _, env_file = maskable_run
    model = str(out / "final_model.zip")
    common = ["--episodes", "2", "--config", str(env_file), "--no-progress"]
    assert main(["evaluate", "--policy", model, "--shield", "--json", str(tmp_path / "masked.json"), *common]) == 0
    masked = json.loads((tmp_path / "masked.json").read_text())
    assert masked["episodes"] == 2 and masked["shield_interventions"] == 0
    assert (
        main(["evaluate", "--policy", model, "--json", str(tmp_path / "raw.json"), *common]) == 0
    )  # no shield: the raw policy
    assert json.loads((tmp_path / "raw.json").read_text())["decisions"] > 0
    assert main(["compare", "--policies", f"{model}+shield", "ttc:2", "--out", str(tmp_path / "table"), *common]) == 0
    assert "final_model.zip+shield" in (tmp_path / "table" / "table2.md").read_text()
    capsys.readouterr()


def test_maskable_config_errors_are_one_line(maskable_run, tmp_path, capsys):
    out, _, _, _ = maskable_run
    assert main(["train", "--out", str(tmp_path / "r"), "--algo", "maskable-ppo", "--no-shield", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "'algo'" in err and "shield" in err and len(err.strip().splitlines()) == 1
    assert main(["train", "--out", str(tmp_path / "r"), "--set", "algo=a2c"]) == 2
    assert "'algo'" in capsys.readouterr().err
    with pytest.raises(Exception, match="cannot change algo"):
        resolve_run_config(out, True, [{"algo": "ppo"}])
