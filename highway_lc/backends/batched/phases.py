"""The decision of :func:`.simulation.decide` cut into its phases, each run over every env before the next,
so a profiler can time them from Python (``benchmarks/profile_batched.py``).

The envs of a batch are independent and every phase below is a contiguous part of one env's
:func:`.simulation.frame` / :func:`.simulation.end_decision`, in the same order: running phase by phase
over the envs performs, per env, exactly the operations of :func:`.simulation.decide` in the same order,
so it ends in the same state (``tests/test_batched_profile.py`` checks it bit for bit, both being this
machine's own compiled code). Only the order *across* envs differs, which no env can see.
"""

from __future__ import annotations

from numba import njit

from highway_lc.backends.batched import collisions, drivers, ego, inflows, neighbours, simulation, traffic
from highway_lc.backends.batched.geometry import kernel
from highway_lc.backends.batched.state import EGO

#: The phases of a simulation step, in :func:`.simulation.frame`'s order (``frame_phase``'s ``phase``).
FRAME_PHASES = (
    "ego command",  # the drivers' brake checks, the ego's plan for the decision's action (first step only)
    "sort + lane membership",  # prepare_scene: x order, every item's lanes and coordinates
    "act: traffic IDM + MOBIL",  # road.act(): traffic_act (neighbour queries, MOBIL, steering, IDM)
    "act: ego",  # road.act(): the ego's controller
    "kinematics",  # road.step(): every vehicle's bicycle model and closest lane
    "collisions",  # road.step()'s pair tests (sorts by x again)
    "culling",  # traffic.step(): removal
    "inflows",  # traffic.step(): Poisson arrivals and insertions (and their drivers)
    "accounting",  # the jerk accumulator and the success flag
)
#: The phases after a decision's simulation steps (``end_phase``'s ``phase``).
END_PHASES = ("observation", "reward terms")


@kernel
def act_traffic(cfg, road, ids, veh, scratch, e: int) -> None:
    """The act phase's traffic in env ``e``: ``traffic_act`` of every traffic vehicle, in list order.

    A kernel of its own, without Numba's runtime: ``traffic_act`` is inlined where it is called
    (``geometry.inlined_kernel``), and inlined into :func:`frame_phase` (which keeps the runtime for the
    generators) every array it takes from the state's tuples would be reference-counted (6x slower).
    """
    kind, order, count = veh[15], veh[21], veh[22]
    # prepare_scene's item count is read again here from scratch[4] (sorted_count).
    n = scratch[4][e]
    for a in range(count[e]):
        i = order[e, a]
        if kind[e, i] != EGO:
            traffic.traffic_act(cfg, road, ids, veh, scratch, n, e, i)


@njit(cache=True)
def frame_phase(
    phase: int,
    cfg,
    road,
    ids,
    veh,
    ego_state,
    traffic_state,
    rates,
    rngs,
    driver_state,
    driver_rngs,
    scratch,
    episode,
    actions,
    active,
    first: bool,
) -> None:
    """Phase ``phase`` (index into :data:`FRAME_PHASES`) of one simulation step of every active env.

    :param first: the decision's first simulation step (the ego's command runs there, as in ``frame``)
    """
    kind, order, count = veh[15], veh[21], veh[22]
    dt = cfg[0]
    for e in range(actions.shape[0]):
        if not active[e]:
            continue
        if phase == 0:
            drivers.draw_brake_checks(veh, driver_state, driver_rngs[e], e)
            if first:
                simulation.begin_decision(episode, e)
                if actions[e] >= 0:
                    ego.command(cfg, road, ids, veh, ego_state, e, actions[e] // 2, actions[e] % 2)
        elif phase == 1:
            neighbours.prepare_scene(road, veh, e, scratch)
        elif phase == 2:
            act_traffic(cfg, road, ids, veh, scratch, e)
        elif phase == 3:
            # The ego acts in list order among the traffic; no traffic_act reads what ego_act writes
            # (the ego's command fields), and ego_act reads no traffic field traffic_act writes
            # (steering, acceleration, target lanes, timers): the split order gives the same result.
            ego.ego_act(cfg, ids, veh, ego_state, e)
        elif phase == 4:
            for a in range(count[e]):
                i = order[e, a]
                if kind[e, i] == EGO:
                    ego.ego_step(cfg, road, ids, veh, ego_state, e)
                else:
                    traffic.traffic_step(road, veh, driver_state, e, i, dt)
        elif phase == 5:
            collisions.collisions(veh, scratch, e, dt)
        elif phase == 6:
            inflows.remove_vehicles(cfg, road, ids, veh, traffic_state, e, ego_state[0][e])
        elif phase == 7:
            arrived = count[e]
            inflows.inflow(cfg, road, ids, veh, traffic_state, rates, rngs[e], e, ego_state[0][e])
            drivers.configure_arrivals(cfg, veh, driver_state, driver_rngs[e], e, arrived)
        else:
            simulation.account(cfg, ids, veh, ego_state, episode, e)


@njit(cache=True)
def end_phase(phase: int, cfg, weights, ids, veh, ego_state, episode, scales, actions, active, si, normalised, rewards):
    """Phase ``phase`` (index into :data:`END_PHASES`) of ``end_decision`` for every active env (the
    observation phase also advances the clock, as ``end_decision`` does first)."""
    for e in range(actions.shape[0]):
        if not active[e]:
            continue
        if phase == 0:
            episode[e, 4] += weights[9]  # E_TIME += W_POLICY_DT
            simulation.observe(cfg, ids, veh, ego_state, scales, e, si, normalised)
        else:
            simulation.reward_terms(weights, ids, veh, ego_state, episode, e, actions[e] // 2, rewards)
