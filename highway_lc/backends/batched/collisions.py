"""Compiled collisions: ``Road.step``'s pair loop over highway-env's rotated rectangles (separating axes),
run as a sort and sweep along x, the touching pairs handled in highway-env's pair order."""

from __future__ import annotations

import math

import numpy as np

from highway_lc.backends.batched.geometry import (
    kernel,
)
from highway_lc.backends.batched.neighbours import sort_by_x
from highway_lc.backends.batched.state import (
    OBSTACLE,
)
from highway_lc.backends.batched.traffic import velocity


@kernel
def _corners(veh, e: int, i: int, out) -> None:
    """``RoadObject.polygon()``: the rotated rectangle's corners, closed (5 points)."""
    x, y, heading, length, width = veh[0], veh[1], veh[2], veh[10], veh[11]
    c, s = math.cos(heading[e, i]), math.sin(heading[e, i])
    hl, hw = length[e, i] / 2, width[e, i] / 2
    lx = (-hl, -hl, hl, hl)
    ly = (-hw, hw, hw, -hw)
    for m in range(4):
        out[m, 0] = c * lx[m] - s * ly[m] + x[e, i]
        out[m, 1] = s * lx[m] + c * ly[m] + y[e, i]
    out[4, 0], out[4, 1] = out[0, 0], out[0, 1]


@kernel
def _project(poly, nx: float, ny: float):
    low, high = np.inf, -np.inf
    for m in range(5):
        d = poly[m, 0] * nx + poly[m, 1] * ny
        low = min(low, d)
        high = max(high, d)
    return low, high


@kernel
def _interval_distance(min_a: float, max_a: float, min_b: float, max_b: float) -> float:
    return min_b - max_a if min_a < min_b else min_a - max_b


@kernel
def polygons_intersecting(a, b, dax: float, day: float, dbx: float, dby: float):
    """``utils.are_polygons_intersecting``: (intersecting, will intersect, translation x, y)."""
    intersecting = will_intersect = True
    min_distance, tx, ty = np.inf, 0.0, 0.0
    for which in range(2):
        poly = a if which == 0 else b
        for m in range(4):
            nx, ny = -poly[m + 1, 1] + poly[m, 1], poly[m + 1, 0] - poly[m, 0]
            norm = math.sqrt(nx * nx + ny * ny)
            nx, ny = nx / norm, ny / norm
            min_a, max_a = _project(a, nx, ny)
            min_b, max_b = _project(b, nx, ny)
            if _interval_distance(min_a, max_a, min_b, max_b) > 0:
                intersecting = False
            projection = nx * (dax - dbx) + ny * (day - dby)
            if projection < 0:
                min_a += projection
            else:
                max_a += projection
            distance = _interval_distance(min_a, max_a, min_b, max_b)
            if distance > 0:
                will_intersect = False
            if not intersecting and not will_intersect:
                return False, False, 0.0, 0.0
            if abs(distance) < min_distance:
                min_distance = abs(distance)
                cx = (a[0, 0] + a[1, 0] + a[2, 0] + a[3, 0]) / 4 - (b[0, 0] + b[1, 0] + b[2, 0] + b[3, 0]) / 4
                cy = (a[0, 1] + a[1, 1] + a[2, 1] + a[3, 1]) / 4 - (b[0, 1] + b[1, 1] + b[2, 1] + b[3, 1]) / 4
                sign = 1.0 if cx * nx + cy * ny > 0 else -1.0
                tx, ty = sign * nx, sign * ny
    if will_intersect:
        return intersecting, True, min_distance * tx, min_distance * ty
    return intersecting, False, 0.0, 0.0


