"""One env of the batched backend on highway-env's road, for the renderer (``highway-lc render --backend batched``).

As the SUMO backend mirrors SUMO's traffic, :class:`BatchedMirror` copies env 0 of a one-env
:class:`~highway_lc.backends.batched.batch.BatchSimulator` into the road of an ``ExitLaneChangeEnv`` (the
"board", reset with the same seed: the same road, ego and obstacle) after every simulation step, and
:class:`~highway_lc.experiments.rendering.gif.EpisodeRecorder` draws the board as it draws the other backends.

The batch steps whole decisions (one compiled call), so the intermediate frames are recomputed: from a
snapshot of the batch before the decision, a decision of ``k`` simulation steps (k = 1 .. frames - 1) is
the decision's first ``k`` steps (the same computations and random draws, the shield's choice included);
then the whole decision is run from the same snapshot. The episode is the batch's, as in an evaluation.
"""

from __future__ import annotations

import copy

import numpy as np
from highway_env.vehicle.graphics import VehicleGraphics
from highway_env.vehicle.kinematics import Vehicle

from highway_lc.backends.batched.batch import BatchSimulator
from highway_lc.backends.batched.state import EGO, MODE_NAMES, BatchState
from highway_lc.envs.env import ExitLaneChangeEnv
from highway_lc.vehicle.neighbours import Surroundings


def snapshot(sim: BatchSimulator) -> dict:
    """Copies of everything a decision changes: the batch's arrays (state, scratch, accumulators) and generators."""
    saved: dict = {}
    for name, value in vars(sim).items():
        if isinstance(value, (np.ndarray, BatchState)) or (
            isinstance(value, tuple) and all(isinstance(v, np.ndarray) for v in value)
        ):
            saved[name] = copy.deepcopy(value)
    saved["rngs"] = [rng.bit_generator.state for rng in sim.rngs]
    saved["driver_rngs"] = [rng.bit_generator.state for rng in sim.driver_rngs]
    return saved


def restore(sim: BatchSimulator, saved: dict) -> None:
    """Put the batch back into the state of a :func:`snapshot` (which stays usable)."""
    for name, value in saved.items():
        if name in ("rngs", "driver_rngs"):
            for rng, state in zip(getattr(sim, name), value, strict=True):
                rng.bit_generator.state = state
        else:
            setattr(sim, name, copy.deepcopy(value))


class BatchedMirror:
    """One batched env behind the ``reset`` / ``step`` of a ``gym.Env``, mirrored into highway-env's road.

    ``unwrapped`` is the board (an ``ExitLaneChangeEnv`` that is never stepped): the renderer reads its
    road, ego, time and last action.

    :param config: config overrides (the batch's and the board's)
    :param shield: the batched shield (passed to :class:`BatchSimulator`)
    :param shield_penalty: its penalty R_p
    """

    def __init__(self, config: dict | None = None, shield: bool | str = False, shield_penalty: float = -1.0) -> None:
        self.sim = BatchSimulator(1, config, parallel=False, shield=shield, shield_penalty=shield_penalty)
        self.board = ExitLaneChangeEnv(config=dict(config or {}), render_mode="rgb_array")
        if shield:
            self.action_masks = lambda: self.sim.action_masks()[0]  # what act() gives a maskable model
        self._traffic: dict[int, Vehicle] = {}  # mirror vehicles by the batch's serial number

    @property
    def unwrapped(self) -> ExitLaneChangeEnv:
        return self.board

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        self.sim.reset_envs([0], [seed])
        self.board.reset(seed=seed)  # the same scene: its road, obstacle and ego are the mirror's
        self.board.action_type.last_action = None
        self._traffic = {}
        self.sync()
        return self.sim.observations()[0], self.sim.info(0)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        sim, board = self.sim, self.board
        frames, start = sim.frames, board.time
        before = snapshot(sim)
        sim.step(np.array([int(action)], dtype=np.int64))
        info = sim.info(0)
        result = (sim.observations()[0], float(sim.reward()[0]), bool(sim.terminated()[0]), bool(sim.truncated()[0]))
        after = snapshot(sim)
        board.action_type.last_action = int(info.get("shield", {}).get("executed_action", action))
        recorder = board._record_video_wrapper  # highway-env's hook for the intermediate frames
        board.time = start + 1.0 / board.config["policy_frequency"]  # highway-env advances it before simulating
        try:
            for k in range(1, frames if recorder is not None else 1):
                restore(sim, before)
                sim.frames = k
                sim.step(np.array([int(action)], dtype=np.int64))
                self.sync()
                recorder._capture_frame()
        finally:
            sim.frames = frames
        restore(sim, after)
        self.sync()
        return (*result, info)

    def sync(self) -> None:
        """Copy env 0 of the batch into the board's road: every vehicle's pose, speed, lane and crash, the ego's
        mode."""
        s, e, board = self.sim.state, 0, self.board
        ego, road, table = board.vehicle, board.road, self.sim.table
        by_slot: dict[int, Vehicle] = {}
        traffic = {}
        for a in range(int(s.count[e])):
            i = int(s.order[e, a])
            if s.kind[e, i] == EGO:
                vehicle = ego
            else:
                serial = int(s.serial[e, i])
                vehicle = self._traffic.get(serial)
                if vehicle is None:
                    vehicle = Vehicle(None, np.zeros(2), 0.0, 0.0)  # no road yet: skips the lane search
                    vehicle.road = road
                traffic[serial] = vehicle
            vehicle.position = np.array([s.x[e, i], s.y[e, i]])
            vehicle.heading, vehicle.speed = float(s.heading[e, i]), float(s.speed[e, i])
            vehicle.crashed = bool(s.crashed[e, i])
            if vehicle is not ego:  # highway-env draws its IDM traffic blue, red once crashed
                vehicle.color = None if vehicle.crashed else VehicleGraphics.BLUE
            vehicle.lane_index = table.indexes[int(s.lane[e, i])]
            vehicle.lane = road.network.get_lane(vehicle.lane_index)
            by_slot[i] = vehicle
        self._traffic = traffic
        road.vehicles[:] = list(by_slot.values())
        ego.mode, ego.origin_lane = MODE_NAMES[int(s.mode[e])], int(s.origin_lane[e])
        neighbours = [by_slot.get(int(slot)) for slot in s.surroundings[e]]
        ego.surroundings = Surroundings(*neighbours)

    def close(self) -> None:
        self.board.close()
