"""The difficulty ladder's table: per level, the tuned rules, the references and how each fails.

``scripts/levels.sh`` writes, per level, ``results/levels/LEVEL/``: ``references/results.json``
(``compare`` of keep, change and change+shield), ``ttc.json`` and ``gap.json`` (``sweep-baseline``), all on
the same tuning seeds. This module reads them back and summarises each policy as success, collision and
*missed exit* (an episode that ends with neither: the ego ran out of road or time), and the share of seeds
that some policy solves, which says the level is still feasible where the tuned rules fail.

``python -m highway_lc.experiments.comparisons.levels DIR [LEVEL ...]`` prints the table and writes ``DIR/ladder.md``
and ``DIR/ladder.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from highway_lc.experiments.analysis.reports import read_evaluation_json
from highway_lc.experiments.evaluation.sweeps import best_threshold

#: The reference policies of ``references/results.json``, by their labels.
REFERENCES = ("keep", "change", "change+shield")
RULES = ("ttc", "gap")


def outcome_shares(metrics: dict) -> dict:
    """Success, collision and missed-exit rates (%) and the average return of one evaluation's metrics."""
    episodes = metrics["per_episode"]
    n = len(episodes)
    missed = sum(1 for e in episodes if not e["success"] and not e["collision"])
    return {
        "episodes": n,
        "success": 100 * metrics["success_rate"],
        "collision": 100 * metrics["collision_rate"],
        "missed_exit": 100 * missed / n,
        "return": metrics["average_return"],
    }


def level_summary(level_dir: str | Path) -> dict:
    """The ladder row of one level's results directory.

    :return: ``{"episodes", "seed", "backend", "policies": {label: outcome_shares}, "best": {rule: threshold},
        "solved_by_rule", "solved_by_any"}`` (the last two: % of seeds that some rule threshold, or some
        policy including change+shield, brings to the exit lane)
    :raises ValueError: a missing or foreign file, or files of different seeds
    """
    level_dir = Path(level_dir)
    references = read_evaluation_json(level_dir / "references" / "results.json")
    evaluations = {label: references["results"][label] for label in REFERENCES}
    best = {}
    for rule in RULES:
        sweep = read_evaluation_json(level_dir / f"{rule}.json")
        thresholds = {float(t): m for t, m in sweep["thresholds"].items()}
        best[rule] = best_threshold(thresholds)
        for t, metrics in thresholds.items():
            evaluations[f"{rule}({t:g})"] = metrics
    seeds = {label: [e["seed"] for e in m["per_episode"]] for label, m in evaluations.items()}
    first = seeds["keep"]
    for label, these in seeds.items():
        if these != first:
            raise ValueError(f"{level_dir}: {label} ran other seeds than keep (rerun the level)")

    def solved(labels) -> float:
        ok = {e["seed"] for label in labels for e in evaluations[label]["per_episode"] if e["success"]}
        return 100 * len(ok) / len(first)

    rule_labels = [label for label in evaluations if label.startswith(RULES)]
    return {
        "episodes": len(first),
        "seed": first[0],
        "backend": references["backend"],
        "policies": {label: outcome_shares(m) for label, m in evaluations.items()},
        "best": best,
        "solved_by_rule": solved(rule_labels),
        "solved_by_any": solved(list(evaluations)),
    }


def _cell(shares: dict) -> str:
    return f"{shares['success']:.1f} / {shares['collision']:.1f} / {shares['missed_exit']:.1f}, {shares['return']:.1f}"


def ladder_markdown(summaries: dict[str, dict]) -> str:
    """The README's ladder table: per level, success / collision / missed exit (%), average return."""
    lines = [
        (
            "| level | episodes | keep | change at once | change + shield | TTC, tuned | gap, tuned "
            "| seeds solved by a rule / by any policy (%) |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for level, s in summaries.items():
        p, best = s["policies"], s["best"]
        rules = [f"{best[r]:g} {'s' if r == 'ttc' else 'm'}: " + _cell(p[f"{r}({best[r]:g})"]) for r in RULES]
        lines.append(
            f"| {level} | {s['episodes']} | {_cell(p['keep'])} | {_cell(p['change'])} | {_cell(p['change+shield'])} "
            f"| {rules[0]} | {rules[1]} | {s['solved_by_rule']:.1f} / {s['solved_by_any']:.1f} |"
        )
    return "\n".join(lines)


def thresholds_markdown(summaries: dict[str, dict]) -> str:
    """Every threshold of every level: success / collision / missed exit (%)."""
    lines = []
    for level, s in summaries.items():
        cells = [
            f"{label} {v['success']:.1f}/{v['collision']:.1f}/{v['missed_exit']:.1f}"
            for label, v in s["policies"].items()
            if label.startswith(RULES)
        ]
        lines.append(f"- {level}: " + "; ".join(cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m highway_lc.experiments.comparisons.levels", description=__doc__.split("\n")[0]
    )
    parser.add_argument("dir", help="the levels' results directory (scripts/levels.sh: results/levels)")
    parser.add_argument("levels", nargs="*", help="levels in table order (default: every subdirectory)")
    args = parser.parse_args(argv)
    root = Path(args.dir)
    levels = args.levels or sorted(p.name for p in root.iterdir() if (p / "references").is_dir())
    try:
        summaries = {level: level_summary(root / level) for level in levels}
    except (ValueError, KeyError, OSError) as error:
        print(f"levels: {error}", file=sys.stderr)
        return 2
    text = ladder_markdown(summaries) + "\n\nEvery threshold (success / collision / missed exit, %):\n\n"
    text += thresholds_markdown(summaries) + "\n"
    (root / "ladder.md").write_text(text)
    (root / "ladder.json").write_text(json.dumps(summaries, indent=1) + "\n")
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
