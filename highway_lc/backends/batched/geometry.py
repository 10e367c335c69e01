"""The road network as flat arrays, and compiled versions of highway-env's lane geometry.

:func:`lane_table` reads a highway-env :class:`~highway_env.road.road.RoadNetwork` (the one
:func:`highway_lc.road.geometry.build_network` builds) into a :class:`LaneTable`, so the kernels use the very
lanes of the highway-env backend: flat lane ``k`` is the ``k``-th lane of ``network.graph`` in
iteration order (the order highway-env's ``get_closest_lane_index`` scans, whose first minimum wins).
The ``@njit`` functions below are highway-env's ``StraightLane`` / ``SineLane`` / ``CircularLane``
formulas (``local_coordinates``, ``heading_at``, ``position``, ``on_lane``, ``distance_with_heading``)
and ``RoadNetwork.next_lane`` / the connected-lane search table of ``Road.neighbour_vehicles``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import FunctionType

import numpy as np
from highway_env.road.lane import CircularLane, SineLane, StraightLane
from highway_env.road.road import LaneIndex, RoadNetwork
from numba import njit

STRAIGHT, SINE, CIRCULAR = 1, 2, 3
#: Columns of :attr:`LaneTable.params`.
(
    P_X,
    P_Y,
    P_D0,
    P_D1,
    P_L0,
    P_L1,
    P_HEADING,
    P_LENGTH,
    P_WIDTH,
    P_AMP,
    P_PULS,
    P_PHASE,
    P_START_PHASE,
    P_DIRECTION,
    P_RADIUS,
) = range(15)
#: highway-env's ``AbstractLane.VEHICLE_LENGTH``.
LANE_VEHICLE_LENGTH = 5.0
#: Most lanes ``Road.neighbour_vehicles`` searches for one query (the lane, its successors, its predecessors).
MAX_SEARCH = 8
MAX_SUCCESSORS = 4

#: The kernels' decorator: compiled once and cached, and without Numba's reference counting, whose
#: atomic increments on every array taken from a tuple cost more than the kernels' arithmetic. So the
#: kernels allocate nothing: every buffer is preallocated by the Python driver.
kernel = njit(cache=True, _nrt=False)
#: :data:`kernel`, inlined by Numba into every caller (which must be a :data:`kernel` too, or each array its
#: body takes from a tuple is reference-counted): for the per-vehicle functions LLVM leaves as calls, each of
#: which passes its tuples of arrays field by field (a few hundred words for the state's).
inlined_kernel = njit(cache=True, _nrt=False, inline="always")


def kernel_calling(func: Callable, **callees) -> Callable:
    """:data:`kernel` of a pure scalar function of the object model that calls others of its module.

    Numba resolves a called global at compile time and cannot call a plain Python function; so the
    function is compiled as a copy whose globals name the compiled callees (the object model keeps
    calling the Python originals: one source for both).

    :param func: the function to compile
    :param callees: name -> compiled function, for each function ``func`` calls
    :return: the compiled function
    """
    missing = set(callees) - set(func.__code__.co_names)
    if missing:
        raise ValueError(f"{func.__name__} calls none of {sorted(missing)}")
    clone = FunctionType(
        func.__code__, {**func.__globals__, **callees}, func.__name__, func.__defaults__, func.__closure__
    )
    clone.__qualname__, clone.__module__, clone.__doc__ = func.__qualname__, func.__module__, func.__doc__
    return kernel(clone)


@dataclass
class LaneTable:
    """Every lane of a network as arrays (see the module docstring for the lane order).

    :param kind: STRAIGHT, SINE or CIRCULAR, per lane
    :param params: geometry per lane (columns ``P_*``)
    :param segment: segment (from, to) id per lane
    :param lane_id: highway-env lane id within its segment
    :param forbidden: highway-env's ``forbidden`` flag
    :param segment_first: first flat lane of each segment; its lanes are consecutive
    :param segment_count: lanes per segment
    :param successors: segments starting where each segment ends (-1 padded)
    :param search_lane: lanes searched by ``neighbour_vehicles`` on each lane (-1 padded)
    :param search_offset: their longitudinal offsets
    :param indexes: highway-env lane index of each flat lane
    """

    kind: np.ndarray
    params: np.ndarray
    segment: np.ndarray
    lane_id: np.ndarray
    forbidden: np.ndarray
    segment_first: np.ndarray
    segment_count: np.ndarray
    successors: np.ndarray
    search_lane: np.ndarray
    search_offset: np.ndarray
    indexes: list

    def flat(self, index: LaneIndex) -> int:
        """Flat lane number of a highway-env lane index."""
        return self.indexes.index(tuple(index))

    def segment_of(self, _from: str, _to: str) -> int:
        """Segment id of the road (from, to)."""
        for k, index in enumerate(self.indexes):
            if index[:2] == (_from, _to):
                return int(self.segment[k])
        raise KeyError(f"no road {_from!r} -> {_to!r} in the network")


def _lane_params(lane) -> tuple[int, list[float]]:
    p = [0.0] * 15
    t = type(lane)
    if t is StraightLane or t is SineLane:
        p[P_X], p[P_Y] = float(lane.start[0]), float(lane.start[1])
        p[P_D0], p[P_D1] = float(lane.direction[0]), float(lane.direction[1])
        p[P_L0], p[P_L1] = float(lane.direction_lateral[0]), float(lane.direction_lateral[1])
        p[P_HEADING], p[P_LENGTH], p[P_WIDTH] = float(lane.heading), float(lane.length), float(lane.width)
        if t is SineLane:
            p[P_AMP], p[P_PULS], p[P_PHASE] = float(lane.amplitude), float(lane.pulsation), float(lane.phase)
            return SINE, p
        return STRAIGHT, p
    if t is CircularLane:
        p[P_X], p[P_Y] = float(lane.center[0]), float(lane.center[1])
        p[P_START_PHASE], p[P_DIRECTION], p[P_RADIUS] = (
            float(lane.start_phase),
            float(lane.direction),
            float(lane.radius),
        )
        p[P_LENGTH], p[P_WIDTH] = float(lane.length), float(lane.width)
        return CIRCULAR, p
    raise ValueError(f"the batched backend has no kernel for lanes of type {t.__name__}")


def lane_table(network: RoadNetwork) -> LaneTable:
    """Read a road network into a :class:`LaneTable`.

    :param network: a network of straight, sine and circular lanes
    :raises ValueError: a lane of another type
    """
    indexes, kinds, params, forbidden = [], [], [], []
    segments: dict[tuple[str, str], int] = {}
    for _from, to_dict in network.graph.items():
        for _to, lanes in to_dict.items():
            segments[(_from, _to)] = len(segments)
            for _id, lane in enumerate(lanes):
                kind, p = _lane_params(lane)
                indexes.append((_from, _to, _id))
                kinds.append(kind)
                params.append(p)
                forbidden.append(bool(lane.forbidden))
    n, ns = len(indexes), len(segments)
    segment = np.array([segments[i[:2]] for i in indexes], dtype=np.int64)
    first = np.array([min(k for k in range(n) if segment[k] == s) for s in range(ns)], dtype=np.int64)
    count = np.array([int(np.sum(segment == s)) for s in range(ns)], dtype=np.int64)
    successors = -np.ones((ns, MAX_SUCCESSORS), dtype=np.int64)
    for (_from, _to), s in segments.items():
        for j, next_to in enumerate(network.graph.get(_to, {})):
            successors[s, j] = segments[(_to, next_to)]
    # The lanes Road.neighbour_vehicles searches with neighbour_vehicles_connected_lanes (its own code's order).
    search_lane = -np.ones((n, MAX_SEARCH), dtype=np.int64)
    search_offset = np.zeros((n, MAX_SEARCH))
    for k, (_from, _to, _id) in enumerate(indexes):
        lane = network.get_lane((_from, _to, _id))
        entries = [((_from, _to, _id), 0.0)]
        for next_to, next_lanes in network.graph.get(_to, {}).items():
            if next_lanes:
                entries.append(((_to, next_to, _id if _id < len(next_lanes) else 0), float(lane.length)))
        for prev_from, to_dict in network.graph.items():
            if _from in to_dict and to_dict[_from]:
                prev_id = _id if _id < len(to_dict[_from]) else 0
                entries.append(((prev_from, _from, prev_id), -float(to_dict[_from][prev_id].length)))
        for j, (index, offset) in enumerate(entries):
            search_lane[k, j] = indexes.index(index)
            search_offset[k, j] = offset
    return LaneTable(
        kind=np.array(kinds, dtype=np.int64),
        params=np.array(params, dtype=np.float64),
        segment=segment,
        lane_id=np.array([i[2] for i in indexes], dtype=np.int64),
        forbidden=np.array(forbidden, dtype=np.bool_),
        segment_first=first,
        segment_count=count,
        successors=successors,
        search_lane=search_lane,
        search_offset=search_offset,
        indexes=indexes,
    )


@kernel
def wrap_to_pi(x: float) -> float:
    """highway-env's ``utils.wrap_to_pi``."""
    t = x + math.pi
    if 0.0 <= t < 2 * math.pi:
        return t - math.pi  # t % (2 pi) is t itself here, and the modulo is a call to the C library's fmod
    return (t % (2 * math.pi)) - math.pi


