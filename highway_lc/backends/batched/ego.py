"""Compiled ego: ``LaneChangeVehicle`` (:mod:`highway_lc.vehicle.ego`) with its quintic lateral plans
followed on the time-scaled clock of the heading bound (:mod:`highway_lc.vehicle.lateral`), the command
table (change, abort, resume), the surroundings C0..C3 and the physical leader
(:mod:`highway_lc.vehicle.neighbours`), and the modified IDM.

The ego's plan is ``plan[e] = (t0, duration, c0, ..., c5)``, a :class:`~highway_lc.vehicle.lateral.QuinticProfile`.
"""

from __future__ import annotations

import math

import numpy as np

from highway_lc.backends.batched.geometry import closest_lane, kernel, kernel_calling, main_lane
from highway_lc.backends.batched.state import (
    ABORTING,
    C_ACC,
    C_BRAKE,
    C_DT,
    C_EGO_SPEED,
    C_LANE_WIDTH,
    C_LCD,
    C_MAX_LAT_ACC,
    C_MAX_LAT_JERK,
    C_PERCEPTION,
    C_TAN_MAX_HEADING,
    CHANGING,
    I_TARGET_LANE,
    IDLE,
)
from highway_lc.backends.batched.traffic import kinematics_step
from highway_lc.vehicle import lateral
from highway_lc.vehicle.ego import ABORT, CHANGE, FOLLOW_CURRENT, IDM_DELTA, IDM_DISTANCE_WANTED, IDM_TIME_WANTED
from highway_lc.vehicle.lateral import CHECK_SAMPLES, DURATION_STEP, quintic_coefficients
from highway_lc.vehicle.neighbours import PHYSICAL_CORRIDOR

#: Vehicle.MIN_SPEED: the stock kinematics the ego falls back to once it crashed.
EGO_CRASHED_MIN_SPEED = -40.0


# --------------------------------------------------------------------------- quintic plans


#: ``lateral.quintic_state``, ``lateral.progress_rate`` and ``lateral.time_scaled_step``: the object
#: model's own functions, compiled.
_quintic_state = kernel(lateral.quintic_state)
_time_scaled_step = kernel_calling(
    lateral.time_scaled_step, quintic_state=_quintic_state, progress_rate=kernel(lateral.progress_rate)
)


@kernel
def plan_state(plan, e: int, t: float):
    """``QuinticProfile.state(t)``: lateral position, speed, acceleration, jerk."""
    return _quintic_state(
        plan[e, 2], plan[e, 3], plan[e, 4], plan[e, 5], plan[e, 6], plan[e, 7], plan[e, 0], plan[e, 1], t
    )


#: ``QuinticProfile.between``'s coefficients c0..c5: the object model's own function, compiled.
_between = kernel(quintic_coefficients)


@kernel
def _peaks(T: float, c2: float, c3: float, c4: float, c5: float):
    """``QuinticProfile.peaks``: peak |acceleration| and |jerk| on CHECK_SAMPLES samples."""
    acc, jerk = 0.0, 0.0
    step = T / (CHECK_SAMPLES - 1)
    for m in range(CHECK_SAMPLES):
        tau = m * step if m < CHECK_SAMPLES - 1 else T  # np.linspace's samples, to the last bit
        a = 2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
        j = 6 * c3 + tau * (24 * c4 + tau * 60 * c5)
        acc, jerk = max(acc, abs(a)), max(jerk, abs(j))
    return acc, jerk


@kernel
def plan_lateral(
    plan,
    e: int,
    t0: float,
    y0: float,
    v0: float,
    a0: float,
    y1: float,
    nominal: float,
    max_acceleration: float,
    max_jerk: float,
) -> None:
    """``lateral.plan_lateral`` into ``plan[e]``: the shortest quintic within the bounds."""
    duration = max(nominal, DURATION_STEP)
    best_duration, best_excess = duration, np.inf
    for _ in range(int(4 * nominal / DURATION_STEP) + 40):
        c = _between(duration, y0, v0, a0, y1)
        acc, jerk = _peaks(duration, c[2], c[3], c[4], c[5])
        excess = max(acc / max_acceleration, jerk / max_jerk)
        if excess < best_excess or excess <= 1.0:
            best_duration, best_excess = duration, excess
            plan[e, 2], plan[e, 3], plan[e, 4], plan[e, 5], plan[e, 6], plan[e, 7] = c
        if excess <= 1.0:
            break
        duration += DURATION_STEP
    plan[e, 0], plan[e, 1] = t0, best_duration


# --------------------------------------------------------------------------- commands


