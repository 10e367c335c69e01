"""One decision of every env, compiled: the simulation steps of ``ExitLaneChangeEnv._simulate``, then
the observation (:mod:`highway_lc.envs.observation`) and the reward terms (:mod:`highway_lc.envs.reward`).

A simulation step of one env is the object model's: the ego's command (first step of a decision),
``road.act()`` (every vehicle in list order), ``road.step(dt)`` (every vehicle, then the collision
pairs), ``traffic.step`` (removal, inflow), then the jerk accumulator and the success flag.
:func:`decide` (and the inflow it calls) keeps Numba's runtime for the random generators; the
kernels it calls run without it (see ``geometry.kernel``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from highway_lc.backends.batched.atomics import take
from highway_lc.backends.batched.collisions import collisions
from highway_lc.backends.batched.drivers import configure_arrivals, draw_brake_checks
from highway_lc.backends.batched.ego import command, ego_act, ego_step, observe_surroundings, target_lane_id
from highway_lc.backends.batched.geometry import kernel
from highway_lc.backends.batched.inflows import inflow, remove_vehicles
from highway_lc.backends.batched.neighbours import prepare_scene
from highway_lc.backends.batched.shield import shield_env
from highway_lc.backends.batched.state import C_DT, C_LANE_WIDTH, C_PERCEPTION, C_X_EXIT, EGO, I_TARGET_LANE, IDLE
from highway_lc.backends.batched.traffic import traffic_act, traffic_step
from highway_lc.envs.observation import CLIP, OBSERVATION_SIZE

# Columns of the per-env episode accumulators (``BatchSimulator.episode``).
E_JERK_LAT, E_JERK_LONG, E_JERK_STEPS, E_REACHED, E_TIME = range(5)
EPISODE_SIZE = 5
# Columns of the reward terms (``reward_terms``), the keys of ``info["rewards"]`` in this order.
REWARD_KEYS = (
    "comfort",
    "efficiency",
    "safety",
    "jerk_lateral_sq",
    "jerk_longitudinal_sq",
    "time",
    "lane",
    "speed",
    "near_collision",
    "collision",
    "missed_exit",  # written 0 by the kernel; BatchSimulator.step adds missed_exit_reward after it
    "shield_penalty",
)
# Indices of the reward weights vector.
(
    W_ALPHA,
    W_BETA,
    W_TIME,
    W_LANE,
    W_SPEED,
    W_COLLISION,
    W_NEAR_DISTANCE,
    W_NEAR_WEIGHT,
    W_DESIRED_SPEED,
    W_POLICY_DT,
    W_LANE_WIDTH,
) = range(11)


@kernel
def move(cfg, road, ids, veh, ego_state, drivers, scratch, e: int, action: int) -> None:
    """The ego's command (``action`` >= 0), ``road.act()``, ``road.step(dt)`` and its collisions, in env ``e``."""
    kind, order, count = veh[15], veh[21], veh[22]
    dt = cfg[C_DT]
    if action >= 0:
        command(cfg, road, ids, veh, ego_state, e, action // 2, action % 2)
    n = prepare_scene(road, veh, e, scratch)
    for a in range(count[e]):
        i = order[e, a]
        if kind[e, i] == EGO:
            ego_act(cfg, ids, veh, ego_state, e)
        else:
            traffic_act(cfg, road, ids, veh, scratch, n, e, i)
    for a in range(count[e]):
        i = order[e, a]
        if kind[e, i] == EGO:
            ego_step(cfg, road, ids, veh, ego_state, e)
        else:
            traffic_step(road, veh, drivers, e, i, dt)
    collisions(veh, scratch, e, dt)


@kernel
def account(cfg, ids, veh, ego_state, episode, e: int) -> None:
    """The decision's jerk accumulator and the success flag, after a simulation step."""
    x, crashed = veh[0], veh[19]
    ego_slot, mode, origin_lane, lateral_jerk, longitudinal_jerk = (
        ego_state[0],
        ego_state[2],
        ego_state[3],
        ego_state[7],
        ego_state[9],
    )
    q = ego_slot[e]
    episode[e, E_JERK_LAT] += lateral_jerk[e] ** 2
    episode[e, E_JERK_LONG] += longitudinal_jerk[e] ** 2
    episode[e, E_JERK_STEPS] += 1
    if mode[e] == IDLE and origin_lane[e] == ids[I_TARGET_LANE] and x[e, q] <= cfg[C_X_EXIT] and not crashed[e, q]:
        episode[e, E_REACHED] = 1.0


@kernel
def observe(cfg, ids, veh, ego_state, scales, e: int, si, normalised) -> None:
    """``LaneChangeObservation.observe`` of env ``e``: surroundings now, the 21 features (SI and normalised)."""
    x, y, heading, speed, acceleration = veh[0], veh[1], veh[2], veh[3], veh[7]
    ego_slot, origin_lane, lateral_speed_ego = ego_state[0], ego_state[3], veh[12]
    longitudinal_acceleration, surroundings = ego_state[8], ego_state[12]
    observe_surroundings(cfg, ids, veh, ego_state, e)
    q = ego_slot[e]
    w = cfg[C_LANE_WIDTH]
    y_target = ids[I_TARGET_LANE] * w
    si[e, 0] = cfg[C_X_EXIT] - x[e, q]
    si[e, 1] = speed[e, q]
    si[e, 2] = longitudinal_acceleration[e]
    si[e, 3] = y_target - y[e, q]
    si[e, 4] = -lateral_speed_ego[e, q]
    target = target_lane_id(ids, origin_lane[e])
    for k in range(4):
        lane = origin_lane[e] if k % 2 == 0 else target
        sign = 1.0 if k < 2 else -1.0
        v = surroundings[e, k]
        col = 5 + 4 * k
        if v < 0:
            si[e, col], si[e, col + 1], si[e, col + 2], si[e, col + 3] = (
                sign * cfg[C_PERCEPTION],
                speed[e, q],
                0.0,
                y_target - lane * w,
            )
        else:
            si[e, col] = x[e, v] - x[e, q]
            si[e, col + 1] = speed[e, v] * np.cos(heading[e, v])
            si[e, col + 2] = acceleration[e, v]
            si[e, col + 3] = y_target - y[e, v]
    for c in range(OBSERVATION_SIZE):
        value = si[e, c] / scales[c]
        if value != value:
            value = 0.0
        normalised[e, c] = min(max(value, -CLIP), CLIP)


@kernel
def reward_terms(weights, ids, veh, ego_state, episode, e: int, lateral: int, out) -> None:
    """``reward.reward_components`` of env ``e`` for the decision just simulated (no shield: R_p = 0)."""
    x, y, speed, crashed = veh[0], veh[1], veh[3], veh[19]
    ego_slot, surroundings = ego_state[0], ego_state[12]
    q = ego_slot[e]
    steps = max(episode[e, E_JERK_STEPS], 1.0)
    jl2, jg2 = episode[e, E_JERK_LAT] / steps, episode[e, E_JERK_LONG] / steps
    comfort = -weights[W_ALPHA] * jl2 - weights[W_BETA] * jg2
    r_time = -weights[W_POLICY_DT]
    r_lane = -abs(y[e, q] - ids[I_TARGET_LANE] * weights[W_LANE_WIDTH])
    r_speed = -abs(speed[e, q] - weights[W_DESIRED_SPEED])
    efficiency = weights[W_TIME] * r_time + weights[W_LANE] * r_lane + weights[W_SPEED] * r_speed
    if crashed[e, q]:
        r_collision, r_near = weights[W_COLLISION], 0.0
    else:
        # Table III: keep -> C0; change -> C1, C3; abort -> C0, C2 (see highway_lc.envs.reward).
        first = 0 if lateral != 1 else 1
        second = -1 if lateral == 0 else (3 if lateral == 1 else 2)
        worst = 0.0
        for k in (first, second):
            if k < 0:
                continue
            v = surroundings[e, k]
            if v >= 0 and abs(x[e, v] - x[e, q]) < weights[W_NEAR_DISTANCE]:
                worst = min(worst, -1.0 / (abs(x[e, q] - x[e, v]) + 0.1))
        r_near = weights[W_NEAR_WEIGHT] * worst
        r_collision = r_near
    out[e, 0], out[e, 1], out[e, 2] = comfort, efficiency, r_collision
    out[e, 3], out[e, 4], out[e, 5], out[e, 6], out[e, 7] = jl2, jg2, r_time, r_lane, r_speed
    out[e, 8] = r_near
    out[e, 9] = weights[W_COLLISION] if crashed[e, q] else 0.0
    out[e, 10] = 0.0


# The per-decision steps are inlined into ``decide`` (Numba's IR inlining): each level of calls between compiled
# functions re-runs LLVM over the callees linked into it, so one function per decision compiles in ~0.8x the
# CPU time of four nested ones (benchmarks/PROFILE.md, section 6), and runs as fast.
@njit(cache=True, inline="always")
def begin_decision(episode, e: int) -> None:
    """Before a decision's simulation steps: empty its jerk accumulator."""
    episode[e, E_JERK_LAT] = episode[e, E_JERK_LONG] = episode[e, E_JERK_STEPS] = 0.0


@njit(cache=True, inline="always")
def frame(
    cfg, road, ids, veh, ego_state, traffic, rates, rng, drivers, driver_rng, scratch, episode, e: int, action: int
) -> None:
    """One simulation step of env ``e`` (``ExitLaneChangeEnv._simulate``'s loop body; ``action`` >= 0 on
    a decision's first step, else -1; ``driver_rng``: the drivers' perturbations' generator)."""
    q = ego_state[0][e]
    draw_brake_checks(veh, drivers, driver_rng, e)
    move(cfg, road, ids, veh, ego_state, drivers, scratch, e, action)
    remove_vehicles(cfg, road, ids, veh, traffic, e, q)
    first = veh[22][e]
    inflow(cfg, road, ids, veh, traffic, rates, rng, e, q)
    configure_arrivals(cfg, veh, drivers, driver_rng, e, first)
    account(cfg, ids, veh, ego_state, episode, e)


@njit(cache=True, inline="always")
def end_decision(
    cfg, weights, ids, veh, ego_state, episode, scales, e: int, action: int, si, normalised, rewards
) -> None:
    """After a decision's simulation steps: the clock, the observation and the reward terms."""
    episode[e, E_TIME] += weights[W_POLICY_DT]
    observe(cfg, ids, veh, ego_state, scales, e, si, normalised)
    reward_terms(weights, ids, veh, ego_state, episode, e, action // 2, rewards)


@njit(cache=True, inline="always")
def decide_env(
    cfg,
    weights,
    road,
    ids,
    veh,
    ego_state,
    traffic,
    rates,
    rngs,
    drivers,
    driver_rngs,
    scratch,
    episode,
    scales,
    actions,
    frames: int,
    si,
    normalised,
    rewards,
    e: int,
) -> None:
    """One decision of env ``e``: ``frames`` simulation steps, then its observation and reward terms."""
    begin_decision(episode, e)
    rng, driver_rng = rngs[e], driver_rngs[e]
    for k in range(frames):
        action = actions[e] if k == 0 else -1
        frame(cfg, road, ids, veh, ego_state, traffic, rates, rng, drivers, driver_rng, scratch, episode, e, action)
    end_decision(cfg, weights, ids, veh, ego_state, episode, scales, e, actions[e], si, normalised, rewards)


@njit(cache=True, nogil=True)
def decide(
    cfg,
    weights,
    road,
    ids,
    veh,
    ego_state,
    traffic,
    rates,
    rngs,
    drivers,
    driver_rngs,
    scratch,
    episode,
    scales,
    actions,
    active,
    frames: int,
    si,
    normalised,
    rewards,
    shield,
    queue,
) -> None:
    """One decision of every active env that this call takes from ``queue`` (``queue[0]``: the next env, claimed
    by an atomic addition). Without the GIL: :mod:`.threads` runs this call on several threads at once, which
    take the envs one at a time as they come free, each env's rows written by one only.

    :param shield: None, or the shield's (predictor parameters, ego scratch, buffers, scores, stale flags): each
        env's action then passes :func:`.shield.shield_env` first (replaced in ``actions`` when unsafe). In the
        same call, not a call of its own before: a pool thread that wakes takes ~0.2-0.5 ms to start on this
        machine, which a shield call (~20 us an env) paid once more every step. (None compiles a decision
        without the shield: Numba prunes the branch.)
    """
    while True:
        e = take(queue)
        if e >= actions.shape[0]:
            break
        if active[e]:
            if shield is not None:
                shield_env(
                    cfg, road, ids, shield[0], veh, ego_state, shield[1], shield[2], shield[3], shield[4], actions, e
                )
            decide_env(
                cfg,
                weights,
                road,
                ids,
                veh,
                ego_state,
                traffic,
                rates,
                rngs,
                drivers,
                driver_rngs,
                scratch,
                episode,
                scales,
                actions,
                frames,
                si,
                normalised,
                rewards,
                e,
            )


@njit(cache=True)
def observe_all(cfg, ids, veh, ego_state, scales, envs, si, normalised) -> None:
    """The observation of the listed envs (after a reset)."""
    for e in envs:
        observe(cfg, ids, veh, ego_state, scales, e, si, normalised)


def reward_weights(config: dict) -> np.ndarray:
    """The reward weights vector of a (validated) config."""
    w = np.zeros(W_LANE_WIDTH + 1)
    w[W_ALPHA], w[W_BETA] = config["comfort_lateral_weight"], config["comfort_longitudinal_weight"]
    w[W_TIME], w[W_LANE], w[W_SPEED] = config["time_weight"], config["lane_weight"], config["speed_weight"]
    w[W_COLLISION] = config["collision_reward"]
    w[W_NEAR_DISTANCE], w[W_NEAR_WEIGHT] = config["near_collision_distance"], config["near_collision_weight"]
    w[W_DESIRED_SPEED] = config["ego_desired_speed"]
    w[W_POLICY_DT] = 1.0 / config["policy_frequency"]
    w[W_LANE_WIDTH] = config["lane_width"]
    return w
