"""``ExitLaneChangeEnv``: the mandatory lane change to an exit, in dense traffic (Ye et al., IV 2020).

The ego starts ``start_lane_offset`` lanes left of the target lane, ``distance_to_exit`` metres before
the exit point, in dense IDM/MOBIL traffic (:mod:`highway_lc.road.traffic`) on a highway with an on-ramp and
an off-ramp (:mod:`highway_lc.road.geometry`). It must complete its change into the target lane before the
exit point. Actions: :mod:`highway_lc.envs.action`; observation: :mod:`highway_lc.envs.observation`; reward:
:mod:`highway_lc.envs.reward`; ego vehicle: :mod:`highway_lc.vehicle.ego`.

Episode end: *terminated* on a collision of the ego or when it passes the exit point; *truncated* at
``duration`` seconds. ``info["is_success"]``: the ego completed its change into the target lane before
the exit point and never collided. ``info["ego_at_fault"]``: the ego collided on this step and the
collision responsibility rule (:mod:`highway_lc.envs.responsibility`) blames it (False at a reset).
"""

from __future__ import annotations

import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle

from highway_lc import config as config_schema
from highway_lc.backends.fast_road import FastRoad
from highway_lc.envs.action import LaneChangeAction, split_action
from highway_lc.envs.observation import LaneChangeObservation
from highway_lc.envs.responsibility import collision_partner, ego_at_fault, ego_party, vehicle_party
from highway_lc.envs.reward import REWARD_COMPONENTS, JerkAccumulator, reward_components
from highway_lc.road.geometry import ExitRampGeometry, build_network, geometry_from_config
from highway_lc.road.traffic import TrafficModel, equilibrium_speed

#: No traffic is placed closer than this to the ego in its lane at reset [m].
EGO_CLEARANCE = 15.0


def brakable_speed(gap: float, leader_speed: float, braking: float) -> float:
    """The highest speed from which braking at ``braking`` stops behind a leader that brakes as hard.

    The bumper gap left at the end is IDM's minimum distance plus one decision period of margin at the
    leader's speed, so that the ego's IDM (which brakes at most ``braking``) can react in time.

    :param gap: centre-to-centre distance to the leader [m]
    :param leader_speed: the leader's speed [m/s]
    :param braking: braking limit of both [m/s^2]
    """
    free = gap - IDMVehicle.DISTANCE_WANTED - 0.5 * leader_speed
    return float(np.sqrt(leader_speed**2 + 2.0 * braking * max(free, 0.0)))


