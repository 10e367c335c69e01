"""A fast drop-in replacement of highway-env's ``Road``, with the same results up to rounding.

highway-env's stock :class:`~highway_env.road.road.Road` spends nearly all of a dense simulation in
O(N^2) Python: ``neighbour_vehicles`` projects every vehicle on every searched lane for every query,
``Road.step`` tests every pair of vehicles for a collision, and every vehicle relocates itself on every
lane of the network after each step, all with NumPy calls on 2-vectors and scalars.

:class:`FastRoad` answers the same questions with the same floating-point operations, in the same
order, but

- keeps a *snapshot* of the scene per simulation step: for each searched lane, the objects on it
  (same ``on_lane(margin=1)`` test) sorted by their longitudinal coordinate, so that a neighbour query
  is a bisection plus a short scan (ties and the stock loop's first-match-over-connected-lanes rule
  are reproduced exactly);
- runs a sort-and-sweep broad phase on x before the stock collision test, and calls
  ``handle_collisions`` for the surviving pairs in the stock (i, j) order; a pair it drops is one whose
  stock spherical pre-check (``distance > (d1 + d2) / 2 + speed * dt``) would have failed, which makes
  ``handle_collisions`` a no-op;
- gives the vehicles on it a fast subclass (see :func:`fast_vehicle_class`) whose IDM / MOBIL,
  steering, kinematics and lane-localisation code does scalar ``math`` instead of NumPy. Only methods
  the vehicle's class inherits unchanged from highway-env are replaced, so subclass overrides (such as
  ``TrafficVehicle.change_lane_policy``) still run.

Every replaced formula performs the same IEEE-754 operations in the same order as the stock one
when NumPy evaluates ``np.dot(a, b)`` of 2-vectors as ``a[0] * b[0] + a[1] * b[1]`` and its scalar
``sin``, ``tan``, ``arctan``, ``arctan2``, ``power`` ... as the C library does. What that buys, on
every CPU NumPy supports:

- FastRoad's own arithmetic is the same everywhere (Python floats and ``math``: one rounding per
  operation, never a fused multiply-add);
- against a stock road whose NumPy computes that way (no FMA, no SIMD maths), trajectories are
  bit-identical;
- where NumPy rounds differently (BLAS dot products with fused multiply-add on x86-64 with FMA3 and
  ARM64, NumPy's SIMD ``tan`` / ``arctan`` / ``power`` on AVX-512), states differ in the last bits
  (the tests bound them by 1e-9 over 300 steps) and all discrete events (vehicles, lanes, lane changes, crashes,
  episode ends) are the same on the tested seeds. A decision exactly at a threshold could in principle
  go the other way; none has been observed.

``tests/test_fast_road.py`` checks exactly that, with stock references computing in both float
behaviours (``tests/float_reference.py``), and mutation tests show the checks catch a wrong fast road.

Assumptions (the stock simulation loop satisfies them): positions do not change while
:meth:`FastRoad.act` runs; lanes are not mutated after they are added to the network.

:func:`accelerate` puts a FastRoad into highway-env's own environments.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from typing import Any, Callable

import numpy as np
from highway_env import utils
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, RoadObject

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


# --------------------------------------------------------------------------- road


class _LaneIndexData:
    """Objects of the snapshot on one lane, sorted by longitudinal coordinate.

    :param order: snapshot indices, by increasing s (ties: increasing index)
    :param s_values: their s, same order
    :param members: the same indices, as a set
    """

    __slots__ = ("order", "s_values", "members")

    def __init__(self, order: list[int], s_values: list[float]) -> None:
        self.order = order
        self.s_values = s_values
        self.members = set(order)


class FastRoad(Road):
    """``Road`` with the same results, many times faster in dense traffic (see the module docstring).

    Constructor arguments are the stock ``Road``'s.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._init_fast()

    def _init_fast(self) -> None:
        """Set up the caches (also used when an existing ``Road`` is converted in place)."""
        self._geometries: dict[int, tuple[AbstractLane, tuple]] = {}
        self._aabbs: dict[int, tuple[AbstractLane, tuple[float, float, float, float] | None]] = {}
        self._snapshot: dict | None = None
        self._in_act = False
        #: Vehicles whose lane localisation is deferred to one batch (see :meth:`step`), or None.
        self._deferred: list | None = None
        self._flat_lanes: tuple | None = None

    @classmethod
    def convert(cls, road: Road) -> FastRoad:
        """Turn a stock ``Road`` into a FastRoad in place (same object: vehicles keep their reference).

        :param road: a road of exact type ``Road`` (or already a FastRoad)
        :return: the same object
        """
        if isinstance(road, FastRoad):
            return road
        if type(road) is not Road:
            raise TypeError(f"only highway-env's Road can be converted, not {type(road).__name__}")
        road.__class__ = cls
        road._init_fast()
        return road

    # --- lane geometry
    def _geometry(self, lane: AbstractLane) -> tuple:
        entry = self._geometries.get(id(lane))
        if entry is None or entry[0] is not lane:  # the entry holds the lane: its id cannot be reused
            entry = (lane, _lane_geometry(lane))
            self._geometries[id(lane)] = entry
        return entry[1]

    def local_coordinates(self, lane: AbstractLane, position: np.ndarray) -> tuple[float, float]:
        """``lane.local_coordinates(position)`` (same operations), faster for straight, sine and circular lanes.

        :param lane: a lane of this road's network
        :param position: a world position
        """
        return _local(self._geometry(lane), lane, position)

    def closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        """``network.get_closest_lane_index(position, heading)`` (same operations, first minimum).

        :param position: a world position [m]
        :param heading: a heading [rad], or None
        """
        network = self.network
        if type(network).get_closest_lane_index is not RoadNetwork.get_closest_lane_index:
            return network.get_closest_lane_index(position, heading)
        best, best_index = None, None
        geometries = self._geometries
        for _from, to_dict in network.graph.items():
            for _to, lanes in to_dict.items():
                for _id, lane in enumerate(lanes):
                    entry = geometries.get(id(lane))
                    geom = entry[1] if entry is not None and entry[0] is lane else self._geometry(lane)
                    d = _lane_distance_with_heading(geom, lane, position, heading)
                    if d != d:  # NaN: let NumPy's argmin decide, as the stock code does
                        return network.get_closest_lane_index(position, heading)
                    if best is None or d < best:
                        best, best_index = d, (_from, _to, _id)
        if best_index is None:
            return network.get_closest_lane_index(position, heading)  # empty network: stock error
        return best_index

    def _flat_network(self) -> tuple:
        """Lanes of the network in the stock search order, with arrays of the straight ones' scalars."""
        indexes, lanes = [], []
        for _from, to_dict in self.network.graph.items():
            for _to, lanes_ in to_dict.items():
                for _id, lane in enumerate(lanes_):
                    indexes.append((_from, _to, _id))
                    lanes.append(lane)
        cached = self._flat_lanes
        if cached is not None and cached[1] == lanes and cached[0] == indexes:
            return cached
        geoms = [self._geometry(lane) for lane in lanes]
        straight = [k for k, g in enumerate(geoms) if g[0] == _STRAIGHT]
        other = [k for k, g in enumerate(geoms) if g[0] != _STRAIGHT]
        columns = np.array([[geoms[k][c] for c in range(1, 9)] for k in straight], dtype=float).reshape(-1, 8).T
        cached = (indexes, lanes, geoms, np.array(straight, dtype=int), other, columns)
        self._flat_lanes = cached
        return cached

    def localise(self, vehicles: list) -> None:
        """Set ``lane_index`` and ``lane`` of several vehicles at once, as ``Vehicle.on_state_update``.

        Straight lanes are handled as (vehicles x lanes) arrays: the elementwise operations are the
        same IEEE operations as the stock scalar code, and ``np.argmin`` picks the first minimum as
        the stock ``get_closest_lane_index`` does (NaN included).

        :param vehicles: vehicles of this road
        """
        if not vehicles:
            return
        network = self.network
        if type(network).get_closest_lane_index is not RoadNetwork.get_closest_lane_index:
            for v in vehicles:
                _FastVehicleMixin.on_state_update(v)
            return
        indexes, lanes, geoms, straight, other, cols = self._flat_network()
        if not lanes:
            for v in vehicles:
                _FastVehicleMixin.on_state_update(v)
            return
        n = len(vehicles)
        distances = np.empty((n, len(lanes)))
        if len(straight):
            positions = np.array([v.position for v in vehicles], dtype=float).reshape(n, 2)
            headings = np.array([v.heading for v in vehicles], dtype=float)[:, None]
            sx, sy, d0, d1, l0, l1, lane_heading, length = cols
            dx = positions[:, 0:1] - sx
            dy = positions[:, 1:2] - sy
            s = dx * d0 + dy * d1
            r = dx * l0 + dy * l1
            angle = np.abs(((headings - lane_heading + _PI) % _TWO_PI) - _PI)
            distances[:, straight] = np.abs(r) + np.maximum(s - length, 0) + np.maximum(0 - s, 0) + 1.0 * angle
        for k in other:
            lane, geom = lanes[k], geoms[k]
            for row, v in enumerate(vehicles):
                distances[row, k] = _lane_distance_with_heading(geom, lane, v.position, v.heading)
        best = np.argmin(distances, axis=1).tolist()
        get_lane = network.get_lane
        record = self.record_history
        for v, k in zip(vehicles, best):
            v.lane_index = indexes[k]
            v.lane = get_lane(v.lane_index)
            if record:
                v.history.appendleft(v.create_from(v))

    def _aabb(self, lane: AbstractLane) -> tuple[float, float, float, float] | None:
        """Axis-aligned box containing every point ``on_lane(margin=1)`` of a curved lane, or None.

        Both sine and circular lanes are straight in the lateral coordinate at fixed s, so the region
        ``-5 <= s < length + 5, |r| <= width / 2 + 1`` is covered by the box of densely sampled edge
        points, padded by more than the sampling's chord error.
        """
        entry = self._aabbs.get(id(lane))
        if entry is not None and entry[0] is lane:
            return entry[1]
        box = None
        t = type(lane)
        if t is SineLane or t is CircularLane:
            half = lane.width / 2 + 1.0
            s_values = np.linspace(-lane.VEHICLE_LENGTH - 1.0, lane.length + lane.VEHICLE_LENGTH + 1.0, 400)
            points = np.array([lane.position(s, r) for s in s_values for r in (-half - 0.5, half + 0.5)])
            pad = 2.0 + (lane.length + 12.0) / 400
            box = (points[:, 0].min() - pad, points[:, 0].max() + pad, points[:, 1].min() - pad, points[:, 1].max() + pad)
        self._aabbs[id(lane)] = (lane, box)
        return box

    # --- snapshot of the scene
    def _current_snapshot(self) -> dict:
        """The snapshot of ``vehicles + objects``, rebuilt when it may be stale.

        During :meth:`act` positions cannot change, so the snapshot built at its first query is reused
        as long as the lists hold the same objects. Outside ``act`` (observations, user code) the
        positions are compared as well.
        """
        snap = self._snapshot
        if snap is not None and snap["vehicles"] == self.vehicles and snap["objects"] == self.objects:
            if self._in_act:
                return snap
            positions = np.array([o.position for o in snap["items"]], dtype=float).reshape(-1, 2)
            if np.array_equal(positions, snap["positions"]):
                return snap
        return self._build_snapshot()

    def _build_snapshot(self) -> dict:
        items = self.vehicles + self.objects
        positions = np.array([o.position for o in items], dtype=float).reshape(-1, 2)
        snap = {
            "vehicles": list(self.vehicles),
            "objects": list(self.objects),
            "items": items,
            "positions": positions,
            "xs": positions[:, 0].copy(),
            "ys": positions[:, 1].copy(),
            "landmark": np.array([isinstance(o, Landmark) for o in items], dtype=bool),
            "lanes": {},
            "offsets": {},
        }
        self._snapshot = snap
        return snap

    def _lane_data(self, snap: dict, lane: AbstractLane) -> _LaneIndexData:
        """Objects of the snapshot that the stock loop finds ``on_lane(margin=1)`` of ``lane``."""
        entry = snap["lanes"].get(id(lane))
        if entry is not None and entry[0] is lane:
            return entry[1]
        items, xs, ys, landmark = snap["items"], snap["xs"], snap["ys"], snap["landmark"]
        geom = self._geometry(lane)
        if geom[0] == _STRAIGHT and len(items):
            # Vectorised: elementwise products and sums, as np.dot computes without fused multiply-add.
            dx = xs - geom[1]
            dy = ys - geom[2]
            s = dx * geom[3] + dy * geom[4]
            r = dx * geom[5] + dy * geom[6]
            vl = lane.VEHICLE_LENGTH
            on = (np.abs(r) <= geom[9] / 2 + 1) & (-vl <= s) & (s < geom[8] + vl) & ~landmark
            idx = np.flatnonzero(on)
            pairs = sorted(zip(s[idx].tolist(), idx.tolist()))
        else:
            box = self._aabb(lane)
            pairs = []
            for k, o in enumerate(items):
                if landmark[k]:
                    continue
                if box is not None and not (box[0] <= xs[k] <= box[1] and box[2] <= ys[k] <= box[3]):
                    continue
                s_k, r_k = lane.local_coordinates(o.position)
                if lane.on_lane(o.position, s_k, r_k, margin=1):
                    pairs.append((s_k, k))
            pairs.sort()
        data = _LaneIndexData([k for _, k in pairs], [sv for sv, _ in pairs])
        snap["lanes"][id(lane)] = (lane, data)
        return data

    def _lanes_offsets(self, lane_index: LaneIndex, lane: AbstractLane) -> list[tuple[AbstractLane, float]]:
        """The searched lanes and their offsets, exactly as the stock ``neighbour_vehicles`` builds them."""
        lanes_offsets: list[tuple[AbstractLane, float]] = [(lane, 0)]
        if self.neighbour_vehicles_connected_lanes:
            _from, _to, _id = lane_index
            for next_lanes in self.network.graph.get(_to, {}).values():
                if _id < len(next_lanes):
                    lanes_offsets.append((next_lanes[_id], lane.length))
                elif next_lanes:
                    lanes_offsets.append((next_lanes[0], lane.length))
            for to_dict in self.network.graph.values():
                if _from in to_dict:
                    prev_lanes = to_dict[_from]
                    if _id < len(prev_lanes):
                        prev_lane = prev_lanes[_id]
                    elif prev_lanes:
                        prev_lane = prev_lanes[0]
                    else:
                        continue
                    lanes_offsets.append((prev_lane, -prev_lane.length))
        return lanes_offsets

    def neighbour_vehicles(self, vehicle: Vehicle, lane_index: LaneIndex = None) -> tuple[Vehicle | None, Vehicle | None]:
        """Preceding and following vehicles, identical to the stock method (including ties).

        Stock semantics reproduced: each object counts on the *first* searched lane it is on; the front
        is the last object in ``vehicles + objects`` order among those with the smallest ``s_v >= s``;
        the rear is the first among those with the largest ``s_v < s``.

        :param vehicle: the vehicle whose neighbours must be found
        :param lane_index: the lane to search (default: the vehicle's)
        """
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = self.local_coordinates(lane, vehicle.position)[0]
        if s != s:
            return None, None
        snap = self._current_snapshot()
        key = (lane_index, self.neighbour_vehicles_connected_lanes)
        lanes_offsets = snap["offsets"].get(key)
        if lanes_offsets is None or lanes_offsets[0][0] is not lane:
            lanes_offsets = self._lanes_offsets(lane_index, lane)
            snap["offsets"][key] = lanes_offsets
        items = snap["items"]
        front_s = rear_s = None
        front_k = rear_k = -1
        earlier: list[set[int]] = []
        for search_lane, offset in lanes_offsets:
            data = self._lane_data(snap, search_lane)
            order, s_values = data.order, data.s_values
            n = len(order)
            if n:
                # First position whose s_v = s_L + offset >= s (s_L + offset is monotone in s_L).
                p = bisect_left(s_values, s - offset)
                while p > 0 and s_values[p - 1] + offset >= s:
                    p -= 1
                while p < n and s_values[p] + offset < s:
                    p += 1
                # Front: smallest s_v >= s; among equal s_v, the largest snapshot index.
                best, bk = _nearest_on_lane(order, s_values, offset, p, 1, items, vehicle, earlier)
                if best is not None and (front_s is None or best < front_s or (best == front_s and bk > front_k)):
                    front_s, front_k = best, bk
                # Rear: largest s_v < s; among equal s_v, the smallest snapshot index.
                best, bk = _nearest_on_lane(order, s_values, offset, p - 1, -1, items, vehicle, earlier)
                if best is not None and (rear_s is None or best > rear_s or (best == rear_s and bk < rear_k)):
                    rear_s, rear_k = best, bk
            earlier.append(data.members)
        return (items[front_k] if front_s is not None else None), (items[rear_k] if rear_s is not None else None)

    def close_objects_to(
        self,
        vehicle: Vehicle,
        distance: float,
        count: int | None = None,
        see_behind: bool = True,
        sort: bool = True,
        vehicles_only: bool = False,
    ) -> object:
        """The stock method, with candidates pre-selected by ``|dx| < distance`` (vectorised)."""
        px = float(vehicle.position[0])
        limit = distance + 1e-6 * (1.0 + abs(distance))  # norm >= |dx| up to rounding

        def window(objects: list) -> list:
            if len(objects) < 16:
                return objects
            xs = np.array([o.position[0] for o in objects], dtype=float)
            return [objects[k] for k in np.flatnonzero(np.abs(xs - px) <= limit)]

        vehicles = [
            v
            for v in window(self.vehicles)
            if np.linalg.norm(v.position - vehicle.position) < distance
            and v is not vehicle
            and (see_behind or -2 * vehicle.LENGTH < vehicle.lane_distance_to(v))
        ]
        obstacles = [
            o
            for o in window(self.objects)
            if np.linalg.norm(o.position - vehicle.position) < distance
            and -2 * vehicle.LENGTH < vehicle.lane_distance_to(o)
        ]
        objects_ = vehicles if vehicles_only else vehicles + obstacles
        if sort:
            objects_ = sorted(objects_, key=lambda o: abs(vehicle.lane_distance_to(o)))
        if count:
            objects_ = objects_[:count]
        return objects_

    # --- simulation
    def act(self) -> None:
        """Decide the actions of each entity on the road (one snapshot serves all their queries)."""
        for vehicle in self.vehicles:
            if isinstance(vehicle, Vehicle) and not getattr(type(vehicle), "_is_fast_vehicle", False):
                vehicle.__class__ = fast_vehicle_class(type(vehicle))
        self._snapshot = None  # positions may have been changed since the last query
        self._in_act = True
        try:
            for vehicle in self.vehicles:
                vehicle.act()
        finally:
            self._in_act = False

    def step(self, dt: float) -> None:
        """Step the dynamics, then handle collisions as the stock loop does.

        :param dt: timestep [s]
        """
        self._snapshot = None
        # Vehicles with the stock kinematics defer their lane localisation to a batch. That step code
        # reads no other vehicle, so only a vehicle with other step code could see the difference:
        # the batch is flushed before it runs.
        deferred: list = []
        self._deferred = deferred
        try:
            for vehicle in self.vehicles:
                if getattr(type(vehicle), "step", None) not in _DEFERRING_STEPS or vehicle.road is not self:
                    self.localise(deferred)
                    deferred.clear()
                vehicle.step(dt)
            self.localise(deferred)
        finally:
            self._deferred = None
        self._snapshot = None
        pairs = self._collision_candidates(dt)
        if pairs is None:
            self._stock_collisions(dt)
            return
        vehicles, objects, n = self.vehicles, self.objects, len(self.vehicles)
        for i, j in pairs:
            vehicles[i].handle_collisions(vehicles[j] if j < n else objects[j - n], dt)

    def _stock_collisions(self, dt: float) -> None:
        for i, vehicle in enumerate(self.vehicles):
            for other in self.vehicles[i + 1 :]:
                vehicle.handle_collisions(other, dt)
            for other in self.objects:
                vehicle.handle_collisions(other, dt)

    def _collision_candidates(self, dt: float) -> list[tuple[int, int]] | None:
        """Pairs (i, j) in stock order that can pass the stock spherical pre-check, or None to run
        the stock loop (unknown collision code, non-finite state)."""
        vehicles, objects = self.vehicles, self.objects
        items = vehicles + objects
        n = len(vehicles)
        if n == 0:
            return []
        for o in items:
            t = type(o)
            if t.handle_collisions is not RoadObject.handle_collisions or t._is_colliding is not RoadObject._is_colliding:
                return None
        xs = [float(o.position[0]) for o in items]
        diag = max(float(o.diagonal) for o in items)
        reach = max(float(v.speed) * dt for v in vehicles)
        if not all(map(math.isfinite, xs)) or not math.isfinite(diag) or not math.isfinite(reach):
            return None
        # distance > (d_i + d_j) / 2 + speed_i * dt is implied by |dx| > max_diag + max(speed * dt, 0).
        radius = diag + max(reach, 0.0) + 1e-6 * (1.0 + max(abs(x) for x in xs))
        order = sorted(range(len(items)), key=xs.__getitem__)
        pairs = []
        m = len(order)
        for a in range(m):
            ia = order[a]
            xa = xs[ia]
            b = a + 1
            while b < m and xs[order[b]] - xa <= radius:
                ib = order[b]
                i, j = (ia, ib) if ia < ib else (ib, ia)
                if i < n:  # object-object pairs are never tested by the stock loop
                    pairs.append((i, j))
                b += 1
        pairs.sort()
        return pairs


