"""Evaluation of a policy on seeded episodes: success and collision rates with confidence intervals.

Episode ``i`` of an evaluation with seed ``S`` is reset with seed ``S + i``, so two policies evaluated
with the same seed meet the same initial traffic (the traffic then reacts to each policy differently).
Models act deterministically (``deterministic=True``).

A *policy* is anything with Stable-Baselines3's ``predict(observation, deterministic=True)``: a
:mod:`highway_lc.policies.baselines` policy or an SB3 model. :func:`~highway_lc.policies.loading.resolve_policy`
builds one from a name (``keep``, ``change``, ``gap``, ``ttc``, ``pretrained``) or a model file.

SB3 model files are pickles: loading one runs code from it, so load only files you trust.

The package's modules, by concept (the package imports none of them: import each name from where it is
defined): :mod:`~highway_lc.experiments.evaluation.rollouts` (episodes, worker processes,
:func:`~highway_lc.experiments.evaluation.rollouts.evaluate_policy`),
:mod:`~highway_lc.experiments.evaluation.statistics` (episode results, Wilson intervals, summaries),
:mod:`~highway_lc.experiments.evaluation.episode_log` (the resumable log of a running evaluation) and
:mod:`~highway_lc.experiments.evaluation.sweeps` (threshold sweeps of the rule baselines). Policies from
names and model files are :mod:`highway_lc.policies.loading`'s; the reports of evaluations are
:mod:`highway_lc.experiments.analysis`'s.
"""
