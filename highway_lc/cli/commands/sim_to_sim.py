"""``highway-lc sim-to-sim``: the cross-simulator table of the same policies and seeds on two backends."""

from __future__ import annotations

import argparse

from highway_lc.cli.files import command_inputs
from highway_lc.errors import UserError
from highway_lc.outputs import check_output_dir, json_text, write_outputs


def add_parser(sub) -> None:
    """The ``sim-to-sim`` subcommand."""
    crosssim = sub.add_parser(
        "sim-to-sim", help="the cross-simulator table: the same policies and seeds on two backends"
    )
    for backend, label in (("highway-env", "highway-env"), ("sumo", "SUMO (--backend sumo)"), ("batched", "batched")):
        crosssim.add_argument(
            f"--{backend}",
            nargs="+",
            metavar="FILE",
            help=f"compare results.json / evaluate --json files of the {label} backend (default: none)",
        )
    crosssim.add_argument(
        "--first",
        nargs="+",
        metavar="FILE",
        help="result files of one backend (any; read from the files; default: none)",
    )
    crosssim.add_argument(
        "--second",
        nargs="+",
        metavar="FILE",
        help="result files of another backend: the gaps are second minus first (default: none)",
    )
    crosssim.add_argument("--out", help="directory for sim_to_sim.md and sim_to_sim.json (default: none, stdout only)")
    crosssim.set_defaults(func=cmd_sim_to_sim)


def cmd_sim_to_sim(args: argparse.Namespace) -> int:
    """The cross-simulator table: policies evaluated on two backends, paired by seed."""
    from highway_lc.envs.backend_config import backend_keys
    from highway_lc.experiments.comparisons.crosssim import (
        BACKENDS,
        backend_key,
        check_same_scenario,
        merge_results,
        results_backend,
        sim_to_sim_markdown,
        sim_to_sim_rows,
    )

    named = [
        (backend, getattr(args, backend_key(backend))) for backend in BACKENDS if getattr(args, backend_key(backend))
    ]
    if args.first or args.second:
        if named or not (args.first and args.second):
            raise UserError("give --first FILE ... and --second FILE ... (or two of --highway-env, --sumo, --batched)")
        sources = [(None, args.first), (None, args.second)]
    elif len(named) != 2:
        raise UserError(
            "give the result files of two backends: two of --highway-env, --sumo, --batched (or --first and --second)"
        )
    else:
        sources = named
    out = check_output_dir(args.out, ("sim_to_sim.md", "sim_to_sim.json"), command_inputs(args)) if args.out else None
    try:
        backends = [backend or results_backend(paths) for backend, paths in sources]
        (first_config, first), (second_config, second) = (
            merge_results(paths, backend) for backend, (_, paths) in zip(backends, sources, strict=True)
        )
        if backends[0] == backends[1]:
            raise ValueError(f"both runs are {backends[0]} runs: sim-to-sim compares two backends")
        check_same_scenario(
            first_config, second_config, set(backend_keys(backends[0])) | set(backend_keys(backends[1]))
        )
    except ValueError as error:
        raise UserError(str(error)) from None
    rows = sim_to_sim_rows(first, second, (backends[0], backends[1]))
    if not rows:
        raise UserError(
            "no policy was evaluated on common seeds on both backends (labels must match, e.g. pretrained+shield)"
        )
    markdown = sim_to_sim_markdown(rows)
    print(markdown)
    if out is not None:
        data = {**{backend_key(b): paths for b, (_, paths) in zip(backends, sources, strict=True)}, "rows": rows}
        write_outputs({out / "sim_to_sim.md": markdown + "\n", out / "sim_to_sim.json": json_text(data)}, data)
    return 0