# --------------------------------------------------------------------------- vehicles


def _velocity(obj: RoadObject) -> tuple[float, float]:
    """``obj.velocity`` as two floats (scalar math for the stock ``speed * direction``)."""
    t = type(obj)
    if (t.velocity is Vehicle.velocity or t.velocity is RoadObject.velocity) and t.direction is RoadObject.direction:
        h, sp = obj.heading, obj.speed
        return sp * math.cos(h), sp * math.sin(h)
    v = obj.velocity
    return v[0], v[1]


def _direction(obj: RoadObject) -> tuple[float, float]:
    if type(obj).direction is RoadObject.direction:
        h = obj.heading
        return math.cos(h), math.sin(h)
    d = obj.direction
    return d[0], d[1]


def _road_local(road: Road, lane: AbstractLane, position: np.ndarray) -> tuple[float, float]:
    if isinstance(road, FastRoad):
        return road.local_coordinates(lane, position)
    return lane.local_coordinates(position)


def steering_angle(vehicle: ControlledVehicle, target_lane_index: LaneIndex, max_heading_command: float) -> float:
    """``ControlledVehicle.steering_control`` with scalar math, its heading command clipped to
    ``+-max_heading_command`` (stock: pi / 4; :class:`~highway_lc.road.traffic.TrafficVehicle` bounds it lower).

    :param vehicle: the vehicle that steers
    :param target_lane_index: index of the lane to follow
    :param max_heading_command: bound on the heading command relative to the lane [rad]
    :return: a steering wheel angle command [rad]
    """
    road = vehicle.road
    target_lane = road.network.get_lane(target_lane_index)
    if isinstance(road, FastRoad):
        geom = road._geometry(target_lane)
    else:
        geom = _lane_geometry(target_lane)
    lane_coords = _local(geom, target_lane, vehicle.position)
    lane_next_coords = lane_coords[0] + vehicle.speed * vehicle.TAU_PURSUIT
    lane_future_heading = _heading_at(geom, target_lane, lane_next_coords)
    lateral_speed_command = -vehicle.KP_LATERAL * lane_coords[1]
    heading_command = math.asin(_clip(lateral_speed_command / _not_zero(vehicle.speed), -1, 1))
    heading_ref = lane_future_heading + _clip(heading_command, -max_heading_command, max_heading_command)
    heading_rate_command = vehicle.KP_HEADING * _wrap_to_pi(heading_ref - vehicle.heading)
    slip_angle = math.asin(_clip(vehicle.LENGTH / 2 / _not_zero(vehicle.speed) * heading_rate_command, -1, 1))
    steering = math.atan(2 * math.tan(slip_angle))
    steering = _clip(steering, -vehicle.MAX_STEERING_ANGLE, vehicle.MAX_STEERING_ANGLE)
    return float(steering)


