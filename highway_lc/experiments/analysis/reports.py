"""Reports of evaluations: the one-evaluation summary, the paper's Table II as Markdown and CSV, and saved
evaluations read back.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from highway_lc.policies.loading import EvaluationError


def read_evaluation_json(path: str | Path) -> Any:
    """The content of a saved evaluation (``evaluate --json``, ``compare``'s ``results.json``).

    :raises EvaluationError: the file is missing or not JSON (naming it)
    """
    import json

    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise EvaluationError(f"evaluation file not found: {path}") from None
    except (OSError, json.JSONDecodeError) as error:
        raise EvaluationError(f"cannot read evaluation file {path}: {error}") from None


def _format_fault(rate: float | None, ci: list[float] | None) -> str:
    """The ego-at-fault collision rate with its interval; "not recorded" for evaluations saved before it."""
    if rate is None or ci is None:
        return "not recorded"
    return f"{100 * rate:.1f}%  [95% CI {100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def format_summary(name: str, metrics: dict) -> str:
    """A short human-readable table of one evaluation."""
    s_lo, s_hi = metrics["success_rate_ci95"]
    c_lo, c_hi = metrics["collision_rate_ci95"]
    comps = metrics["reward_components"]
    rows = [
        ("policy", name),
        (
            "episodes",
            f"{metrics['episodes']} of {metrics['episodes_planned']} (interrupted)"
            if metrics.get("interrupted")
            else f"{metrics['episodes']} (seeds {metrics['seed']}..{metrics['seed'] + metrics['episodes'] - 1})",
        ),
        ("success rate", f"{100 * metrics['success_rate']:.1f}%  [95% CI {100 * s_lo:.1f}, {100 * s_hi:.1f}]"),
        ("collision rate", f"{100 * metrics['collision_rate']:.1f}%  [95% CI {100 * c_lo:.1f}, {100 * c_hi:.1f}]"),
        ("  the ego at fault", _format_fault(metrics.get("ego_at_fault_rate"), metrics.get("ego_at_fault_rate_ci95"))),
        ("average return", f"{metrics['average_return']:.2f}  (std {metrics['return_std']:.2f})"),
        ("  to the change (paper's episode)", _format_optional(metrics.get("average_return_to_change"))),
        (
            "  comfort / efficiency / safety",
            f"{comps['comfort']:.2f} / {comps['efficiency']:.2f} / {comps['safety']:.2f}",
        ),
        ("mean episode time", f"{metrics['mean_episode_time']:.1f} s"),
        (
            "shield interventions",
            f"{100 * metrics['shield_intervention_rate']:.2f}% of {metrics['decisions']} decisions"
            + (
                f" (penalty R_p = {metrics['shield_penalty']:g} each)"
                if metrics.get("shield_penalty") is not None
                else ""
            ),
        ),
        ("episodes with a completed abort", str(metrics.get("episodes_with_abort", 0))),
        *_action_summary(metrics.get("action_statistics")),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def _action_summary(stats: dict | None) -> list[tuple[str, str]]:
    """The summary's rows of :func:`~highway_lc.experiments.evaluation.statistics.action_statistics` (none if not
    recorded)."""
    if stats is None:
        return []
    shares = ", ".join(f"{name} {100 * v:.1f}%" for name, v in stats["action_shares"].items() if v > 0)
    return [
        ("policy's actions", shares),
        (
            "aborts started (policy / shield)",
            (
                f"{stats['mean_policy_aborts']:.2f} / {stats['mean_shield_aborts']:.2f} per episode; in "
                f"{100 * stats['policy_abort_episode_rate']:.1f}% / {100 * stats['shield_abort_episode_rate']:.1f}% of "
                "episodes"
            ),
        ),
        (
            "first change started",
            (
                f"{_format_optional(stats['mean_first_change_time'])} s, "
                f"{_format_optional(stats['mean_first_change_distance'])} m before the exit (mean of "
                f"{stats['episodes_with_change']} episodes)"
            ),
        ),
    ]


def _format_optional(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _pct_ci(rate: float, ci: list[float]) -> str:
    return f"{100 * rate:.2f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def table_rows(results: dict[str, dict]) -> list[dict]:
    """Rows of the paper's Table II (rates in %, 95% Wilson intervals) from ``{label: metrics}``."""
    return [
        {
            "policy": label,
            "episodes": m["episodes"],
            "average_return": round(m["average_return"], 2),
            "average_return_to_change": _round(m.get("average_return_to_change"), 2),
            "collision_rate_pct": round(100 * m["collision_rate"], 2),
            "collision_ci95_low_pct": round(100 * m["collision_rate_ci95"][0], 2),
            "collision_ci95_high_pct": round(100 * m["collision_rate_ci95"][1], 2),
            "success_rate_pct": round(100 * m["success_rate"], 2),
            "success_ci95_low_pct": round(100 * m["success_rate_ci95"][0], 2),
            "success_ci95_high_pct": round(100 * m["success_rate_ci95"][1], 2),
            "shield_intervention_rate_pct": round(100 * m["shield_intervention_rate"], 3),
        }
        for label, m in results.items()
    ]


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


