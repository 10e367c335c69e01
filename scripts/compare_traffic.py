"""The two backends' traffic around a lane-keeping ego: density and speed near it, and the inflows.

    python scripts/compare_traffic.py --seeds 4 --seconds 60

Same seeds, same initial scene on both backends (the ego keeps its lane, action 0). Every 0.5 s it
records the main-road vehicles within 150 m of the ego: their density (veh/km/lane) and mean speed,
averaged over 20 s windows and the seeds. Then the inflows: Poisson arrivals drawn and vehicles
inserted (highway-env backend), vehicles SUMO inserted and those still waiting for a gap at the
upstream end of their lane (SUMO backend).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import highway_lc  # noqa: F401  (registers the ids)
from highway_lc.registration import env_id_for

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--seeds", type=int, default=4, help="episodes per backend (seeds SEED..SEED+N-1)")
parser.add_argument("--seed", type=int, default=2000, help="first seed")
parser.add_argument("--seconds", type=float, default=60.0, help="simulated time per episode (it stops earlier at the exit)")
parser.add_argument("--radius", type=float, default=150.0, help="distance ahead and behind the ego that counts as near [m]")
args = parser.parse_args()

WINDOW = 20.0  # s
print("| backend | window (s) | density near the ego (veh/km/lane) | mean speed near the ego (m/s) | samples |")
print("|---|---|---:|---:|---:|")
inflows = {}
for backend in ("highway-env", "sumo"):
    samples = []  # (time, density, mean speed)
    inflow = {"arrivals drawn": 0, "inserted": 0, "waiting at the end": 0}
    for seed in range(args.seed, args.seed + args.seeds):
        env = gym.make(env_id_for(backend), config={"duration": args.seconds})
        env.reset(seed=seed)
        road_env = env.unwrapped
        geometry, ego = road_env.geometry, road_env.vehicle
        step_seconds = 1.0 / road_env.config["policy_frequency"]
        done, t = False, 0.0
        while not done and t < args.seconds:
            near = [
                v for v in road_env.road.vehicles
                if v is not ego and abs(v.position[0] - ego.position[0]) < args.radius and v.lane_index[2] <= geometry.target_lane
            ]
            density = len(near) / (2 * args.radius / 1000 * geometry.lanes_count)
            samples.append((t, density, np.mean([v.speed for v in near]) if near else np.nan))
            _, _, terminated, truncated, _ = env.step(0)
            done, t = terminated or truncated, t + step_seconds
        if backend == "sumo":
            inflow["inserted"] += road_env.simulation.arrivals_inserted
            inflow["waiting at the end"] += road_env.simulation.arrivals_waiting()
        else:
            inflow["arrivals drawn"] += sum(road_env.traffic.stats.arrivals.values())
            inflow["inserted"] += sum(road_env.traffic.stats.inserted.values())
        env.close()
    data = np.array(samples)
    for start in np.arange(0.0, args.seconds, WINDOW):
        rows = data[(data[:, 0] >= start) & (data[:, 0] < start + WINDOW)]
        if len(rows):
            print(f"| {backend} | {start:.0f}-{min(start + WINDOW, args.seconds):.0f} | {rows[:, 1].mean():.1f} | {np.nanmean(rows[:, 2]):.1f} | {len(rows)} |")
    inflows[backend] = inflow

print()
print(f"Inflows over the {args.seeds} episodes:")
for backend, inflow in inflows.items():
    shown = {k: v for k, v in inflow.items() if not (backend == "sumo" and k == "arrivals drawn") and not (backend == "highway-env" and k == "waiting at the end")}
    print(f"- {backend}: " + ", ".join(f"{k} {v}" for k, v in shown.items()))
