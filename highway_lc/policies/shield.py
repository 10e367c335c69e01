"""Safety intervention (the paper's section IV-C): label actions catastrophic or safe, replace the former.

Before each decision the shield *predicts* the outcome of every action over a short horizon with the
same vehicle models the simulation uses:

- the ego's lateral motion is its real plan after the command (:meth:`LaneChangeVehicle.command` on a
  copy: the quintic change, abort or resume), advanced by the ego's own time-scaled step
  (:func:`highway_lc.vehicle.lateral.time_scaled_step`, heading bounded by ``max_heading``) at the predicted
  speed, its longitudinal motion the modified IDM (chosen leader and the vehicle physically ahead), with
  the action held for the whole horizon;
- every vehicle near the ego (within ``window`` metres, in the lanes the ego can reach) drives by IDM
  behind its own predicted leader (the ego included, once it overlaps their lane), braking at most
  ``max_braking``; a vehicle that is changing lanes keeps its lateral speed until its target lane.

Footprints are the bounding boxes of the rotated vehicle rectangles, with the heading of the velocity
(as the ego's kinematics and highway-env's collision test have it): a slow ego that changes lanes is
strongly yawed and sweeps far into the next lane, where a faster car passing it side by side would be
missed by an axis-aligned 5 m x 2 m box. A traffic vehicle sees another one as its leader once that
one's centre is within half a lane width + 1 m of its own lane (highway-env's ``neighbour_vehicles``).

An action is **catastrophic** when, within the horizon, the ego's footprint comes closer than
``margin`` metres (bumper to bumper) to a vehicle whose lateral extent it overlaps, or when at the
horizon's end such a vehicle closes in with a time-to-collision below ``min_ttc``. A catastrophic action
is replaced: while changing lanes by an abort, otherwise by lane keeping, following the closer of the
two leaders; if that is catastrophic too, by the action with the largest predicted clearance. The
penalty ``R_p`` is then added to the reward and to its safety term.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from highway_lc.envs.action import ACTIONS_COUNT, FOLLOW_CURRENT, check_action, encode, split_action
from highway_lc.vehicle.ego import ABORT, CHANGING, KEEP, idm_acceleration
from highway_lc.vehicle.neighbours import PHYSICAL_CORRIDOR

#: Vehicle length and width [m] (highway-env's).
LENGTH, WIDTH = Vehicle.LENGTH, Vehicle.WIDTH
#: highway-env's ``neighbour_vehicles`` counts a vehicle in a lane up to this far outside it [m].
LANE_MARGIN = 1.0


def box_half_extents(heading) -> tuple[np.ndarray, np.ndarray]:
    """Half length and half width along x and y of the bounding box of a vehicle's rectangle rotated by ``heading``.

    :param heading: heading(s) [rad]
    """
    c, s = np.abs(np.cos(heading)), np.abs(np.sin(heading))
    return LENGTH / 2 * c + WIDTH / 2 * s, LENGTH / 2 * s + WIDTH / 2 * c


def footprint_half_extents(speed, lateral_speed) -> tuple[np.ndarray, np.ndarray]:
    """:func:`box_half_extents` with the heading of the velocity, ``atan2(lateral_speed, speed)``.

    :param speed: longitudinal speed(s) [m/s]
    :param lateral_speed: lateral speed(s) [m/s]
    """
    return box_half_extents(np.arctan2(lateral_speed, np.maximum(speed, 1e-3)))


def _target_lateral(env, vehicle) -> float:
    """Lateral position of the centre of the lane a vehicle is heading for, level with it."""
    index = getattr(vehicle, "target_lane_index", None)
    if index is None:
        return float(vehicle.position[1])
    lane = env.road.network.get_lane(index)
    return float(lane.position(lane.local_coordinates(vehicle.position)[0], 0.0)[1])


class TrajectoryPredictor:
    """Predicts the ego's clearance to nearby traffic for each action.

    :param horizon: prediction horizon [s]
    :param dt: prediction time step [s]
    :param window: vehicles within this longitudinal distance of the ego are predicted [m]
    :param margin: bumper-to-bumper distance below which an overlap counts as a collision [m]
    :param lateral_margin: extra lateral clearance [m]
    :param min_ttc: time-to-collision threshold at the horizon's end [s]
    """

    def __init__(
        self,
        horizon: float = 3.0,
        dt: float = 0.2,
        window: float = 80.0,
        margin: float = 1.0,
        lateral_margin: float = 0.3,
        min_ttc: float = 1.5,
    ):
        self.horizon, self.dt, self.window = horizon, dt, window
        self.margin, self.lateral_margin, self.min_ttc = margin, lateral_margin, min_ttc

    def _traffic_state(self, env):
        ego, g = env.vehicle, env.geometry
        others = [
            v
            for v in env.road.vehicles
            if v is not ego
            and abs(v.position[0] - ego.position[0]) < self.window
            and v.position[1] < g.lane_center(g.ramp_lane) + g.lane_width
        ]
        x = np.array([v.position[0] for v in others], dtype=float)
        y = np.array([v.position[1] for v in others], dtype=float)
        v = np.array([max(o.speed * np.cos(o.heading), 0.0) for o in others], dtype=float)
        vy = np.array([o.speed * np.sin(o.heading) for o in others], dtype=float)
        # A lane-changing vehicle stops moving laterally at its target lane's centre.
        y_goal = np.array([_target_lateral(env, o) for o in others], dtype=float)
        v0 = np.array([getattr(o, "target_speed", o.speed) for o in others], dtype=float)
        a_max = np.array([getattr(o, "COMFORT_ACC_MAX", 2.5) for o in others], dtype=float)
        b_max = np.array([-getattr(o, "COMFORT_ACC_MIN", -4.5) for o in others], dtype=float)
        return others, x, y, v, vy, y_goal, v0, a_max, b_max

    def clearances(self, env) -> np.ndarray:
        """Predicted clearance score of each action (negative: catastrophic).

        The score is the smallest over the horizon of (bumper gap - margin) to any laterally
        overlapping vehicle, and of (TTC - min_ttc) x closing speed at the end; +inf when nothing
        ever overlaps.
        """
        ego = env.vehicle
        state = self._traffic_state(env)
        others = state[0]
        leaders = {id(v): k for k, v in enumerate(others)}
        s = ego.surroundings or ego.observe_surroundings()
        scores = np.empty(ACTIONS_COUNT)
        done: dict[tuple, float] = {}
        for action in range(ACTIONS_COUNT):
            lateral, longitudinal = split_action(action)
            shadow = copy.copy(ego)  # the ego's own command logic, on a copy: its plan is what it will do
            shadow.command(lateral, longitudinal)
            chosen = leaders.get(id(s.current_leader if longitudinal == FOLLOW_CURRENT else s.target_leader))
            # Actions that lead to the same plan and leader (e.g. keep and abort when idle) share a rollout.
            key = (shadow.plan, chosen)
            if key not in done:
                done[key] = self._rollout(ego, shadow.plan, chosen, state, env.geometry.lane_width)
            scores[action] = done[key]
        return scores

    def _rollout(self, ego, plan, chosen: int | None, state, lane_width: float) -> float:
        others, x, y, v, vy, y_goal, v0, a_max, b_max = state
        x, y, v = x.copy(), y.copy(), v.copy()
        clock, evy, eay = ego.clock, float(ego.lateral_speed), float(ego.lateral_acceleration)
        ex, ev = float(ego.position[0]), float(ego.speed)
        lane_band = lane_width / 2 + LANE_MARGIN
        # Row i, column j: may j be i's leader? Traffic: j in i's lane band; the ego: its physical corridor.
        band = np.full(len(x) + 1, lane_band)
        band[-1] = PHYSICAL_CORRIDOR
        worst = np.inf
        steps = int(round(self.horizon / self.dt))
        for _ in range(steps):
            # The ego's own lateral step (same function, same order: the speed before this step's update).
            clock, ey, evy, eay, _, eheading = plan.step(clock, ev, self.dt, ego.tan_max_heading, evy, eay)
            # Lateral motion of traffic: constant lateral speed until the target lane centre.
            y_new = y + vy * self.dt
            moving = np.where(vy > 0, y_new < y_goal, np.where(vy < 0, y_new > y_goal, False))
            y = np.where(vy > 0, np.minimum(y_new, y_goal), np.where(vy < 0, np.maximum(y_new, y_goal), y))
            # Longitudinal: IDM of each vehicle behind its nearest leader (the ego included).
            all_x = np.append(x, ex)
            all_y = np.append(y, ey)
            all_v = np.append(v, ev)
            dx = all_x[None, :] - all_x[:, None]
            overlap = np.abs(all_y[None, :] - all_y[:, None]) < band[:, None]
            ahead = np.where((dx > 0) & overlap, dx, np.inf)
            lead = np.argmin(ahead, axis=1)
            gap = ahead[np.arange(len(all_x)), lead]
            has_leader = np.isfinite(gap)
            gap_safe = np.where(has_leader, gap, 1e9)
            front_v = all_v[lead]
            acc_others = idm_acceleration(v, v0, gap_safe[:-1], front_v[:-1], a_max, b_max)
            acc_others = np.clip(acc_others, -b_max, a_max)
            # The ego: modified IDM, chosen leader and physical leader.
            acc_ego = idm_acceleration(ev, ego.target_speed, None, 0.0, ego.max_acceleration, ego.max_braking)
            if chosen is not None:
                acc_ego = min(
                    acc_ego,
                    idm_acceleration(
                        ev,
                        ego.target_speed,
                        max(x[chosen] - ex, 1e-3),
                        v[chosen],
                        ego.max_acceleration,
                        ego.max_braking,
                    ),
                )
            if has_leader[-1]:
                acc_ego = min(
                    acc_ego,
                    idm_acceleration(ev, ego.target_speed, gap[-1], front_v[-1], ego.max_acceleration, ego.max_braking),
                )
            acc_ego = float(np.clip(acc_ego, -ego.max_braking, ego.max_acceleration))
            x = x + v * self.dt
            v = np.maximum(v + acc_others * self.dt, 0.0)
            ex += ev * self.dt
            ev = max(ev + acc_ego * self.dt, 0.0)
            # Clearance to vehicles whose footprint the ego's overlaps laterally.
            ego_hx, ego_hy = box_half_extents(eheading)
            hx, hy = footprint_half_extents(v, np.where(moving, vy, 0.0))
            near = np.abs(y - ey) < ego_hy + hy + self.lateral_margin
            if np.any(near):
                bumper = np.abs(x[near] - ex) - ego_hx - hx[near]
                worst = min(worst, float(np.min(bumper)) - self.margin)
        # Time-to-collision at the horizon's end, with overlapping vehicles.
        if np.any(near):
            dx = x[near] - ex
            closing = np.where(dx > 0, ev - v[near], v[near] - ev)
            bumper = np.abs(dx) - ego_hx - hx[near]
            closing_pairs = closing > 0
            if np.any(closing_pairs):
                ttc = bumper[closing_pairs] / closing[closing_pairs]
                worst = min(worst, float(np.min((ttc - self.min_ttc) * closing[closing_pairs])))
        return worst


class SafetyShield(gym.Wrapper):
    """Replaces catastrophic actions by safe ones before they are executed, and penalises them.

    ``info["shield"] = {"intervened", "proposed_action", "executed_action", "penalty"}`` every step (after a
    reset: no intervention, actions -1).
    :meth:`action_masks` gives the safe actions, for sb3-contrib's ``MaskablePPO``.

    >>> import gymnasium as gym, highway_lc
    >>> env = highway_lc.SafetyShield(gym.make("highway_lc:exit-lane-change-light-v0"))
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(2)
    >>> sorted(info["shield"])
    ['executed_action', 'intervened', 'penalty', 'proposed_action']

    :param env: an ``exit-lane-change`` env (possibly wrapped)
    :param penalty: R_p, added to the reward when the shield intervenes (<= 0)
    :param predictor: the trajectory predictor (default: :class:`TrajectoryPredictor` defaults)
    """

    def __init__(self, env: gym.Env, penalty: float = -1.0, predictor: TrajectoryPredictor | None = None):
        super().__init__(env)
        if penalty > 0:
            raise ValueError(f"shield penalty must be <= 0, got {penalty}")
        self.penalty = float(penalty)
        self.predictor = predictor or TrajectoryPredictor()
        self._scores: np.ndarray | None = None
        # highway-env builds a throw-away scene in __init__: the user's scene exists once gymnasium's order
        # enforcer has seen a reset (a bare env, e.g. a hand-built scene, is taken as it is).
        try:
            self._has_scene = bool(env.get_wrapper_attr("has_reset"))
        except AttributeError:
            self._has_scene = True

    def _current_scores(self) -> np.ndarray:
        if self._scores is None:
            self._scores = self.predictor.clearances(self.env.unwrapped)
        return self._scores

    def action_masks(self) -> np.ndarray:
        """Boolean mask of the safe actions (at least one True: the least catastrophic if none is safe).

        :raises RuntimeError: before the first ``reset()``
        """
        if not self._has_scene:
            raise RuntimeError("SafetyShield.action_masks() needs a scene: call reset() first")
        scores = self._current_scores()
        mask = scores >= 0.0
        if not mask.any():
            mask[int(np.argmax(scores))] = True
        return mask

    def replacement(self, proposed: int) -> int:
        """The action executed instead of a catastrophic ``proposed`` one (``proposed`` if it is safe)."""
        mask = self.action_masks()
        if mask[proposed]:
            return proposed
        scores = self._current_scores()
        ego = self.env.unwrapped.vehicle
        lateral = ABORT if ego.mode == CHANGING else KEEP
        s = ego.surroundings
        leaders = [s.current_leader, s.target_leader]
        gaps = [v.position[0] - ego.position[0] if v is not None else np.inf for v in leaders]
        closer = int(np.argmin(gaps))  # follow the closer leader: the more cautious speed
        for candidate in (encode(lateral, closer), encode(lateral, 1 - closer)):
            if mask[candidate]:
                return candidate
        safe = np.flatnonzero(mask)
        return int(safe[np.argmax(scores[safe])])

    def reset(self, **kwargs):
        self._scores = None
        obs, info = self.env.reset(**kwargs)
        self._has_scene = True
        # The reset's info has the step's keys with their types (a vector env's info keeps one dtype a key).
        info["shield"] = {"intervened": False, "proposed_action": -1, "executed_action": -1, "penalty": 0.0}
        return obs, info

    def step(self, action):
        proposed = check_action(action)  # the env splits the executed action
        executed = self.replacement(proposed)
        intervened = executed != proposed
        penalty = self.penalty if intervened else 0.0
        obs, reward, terminated, truncated, info = self.env.step(executed)
        self._scores = None
        info["shield"] = {
            "intervened": bool(intervened),
            "proposed_action": int(proposed),
            "executed_action": int(executed),
            "penalty": float(penalty),
        }
        if "rewards" in info:
            info["rewards"] = {
                **info["rewards"],
                "shield_penalty": penalty,
                "safety": info["rewards"]["safety"] + penalty,
            }
        return obs, reward + penalty, terminated, truncated, info
