"""The files a command reads and writes, from its options: what ``main`` locks while the command runs, and
what no output may overwrite."""

from __future__ import annotations

import argparse
from pathlib import Path

from highway_lc.cli.commands.experiment import experiment_out
from highway_lc.errors import UserError
from highway_lc.outputs import check_not_input


def command_inputs(args: argparse.Namespace) -> dict[str, str]:
    """The files a command reads (``--config``, model files, saved evaluations), ``{description: path}``."""
    inputs = {}
    if getattr(args, "config", None):
        inputs["--config file"] = args.config
    from highway_lc.experiments.comparisons.comparison import parse_policy_entry

    try:
        candidates = [getattr(args, "policy", None)] + [
            parse_policy_entry(e)[0] for e in getattr(args, "policies", None) or []
        ]
    except ValueError as error:  # a bad entry: the same one-line error as when the comparison plans it
        raise UserError(str(error)) from None
    from highway_lc.policies.loading import model_file

    for name in candidates + [getattr(args, "init_model", None)]:
        if name is not None and model_file(name).is_file():  # 'pretrained': the shipped model's file
            inputs[f"model {name}"] = str(model_file(name))
    for option in ("from_json", "highway_env", "sumo", "batched", "first", "second"):
        for name in getattr(args, option, None) or []:
            inputs[f"input file {name}"] = name
    return inputs


def command_outputs(args: argparse.Namespace) -> dict[str, tuple[str, bool]]:
    """The folders and files a command writes, ``{description: (path, is_dir)}``: each is locked while it runs."""
    outputs = {}
    if getattr(args, "json", None):
        outputs["--json"] = (args.json, False)
    out = getattr(args, "out", None)
    if args.command == "experiment":
        out = str(experiment_out(args))
    if out:
        outputs["--out"] = (out, args.command != "render")  # render's --out is its GIF
    inputs = command_inputs(args)
    for what, (path, _) in outputs.items():  # before a lock is made next to it (e.g. in the package's models)
        check_not_input(Path(path), inputs, what)
    return outputs
