"""The stress perturbations (config keys of ``STRESS_KEYS``): each changes the traffic or the ego as its key says,
on both roads, and at its default changes nothing."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import highway_lc  # noqa: F401  (registers the envs)
from highway_lc import config as schema
from highway_lc.envs.backend_config import validate_overrides
from highway_lc.envs.wrappers import NOISE_SCALE, ActionDelay, ObservationNoise
from highway_lc.experiments.env_factory import make_env
from highway_lc.road.perturbations import DriverPerturbation

#: fast_simulation: the fast road (the default) and highway-env's own road, whose episodes cost ~10x more.
ROADS = [
    True,
    pytest.param(
        False,
        marks=pytest.mark.slow(
            reason="highway-env's own road (fast_simulation: false), about 30 s an episode; the perturbations hook "
            "into TrafficVehicle.clip_actions, which both roads call, and the fast road's variants run by default"
        ),
    ),
]


def observations(config: dict, seed: int = 3, steps: int = 6, action: int = 0) -> np.ndarray:
    env = make_env("highway-env", config)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(action)
        out.append(obs)
        if terminated or truncated:
            break
    env.close()
    return np.array(out)


def lone_vehicle(config: dict, speed: float = 28.0):
    """An env whose road holds the ego and one traffic vehicle far ahead of it (no inflow), and that vehicle."""
    env = gym.make("highway_lc:exit-lane-change-v0", config={"upstream_flow": 0, "onramp_flow": 0, **config})
    env.reset(seed=0)
    base = env.unwrapped
    base.clear_traffic()
    vehicle = base.add_vehicle(0, 150.0, speed, target_speed=speed)
    return base, vehicle


def simulate(base, vehicle, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(commanded, applied) accelerations of ``vehicle`` over ``steps`` simulation steps."""
    dt = 1.0 / base.config["simulation_frequency"]
    commanded, applied = [], []
    for _ in range(steps):
        base.road.act()
        base.road.step(dt)
        commanded.append(vehicle.commanded_acceleration)
        applied.append(vehicle.action["acceleration"])
    return np.array(commanded), np.array(applied)


@pytest.mark.parametrize("fast", ROADS)
def test_defaults_reproduce_the_nominal_episode(fast):
    nominal = observations({"fast_simulation": fast})
    defaults = {name: key.default for name, key in schema.STRESS_KEYS.items()}
    # A brake check's depth and duration without a rate, like every default, change nothing.
    level0 = {**defaults, "brake_check_decel": 9.0, "brake_check_duration": 3.0, "fast_simulation": fast}
    np.testing.assert_array_equal(observations(level0), nominal)


@pytest.mark.parametrize("fast", ROADS)
@pytest.mark.parametrize(
    "key, value", [("traffic_reaction_delay", 0.6), ("brake_check_rate", 0.1), ("idm_spread", 0.3)]
)
def test_each_perturbation_changes_the_episode_deterministically(fast, key, value):
    config = {"fast_simulation": fast, key: value}
    perturbed = observations(config)
    assert not np.array_equal(perturbed, observations({"fast_simulation": fast}))
    np.testing.assert_array_equal(perturbed, observations(config))  # the same seed, the same episode


@pytest.mark.parametrize("fast", ROADS)
def test_reaction_delay_applies_the_command_of_delay_steps_ago(fast):
    base, vehicle = lone_vehicle({"fast_simulation": fast, "traffic_reaction_delay": 0.6}, speed=20.0)
    vehicle.target_speed = 30.0  # it accelerates, ever less: a command that changes every step
    commanded, applied = simulate(base, vehicle, 40)
    k = 6  # 0.6 s at 10 Hz
    assert np.ptp(commanded) > 0.1
    np.testing.assert_allclose(applied[k:], commanded[:-k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(applied[:k], commanded[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("fast", ROADS)
def test_brake_checks_brake_at_least_their_depth_for_their_duration(fast):
    config = {"fast_simulation": fast, "brake_check_rate": 0.2, "brake_check_decel": 6.0, "brake_check_duration": 1.5}
    base, vehicle = lone_vehicle(config)
    _, applied = simulate(base, vehicle, 150)
    checks = vehicle.perturbation.brake_checks
    assert checks >= 1
    braking = applied <= -6.0 + 1e-12
    # Maximal runs of braking steps: each is one check of 15 steps, or back-to-back checks (the last may be cut).
    edges = np.flatnonzero(np.diff(np.r_[0, braking.astype(int), 0]))
    runs = edges[1::2] - edges[::2]
    assert all(run % 15 == 0 for run in runs[:-1]) and runs[-1] <= 15 * checks
    assert braking.sum() > 15 * (checks - 1)
    assert (applied[~braking] > -4.5 - 1e-9).all()  # otherwise IDM's own, within the braking limit


def test_nominal_traffic_has_no_perturbation_and_spread_varies_idm_parameters():
    base, vehicle = lone_vehicle({})
    assert vehicle.perturbation is None and vehicle.POLITENESS == 0.0 and vehicle.TIME_WANTED == 1.5
    env = make_env("highway-env", {"idm_spread": 0.3, "traffic_politeness": 0.5})
    env.reset(seed=1)
    traffic = [v for v in env.unwrapped.road.vehicles if v is not env.unwrapped.vehicle]
    headways = {v.TIME_WANTED for v in traffic}
    assert len(headways) == len(traffic) > 10 and {v.POLITENESS for v in traffic} == {0.5}


def test_driver_perturbation_delay_fifo():
    driver = DriverPerturbation(2, 0.0, 6.0, 15, np.random.default_rng(0))
    assert [driver.apply(a) for a in (1.0, 2.0, 3.0, 4.0)] == [1.0, 1.0, 1.0, 2.0]


def test_observation_noise_is_seeded_and_scaled():
    env = make_env("highway-env", {"observation_noise": 1.0})
    assert isinstance(env, ObservationNoise)
    first, _ = env.reset(seed=5)
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(first, again)
    clean = make_env("highway-env", {})
    truth, _ = clean.reset(seed=5)
    normalised = (first - truth) / (NOISE_SCALE / env.unwrapped.observation_type.scales())
    unclipped = np.abs(truth) < 4.0
    assert 0.0 < np.abs(normalised[unclipped]).max() < 6.0  # a few standard deviations at most, not zero


def test_action_delay_executes_the_action_of_k_decisions_ago():
    env = make_env("highway-env", {"ego_action_delay": 2})
    assert isinstance(env, ActionDelay)
    env.reset(seed=0)
    executed = [env.step(a)[4]["action"] for a in (1, 3, 1, 0)]
    assert executed == [0, 0, 1, 3]


@pytest.mark.parametrize(
    ("backend", "key"), [("batched", "traffic_politeness"), ("sumo", "traffic_reaction_delay")]
)  # (the batched kernels run the latency, brake checks and IDM spread: tests/test_batched_drivers.py)
def test_other_backends_refuse_traffic_perturbations_in_one_line(backend, key):
    with pytest.raises(ValueError) as error:
        validate_overrides({key: 0.3}, backend)
    message = str(error.value)
    assert key in message and f"{backend} backend" in message and "\n" not in message
    validate_overrides({"brake_check_decel": 8.0}, backend)  # without a rate, nominal: accepted


def test_batched_refuses_the_ego_wrappers_too():
    with pytest.raises(ValueError, match="observation_noise"):
        validate_overrides({"observation_noise": 1.0}, "batched")
    validate_overrides({"observation_noise": 1.0, "sumo_car_follow_model": "Krauss"}, "sumo")