def table_markdown(results: dict[str, dict]) -> str:
    """The paper's Table II as Markdown: average return (full episodes, and to the completed change as the
    paper's episodes end), collision rate (%), success rate (%) with CIs."""
    lines = [
        (
            "| policy | average return | average return to the change (paper's episode) "
            "| collision rate (%) [95% CI] | success rate (%) [95% CI] | episodes |"
        ),
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, m in results.items():
        to_change = m.get("average_return_to_change")
        lines.append(
            f"| {label} | {m['average_return']:.2f} | {'-' if to_change is None else f'{to_change:.2f}'} "
            f"| {_pct_ci(m['collision_rate'], m['collision_rate_ci95'])} "
            f"| {_pct_ci(m['success_rate'], m['success_rate_ci95'])} | {m['episodes']} |"
        )
    return "\n".join(lines)


def table_csv(results: dict[str, dict]) -> str:
    """:func:`table_rows` as CSV text."""
    return rows_csv(table_rows(results))


def write_table_csv(results: dict[str, dict], path: str | Path) -> None:
    """Write :func:`table_rows` as CSV."""
    with open(path, "w", newline="") as file:
        file.write(table_csv(results))


def action_rows(results: dict[str, dict]) -> list[dict]:
    """Rows of the action table (``compare``'s ``actions.md`` / ``actions.csv``) from ``{label: metrics}``:
    the policy's action shares (% of decisions), the shield's replacements (% of decisions), the episodes with an
    abort started by the policy / the shield (%), aborts and changes started per episode, the first change.
    Evaluations saved before the action statistics give empty cells (None)."""
    from highway_lc.envs.action import ACTION_NAMES

    rows = []
    for label, m in results.items():
        stats = m.get("action_statistics") or {}
        shares = stats.get("action_shares", {})
        row: dict = {"policy": label, "episodes": m["episodes"]}
        row.update({f"{name}_pct": _round(_pct(shares.get(name)), 2) for name in ACTION_NAMES})
        replaced = sum(stats["shield_replacement_shares"].values()) if stats else None
        row["shield_replaced_pct"] = _round(_pct(replaced), 2)
        for who in ("policy", "shield"):
            row[f"{who}_abort_episodes_pct"] = _round(_pct(stats.get(f"{who}_abort_episode_rate")), 2)
        for key in ("mean_policy_aborts", "mean_shield_aborts", "mean_policy_changes", "mean_shield_changes"):
            row[key] = _round(stats.get(key), 3)
        row["first_change_time_s"] = _round(stats.get("mean_first_change_time"), 2)
        row["first_change_distance_m"] = _round(stats.get("mean_first_change_distance"), 1)
        rows.append(row)
    return rows


def _pct(value: float | None) -> float | None:
    return None if value is None else 100 * value


def action_markdown(results: dict[str, dict]) -> str:
    """:func:`action_rows` as a Markdown table (``-``: not recorded)."""
    rows = action_rows(results)
    if not rows:
        return ""
    columns = list(rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|---|" + "---:|" * (len(columns) - 1)]
    for row in rows:
        lines.append("| " + " | ".join("-" if row[c] is None else str(row[c]) for c in columns) + " |")
    return "\n".join(lines)


def rows_csv(rows: list[dict]) -> str:
    """Rows of one table as CSV text (empty cells for None)."""
    import csv
    import io

    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(rows[0]) if rows else ["policy"])
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def read_results(path: str | Path) -> tuple[str, dict, dict[str, dict]]:
    """``(backend, config, {policy label: metrics})`` of a ``compare`` ``results.json`` or an ``evaluate --json`` file.

    :raises ValueError: the file is missing, unreadable, or has no per-episode results (``EvaluationError`` is one)
    """
    data = read_evaluation_json(path)
    if isinstance(data, dict) and isinstance(data.get("results"), dict):  # compare's results.json
        results = data["results"]
    elif isinstance(data, dict) and "policy" in data:  # evaluate --json
        results = {data["policy"]: data}
    else:
        raise ValueError(f"{path} is neither a `compare` results.json nor an `evaluate --json` file")
    for label, metrics in results.items():
        if isinstance(metrics, dict) and metrics.get("episodes") == 0:
            raise ValueError(f"{path}: {label} holds 0 episodes: nothing to tabulate")
        if not isinstance(metrics, dict) or not metrics.get("per_episode"):
            raise ValueError(f"{path}: {label} has no per-episode results (written by an older version?)")
    backends = {metrics.get("backend", data.get("backend", "highway-env")) for metrics in results.values()}
    if len(backends) != 1:
        raise ValueError(f"{path} mixes backends {sorted(backends)}")
    return backends.pop(), data.get("config", {}), results
