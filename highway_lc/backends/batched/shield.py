"""Compiled safety shield: :class:`~highway_lc.policies.shield.TrajectoryPredictor` (and, in the worst-case
mode, :class:`~highway_lc.policies.worst_case.WorstCasePredictor`) and the replacement rule of
:class:`~highway_lc.policies.shield.SafetyShield`, for every env of a batch at once.

The prediction is the object model's, step for step: the ego's plan after each command is the batched
ego's own :func:`~highway_lc.backends.batched.ego.command` run on a scratch copy of its lateral state
(mode, plan, longitudinal command), one rollout per distinct (plan, chosen leader), the ego's lateral
step the compiled ``lateral.time_scaled_step`` the batched ego uses, the traffic within ``window`` in the
lanes up to the ramp lane driving IDM behind its nearest leader in its lane band (the ego's leader: its
physical corridor), footprints from the object model's own ``box_half_extents`` /
``footprint_half_extents`` (compiled), margin, lateral margin and the TTC term at the horizon's end. The
worst-case mode's checks (safe exit, leader now, follower at the overlap's onset) run along the same
rollout, step by step, with the object model's ``rss_distance`` and ``accelerating_from_now`` compiled.

Buffers (no allocation in the kernels): ``fbuf[e, k, F_*]`` holds the predicted traffic of env ``e`` in
``road.vehicles`` order (``sel[e, k]`` its slot), ``keys[e, a]`` each action's plan, chosen leader and score
(to share rollouts), ``ego_scratch`` the scratch lateral state the commands are tried on, ``hardest[e]`` the
hardest braking of env ``e``'s traffic (``worst_case.hardest_braking``: its level's brake checks, if deeper).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from highway_lc.backends.batched.atomics import take
from highway_lc.backends.batched.ego import _time_scaled_step, command
from highway_lc.backends.batched.geometry import inlined_kernel, kernel, kernel_calling, local_coordinates, position
from highway_lc.backends.batched.state import (
    C_ACC,
    C_BRAKE,
    C_EGO_SPEED,
    C_LANE_WIDTH,
    C_SPEED_LIMIT,
    C_TAN_MAX_HEADING,
    CHANGING,
    TRAFFIC,
)
from highway_lc.policies import shield as object_shield
from highway_lc.policies import worst_case as object_worst_case
from highway_lc.vehicle.ego import ABORT, KEEP, idm_acceleration
from highway_lc.vehicle.neighbours import PHYSICAL_CORRIDOR

#: Columns of the shield's traffic buffer: initial x, y, longitudinal and lateral speed, target-lane
#: centre, desired speed; the rollout's x, y, speed; this step's acceleration, lateral-motion flag; its
#: maximum acceleration; the worst case's lateral occupancy (low, high), overlap flag, hardest braking and
#: leader-now score (the same for the whole plan).
F_X0, F_Y0, F_V0, F_VY, F_GOAL, F_DESIRED, F_X, F_Y, F_V, F_ACC, F_MOVING, F_A_MAX = range(12)
F_LOW, F_HIGH, F_OVERLAP, F_HARDEST, F_LEADER_NOW = range(12, 17)
F_SIZE = 17
#: Columns of the per-action keys: the plan (t0, duration, c0..c5), the chosen leader, the score.
K_PLAN, K_CHOSEN, K_SCORE = 0, 8, 9
K_SIZE = 10
# Indices of the predictor's parameter vector; the worst case's (P_WORST_CASE 0: the model mode) after them.
P_STEPS, P_DT, P_WINDOW, P_MARGIN, P_LATERAL_MARGIN, P_MIN_TTC, P_Y_MAX, P_LANE_MARGIN = range(8)
P_WORST_CASE, P_REACTION, P_EGO_RESPONSE, P_FOLLOWER_BRAKING, P_LATERAL_SPEED, P_MAX_HEADING = range(8, 14)
P_SIZE = 14
ACTIONS = 6

#: The object model's functions, compiled (one source for both backends).
_idm = kernel(idm_acceleration)
_box_half_extents = kernel(object_shield.box_half_extents)
_footprint_half_extents = kernel_calling(object_shield.footprint_half_extents, box_half_extents=_box_half_extents)
_rss_distance = kernel(object_worst_case.rss_distance)
_accelerating_from_now = kernel(object_worst_case.accelerating_from_now)


def predictor_parameters(predictor: object_shield.TrajectoryPredictor, y_max: float, max_heading: float) -> np.ndarray:
    """The kernels' parameter vector of a :class:`~highway_lc.policies.shield.TrajectoryPredictor` (a
    :class:`~highway_lc.policies.worst_case.WorstCasePredictor`: the worst-case mode).

    :param predictor: the predictor whose settings to use
    :param y_max: traffic is predicted below this lateral position (the ramp lane's far edge) [m]
    :param max_heading: the config's ``max_heading``, a changing neighbour's heading bound [rad]
    """
    p = np.zeros(P_SIZE)
    p[P_STEPS] = int(round(predictor.horizon / predictor.dt))
    p[P_DT], p[P_WINDOW], p[P_MARGIN] = predictor.dt, predictor.window, predictor.margin
    p[P_LATERAL_MARGIN], p[P_MIN_TTC] = predictor.lateral_margin, predictor.min_ttc
    p[P_Y_MAX], p[P_LANE_MARGIN] = y_max, object_shield.LANE_MARGIN
    if isinstance(predictor, object_worst_case.WorstCasePredictor):
        p[P_WORST_CASE], p[P_REACTION], p[P_EGO_RESPONSE] = 1.0, predictor.reaction_delay, predictor.ego_response
        p[P_FOLLOWER_BRAKING] = predictor.follower_braking or 0.0  # 0: each follower's own b_max
        p[P_LATERAL_SPEED], p[P_MAX_HEADING] = predictor.lateral_speed, max_heading
    return p


@kernel
def _select_traffic(cfg, road, params, veh, e: int, q: int, fbuf, sel, hardest) -> int:
    """``TrajectoryPredictor._traffic_state``: the predicted traffic of env ``e`` into ``fbuf[e]``; its count."""
    kind_lane, p = road[0], road[1]
    x, y, heading, speed, target_speed, target_lane, order, count = (
        veh[0],
        veh[1],
        veh[2],
        veh[3],
        veh[4],
        veh[14],
        veh[21],
        veh[22],
    )
    n = 0
    for a in range(count[e]):
        i = order[e, a]
        if i == q or not abs(x[e, i] - x[e, q]) < params[P_WINDOW] or not y[e, i] < params[P_Y_MAX]:
            continue
        sel[e, n] = i
        fbuf[e, n, F_X0], fbuf[e, n, F_Y0] = x[e, i], y[e, i]
        fbuf[e, n, F_V0] = max(speed[e, i] * math.cos(heading[e, i]), 0.0)
        fbuf[e, n, F_VY] = speed[e, i] * math.sin(heading[e, i])
        # A lane-changing vehicle stops moving laterally at its target lane's centre (level with it).
        k = target_lane[e, i]
        s, _ = local_coordinates(kind_lane, p, k, x[e, i], y[e, i])
        fbuf[e, n, F_GOAL] = position(kind_lane, p, k, s, 0.0)[1]
        fbuf[e, n, F_DESIRED] = target_speed[e, i]
        fbuf[e, n, F_A_MAX] = veh[25][e, i]  # its own COMFORT_ACC_MAX (the IDM spread's, if any)
        fbuf[e, n, F_HARDEST] = hardest[e] if veh[15][e, i] == TRAFFIC else cfg[C_BRAKE]  # no brake checks
        n += 1
    return n


@inlined_kernel
def _overlaps(ey: float, ego_hy: float, lateral_margin: float, low: float, high: float) -> bool:
    """Whether the ego's lateral extent (centre ``ey``, half width ``ego_hy``, plus the margin) overlaps [low, high]."""
    return ey + ego_hy + lateral_margin > low and ey - ego_hy - lateral_margin < high


@kernel
def _start_worst_case(cfg, params, veh, e: int, q: int, n: int, fbuf) -> None:
    """``WorstCasePredictor._worst_case``'s lateral occupancy of each predicted vehicle (``F_LOW``, ``F_HIGH``:
    a changing one anywhere between its lane and its target lane, at the heading bound), whether the ego's
    footprint overlaps it now (``F_OVERLAP``: an overlap that begins during the plan is an onset), and its
    leader-now score (``F_LEADER_NOW``: read at an onset; inf for a vehicle not ahead now)."""
    margin, lateral_margin = params[P_MARGIN], params[P_LATERAL_MARGIN]
    _, hy_changing = _box_half_extents(params[P_MAX_HEADING])
    ex, ey, ev = veh[0][e, q], veh[1][e, q], veh[3][e, q]
    ego_hx, ego_hy = _box_half_extents(veh[2][e, q])
    for k in range(n):
        y0, goal = fbuf[e, k, F_Y0], fbuf[e, k, F_GOAL]
        changing = abs(fbuf[e, k, F_VY]) > params[P_LATERAL_SPEED] or abs(goal - y0) > 0.5
        half_width = hy_changing if changing else object_shield.WIDTH / 2
        low = (min(y0, goal) if changing else y0) - half_width
        high = (max(y0, goal) if changing else y0) + half_width
        fbuf[e, k, F_LOW], fbuf[e, k, F_HIGH] = low, high
        fbuf[e, k, F_OVERLAP] = 1.0 if _overlaps(ey, ego_hy, lateral_margin, low, high) else 0.0
        # A leader now must be far enough now for the ego to stop behind it if both brake hardest from now.
        x0, hardest = fbuf[e, k, F_X0], fbuf[e, k, F_HARDEST]
        need = margin + _rss_distance(ev, fbuf[e, k, F_V0], params[P_EGO_RESPONSE], cfg[C_ACC], cfg[C_BRAKE], hardest)
        fbuf[e, k, F_LEADER_NOW] = x0 - ex - ego_hx - object_shield.LENGTH / 2 - need if x0 > ex else np.inf


@kernel
def _worst_case_step(cfg, params, veh, e: int, q: int, n: int, fbuf, t, ex, ey, ev, ego_hx, ego_hy) -> float:
    """The worst case's checks at one step of the rollout (the ego at ``ex``, ``ey``, ``ev``, its box's half
    extents ``ego_hx``, ``ego_hy``, ``t`` s into the plan): the smallest of (gap - needed gap), inf if none."""
    margin, lateral_margin = params[P_MARGIN], params[P_LATERAL_MARGIN]
    a_ego, b_ego, response = cfg[C_ACC], cfg[C_BRAKE], params[P_EGO_RESPONSE]
    half_lengths = ego_hx + object_shield.LENGTH / 2
    worst = np.inf
    for k in range(n):
        overlap = _overlaps(ey, ego_hy, lateral_margin, fbuf[e, k, F_LOW], fbuf[e, k, F_HIGH])
        onset = overlap and fbuf[e, k, F_OVERLAP] == 0.0
        fbuf[e, k, F_OVERLAP] = 1.0 if overlap else 0.0
        x, hardest = fbuf[e, k, F_X], fbuf[e, k, F_HARDEST]
        ahead = x > ex
        if overlap and ahead:  # the safe exit behind it, if it brakes hardest now
            need = margin + _rss_distance(ev, fbuf[e, k, F_V], response, a_ego, b_ego, hardest)
            worst = min(worst, x - ex - half_lengths - need)
        if onset:  # a leader now: far enough now (inf for one behind now)
            worst = min(worst, fbuf[e, k, F_LEADER_NOW])
        x0, v0, a_max = fbuf[e, k, F_X0], fbuf[e, k, F_V0], fbuf[e, k, F_A_MAX]
        if onset and not ahead:  # a follower, at its most forward reachable state, then reacting
            x_high, v_high = _accelerating_from_now(x0, v0, a_max, max(cfg[C_SPEED_LIMIT], 0.0), t)
            braking = params[P_FOLLOWER_BRAKING] if params[P_FOLLOWER_BRAKING] > 0 else cfg[C_BRAKE]
            need = margin + _rss_distance(v_high, ev, params[P_REACTION], a_max, braking, b_ego)
            worst = min(worst, ex - x_high - half_lengths - need)
    return worst


@kernel
def _rollout(cfg, params, veh, ego_state, ego_plan, e: int, q: int, chosen: int, n: int, fbuf) -> float:
    """``TrajectoryPredictor._rollout`` (with ``WorstCasePredictor``'s checks in that mode): the clearance score
    of one (plan, chosen leader)."""
    dt, steps = params[P_DT], int(params[P_STEPS])
    margin, lateral_margin, min_ttc = params[P_MARGIN], params[P_LATERAL_MARGIN], params[P_MIN_TTC]
    a_max, b_max, ego_desired = cfg[C_ACC], cfg[C_BRAKE], cfg[C_EGO_SPEED]
    lane_band = cfg[C_LANE_WIDTH] / 2 + params[P_LANE_MARGIN]
    worst_case = params[P_WORST_CASE] > 0
    for k in range(n):
        fbuf[e, k, F_X], fbuf[e, k, F_Y], fbuf[e, k, F_V] = fbuf[e, k, F_X0], fbuf[e, k, F_Y0], fbuf[e, k, F_V0]
    if worst_case:
        _start_worst_case(cfg, params, veh, e, q, n, fbuf)
    clock, evy, eay = ego_state[1][e], veh[12][e, q], ego_state[6][e]
    ex, ev = veh[0][e, q], veh[3][e, q]
    c0, c1, c2, c3, c4, c5 = (
        ego_plan[e, 2],
        ego_plan[e, 3],
        ego_plan[e, 4],
        ego_plan[e, 5],
        ego_plan[e, 6],
        ego_plan[e, 7],
    )
    t0, duration = ego_plan[e, 0], ego_plan[e, 1]
    worst = np.inf
    for step in range(steps):
        clock, ey, evy, eay, _, eheading = _time_scaled_step(
            c0, c1, c2, c3, c4, c5, t0, duration, clock, ev, dt, cfg[C_TAN_MAX_HEADING], evy, eay
        )
        # Lateral motion of traffic: constant lateral speed until the target lane centre.
        for k in range(n):
            y, vy, goal = fbuf[e, k, F_Y], fbuf[e, k, F_VY], fbuf[e, k, F_GOAL]
            y_new = y + vy * dt
            moving = False
            if vy > 0:
                moving, fbuf[e, k, F_Y] = y_new < goal, min(y_new, goal)
            elif vy < 0:
                moving, fbuf[e, k, F_Y] = y_new > goal, max(y_new, goal)
            fbuf[e, k, F_MOVING] = 1.0 if moving else 0.0
        # Longitudinal: IDM of each vehicle behind its nearest leader (the ego, row n, included). The
        # first of equal gaps wins, as numpy's argmin; without a leader the object model's row reads
        # entry 0 as its front speed with a 1e9 m gap.
        ego_gap, ego_front_v = np.inf, 0.0
        for i in range(n + 1):
            xi = ex if i == n else fbuf[e, i, F_X]
            yi = ey if i == n else fbuf[e, i, F_Y]
            band = PHYSICAL_CORRIDOR if i == n else lane_band
            gap, lead = np.inf, 0
            for j in range(n + 1):
                xj = ex if j == n else fbuf[e, j, F_X]
                yj = ey if j == n else fbuf[e, j, F_Y]
                dx = xj - xi
                if dx > 0 and abs(yj - yi) < band and dx < gap:
                    gap, lead = dx, j
            front_v = ev if lead == n else fbuf[e, lead, F_V]
            if i == n:
                ego_gap, ego_front_v = gap, front_v
                continue
            v, a_i = fbuf[e, i, F_V], fbuf[e, i, F_A_MAX]
            acc = _idm(v, fbuf[e, i, F_DESIRED], gap if gap < np.inf else 1e9, front_v, a_i, b_max)
            fbuf[e, i, F_ACC] = min(max(acc, -b_max), a_i)
        # The ego: modified IDM, chosen leader and physical leader.
        acc_ego = _idm(ev, ego_desired, None, 0.0, a_max, b_max)
        if chosen >= 0:
            chosen_gap = max(fbuf[e, chosen, F_X] - ex, 1e-3)
            acc_ego = min(acc_ego, _idm(ev, ego_desired, chosen_gap, fbuf[e, chosen, F_V], a_max, b_max))
        if ego_gap < np.inf:
            acc_ego = min(acc_ego, _idm(ev, ego_desired, ego_gap, ego_front_v, a_max, b_max))
        acc_ego = min(max(acc_ego, -b_max), a_max)
        for k in range(n):
            fbuf[e, k, F_X] = fbuf[e, k, F_X] + fbuf[e, k, F_V] * dt
            fbuf[e, k, F_V] = max(fbuf[e, k, F_V] + fbuf[e, k, F_ACC] * dt, 0.0)
        ex += ev * dt
        ev = max(ev + acc_ego * dt, 0.0)
        # Clearance to vehicles whose footprint the ego's overlaps laterally; at the horizon's end, their TTC.
        ego_hx, ego_hy = _box_half_extents(eheading)
        if worst_case:
            worst = min(
                worst, _worst_case_step(cfg, params, veh, e, q, n, fbuf, dt * (step + 1), ex, ey, ev, ego_hx, ego_hy)
            )
        for k in range(n):
            v = fbuf[e, k, F_V]
            hx, hy = _footprint_half_extents(v, fbuf[e, k, F_VY] if fbuf[e, k, F_MOVING] > 0 else 0.0)
            if not abs(fbuf[e, k, F_Y] - ey) < ego_hy + hy + lateral_margin:
                continue
            dx = fbuf[e, k, F_X] - ex
            bumper = abs(dx) - ego_hx - hx
            worst = min(worst, bumper - margin)
            if step == steps - 1:
                closing = ev - v if dx > 0 else v - ev
                if closing > 0:
                    worst = min(worst, (bumper / closing - min_ttc) * closing)
    return worst


@kernel
def _plan_of(cfg, road, ids, veh, ego_state, ego_scratch, e: int, action: int, n: int, sel, keys) -> int:
    """The ego's plan after ``action`` (its own command logic, on the scratch copy: ``ego_scratch``'s plan is what it
    will do) into ``keys[e, action]``; the row of its chosen leader in the predicted traffic (-1: none)."""
    target_lane = veh[14]
    q, surroundings = ego_state[0][e], ego_state[12]
    mode, plan, longitudinal_command = ego_state[2], ego_state[4], ego_state[5]
    scratch_mode, scratch_plan, scratch_command = ego_scratch[2], ego_scratch[4], ego_scratch[5]
    lateral, longitudinal = action // 2, action % 2
    own_target_lane = target_lane[e, q]
    scratch_mode[e], scratch_command[e] = mode[e], longitudinal_command[e]
    for c in range(8):
        scratch_plan[e, c] = plan[e, c]
    command(cfg, road, ids, veh, ego_scratch, e, lateral, longitudinal)
    target_lane[e, q] = own_target_lane  # (the command also syncs the ego's lane index: undone)
    leader = surroundings[e, 0] if longitudinal == 0 else surroundings[e, 1]
    chosen = -1
    for k in range(n):
        if sel[e, k] == leader:
            chosen = k
    for c in range(8):
        keys[e, action, K_PLAN + c] = scratch_plan[e, c]
    keys[e, action, K_CHOSEN] = chosen
    return chosen


@kernel
def clearances(cfg, road, ids, params, veh, ego_state, ego_scratch, e: int, fbuf, sel, keys, hardest, scores) -> None:
    """``TrajectoryPredictor.clearances`` of env ``e`` into ``scores[e]``."""
    q, scratch_plan = ego_state[0][e], ego_scratch[4]
    n = _select_traffic(cfg, road, params, veh, e, q, fbuf, sel, hardest)
    for action in range(ACTIONS):
        chosen = _plan_of(cfg, road, ids, veh, ego_state, ego_scratch, e, action, n, sel, keys)
        # Actions that lead to the same plan and leader (e.g. keep and abort when idle) share a rollout.
        shared = -1
        for b in range(action):
            same = keys[e, b, K_CHOSEN] == chosen
            for c in range(8):
                same = same and keys[e, b, K_PLAN + c] == keys[e, action, K_PLAN + c]
            if same:
                shared = b
                break
        if shared >= 0:
            keys[e, action, K_SCORE] = keys[e, shared, K_SCORE]
        else:
            keys[e, action, K_SCORE] = _rollout(cfg, params, veh, ego_state, scratch_plan, e, q, chosen, n, fbuf)
        scores[e, action] = keys[e, action, K_SCORE]


@kernel
def _score_of(cfg, road, ids, params, veh, ego_state, ego_scratch, e: int, action: int, fbuf, sel, keys, hardest):
    """The score ``clearances`` gives ``action`` alone: the same traffic, plan, leader and rollout, so the same bits."""
    q = ego_state[0][e]
    n = _select_traffic(cfg, road, params, veh, e, q, fbuf, sel, hardest)
    chosen = _plan_of(cfg, road, ids, veh, ego_state, ego_scratch, e, action, n, sel, keys)
    return _rollout(cfg, params, veh, ego_state, ego_scratch[4], e, q, chosen, n, fbuf)


@kernel
def replacement(veh, ego_state, scores, e: int, proposed: int) -> int:
    """``SafetyShield.replacement``: ``proposed`` if it is safe, else the rule's safe action."""
    x = veh[0]
    q, mode, surroundings = ego_state[0][e], ego_state[2], ego_state[12]
    best, safe_count = 0, 0
    for a in range(ACTIONS):
        if scores[e, a] > scores[e, best]:
            best = a
        if scores[e, a] >= 0.0:
            safe_count += 1
    if scores[e, proposed] >= 0.0 or (safe_count == 0 and proposed == best):
        return proposed
    if safe_count == 0:
        return best  # the least catastrophic action is the only one the masks allow
    lateral = ABORT if mode[e] == CHANGING else KEEP
    current, target = surroundings[e, 0], surroundings[e, 1]
    current_gap = x[e, current] - x[e, q] if current >= 0 else np.inf
    target_gap = x[e, target] - x[e, q] if target >= 0 else np.inf
    closer = 1 if target_gap < current_gap else 0  # follow the closer leader: the more cautious speed
    for longitudinal in (closer, 1 - closer):
        if scores[e, 2 * lateral + longitudinal] >= 0.0:
            return 2 * lateral + longitudinal
    best = -1
    for a in range(ACTIONS):
        if scores[e, a] >= 0.0 and (best < 0 or scores[e, a] > scores[e, best]):
            best = a
    return best


@kernel
def shield_env(cfg, road, ids, params, veh, ego_state, ego_scratch, buffers, scores, stale, actions, e: int) -> None:
    """Env ``e``'s scores if stale; then, for ``actions[e] >= 0``, its replacement in place."""
    fbuf, sel, keys, hardest = buffers
    if stale[e] and actions[e] >= 0:
        # A safe proposal is executed as it is (``replacement``), so the other actions are scored only when it is
        # not: a training step's shield then runs one rollout, not one per distinct plan. The scores stay stale, and
        # ``BatchSimulator.shield_scores`` (the masks) scores every action when asked.
        if _score_of(cfg, road, ids, params, veh, ego_state, ego_scratch, e, actions[e], fbuf, sel, keys, hardest) >= 0:
            return
    if stale[e]:
        clearances(cfg, road, ids, params, veh, ego_state, ego_scratch, e, fbuf, sel, keys, hardest, scores)
        stale[e] = False
    if actions[e] >= 0:
        actions[e] = replacement(veh, ego_state, scores, e, actions[e])


@njit(cache=True, nogil=True)
def shield_all(cfg, road, ids, params, veh, ego_state, ego_scratch, buffers, scores, stale, actions, queue) -> None:
    """:func:`shield_env` of every env this call takes from ``queue`` (``actions[e] = -1``: scores only). Without
    the GIL: a parallel batch runs this call on several threads at once (:mod:`.threads`), which take the envs one
    at a time, each env writing only its own rows."""
    while True:
        e = take(queue)
        if e >= actions.shape[0]:
            break
        shield_env(cfg, road, ids, params, veh, ego_state, ego_scratch, buffers, scores, stale, actions, e)
