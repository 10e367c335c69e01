"""``highway-lc experiment``: the subcommand that runs (or continues) an experiment's spec."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from highway_lc import quick
from highway_lc.errors import UserError

logger = logging.getLogger(__name__)


def add_parser(sub) -> None:
    """The ``experiment`` subcommand: the whole experiment of a spec, resumable."""
    experiment = sub.add_parser(
        "experiment",
        help="the multi-seed experiment of a spec (tune, train, validate, test, tables, curves); rerun to resume",
    )
    experiment.add_argument(
        "--spec",
        required=True,
        help="experiment YAML: configs/experiments/small.yaml (tiny budgets) or configs/experiments/paper.yaml",
    )
    experiment.add_argument("--out", help="output directory (default results/experiment_SPECNAME)")
    experiment.add_argument("--levels", nargs="+", metavar="LEVEL", help="only these levels of the spec (default: all)")
    experiment.add_argument(
        "--train-jobs",
        type=int,
        metavar="N",
        help="trainings run side by side (default: the spec's train_jobs, else 1); Numba's threads are shared out",
    )
    experiment.set_defaults(func=cmd_experiment)


def experiment_out(args: argparse.Namespace) -> Path:
    """The output directory of ``highway-lc experiment``: ``--out``, else ``results/experiment_SPECNAME``."""
    return Path(args.out or f"results/experiment_{Path(args.spec).stem}")


def cmd_experiment(args: argparse.Namespace) -> int:
    """Run (or continue) the experiment of ``--spec``; print where the summary is."""
    from highway_lc.experiments.campaigns.runner import Experiment
    from highway_lc.experiments.campaigns.spec import ExperimentError, checked_int, load_spec

    try:
        spec = quick.cap_spec(load_spec(args.spec), args.levels)  # HIGHWAY_LC_QUICK=1: the docs' commands, small
        if args.train_jobs is not None:
            spec.train_jobs = checked_int(args.train_jobs, "--train-jobs", 1, 64)
        out = experiment_out(args)
        if out.exists() and not out.is_dir():
            raise ExperimentError(f"--out must be a directory, got the file {out}")
        summary = Experiment(spec, out).run(args.levels)
    except ExperimentError as error:
        raise UserError(str(error)) from None
    print(summary.read_text())
    logger.info(f"summary in {summary}")
    return 0
