"""The traffic model: density, Poisson inflow, IDM limits, competing exit and ramp traffic."""

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

from highway_lc.road.traffic import MIN_SPACING, TrafficVehicle, equilibrium_speed

ENV_ID = "highway_lc:exit-lane-change-v0"


def test_initial_placement_density_and_spacing():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=3)
    g = env.geometry
    densities = []
    for lane_id in range(g.lanes_count):
        xs = np.sort([v.position[0] for v in env.road.vehicles if v is not env.vehicle and abs(v.position[1] - g.lane_center(lane_id)) < 0.1])
        assert np.diff(xs).min() >= MIN_SPACING - 1e-9
        densities.append(len(xs) / ((g.x_end - g.x_start) / 1000))
    assert np.mean(densities) == pytest.approx(25.0, rel=0.15)


def test_initial_speeds_respect_each_gap():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=4)
    for v in env.road.vehicles:
        if isinstance(v, TrafficVehicle):
            front, _ = env.road.neighbour_vehicles(v)
            if front is not None and front.lane_index == v.lane_index:
                gap = front.position[0] - v.position[0]
                assert v.speed <= equilibrium_speed(gap, v.target_speed) + 1e-9


def test_idm_limits_are_the_papers():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    vehicle = next(v for v in env.road.vehicles if isinstance(v, TrafficVehicle))
    assert vehicle.COMFORT_ACC_MAX == 2.5 and vehicle.ACC_MAX == 4.5
    accelerations = []
    for _ in range(20):
        env.step(0)
        accelerations += [v.action["acceleration"] for v in env.road.vehicles if isinstance(v, TrafficVehicle)]
    assert max(accelerations) <= 2.5 + 1e-9 and min(accelerations) >= -4.5 - 1e-9


def test_density_near_the_ego_stays_dense_for_a_whole_episode():
    """Density within 150 m of an ego that drives with the traffic (keep lane, follow C0), per third
    of the episode, averaged over three seeds: within 20% of the configured 25 veh/km/lane."""
    env = gym.make(ENV_ID).unwrapped
    thirds = []
    for seed in range(3):
        env.reset(seed=seed)
        samples, terminated, truncated = [], False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(0)
            samples.append(env.traffic.density_around(env.vehicle.position[0], 150.0, exclude=env.vehicle))
        assert terminated and env.vehicle.position[0] >= env.geometry.x_exit  # the whole way to the exit
        thirds.append([np.mean(part) for part in np.array_split(samples, 3)])
    for mean in np.mean(thirds, axis=0):
        assert mean == pytest.approx(25.0, rel=0.2)


def test_poisson_inflow_rates_over_a_long_run():
    """Inflow measured as vehicles actually inserted, with a fixed observer so every source stays open."""
    flow, ramp_flow, dt, steps = 900.0, 600.0, 0.1, 3000
    env = gym.make(ENV_ID, config={"traffic_density": 5.0, "upstream_flow": flow, "onramp_flow": ramp_flow}).unwrapped
    env.reset(seed=2)
    env.road.vehicles.remove(env.vehicle)
    observer = SimpleNamespace(position=np.array([150.0, 0.0]), crashed=False)
    for _ in range(steps):
        env.road.act()
        env.road.step(dt)
        env.traffic.step(dt, observer)
    stats, duration = env.traffic.stats, steps * dt
    lanes = env.geometry.lanes_count
    main = sum(stats.inserted[f"lane{i}"] for i in range(lanes))
    assert main / duration * 3600 / lanes == pytest.approx(flow, rel=0.15)
    assert stats.inserted["onramp"] / duration * 3600 == pytest.approx(ramp_flow, rel=0.2)
    assert main >= 0.95 * sum(stats.arrivals[f"lane{i}"] for i in range(lanes))


def test_exit_and_ramp_traffic_change_toward_the_target_lane():
    env = gym.make(ENV_ID, config={"exit_fraction": 1.0}).unwrapped
    env.reset(seed=5)
    g = env.geometry
    exiting = [v for v in env.road.vehicles if isinstance(v, TrafficVehicle) and v.position[0] > 0 and v.position[0] < 300 and v.lane_index[2] < g.target_lane]
    for _ in range(30):
        env.step(0)
    moved = [v for v in exiting if v in env.road.vehicles and v.lane_index[2] > 0 and v.target_lane_index[2] >= v.lane_index[2]]
    assert len(moved) > 0
    assert sum(v.position[1] for v in exiting if v in env.road.vehicles) > 0  # net motion to the right


def test_traffic_collisions_are_rare():
    env = gym.make(ENV_ID).unwrapped
    vehicle_steps = collisions = 0
    for seed in range(2):
        env.reset(seed=seed)
        for _ in range(60):
            _, _, terminated, truncated, info = env.step(1)
            vehicle_steps += info["vehicles_count"] * 5
            if terminated or truncated:
                break
        collisions += env.traffic.stats.traffic_collisions
    assert collisions / vehicle_steps < 1e-4
