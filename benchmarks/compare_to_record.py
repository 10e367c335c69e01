"""A training run against a tracked record of the same config and seed: is its learning curve the record's, and
how fast did it train? For a change meant to make training faster without changing what it learns.

The record is one side of a ``compare_learners.py --json`` file (each rollout's training episodes, success,
return and losses, and each periodic evaluation, as logged); the run is a ``highway-lc train`` output folder of
the same config (the learner aside: ``--timesteps`` too, which sets the learning rate's schedule)::

    highway-lc train --out runs/now --timesteps 2000000 --no-progress
    python benchmarks/compare_to_record.py runs/now results/bench/learner_2m_seed0/compare.json \
        --json results/bench/train_2m_vs_record.json

Prints how many rollouts and evaluations equal the record's exactly (every logged figure) and the first that
does not, and the run's own time split (collecting, updating, the rest) from its ``metrics.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from compare_learners import rows


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a highway-lc train output folder (checkpoint.json, metrics.json)")
    parser.add_argument("record", type=Path, help="a compare_learners.py JSON file")
    parser.add_argument("--side", default="compiled", help="the record's run to compare with (default %(default)s)")
    parser.add_argument("--json", type=Path, help="also write the comparison to this file (not the record)")
    args = parser.parse_args(argv)
    for path in (args.run / "checkpoint.json", args.run / "metrics.json", args.record):
        if not path.is_file():
            parser.error(f"{path} does not exist")
    if args.json and args.json.resolve() == args.record.resolve():
        parser.error("--json must not overwrite the record")
    record = json.loads(args.record.read_text())
    if args.side not in record:
        parser.error(f"{args.record} has no run {args.side!r} (it has {', '.join(record)})")
    rollouts, evaluations, config = rows(args.run)
    # (A compare_learners record holds its torch run's config: the learner may differ, nothing else may.)
    recorded = record.get("config", config)
    other = {k for k, v in recorded.items() if k != "learner" and v != config.get(k)}
    if other:
        parser.error(f"the run's config differs from the record's in {', '.join(sorted(other))}: not the same command")
    result: dict = {"record": str(args.record), "side": args.side, "config": config}
    for what, ours in (("rollouts", rollouts), ("evaluations", evaluations)):
        theirs = record[args.side][what]
        same = [a == b for a, b in zip(ours, theirs, strict=False)]
        first = same.index(False) if False in same else None
        result[what] = {"run": len(ours), "record": len(theirs), "identical": sum(same), "first_different": first}
        where = "none differs" if first is None else f"the first to differ is number {first + 1}"
        print(f"{what}: {sum(same)} of {len(ours)} identical to the record's {len(theirs)} ({where})")
    metrics = json.loads((args.run / "metrics.json").read_text())
    split = metrics["time_split_s"]
    trained = split["collect_s"] + split["update_s"]
    result["timing"] = {
        **split,
        "timesteps": metrics["timesteps"],
        "wall_time_s": metrics["wall_time_s"],
        "steps_per_s_training": round(metrics["timesteps"] / trained, 1),
        "steps_per_s_wall": round(metrics["timesteps"] / metrics["wall_time_s"], 1),
        "per_rollout": [
            {k: r[k] for k in ("timesteps", "collect_s", "update_s", "boundary_s")} for r in metrics["rollouts"]
        ],
    }
    t = result["timing"]
    print(
        f"{t['timesteps']:,} timesteps: collecting {split['collect_s']:.1f} s, updating {split['update_s']:.1f} s "
        f"({t['steps_per_s_training']:,.0f} env steps/s training), {t['wall_time_s']:.1f} s wall "
        f"({t['steps_per_s_wall']:,.0f}/s: evaluations, checkpoints and start-up included)"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
