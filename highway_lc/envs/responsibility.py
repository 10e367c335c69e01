"""Collision responsibility: who is at fault when the ego collides with a vehicle (an RSS-style rule).

The rule (Shalev-Shwartz et al.'s *Responsibility-Sensitive Safety*, simplified to what one snapshot of
the collision step shows) works on two :class:`Party` records, the ego and the vehicle or object it hit:

1. **Static obstacle** (the acceleration lane's end): the ego is at fault; an object that never moves
   cannot keep a distance.
2. **Side collision** (the two overlap longitudinally by more than ``1 - REAR_END_OVERLAP`` of their
   mean length: a swipe, not a bumper hit): whoever moved laterally into the other is at fault
   (:func:`cuts_in`); both, if both did; if neither did (not expected: footprints side by side only
   touch by a lateral move), both, so that the ego's count is an upper bound.
3. **Rear-end collision**: the rear vehicle is at fault (it did not keep a safe distance), unless the
   front one *cut in* on it (:func:`cuts_in`: it is changing into the rear one's lane, or did so within
   ``CUT_IN_WINDOW`` s, or moves laterally toward it), then the front one is; both, if the rear one cut
   into the front one's lane as well. A stopped rear vehicle is never at fault for a rear-end collision
   (it was hit by one moving into it).

"Both at fault" counts the ego as at fault. An aborted change is a lateral manoeuvre back into the
origin lane: its age starts at the abort. A stopped vehicle moves neither laterally nor into a lane
(:func:`is_stopped`), but a change it started within the window still counts (it stopped in the other's
path right after cutting in).

Pure functions of plain records: :func:`vehicle_party` reads a highway-env vehicle (duck-typed, no env
import), so every backend builds the same records and gets the same verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from highway_lc.vehicle.ego import ABORTING, CHANGING

#: A collision is rear-end when the centres are at least this fraction of the mean length apart along x.
#: At the collision step a bumper hit has them one length apart minus the penetration of one step (< 1 m
#: at 10 m/s of closing speed and 10 Hz); a swipe has them side by side. 0.75 leaves 1.25 m for either.
REAR_END_OVERLAP = 0.75
#: Lateral speed toward the other above which a vehicle is moving into it [m/s]. Lane keeping corrects
#: offsets at < 0.2 m/s (highway-env's lateral controller, SUMO's lane keeping); the paper's 4 s quintic
#: change of a 3.75 m lane exceeds 0.3 m/s from its 0.5th to its 3.5th second.
LATERAL_SPEED_MIN = 0.3
#: Within this lateral distance of the centres the direction "toward the other" is not defined [m].
LATERAL_TIE = 0.1
#: A lane change entered the other's lane "within the last moments" when it started at most this long
#: ago [s]: half the nominal 4 s change (when its centre crosses the line, and the traffic's IDM starts
#: to see it in the lane) plus a 1 s response time (RSS's rho) of the vehicle behind.
CUT_IN_WINDOW = 3.0
#: Below this speed a vehicle counts as stopped [m/s].
STOPPED_SPEED = 0.1


@dataclass(frozen=True)
class Party:
    """One side of a collision, at the step it happened.

    :param x: longitudinal position of the centre [m]
    :param y: lateral position of the centre [m]
    :param speed: longitudinal speed [m/s]
    :param lateral_speed: lateral speed (relative to its lane's direction) [m/s]
    :param lane: lane id its centre is in
    :param destination_lane: lane id it is heading for (``lane`` when it keeps its lane)
    :param manoeuvre_age: time since its current lane change or abort started [s] (inf: none, or unknown)
    :param length: length [m]
    :param width: width [m]
    :param static: an object that never moves (an obstacle)
    """

    x: float
    y: float
    speed: float
    lateral_speed: float
    lane: int
    destination_lane: int
    manoeuvre_age: float = math.inf
    length: float = 5.0
    width: float = 2.0
    static: bool = False


@dataclass(frozen=True)
class Verdict:
    """Who is at fault, and which case of the rule decided it.

    :param ego: the ego is at fault
    :param other: the other party is at fault
    :param case: ``"static"``, ``"side"`` or ``"rear-end"``
    """

    ego: bool
    other: bool
    case: str


def is_stopped(p: Party) -> bool:
    """Whether ``p`` stands still (an obstacle, or slower than :data:`STOPPED_SPEED`)."""
    return p.static or p.speed < STOPPED_SPEED


def moves_laterally_toward(p: Party, q: Party) -> bool:
    """Whether ``p``'s lateral speed toward ``q`` exceeds :data:`LATERAL_SPEED_MIN` (a stopped ``p`` never)."""
    dy = q.y - p.y
    if is_stopped(p) or abs(dy) <= LATERAL_TIE:
        return False
    return p.lateral_speed * math.copysign(1.0, dy) > LATERAL_SPEED_MIN


def cuts_in(p: Party, q: Party) -> bool:
    """Whether ``p`` moved into ``q``'s lane: heading for it and still crossing (moving), or having started
    that change at most :data:`CUT_IN_WINDOW` s ago, or moving laterally toward ``q``."""
    if p.static:
        return False
    if p.destination_lane == q.lane and p.destination_lane != p.lane and not is_stopped(p):
        return True
    if p.destination_lane == q.lane and p.manoeuvre_age <= CUT_IN_WINDOW:
        return True
    return moves_laterally_toward(p, q)


def responsibility(ego: Party, other: Party) -> Verdict:
    """The verdict of the rule (module docstring) on a collision of ``ego`` with ``other``.

    :param ego: the ego's record
    :param other: the record of the vehicle or object it collided with
    """
    if other.static:
        return Verdict(True, False, "static")
    if ego.static:
        return Verdict(False, True, "static")
    dx = other.x - ego.x
    if abs(dx) < REAR_END_OVERLAP * (ego.length + other.length) / 2:
        e, o = cuts_in(ego, other), cuts_in(other, ego)
        if not (e or o):
            e = o = True  # no lateral mover seen: both, the ego's count an upper bound
        return Verdict(e, o, "side")
    ego_behind = dx > 0
    rear, front = (ego, other) if ego_behind else (other, ego)
    front_fault = cuts_in(front, rear) or is_stopped(rear)
    rear_fault = not is_stopped(rear) and (not front_fault or cuts_in(rear, front))
    if ego_behind:
        return Verdict(rear_fault, front_fault, "rear-end")
    return Verdict(front_fault, rear_fault, "rear-end")


def ego_at_fault(ego: Party, other: Party | None) -> bool:
    """The rule's verdict on the ego; an unidentified other party (None) counts as the ego's fault.

    :param ego: the ego's record
    :param other: the other party's record, or None when it could not be found
    """
    return True if other is None else responsibility(ego, other).ego


def vehicle_party(vehicle, static: bool = False, manoeuvre_age: float = math.inf) -> Party:
    """The :class:`Party` of a highway-env road object (a traffic vehicle, a SUMO mirror, an obstacle).

    Duck-typed: ``position``, ``heading``, ``speed``, ``LENGTH``, ``WIDTH`` and, when present,
    ``lane_index`` and ``target_lane_index``.

    :param vehicle: the object
    :param static: it never moves (an obstacle)
    :param manoeuvre_age: time since its current lane change started [s], if known
    """
    lane_index = getattr(vehicle, "lane_index", None)
    lane = int(lane_index[2]) if lane_index is not None else -1
    target = getattr(vehicle, "target_lane_index", None)
    destination = int(target[2]) if target is not None else lane
    # Velocity in the world frame: where the ego drives, every lane (main lanes, acceleration and
    # deceleration lanes) runs along x, so its y component is the lateral speed.
    speed, heading = float(vehicle.speed), float(vehicle.heading)
    return Party(
        x=float(vehicle.position[0]),
        y=float(vehicle.position[1]),
        speed=0.0 if static else speed * math.cos(heading),
        lateral_speed=0.0 if static else speed * math.sin(heading),
        lane=lane,
        destination_lane=destination,
        manoeuvre_age=manoeuvre_age,
        length=float(getattr(vehicle, "LENGTH", 5.0)),
        width=float(getattr(vehicle, "WIDTH", 2.0)),
        static=static,
    )


def ego_manoeuvre(mode: str, origin_lane: int, target_lane: int, clock: float, plan_start: float) -> tuple[int, float]:
    """The ego's destination lane and manoeuvre age (every backend's ego state has these).

    The destination is the target lane while changing, the origin lane while aborting or idle; the age
    is the plan's own clock since the change or abort started (plan time: slower where low speed slows the
    lateral motion, so it measures how far the manoeuvre got), inf when idle.

    :param mode: ``"idle"``, ``"changing"`` or ``"aborting"``
    :param origin_lane: the ego's origin lane id
    :param target_lane: its target lane id
    :param clock: the plan's clock [s]
    :param plan_start: the current plan's start on that clock [s]
    """
    destination = target_lane if mode == CHANGING else origin_lane
    age = float(clock - plan_start) if mode in (CHANGING, ABORTING) else math.inf
    return int(destination), age


def ego_party(ego) -> Party:
    """The :class:`Party` of a :class:`~highway_lc.vehicle.ego.LaneChangeVehicle` (see :func:`ego_manoeuvre`).

    :param ego: the ego vehicle
    """
    destination, age = ego_manoeuvre(ego.mode, ego.origin_lane, ego.target_lane, ego.clock, ego.plan.t0)
    return Party(
        x=float(ego.position[0]),
        y=float(ego.position[1]),
        speed=float(ego.speed),
        lateral_speed=float(ego.lateral_speed),
        lane=int(ego.lane_index[2]),
        destination_lane=destination,
        manoeuvre_age=age,
        length=float(ego.LENGTH),
        width=float(ego.WIDTH),
    )


def collision_partner(ego, vehicles: list, objects: list, dt: float):
    """The vehicle or object the ego collided with at the last step, or None if none is found.

    highway-env marks both parties crashed without naming the pair; the partner is the one whose rotated
    rectangle intersects the ego's (highway-env's own test), else the one it was about to hit (the test's
    one-step look-ahead, which also crashes a vehicle), the nearest first.

    :param ego: the ego (a highway-env ``RoadObject``)
    :param vehicles: the road's vehicles (the ego may be among them)
    :param objects: the road's objects (obstacles)
    :param dt: the step [s]
    :return: ``(other, is_static)`` or None
    """
    best, best_rank = None, (3, math.inf)
    for items, static in ((vehicles, False), (objects, True)):
        for other in items:
            if other is ego:
                continue
            distance = math.hypot(*(other.position - ego.position))
            if distance > (ego.diagonal + other.diagonal) / 2 + ego.speed * dt + 1.0:
                continue
            intersecting, will_intersect, _ = ego._is_colliding(other, dt)
            if intersecting or will_intersect:
                rank = (0 if intersecting else 1, distance)
            elif getattr(other, "crashed", False):
                rank = (2, distance)  # a crashed neighbour, if nothing intersects (not expected)
            else:
                continue
            if rank < best_rank:
                best, best_rank = (other, static), rank
    return best
