"""``highway-lc train``: Safe PPO with the paper's hyperparameters; resumable, with evaluation, checkpoints, plots."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from highway_lc.errors import UserError

logger = logging.getLogger(__name__)
#: Training speed of a backend, as ``train --help`` states it, measured on the idle 2-core machine (batched with the
#: shield: results/bench/training_idle_n_envs_64_shield_true.json; highway-env: the README's 19.6 steps/s run).
TRAIN_SPEEDS = {"batched": "~2,100 steps/s on 2 idle cores", "highway-env": "~20 steps/s"}


def add_parser(sub) -> None:
    """The ``train`` subcommand."""
    from highway_lc.envs.registration import BACKEND_IDS
    from highway_lc.experiments.training.algorithms import ALGORITHMS

    train = sub.add_parser(
        "train", help="train Safe PPO (paper hyperparameters); resumable, with evaluation, checkpoints, plots"
    )
    train.add_argument(
        "--config",
        help="training YAML (like configs/ppo_paper.yaml; env overrides under env:; default: none, its values)",
    )
    train.add_argument(
        "--timesteps", type=int, help="total timesteps of the run (default 500,000; resume: the new total)"
    )
    train.add_argument(
        "--seed", type=int, help="run seed 0..999 (default 0; training env seeds: seed*10000 + segment*100 + worker)"
    )
    train.add_argument(
        "--n-envs",
        type=int,
        help="parallel envs (default: on batched 64 envs of one batch in this process; on highway-env and sumo "
        "os.cpu_count() env processes)",
    )
    train.add_argument("--out", default="runs/safe_ppo", help="run directory (default runs/safe_ppo)")
    train.add_argument("--no-shield", action="store_true", help="train without the safety shield (ablation)")
    train.add_argument(
        "--backend",
        choices=tuple(BACKEND_IDS),
        help="simulation backend of training and its evaluations (default batched: one compiled batch, "
        f"{TRAIN_SPEEDS['batched']}; highway-env: {TRAIN_SPEEDS['highway-env']}, the paper's config takes 6-10 h; "
        "sumo: SUMO's traffic, the highway-lc[sumo] extra)",
    )
    train.add_argument(
        "--algo",
        choices=tuple(ALGORITHMS),
        help="ppo (default: the shield replaces catastrophic actions) or maskable-ppo (sb3-contrib: the shield's "
        "masks remove them)",
    )
    train.add_argument(
        "--init-model",
        metavar="PATH.zip",
        help="start a new run from a saved model's networks (a curriculum, e.g. another shield penalty; "
        "'pretrained': the shipped model's); fresh optimizer (default: none, random networks)",
    )
    train.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    train.add_argument(
        "--overwrite", action="store_true", help="start afresh in --out, first removing an earlier run's outputs there"
    )
    train.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override any config key (YAML value), e.g. n_steps=256 or env.traffic_density=10 (default: none)",
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.set_defaults(func=cmd_train)


def cmd_train(args: argparse.Namespace) -> int:
    """Train Safe PPO (SB3) with the paper's hyperparameters, or continue a run (``--resume``).

    Precedence: defaults (``configs/ppo_paper.yaml``) or the resumed run's saved config < ``--config``
    < ``--set KEY=VALUE`` < the named flags.
    """
    from highway_lc.experiments.training import (
        TrainConfigError,
        check_run_outputs,
        load_config_file,
        parse_override,
        resolve_run_config,
        train,
    )

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out must be a directory, got the file {args.out}")
    check_run_outputs(out, {"--config": args.config, "--init-model": args.init_model})
    flags = {
        "total_timesteps": args.timesteps,
        "seed": args.seed,
        "n_envs": args.n_envs,
        "shield": False if args.no_shield else None,
        "backend": args.backend,
        "algo": args.algo,
        "init_model": args.init_model,
        "progress_bar": False if args.no_progress else None,
    }
    try:
        overrides = [load_config_file(args.config)] if args.config else []
        overrides += [parse_override(text) for text in args.set or []]
        overrides.append(
            {k: v for k, v in flags.items() if v is not None}
        )  # only what was given (resume keeps the rest)
        cfg, changed = resolve_run_config(out, args.resume, overrides, args.overwrite)
        if changed:
            logger.info(f"resuming with changed settings: {', '.join(changed)}")
        train(cfg, out, resume=args.resume, overwrite=args.overwrite)
    except TrainConfigError as error:
        raise UserError(str(error)) from None
    return 0