@kernel
def local_coordinates(kind, p, k: int, x: float, y: float):
    """``lane.local_coordinates((x, y))`` of flat lane ``k``: (longitudinal, lateral)."""
    if kind[k] == CIRCULAR:
        dx, dy = x - p[k, P_X], y - p[k, P_Y]
        phi = math.atan2(dy, dx)
        start = p[k, P_START_PHASE]
        phi = start + wrap_to_pi(phi - start)
        r = math.sqrt(dx * dx + dy * dy)
        return p[k, P_DIRECTION] * (phi - start) * p[k, P_RADIUS], p[k, P_DIRECTION] * (p[k, P_RADIUS] - r)
    dx, dy = x - p[k, P_X], y - p[k, P_Y]
    s = dx * p[k, P_D0] + dy * p[k, P_D1]
    r = dx * p[k, P_L0] + dy * p[k, P_L1]
    if kind[k] == SINE:
        r = r - p[k, P_AMP] * math.sin(p[k, P_PULS] * s + p[k, P_PHASE])
    return s, r


@kernel
def heading_at(kind, p, k: int, s: float) -> float:
    """``lane.heading_at(s)``."""
    if kind[k] == CIRCULAR:
        phi = p[k, P_DIRECTION] * s / p[k, P_RADIUS] + p[k, P_START_PHASE]
        return phi + math.pi / 2 * p[k, P_DIRECTION]
    if kind[k] == SINE:
        return p[k, P_HEADING] + math.atan(p[k, P_AMP] * p[k, P_PULS] * math.cos(p[k, P_PULS] * s + p[k, P_PHASE]))
    return p[k, P_HEADING]


