"""``highway-lc paired``: paired differences of one evaluation against others of the same episodes
(:mod:`highway_lc.experiments.analysis.paired`)."""

from __future__ import annotations

import argparse

from highway_lc.errors import UserError
from highway_lc.experiments.analysis.paired import BOOTSTRAP_REPS
from highway_lc.outputs import check_output_dir, json_text, write_outputs


def add_parser(sub) -> None:
    """The ``paired`` subcommand."""
    paired = sub.add_parser(
        "paired",
        help="paired differences (success, collisions, return) of a policy against others on the same episodes",
    )
    paired.add_argument("--policy", required=True, metavar="FILE", help="evaluate --json file of the policy")
    paired.add_argument(
        "--against", nargs="+", required=True, metavar="FILE", help="evaluate --json files of the same episodes"
    )
    paired.add_argument("--out", help="directory for paired.md and paired.json (default: none, stdout only)")
    paired.add_argument(
        "--bootstrap-reps", type=int, default=BOOTSTRAP_REPS, help=f"bootstrap resamples (default {BOOTSTRAP_REPS:,})"
    )
    paired.set_defaults(func=cmd_paired)


def cmd_paired(args: argparse.Namespace) -> int:
    """Print (and with ``--out`` write) the paired table."""
    from highway_lc.experiments.analysis.paired import paired_markdown, paired_rows, read_paired_inputs

    if not 100 <= args.bootstrap_reps <= 10**6:
        raise UserError(f"--bootstrap-reps must be in [100, 1,000,000], got {args.bootstrap_reps}")
    inputs = {f"input file {name}": name for name in [args.policy, *args.against]}
    out = check_output_dir(args.out, ("paired.md", "paired.json"), inputs) if args.out else None
    try:
        policy, others = read_paired_inputs(args.policy, args.against)
        rows = paired_rows(policy, others, args.bootstrap_reps)
    except ValueError as error:
        raise UserError(str(error)) from None
    markdown = paired_markdown(rows)
    print(markdown)
    if out is not None:
        data = {"policy": args.policy, "against": args.against, "rows": rows}
        write_outputs({out / "paired.md": markdown + "\n", out / "paired.json": json_text(data)}, data)
    return 0
