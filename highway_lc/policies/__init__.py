"""What drives the ego: the rule-based baselines with the agent's action space
(:mod:`~highway_lc.policies.baselines`), the safety shield that vets every action
(:mod:`~highway_lc.policies.shield`), SB3 models loaded from their files and policies from their command-line
names (:mod:`~highway_lc.policies.loading`), and the shipped Safe PPO model (``models/safe_ppo.zip``)."""

from __future__ import annotations

from highway_lc.policies.baselines import (
    POLICIES,
    ChangePolicy,
    GapBaseline,
    KeepPolicy,
    Policy,
    RuleBaseline,
    TTCBaseline,
    make_policy,
)
from highway_lc.policies.loading import PRETRAINED_MODEL, EvaluationError, load_model, resolve_policy
from highway_lc.policies.shield import SafetyShield, TrajectoryPredictor

__all__ = [
    "POLICIES",
    "PRETRAINED_MODEL",
    "EvaluationError",
    "ChangePolicy",
    "GapBaseline",
    "KeepPolicy",
    "Policy",
    "RuleBaseline",
    "SafetyShield",
    "TTCBaseline",
    "TrajectoryPredictor",
    "load_model",
    "make_policy",
    "resolve_policy",
]
