""":class:`FastRoad`: highway-env's ``Road`` with a per-step lane index (neighbour queries by bisection),
a sort-and-sweep collision broad phase and vectorised lane localisation."""

from __future__ import annotations

from bisect import bisect_left
from typing import Any

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark

from highway_lc.backends.fast_road.collisions import collision_candidates
from highway_lc.backends.fast_road.geometry_cache import GeometryCacheRoad
from highway_lc.backends.fast_road.lanes import (
    _PI,
    _STRAIGHT,
    _TWO_PI,
    _lane_distance_with_heading,
    _nearest_on_lane,
)
from highway_lc.backends.fast_road.vehicles import _DEFERRING_STEPS, _FastVehicleMixin, fast_vehicle_class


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


class FastRoad(GeometryCacheRoad):
    """``Road`` with the same results, many times faster in dense traffic (see the module docstring).

    Constructor arguments are the stock ``Road``'s.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._init_fast()

    def _init_fast(self) -> None:
        """Set up the caches (also used when an existing ``Road`` is converted in place)."""
        self._init_geometry()
        self._snapshot: dict | None = None
        self._in_act = False
        #: Vehicles whose lane localisation is deferred to one batch (see :meth:`step`), or None.
        self._deferred: list | None = None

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
        for v, k in zip(vehicles, best, strict=True):
            v.lane_index = indexes[k]
            v.lane = get_lane(v.lane_index)
            if record:
                v.history.appendleft(v.create_from(v))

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
            pairs = sorted(zip(s[idx].tolist(), idx.tolist(), strict=True))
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

    def neighbour_vehicles(
        self, vehicle: Vehicle, lane_index: LaneIndex = None
    ) -> tuple[Vehicle | None, Vehicle | None]:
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
        the stock loop (see :func:`~highway_lc.backends.fast_road.collisions.collision_candidates`)."""
        return collision_candidates(self.vehicles, self.objects, dt)