class _FastVehicleMixin:
    """Scalar versions of highway-env's vehicle methods (each the stock one's operations, in order)."""

    _is_fast_vehicle = True

    # Vehicle
    def on_state_update(self) -> None:
        road = self.road
        if road:
            if isinstance(road, FastRoad):
                self.lane_index = road.closest_lane_index(self.position, self.heading)
            else:
                self.lane_index = road.network.get_closest_lane_index(self.position, self.heading)
            self.lane = road.network.get_lane(self.lane_index)
            if road.record_history:
                self.history.appendleft(self.create_from(self))

    def _fast_kinematics_step(self, dt: float) -> None:
        """``Vehicle.step`` with scalar math."""
        self.clip_actions()
        delta_f = self.action["steering"]
        beta = math.atan(1 / 2 * math.tan(delta_f))
        heading, speed = self.heading, self.speed
        vx = speed * math.cos(heading + beta)
        vy = speed * math.sin(heading + beta)
        position = self.position  # updated in place, as the stock ``+=``
        position[0] += vx * dt
        position[1] += vy * dt
        if self.impact is not None:
            self.position += self.impact
            self.crashed = True
            self.impact = None
        self.heading = heading + speed * math.sin(beta) / (self.LENGTH / 2) * dt
        self.speed = speed + self.action["acceleration"] * dt
        deferred = getattr(self.road, "_deferred", None)
        if deferred is not None and type(self).on_state_update is _FastVehicleMixin.on_state_update:
            deferred.append(self)
        else:
            self.on_state_update()

    def _fast_vehicle_step(self, dt: float) -> None:
        _FastVehicleMixin._fast_kinematics_step(self, dt)

    def _fast_idm_step(self, dt: float) -> None:
        self.timer += dt
        _FastVehicleMixin._fast_kinematics_step(self, dt)

    # RoadObject
    def lane_distance_to(self, other: RoadObject, lane: AbstractLane = None) -> float:
        if not other:
            return np.nan
        if not lane:
            lane = self.lane
        road = self.road
        return _road_local(road, lane, other.position)[0] - _road_local(road, lane, self.position)[0]

    # ControlledVehicle
    def follow_road(self) -> None:
        network = self.road.network
        lane = network.get_lane(self.target_lane_index)
        if type(lane).after_end is AbstractLane.after_end:
            longitudinal = _road_local(self.road, lane, self.position)[0]
            after = longitudinal > lane.length - lane.VEHICLE_LENGTH / 2
        else:
            after = lane.after_end(self.position)
        if after:
            self.target_lane_index = network.next_lane(
                self.target_lane_index, route=self.route, position=self.position, np_random=self.road.np_random
            )

    def steering_control(self, target_lane_index: LaneIndex) -> float:
        return steering_angle(self, target_lane_index, _PI / 4)

    # IDMVehicle
    def _fast_idm_act(self, action: dict | str = None) -> None:
        if self.crashed:
            return
        action = {}
        self.follow_road()
        if self.enable_lane_change:
            self.change_lane_policy()
        steering = self.steering_control(self.target_lane_index)
        action["steering"] = _clip(steering, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.lane_index)
        acceleration = self.acceleration(ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle)
        if self.lane_index != self.target_lane_index:
            front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.target_lane_index)
            target_idm_acceleration = self.acceleration(
                ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle
            )
            acceleration = min(acceleration, target_idm_acceleration)
        action["acceleration"] = _clip(acceleration, -self.ACC_MAX, self.ACC_MAX)
        Vehicle.act(self, action)

    def acceleration(self, ego_vehicle: ControlledVehicle, front_vehicle: Vehicle = None, rear_vehicle: Vehicle = None) -> float:
        if not ego_vehicle or not isinstance(ego_vehicle, Vehicle):
            return 0
        ego_target_speed = getattr(ego_vehicle, "target_speed", 0)
        if ego_vehicle.lane and ego_vehicle.lane.speed_limit is not None:
            ego_target_speed = _clip(ego_target_speed, 0, ego_vehicle.lane.speed_limit)
        acceleration = self.COMFORT_ACC_MAX * (
            1 - _power(max(ego_vehicle.speed, 0) / abs(_not_zero(ego_target_speed)), self.DELTA)
        )
        if front_vehicle:
            d = ego_vehicle.lane_distance_to(front_vehicle)
            acceleration -= self.COMFORT_ACC_MAX * _power(self.desired_gap(ego_vehicle, front_vehicle) / _not_zero(d), 2)
        return acceleration

    def desired_gap(self, ego_vehicle: Vehicle, front_vehicle: Vehicle = None, projected: bool = True) -> float:
        d0 = self.DISTANCE_WANTED
        tau = self.TIME_WANTED
        ab = -self.COMFORT_ACC_MAX * self.COMFORT_ACC_MIN
        if projected:
            ex, ey = _velocity(ego_vehicle)
            fx, fy = _velocity(front_vehicle)
            cx, cy = _direction(ego_vehicle)
            dv = (ex - fx) * cx + (ey - fy) * cy  # np.dot of the 2-vectors, without fused multiply-add
        else:
            dv = ego_vehicle.speed - front_vehicle.speed
        return d0 + ego_vehicle.speed * tau + ego_vehicle.speed * dv / (2 * math.sqrt(ab))


