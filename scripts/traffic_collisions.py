"""Traffic-traffic collisions: count them over seeded episodes and classify each by its cause.

    python scripts/traffic_collisions.py --policy keep --episodes 100 --seed 40000000 --json out.json

Runs ``--policy`` (``keep``, ``change``, ``ttc``, ``gap``, ``pretrained``; ``--shield`` wraps the env in
the safety shield) on the highway-env backend and inspects every pair of traffic vehicles that collide
(they are removed and counted in ``info["traffic_collisions"]``), one simulation step after the
contact. A vehicle is *changing* when its target lane is not its lane, or it is still yawed to its lane by
more than 0.05 rad (the end of a change, after its centre crossed the line); for each changer the script
also keeps its speed when the change began. Causes, first match:

- ``ramp merge``: a vehicle leaving the on-ramp's acceleration lane is involved;
- ``contested target``: both vehicles are changing (toward the same lane, or across each other);
- ``slow change``: the changer drives below 5 m/s (highway-env's steering yaws it far across the lane);
- ``change at speed``: the changer drives faster (MOBIL's check missed a vehicle, e.g. one beside it);
- ``rear-end``: nobody changes, same lane;
- ``other``;
- ``single vehicle``: no other crashed traffic vehicle this step (an object, e.g. the acceleration
  lane's end).

Also reported: the largest |heading| of any traffic vehicle and the number of vehicle-steps with a
negative speed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter

import numpy as np

from highway_lc.experiments.env_factory import make_env
from highway_lc.experiments.evaluation.rollouts import act
from highway_lc.policies.loading import resolve_policy

SLOW = 5.0  # m/s
#: A vehicle yawed by more than this to its lane is still finishing a change [rad].
YAWED = 0.05


def yaw(vehicle) -> float:
    """|heading - lane heading| of a vehicle [rad]."""
    lane = vehicle.lane
    return abs(float(vehicle.heading - lane.heading_at(lane.local_coordinates(vehicle.position)[0])))


def classify(a, b, geometry, change_start: dict) -> dict:
    """The cause of a collision between traffic vehicles ``a`` and ``b`` (see the module docstring)."""
    changing = [v for v in (a, b) if v.lane_index != v.target_lane_index or yaw(v) > YAWED]
    ramp = any(v.lane_index[2] == geometry.ramp_lane and v.lane_index[:2] == ("b", "c") for v in (a, b))
    if ramp and changing:
        cause = "ramp merge"
    elif len(changing) == 2:
        cause = "contested target"
    elif len(changing) == 1:
        cause = "slow change" if changing[0].speed < SLOW else "change at speed"
    elif a.lane_index == b.lane_index:
        cause = "rear-end"
    else:
        cause = "other"
    return {
        "cause": cause,
        "speeds": [round(float(v.speed), 2) for v in (a, b)],
        "yaws": [round(yaw(v), 3) for v in (a, b)],
        "lanes": [[*v.lane_index[:2], int(v.lane_index[2])] for v in (a, b)],
        "targets": [int(v.target_lane_index[2]) for v in (a, b)],
        "change_start_speed": [round(change_start[id(v)][1], 2) if id(v) in change_start else None for v in (a, b)],
        "x": round(float(a.position[0]), 1),
    }


def run(policy_spec: str, shield: bool, episodes: int, seed: int, config: dict | None = None) -> dict:
    """Episodes ``seed .. seed + episodes - 1``; the collisions, classified, and the traffic's extremes."""
    policy = resolve_policy(policy_spec)
    env = make_env(config=config, shield=shield)
    road_env = env.unwrapped
    collisions, worst_heading, negative_speed_steps, vehicle_steps, reported = [], 0.0, 0, 0, 0
    for episode_seed in range(seed, seed + episodes):
        obs, _ = env.reset(seed=episode_seed)
        change_start: dict = {}
        remove = road_env.traffic._remove

        def inspect(ego, remove=remove, change_start=change_start, episode_seed=episode_seed):
            nonlocal worst_heading, negative_speed_steps, vehicle_steps
            traffic = [v for v in road_env.road.vehicles if v is not ego]
            for v in traffic:
                if v.lane_index != v.target_lane_index:
                    change_start.setdefault(id(v), (road_env.time, float(v.speed)))
                else:
                    change_start.pop(id(v), None)
                worst_heading = max(worst_heading, yaw(v))
                negative_speed_steps += v.speed < 0
            vehicle_steps += len(traffic)
            crashed = [v for v in traffic if v.crashed]
            if crashed and not ego.crashed:
                while crashed:  # pair each with its nearest crashed neighbour
                    a = crashed.pop(0)
                    if not crashed:  # hit an object (the acceleration lane's end) or the ego
                        collisions.append(
                            {
                                "seed": episode_seed,
                                "t": round(road_env.time, 1),
                                "cause": "single vehicle",
                                "speeds": [round(float(a.speed), 2)],
                                "lanes": [[*a.lane_index[:2], int(a.lane_index[2])]],
                                "targets": [int(a.target_lane_index[2])],
                                "x": round(float(a.position[0]), 1),
                            }
                        )
                        break
                    b = min(crashed, key=lambda v: np.linalg.norm(v.position - a.position))
                    crashed.remove(b)
                    collisions.append(
                        {
                            "seed": episode_seed,
                            "t": round(road_env.time, 1),
                            **classify(a, b, road_env.geometry, change_start),
                        }
                    )
            remove(ego)

        road_env.traffic._remove = inspect
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(act(policy, obs, env))
            done = terminated or truncated
        reported += info["traffic_collisions"]
        print(f"episode {episode_seed}: {len(collisions)} collisions so far", file=sys.stderr, flush=True)
    causes = Counter(c["cause"] for c in collisions)
    return {
        "policy": policy_spec + ("+shield" if shield else ""),
        "episodes": episodes,
        "seed": seed,
        "collisions": len(collisions),
        "vehicles_removed_as_crashed": reported,
        "causes": dict(causes.most_common()),
        "max_traffic_heading_to_lane": round(worst_heading, 3),
        "negative_speed_vehicle_steps": int(negative_speed_steps),
        "vehicle_steps": int(vehicle_steps),
        "details": collisions,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="keep", help="keep, change, ttc, gap, pretrained or a PATH.zip")
    parser.add_argument("--shield", action="store_true", help="wrap the env in the safety shield")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=40_000_000, help="first seed (default: seeds no evaluation uses)")
    parser.add_argument("--json", help="write the result (with every collision's details) to this file")
    args = parser.parse_args()
    result = run(args.policy, args.shield, args.episodes, args.seed)
    summary = {k: v for k, v in result.items() if k != "details"}
    print(json.dumps(summary, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
