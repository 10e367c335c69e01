"""``highway-lc tune``: Ray Tune over training seeds x a grid of training config keys
(:mod:`highway_lc.integrations.ray_tune`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from highway_lc.errors import UserError


def add_parser(sub) -> None:
    """The ``tune`` subcommand."""
    tune = sub.add_parser(
        "tune", help='Ray Tune over training seeds x a grid of config keys (pip install "highway-lc[ray]")'
    )
    tune.add_argument(
        "--config", help="training YAML applied to every trial (like configs/ppo_paper.yaml; default: none)"
    )
    tune.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config key in every trial (as in train; default: none)",
    )
    tune.add_argument(
        "--grid",
        action="append",
        metavar="KEY=V1,V2,...",
        help="a grid over a config key (any --set key, e.g. env.traffic_density=15,25); repeat for a product "
        "(default: none, one trial per seed)",
    )
    tune.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[0],
        help="training seeds (default 0); one trial per seed and grid point",
    )
    tune.add_argument("--out", default="runs/tune", help="the experiment directory (default runs/tune)")
    tune.add_argument(
        "--cpus-per-trial",
        type=int,
        default=1,
        help="CPUs per trial (default 1; also its n_envs unless the config sets n_envs)",
    )
    tune.add_argument(
        "--max-concurrent", type=int, default=0, help="at most this many trials at once (default 0: as the CPUs allow)"
    )
    tune.add_argument(
        "--resume", action="store_true", help="continue the experiment in --out after an interruption (Tune's restore)"
    )
    tune.add_argument("--address", help="the Ray cluster (e.g. ray://HEAD:10001, or auto); default: a new local Ray")
    tune.set_defaults(func=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    """Run (or with ``--resume`` continue) the trials; bad input becomes one line before Ray starts."""
    from highway_lc.experiments.training import TrainConfigError, load_config_file, parse_override
    from highway_lc.integrations.ray_tune import parse_grid, summary_markdown, tune_training

    if args.cpus_per_trial < 1:
        raise UserError(f"--cpus-per-trial must be >= 1, got {args.cpus_per_trial}")
    if args.max_concurrent < 0:
        raise UserError(f"--max-concurrent must be >= 0 (0: as the CPUs allow), got {args.max_concurrent}")
    try:
        overrides = [load_config_file(args.config)] if args.config else []
        overrides += [parse_override(text) for text in args.set or []]
        grid = dict(parse_grid(text) for text in args.grid or [])
        summary = tune_training(
            args.out, overrides, args.seeds, grid, args.cpus_per_trial, args.resume, args.address, args.max_concurrent
        )
    except (TrainConfigError, ValueError, ImportError, ConnectionError) as error:
        raise UserError(str(error).splitlines()[0]) from None
    print(summary_markdown(summary))
    print(f"wrote {Path(args.out) / 'summary.md'} (and summary.csv, summary.json)")
    return 0
