"""rl-zoo3 on the shipped hyperparameter file: train, enjoy and -optimize, run as a user types them.

Each command runs in a subprocess for a few hundred steps on the tiny scenario of the training tests
(passed with ``--env-kwargs``); the hyperparameters themselves are the shipped file's.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
import yaml

pytest.importorskip("rl_zoo3", reason='rl-zoo3 is not installed (pip install -e ".[zoo]")')

from test_training import TINY_ENV  # noqa: E402  (the tests directory is on sys.path)

from highway_lc.experiments.training import TrainConfig  # noqa: E402
from highway_lc.integrations.zoo import HYPERPARAMS_FILE, hyperparams  # noqa: E402

ENV_KWARGS = f"config:{TINY_ENV!r}"


def zoo(tmp_path, module: str, *args: str, env: str = "exit-lane-change-v0") -> str:
    """Run ``python -m rl_zoo3.<module>`` on ``env`` in ``tmp_path``; its output (stdout + stderr)."""
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            f"rl_zoo3.{module}",
            "--algo",
            "ppo",
            "--env",
            env,
            "--gym-packages",
            "highway_lc",
            *args,
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-3000:]
    return output


def test_hyperparams_are_table_one_as_highway_lc_train_uses_it():
    default = TrainConfig()
    params = hyperparams["exit-lane-change-v0"]
    for key in (
        "n_steps",
        "batch_size",
        "n_epochs",
        "gamma",
        "gae_lambda",
        "clip_range",
        "ent_coef",
        "vf_coef",
        "max_grad_norm",
        "normalize_advantage",
    ):
        assert params[key] == getattr(default, key), key
    kind, _, value = params["learning_rate"].partition("_")  # the zoo's "lin_<initial>": annealed to 0
    assert (kind, float(value)) == ("lin", default.learning_rate) and default.lr_schedule == "linear"
    assert f"net_arch=dict(pi={default.net_arch['pi']}, vf={default.net_arch['vf']})" in params["policy_kwargs"]
    assert "nn.Tanh" in params["policy_kwargs"] and default.activation == "tanh"
    assert params["env_wrapper"] == [{"highway_lc.policies.shield.SafetyShield": {"penalty": default.shield_penalty}}]
    # The batched backend: the same Table I, its compiled shield an env argument instead of the wrapper.
    batched = dict(hyperparams["exit-lane-change-batched-v0"])
    assert batched.pop("env_kwargs") == {"shield": True, "shield_penalty": default.shield_penalty}
    assert batched == {k: v for k, v in params.items() if k != "env_wrapper"}
    # The module's dict is the file's, and `python -m highway_lc.integrations.zoo` prints the file's path.
    assert yaml.safe_load(HYPERPARAMS_FILE.read_text()) == hyperparams
    printed = subprocess.run(
        [sys.executable, "-m", "highway_lc.integrations.zoo"], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert printed == str(HYPERPARAMS_FILE)


def test_the_zoo_wraps_each_env_in_the_shield():
    import gymnasium as gym
    from rl_zoo3.utils import get_wrapper_class

    from highway_lc.policies.shield import SafetyShield

    wrapper = get_wrapper_class(dict(hyperparams["exit-lane-change-v0"]))
    env = wrapper(gym.make("highway_lc:exit-lane-change-v0", config=TINY_ENV))
    assert isinstance(env, SafetyShield) and env.penalty == -1.0
    env.reset(seed=0)
    assert "shield" in env.step(2)[4]
    env.close()


def test_the_zoo_makes_the_batched_env_shielded():
    import gymnasium as gym
    from rl_zoo3.utils import get_wrapper_class

    params = dict(hyperparams["exit-lane-change-batched-v0"])
    assert get_wrapper_class(params) is None  # no SafetyShield around the batched env: its own shield
    # As the zoo's make_vec_env does: gym.make(env id, **env_kwargs).
    env = gym.make("highway_lc:exit-lane-change-batched-v0", **params["env_kwargs"], config=TINY_ENV)
    env.reset(seed=0)
    info = env.step(2)[4]
    assert set(info["shield"]) == {"intervened", "proposed_action", "executed_action", "penalty"}
    assert env.unwrapped.action_masks().shape == (6,)
    env.close()


def test_zoo_train_then_enjoy_off_screen(tmp_path):
    output = zoo(
        tmp_path,
        "train",
        "--conf-file",
        str(HYPERPARAMS_FILE),
        "-n",
        "256",
        "-params",
        "n_steps:64",
        "--seed",
        "1",
        "--eval-freq",
        "-1",
        "-f",
        "logs",
        "--env-kwargs",
        ENV_KWARGS,
    )
    run = tmp_path / "logs" / "ppo" / "exit-lane-change-v0_1"
    assert re.search(r"total_timesteps\s*\| 256 ", output) and (run / "exit-lane-change-v0.zip").is_file()
    saved = (run / "exit-lane-change-v0" / "config.yml").read_text()
    assert "highway_lc.policies.shield.SafetyShield" in saved  # enjoy rebuilds the shielded env from it
    output = zoo(tmp_path, "enjoy", "-f", "logs", "--exp-id", "1", "--no-render", "-n", "150")
    assert "Episode Reward" in output and "Success rate" in output


def test_zoo_optimize_runs_trials(tmp_path):
    # The random sampler with seed 2 draws n_steps = 32 in both trials (the zoo samples up to 4096).
    output = zoo(
        tmp_path,
        "train",
        "--conf-file",
        "highway_lc.integrations.zoo",
        "-optimize",
        "--n-trials",
        "2",
        "--n-timesteps",
        "64",
        "--sampler",
        "random",
        "--pruner",
        "none",
        "--seed",
        "2",
        "--eval-episodes",
        "1",
        "--n-evaluations",
        "1",
        "-f",
        "logs",
        "--env-kwargs",
        ENV_KWARGS,
    )
    assert "Number of finished trials:  2" in output
    assert list((tmp_path / "logs" / "ppo").glob("report_exit-lane-change-v0_2-trials-64-random-none_*.csv"))


@pytest.mark.slow(
    reason="rl-zoo3 training on the batched backend, compiling its kernels in a fresh process (about two minutes)"
)
def test_zoo_trains_on_the_batched_backend(tmp_path):
    # Slow: the batched kernels compile on their first step in a fresh install (about 2 minutes).
    output = zoo(
        tmp_path,
        "train",
        "--conf-file",
        "highway_lc.integrations.zoo",
        "-n",
        "128",
        "-params",
        "n_steps:64",
        "--seed",
        "1",
        "--eval-freq",
        "-1",
        "-f",
        "logs",
        env="exit-lane-change-batched-v0",
    )
    assert re.search(r"total_timesteps\s*\| 128 ", output)
    run = tmp_path / "logs" / "ppo" / "exit-lane-change-batched-v0_1"
    assert (run / "exit-lane-change-batched-v0.zip").is_file()
    assert "shield" in (run / "exit-lane-change-batched-v0" / "config.yml").read_text()  # trained shielded