@kernel
def position(kind, p, k: int, s: float, r: float):
    """``lane.position(s, r)``: world (x, y)."""
    if kind[k] == CIRCULAR:
        phi = p[k, P_DIRECTION] * s / p[k, P_RADIUS] + p[k, P_START_PHASE]
        radius = p[k, P_RADIUS] - r * p[k, P_DIRECTION]
        return p[k, P_X] + radius * math.cos(phi), p[k, P_Y] + radius * math.sin(phi)
    if kind[k] == SINE:
        r = r + p[k, P_AMP] * math.sin(p[k, P_PULS] * s + p[k, P_PHASE])
    return p[k, P_X] + s * p[k, P_D0] + r * p[k, P_L0], p[k, P_Y] + s * p[k, P_D1] + r * p[k, P_L1]


@kernel
def on_lane(p, k: int, s: float, r: float, margin: float) -> bool:
    """``lane.on_lane(position, s, r, margin)``."""
    return abs(r) <= p[k, P_WIDTH] / 2 + margin and -LANE_VEHICLE_LENGTH <= s < p[k, P_LENGTH] + LANE_VEHICLE_LENGTH


@kernel
def lane_distance(kind, p, k: int, x: float, y: float) -> float:
    """``lane.distance(position)``."""
    s, r = local_coordinates(kind, p, k, x, y)
    return abs(r) + max(s - p[k, P_LENGTH], 0.0) + max(0.0 - s, 0.0)


@inlined_kernel  # (called per candidate lane of every closest_lane)
def _lane_distance_with_heading(kind, p, k: int, x: float, y: float, heading: float, best: float) -> float:
    """``lane.distance_with_heading(position, heading)``, or +inf once it cannot be below ``best``."""
    s, r = local_coordinates(kind, p, k, x, y)
    d = abs(r) + max(s - p[k, P_LENGTH], 0.0) + max(0.0 - s, 0.0)
    if not d < best:
        return np.inf  # the heading term is >= 0: this lane cannot be strictly closer
    return d + abs(wrap_to_pi(heading - heading_at(kind, p, k, s)))


@kernel
def closest_lane(kind, p, boxes, x: float, y: float, heading: float) -> int:
    """``network.get_closest_lane_index(position, heading)`` (first minimum), as a flat lane.

    A position outside a lane's box (:func:`lane_boxes`) is more than half a width + 1 m from it
    laterally or 5 m beyond an end, so its distance exceeds :func:`min_half_width_margin`: when a lane whose box
    holds the position is closer than that, the lanes of the other boxes cannot be the first minimum.
    """
    best, best_k = np.inf, -1
    for k in range(kind.shape[0]):
        if boxes[k, 0] <= x <= boxes[k, 1] and boxes[k, 2] <= y <= boxes[k, 3]:
            d = _lane_distance_with_heading(kind, p, k, x, y, heading, best)
            if d < best:
                best, best_k = d, k
    # The margin is > 1 m for any lane width: a distance <= 1 m (almost always) needs no loop over the lanes.
    if best_k >= 0 and (best <= 1.0 or best < min_half_width_margin(p)):
        return best_k  # (almost always)
    best, best_k = np.inf, 0
    for k in range(kind.shape[0]):
        d = _lane_distance_with_heading(kind, p, k, x, y, heading, best)
        if d < best:
            best, best_k = d, k
    return best_k


