"""Paired comparisons of two policies on the same episodes (issue 17): success and collisions as paired
proportions (:class:`~highway_lc.experiments.analysis.paired_outcomes.PairedOutcomes`: Newcombe's interval and the exact
McNemar test), returns as the mean of the per-seed differences with a paired bootstrap interval.

Two evaluations with the same first seed and scenario start every episode from the same scene, so the
per-seed differences remove the scene-to-scene spread that dominates the returns' variance: a difference
of a few return units is detectable on 1,000 seeds although each return's standard deviation is tens.

>>> row = paired_row("a", [{"seed": 0, "success": True, "collision": False, "episode_return": -10.0}],
...                  "b", [{"seed": 0, "success": False, "collision": True, "episode_return": -110.0}])
>>> row["success"]["difference"], row["collision"]["difference"], row["return"]["difference"]
(1.0, -1.0, 100.0)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: The per-episode returns compared: the full episode, and the paper's episode (to the completed change).
RETURN_KEYS = {"return": "episode_return", "return_to_change": "return_to_change"}
#: Resamples of the paired bootstrap.
BOOTSTRAP_REPS = 10_000


def paired_mean_difference(
    first: np.ndarray, second: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> dict[str, float | list[float]]:
    """Mean of ``first - second`` over paired episodes, with its standard error and a 95% percentile
    bootstrap interval (resampling the pairs; seeded, so the same inputs give the same interval).

    :param first: per-episode values of the first policy
    :param second: the second policy's on the same episodes, in the same order
    :param reps: bootstrap resamples
    :param seed: the bootstrap's random seed
    :return: ``difference``, ``std_error``, ``difference_ci95``
    """
    first, second = np.asarray(first, dtype=float), np.asarray(second, dtype=float)
    if first.shape != second.shape or first.ndim != 1 or len(first) == 0:
        raise ValueError(
            f"paired values need two equal, non-empty 1-D arrays, got shapes {first.shape} and {second.shape}"
        )
    diffs = first - second
    n = len(diffs)
    rng = np.random.default_rng(seed)
    means = np.empty(reps)
    for start in range(0, reps, 1000):  # in blocks: 1,000 x n indices at a time bounds the memory
        count = min(1000, reps - start)
        means[start : start + count] = diffs[rng.integers(0, n, size=(count, n))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return {
        "difference": float(diffs.mean()),
        "std_error": float(diffs.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
        "difference_ci95": [float(low), float(high)],
    }


def paired_row(
    label: str, episodes: list[dict], against_label: str, against: list[dict], reps: int = BOOTSTRAP_REPS
) -> dict:
    """``label`` minus ``against_label`` on the seeds both evaluated: success, collision, returns.

    :param label: the policy's name
    :param episodes: its per-episode records (``seed``, ``success``, ``collision``, ``episode_return``,
        optionally ``return_to_change``)
    :param against_label: the other policy's name
    :param against: its per-episode records
    :param reps: bootstrap resamples of the return differences
    :raises ValueError: no seed in common
    """
    from highway_lc.experiments.analysis.paired_outcomes import pair_outcomes

    by_seed = {e["seed"]: e for e in against}
    mine = [e for e in episodes if e["seed"] in by_seed]
    if not mine:
        raise ValueError(f"{label} and {against_label} have no episode seed in common")
    theirs = [by_seed[e["seed"]] for e in mine]
    row: dict = {"policy": label, "against": against_label, "episodes": len(mine)}
    for key in ("success", "collision"):
        paired = pair_outcomes(theirs, mine, key)  # PairedOutcomes.difference: second (the policy) minus first
        low, high = paired.difference_interval()
        row[key] = {
            "policy": paired.rates[1],
            "against": paired.rates[0],
            "difference": paired.difference,
            "difference_ci95": [low, high],
            "only_policy": paired.only_second,
            "only_against": paired.only_first,
            "mcnemar_p": paired.mcnemar_p,
        }
    for name, key in RETURN_KEYS.items():
        if any(e.get(key) is None for e in mine + theirs):
            row[name] = None  # an evaluation saved before the field existed
            continue
        a = np.array([e[key] for e in mine], dtype=float)
        b = np.array([e[key] for e in theirs], dtype=float)
        row[name] = {"policy": float(a.mean()), "against": float(b.mean()), **paired_mean_difference(a, b, reps)}
    return row


def read_paired_inputs(policy_file: str | Path, against_files: list[str | Path]) -> tuple[dict, list[dict]]:
    """The policy's metrics and the others', from ``evaluate --json`` (or ``compare`` ``results.json``) files.

    :return: ``({"label", "metrics", "backend", "config"}, [the same for each other policy])``
    :raises ValueError: a file that is not an evaluation, holds several policies where one is expected,
        or was run on another backend or scenario than the policy's
    """

    from highway_lc.experiments.analysis.reports import read_results

    def one(path) -> list[dict]:
        backend, config, results = read_results(path)
        return [
            {"label": k, "metrics": v, "backend": backend, "config": config, "file": str(path)}
            for k, v in results.items()
        ]

    mine = one(policy_file)
    if len(mine) != 1:
        raise ValueError(f"{policy_file} holds {len(mine)} policies; give one evaluation as the policy")
    policy = mine[0]
    others = [entry for path in against_files for entry in one(path)]
    for other in others:
        for what in ("backend", "config"):
            if other[what] != policy[what]:
                raise ValueError(
                    f"{other['file']} was run with another {what} than {policy_file}: not the same episodes"
                )
    return policy, others


def paired_rows(policy: dict, others: list[dict], reps: int = BOOTSTRAP_REPS) -> list[dict]:
    """One :func:`paired_row` of the policy against each other evaluation (entries of :func:`read_paired_inputs`)."""
    return [
        paired_row(policy["label"], policy["metrics"]["per_episode"], o["label"], o["metrics"]["per_episode"], reps)
        for o in others
    ]


def _pp(x: float) -> str:
    return f"{100 * x:+.1f}"


def _return_cell(entry: dict | None) -> str:
    if entry is None:
        return "-"
    low, high = entry["difference_ci95"]
    return f"{entry['difference']:+.2f} [{low:+.2f}, {high:+.2f}]"


def paired_markdown(rows: list[dict]) -> str:
    """:func:`paired_row` rows as a Markdown table (policy minus the other; rates in percentage points)."""
    lines = [
        "| policy | against | episodes | success (pp) [95% CI] (McNemar p) | collisions (pp) [95% CI] (McNemar p) "
        "| return [95% CI] | return to the change (paper's episode) [95% CI] |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        cells = []
        for key in ("success", "collision"):
            r = row[key]
            low, high = r["difference_ci95"]
            cells.append(f"{_pp(r['difference'])} [{_pp(low)}, {_pp(high)}] ({r['mcnemar_p']:.2g})")
        lines.append(
            f"| {row['policy']} | {row['against']} | {row['episodes']} | {cells[0]} | {cells[1]} "
            f"| {_return_cell(row['return'])} | {_return_cell(row['return_to_change'])} |"
        )
    return "\n".join(lines)
