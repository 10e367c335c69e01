"""Compiled traffic: our ``TrafficVehicle`` (highway-env's IDM and MOBIL with the scenario's rules),
highway-env's controllers, bicycle kinematics and rotated-rectangle collisions, and the traffic
model's removal and Poisson inflows (:mod:`highway_lc.road.traffic`).

Each function mirrors one method of the object model, named in its docstring; the order of the
operations within a simulation step is the object model's (act every vehicle in ``road.vehicles``
order, step every vehicle, test collisions pair by pair, remove, insert). Neighbour queries follow
``Road.neighbour_vehicles`` exactly (each object counts on the first searched lane it is on, ties
broken by list order) but scan the env's vehicles sorted by x from the querying vehicle outward and
stop once nothing further can be closer: on every lane of the scenario the longitudinal coordinate
grows with x at least as fast as x (circular ramp: within 5 %).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from highway_lc.backends.batched.geometry import (
    MAX_SEARCH,
    P_LENGTH,
    P_WIDTH,
    closest_lane,
    heading_at,
    inlined_kernel,
    kernel,
    local_coordinates,
    main_lane,
    next_lane,
    on_lane,
    position,
    wrap_to_pi,
)
from highway_lc.backends.batched.state import (
    C_ACC,
    C_BRAKE,
    C_CULL,
    C_DISCRETIONARY,
    C_DT,
    C_EXIT_FRACTION,
    C_MAX_HEADING,
    C_MIN_GAP,
    C_ONRAMP_X0,
    C_SPEED_LIMIT,
    C_SPEED_MEAN,
    C_SPEED_STD,
    C_X_END,
    C_X_START,
    DELTA,
    DISTANCE_WANTED,
    EGO,
    I_ONRAMP_ENTRY,
    I_RAMP_LANE,
    I_SEG_BC,
    I_SEG_DE,
    I_SEG_EF,
    I_TARGET_LANE,
    KP_HEADING,
    KP_LATERAL,
    LANE_CHANGE_DELAY,
    LANE_CHANGE_MAX_BRAKING_IMPOSED,
    LANE_CHANGE_MIN_ACC_GAIN,
    MAX_SPEED,
    MAX_STEERING_ANGLE,
    OBSTACLE,
    TAU_PURSUIT,
    TIME_WANTED,
    TRAFFIC,
)

#: Slack of the x-sorted neighbour scan [m] (rounding of lane coordinates vs x).
SCAN_SLACK = 1.0
#: Bound on ds/dx - 1 over the scenario's lanes (the circular off-ramp, off its centre line).
SCAN_STRETCH = 0.05
#: TrafficVehicle.MIN_SPEED: no reversing.
TRAFFIC_MIN_SPEED = 0.0


@kernel
def not_zero(x: float) -> float:
    """highway-env's ``utils.not_zero`` (eps 1e-2)."""
    if abs(x) > 1e-2:
        return x
    return 1e-2 if x >= 0 else -1e-2


@kernel
def clip(x: float, low: float, high: float) -> float:
    return low if x < low else (high if x > high else x)


@kernel
def velocity(veh, e: int, i: int):
    """``vehicle.velocity``: the ego's is (speed, lateral speed), others' speed along the heading."""
    heading, speed = veh[2], veh[3]
    kind, lateral_speed = veh[15], veh[12]
    if kind[e, i] == EGO:
        return speed[e, i], lateral_speed[e, i]
    return speed[e, i] * math.cos(heading[e, i]), speed[e, i] * math.sin(heading[e, i])


# --------------------------------------------------------------------------- neighbours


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


# --------------------------------------------------------------------------- IDM / MOBIL


@kernel
def lane_distance_to(road, veh, e: int, i: int, j: int) -> float:
    """``vehicle_i.lane_distance_to(vehicle_j)`` along i's lane."""
    kind, p = road[0], road[1]
    x, y, lane = veh[0], veh[1], veh[13]
    k = lane[e, i]
    return local_coordinates(kind, p, k, x[e, j], y[e, j])[0] - local_coordinates(kind, p, k, x[e, i], y[e, i])[0]


