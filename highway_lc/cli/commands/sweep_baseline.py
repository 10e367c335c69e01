"""``highway-lc sweep-baseline``: a rule baseline at several thresholds, and the best of them."""

from __future__ import annotations

import argparse
import sys

from highway_lc.cli import checks
from highway_lc.cli.options import add_backend, add_episodes, add_shield_penalty


def add_parser(sub) -> None:
    """The ``sweep-baseline`` subcommand."""
    sweep = sub.add_parser("sweep-baseline", help="evaluate gap / ttc at several thresholds and pick the best")
    sweep.add_argument("baseline", choices=("gap", "ttc"))
    sweep.add_argument("--thresholds", type=float, nargs="+", required=True, help="thresholds (gap: m, ttc: s)")
    sweep.add_argument("--shield", action="store_true", help="wrap the env in the safety shield")
    add_shield_penalty(sweep)
    sweep.add_argument("--json", help="write the sweep to this JSON file; - for stdout (default: none)")
    add_episodes(sweep)
    add_backend(sweep)
    sweep.set_defaults(func=cmd_sweep_baseline)


def cmd_sweep_baseline(args: argparse.Namespace) -> int:
    """Evaluate a rule-based baseline at several thresholds and report the best."""
    from highway_lc.experiments.evaluation.sweeps import sweep_baseline, sweep_table

    episodes = checks.episodes(args)
    checks.check_batched(args)
    json_file = checks.json_file(args)
    config = checks.validated_config(args.config, args.backend)
    shield_penalty = checks.shield_penalty(args, args.shield)
    for threshold in args.thresholds:
        checks.resolve(args.baseline, threshold, config)  # a bad threshold fails before any episode
    sweep = sweep_baseline(
        args.baseline,
        args.thresholds,
        config,
        episodes,
        args.seed,
        args.shield,
        shield_penalty=shield_penalty,
        progress=not args.no_progress,
        jobs=args.jobs,
        backend=args.backend,
        num_envs=args.num_envs,
    )
    print(sweep_table(sweep), file=sys.stderr if args.json == "-" else sys.stdout)
    checks.write_json(json_file, {"config": config, **sweep}, stdout=args.json == "-")
    return 0