@kernel
def target_lane_id(ids, origin: int) -> int:
    """``LaneChangeVehicle.target_lane``: the next lane toward the exit lane."""
    return min(origin + 1, ids[I_TARGET_LANE])


@kernel
def sync_lane_indices(cfg, road, ids, veh, ego_state, e: int) -> None:
    """``LaneChangeVehicle._sync_lane_indices``: the ego's highway-env target lane index."""
    x, target_lane = veh[0], veh[14]
    ego_slot, mode, origin_lane = ego_state[0], ego_state[2], ego_state[3]
    destination = target_lane_id(ids, origin_lane[e]) if mode[e] == CHANGING else origin_lane[e]
    q = ego_slot[e]
    target_lane[e, q] = main_lane(road[4], road[10], road[11], x[e, q], destination)


@kernel
def _replan(cfg, veh, ego_state, e: int, lane: int) -> None:
    clock, plan, lateral_acceleration = ego_state[1], ego_state[4], ego_state[6]
    lateral_speed, q = veh[12], ego_state[0][e]
    # From the physical lateral speed and acceleration (LaneChangeVehicle._replan).
    y, v, a = plan_state(plan, e, clock[e])[0], lateral_speed[e, q], lateral_acceleration[e]
    y1 = lane * cfg[C_LANE_WIDTH]
    nominal = max(1.0, cfg[C_LCD] * abs(y1 - y) / cfg[C_LANE_WIDTH])
    plan_lateral(plan, e, clock[e], y, v, a, y1, nominal, cfg[C_MAX_LAT_ACC], cfg[C_MAX_LAT_JERK])


@kernel
def command(cfg, road, ids, veh, ego_state, e: int, lateral: int, longitudinal: int) -> None:
    """``LaneChangeVehicle.command(lateral, longitudinal)``."""
    mode, origin_lane, longitudinal_command = ego_state[2], ego_state[3], ego_state[5]
    longitudinal_command[e] = longitudinal
    target = target_lane_id(ids, origin_lane[e])
    if lateral == CHANGE and (mode[e] == IDLE or mode[e] == ABORTING) and target != origin_lane[e]:
        _replan(cfg, veh, ego_state, e, target)
        mode[e] = CHANGING
    elif lateral == ABORT and mode[e] == CHANGING:
        _replan(cfg, veh, ego_state, e, origin_lane[e])
        mode[e] = ABORTING
    sync_lane_indices(cfg, road, ids, veh, ego_state, e)


# --------------------------------------------------------------------------- surroundings and IDM


@kernel
def _lane_neighbours(veh, e: int, q: int, px: float, y_lane: float, half_width: float, distance: float):
    """``neighbours._lane_neighbours``: nearest vehicle ahead and behind in a lateral band."""
    x, y, order, count = veh[0], veh[1], veh[21], veh[22]
    leader, follower = -1, -1
    lead_dx, follow_dx = distance, -distance
    for a in range(count[e]):
        v = order[e, a]
        if v == q or abs(y[e, v] - y_lane) >= half_width:
            continue
        dx = x[e, v] - px
        if 0.0 < dx < lead_dx:
            leader, lead_dx = v, dx
        elif follow_dx < dx <= 0.0:
            follower, follow_dx = v, dx
    return leader, follower


@kernel
def observe_surroundings(cfg, ids, veh, ego_state, e: int) -> None:
    """``LaneChangeVehicle.observe_surroundings`` into ``surroundings[e] = (C0, C1, C2, C3, physical)``."""
    x, y = veh[0], veh[1]
    ego_slot, origin_lane, surroundings = ego_state[0], ego_state[3], ego_state[12]
    q = ego_slot[e]
    w, distance = cfg[C_LANE_WIDTH], cfg[C_PERCEPTION]
    current_y = origin_lane[e] * w
    target_y = target_lane_id(ids, origin_lane[e]) * w
    c0, c2 = _lane_neighbours(veh, e, q, x[e, q], current_y, w / 2, distance)
    if target_y == current_y:
        c1, c3 = c0, c2
    else:
        c1, c3 = _lane_neighbours(veh, e, q, x[e, q], target_y, w / 2, distance)
    ahead, _ = _lane_neighbours(veh, e, q, x[e, q], y[e, q], PHYSICAL_CORRIDOR, distance)
    surroundings[e, 0], surroundings[e, 1], surroundings[e, 2], surroundings[e, 3], surroundings[e, 4] = (
        c0,
        c1,
        c2,
        c3,
        ahead,
    )