@kernel
def acting_velocity(veh, scratch, e: int, i: int):
    """:func:`velocity` while the vehicles act, from the heading's cosine and sine of ``prepare_scene``."""
    speed, kind, lateral_speed = veh[3], veh[15], veh[12]
    if kind[e, i] == EGO:
        return speed[e, i], lateral_speed[e, i]
    return speed[e, i] * scratch[8][e, i], speed[e, i] * scratch[9][e, i]


@kernel
def desired_gap(cfg, veh, scratch, e: int, i: int, j: int) -> float:
    """``IDMVehicle.desired_gap(i, j)`` (projected relative velocity), while the vehicles act."""
    speed = veh[3]
    ab = cfg[C_ACC] * cfg[C_BRAKE]
    ex, ey = acting_velocity(veh, scratch, e, i)
    fx, fy = acting_velocity(veh, scratch, e, j)
    dv = (ex - fx) * scratch[8][e, i] + (ey - fy) * scratch[9][e, i]
    return DISTANCE_WANTED + speed[e, i] * TIME_WANTED + speed[e, i] * dv / (2 * math.sqrt(ab))


@kernel
def idm(cfg, road, veh, scratch, e: int, i: int, j: int) -> float:
    """``IDMVehicle.acceleration(ego_vehicle=i, front_vehicle=j)`` of the traffic's IDM (-1: none), while
    the vehicles act (after ``prepare_scene``)."""
    speed, target_speed, kind = veh[3], veh[4], veh[15]
    if i < 0 or kind[e, i] == OBSTACLE:
        return 0.0
    a = cfg[C_ACC]
    target = clip(target_speed[e, i], 0.0, cfg[C_SPEED_LIMIT])
    acceleration = a * (1 - (max(speed[e, i], 0.0) / abs(not_zero(target))) ** DELTA)
    if j >= 0:
        d = lane_distance_to(road, veh, e, i, j)
        ratio = desired_gap(cfg, veh, scratch, e, i, j) / not_zero(d)
        acceleration -= a * (ratio * ratio)  # a * power(ratio, 2), as the object model rounds it
    return acceleration


@kernel
def preferred_lane(road, ids, veh, e: int, i: int) -> int:
    """``TrafficVehicle.preferred_lane``: lane id to reach on the current segment, -1 for none."""
    segment, lane_id, exit_segment = road[2], road[3], road[9]
    lane, wants_exit = veh[13], veh[18]
    seg, lid = segment[lane[e, i]], lane_id[lane[e, i]]
    ramp, target = ids[I_RAMP_LANE], ids[I_TARGET_LANE]
    if seg == ids[I_SEG_BC] and lid == ramp:
        return target
    if not wants_exit[e, i]:
        return -1
    if seg == ids[I_SEG_DE]:
        return ramp if lid >= target else -1
    if exit_segment[seg] and lid < ramp:
        return target
    return -1


@kernel
def _allowed(ids, seg: int, lid: int, side: int, preferred: int) -> bool:
    """One side lane of ``TrafficVehicle.allowed_lanes``."""
    ramp = ids[I_RAMP_LANE]
    if side == ramp or lid == ramp:
        if not (
            (seg == ids[I_SEG_BC] and lid == ramp) or (seg == ids[I_SEG_DE] and preferred == ramp and side == ramp)
        ):
            return False
    if preferred >= 0 and abs(side - preferred) > abs(lid - preferred):
        return False
    return True


@kernel
def _is_safe_change(cfg, road, veh, scratch, n, e: int, i: int, k: int) -> bool:
    """``TrafficVehicle._is_safe_change``: MOBIL's safety criterion for the new follower and for i."""
    front, rear = neighbours(road, veh, scratch, n, e, i, k)
    if rear >= 0 and idm(cfg, road, veh, scratch, e, rear, i) < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    if front >= 0 and idm(cfg, road, veh, scratch, e, i, front) < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    return True


