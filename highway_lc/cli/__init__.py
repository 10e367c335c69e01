"""The ``highway-lc`` command line.

One module a subcommand in :mod:`highway_lc.cli.commands` (its options and its ``cmd_<name>(args) -> int``),
the options they share in :mod:`~highway_lc.cli.options` (read and checked by :mod:`~highway_lc.cli.checks`),
and :func:`main` in :mod:`~highway_lc.cli.main`. Bad input raises :class:`~highway_lc.errors.UserError`
(``CliError`` here), which ``main`` prints as one line and turns into exit code 2 (never a traceback from
deep inside). Results (tables, JSON) go to stdout; the library's log messages (``logging``, logger
``highway_lc``) go to stderr as ``highway-lc: message``, from INFO up.
"""

from __future__ import annotations

# The old module's private names, for its callers (the tests): the parser class and the --config check.
from highway_lc.cli.checks import validated_config as _validated_config  # noqa: F401
from highway_lc.cli.commands.train import TRAIN_SPEEDS
from highway_lc.cli.main import build_parser, configure_logging, main
from highway_lc.cli.options import DefaultsFormatter
from highway_lc.cli.options import Parser as _Parser  # noqa: F401
from highway_lc.config.loading import load_env_config
from highway_lc.errors import UserError as CliError
from highway_lc.outputs import json_text

__all__ = [
    "TRAIN_SPEEDS",
    "CliError",
    "DefaultsFormatter",
    "build_parser",
    "configure_logging",
    "json_text",
    "load_env_config",
    "main",
]
