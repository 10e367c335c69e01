"""The two backends' traffic around a lane-keeping ego: density and speed near it, per lane, and the inflows.

    python scripts/compare_traffic.py --seeds 4 --seconds 60

Same seeds, same initial scene on both backends (the ego keeps its lane, action 0). Every 0.5 s it
records the main-road vehicles within 150 m of the ego: their density (veh/km/lane) and mean speed,
over all lanes and per lane (lane 0 is the leftmost, the last one the exit's target lane), averaged
over 20 s windows and the seeds. Then the inflows: Poisson arrivals drawn and vehicles inserted
(highway-env backend), vehicles SUMO inserted and those still waiting for a gap at the upstream end
of their lane (SUMO backend).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import highway_lc  # noqa: F401  (registers the ids)
from highway_lc.envs.registration import env_id_for

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--seeds", type=int, default=4, help="episodes per backend (seeds SEED..SEED+N-1)")
parser.add_argument("--seed", type=int, default=2000, help="first seed")
parser.add_argument(
    "--seconds", type=float, default=60.0, help="simulated time per episode (it stops earlier at the exit)"
)
parser.add_argument(
    "--radius", type=float, default=150.0, help="distance ahead and behind the ego that counts as near [m]"
)
args = parser.parse_args()

WINDOW = 20.0  # s
lanes = None
tables, inflows = [], {}
for backend in ("highway-env", "sumo"):
    samples = []  # (time, [(lane, speed) of every vehicle near the ego])
    inflow = {}
    for seed in range(args.seed, args.seed + args.seeds):
        env = gym.make(env_id_for(backend), config={"duration": args.seconds})
        env.reset(seed=seed)
        road_env = env.unwrapped
        geometry, ego = road_env.geometry, road_env.vehicle
        lanes = geometry.lanes_count
        step_seconds = 1.0 / road_env.config["policy_frequency"]
        done, t = False, 0.0
        while not done and t < args.seconds:
            near = [
                (v.lane_index[2], v.speed)
                for v in road_env.road.vehicles
                if v is not ego
                and abs(v.position[0] - ego.position[0]) < args.radius
                and v.lane_index[2] <= geometry.target_lane
            ]
            samples.append((t, near))
            _, _, terminated, truncated, _ = env.step(0)
            done, t = terminated or truncated, t + step_seconds
        if backend == "sumo":
            counts = {
                "inserted": road_env.simulation.arrivals_inserted,
                "waiting at the road's start": road_env.simulation.arrivals_waiting(),
            }
        else:
            counts = {
                "arrivals drawn": sum(road_env.traffic.stats.arrivals.values()),
                "inserted": sum(road_env.traffic.stats.inserted.values()),
            }
        inflow = {k: inflow.get(k, 0) + v for k, v in counts.items()}
        env.close()
    inflows[backend] = inflow
    km_per_lane = 2 * args.radius / 1000
    for start in np.arange(0.0, args.seconds, WINDOW):
        window = [near for t, near in samples if start <= t < start + WINDOW]
        if not window:
            continue
        cells = [
            f"{np.mean([len(near) for near in window]) / (km_per_lane * lanes):.1f}",
            f"{np.mean([s for near in window for _, s in near]):.1f}",
        ]
        for lane in range(lanes):
            speeds = [s for near in window for i, s in near if i == lane]
            cells.append(
                f"{len(speeds) / len(window) / km_per_lane:.1f} / {np.mean(speeds) if speeds else float('nan'):.1f}"
            )
        tables.append(
            f"| {backend} | {start:.0f}-{min(start + WINDOW, args.seconds):.0f} | "
            + " | ".join(cells)
            + f" | {len(window)} |"
        )

lane_headers = " | ".join(f"lane {i}: veh/km, m/s" for i in range(lanes))
print(f"| backend | window (s) | density near the ego (veh/km/lane) | mean speed (m/s) | {lane_headers} | samples |")
print("|---|---|---:|---:|" + "---:|" * lanes + "---:|")
print("\n".join(tables))
print()
print(f"Inflows over the {args.seeds} episodes:")
for backend, inflow in inflows.items():
    print(f"- {backend}: " + ", ".join(f"{k} {v}" for k, v in inflow.items()))
