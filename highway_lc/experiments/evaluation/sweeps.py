"""Threshold sweeps of the rule-based baselines: every threshold on the same episodes, and the rule that
picks the best.
"""

from __future__ import annotations

from highway_lc.experiments.evaluation.rollouts import evaluate_policy
from highway_lc.policies.loading import EvaluationError, resolve_policy


def best_threshold(sweep: dict[float, dict]) -> float:
    """The best threshold of a sweep: highest ``success_rate - collision_rate``.

    Success and collision are not complementary (an episode can also end without either, e.g. by timeout
    or missing the exit), so the score rewards reaching the exit lane and penalises crashing equally.
    Ties: higher success rate, then the smaller threshold. This reproduces the paper's choice of the gap
    baseline (10 m: 90.5% success, 7.1% collisions, over larger thresholds with no collisions but < 70%
    success).

    :param sweep: ``{threshold: metrics}``
    """
    if not sweep:
        raise ValueError("empty sweep")
    return max(
        sweep, key=lambda t: (sweep[t]["success_rate"] - sweep[t]["collision_rate"], sweep[t]["success_rate"], -t)
    )


def sweep_baseline(
    name: str,
    thresholds: list[float],
    env_config: dict | None = None,
    episodes: int = 50,
    seed: int = 0,
    shield: bool = False,
    progress: bool = False,
    jobs: int = 1,
    backend: str = "highway-env",
    num_envs: int | None = None,
    shield_penalty: float = -1.0,
) -> dict:
    """Evaluate a rule-based baseline at each threshold, on the same seeds, and pick the best.

    :param name: ``gap`` or ``ttc``
    :param thresholds: thresholds to try (m for gap, s for ttc)
    :param jobs: worker processes of each evaluation (see :func:`evaluate_policy`)
    :param backend: simulation backend of every evaluation (``batched``: one batch per threshold)
    :param num_envs: ``batched`` only: envs of each threshold's batch (default ``min(episodes, 64)``)
    :param shield_penalty: the shield's penalty R_p (with ``shield``)
    :return: ``{"policy", "backend", "thresholds": {t: metrics}, "best_threshold", "rule"}``
    """
    if name not in ("gap", "ttc"):
        raise EvaluationError(f"sweep-baseline takes gap or ttc, got {name!r}")
    if not thresholds:
        raise EvaluationError("give at least one threshold")
    policies = {float(t): resolve_policy(name, float(t), env_config) for t in thresholds}  # validate all first
    options = {
        "progress": progress,
        "jobs": jobs,
        "backend": backend,
        "num_envs": num_envs,
        "shield_penalty": shield_penalty,
    }
    results = {
        t: evaluate_policy(policy, env_config, episodes, seed, shield, description=f"{name} {t:g}", **options)
        for t, policy in policies.items()
    }
    return {
        "policy": name,
        "backend": backend,
        "shield": shield,
        "shield_penalty": float(shield_penalty) if shield else None,
        "episodes": episodes,
        "seed": seed,
        "thresholds": results,
        "best_threshold": best_threshold(results),
        "rule": "max success_rate - collision_rate; ties: higher success, then smaller threshold",
    }


def sweep_table(sweep: dict) -> str:
    """A threshold sweep (:func:`~highway_lc.experiments.evaluation.sweeps.sweep_baseline`) as Markdown and its
    choice."""
    unit = "m" if sweep["policy"] == "gap" else "s"
    lines = [
        f"| {sweep['policy']} threshold ({unit}) | success rate (%) | collision rate (%) | average return |",
        "|---:|---:|---:|---:|",
    ]
    for threshold, m in sweep["thresholds"].items():
        best = " (best)" if threshold == sweep["best_threshold"] else ""
        lines.append(
            f"| {threshold:g}{best} | {100 * m['success_rate']:.1f} | {100 * m['collision_rate']:.1f} | "
            f"{m['average_return']:.2f} |"
        )
    lines.append(f"best threshold: {sweep['best_threshold']:g} {unit} ({sweep['rule']})")
    return "\n".join(lines)