#: (name in the class namespace, stock function it replaces, fast function).
_REPLACEMENTS: list[tuple[str, Callable, Callable]] = [
    ("on_state_update", Vehicle.on_state_update, _FastVehicleMixin.on_state_update),
    ("step", Vehicle.step, _FastVehicleMixin._fast_vehicle_step),
    ("step", IDMVehicle.step, _FastVehicleMixin._fast_idm_step),
    ("lane_distance_to", RoadObject.lane_distance_to, _FastVehicleMixin.lane_distance_to),
    ("follow_road", ControlledVehicle.follow_road, _FastVehicleMixin.follow_road),
    ("steering_control", ControlledVehicle.steering_control, _FastVehicleMixin.steering_control),
    ("act", IDMVehicle.act, _FastVehicleMixin._fast_idm_act),
    ("acceleration", IDMVehicle.acceleration, _FastVehicleMixin.acceleration),
    ("desired_gap", IDMVehicle.desired_gap, _FastVehicleMixin.desired_gap),
]

_FAST_CLASSES: dict[type, type] = {}
#: Step functions that may defer their lane localisation to :meth:`FastRoad.localise`.
_DEFERRING_STEPS = (_FastVehicleMixin._fast_vehicle_step, _FastVehicleMixin._fast_idm_step)


