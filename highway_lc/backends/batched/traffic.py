"""Compiled traffic vehicles: our ``TrafficVehicle`` (highway-env's IDM and MOBIL with the scenario's rules),
highway-env's controllers and bicycle kinematics (:mod:`highway_lc.road.traffic`).

Each function mirrors one method of the object model, named in its docstring; the order of the
operations within a simulation step is the object model's (act every vehicle in ``road.vehicles``
order, step every vehicle, test collisions pair by pair, remove, insert): the neighbour queries are in
:mod:`.neighbours`, the collisions in :mod:`.collisions`, the removal and inflows in :mod:`.inflows`.
"""

from __future__ import annotations

import math

import numpy as np

from highway_lc.backends.batched.drivers import perturb_command
from highway_lc.backends.batched.geometry import (
    P_LENGTH,
    closest_lane,
    heading_at,
    inlined_kernel,
    kernel,
    local_coordinates,
    next_lane,
    wrap_to_pi,
)
from highway_lc.backends.batched.neighbours import front_neighbour, neighbours, rear_neighbour
from highway_lc.backends.batched.state import (
    C_BRAKE,
    C_DISCRETIONARY,
    C_MAX_HEADING,
    C_SPEED_LIMIT,
    DELTA,
    DISTANCE_WANTED,
    EGO,
    I_RAMP_LANE,
    I_SEG_BC,
    I_SEG_DE,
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
    TRAFFIC,
)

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
def desired_gap(cfg, veh, scratch, e: int, i: int, j: int, o: int) -> float:
    """``o.desired_gap(i, j)`` (projected relative velocity) with driver o's IDM values, while the vehicles act."""
    speed, time_wanted, comfort_acc = veh[3], veh[24], veh[25]
    ab = comfort_acc[e, o] * cfg[C_BRAKE]
    ex, ey = acting_velocity(veh, scratch, e, i)
    fx, fy = acting_velocity(veh, scratch, e, j)
    dv = (ex - fx) * scratch[8][e, i] + (ey - fy) * scratch[9][e, i]
    return DISTANCE_WANTED + speed[e, i] * time_wanted[e, o] + speed[e, i] * dv / (2 * math.sqrt(ab))


@kernel
def idm(cfg, road, veh, scratch, e: int, i: int, j: int, o: int = -1) -> float:
    """``o.acceleration(ego_vehicle=i, front_vehicle=j)`` of the traffic's IDM (-1: none) with driver o's IDM
    values (the object model's ``self``: the vehicle that acts; default i), while the vehicles act (after
    ``prepare_scene``)."""
    speed, target_speed, kind = veh[3], veh[4], veh[15]
    if i < 0 or kind[e, i] == OBSTACLE:
        return 0.0
    if o < 0:
        o = i
    a = veh[25][e, o]
    target = clip(target_speed[e, i], 0.0, cfg[C_SPEED_LIMIT])
    acceleration = a * (1 - (max(speed[e, i], 0.0) / abs(not_zero(target))) ** DELTA)
    if j >= 0:
        d = lane_distance_to(road, veh, e, i, j)
        ratio = desired_gap(cfg, veh, scratch, e, i, j, o) / not_zero(d)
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
    if rear >= 0 and idm(cfg, road, veh, scratch, e, rear, i, i) < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    if front >= 0 and idm(cfg, road, veh, scratch, e, i, front, i) < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    return True


@kernel
def _mobil(cfg, road, veh, scratch, n, e: int, i: int, k: int, current: float) -> bool:
    """``IDMVehicle.mobil`` without a route (politeness 0, as highway-env's default).

    :param current: i's IDM acceleration behind its current lane's front vehicle (the old lane's term)
    """
    new_rear = rear_neighbour(road, veh, scratch, n, e, i, k)
    if idm(cfg, road, veh, scratch, e, new_rear, i, i) < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    new_front = front_neighbour(road, veh, scratch, n, e, i, k)  # (only needed once the new follower is safe)
    gain = idm(cfg, road, veh, scratch, e, i, new_front, i) - current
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
            if 0 < d < desired_gap(cfg, veh, scratch, e, i, v, i):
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
    current = idm(cfg, road, veh, scratch, e, i, front_neighbour(road, veh, scratch, n, e, i, lane[e, i]), i)
    change_lane_policy(cfg, road, ids, veh, scratch, n, e, i, current)  # (inlined: no call to pay for)
    steering[e, i] = steering_control(road, veh, e, i, target_lane[e, i], cfg[C_MAX_HEADING])
    a = current
    if lane[e, i] != target_lane[e, i]:
        front = front_neighbour(road, veh, scratch, n, e, i, target_lane[e, i])
        a = min(a, idm(cfg, road, veh, scratch, e, i, front, i))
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
def traffic_step(road, veh, drivers, e: int, i: int, dt: float) -> None:
    """``IDMVehicle.step`` (timer, then kinematics) with the traffic's no-reversing rules and its driver's
    perturbations (``TrafficVehicle.clip_actions``)."""
    timer = veh[5]
    timer[e, i] += dt
    perturb_command(veh, drivers, e, i)
    kinematics_step(road, veh, e, i, dt, TRAFFIC_MIN_SPEED, True)
