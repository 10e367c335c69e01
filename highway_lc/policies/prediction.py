"""The model predictor of the safety shield: each action's outcome over a short horizon, predicted with the
same vehicle models the simulation uses (:class:`TrajectoryPredictor`, the shield's ``mode="model"``).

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
horizon's end such a vehicle closes in with a time-to-collision below ``min_ttc``.
"""

from __future__ import annotations

import copy

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from highway_lc.envs.action import ACTIONS_COUNT, FOLLOW_CURRENT, split_action
from highway_lc.vehicle.ego import idm_acceleration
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
        self._action_keys: list[tuple] = []  # each action's rollout key (the worst case explains its scores by it)
        for action in range(ACTIONS_COUNT):
            lateral, longitudinal = split_action(action)
            shadow = copy.copy(ego)  # the ego's own command logic, on a copy: its plan is what it will do
            shadow.command(lateral, longitudinal)
            chosen = leaders.get(id(s.current_leader if longitudinal == FOLLOW_CURRENT else s.target_leader))
            # Actions that lead to the same plan and leader (e.g. keep and abort when idle) share a rollout.
            key = (shadow.plan, chosen)
            self._action_keys.append(key)
            if key not in done:
                done[key] = self._rollout(ego, shadow.plan, chosen, state, env.geometry.lane_width)
            scores[action] = done[key]
        return scores

    def _rollout(self, ego, plan, chosen: int | None, state, lane_width: float, record: list | None = None) -> float:
        """The score of one plan (see :meth:`clearances`).

        :param record: if given, each step's predicted ``(ego x, ego y, ego speed, ego heading, traffic x,
            traffic speed)`` is appended to it (the worst-case predictor checks its bounds along them)
        """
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
            if record is not None:
                record.append((ex, ey, ev, eheading, x, v))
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
