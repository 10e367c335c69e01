"""The optional parts of highway-lc (``pip install 'highway-lc[EXTRA]'``) and the one-line error of a missing one.

The core install trains, evaluates, compares and renders on the highway-env and batched backends;
each extra adds one feature's packages (``pyproject.toml``'s ``[project.optional-dependencies]``).
A feature imports its package with :func:`require`, so a missing extra reads, e.g.::

    highway-lc: --backend sumo needs: pip install 'highway-lc[sumo]'

(``highway-lc`` prints a :class:`MissingExtra` as that one line and exits 2).
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from collections.abc import Iterator
from types import ModuleType

#: extra -> what it adds (the features that need it).
EXTRAS = {
    "sumo": "--backend sumo (SUMO's traffic: eclipse-sumo, libsumo, sumolib)",
    "ray": "highway-lc tune and --executor ray (Ray Tune)",
    "zoo": "rl-zoo3 on highway_lc/integrations/rl_zoo3.yaml",
    "analysis": "results across training seeds (rliable's IQM and bootstrap intervals)",
    "tensorboard": "TensorBoard logs of training (--set tensorboard=true)",
    "test": "the test suite and the lint checks (pytest, hypothesis, ruff, mypy)",
    "docs": "the Sphinx documentation",
}


class MissingExtra(ImportError):
    """An optional package is not installed: the message names the feature and the extra to install."""


def install_hint(feature: str, extra: str) -> str:
    """``"<feature> needs: pip install 'highway-lc[<extra>]'"``."""
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; known: {', '.join(EXTRAS)}")
    return f"{feature} needs: pip install 'highway-lc[{extra}]'"


def require(module: str, extra: str, feature: str) -> ModuleType:
    """Import ``module`` of an extra.

    :param module: the module to import (e.g. ``libsumo``)
    :param extra: the extra that installs it (a key of :data:`EXTRAS`)
    :param feature: what needs it, as the user asked for it (e.g. ``--backend sumo``)
    :raises MissingExtra: ``module`` cannot be imported
    """
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise MissingExtra(install_hint(feature, extra)) from error


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Whatever is printed inside goes to stderr: Python's ``print`` and C's writes to file descriptor 1.

    Around the import of a package that prints a notice on stdout (libsumo's pyarrow version warning),
    which would corrupt a command's results there (``--json -``).
    """
    sys.stdout.flush()
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # no file descriptor 1 (a closed stdout): Python's redirection alone
        saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stderr.flush()
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)
