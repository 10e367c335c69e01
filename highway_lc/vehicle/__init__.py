"""The ego vehicle: :class:`LaneChangeVehicle` (IDM longitudinal control, quintic lateral plans from
:mod:`~highway_lc.vehicle.lateral`) and the search of its four neighbours C0-C3
(:mod:`~highway_lc.vehicle.neighbours`). The names of the former ``highway_lc.vehicle`` module import
from here."""

from __future__ import annotations

from highway_lc.vehicle.ego import (
    ABORT,
    ABORTING,
    CHANGE,
    CHANGING,
    FOLLOW_CURRENT,
    FOLLOW_TARGET,
    IDLE,
    IDM_DELTA,
    IDM_DISTANCE_WANTED,
    IDM_TIME_WANTED,
    KEEP,
    LaneChangeVehicle,
    idm_acceleration,
)
from highway_lc.vehicle.lateral import QuinticProfile, plan_lateral
from highway_lc.vehicle.neighbours import Surroundings, find_surroundings

__all__ = [
    "ABORT",
    "ABORTING",
    "CHANGE",
    "CHANGING",
    "FOLLOW_CURRENT",
    "FOLLOW_TARGET",
    "IDLE",
    "IDM_DELTA",
    "IDM_DISTANCE_WANTED",
    "IDM_TIME_WANTED",
    "KEEP",
    "LaneChangeVehicle",
    "QuinticProfile",
    "Surroundings",
    "find_surroundings",
    "idm_acceleration",
    "plan_lateral",
]
