"""``highway-lc run``: one episode of a constant action."""

from __future__ import annotations

import argparse
import json

from highway_lc.cli import checks
from highway_lc.cli.options import add_config
from highway_lc.config.loading import load_env_config


def add_parser(sub) -> None:
    """The ``run`` subcommand."""
    run = sub.add_parser("run", help="run one episode of a constant action and print its metrics")
    run.add_argument("--action", type=int, default=2, choices=range(6), help="action 0..5 (default 2: change lane)")
    run.add_argument("--seed", type=int, default=0, help="seed of the episode (default 0)")
    add_config(run)
    run.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    """Run one episode of a constant action and print its metrics as JSON."""
    checks.episodes(args)  # the seed
    from highway_lc.experiments.evaluation.rollouts import run_constant_action

    env = checks.make_env(load_env_config(args.config))
    try:
        print(json.dumps(run_constant_action(env, args.action, args.seed)))
    finally:
        env.close()
    return 0
