"""The cross-simulator table: two ``highway-lc compare`` runs (highway-env and SUMO backends) side by side.

    python scripts/sim_to_sim.py results/table2/results.json results/table2_sumo/results.json

For every policy in both runs: success and collision rates on each backend, and the sim-to-sim gap
(SUMO minus highway-env, percentage points) with Newcombe's 95% interval for a difference of two
independent proportions (from the two Wilson intervals); the average returns and their difference.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from highway_lc.evaluation import wilson_interval


def difference_interval(successes_a: int, n_a: int, successes_b: int, n_b: int) -> tuple[float, float, float]:
    """``p_b - p_a`` and Newcombe's hybrid score 95% interval (method 10, from Wilson intervals).

    :param successes_a: positive outcomes of run a
    :param n_a: trials of run a
    :param successes_b: positive outcomes of run b
    :param n_b: trials of run b
    """
    p_a, p_b = successes_a / n_a, successes_b / n_b
    (l_a, u_a), (l_b, u_b) = wilson_interval(successes_a, n_a), wilson_interval(successes_b, n_b)
    d = p_b - p_a
    return d, d - math.sqrt((p_b - l_b) ** 2 + (u_a - p_a) ** 2), d + math.sqrt((u_b - p_b) ** 2 + (p_a - l_a) ** 2)


def _rate_cells(a: dict, b: dict, key: str) -> list[str]:
    n_a, n_b = a["episodes"], b["episodes"]
    k_a, k_b = round(a[key] * n_a), round(b[key] * n_b)
    d, low, high = difference_interval(k_a, n_a, k_b, n_b)
    return [f"{100 * a[key]:.1f}", f"{100 * b[key]:.1f}", f"{100 * d:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]"]


def sim_to_sim_markdown(highway: dict, sumo: dict) -> str:
    """The table, from the ``results`` mappings ({policy label: metrics}) of the two runs."""
    lines = [
        "| policy | episodes | success % highway-env | success % SUMO | gap (pp) [95% CI] | collision % highway-env | collision % SUMO | gap (pp) [95% CI] | return highway-env | return SUMO |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for label in highway:
        if label not in sumo:
            continue
        a, b = highway[label], sumo[label]
        cells = [label, f"{a['episodes']} / {b['episodes']}", *_rate_cells(a, b, "success_rate"), *_rate_cells(a, b, "collision_rate"),
                 f"{a['average_return']:.2f}", f"{b['average_return']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("highway_env", type=Path, help="results.json of the highway-env compare run")
    parser.add_argument("sumo", type=Path, help="results.json of the SUMO compare run (--backend sumo)")
    args = parser.parse_args(argv)
    runs = [json.loads(path.read_text()) for path in (args.highway_env, args.sumo)]
    for path, run, backend in zip((args.highway_env, args.sumo), runs, ("highway-env", "sumo")):
        if run.get("backend", "highway-env") != backend:
            parser.error(f"{path} is a {run.get('backend', 'highway-env')} run, expected {backend}")
    print(sim_to_sim_markdown(runs[0]["results"], runs[1]["results"]))


if __name__ == "__main__":
    main()
