"""The ego's surrounding vehicles, as the paper defines them (C0..C3), plus the one physically ahead.

The main road is straight along x, so lanes are bands of lateral position: a vehicle belongs to main
lane ``i`` when its centre is within half a lane width of ``y = i * lane_width``. Distances are
centre-to-centre along x (highway-env's convention for IDM gaps).
"""

from __future__ import annotations

from dataclasses import dataclass

from highway_env.vehicle.kinematics import Vehicle

#: Lateral half-width of the corridor the ego physically occupies, for the vehicle ahead [m]:
#: two half vehicle widths (2 m) and a 0.2 m margin.
PHYSICAL_CORRIDOR = Vehicle.WIDTH + 0.2


@dataclass
class Surroundings:
    """Neighbours of the ego (``None`` where missing).

    :param current_leader: C0, leader in the current (origin) lane
    :param target_leader: C1, leader in the target lane
    :param current_follower: C2, follower in the current lane
    :param target_follower: C3, follower in the target lane
    :param physical_leader: nearest vehicle ahead overlapping the ego's lateral corridor
    """

    current_leader: Vehicle | None
    target_leader: Vehicle | None
    current_follower: Vehicle | None
    target_follower: Vehicle | None
    physical_leader: Vehicle | None

    def as_tuple(self) -> tuple:
        """(C0, C1, C2, C3), the paper's order."""
        return self.current_leader, self.target_leader, self.current_follower, self.target_follower


def _lane_neighbours(vehicles, ego, x: float, y_lane: float, half_width: float, distance: float):
    leader = follower = None
    lead_dx, follow_dx = distance, -distance
    for v in vehicles:
        if v is ego or abs(v.position[1] - y_lane) >= half_width:
            continue
        dx = v.position[0] - x
        if 0.0 < dx < lead_dx:
            leader, lead_dx = v, dx
        elif follow_dx < dx <= 0.0:
            follower, follow_dx = v, dx
    return leader, follower


def find_surroundings(
    vehicles, ego, current_y: float, target_y: float, lane_width: float, distance: float
) -> Surroundings:
    """Leaders and followers of ``ego`` in the current and target lanes, within ``distance``.

    :param vehicles: the road's vehicles
    :param ego: the ego vehicle
    :param current_y: lateral position of the current lane's centre [m]
    :param target_y: lateral position of the target lane's centre [m]
    :param lane_width: lane width [m]
    :param distance: search range ahead and behind [m]
    """
    x, y = ego.position
    c0, c2 = _lane_neighbours(vehicles, ego, x, current_y, lane_width / 2, distance)
    if target_y == current_y:
        c1, c3 = c0, c2
    else:
        c1, c3 = _lane_neighbours(vehicles, ego, x, target_y, lane_width / 2, distance)
    ahead, _ = _lane_neighbours(vehicles, ego, x, y, PHYSICAL_CORRIDOR, distance)
    return Surroundings(c0, c1, c2, c3, ahead)
