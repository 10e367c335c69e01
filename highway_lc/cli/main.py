"""``main``: the parser built from the subcommands' modules, and what every command shares when it runs
(logging, quick mode, the outputs' locks, the one-line errors, Ctrl-C)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from highway_lc import quick
from highway_lc.cli.commands import (
    compare,
    compile_kernels,
    evaluate,
    experiment,
    paired,
    render,
    run,
    sim_to_sim,
    stress,
    sweep_baseline,
    train,
    tune,
)
from highway_lc.cli.files import command_outputs
from highway_lc.cli.options import Parser
from highway_lc.errors import UserError
from highway_lc.output_lock import hold_outputs
from highway_lc.outputs import OutputError, os_error_line

#: The subcommands, in the order of ``highway-lc --help``: each module's ``add_parser`` defines one.
COMMANDS = (
    run,
    evaluate,
    compare,
    sweep_baseline,
    stress,
    sim_to_sim,
    render,
    train,
    tune,
    paired,
    experiment,
    compile_kernels,
)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``highway-lc`` and all its subcommands (also what the docs' sphinx-argparse renders)."""
    parser = Parser(
        prog="highway-lc",
        description="Mandatory exit lane change with abort (Ye et al., IEEE IV 2020) on highway-env.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


class _StderrHandler(logging.StreamHandler):
    """A handler writing to the *current* ``sys.stderr`` (redirections and pytest's capture replace it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


_HANDLER = _StderrHandler()
_HANDLER.setFormatter(logging.Formatter("highway-lc: %(message)s"))


def configure_logging(level: int = logging.INFO) -> None:
    """What a user of the command sees of the library's logging: ``level`` and up on stderr (idempotent)."""
    package = logging.getLogger("highway_lc")
    package.setLevel(level)
    # The command owns how the package's messages look: a handler that a library puts on the root logger
    # (absl's, once rliable has logged) must not print each of them a second time.
    package.propagate = False
    if _HANDLER not in package.handlers:
        package.addHandler(_HANDLER)


def main(argv: list[str] | None = None) -> int:
    """Run ``highway-lc ARGV``; return its exit code (2: bad input, one line on stderr; 128 + signal: interrupted)."""
    from highway_lc import interrupts
    from highway_lc.extras import MissingExtra

    configure_logging()
    with interrupts.recording():
        outputs: dict[str, tuple[str, bool]] = {}
        try:
            parser = build_parser()
            args = quick.apply(parser.parse_args(argv))  # HIGHWAY_LC_QUICK=1: the docs' commands, small
            if not getattr(args, "func", None):
                parser.print_help()
                return 0
            outputs = command_outputs(args)
            with hold_outputs(outputs):  # one writer per output: released on any exit
                return int(args.func(args) or 0)
        except (UserError, OutputError, MissingExtra) as error:
            print(f"highway-lc: error: {error}", file=sys.stderr)
            return 2
        except OSError as error:  # a user-given path the command could not use: one line, not a traceback
            print(f"highway-lc: {os_error_line(error, [Path(p) for p, _ in outputs.values()])}", file=sys.stderr)
            return 2
        except BaseException as error:  # Ctrl-C, also when it surfaced as another error (numba compiling)
            signum = interrupts.interrupt_signal(error)
            if signum is None:
                raise
            print("highway-lc: interrupted", file=sys.stderr)
            return 128 + signum  # the shell's convention: 130 for Ctrl-C, 143 for SIGTERM