@kernel
def _test_collision(veh, e: int, i: int, j: int, dt: float, a, b):
    """``RoadObject._is_colliding(i, j, dt)`` with its spherical pre-check: (intersecting, will, tx, ty)."""
    x, y, speed, length, width = veh[0], veh[1], veh[3], veh[10], veh[11]
    dx, dy = x[e, j] - x[e, i], y[e, j] - y[e, i]
    diag_i = math.sqrt(length[e, i] ** 2 + width[e, i] ** 2)
    diag_j = math.sqrt(length[e, j] ** 2 + width[e, j] ** 2)
    if math.sqrt(dx * dx + dy * dy) > (diag_i + diag_j) / 2 + speed[e, i] * dt:
        return False, False, 0.0, 0.0
    _corners(veh, e, i, a)
    _corners(veh, e, j, b)
    vix, viy = velocity(veh, e, i)
    vjx, vjy = velocity(veh, e, j)
    return polygons_intersecting(a, b, vix * dt, viy * dt, vjx * dt, vjy * dt)


@kernel
def collisions(veh, scratch, e: int, dt: float) -> None:
    """``Road.step``'s collision loop: every pair (i < j in list order, objects last) that can touch.

    The tests depend on positions only, so they run in x order (sort and sweep); the few pairs that
    touch then act (``handle_collisions``: impacts, crashes) in highway-env's pair order.
    """
    x, speed, length, width, impact_x, impact_y = veh[0], veh[3], veh[10], veh[11], veh[8], veh[9]
    kind, crashed, has_impact, order, count = veh[15], veh[19], veh[20], veh[21], veh[22]
    xorder, xpos, hits, corners = scratch[0], scratch[1], scratch[6], scratch[7]
    n = sort_by_x(veh, e, scratch)
    m = count[e]
    reach, diag = 0.0, 0.0
    for a in range(n):
        slot = xorder[e, a]
        diag = max(diag, math.sqrt(length[e, slot] ** 2 + width[e, slot] ** 2))
        reach = max(reach, speed[e, slot] * dt)
    for a in range(m):
        xpos[e, order[e, a]] = a  # now the rank in list order (the obstacle: m)
    xpos[e, 0] = m
    radius = diag + reach + 1e-6
    pa, pb = corners[e, 0], corners[e, 1]
    found = 0
    for a in range(n):
        b = a + 1
        while b < n and x[e, xorder[e, b]] - x[e, xorder[e, a]] <= radius:
            ra, rb = xpos[e, xorder[e, a]], xpos[e, xorder[e, b]]
            i, j = (xorder[e, a], xorder[e, b]) if ra < rb else (xorder[e, b], xorder[e, a])
            intersecting, will, tx, ty = _test_collision(veh, e, i, j, dt, pa, pb)
            if (intersecting or will) and found < hits.shape[1]:
                hits[e, found, 0] = min(ra, rb) * (m + 1) + max(ra, rb)
                hits[e, found, 1] = (1 if intersecting else 0) + (2 if will else 0)
                hits[e, found, 2], hits[e, found, 3] = tx, ty
                found += 1
            b += 1
    # Hits are rare (a crash ends the episode): sort them by pair order, then act.
    for a in range(1, found):
        row0, row1, row2, row3 = hits[e, a, 0], hits[e, a, 1], hits[e, a, 2], hits[e, a, 3]
        b = a - 1
        while b >= 0 and hits[e, b, 0] > row0:
            for c in range(4):
                hits[e, b + 1, c] = hits[e, b, c]
            b -= 1
        hits[e, b + 1, 0], hits[e, b + 1, 1], hits[e, b + 1, 2], hits[e, b + 1, 3] = row0, row1, row2, row3
    for a in range(found):
        code, flags, tx, ty = int(hits[e, a, 0]), int(hits[e, a, 1]), hits[e, a, 2], hits[e, a, 3]
        ra, rb = code // (m + 1), code % (m + 1)
        i = order[e, ra]
        j = 0 if rb == m else order[e, rb]
        if flags & 2:
            if kind[e, j] == OBSTACLE:
                impact_x[e, i], impact_y[e, i], has_impact[e, i] = tx, ty, True
            else:
                impact_x[e, i], impact_y[e, i], has_impact[e, i] = tx / 2, ty / 2, True
                impact_x[e, j], impact_y[e, j], has_impact[e, j] = -tx / 2, -ty / 2, True
        if flags & 1:
            crashed[e, i] = True
            crashed[e, j] = True