@kernel
def ego_idm(cfg, veh, e: int, q: int, front: int) -> float:
    """``LaneChangeVehicle.idm_acceleration(front)`` (vehicle.idm_acceleration, centre gap along x)."""
    x, heading, speed = veh[0], veh[2], veh[3]
    a, b, v = cfg[C_ACC], cfg[C_BRAKE], speed[e, q]
    acceleration = a * (1.0 - (max(v, 0.0) / max(cfg[C_EGO_SPEED], 1e-3)) ** IDM_DELTA)
    if front < 0:
        return acceleration
    gap = x[e, front] - x[e, q]
    front_speed = speed[e, front] * math.cos(heading[e, front])
    desired_gap = IDM_DISTANCE_WANTED + v * IDM_TIME_WANTED + v * (v - front_speed) / (2 * math.sqrt(a * b))
    return acceleration - a * (desired_gap / max(gap, 1e-3)) ** 2


@kernel
def ego_act(cfg, ids, veh, ego_state, e: int) -> None:
    """``LaneChangeVehicle.act()``: the modified IDM (chosen leader and physical leader)."""
    speed, steering, acceleration, crashed = veh[3], veh[6], veh[7], veh[19]
    ego_slot, longitudinal_command, surroundings = ego_state[0], ego_state[5], ego_state[12]
    q = ego_slot[e]
    steering[e, q] = 0.0
    if crashed[e, q]:
        acceleration[e, q] = -speed[e, q]
        return
    observe_surroundings(cfg, ids, veh, ego_state, e)
    leader = surroundings[e, 0] if longitudinal_command[e] == FOLLOW_CURRENT else surroundings[e, 1]
    a = ego_idm(cfg, veh, e, q, leader)
    physical = surroundings[e, 4]
    if physical >= 0 and physical != leader:
        a = min(a, ego_idm(cfg, veh, e, q, physical))
    acceleration[e, q] = min(max(a, -cfg[C_BRAKE]), cfg[C_ACC])


@kernel
def ego_step(cfg, road, ids, veh, ego_state, e: int) -> None:
    """``LaneChangeVehicle.step(dt)``: x by Euler, the lateral state by the time-scaled plan."""
    kind, p = road[0], road[1]
    x, y, heading, speed, acceleration, lateral_speed = veh[0], veh[1], veh[2], veh[3], veh[7], veh[12]
    lane, crashed, has_impact = veh[13], veh[19], veh[20]
    ego_slot, clock, mode, origin_lane, plan = ego_state[0], ego_state[1], ego_state[2], ego_state[3], ego_state[4]
    lateral_acceleration, lateral_jerk = ego_state[6], ego_state[7]
    longitudinal_acceleration, longitudinal_jerk = ego_state[8], ego_state[9]
    completed_changes, completed_aborts = ego_state[10], ego_state[11]
    q, dt = ego_slot[e], cfg[C_DT]
    if crashed[e, q] or has_impact[e, q]:
        # LaneChangeVehicle.step: the stock crash kinematics without the impact's translation.
        hit = has_impact[e, q]
        has_impact[e, q] = False
        kinematics_step(road, veh, e, q, dt, EGO_CRASHED_MIN_SPEED, False)
        crashed[e, q] = crashed[e, q] or hit
        return
    a = max(acceleration[e, q], -speed[e, q] / dt)  # never reverse
    clock[e], yy, vy, ay, jy, heading[e, q] = _time_scaled_step(
        plan[e, 2],
        plan[e, 3],
        plan[e, 4],
        plan[e, 5],
        plan[e, 6],
        plan[e, 7],
        plan[e, 0],
        plan[e, 1],
        clock[e],
        speed[e, q],
        dt,
        cfg[C_TAN_MAX_HEADING],
        lateral_speed[e, q],
        lateral_acceleration[e],
    )
    x[e, q] = x[e, q] + speed[e, q] * dt
    y[e, q] = yy
    longitudinal_jerk[e] = (a - longitudinal_acceleration[e]) / dt
    longitudinal_acceleration[e] = a
    lateral_speed[e, q], lateral_acceleration[e], lateral_jerk[e] = vy, ay, jy
    speed[e, q] = max(speed[e, q] + a * dt, 0.0)  # (rounding could leave -1e-17)
    if mode[e] != IDLE and clock[e] >= plan[e, 0] + plan[e, 1]:
        if mode[e] == CHANGING:
            origin_lane[e] = target_lane_id(ids, origin_lane[e])
            completed_changes[e] += 1
        else:
            completed_aborts[e] += 1
        mode[e] = IDLE
    lane[e, q] = closest_lane(kind, p, road[12], x[e, q], y[e, q], heading[e, q])
    sync_lane_indices(cfg, road, ids, veh, ego_state, e)
