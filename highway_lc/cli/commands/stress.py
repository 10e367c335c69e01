"""``highway-lc stress``: policies on the stress suite's severity ladders (docs/stress.md)."""

from __future__ import annotations

import argparse
import sys

from highway_lc.cli import checks
from highway_lc.cli.files import command_inputs
from highway_lc.cli.options import add_config, add_shield_penalty
from highway_lc.errors import UserError

#: The policies run when ``--policies`` is not given.
DEFAULT_POLICIES = ("pretrained", "pretrained+shield", "ttc", "gap")


def add_parser(sub) -> None:
    """The ``stress`` subcommand."""
    from highway_lc.experiments.stress.ladders import AXES
    from highway_lc.experiments.stress.runner import STRESS_EPISODES, STRESS_SEED

    stress = sub.add_parser(
        "stress", help="policies on severity ladders of perturbed traffic and ego (success and at-fault rates)"
    )
    stress.add_argument(
        "--policies",
        nargs="+",
        metavar="ENTRY",
        default=list(DEFAULT_POLICIES),
        help="NAME[:THRESHOLD][+shield|+worst-case] entries, as compare's (default: "
        + " ".join(DEFAULT_POLICIES)
        + ")",
    )
    stress.add_argument(
        "--axes",
        nargs="+",
        choices=tuple(AXES),
        metavar="AXIS",
        help="the ladders to run, of: " + ", ".join(AXES) + " (default: every axis of --backend)",
    )
    stress.add_argument(
        "--levels", nargs="+", type=int, metavar="K", help="level indices to run (0: nominal; default: all)"
    )
    stress.add_argument(
        "--episodes",
        type=int,
        default=STRESS_EPISODES,
        help=f"episodes per (axis, level, policy) cell (default {STRESS_EPISODES})",
    )
    stress.add_argument(
        "--seed",
        type=int,
        default=STRESS_SEED,
        help=f"seed of every cell's first episode (default {STRESS_SEED:,}: held out from training and from Table II)",
    )
    stress.add_argument(
        "--jobs", type=int, default=1, help="worker processes of each cell (default 1; 0: one per core)"
    )
    stress.add_argument("--out", required=True, help="directory for results.json, stress.md, stress.png and cells/")
    stress.add_argument(
        "--backend",
        choices=("highway-env", "sumo", "batched"),
        default="highway-env",
        help="simulation backend (default highway-env; batched: the axes its kernels implement, every collision "
        "counted as the ego's fault)",
    )
    add_config(stress)
    add_shield_penalty(stress)
    stress.add_argument(
        "--dry-run", action="store_true", help="print the cells and episodes the command would run, run nothing"
    )
    stress.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    stress.set_defaults(func=cmd_stress)


def _axes_and_levels(args: argparse.Namespace) -> tuple[list[str], list[int] | None]:
    """``--axes`` (checked against ``--backend``) and ``--levels`` (checked against every axis)."""
    from highway_lc.experiments.stress.ladders import AXES, default_axes

    axes = list(dict.fromkeys(args.axes or default_axes(args.backend)))
    for name in axes:
        if args.backend not in AXES[name].backends:
            raise UserError(f"--axes {name} runs on --backend {' or '.join(AXES[name].backends)}, not {args.backend}")
    levels = None if args.levels is None else sorted(set(args.levels))
    for name in axes:
        count = len(AXES[name].levels)
        bad = [k for k in levels or [] if not 0 <= k < count]
        if bad:
            raise UserError(f"--levels {bad[0]}: axis {name} has levels 0 to {count - 1}")
    return axes, levels


def cmd_stress(args: argparse.Namespace) -> int:
    """Run every (axis, level, policy) cell, resuming finished ones; write results.json, stress.md, stress.png."""
    from highway_lc.experiments.comparisons.comparison import parse_policy_entry, plan_comparison
    from highway_lc.experiments.stress import report, runner
    from highway_lc.outputs import check_not_symlink, check_output_dir, write_atomic, write_outputs

    episodes = checks.episodes(args)
    axes, levels = _axes_and_levels(args)
    try:
        seed = runner.check_seed(args.seed)
        config = checks.validated_config(args.config, args.backend)
        entries = args.policies
        planned = plan_comparison(entries, config)
        names = [parse_policy_entry(entry)[0] for entry in entries]
    except ValueError as error:  # EvaluationError: a bad entry or policy
        raise UserError(f"--{error}" if str(error).startswith("seed ") else str(error)) from None
    out = check_output_dir(args.out, report.STRESS_FILES, command_inputs(args))
    shielded = [label for label, (_, shield) in planned.items() if shield]
    shield_penalty = checks.shield_penalty(args, bool(shielded), shielded)
    stress_run = runner.StressRun(
        out,
        {
            label: (policy, shield, runner.policy_digest(name))
            for (label, (policy, shield)), name in zip(planned.items(), names, strict=True)
        },
        config,
        episodes,
        seed,
        jobs=args.jobs,
        backend=args.backend,
        shield_penalty=shield_penalty,
        progress=not args.no_progress,
    )
    plan = stress_run.plan(axes, levels)
    if args.dry_run:
        print(plan)
        return 0
    print(f"highway-lc stress: {plan}", file=sys.stderr)
    try:
        results, interrupted = stress_run.run(axes, levels)
    except ValueError as error:  # what a backend refuses when a level's env is built
        raise UserError(str(error)) from None
    data = {"config": config, "backend": args.backend, "seed": seed, "episodes": episodes, "results": results}
    files = report.report_files(out, data, interrupted)
    picture = out / "stress.png"
    png = files.pop(picture)
    write_outputs({path: str(text) for path, text in files.items()}, data)
    check_not_symlink(picture)
    write_atomic(picture, png if isinstance(png, bytes) else png.encode())
    print(files[out / "stress.md"])
    print(f"ran {stress_run.ran_episodes} episodes; the report is in {out}")
    return 130 if interrupted else 0