class ExitLaneChangeEnv(AbstractEnv):
    """Mandatory lane change to an off-ramp in dense traffic.

    >>> import gymnasium as gym, highway_lc
    >>> env = gym.make("highway_lc:exit-lane-change-v0", config={"traffic_density": 20})
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, round(info["distance_to_exit"])
    ((21,), 800)
    """

    geometry: ExitRampGeometry
    traffic: TrafficModel
    #: Config keys a subclass adds to :mod:`highway_lc.config`'s schema (name -> ``config.Key``).
    EXTRA_CONFIG_KEYS: dict = {}

    @classmethod
    def check_simulator(cls) -> None:
        """Raise ``ImportError``, naming what to install, when this backend's simulator is missing (highway-env's never
        is)."""

    @classmethod
    def check_backend_config(cls, config: dict) -> None:
        """Raise ``ValueError`` for a full config this backend cannot honour beyond the schema (every value is fine
        here)."""

    @classmethod
    def default_config(cls) -> dict:
        """Every key with its default (and those of :attr:`EXTRA_CONFIG_KEYS`); see :mod:`highway_lc.config` for units
        and ranges."""
        return config_schema.default_config(cls.EXTRA_CONFIG_KEYS)

    def configure(self, config: dict | None) -> None:
        """Merge ``config`` into the current configuration, after validating the result.

        :raises ValueError: naming the first unknown key or invalid value
        """
        if config:
            if not isinstance(config, dict):
                raise ValueError(f"config must be a dict, got {type(config).__name__}")
            config = config_schema.plain_config(config)  # numpy scalars are accepted, stored as Python numbers
            merged = {**self.config, **config}
            config_schema.validate_config(merged, self.EXTRA_CONFIG_KEYS)
            self.check_backend_config(merged)  # e.g. SUMO refuses the highway-env traffic's perturbations
        super().configure(config)

    def define_spaces(self) -> None:
        """Our own observation and action types (highway-env's factories do not know them)."""
        self.observation_type = LaneChangeObservation(self)
        self.action_type = LaneChangeAction(self)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    # --- scene
    def _reset(self) -> None:
        cfg = self.config
        self.geometry = geometry_from_config(cfg)
        self.road = self._make_road()
        self.traffic = TrafficModel(self.road, self.geometry, cfg, self.np_random)
        self.traffic.add_ramp_end_obstacle()
        ego_lane = self.geometry.target_lane - cfg["start_lane_offset"]
        self.traffic.populate(ego_lane, 0.0, EGO_CLEARANCE)
        self._create_ego(ego_lane)
        self._jerks = JerkAccumulator()
        self._last_rewards: dict[str, float] | None = None  # the last decision's reward terms, computed once
        self._reached_target = False
        self._command = (0, 0)  # (lateral, longitudinal) of the last step: keep, follow the current-lane leader
        self._ego_at_fault = False  # the responsibility rule's verdict on a collision of the ego this step

    def _make_road(self) -> Road:
        network = build_network(self.geometry, self.config["speed_limit"])
        road_class = FastRoad if self.config["fast_simulation"] else Road
        return road_class(
            network=network,
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
            neighbour_vehicles_connected_lanes=self.config["neighbour_vehicles_connected_lanes"],
        )

    def _create_ego(self, lane_id: int) -> None:
        cfg, g = self.config, self.geometry
        lane = self.road.network.get_lane(g.main_lane_index(0.0, lane_id))
        position = np.array([0.0, g.lane_center(lane_id)])
        speed = cfg["ego_initial_speed"]
        ahead = [
            v for v in self.road.vehicles if abs(v.position[1] - position[1]) < g.lane_width / 2 and v.position[0] > 0
        ]
        leader = min(ahead, key=lambda v: v.position[0]) if ahead else None
        if speed is None:
            # As the traffic: the equilibrium speed of the gap, at most 2 m/s faster than the leader.
            speed = min(cfg["ego_desired_speed"], cfg["speed_limit"])
            if leader is not None:
                speed = min(equilibrium_speed(leader.position[0], speed), leader.speed + 2.0)
        elif leader is not None:
            # A scene must be feasible at reset: at most the speed from which the ego still stops behind its leader.
            speed = min(speed, brakable_speed(leader.position[0], leader.speed, cfg["max_braking"]))
        ego = self.action_type.vehicle_class(self.road, position, lane.heading_at(0.0), speed)
        ego.configure_behaviour(g, cfg, lane_id)
        # The vehicle behind the ego was placed for the gap to its old leader: slow it for the new one.
        behind = [
            v for v in self.road.vehicles if abs(v.position[1] - position[1]) < g.lane_width / 2 and v.position[0] < 0
        ]
        if behind:
            follower = max(behind, key=lambda v: v.position[0])
            follower.speed = min(follower.speed, equilibrium_speed(-follower.position[0], follower.target_speed))
        self.road.vehicles.append(ego)
        self.controlled_vehicles = [ego]

    # --- hand-built scenes (tests, debugging, examples)
    def clear_traffic(self) -> None:
        """Remove every vehicle but the ego (inflows keep running unless their flows are 0)."""
        self.road.vehicles[:] = [self.vehicle]

    def add_vehicle(
        self, lane_id: int, x: float, speed: float, target_speed: float | None = None, wants_exit: bool = False
    ):
        """Place a traffic vehicle on main lane ``lane_id`` at longitudinal position ``x``.

        :param lane_id: main lane id (0 is the leftmost)
        :param x: longitudinal position [m] (the ego starts at 0)
        :param speed: initial speed [m/s]
        :param target_speed: desired speed [m/s] (default: ``speed``)
        :param wants_exit: whether it heads for the exit
        :return: the vehicle
        """
        index = self.geometry.main_lane_index(x, lane_id)
        lane = self.road.network.get_lane(index)
        vehicle = self.traffic.make_vehicle(index, lane.local_coordinates(np.array([x, 0.0]))[0], speed, wants_exit)
        vehicle.speed = speed
        vehicle.target_speed = speed if target_speed is None else target_speed
        self.road.vehicles.append(vehicle)
        return vehicle

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        # highway-env's reset info holds a random sample of the action space: -1 says "no decision yet"
        # (an int, as after a step, so that a vector env's info keeps one dtype; the batched backend's too).
        info["action"] = -1
        return obs, info

    # --- dynamics
    def step(self, action):
        self._command = split_action(action)  # once per step; a bad action fails here, before anything is simulated
        self._jerks = JerkAccumulator()
        self._last_rewards = None
        self._ego_at_fault = False
        return super().step(action)

    def _simulate(self, action=None) -> None:
        frames = int(self.config["simulation_frequency"] // self.config["policy_frequency"])
        dt = 1 / self.config["simulation_frequency"]
        for frame in range(frames):
            if action is not None and self.steps % frames == 0:
                self.action_type.command(*self._command)
            ego = self.vehicle
            was_crashed = ego.crashed
            self._advance(dt)
            self.steps += 1
            if ego.crashed and not was_crashed:
                self._ego_at_fault = self._judge_collision(dt)
            self._jerks.add(ego.lateral_jerk, ego.longitudinal_jerk)
            if ego.in_exit_lane and ego.position[0] <= self.geometry.x_exit and not ego.crashed:
                self._reached_target = True
            if frame < frames - 1:
                self._automatic_rendering()
        self.enable_auto_render = False

    def _advance(self, dt: float) -> None:
        """One simulation step of every vehicle (a backend replaces this, e.g. the SUMO one)."""
        self.road.act()
        self.road.step(dt)
        self.traffic.step(dt, self.vehicle)

    def _judge_collision(self, dt: float) -> bool:
        """The responsibility rule's verdict on the ego's collision of this step
        (:mod:`highway_lc.envs.responsibility`); the other party found by the footprint test."""
        ego = self.vehicle
        found = collision_partner(ego, self.road.vehicles, self.road.objects, dt)
        if found is None:
            return ego_at_fault(ego_party(ego), None)
        other, static = found
        # Traffic records no manoeuvre age: its cut-ins are seen by lane change and lateral speed.
        return ego_at_fault(ego_party(ego), vehicle_party(other, static))

    # --- MDP hooks
    def _rewards(self, action) -> dict[str, float]:
        if self._last_rewards is None:
            self._last_rewards = reward_components(self, self._command[0], self._jerks)
        return self._last_rewards

    def _reward(self, action) -> float:
        r = self._rewards(action)
        return float(sum(r[name] for name in REWARD_COMPONENTS))

    def _is_terminated(self) -> bool:
        if self.config["terminate_on_success"] and self._is_success():
            return True
        return bool(self.vehicle.crashed or self.vehicle.position[0] >= self.geometry.x_exit)

    def _is_truncated(self) -> bool:
        return bool(self.time >= self.config["duration"])

    def _is_success(self) -> bool:
        return bool(self._reached_target and not self.vehicle.crashed)

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        ego = self.vehicle
        info.update(
            {
                # Python scalars of one type every step (a vector env's info arrays take the first one's type).
                "speed": float(ego.speed),
                "action": -1 if action is None else int(action),
                "rewards": {key: float(value) for key, value in info["rewards"].items()},
                "is_success": self._is_success(),
                "crashed": bool(ego.crashed),
                "ego_at_fault": bool(self._ego_at_fault),
                "distance_to_exit": float(self.geometry.x_exit - ego.position[0]),
                "lane_change_mode": ego.mode,
                "current_lane": int(ego.origin_lane),
                "target_lane": int(ego.target_lane),
                "completed_changes": int(ego.completed_changes),
                "completed_aborts": int(ego.completed_aborts),
                "vehicles_count": len(self.road.vehicles),
                "traffic_collisions": int(self.traffic.stats.traffic_collisions),
            }
        )
        return info
