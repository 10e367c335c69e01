"""Compiled neighbour queries: ``Road.neighbour_vehicles`` of the batched traffic.

They follow ``Road.neighbour_vehicles`` exactly (each object counts on the first searched lane it is on,
ties broken by list order) but scan the env's vehicles sorted by x from the querying vehicle outward and
stop once nothing further can be closer: on every lane of the scenario the longitudinal coordinate
grows with x at least as fast as x (circular ramp: within 5 %).
"""

from __future__ import annotations

import math

from highway_lc.backends.batched.geometry import (
    MAX_SEARCH,
    kernel,
    local_coordinates,
    on_lane,
)

#: Slack of the x-sorted neighbour scan [m] (rounding of lane coordinates vs x).
SCAN_SLACK = 1.0
#: Bound on ds/dx - 1 over the scenario's lanes (the circular off-ramp, off its centre line).
SCAN_STRETCH = 0.05


@kernel
def sort_by_x(veh, e: int, scratch) -> int:
    """Sort env ``e``'s vehicles and its obstacle (slot 0) by x into ``xorder[e]``; ``xpos`` is the inverse.

    Starts from the previous step's order (kept slots, then new ones in list order) and insertion-sorts:
    the order barely changes between steps. The order among equal x does not matter: neighbour ties
    are broken by list order, collision pairs are handled in list order.

    :return: the number of items sorted
    """
    x, alive, order, count = veh[0], veh[17], veh[21], veh[22]
    xorder, xpos, sorted_count, seen = scratch[0], scratch[1], scratch[4], scratch[5]
    n = 0
    for a in range(sorted_count[e]):
        slot = xorder[e, a]
        if slot == 0 or alive[e, slot]:
            xorder[e, n] = slot
            seen[e, slot] = True
            n += 1
    if not seen[e, 0]:
        xorder[e, n] = 0
        seen[e, 0] = True
        n += 1
    for a in range(count[e]):
        slot = order[e, a]
        if not seen[e, slot]:
            xorder[e, n] = slot
            n += 1
    for a in range(n):
        seen[e, xorder[e, a]] = False
    for a in range(1, n):
        slot = xorder[e, a]
        key = x[e, slot]
        b = a - 1
        while b >= 0 and x[e, xorder[e, b]] > key:
            xorder[e, b + 1] = xorder[e, b]
            b -= 1
        xorder[e, b + 1] = slot
    for a in range(n):
        xpos[e, xorder[e, a]] = a
    sorted_count[e] = n
    return n


@kernel
def prepare_scene(road, veh, e: int, scratch) -> int:
    """Before the vehicles act (positions, headings and speeds are fixed until they step): sort by x,
    and find every item's lanes (``on_lane(margin=1)``) with its longitudinal coordinate on each, for
    the neighbour queries; every item's heading cosine and sine, for the IDM's projected velocities
    (each IDM call would otherwise take six trigonometric functions, the same values again and again).

    :return: the number of items
    """
    kind, p, boxes = road[0], road[1], road[12]
    x, y, heading = veh[0], veh[1], veh[2]
    on_lane_s, on_lane_mask, cos_h, sin_h = scratch[2], scratch[3], scratch[8], scratch[9]
    n = sort_by_x(veh, e, scratch)
    xorder = scratch[0]
    for a in range(n):
        i = xorder[e, a]
        px, py = x[e, i], y[e, i]
        cos_h[e, i], sin_h[e, i] = math.cos(heading[e, i]), math.sin(heading[e, i])
        for k in range(kind.shape[0]):
            inside = False
            if boxes[k, 0] <= px <= boxes[k, 1] and boxes[k, 2] <= py <= boxes[k, 3]:
                sv, rv = local_coordinates(kind, p, k, px, py)
                if on_lane(p, k, sv, rv, 1.0):
                    inside = True
                    on_lane_s[e, i, k] = sv
            on_lane_mask[e, i, k] = inside
    return n


@kernel
def _searched_s(road, scratch, e: int, k: int, i: int):
    """Item i's longitudinal coordinate in lane ``k``'s frame, on the first searched lane it is on."""
    search_lane, search_offset = road[7], road[8]
    on_lane_s, on_lane_mask = scratch[2], scratch[3]
    for j in range(MAX_SEARCH):
        lane = search_lane[k, j]
        if lane < 0:
            break
        if on_lane_mask[e, i, lane]:
            return True, on_lane_s[e, i, lane] + search_offset[k, j]
    return False, 0.0


@kernel
def _query_s(road, veh, e: int, q: int, k: int) -> float:
    """The querying vehicle q's longitudinal coordinate on lane ``k`` (NaN: no neighbours)."""
    x, y = veh[0], veh[1]
    return local_coordinates(road[0], road[1], k, x[e, q], y[e, q])[0]


@kernel
def front_neighbour(road, veh, scratch, n: int, e: int, q: int, k: int) -> int:
    """The front vehicle of ``road.neighbour_vehicles(vehicle q, lane k)``, -1 for none.

    The front and the rear are independent searches: IDM needs only the front, so it scans only ahead.
    """
    x, serial = veh[0], veh[16]
    xorder, xpos = scratch[0], scratch[1]
    xq = x[e, q]
    s = _query_s(road, veh, e, q, k)
    if s != s:
        return -1
    front, front_s = -1, 0.0
    a = xpos[e, q]
    while a > 0 and x[e, xorder[e, a - 1]] >= xq - SCAN_SLACK:
        a -= 1
    while a < n:
        i = xorder[e, a]
        a += 1
        if i == q:
            continue
        if front >= 0 and x[e, i] - xq > (front_s - s) * (1.0 + SCAN_STRETCH) + SCAN_SLACK:
            break
        found, sv = _searched_s(road, scratch, e, k, i)
        if found and s <= sv and (front < 0 or sv < front_s or (sv == front_s and serial[e, i] > serial[e, front])):
            front, front_s = i, sv
    return front


@kernel
def rear_neighbour(road, veh, scratch, n: int, e: int, q: int, k: int) -> int:
    """The rear vehicle of ``road.neighbour_vehicles(vehicle q, lane k)``, -1 for none."""
    x, serial = veh[0], veh[16]
    xorder, xpos = scratch[0], scratch[1]
    xq = x[e, q]
    s = _query_s(road, veh, e, q, k)
    if s != s:
        return -1
    rear, rear_s = -1, 0.0
    a = xpos[e, q]
    while a < n - 1 and x[e, xorder[e, a + 1]] <= xq + SCAN_SLACK:
        a += 1
    while a >= 0:
        i = xorder[e, a]
        a -= 1
        if i == q:
            continue
        if rear >= 0 and xq - x[e, i] > (s - rear_s) * (1.0 + SCAN_STRETCH) + SCAN_SLACK:
            break
        found, sv = _searched_s(road, scratch, e, k, i)
        if found and sv < s and (rear < 0 or sv > rear_s or (sv == rear_s and serial[e, i] < serial[e, rear])):
            rear, rear_s = i, sv
    return rear


@kernel
def neighbours(road, veh, scratch, n: int, e: int, q: int, k: int):
    """``road.neighbour_vehicles(vehicle q, lane k)``: (front slot, rear slot), -1 for none."""
    return front_neighbour(road, veh, scratch, n, e, q, k), rear_neighbour(road, veh, scratch, n, e, q, k)
