""":class:`GeometryCacheRoad`: the lane geometry part of the fast road: each lane's scalars cached once
(``lane.local_coordinates``, the closest lane, the network's lanes as arrays, curved lanes' bounding boxes).

It is the base of :class:`~highway_lc.backends.fast_road.road.FastRoad` and what the fast vehicles test for
(``isinstance``): they need only these methods, so they do not import the road that steps them.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, SineLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork

from highway_lc.backends.fast_road.lanes import _STRAIGHT, _lane_distance_with_heading, _lane_geometry, _local


class GeometryCacheRoad(Road):
    """``Road`` with each lane's geometry cached by the lane's identity (lanes are not mutated after they
    are added to the network). Not used alone: :class:`~highway_lc.backends.fast_road.road.FastRoad` is."""

    def _init_geometry(self) -> None:
        """Set up the caches (also used when an existing ``Road`` is converted in place)."""
        self._geometries: dict[int, tuple[AbstractLane, tuple]] = {}
        self._aabbs: dict[int, tuple[AbstractLane, tuple[float, float, float, float] | None]] = {}
        self._flat_lanes: tuple | None = None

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
            box = (
                points[:, 0].min() - pad,
                points[:, 0].max() + pad,
                points[:, 1].min() - pad,
                points[:, 1].max() + pad,
            )
        self._aabbs[id(lane)] = (lane, box)
        return box