@kernel
def _mobil(cfg, road, veh, scratch, n, e: int, i: int, k: int, current: float) -> bool:
    """``IDMVehicle.mobil`` without a route (politeness 0, as highway-env's default).

    :param current: i's IDM acceleration behind its current lane's front vehicle (the old lane's term)
    """
    new_rear = rear_neighbour(road, veh, scratch, n, e, i, k)
    if idm(cfg, road, veh, scratch, e, new_rear, i) < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    new_front = front_neighbour(road, veh, scratch, n, e, i, k)  # (only needed once the new follower is safe)
    gain = idm(cfg, road, veh, scratch, e, i, new_front) - current
    return not gain < LANE_CHANGE_MIN_ACC_GAIN  # as the stock test: a NaN gain passes


@inlined_kernel
def change_lane_policy(cfg, road, ids, veh, scratch, n, e: int, i: int, current: float) -> None:
    """``TrafficVehicle.change_lane_policy`` (the repeated safety test, then highway-env's abort of a contested change).

    :param current: i's IDM acceleration behind its current lane's front vehicle (MOBIL's old-lane term)
    """
    segment, lane_id, segment_first, segment_count = road[2], road[3], road[4], road[5]
    speed, timer, lane, target_lane, kind = veh[3], veh[5], veh[13], veh[14], veh[15]
    order, count = veh[21], veh[22]
    if lane[e, i] != target_lane[e, i]:
        if segment[lane[e, i]] != segment[target_lane[e, i]]:
            return  # following the road onto the next segment, not a lane change
        # Ongoing change: MOBIL's safety test repeated every step, the change abandoned while it fails.
        if not _is_safe_change(cfg, road, veh, scratch, n, e, i, target_lane[e, i]):
            target_lane[e, i] = lane[e, i]
            return
        for a in range(count[e]):
            v = order[e, a]
            if v == i or lane[e, v] == target_lane[e, i] or target_lane[e, v] != target_lane[e, i]:
                continue
            if kind[e, v] != TRAFFIC and kind[e, v] != EGO:
                continue
            d = lane_distance_to(road, veh, e, i, v)
            if 0 < d < desired_gap(cfg, veh, scratch, e, i, v):
                target_lane[e, i] = lane[e, i]
                return
        return
    if not LANE_CHANGE_DELAY < timer[e, i]:
        return
    timer[e, i] = 0.0
    preferred = preferred_lane(road, ids, veh, e, i)
    seg, lid = segment[lane[e, i]], lane_id[lane[e, i]]
    for side in (lid - 1, lid + 1):
        if side < 0 or side >= segment_count[seg] or not _allowed(ids, seg, lid, side, preferred):
            continue
        if speed[e, i] < cfg[C_DISCRETIONARY] and preferred < 0:
            continue
        k = segment_first[seg] + side
        if preferred >= 0 and _is_safe_change(cfg, road, veh, scratch, n, e, i, k):
            target_lane[e, i] = k
            return
        if preferred < 0 and _mobil(cfg, road, veh, scratch, n, e, i, k, current):
            target_lane[e, i] = k
            return


