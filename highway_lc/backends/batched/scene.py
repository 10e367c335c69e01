"""The initial scene, compiled: ``ExitLaneChangeEnv._reset`` with the same random draws, in the same order.

``TrafficModel.populate`` (hard-core Poisson spacings per main lane, then the on-ramp chain; per vehicle
a normal desired speed and an exit draw; equilibrium speeds front to back, the ramp column's front
vehicle able to stop at the acceleration lane's end), the ramp-end obstacle, then
``_create_ego`` (its speed from the gap ahead, the follower slowed for the new gap). Vehicles get
highway-env's constructor state (closest lane, IDM timer from the position). The generator is the env's:
seeded as gymnasium seeds an env, so a seed gives the highway-env backend's scene.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from highway_lc.backends.batched.geometry import (
    P_LENGTH,
    closest_lane,
    heading_at,
    local_coordinates,
    main_lane,
    position,
)
from highway_lc.backends.batched.inflows import equilibrium_speed
from highway_lc.backends.batched.state import (
    C_BRAKE,
    C_EXIT_FRACTION,
    C_LANE_WIDTH,
    C_SPEED_LIMIT,
    C_SPEED_MEAN,
    C_SPEED_STD,
    C_X_END,
    C_X_START,
    DISTANCE_WANTED,
    EGO,
    LANE_CHANGE_DELAY,
    OBSTACLE,
    OBSTACLE_LENGTH,
    OBSTACLE_WIDTH,
    TRAFFIC,
    VEHICLE_LENGTH,
    VEHICLE_WIDTH,
)
from highway_lc.road.traffic import MIN_SPACING

# Indices of the scene parameters (``scene_parameters``).
S_DENSITY, S_ONRAMP_DENSITY, S_EGO_CLEARANCE, S_EGO_SPEED, S_EGO_DESIRED, S_EGO_LANE, S_OBSTACLE_X, S_OBSTACLE_Y = (
    range(8)
)


@njit(cache=True)
def brakable_speed(gap: float, leader_speed: float, braking: float) -> float:
    """``envs.env.brakable_speed``: the highest speed that still stops behind a leader braking as hard."""
    free = gap - DISTANCE_WANTED - 0.5 * leader_speed
    return math.sqrt(leader_speed**2 + 2.0 * braking * max(free, 0.0))


@njit(cache=True)
def _spacings(rng, length: float, density: float, out) -> int:
    """``TrafficModel._spacings`` into ``out``: positions along [0, length); returns their number."""
    mean = 1000.0 / density
    n, s = 0, rng.uniform(0.0, mean)
    while s < length:
        out[n] = s
        n += 1
        s += MIN_SPACING + rng.exponential(max(mean - MIN_SPACING, 0.1))
    return n


@njit(cache=True)
def _add_traffic(cfg, road, veh, rng, e: int, k: int, s: float) -> bool:
    """``TrafficModel.make_vehicle(lane k, s, speed=None)`` appended to the env's list; False: no room."""
    kind, p = road[0], road[1]
    x, y, heading, speed, target_speed, timer = veh[0], veh[1], veh[2], veh[3], veh[4], veh[5]
    length, width = veh[10], veh[11]
    lane, target_lane, vkind, serial, alive, wants_exit = veh[13], veh[14], veh[15], veh[16], veh[17], veh[18]
    order, count, next_serial = veh[21], veh[22], veh[23]
    desired = min(max(rng.normal(cfg[C_SPEED_MEAN], cfg[C_SPEED_STD]), 5.0), cfg[C_SPEED_LIMIT])
    exits = rng.random() < cfg[C_EXIT_FRACTION]
    slot = count[e] + 1
    if slot >= x.shape[1] - 1:  # (a slot stays free for the ego)
        return False
    px, py = position(kind, p, k, s, 0.0)
    h = heading_at(kind, p, k, s)
    x[e, slot], y[e, slot], heading[e, slot], speed[e, slot], target_speed[e, slot] = px, py, h, desired, desired
    timer[e, slot] = ((px + py) * math.pi) % LANE_CHANGE_DELAY
    length[e, slot], width[e, slot] = VEHICLE_LENGTH, VEHICLE_WIDTH
    lane[e, slot] = target_lane[e, slot] = closest_lane(kind, p, road[12], px, py, h)
    vkind[e, slot], alive[e, slot], wants_exit[e, slot] = TRAFFIC, True, exits
    serial[e, slot] = next_serial[e]
    next_serial[e] += 1
    order[e, count[e]] = slot
    count[e] += 1
    return True


