"""Scalar lane maths of the fast road: highway-env's lane projections, headings and helpers in ``math``,
with the same IEEE-754 operations in the same order as the stock NumPy code."""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane


_PI = np.pi
_TWO_PI = 2 * np.pi
_NAN = float("nan")


# Lane kinds with a scalar fast path (exact types only: a subclass may override any formula).
_GENERIC, _STRAIGHT, _SINE, _CIRCULAR = 0, 1, 2, 3


def _lane_geometry(lane: AbstractLane) -> tuple:
    """Precomputed scalars of a lane, for the scalar projections below.

    :param lane: a lane
    :return: ``(kind, *parameters)``
    """
    t = type(lane)
    if t is StraightLane or t is SineLane:
        sx, sy = float(lane.start[0]), float(lane.start[1])
        d0, d1 = float(lane.direction[0]), float(lane.direction[1])
        l0, l1 = float(lane.direction_lateral[0]), float(lane.direction_lateral[1])
        if t is StraightLane:
            return (_STRAIGHT, sx, sy, d0, d1, l0, l1, lane.heading, lane.length, lane.width)
        return (_SINE, sx, sy, d0, d1, l0, l1, lane.heading, lane.length, lane.width,
                lane.amplitude, lane.pulsation, lane.phase)
    if t is CircularLane:
        return (_CIRCULAR, float(lane.center[0]), float(lane.center[1]), lane.start_phase, lane.direction,
                lane.radius, lane.length, lane.width)
    return (_GENERIC,)


def _wrap_to_pi(x: float) -> float:
    """``utils.wrap_to_pi`` (Python's float ``%`` equals NumPy's on float64)."""
    return ((x + _PI) % _TWO_PI) - _PI


def _local(geom: tuple, lane: AbstractLane, position: np.ndarray) -> tuple[float, float]:
    """``lane.local_coordinates(position)`` with scalar math, same operations as the stock code."""
    kind = geom[0]
    if kind == _STRAIGHT or kind == _SINE:
        dx = position[0] - geom[1]
        dy = position[1] - geom[2]
        s = float(dx * geom[3] + dy * geom[4])
        r = float(dx * geom[5] + dy * geom[6])
        if kind == _SINE:
            r = r - geom[10] * math.sin(geom[11] * s + geom[12])
        return s, r
    if kind == _CIRCULAR:
        dx = float(position[0]) - geom[1]
        dy = float(position[1]) - geom[2]
        start_phase, direction, radius = geom[3], geom[4], geom[5]
        phi = math.atan2(dy, dx)
        phi = start_phase + _wrap_to_pi(phi - start_phase)
        r = math.sqrt(dx * dx + dy * dy)  # == np.linalg.norm of a 2-vector
        return direction * (phi - start_phase) * radius, direction * (radius - r)
    return lane.local_coordinates(position)


def _heading_at(geom: tuple, lane: AbstractLane, s: float) -> float:
    """``lane.heading_at(s)``, scalar."""
    kind = geom[0]
    if kind == _STRAIGHT:
        return geom[7]
    if kind == _SINE:
        return geom[7] + math.atan(geom[10] * geom[11] * math.cos(geom[11] * s + geom[12]))
    if kind == _CIRCULAR:
        phi = geom[4] * s / geom[5] + geom[3]
        return phi + _PI / 2 * geom[4]
    return lane.heading_at(s)


def _lane_distance_with_heading(geom: tuple, lane: AbstractLane, position: np.ndarray, heading: float | None) -> float:
    """``lane.distance_with_heading(position, heading)`` (default weight 1), scalar."""
    if geom[0] == _GENERIC:
        return lane.distance_with_heading(position, heading)
    s, r = _local(geom, lane, position)
    length = lane.length
    if heading is None:
        return abs(r) + max(s - length, 0) + max(0 - s, 0)
    angle = abs(_wrap_to_pi(heading - _heading_at(geom, lane, s)))
    return abs(r) + max(s - length, 0) + max(0 - s, 0) + 1.0 * angle


def _nearest_on_lane(order: list[int], s_values: list[float], offset: float, start: int, direction: int,
                     items: list, vehicle: object, earlier: list[set[int]]) -> tuple[float | None, int]:
    """The first eligible object from ``start`` in ``direction`` (+1 ahead, -1 behind) on a lane's sorted list.

    Returns ``(s, snapshot index)``, ``(None, -1)`` if there is none. Among objects at the same ``s`` it
    keeps the largest snapshot index ahead and the smallest behind: the one the stock Road's linear scan
    over ``road.vehicles`` ends with. Eligible: not ``vehicle`` itself, not on a lane searched earlier.
    """
    q, best, bk, n = start, None, -1, len(order)
    while 0 <= q < n:
        k = order[q]
        sv = s_values[q] + offset
        if best is not None and sv != best:
            break
        if items[k] is not vehicle and not any(k in e for e in earlier):
            if best is None or (k > bk if direction > 0 else k < bk):
                best, bk = sv, k
        q += direction
    return best, bk


def _clip(x: float, low: float, high: float) -> float:
    """``np.clip`` of a scalar (NaN propagates)."""
    if x != x:
        return x
    return low if x < low else (high if x > high else x)


def _not_zero(x: float, eps: float = 1e-2) -> float:
    if abs(x) > eps:
        return x
    elif x >= 0:
        return eps
    else:
        return -eps


def _power(x: float, exponent: float) -> float:
    """``np.power(x, exponent)`` for a scalar.

    NumPy's float64 power loop special-cases some exponents (2 is ``x * x``, 0.5 ``sqrt`` ...) and
    otherwise calls the C library's ``pow``, as Python's ``**`` does.
    """
    if exponent == 2:
        return x * x
    if x >= 0.0 and exponent not in (0.5, -1.0, 0.0, 1.0, -0.5, -2.0):
        return float(x) ** float(exponent)
    return float(np.power(x, exponent))