@kernel
def steering_control(road, veh, e: int, i: int, k: int, max_heading_command: float) -> float:
    """``fast_road.steering_angle(vehicle i, lane k, max_heading_command)``: highway-env's steering control
    with its heading command bounded (``TrafficVehicle.steering_control``: ``max_heading``)."""
    kind, p = road[0], road[1]
    x, y, heading, speed, length = veh[0], veh[1], veh[2], veh[3], veh[10]
    s, r = local_coordinates(kind, p, k, x[e, i], y[e, i])
    future_heading = heading_at(kind, p, k, s + speed[e, i] * TAU_PURSUIT)
    heading_command = math.asin(clip(-KP_LATERAL * r / not_zero(speed[e, i]), -1.0, 1.0))
    heading_ref = future_heading + clip(heading_command, -max_heading_command, max_heading_command)
    heading_rate = KP_HEADING * wrap_to_pi(heading_ref - heading[e, i])
    slip = math.asin(clip(length[e, i] / 2 / not_zero(speed[e, i]) * heading_rate, -1.0, 1.0))
    return clip(math.atan(2 * math.tan(slip)), -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)


@inlined_kernel  # (into its callers' loops over the vehicles)
def traffic_act(cfg, road, ids, veh, scratch, n, e: int, i: int) -> None:
    """``IDMVehicle.act`` of a traffic vehicle: follow the road, MOBIL, steering, IDM."""
    kind, p, segment, lane_id, segment_first, segment_count, successors = (
        road[0],
        road[1],
        road[2],
        road[3],
        road[4],
        road[5],
        road[6],
    )
    x, y, steering, acceleration = veh[0], veh[1], veh[6], veh[7]
    lane, target_lane, crashed = veh[13], veh[14], veh[19]
    if crashed[e, i]:
        return
    k = target_lane[e, i]
    s, _ = local_coordinates(kind, p, k, x[e, i], y[e, i])
    if s > p[k, P_LENGTH] - 5.0 / 2:  # follow_road: the lane's after_end
        target_lane[e, i] = next_lane(
            kind, p, segment, lane_id, segment_first, segment_count, successors, k, x[e, i], y[e, i]
        )
    # The current lane's front and IDM term, once: MOBIL's old-lane term (per side) and the IDM below are
    # this value (while vehicles act nothing they read moves, and the current lane is fixed until they step).
    current = idm(cfg, road, veh, scratch, e, i, front_neighbour(road, veh, scratch, n, e, i, lane[e, i]))
    change_lane_policy(cfg, road, ids, veh, scratch, n, e, i, current)  # (inlined: no call to pay for)
    steering[e, i] = steering_control(road, veh, e, i, target_lane[e, i], cfg[C_MAX_HEADING])
    a = current
    if lane[e, i] != target_lane[e, i]:
        front = front_neighbour(road, veh, scratch, n, e, i, target_lane[e, i])
        a = min(a, idm(cfg, road, veh, scratch, e, i, front))
    acceleration[e, i] = clip(a, -cfg[C_BRAKE], cfg[C_BRAKE])


# --------------------------------------------------------------------------- kinematics


@kernel
def kinematics_step(road, veh, e: int, i: int, dt: float, min_speed: float, stop_within_step: bool) -> None:
    """``Vehicle.step``: clip the action, bicycle model, impact, relocate on the closest lane.

    :param stop_within_step: ``TrafficVehicle.clip_actions``' rule: braking stops the vehicle within the step
    """
    kind, p = road[0], road[1]
    x, y, heading, speed, steering, acceleration = veh[0], veh[1], veh[2], veh[3], veh[6], veh[7]
    impact_x, impact_y, length, lane, crashed, has_impact = veh[8], veh[9], veh[10], veh[13], veh[19], veh[20]
    if crashed[e, i]:
        steering[e, i] = 0.0
        acceleration[e, i] = -1.0 * speed[e, i]
    if speed[e, i] > MAX_SPEED:
        acceleration[e, i] = min(acceleration[e, i], 1.0 * (MAX_SPEED - speed[e, i]))
    elif speed[e, i] < min_speed:
        acceleration[e, i] = max(acceleration[e, i], 1.0 * (min_speed - speed[e, i]))
    if stop_within_step:
        stop = -speed[e, i] / dt
        if acceleration[e, i] < stop:
            # nextafter toward 0: speed + stop * dt may round below 0; one ulp less braking never does.
            acceleration[e, i] = stop if speed[e, i] + stop * dt >= 0.0 else np.nextafter(stop, 0.0)
    beta = math.atan(1 / 2 * math.tan(steering[e, i]))
    v, h = speed[e, i], heading[e, i]
    x[e, i] += v * math.cos(h + beta) * dt
    y[e, i] += v * math.sin(h + beta) * dt
    if has_impact[e, i]:
        x[e, i] += impact_x[e, i]
        y[e, i] += impact_y[e, i]
        crashed[e, i] = True
        has_impact[e, i] = False
    heading[e, i] = h + v * math.sin(beta) / (length[e, i] / 2) * dt
    speed[e, i] = v + acceleration[e, i] * dt
    lane[e, i] = closest_lane(kind, p, road[12], x[e, i], y[e, i], heading[e, i])


