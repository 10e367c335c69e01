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
        ("average return", f"{metrics['average_return']:.2f}  (std {metrics['return_std']:.2f})"),
        ("  to the change (paper's episode)", _format_optional(metrics.get("average_return_to_change"))),
        (
            "  comfort / efficiency / safety",
            f"{comps['comfort']:.2f} / {comps['efficiency']:.2f} / {comps['safety']:.2f}",
        ),
        ("mean episode time", f"{metrics['mean_episode_time']:.1f} s"),
        (
            "shield interventions",
            f"{100 * metrics['shield_intervention_rate']:.2f}% of {metrics['decisions']} decisions",
        ),
        ("episodes with an abort", str(metrics.get("episodes_with_abort", 0))),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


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
        "| policy | average return | average return to the change (paper's episode) | collision rate (%) [95% CI] | success rate (%) [95% CI] | episodes |",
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
    import csv
    import io

    rows = table_rows(results)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(rows[0]) if rows else ["policy"])
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def write_table_csv(results: dict[str, dict], path: str | Path) -> None:
    """Write :func:`table_rows` as CSV."""
    with open(path, "w", newline="") as file:
        file.write(table_csv(results))
