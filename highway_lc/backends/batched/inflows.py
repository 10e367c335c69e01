"""Compiled removal and Poisson inflows of the traffic model (``TrafficModel._remove`` and its sources,
:mod:`highway_lc.road.traffic`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from highway_lc.backends.batched.geometry import (
    P_LENGTH,
    P_WIDTH,
    closest_lane,
    heading_at,
    kernel,
    local_coordinates,
    main_lane,
    position,
)
from highway_lc.backends.batched.state import (
    C_CULL,
    C_DT,
    C_EXIT_FRACTION,
    C_MIN_GAP,
    C_ONRAMP_X0,
    C_SPEED_LIMIT,
    C_SPEED_MEAN,
    C_SPEED_STD,
    C_X_END,
    C_X_START,
    DISTANCE_WANTED,
    I_ONRAMP_ENTRY,
    I_SEG_EF,
    LANE_CHANGE_DELAY,
    TIME_WANTED,
    TRAFFIC,
)
from highway_lc.backends.batched.traffic import clip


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
