"""The road of the scenario: the exit-ramp geometry and its highway-env lane network
(:mod:`~highway_lc.road.geometry`), and the probabilistic traffic that fills it
(:mod:`~highway_lc.road.traffic`). The classes and functions of the former ``highway_lc.road`` module
import from here; its geometry constants from :mod:`highway_lc.road.geometry`."""

from __future__ import annotations

from highway_lc.road.geometry import ExitRampGeometry, build_network, geometry_from_config
from highway_lc.road.traffic import TrafficModel, TrafficStats, TrafficVehicle, equilibrium_speed

__all__ = [
    "ExitRampGeometry",
    "TrafficModel",
    "TrafficStats",
    "TrafficVehicle",
    "build_network",
    "equilibrium_speed",
    "geometry_from_config",
]
