"""highway-lc: the mandatory exit lane change of Ye et al. (IEEE IV 2020) as a highway-env scenario.

``import highway_lc`` registers the environments (idempotently), so that
``gym.make("highway_lc:exit-lane-change-v0")`` works in any process, SubprocVecEnv workers included.
"""

from __future__ import annotations

from highway_lc.backends.fast_road import FastRoad, accelerate
from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.envs.registration import ENV_IDS, register_envs
from highway_lc.experiments.evaluation.rollouts import evaluate_policy
from highway_lc.policies.baselines import ChangePolicy, GapBaseline, KeepPolicy, TTCBaseline, make_policy
from highway_lc.policies.shield import SafetyShield, TrajectoryPredictor
from highway_lc.version import __version__

register_envs()

__all__ = [
    "ChangePolicy",
    "GapBaseline",
    "KeepPolicy",
    "TTCBaseline",
    "evaluate_policy",
    "make_policy",
    "ENV_IDS",
    "ExitLaneChangeEnv",
    "FastRoad",
    "accelerate",
    "SafetyShield",
    "TrajectoryPredictor",
    "register_envs",
    "__version__",
]