def fast_vehicle_class(cls: type) -> type:
    """The fast subclass of a vehicle class: stock methods it inherits unchanged get scalar versions.

    A method the class (or a parent between it and highway-env) overrides is kept, so behaviour
    changes of subclasses are respected; only the stock code paths are replaced.

    :param cls: a subclass of highway-env's ``Vehicle``
    :return: the fast subclass (cached)
    """
    fast = _FAST_CLASSES.get(cls)
    if fast is not None:
        return fast
    if getattr(cls, "_is_fast_vehicle", False):
        return cls
    namespace: dict[str, Any] = {"_is_fast_vehicle": True, "__module__": cls.__module__, "__doc__": cls.__doc__}
    for name, stock, replacement in _REPLACEMENTS:
        if getattr(cls, name, None) is stock:
            namespace[name] = replacement
    fast = type(cls.__name__, (cls,), namespace)
    fast.__qualname__ = cls.__qualname__
    # Pickle / deepcopy by the original class: the fast class is re-applied by the next FastRoad.act.
    fast.__reduce_ex__ = lambda self, protocol, _cls=cls: _reduce_as(self, protocol, _cls)
    _FAST_CLASSES[cls] = fast
    return fast


def _reduce_as(obj: Any, protocol: int, cls: type) -> Any:
    """Reduce a fast vehicle to an instance of its original class, with the same state."""
    return _new_instance, (cls,), obj.__dict__


def _new_instance(cls: type) -> Any:
    return cls.__new__(cls)


# --------------------------------------------------------------------------- highway-env envs


def accelerate(env: Any) -> Any:
    """Make a highway-env environment simulate on a :class:`FastRoad` (same results up to rounding, faster).

    Only this environment instance is changed: its ``_reset`` is wrapped so that after every reset
    ``env.unwrapped.road`` is converted in place to a FastRoad (same network, vehicles, objects,
    ``np_random``, ``record_history`` and ``neighbour_vehicles_connected_lanes``). No highway-env class
    is patched.

    :param env: a highway-env environment (wrapped or not) whose road is a stock ``Road``
    :return: ``env`` itself
    """
    base = env.unwrapped
    if getattr(base, "_fast_road_accelerated", False):
        return env
    original_reset = base._reset

    def _reset(*args: Any, **kwargs: Any) -> Any:
        result = original_reset(*args, **kwargs)
        if base.road is not None and type(base.road) is Road:
            FastRoad.convert(base.road)
        return result

    base._reset = _reset
    base._fast_road_accelerated = True
    if getattr(base, "road", None) is not None and type(base.road) is Road:
        FastRoad.convert(base.road)
    return env
