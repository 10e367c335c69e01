"""SUMO backend of the exit-lane-change scenario (optional extra: ``pip install "highway-lc[sumo]"``).

:class:`SumoExitLaneChangeEnv` (id ``exit-lane-change-sumo-v0``) runs the traffic in SUMO (libsumo) and
keeps highway-env's road as a mirror of SUMO's state, so the ego, observation, reward, shield,
baselines and renderer are the highway-env backend's, unchanged. See :mod:`highway_lc.backends.sumo.env`.

Importing this package does not import SUMO; constructing the env does, and without SUMO it raises
an ``ImportError`` with :data:`MISSING_SUMO_MESSAGE`.
"""

from __future__ import annotations

from highway_lc.backends.sumo.require import MISSING_SUMO_MESSAGE, require_sumo


def __getattr__(name: str):
    # Lazy: ``import highway_lc.backends.sumo`` stays free of SUMO (and of the env module) until it is used.
    if name == "SumoExitLaneChangeEnv":
        from highway_lc.backends.sumo.env import SumoExitLaneChangeEnv

        return SumoExitLaneChangeEnv
    raise AttributeError(name)


__all__ = ["MISSING_SUMO_MESSAGE", "SumoExitLaneChangeEnv", "require_sumo"]
