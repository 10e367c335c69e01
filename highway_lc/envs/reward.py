"""The paper's reward, ``R = R_comf + R_eff + R_safety``, computed once per decision.

- Comfort: ``-alpha * jerk_lat^2 - beta * jerk_long^2``, with the squared jerks averaged over the
  simulation steps of the decision.
- Efficiency: ``w_t * R_time + w_l * R_lane + w_s * R_speed`` with ``R_time = -dt`` (the decision
  period), ``R_lane = -|y - y_target|`` and ``R_speed = -|v - V_desired|``.
  Not in the paper: ``missed_exit_reward`` (default 0) is added to it on the decision the ego passes the
  exit point without having reached the target lane (the task failed; see the config key).
- Safety: ``R_collision + R_p``: ``collision_reward`` (-100) on a collision, otherwise the near-collision
  penalty of the paper's Table III, ``F(Ce, Ci) = -1 / (|x_e - x_i| + 0.1)`` for the vehicles chosen by
  the lateral command, when one is closer than ``d_s`` (weighted by ``near_collision_weight``).
  ``R_p`` is the safety shield's penalty, added by :class:`highway_lc.SafetyShield` (0 without it).

Our reading of Table III: its "lane keeping" row prints ``F(Ce, C1)`` in the *current-lane* column,
which contradicts the column header (C1 is the target-lane leader). We read it as ``F(Ce, C0)``: while
keeping its lane the ego is at risk from the vehicle ahead in that lane. Change: min over C1, C3;
abort: min over C0, C2.
"""

from __future__ import annotations

from dataclasses import dataclass

from highway_lc.vehicle.ego import ABORT, CHANGE, KEEP

#: The components summed into the reward (``info["rewards"]`` also holds their parts): per episode in
#: evaluations and training logs (Fig. 5).
REWARD_COMPONENTS = ("comfort", "efficiency", "safety")


def near_collision_term(ego_x: float, other_x: float) -> float:
    """The paper's ``F(Ce, Ci) = -1 / (|Py_e - Py_i| + 0.1)`` (longitudinal positions)."""
    return -1.0 / (abs(ego_x - other_x) + 0.1)


def near_collision_penalty(ego, lateral: int, distance_threshold: float) -> float:
    """Table III: the worst F over the vehicles the lateral command involves, if closer than d_s.

    :param ego: the ego vehicle, with up-to-date ``surroundings``
    :param lateral: lateral command (0 keep, 1 change, 2 abort)
    :param distance_threshold: d_s [m]
    """
    s = ego.surroundings
    involved = {
        KEEP: (s.current_leader,),
        CHANGE: (s.target_leader, s.target_follower),
        ABORT: (s.current_leader, s.current_follower),
    }[lateral]
    x = ego.position[0]
    terms = [
        near_collision_term(x, v.position[0])
        for v in involved
        if v is not None and abs(v.position[0] - x) < distance_threshold
    ]
    return min(terms) if terms else 0.0


def missed_exit(env) -> bool:
    """The ego has passed the exit point without having reached the target lane, and did not collide."""
    ego = env.vehicle
    return bool(not ego.crashed and not env._reached_target and ego.position[0] >= env.geometry.x_exit)


@dataclass
class JerkAccumulator:
    """Sums squared jerks over the simulation steps of one decision."""

    lateral: float = 0.0
    longitudinal: float = 0.0
    steps: int = 0

    def add(self, lateral_jerk: float, longitudinal_jerk: float) -> None:
        self.lateral += lateral_jerk**2
        self.longitudinal += longitudinal_jerk**2
        self.steps += 1

    def mean_squares(self) -> tuple[float, float]:
        n = max(self.steps, 1)
        return self.lateral / n, self.longitudinal / n


def reward_components(env, lateral: int, jerks: JerkAccumulator, shield_penalty: float = 0.0) -> dict[str, float]:
    """All reward terms of the last decision.

    :param env: the :class:`~highway_lc.ExitLaneChangeEnv`
    :param lateral: the lateral command executed
    :param jerks: squared jerks accumulated during the decision
    :param shield_penalty: R_p
    :return: ``comfort``, ``efficiency``, ``safety`` (the three summed into the reward) and their parts
    """
    cfg, ego, g = env.config, env.vehicle, env.geometry
    jerk_lat2, jerk_long2 = jerks.mean_squares()
    comfort = -cfg["comfort_lateral_weight"] * jerk_lat2 - cfg["comfort_longitudinal_weight"] * jerk_long2
    r_time = -1.0 / cfg["policy_frequency"]
    r_lane = -abs(ego.position[1] - g.lane_center(g.target_lane))
    r_speed = -abs(ego.speed - cfg["ego_desired_speed"])
    r_missed = cfg["missed_exit_reward"] if missed_exit(env) else 0.0
    efficiency = cfg["time_weight"] * r_time + cfg["lane_weight"] * r_lane + cfg["speed_weight"] * r_speed + r_missed
    if ego.crashed:
        r_collision, r_near = cfg["collision_reward"], 0.0
    else:
        r_near = cfg["near_collision_weight"] * near_collision_penalty(ego, lateral, cfg["near_collision_distance"])
        r_collision = r_near
    safety = r_collision + shield_penalty
    return {
        "comfort": comfort,
        "efficiency": efficiency,
        "safety": safety,
        "jerk_lateral_sq": jerk_lat2,
        "jerk_longitudinal_sq": jerk_long2,
        "time": r_time,
        "lane": r_lane,
        "speed": r_speed,
        "near_collision": r_near,
        "collision": cfg["collision_reward"] if ego.crashed else 0.0,
        "missed_exit": r_missed,
        "shield_penalty": shield_penalty,
    }
