"""``highway-lc compare``: several policies on the same seeds, the paper's Table II."""

from __future__ import annotations

import argparse

from highway_lc.cli import checks
from highway_lc.cli.files import command_inputs
from highway_lc.cli.options import add_backend, add_episodes, add_executor, add_shield_penalty
from highway_lc.errors import UserError
from highway_lc.outputs import check_output_dir, json_text, write_outputs


def add_parser(sub) -> None:
    """The ``compare`` subcommand."""
    compare = sub.add_parser("compare", help="evaluate several policies on the same seeds (the paper's Table II)")
    sources = compare.add_mutually_exclusive_group(required=True)
    sources.add_argument(
        "--policies",
        nargs="+",
        metavar="ENTRY",
        help="NAME[:THRESHOLD][+shield|+worst-case], e.g. gap:10 ttc:3 pretrained+shield model.zip "
        "(default: none; this or --from-json)",
    )
    sources.add_argument(
        "--from-json",
        nargs="+",
        metavar="FILE",
        help="build the table from saved `evaluate --json` files of the same episodes instead of running them "
        "(default: none)",
    )
    compare.add_argument(
        "--shield-for",
        action="append",
        metavar="NAMES",
        help="comma-separated names to run with the shield (same as NAME+shield; default: none)",
    )
    add_shield_penalty(compare)
    compare.add_argument("--out", required=True, help="directory for table2.md, table2.csv and results.json")
    add_episodes(compare)
    add_backend(compare)
    add_executor(compare)
    compare.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    """Evaluate several policies on the same seeds (or read saved evaluations); write Table II as Markdown and CSV."""
    from highway_lc.experiments.comparisons import comparison

    out = check_output_dir(args.out, comparison.COMPARE_FILES, command_inputs(args))
    interrupted = False
    try:
        if args.from_json:
            results, config, episodes, seed, backend = comparison.saved_evaluations(args.from_json)
        else:
            if not args.policies:
                raise UserError("give --policies ENTRY ... (or --from-json FILE ...)")
            episodes, seed, backend = checks.episodes(args), args.seed, args.backend
            checks.check_batched(args)
            config = checks.validated_config(args.config, backend)
            shield_for = {name for item in (args.shield_for or []) for name in item.split(",") if name}
            planned = comparison.plan_comparison(args.policies, config, shield_for)
            entries = [comparison.parse_policy_entry(entry) for entry in args.policies]
            shielded = [name for name, _, shield in entries if shield or name in shield_for]
            shield_penalty = checks.shield_penalty(args, bool(shielded), shielded)
            results, interrupted = comparison.run_comparison(
                planned,
                config,
                episodes,
                seed,
                args.jobs,
                backend,
                shield_penalty=shield_penalty,
                progress=not args.no_progress,
                num_envs=args.num_envs,
                **checks.executor(args),
            )
    except ValueError as error:  # EvaluationError: a bad entry, policy or saved file
        raise UserError(str(error)) from None
    data = {"config": config, "backend": backend, "results": results}
    markdown, files = comparison.table_two(results, out, episodes, seed, backend, interrupted)
    files[out / "results.json"] = json_text(data)
    write_outputs(files, data)
    print(markdown)
    return 130 if interrupted else 0  # the shell's code for Ctrl-C: the table holds the finished episodes
