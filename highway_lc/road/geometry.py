"""Road network of the scenario: a straight multi-lane highway with an on-ramp and an off-ramp.

Coordinates: x along the highway, the ego starts at x = 0 and the exit point is at x = distance_to_exit;
y grows to the right (highway-env's screen convention), lane ``i`` is centred at ``y = i * lane_width``,
so lane 0 is the leftmost and lane ``lanes_count - 1`` the rightmost, which is the **target lane**.

Nodes along the main road::

    a --(ramp approach)-- b1 --(ramp converges)-- b --(acceleration lane)-- c ----- d --(deceleration lane)-- e ----- f
    x=-upstream                                 x=onramp_position        ramp end   exit point            ramp curve  road end

Each road segment that carries a ramp holds the ramp as one extra lane with id ``lanes_count`` (as
highway-env's ``merge-v0`` does for its acceleration lane). Keeping the ramp's lane id the same on every
segment matters: highway-env's connected-lane neighbour search (``neighbour_vehicles_connected_lanes``)
continues a lane into the next segment *by id*, so a ramp vehicle never sees a main-lane vehicle as its
leader across a node.

The off-ramp: right after the exit point a deceleration lane opens beside the target lane (reachable
only from it), then curves away as a circular arc. The ego's episode ends at the exit point.
"""  # noqa: E501 (the diagram of the nodes stays whole)

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import CircularLane, LineType, SineLane, StraightLane
from highway_env.road.road import LaneIndex, RoadNetwork

C, S, N = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE

#: Lateral distance of the on-ramp's approach from the main road's right edge [m].
RAMP_APPROACH_OFFSET = 6.5
#: Length of the S-shaped part of the on-ramp [m].
RAMP_CONVERGE_LENGTH = 80.0
#: Length of the straight approach of the on-ramp, before it converges [m].
RAMP_APPROACH_LENGTH = 120.0
#: Radius of the off-ramp curve [m].
EXIT_CURVE_RADIUS = 150.0
#: Angle the off-ramp turns through [rad].
EXIT_CURVE_ANGLE = np.pi / 6


@dataclass(frozen=True)
class ExitRampGeometry:
    """Key positions of the scenario, all in metres.

    :param lanes_count: main-road lanes
    :param lane_width: lane width
    :param x_start: upstream boundary of the main road
    :param x_onramp: start of the acceleration lane (node b)
    :param x_onramp_end: end of the acceleration lane (node c)
    :param x_exit: exit point (node d): the ego must be in the target lane here
    :param x_ramp_curve: start of the off-ramp curve (node e)
    :param x_end: downstream end of the main road (node f)
    """

    lanes_count: int
    lane_width: float
    x_start: float
    x_onramp: float
    x_onramp_end: float
    x_exit: float
    x_ramp_curve: float
    x_end: float

    @property
    def target_lane(self) -> int:
        """Id of the target lane (the rightmost one, which leads to the exit)."""
        return self.lanes_count - 1

    @property
    def ramp_lane(self) -> int:
        """Id of the ramp lanes (on- and off-ramp) on the segments that carry them."""
        return self.lanes_count

    def lane_center(self, lane_id: int) -> float:
        """Lateral position y of a main lane's centre."""
        return lane_id * self.lane_width

    def lane_of(self, y: float) -> int:
        """Main lane whose band contains lateral position y (clipped to the main road)."""
        return int(np.clip(np.round(y / self.lane_width), 0, self.lanes_count - 1))

    def segment_at(self, x: float) -> tuple[str, str]:
        """Main-road segment (from-node, to-node) containing x."""
        for _from, _to, _x0, x1 in self.segments():
            if x < x1:
                return _from, _to
        return self.segments()[-1][:2]

    def main_lane_index(self, x: float, lane_id: int) -> LaneIndex:
        """highway-env lane index of main lane ``lane_id`` at longitudinal position x."""
        return (*self.segment_at(x), lane_id)

    def segments(self) -> list[tuple[str, str, float, float]]:
        """Main-road segments as (from, to, x_from, x_to)."""
        b1 = self.x_onramp - RAMP_CONVERGE_LENGTH
        return [
            ("a", "b1", self.x_start, b1),
            ("b1", "b", b1, self.x_onramp),
            ("b", "c", self.x_onramp, self.x_onramp_end),
            ("c", "d", self.x_onramp_end, self.x_exit),
            ("d", "e", self.x_exit, self.x_ramp_curve),
            ("e", "f", self.x_ramp_curve, self.x_end),
        ]

    @property
    def onramp_entry(self) -> LaneIndex:
        """Lane where on-ramp vehicles enter the simulation."""
        return ("a", "b1", self.ramp_lane)

    @property
    def exit_route(self) -> list[LaneIndex]:
        """Route of a vehicle that takes the exit, from the deceleration lane on."""
        return [("d", "e", self.ramp_lane), ("e", "f", self.ramp_lane)]


