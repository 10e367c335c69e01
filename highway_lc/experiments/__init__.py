"""Experiments on the scenario: the one env factory (:mod:`~highway_lc.experiments.env_factory`), Safe PPO
training (:mod:`~highway_lc.experiments.training`), seeded rollouts (:mod:`~highway_lc.experiments.rollouts`),
their statistics (:mod:`~highway_lc.experiments.statistics`) and reports (:mod:`~highway_lc.experiments.reports`),
threshold sweeps (:mod:`~highway_lc.experiments.sweeps`), Table II comparisons
(:mod:`~highway_lc.experiments.comparison`), the highway-env vs SUMO comparison
(:mod:`~highway_lc.experiments.crosssim`), campaigns of runs (:mod:`~highway_lc.experiments.campaigns`) and
episode rendering (:mod:`~highway_lc.experiments.rendering`); :mod:`~highway_lc.experiments.evaluation`
re-exports the evaluation's names.

The package imports none of its modules (import each from where it is defined): an ``__init__`` that
re-exports its children is imported by every one of them, which made import cycles.
"""
