"""Two training runs of the same config and seed, one per PPO update (``learner: torch`` and ``compiled``), side by
side: each rollout's training episodes (count, success, return) and losses, each periodic evaluation, and the first
rollout where the two differ. From the runs' ``checkpoint.json``::

    highway-lc train --out runs/torch --timesteps 327680 --set learner=torch --no-progress
    highway-lc train --out runs/compiled --timesteps 327680 --set learner=compiled --no-progress
    python benchmarks/compare_learners.py runs/torch runs/compiled --json results/bench/learner_curve_seed0.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROLLOUT = ("timesteps", "episodes", "episode_success_mean", "episode_return_mean", "value_loss", "approx_kl")
EVALUATION = ("timesteps", "success_rate", "collision_rate", "average_return", "shield_interventions")


def rows(run: Path) -> tuple[list[dict], list[dict], dict]:
    state = json.loads((run / "checkpoint.json").read_text())
    pick = lambda items, keys: [{k: item[k] for k in keys} for item in items]  # noqa: E731
    return pick(state["rollouts"], ROLLOUT), pick(state["evaluations"], EVALUATION), state["config"]


def same(a: dict, b: dict, rel: float) -> bool:
    """Equal counts and outcomes; the losses within ``rel`` (float32 roundings of the two updates)."""
    return all(abs(a[k] - b[k]) <= rel * max(abs(a[k]), abs(b[k]), 1e-12) for k in a)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("torch_run", type=Path)
    parser.add_argument("compiled_run", type=Path)
    parser.add_argument("--rel", type=float, default=1e-3, help="relative tolerance of a loss (default %(default)s)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    (r_t, e_t, c_t), (r_c, e_c, c_c) = rows(args.torch_run), rows(args.compiled_run)
    if {k: v for k, v in c_t.items() if k != "learner"} != {k: v for k, v in c_c.items() if k != "learner"}:
        parser.error("the two runs' configs differ in more than the learner")
    first = next((i for i, (a, b) in enumerate(zip(r_t, r_c, strict=False)) if not same(a, b, args.rel)), None)
    outcomes = ("episodes", "episode_success_mean", "episode_return_mean")
    first_outcome = next(
        (i for i, (a, b) in enumerate(zip(r_t, r_c, strict=False)) if any(a[k] != b[k] for k in outcomes)), None
    )
    print("| rollout end | episodes | success | return | value loss (torch / compiled) |\n|---:|---:|---:|---:|---|")
    for a, b in zip(r_t, r_c, strict=False):
        outcome = lambda k, a=a, b=b: f"{a[k]:.4g}" if a[k] == b[k] else f"{a[k]:.4g} / {b[k]:.4g}"  # noqa: E731
        print(
            f"| {a['timesteps']:,} | {outcome('episodes')} | {outcome('episode_success_mean')} | "
            f"{outcome('episode_return_mean')} | {a['value_loss']:.6g} / {b['value_loss']:.6g} |"
        )
    evals_same = sum(a == b for a, b in zip(e_t, e_c, strict=False))
    print(f"evaluations identical: {evals_same} of {min(len(e_t), len(e_c))}")
    print(
        "rollouts: "
        + (
            "the same in every one"
            if first is None
            else f"first difference (a loss beyond --rel) at rollout {first + 1}"
        )
        + ("" if first_outcome is None else f"; the episodes first differ at rollout {first_outcome + 1}")
    )
    result = {"torch": {"rollouts": r_t, "evaluations": e_t}, "compiled": {"rollouts": r_c, "evaluations": e_c}}
    result.update(first_different_rollout=first, first_different_episodes=first_outcome, config=c_t)
    result.update(evaluations_identical=evals_same)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
