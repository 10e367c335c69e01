"""What each bound of the worst-case shield costs in success: the shipped policy behind it, on the batched backend,
at the levels of its target (nominal, the traffic's reaction latency 0.6 s, brake checks 0.05/s), with the stated
bounds and with one or two of them loosened (:data:`SETTINGS`).

A loosened bound no longer covers the traffic it is loosened past (a reaction delay below the traffic's 0.6 s
latency, a follower braking harder than its IDM's limit): these rows measure the price of each bound, they are
not shields with a guarantee. The batched backend records every collision (it has no responsibility rule), so
a row's collisions bound its at-fault ones from above.

    python -m highway_lc.experiments.stress.bounds --episodes 300 --out results/stress/worst_case_bounds

Each (setting, level) cell is saved as it finishes (``OUT/cells/``): a rerun runs only the missing ones.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from highway_lc import quick
from highway_lc.experiments.stress.ladders import AXES
from highway_lc.experiments.stress.runner import STRESS_SEED
from highway_lc.outputs import OutputError, check_output_dir, json_text, write_atomic
from highway_lc.policies.worst_case import WorstCasePredictor

#: Name -> the :class:`~highway_lc.policies.worst_case.WorstCasePredictor` parameters that differ from its defaults.
SETTINGS: dict[str, dict[str, float]] = {
    "stated bounds": {},
    "reaction delay 0.3 s": {"reaction_delay": 0.3},
    "reaction delay 0": {"reaction_delay": 0.0},
    "follower braking 6 m/s^2": {"follower_braking": 6.0},
    "reaction delay 0, follower braking 6 m/s^2": {"reaction_delay": 0.0, "follower_braking": 6.0},
}
#: Column -> (stress axis, level): the worst-case shield's target levels and the nominal one.
LEVELS: dict[str, tuple[str, int]] = {
    "nominal": ("reaction_latency", 0),
    "latency 0.6 s": ("reaction_latency", 2),
    "brake checks 0.05/s": ("brake_checks", 2),
}


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c == "." else "_" for c in text)


def run_cell(setting: str, level: str, episodes: int, policy: str = "pretrained") -> dict:
    """One cell: ``policy`` behind the worst-case shield of ``setting``, at ``level``, on the stress seeds.

    :return: the episodes, success and collision counts and rates (95% Wilson intervals), interventions
    """
    from highway_lc.experiments.evaluation.rollouts import evaluate_policy

    axis, index = LEVELS[level]
    metrics = evaluate_policy(
        policy,
        dict(AXES[axis].levels[index]),
        episodes=episodes,
        seed=STRESS_SEED,
        shield="worst-case",
        backend="batched",
        predictor=WorstCasePredictor(**SETTINGS[setting]),
    )
    keep = ("episodes", "success_rate", "success_rate_ci95", "collision_rate", "collision_rate_ci95")
    keep += ("shield_intervention_rate", "mean_episode_time")
    return {"setting": setting, "level": level, "bounds": SETTINGS[setting], **{k: metrics[k] for k in keep}}


def table_markdown(cells: dict[str, dict[str, dict]]) -> str:
    """Success % [95% interval] and collisions (of the episodes) per setting (rows) and level (columns)."""
    head = "| worst-case shield | " + " | ".join(f"{level}: success / collisions" for level in LEVELS) + " |"
    lines = [head, "|---" * (len(LEVELS) + 1) + "|"]
    for setting in SETTINGS:
        row = [setting]
        for level in LEVELS:
            cell = cells.get(setting, {}).get(level)
            if cell is None:
                row.append("-")
                continue
            low, high = cell["success_rate_ci95"]
            crashes = round(cell["collision_rate"] * cell["episodes"])
            success = f"{100 * cell['success_rate']:.1f} [{100 * low:.1f}, {100 * high:.1f}]"
            row.append(f"{success} / {crashes} of {cell['episodes']}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def run(out: Path, episodes: int, settings: Sequence[str] = tuple(SETTINGS)) -> str:
    """Every missing cell of ``settings`` x :data:`LEVELS` into ``out/cells/``, then ``results.json`` and
    ``bounds.md`` (of every cell of ``settings``); returns the latter's text. Each file is written whole or not."""
    cells: dict[str, dict[str, dict]] = {}
    for setting in settings:
        for level in LEVELS:
            path = out / "cells" / f"{_slug(setting)}__{_slug(level)}.json"
            cell = json.loads(path.read_text()) if path.is_file() else None
            if cell is None or cell["episodes"] != episodes:
                cell = run_cell(setting, level, episodes)
                write_atomic(path, json_text(cell).encode())
            cells.setdefault(setting, {})[level] = cell
    write_atomic(out / "results.json", json_text({"seed": STRESS_SEED, "cells": cells}).encode())
    text = (
        f"Shipped policy behind the worst-case shield, batched backend, {episodes} episodes a cell (seeds from "
        f"{STRESS_SEED:,}); success in % with 95% Wilson intervals; collisions of any party (the batched backend "
        "has no responsibility rule).\n\n" + table_markdown(cells)
    )
    write_atomic(out / "bounds.md", text.encode())
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300, help="episodes a cell (default 300)")
    parser.add_argument("--out", type=Path, default=Path("results/stress/worst_case_bounds"), help="output directory")
    parser.add_argument("--settings", nargs="+", choices=list(SETTINGS), default=list(SETTINGS), metavar="SETTING")
    args = parser.parse_args(argv)
    episodes = quick.cap("episodes", args.episodes)  # HIGHWAY_LC_QUICK=1 (the docs' blocks): a few
    if episodes < 1:
        parser.error(f"--episodes must be >= 1, got {episodes}")
    try:
        check_output_dir(str(args.out), ("results.json", "bounds.md"))
    except OutputError as error:
        print(f"bounds: {error}", file=sys.stderr)
        return 2
    print(run(args.out, episodes, args.settings), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