@kernel
def min_half_width_margin(p) -> float:
    """A lower bound of the distance from any lane to a position outside its box."""
    width = np.inf
    for k in range(p.shape[0]):
        width = min(width, p[k, P_WIDTH])
    return min(width / 2 + 1.0, LANE_VEHICLE_LENGTH)


@kernel
def next_lane(kind, p, segment, lane_id, segment_first, segment_count, successors, k: int, x: float, y: float) -> int:
    """``network.next_lane(lane, route=None, position)``: the lane to follow after lane ``k``."""
    seg = segment[k]
    if successors[seg, 0] < 0:
        return k  # the stock code's KeyError branch: no road leaves the end node
    s, _ = local_coordinates(kind, p, k, x, y)
    px, py = position(kind, p, k, s, 0.0)
    best, best_k = np.inf, k
    for j in range(successors.shape[1]):
        nxt = successors[seg, j]
        if nxt < 0:
            break
        if segment_count[nxt] == segment_count[seg]:
            candidate = segment_first[nxt] + lane_id[k]
        else:
            candidate, closest = -1, np.inf
            for q in range(segment_count[nxt]):
                d = lane_distance(kind, p, segment_first[nxt] + q, px, py)
                if d < closest:
                    candidate, closest = segment_first[nxt] + q, d
        d = lane_distance(kind, p, candidate, px, py)
        if d < best:
            best, best_k = d, candidate
    return best_k


def road_arrays(table: LaneTable, geometry) -> tuple:
    """The lane table and the scenario's segments as the tuple the kernels unpack.

    :param table: the lane table
    :param geometry: the scenario's :class:`~highway_lc.road.geometry.ExitRampGeometry`
    :return: ``(kind, params, segment, lane_id, segment_first, segment_count, successors, search_lane,
        search_offset, exit_segment, main_segment, main_x1, boxes)``: ``exit_segment[s]`` marks the segments
        where exit traffic heads for the target lane; ``main_segment`` / ``main_x1`` are the main road's
        segments along x and their downstream ends (``ExitRampGeometry.segment_at``)
    """
    exit_segment = np.zeros(len(table.segment_first), dtype=np.bool_)
    for _from, _to in (("a", "b1"), ("b1", "b"), ("b", "c"), ("c", "d")):
        exit_segment[table.segment_of(_from, _to)] = True
    main = geometry.segments()
    main_segment = np.array([table.segment_of(_from, _to) for _from, _to, _, _ in main], dtype=np.int64)
    main_x1 = np.array([x1 for _, _, _, x1 in main], dtype=np.float64)
    return (
        table.kind,
        table.params,
        table.segment,
        table.lane_id,
        table.segment_first,
        table.segment_count,
        table.successors,
        table.search_lane,
        table.search_offset,
        exit_segment,
        main_segment,
        main_x1,
        lane_boxes(table),
    )


def lane_boxes(table: LaneTable) -> np.ndarray:
    """Axis-aligned boxes ``(x_min, x_max, y_min, y_max)`` containing every point ``on_lane(margin=1)``
    of each lane: dense samples of the region's edges, padded by more than the sampling's chord error
    (the same bound as ``FastRoad``'s)."""
    boxes = np.zeros((len(table.indexes), 4))
    for k in range(len(table.indexes)):
        length, half = table.params[k, P_LENGTH], table.params[k, P_WIDTH] / 2 + 1.0
        points = [
            position(table.kind, table.params, k, s, r)
            for s in np.linspace(-LANE_VEHICLE_LENGTH - 1.0, length + LANE_VEHICLE_LENGTH + 1.0, 400)
            for r in (-half - 0.5, half + 0.5)
        ]
        xs, ys = np.array(points).T
        pad = 2.0 + (length + 12.0) / 400
        boxes[k] = xs.min() - pad, xs.max() + pad, ys.min() - pad, ys.max() + pad
    return boxes


@kernel
def main_lane(segment_first, main_segment, main_x1, x: float, lane_id: int) -> int:
    """Flat lane of ``geometry.main_lane_index(x, lane_id)``."""
    for j in range(main_segment.shape[0]):
        if x < main_x1[j]:
            return segment_first[main_segment[j]] + lane_id
    return segment_first[main_segment[main_segment.shape[0] - 1]] + lane_id
