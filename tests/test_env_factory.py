"""The one env factory (highway_lc.experiments.env_factory.make_env): backends, wrappers, errors, workers."""

import pickle
import subprocess
import sys
from functools import partial

import pytest

from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.experiments.env_factory import make_env
from highway_lc.policies.prediction import TrajectoryPredictor
from highway_lc.policies.shield import SafetyShield
from highway_lc.policies.worst_case import WorstCasePredictor

LIGHT = {"traffic_density": 5.0, "onramp_flow": 0.0}


def test_default_is_the_bare_scenario_with_the_config():
    env = make_env(config=LIGHT)
    try:
        assert isinstance(env.unwrapped, ExitLaneChangeEnv)
        assert env.unwrapped.config["traffic_density"] == 5.0
        assert not any(isinstance(e, SafetyShield) for e in _wrappers(env))
    finally:
        env.close()


def test_shield_then_monitor_outermost():
    from stable_baselines3.common.monitor import Monitor

    env = make_env("highway-env", LIGHT, shield=True, shield_penalty=-2.0, monitor=True)
    try:
        assert isinstance(env, Monitor) and isinstance(env.env, SafetyShield)
        assert env.env.penalty == -2.0
        env.reset(seed=1)
        _, _, _, _, info = env.step(0)
        assert "shield" in info
    finally:
        env.close()


@pytest.mark.parametrize(
    ("shield", "mode", "predictor"),
    [
        (True, "model", TrajectoryPredictor),
        ("model", "model", TrajectoryPredictor),
        ("worst-case", "worst-case", WorstCasePredictor),
    ],
)
def test_the_shield_argument_selects_the_mode_and_its_predictor(shield, mode, predictor):
    # A regression: ``shield and not {}`` once turned "worst-case" into True, so every worst-case run
    # (evaluate, stress, render) ran the model shield under the worst-case label.
    env = make_env("highway-env", LIGHT, shield=shield)
    try:
        assert isinstance(env, SafetyShield) and env.mode == mode
        assert type(env.predictor) is predictor
    finally:
        env.close()


def test_bad_backend_and_bad_config_name_the_problem():
    with pytest.raises(ValueError, match="unknown backend 'carla'"):
        make_env("carla")
    with pytest.raises(ValueError, match="traffic_densty"):
        make_env(config={"traffic_densty": 3})


def _wrappers(env):
    while hasattr(env, "env"):
        yield env
        env = env.env


def test_a_pickled_factory_builds_the_env_in_a_fresh_interpreter():
    # What a SubprocVecEnv or evaluation worker does: no `import highway_lc` before unpickling.
    factory = pickle.dumps(partial(make_env, "highway-env", LIGHT, True))
    code = (
        "import pickle, sys\n"
        "env = pickle.loads(sys.stdin.buffer.read())()\n"
        "env.reset(seed=0)\n"
        "print(type(env).__name__, type(env.unwrapped).__name__)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], input=factory, capture_output=True, check=True)
    assert result.stdout.decode().split() == ["SafetyShield", "ExitLaneChangeEnv"]
