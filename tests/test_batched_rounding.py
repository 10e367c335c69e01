"""The batched kernels round as the object model does (issue 13's whole-episode fidelity).

highway-env's lane keeping is unstable at crawling speed (below about 1.35 m/s at 10 Hz its lateral
offset flips sign and triples every step), so a one-ulp difference between the backends grows into
millimetres within a few seconds of a queue: in dense traffic whole episodes parted that way. So
these checks are exact. Both sides are scalar IEEE double code (the fast road's vehicles are Python
floats; Numba does not fuse multiply-adds without fastmath): no NumPy SIMD reduction is involved.
"""

from __future__ import annotations

import numpy as np
import pytest

from highway_lc.backends.batched import ego as batched_ego
from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.fidelity import compare_episode, shielded_actions
from highway_lc.backends.batched.neighbours import prepare_scene
from highway_lc.backends.batched.traffic import idm
from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.vehicle import lateral
from tests.conftest import EMPTY_ROAD


def test_traffic_idm_rounds_as_the_object_model():
    """``IDMVehicle.acceleration`` with a leader: ``a * power(ratio, 2)``, not ``a * ratio * ratio``."""
    env = ExitLaneChangeEnv(config=dict(EMPTY_ROAD))
    env.reset(seed=0)
    env.clear_traffic()
    rng = np.random.default_rng(3)
    pairs = []
    for lane in range(3):
        x = 30.0
        for _ in range(12):
            follower = env.add_vehicle(lane, x, rng.uniform(0.2, 30.0), target_speed=rng.uniform(5.0, 33.0))
            x += rng.uniform(15.0, 45.0)
            pairs.append((follower, x))
    env.step(0)  # the fast road's vehicle methods are in place after one act
    sim = BatchSimulator(1, EMPTY_ROAD)
    sim.load_scene(0, env)
    vehicles = env.road.vehicles
    slot = {id(v): int(sim.state.order[0, n]) for n, v in enumerate(vehicles)}
    prepare_scene(sim.road, sim.state.vehicles(), 0, sim.scratch)  # the IDM's inputs while the vehicles act
    compared = 0
    for follower, _ in pairs:
        front, _ = env.road.neighbour_vehicles(follower, follower.lane_index)
        if id(follower) not in slot or front is None or front is env.vehicle or id(front) not in slot:
            continue
        expected = follower.acceleration(ego_vehicle=follower, front_vehicle=front)
        got = idm(sim.cfg, sim.road, sim.state.vehicles(), sim.scratch, 0, slot[id(follower)], slot[id(front)])
        assert got == expected, (follower.speed, front.speed, got - expected)
        compared += 1
    assert compared >= 30


@pytest.mark.parametrize("seed", range(3))
def test_ego_plans_round_as_the_object_model(seed):
    """The quintic's coefficients (``T**k`` as products, not pow) and the duration search's samples
    (``np.linspace``'s) are the object model's to the last bit, for non-integer durations too."""
    rng = np.random.default_rng(seed)
    plan = np.zeros((1, 8))
    for _ in range(50):
        y0, v0, a0 = rng.uniform(-1.0, 5.0), rng.uniform(-1.5, 1.5), rng.uniform(-2.0, 2.0)
        y1 = float(rng.integers(0, 3)) * 3.75
        nominal = rng.uniform(0.5, 4.5)
        T = rng.uniform(0.5, 6.0)
        coefficients = lateral.quintic_coefficients(T, y0, v0, a0, y1)
        assert batched_ego._between(T, y0, v0, a0, y1) == coefficients
        peaks = lateral.QuinticProfile(0.0, T, coefficients).peaks()
        assert batched_ego._peaks(T, *coefficients[2:]) == peaks
        expected = lateral.plan_lateral(0.0, y0, v0, a0, y1, nominal, 3.0, 6.0)
        batched_ego.plan_lateral(plan, 0, 0.0, y0, v0, a0, y1, nominal, 3.0, 6.0)
        assert plan[0, 1] == expected.duration
        assert tuple(plan[0, 2:]) == expected.coefficients


@pytest.mark.slow(reason="a whole dense episode replayed step by step on two backends (minutes)")
def test_dense_whole_episode_stays_together_step_by_step():
    """Seed 32 at 35 veh/km/lane, inflows on, the shield's executed actions replayed without it: every
    vehicle after every simulation step (before the rounding fixes vehicle 112 parted by more than
    1e-9 m at decision 59)."""
    result = compare_episode(32, 35.0, tolerance=1e-9, actions=shielded_actions(32, 35.0))
    assert result.decisions > 100
    assert result.parted is None and result.onset is None, result


def test_first_difference_names_the_event():
    from highway_lc.backends.batched.fidelity import ONSET, _first_difference

    lane, other = ("a", "b1", 0), ("a", "b1", 1)
    a = (10.0, 0.0, 0.0, 20.0, lane, lane, False)
    assert _first_difference([a], [a]) == (None, -1, 0.0)
    assert _first_difference([a], [a, a])[0] == "count"
    assert _first_difference([a, a], [a, (*a[:5], other, False)])[:2] == ("target lane", 1)
    assert _first_difference([a], [(*a[:4], other, lane, False)])[0] == "lane"
    assert _first_difference([a], [(*a[:6], True)])[0] == "crash"
    event, vehicle, worst = _first_difference([a], [(10.0, 3 * ONSET, *a[2:])])
    assert (event, vehicle) == ("continuous", 0) and worst == pytest.approx(3 * ONSET)
    assert _first_difference([a], [(10.0, ONSET / 2, *a[2:])])[0] is None  # rounding, not yet parted


def test_fidelity_episodes_command(capsys):
    """``--episodes`` as a user runs it (short: light traffic, random actions, one seed)."""
    from highway_lc.backends.batched.fidelity import main

    main(["--episodes", "--densities", "10", "--seeds", "1", "--actions", "random"])
    out = capsys.readouterr().out
    assert "| 10 | 0 |" in out and "1 of 1 whole episodes never parted by more than 1e-06 m" in out
    with pytest.raises(SystemExit):
        main(["--episodes", "--seeds", "0"])
    assert "--seeds must be >= 1" in capsys.readouterr().err


def test_compare_episode_replays_given_actions_step_by_step():
    result = compare_episode(5, 25.0, actions=[2, 0, 4, 0, 3, 0])
    assert result.decisions == 6 and result.parted is None and result.onset is None
