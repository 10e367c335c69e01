"""The paper's 21-feature observation: the ego (5) and its four neighbours C0..C3 (4 each).

All lateral positions are measured from the target (exit) lane's centre, positive to the left, so that
0 means "in the exit lane" whatever the number of lanes. Distances are signed, centre to centre, along
the road (positive ahead).

====  ===============================  ======  ===================================================
idx   feature                          unit    normalised by
====  ===============================  ======  ===================================================
0     ego distance to the exit point   m       / distance_to_exit (1 at the start, 0 at the exit)
1     ego speed                        m/s     / speed_limit
2     ego longitudinal acceleration    m/s^2   / max_braking
3     ego lateral position             m       / (lane_width * (lanes_count - 1))
4     ego lateral speed                m/s     / 2 m/s
5+4k  Ck relative distance             m       / perception_distance
6+4k  Ck longitudinal speed            m/s     / speed_limit
7+4k  Ck acceleration                  m/s^2   / max_braking
8+4k  Ck lateral position              m       / (lane_width * (lanes_count - 1))
====  ===============================  ======  ===================================================

k = 0 C0 current-lane leader, 1 C1 target-lane leader, 2 C2 current-lane follower, 3 C3 target-lane
follower. A **missing** neighbour (none within ``perception_distance``) is a vehicle at the edge of
perception moving with the ego: distance +perception_distance for a leader, -perception_distance for a
follower (normalised +1 / -1: never close), the ego's speed, zero acceleration, the centre of its lane.
Normalised values are clipped to [-5, 5], so the vector is always finite.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.observation import ObservationType

EGO_FEATURES = ("distance_to_exit", "speed", "acceleration", "lateral_position", "lateral_speed")
NEIGHBOUR_FEATURES = ("relative_distance", "speed", "acceleration", "lateral_position")
NEIGHBOURS = ("C0", "C1", "C2", "C3")
FEATURE_NAMES = tuple(EGO_FEATURES) + tuple(f"{n}_{f}" for n in NEIGHBOURS for f in NEIGHBOUR_FEATURES)
OBSERVATION_SIZE = len(FEATURE_NAMES)  # 21
CLIP = 5.0
LATERAL_SPEED_SCALE = 2.0


def vehicle_acceleration(vehicle) -> float:
    """Current longitudinal acceleration of any highway-env vehicle [m/s^2]."""
    action = getattr(vehicle, "action", None)
    return float(action.get("acceleration", 0.0)) if isinstance(action, dict) else 0.0


class LaneChangeObservation(ObservationType):
    """The 21 features as a normalised ``Box(shape=(21,))``; :meth:`observe_si` gives SI units."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env)

    def space(self) -> spaces.Space:
        return spaces.Box(low=-CLIP, high=CLIP, shape=(OBSERVATION_SIZE,), dtype=np.float32)

    def scales(self) -> np.ndarray:
        """Divisors that normalise :meth:`observe_si`."""
        cfg = self.env.config
        lateral = cfg["lane_width"] * (cfg["lanes_count"] - 1)
        ego = [cfg["distance_to_exit"], cfg["speed_limit"], cfg["max_braking"], lateral, LATERAL_SPEED_SCALE]
        neighbour = [cfg["perception_distance"], cfg["speed_limit"], cfg["max_braking"], lateral]
        return np.array(ego + neighbour * 4, dtype=np.float64)

    def observe_si(self) -> np.ndarray:
        """The 21 features un-normalised, in SI units (for debugging and rule-based agents)."""
        env = self.env
        ego, g = env.vehicle, env.geometry
        y_target = g.lane_center(g.target_lane)
        s = ego.surroundings or ego.observe_surroundings()
        features = [
            g.x_exit - ego.position[0],
            ego.speed,
            ego.longitudinal_acceleration,
            y_target - ego.position[1],
            -ego.lateral_speed,
        ]
        lanes = (ego.origin_lane, ego.target_lane, ego.origin_lane, ego.target_lane)
        ahead = (1.0, 1.0, -1.0, -1.0)
        for vehicle, lane_id, sign in zip(s.as_tuple(), lanes, ahead, strict=True):
            if vehicle is None:
                features += [sign * ego.perception_distance, ego.speed, 0.0, y_target - g.lane_center(lane_id)]
            else:
                features += [
                    vehicle.position[0] - ego.position[0],
                    vehicle.speed * np.cos(vehicle.heading),
                    vehicle_acceleration(vehicle),
                    y_target - vehicle.position[1],
                ]
        return np.array(features, dtype=np.float64)

    def observe(self) -> np.ndarray:
        self.env.vehicle.observe_surroundings()  # neighbours as of now, after the last simulation step
        values = self.observe_si() / self.scales()
        return np.clip(np.nan_to_num(values, nan=0.0, posinf=CLIP, neginf=-CLIP), -CLIP, CLIP).astype(np.float32)
