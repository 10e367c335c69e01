"""SUMO backend of the exit-lane-change scenario (optional extra: ``pip install "highway-lc[sumo]"``).

:class:`SumoExitLaneChangeEnv` (id ``exit-lane-change-sumo-v0``) runs the traffic in SUMO (libsumo) and
keeps highway-env's road as a mirror of SUMO's state, so the ego, observation, reward, shield,
baselines and renderer are the highway-env backend's, unchanged. See :mod:`highway_lc.backends.sumo.env`.

Importing this package does not import SUMO; constructing the env does, and without SUMO it raises
an ``ImportError`` with :data:`MISSING_SUMO_MESSAGE`.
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


def __getattr__(name: str):
    # Lazy: ``import highway_lc.backends.sumo`` stays free of SUMO (and of the env module) until it is used.
    if name == "SumoExitLaneChangeEnv":
        from highway_lc.backends.sumo.env import SumoExitLaneChangeEnv

        return SumoExitLaneChangeEnv
    raise AttributeError(name)


__all__ = ["MISSING_SUMO_MESSAGE", "SumoExitLaneChangeEnv", "require_sumo"]