@kernel
def traffic_step(road, veh, e: int, i: int, dt: float) -> None:
    """``IDMVehicle.step`` (timer, then kinematics) with the traffic's no-reversing rules."""
    timer = veh[5]
    timer[e, i] += dt
    kinematics_step(road, veh, e, i, dt, TRAFFIC_MIN_SPEED, True)


# --------------------------------------------------------------------------- collisions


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


# --------------------------------------------------------------------------- removal and inflow


@kernel
def equilibrium_speed(gap: float, desired_speed: float) -> float:
    """``traffic.equilibrium_speed``."""
    return clip((gap - DISTANCE_WANTED) / TIME_WANTED, 0.0, desired_speed)


@kernel
def remove_vehicles(cfg, road, ids, veh, traffic, e: int, ego: int) -> None:
    """``TrafficModel._remove``: crashed traffic (unless the ego crashed), far behind the ego, off the road's end."""
    kind, p, segment = road[0], road[1], road[2]
    x, y, lane, alive, crashed, order, count = veh[0], veh[1], veh[13], veh[17], veh[19], veh[21], veh[22]
    removed_behind, removed_downstream, traffic_collisions = traffic[3], traffic[4], traffic[5]
    kept = 0
    for a in range(count[e]):
        i = order[e, a]
        keep = True
        if i != ego:
            if crashed[e, i] and not crashed[e, ego]:
                traffic_collisions[e] += 1
                keep = False
            elif x[e, i] < x[e, ego] - cfg[C_CULL]:
                removed_behind[e] += 1
                keep = False
            elif segment[lane[e, i]] == ids[I_SEG_EF]:
                s, _ = local_coordinates(kind, p, lane[e, i], x[e, i], y[e, i])
                if s > p[lane[e, i], P_LENGTH] - 5.0 / 2:
                    removed_downstream[e] += 1
                    keep = False
        if keep:
            order[e, kept] = i
            kept += 1
        else:
            alive[e, i] = False
    count[e] = kept


@kernel
def _entry(cfg, road, ids, veh, e: int, ego: int, source: int, sources: int):
    """``TrafficModel.entry_point``: (flat lane, s) where an arrival of ``source`` enters, lane -1 for none."""
    kind, p, segment_first, main_segment, main_x1 = road[0], road[1], road[4], road[10], road[11]
    x = veh[0]
    cull_x = x[e, ego] - cfg[C_CULL] + 1.0
    if source == sources - 1:  # the on-ramp
        return (ids[I_ONRAMP_ENTRY], 0.0) if cfg[C_ONRAMP_X0] >= cull_x else (-1, 0.0)
    xe = max(cfg[C_X_START], cull_x)
    if xe > cfg[C_X_END] - 50.0:
        return -1, 0.0
    k = main_lane(segment_first, main_segment, main_x1, xe, source)
    return k, local_coordinates(kind, p, k, xe, 0.0)[0]


@kernel
def _free_slot(veh, e: int) -> int:
    alive = veh[17]
    for slot in range(1, alive.shape[1]):
        if not alive[e, slot]:
            return slot
    return -1


