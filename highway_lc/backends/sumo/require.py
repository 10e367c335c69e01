"""SUMO as an optional extra (``pip install "highway-lc[sumo]"``): the message naming it, and the check
that imports it. A module of its own so that the package (which exports them) and the modules that need
SUMO import it without importing each other.
"""

from __future__ import annotations

from highway_lc.extras import install_hint, require, stdout_to_stderr

MISSING_SUMO_MESSAGE = install_hint("--backend sumo", "sumo")


def require_sumo() -> None:
    """Import libsumo and sumolib, or raise :class:`~highway_lc.extras.MissingExtra` (an ``ImportError``)
    naming the extra to install."""
    # libsumo prints a warning on stdout when the installed pyarrow (e.g. Ray's) is not the one it was
    # built against: on stderr, stdout stays a command's results.
    with stdout_to_stderr():
        require("libsumo", "sumo", "--backend sumo")
    require("sumolib", "sumo", "--backend sumo")
