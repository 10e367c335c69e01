"""Evaluation of a policy on seeded episodes: success and collision rates with confidence intervals.

Episode ``i`` of an evaluation with seed ``S`` is reset with seed ``S + i``, so two policies evaluated
with the same seed meet the same initial traffic (the traffic then reacts to each policy differently).
Models act deterministically (``deterministic=True``).

A *policy* is anything with Stable-Baselines3's ``predict(observation, deterministic=True)``: a
:mod:`highway_lc.policies.baselines` policy or an SB3 model. :func:`resolve_policy` builds one from a name
(``keep``, ``change``, ``gap``, ``ttc``, ``pretrained``) or a model file.

SB3 model files are pickles: loading one runs code from it, so load only files you trust.

The evaluation is split by concept; this module keeps every name importable from here:
:mod:`highway_lc.policies.loading` (policies from names and model files), :mod:`~highway_lc.experiments.rollouts`
(episodes, worker processes, :func:`evaluate_policy`), :mod:`~highway_lc.experiments.statistics` (Wilson
intervals, summaries), :mod:`~highway_lc.experiments.reports` (Markdown, CSV, saved evaluations) and
:mod:`~highway_lc.experiments.sweeps` (threshold sweeps).
"""

from __future__ import annotations

from highway_lc.experiments.reports import (  # noqa: F401
    _pct_ci,
    action_markdown,
    action_rows,
    format_summary,
    read_evaluation_json,
    rows_csv,
    table_csv,
    table_markdown,
    table_rows,
    write_table_csv,
)
from highway_lc.experiments.rollouts import (  # noqa: F401
    MAX_EPISODES,
    MAX_JOBS,
    SEED_LIMIT,
    EvaluationInterrupted,
    _run_episodes,
    _run_parallel,
    _worker_episode,
    _worker_init,
    _worker_state,
    act,
    check_evaluation_size,
    evaluate_policy,
    run_episode,
)
from highway_lc.experiments.statistics import (  # noqa: F401
    REWARD_COMPONENTS,
    EpisodeAccumulator,
    EpisodeResult,
    action_statistics,
    summarize,
    wilson_interval,
)
from highway_lc.experiments.sweeps import (  # noqa: F401
    best_threshold,
    sweep_baseline,
)
from highway_lc.policies.loading import (  # noqa: F401
    _TRAINING_SCHEDULES,
    PRETRAINED_MODEL,
    EvaluationError,
    _is_sb3_model,
    check_model_spaces,
    load_model,
    policy_label,
    resolve_policy,
)

__all__ = [
    "EpisodeResult",
    "EvaluationError",
    "EvaluationInterrupted",
    "MAX_EPISODES",
    "MAX_JOBS",
    "PRETRAINED_MODEL",
    "REWARD_COMPONENTS",
    "SEED_LIMIT",
    "act",
    "best_threshold",
    "check_evaluation_size",
    "check_model_spaces",
    "evaluate_policy",
    "format_summary",
    "load_model",
    "policy_label",
    "read_evaluation_json",
    "resolve_policy",
    "run_episode",
    "summarize",
    "sweep_baseline",
    "table_csv",
    "table_markdown",
    "table_rows",
    "wilson_interval",
    "write_table_csv",
]