@njit(cache=True)
def _equilibrium_column(cfg, veh, e: int, first: int, stop_x: float, stop_y: float) -> None:
    """``TrafficModel._place_column``'s ordering and speeds for the vehicles from list position ``first``.

    :param stop_x: x of where the column ends at a standstill (NaN: nowhere), ``stop_y`` likewise
    """
    x, y, speed, target_speed, serial, order, count = veh[0], veh[1], veh[3], veh[4], veh[16], veh[21], veh[22]
    for a in range(first + 1, count[e]):  # stable sort by x (Python's sort)
        slot = order[e, a]
        b = a - 1
        while b >= first and x[e, order[e, b]] > x[e, slot]:
            order[e, b + 1] = order[e, b]
            b -= 1
        order[e, b + 1] = slot
    for a in range(first, count[e]):
        serial[e, order[e, a]] = a
    if stop_x == stop_x and count[e] > first:  # the front vehicle must be able to stop there
        v = order[e, count[e] - 1]
        room = max(math.sqrt((stop_x - x[e, v]) ** 2 + (stop_y - y[e, v]) ** 2) - DISTANCE_WANTED, 0.0)
        speed[e, v] = min(speed[e, v], math.sqrt(cfg[C_BRAKE] * room))
    for a in range(count[e] - 2, first - 1, -1):
        v, leader = order[e, a], order[e, a + 1]
        gap = math.sqrt((x[e, leader] - x[e, v]) ** 2 + (y[e, leader] - y[e, v]) ** 2)
        speed[e, v] = min(speed[e, v], equilibrium_speed(gap, target_speed[e, v]), speed[e, leader] + 2.0)


