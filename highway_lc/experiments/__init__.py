"""Experiments on the scenario: Safe PPO training (:mod:`~highway_lc.experiments.training`), evaluation
with statistics and reports (:mod:`~highway_lc.experiments.evaluation`), the highway-env vs SUMO
comparison (:mod:`~highway_lc.experiments.crosssim`) and episode rendering
(:mod:`~highway_lc.experiments.rendering`). Training and rendering are imported on use (torch, plots)."""

from __future__ import annotations

from highway_lc.experiments.evaluation import PRETRAINED_MODEL, evaluate_policy, resolve_policy

__all__ = ["PRETRAINED_MODEL", "evaluate_policy", "resolve_policy"]