def geometry_from_config(config: dict) -> ExitRampGeometry:
    """Positions of the scenario for a (validated) config."""
    x_exit = float(config["distance_to_exit"])
    x_onramp = float(config["onramp_position"])
    x_start = -float(config["upstream_length"])
    # The ramp approach needs room upstream of the converging section.
    x_start = min(x_start, x_onramp - RAMP_CONVERGE_LENGTH - RAMP_APPROACH_LENGTH)
    x_curve = x_exit + float(config["deceleration_lane_length"])
    return ExitRampGeometry(
        lanes_count=int(config["lanes_count"]),
        lane_width=float(config["lane_width"]),
        x_start=x_start,
        x_onramp=x_onramp,
        x_onramp_end=x_onramp + float(config["onramp_length"]),
        x_exit=x_exit,
        x_ramp_curve=x_curve,
        x_end=max(x_exit + float(config["downstream_length"]), x_curve + 50.0),
    )


def _main_line_types(lane_id: int, lanes: int, ramp_beside: bool) -> list[str]:
    left = C if lane_id == 0 else S
    right = (S if ramp_beside else C) if lane_id == lanes - 1 else N
    return [left, right]


def build_network(geometry: ExitRampGeometry, speed_limit: float) -> RoadNetwork:
    """Build the highway-env road network of the scenario.

    :param geometry: positions of the scenario
    :param speed_limit: speed limit of every lane [m/s]
    :return: the road network
    """
    g, w = geometry, geometry.lane_width
    net = RoadNetwork()
    ramp_segments = {"b", "d"}  # segments starting at these nodes have a ramp lane beside the target lane
    for _from, _to, x0, x1 in g.segments():
        for lane_id in range(g.lanes_count):
            y = g.lane_center(lane_id)
            line_types = _main_line_types(lane_id, g.lanes_count, _from in ramp_segments)
            net.add_lane(
                _from,
                _to,
                StraightLane([x0, y], [x1, y], width=w, line_types=line_types, speed_limit=speed_limit),
            )
    _add_onramp(net, g, speed_limit)
    _add_offramp(net, g, speed_limit)
    return net


def _add_onramp(net: RoadNetwork, g: ExitRampGeometry, speed_limit: float) -> None:
    w, y_accel = g.lane_width, g.lane_center(g.ramp_lane)
    amplitude = RAMP_APPROACH_OFFSET / 2
    b1 = g.x_onramp - RAMP_CONVERGE_LENGTH
    approach = StraightLane(
        [b1 - RAMP_APPROACH_LENGTH, y_accel + RAMP_APPROACH_OFFSET],
        [b1, y_accel + RAMP_APPROACH_OFFSET],
        width=w,
        line_types=[C, C],
        forbidden=True,
        speed_limit=speed_limit,
    )
    converge = SineLane(
        approach.position(RAMP_APPROACH_LENGTH, -amplitude),
        approach.position(RAMP_APPROACH_LENGTH + RAMP_CONVERGE_LENGTH, -amplitude),
        amplitude,
        2 * np.pi / (2 * RAMP_CONVERGE_LENGTH),
        np.pi / 2,
        width=w,
        line_types=[C, C],
        forbidden=True,
        speed_limit=speed_limit,
    )
    acceleration = StraightLane(
        [g.x_onramp, y_accel], [g.x_onramp_end, y_accel], width=w, line_types=[N, C], speed_limit=speed_limit
    )
    net.add_lane("a", "b1", approach)
    net.add_lane("b1", "b", converge)
    net.add_lane("b", "c", acceleration)


def _add_offramp(net: RoadNetwork, g: ExitRampGeometry, speed_limit: float) -> None:
    w, y = g.lane_width, g.lane_center(g.ramp_lane)
    deceleration = StraightLane([g.x_exit, y], [g.x_ramp_curve, y], width=w, line_types=[N, C], speed_limit=speed_limit)
    curve = CircularLane(
        center=[g.x_ramp_curve, y + EXIT_CURVE_RADIUS],
        radius=EXIT_CURVE_RADIUS,
        start_phase=-np.pi / 2,
        end_phase=-np.pi / 2 + EXIT_CURVE_ANGLE,
        clockwise=True,
        width=w,
        line_types=[C, C],
        speed_limit=speed_limit,
    )
    net.add_lane("d", "e", deceleration)
    net.add_lane("e", "f", curve)