@njit(cache=True)
def populate(cfg, scene, road, ids_lanes, ramp_chain, veh, rng, e: int, buffer) -> bool:
    """``ExitLaneChangeEnv._reset``'s scene in env ``e`` (emptied before): traffic, obstacle, ego.

    :return: False if the env's slots ran out (the caller grows the batch and redoes the reset)

    :param ids_lanes: the main lanes' count
    :param ramp_chain: flat lanes of the on-ramp chain (approach, converging part, acceleration lane)
    :param buffer: room for one lane's spacings
    """
    kind, p, segment_first, main_segment, main_x1 = road[0], road[1], road[4], road[10], road[11]
    x, y, heading, speed, target_speed, length, width = veh[0], veh[1], veh[2], veh[3], veh[4], veh[10], veh[11]
    lane, target_lane, vkind, serial, alive = veh[13], veh[14], veh[15], veh[16], veh[17]
    order, count, next_serial = veh[21], veh[22], veh[23]
    # the ramp-end obstacle (road.objects), slot 0
    x[e, 0], y[e, 0], length[e, 0], width[e, 0] = (
        scene[S_OBSTACLE_X],
        scene[S_OBSTACLE_Y],
        OBSTACLE_LENGTH,
        OBSTACLE_WIDTH,
    )
    vkind[e, 0], alive[e, 0], serial[e, 0] = OBSTACLE, True, np.iinfo(np.int64).max
    ego_lane = int(scene[S_EGO_LANE])
    for lane_id in range(ids_lanes):
        first = count[e]
        n = _spacings(rng, cfg[C_X_END] - cfg[C_X_START] - 10.0, scene[S_DENSITY], buffer)
        for j in range(n):
            xs = cfg[C_X_START] + buffer[j]
            if lane_id == ego_lane and abs(xs - 0.0) < scene[S_EGO_CLEARANCE]:
                continue
            k = main_lane(segment_first, main_segment, main_x1, xs, lane_id)
            if not _add_traffic(cfg, road, veh, rng, e, k, local_coordinates(kind, p, k, xs, 0.0)[0]):
                return False
        _equilibrium_column(cfg, veh, e, first, np.nan, np.nan)
    if scene[S_ONRAMP_DENSITY] > 0:
        first = count[e]
        total = 0.0
        for c in range(ramp_chain.shape[0]):
            total += p[ramp_chain[c], P_LENGTH]
        n = _spacings(rng, total - 30.0, scene[S_ONRAMP_DENSITY], buffer)  # clear of the acceleration lane's end
        for j in range(n):
            s = buffer[j]
            for c in range(ramp_chain.shape[0]):
                if s < p[ramp_chain[c], P_LENGTH]:
                    if not _add_traffic(cfg, road, veh, rng, e, ramp_chain[c], s):
                        return False
                    break
                s -= p[ramp_chain[c], P_LENGTH]
        end = ramp_chain[ramp_chain.shape[0] - 1]  # the acceleration lane, which ends at the obstacle
        stop_x, stop_y = position(kind, p, end, p[end, P_LENGTH], 0.0)
        _equilibrium_column(cfg, veh, e, first, stop_x, stop_y)
    # the ego (ExitLaneChangeEnv._create_ego)
    w = cfg[C_LANE_WIDTH]
    y_ego = ego_lane * w
    ego_speed = scene[S_EGO_SPEED]
    leader, follower = -1, -1
    for a in range(count[e]):
        v = order[e, a]
        if abs(y[e, v] - y_ego) < w / 2:
            if x[e, v] > 0 and (leader < 0 or x[e, v] < x[e, leader]):
                leader = v
            if x[e, v] < 0 and (follower < 0 or x[e, v] > x[e, follower]):
                follower = v
    if ego_speed != ego_speed:  # NaN: the equilibrium speed of the gap
        ego_speed = min(scene[S_EGO_DESIRED], cfg[C_SPEED_LIMIT])
        if leader >= 0:
            ego_speed = min(equilibrium_speed(x[e, leader], ego_speed), speed[e, leader] + 2.0)
    elif leader >= 0:  # a feasible scene: no faster than it can still stop behind its leader
        ego_speed = min(ego_speed, brakable_speed(x[e, leader], speed[e, leader], cfg[C_BRAKE]))
    if follower >= 0:
        speed[e, follower] = min(speed[e, follower], equilibrium_speed(-x[e, follower], target_speed[e, follower]))
    slot = count[e] + 1
    k = main_lane(segment_first, main_segment, main_x1, 0.0, ego_lane)
    x[e, slot], y[e, slot], speed[e, slot] = 0.0, y_ego, ego_speed
    heading[e, slot] = heading_at(kind, p, k, 0.0)
    target_speed[e, slot] = min(scene[S_EGO_DESIRED], cfg[C_SPEED_LIMIT])
    length[e, slot], width[e, slot] = VEHICLE_LENGTH, VEHICLE_WIDTH
    lane[e, slot] = closest_lane(kind, p, road[12], 0.0, y_ego, heading[e, slot])
    target_lane[e, slot] = main_lane(segment_first, main_segment, main_x1, 0.0, ego_lane)
    vkind[e, slot], alive[e, slot] = EGO, True
    serial[e, slot] = next_serial[e]
    next_serial[e] += 1
    order[e, count[e]] = slot
    count[e] += 1
    return True


def scene_parameters(config: dict, geometry, obstacle_position) -> np.ndarray:
    """The scene parameter vector of a (validated) config."""
    from highway_lc.envs.env import EGO_CLEARANCE

    scene = np.zeros(8)
    scene[S_DENSITY] = config["traffic_density"]
    scene[S_ONRAMP_DENSITY] = (
        config["onramp_flow"] / (3.6 * config["desired_speed_mean"]) if config["onramp_flow"] > 0 else 0.0
    )
    scene[S_EGO_CLEARANCE] = EGO_CLEARANCE
    scene[S_EGO_SPEED] = np.nan if config["ego_initial_speed"] is None else config["ego_initial_speed"]
    scene[S_EGO_DESIRED] = config["ego_desired_speed"]
    scene[S_EGO_LANE] = geometry.target_lane - config["start_lane_offset"]
    scene[S_OBSTACLE_X], scene[S_OBSTACLE_Y] = obstacle_position
    return scene