@njit(cache=True)  # Numba's Generator methods need its runtime
def try_insert(cfg, road, ids, veh, traffic, rng, e: int, ego: int, source: int, sources: int) -> None:
    """``TrafficModel._try_insert``: one waiting arrival enters if the entry is free (same draws)."""
    kind, p = road[0], road[1]
    x, y, heading, speed, target_speed, timer = veh[0], veh[1], veh[2], veh[3], veh[4], veh[5]
    steering, acceleration, length, width, lateral_speed = veh[6], veh[7], veh[10], veh[11], veh[12]
    lane, target_lane, vkind, serial, alive, wants_exit, crashed, has_impact = (
        veh[13],
        veh[14],
        veh[15],
        veh[16],
        veh[17],
        veh[18],
        veh[19],
        veh[20],
    )
    order, count, next_serial = veh[21], veh[22], veh[23]
    pending, inserted, overflow = traffic[0], traffic[2], traffic[6]
    k, s0 = _entry(cfg, road, ids, veh, e, ego, source, sources)
    if k < 0:
        pending[e, source] = 0  # the arrival would be removed at once: it leaves the zone unseen
        return
    leader, leader_gap, follower_gap = -1, np.inf, np.inf
    for a in range(count[e]):
        i = order[e, a]
        s, r = local_coordinates(kind, p, k, x[e, i], y[e, i])
        if abs(r) >= p[k, P_WIDTH] / 2 + 1.0:
            continue
        if s0 <= s < s0 + leader_gap:
            leader, leader_gap = i, s - s0
        elif s < s0:
            follower_gap = min(follower_gap, s0 - s)
    if leader_gap < cfg[C_MIN_GAP] or follower_gap < 7.0:  # traffic.MIN_SPACING
        return
    slot = _free_slot(veh, e)
    if slot < 0:
        overflow[e] = True
        return
    desired = clip(rng.normal(cfg[C_SPEED_MEAN], cfg[C_SPEED_STD]), 5.0, cfg[C_SPEED_LIMIT])
    exits = rng.random() < cfg[C_EXIT_FRACTION]
    v = desired
    if leader >= 0:
        v = min(v, speed[e, leader], equilibrium_speed(leader_gap, desired))
    px, py = position(kind, p, k, s0, 0.0)
    h = heading_at(kind, p, k, s0)
    x[e, slot], y[e, slot], heading[e, slot], speed[e, slot] = px, py, h, v
    target_speed[e, slot] = desired
    timer[e, slot] = ((px + py) * math.pi) % LANE_CHANGE_DELAY
    steering[e, slot] = acceleration[e, slot] = lateral_speed[e, slot] = 0.0
    length[e, slot], width[e, slot] = 5.0, 2.0
    lane[e, slot] = target_lane[e, slot] = closest_lane(kind, p, road[12], px, py, h)
    vkind[e, slot], alive[e, slot], wants_exit[e, slot] = TRAFFIC, True, exits
    crashed[e, slot] = has_impact[e, slot] = False
    serial[e, slot] = next_serial[e]
    next_serial[e] += 1
    order[e, count[e]] = slot
    count[e] += 1
    pending[e, source] -= 1
    inserted[e, source] += 1


@njit(cache=True)  # Numba's Generator methods need its runtime
def inflow(cfg, road, ids, veh, traffic, rates, rng, e: int, ego: int) -> None:
    """``TrafficModel.step``'s arrivals: Poisson draws per source, then an insertion attempt."""
    pending, arrivals = traffic[0], traffic[1]
    sources = rates.shape[0]
    dt = cfg[C_DT]
    for source in range(sources):
        n = rng.poisson(rates[source] * dt) if rates[source] > 0 else 0
        arrivals[e, source] += n
        pending[e, source] += n
        if pending[e, source]:
            try_insert(cfg, road, ids, veh, traffic, rng, e, ego, source, sources)
