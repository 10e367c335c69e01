"""Experiments on the scenario: the one env factory (:mod:`~highway_lc.experiments.env_factory`), Safe PPO
training (:mod:`~highway_lc.experiments.training`), seeded rollouts (:mod:`~highway_lc.experiments.rollouts`),
their statistics (:mod:`~highway_lc.experiments.statistics`) and reports (:mod:`~highway_lc.experiments.reports`),
threshold sweeps (:mod:`~highway_lc.experiments.sweeps`), Table II comparisons
(:mod:`~highway_lc.experiments.comparison`), the highway-env vs SUMO comparison
(:mod:`~highway_lc.experiments.crosssim`) and episode rendering (:mod:`~highway_lc.experiments.rendering`);
:mod:`~highway_lc.experiments.evaluation` re-exports the evaluation's names. Training and rendering are
imported on use (torch, plots)."""

from __future__ import annotations

from highway_lc.experiments.evaluation import PRETRAINED_MODEL, evaluate_policy, resolve_policy

__all__ = ["PRETRAINED_MODEL", "evaluate_policy", "resolve_policy"]
