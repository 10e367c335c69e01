"""One libsumo simulation of the scenario: SUMO started on a scene, stepped with the ego's pose, its
vehicles read back, closed. The frames, the records of its interface and the scene's route file are
:mod:`highway_lc.backends.sumo.scene`'s.

Scene and ordering. A scene (the traffic and the ego at one instant) is loaded by writing its route file
(:class:`~highway_lc.backends.sumo.scene.SceneWriter`) and running one insertion step, after which
SUMO's vehicles stand where the scene put them. Each later :meth:`SumoSimulation.step` first places the
ego (``moveToXY`` with ``keepRoute=2``: the exact pose, lateral offset included, so SUMO's sublane
model sees it straddle two lanes during a change or an abort) and sets its speed, then advances SUMO
by one step. SUMO applies a ``moveToXY`` after the other vehicles have planned their move, so the traffic
reacts to the ego's state at the start of the step, as highway-env's ``road.act()`` / ``road.step()`` do.

Known artefact: in its first move after insertion, a SUMO vehicle brakes as if it might have to stop
at the next node (up to about 1 m/s^2 for one step within 250 m of a node; nothing further away), so
the first step after a reset or a hand-built scene differs by up to 0.1 m/s in such a vehicle's speed.

libsumo runs one simulation per process: this module
refuses to start a second one while another :class:`SumoSimulation` is open.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
from pathlib import Path

from highway_lc.backends.sumo.network import build_sumo_network
from highway_lc.backends.sumo.scene import (
    EGO_ID,
    SceneVehicle,
    SceneWriter,
    StepReport,
    VehicleState,
    from_sumo,
    to_sumo,
)
from highway_lc.road.geometry import ExitRampGeometry

_OPEN: list[SumoSimulation] = []


def _check_single() -> None:
    if _OPEN:
        raise RuntimeError(
            "libsumo runs one simulation per process and another SUMO env is open: close it first "
            "(for parallel envs, use one SubprocVecEnv worker per env)"
        )


def _libsumo():
    """libsumo and its constants, or the clear message naming the extra."""
    from highway_lc.backends.sumo.require import require_sumo

    require_sumo()
    import libsumo
    from libsumo import constants

    return libsumo, constants


class SumoSimulation:
    """The scenario in libsumo: network, vehicle types, flows, scenes and steps.

    The network is built once, for ``geometry`` and the configured speed limit; everything else
    (vehicle types, flows, SUMO's options) is read from ``config`` at each :meth:`load`.

    :param geometry: positions of the scenario
    :param config: the env's (validated) configuration, including the ``sumo_*`` keys
    """

    def __init__(self, geometry: ExitRampGeometry, config: dict):
        self.libsumo, self.tc = _libsumo()
        _check_single()
        self.geometry, self.config = geometry, config
        self.speed_limit = float(config["speed_limit"])
        self.directory = Path(tempfile.mkdtemp(prefix="highway_lc_sumo_"))
        # The generated files go at close(), or at exit for an env that was never closed.
        self._cleanup = weakref.finalize(self, shutil.rmtree, str(self.directory), ignore_errors=True)
        self.net_file = build_sumo_network(geometry, self.speed_limit, self.directory)
        self._scenes = 0  # scenes loaded: each writes its own warnings file (a load truncates the file it reopens)
        self._closed_log = ""
        self._started = False
        self._desired: dict[str, tuple[float, bool]] = {}  # id -> (desired speed, wants the exit)
        self.arrivals_inserted = 0  # flow vehicles SUMO has inserted since the scene was loaded
        self.scenes = SceneWriter(geometry, config, self.net_file)
        self._variables = [
            self.tc.VAR_POSITION,
            self.tc.VAR_ANGLE,
            self.tc.VAR_SPEED,
            self.tc.VAR_SPEED_LAT,
            self.tc.VAR_ACCELERATION,
            self.tc.VAR_ROAD_ID,
        ]

    # --- running
    def arguments(self, routes: Path, seed: int) -> list[str]:
        """SUMO's command line for a scene."""
        return [
            "-n",
            str(self.net_file),
            "-r",
            str(routes),
            "--step-length",
            f"{1.0 / self.config['simulation_frequency']}",
            "--lateral-resolution",
            f"{self.config['sumo_lateral_resolution']}",
            "--seed",
            str(int(seed)),
            # Collisions: we decide (the ego's ends the episode; traffic-traffic ones are removed, as in
            # highway-env); only physical contact counts, not a gap below minGap.
            "--collision.action",
            "warn",
            "--collision.mingap-factor",
            "0",
            "--collision.check-junctions",
            "true",
            # Warnings go to the log file only (they would interleave with progress bars); libsumo
            # writes it out when the simulation is closed or reloaded.
            "--error-log",
            str(self.error_log),
            "--no-warnings",
            "true",
            "--no-step-log",
            "true",
            "--duration-log.disable",
            "true",
        ]

    def load(self, vehicles: list[SceneVehicle], ego: SceneVehicle, sources: dict[str, float], seed: int) -> StepReport:
        """(Re)start SUMO with a scene and run its insertion step.

        :return: the state of the traffic, which stands where the scene placed it
        :raises RuntimeError: another simulation is running in this process, or a vehicle was not inserted
        """
        if not self._started:
            _check_single()
        routes = self.directory / "scene.rou.xml"
        self._desired = self.scenes.write(routes, vehicles, ego, sources)
        self._scenes += 1
        arguments = self.arguments(routes, seed)
        ls = self.libsumo
        if self._started:
            ls.simulation.load(arguments)
        else:
            ls.start(["sumo", *arguments])  # libsumo ignores the binary's name
            self._started = True
            _OPEN.append(self)
        self.arrivals_inserted = 0
        report = self.step()  # the insertion step: SUMO's vehicles now stand where the scene put them
        missing = [v.vehicle_id for v in vehicles if v.vehicle_id not in report.vehicles]
        if missing or EGO_ID not in ls.vehicle.getIDList():
            raise RuntimeError(f"SUMO did not insert the scene's vehicles {missing or [EGO_ID]}; see {self.error_log}")
        # The ego is ours: no SUMO lane changes, no SUMO speed checks (its speed is what we set).
        ls.vehicle.setLaneChangeMode(EGO_ID, 0)
        ls.vehicle.setSpeedMode(EGO_ID, 0)
        return report

    def move_ego(self, x: float, y: float, heading: float, speed: float) -> None:
        """Place the ego for the next step (our centre pose) with its speed."""
        fx, fy, angle = to_sumo(x, y, heading)
        ls = self.libsumo
        ls.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, angle, keepRoute=2)
        ls.vehicle.setSpeed(EGO_ID, max(speed, 0.0))

    def step(self) -> StepReport:
        """Advance SUMO one step and report the traffic's state in our frame."""
        ls, tc = self.libsumo, self.tc
        ls.simulationStep()
        for vehicle_id in ls.simulation.getDepartedIDList():
            ls.vehicle.subscribe(vehicle_id, self._variables)
            if vehicle_id not in self._desired:  # a flow's vehicle
                self.arrivals_inserted += 1
                desired = ls.vehicle.getSpeedFactor(vehicle_id) * self.config["speed_limit"]
                self._desired[vehicle_id] = (desired, ls.vehicle.getRoute(vehicle_id)[-1] == "offramp")
        for vehicle_id in ls.simulation.getArrivedIDList():
            self._desired.pop(vehicle_id, None)
        states = {}
        unknown = (self.config["desired_speed_mean"], False)
        for vehicle_id, values in ls.vehicle.getAllSubscriptionResults().items():
            if vehicle_id == EGO_ID:
                continue
            fx, fy = values[tc.VAR_POSITION]
            x, y, heading = from_sumo(fx, fy, values[tc.VAR_ANGLE])
            desired, wants_exit = self._desired.get(vehicle_id, unknown)
            states[vehicle_id] = VehicleState(
                x=x,
                y=y,
                heading=heading,
                speed=values[tc.VAR_SPEED],
                lateral_speed=-values[tc.VAR_SPEED_LAT],
                acceleration=values[tc.VAR_ACCELERATION],
                edge=values[tc.VAR_ROAD_ID],
                desired_speed=desired,
                wants_exit=wants_exit,
            )
        collisions = [(c.collider, c.victim) for c in ls.simulation.getCollisions()]
        return StepReport(states, collisions, list(ls.simulation.getStartingTeleportIDList()))

    def arrivals_waiting(self) -> int:
        """Flow vehicles due by now that SUMO could not insert yet (no safe gap at their lane's start)."""
        return len(self.libsumo.simulation.getPendingVehicles())

    def ego_state(self) -> dict:
        """SUMO's view of the ego: lane id, lane index, lateral offset from the lane centre [m] and speed."""
        ls = self.libsumo
        return {
            "lane": ls.vehicle.getLaneID(EGO_ID),
            "lane_index": ls.vehicle.getLaneIndex(EGO_ID),
            "lateral_offset": ls.vehicle.getLateralLanePosition(EGO_ID),
            "speed": ls.vehicle.getSpeed(EGO_ID),
            "position": ls.vehicle.getPosition(EGO_ID),
        }

    def remove(self, vehicle_id: str) -> None:
        """Remove a vehicle (a crashed traffic vehicle, or one cleared from a hand-built scene)."""
        if vehicle_id in self.libsumo.vehicle.getIDList():
            self.libsumo.vehicle.unsubscribe(vehicle_id)  # a removed vehicle's subscription fails the next step
            self.libsumo.vehicle.remove(vehicle_id)
        self._desired.pop(vehicle_id, None)

    @property
    def error_log(self) -> Path:
        """The current scene's warnings file (``--error-log``)."""
        return self.directory / f"warnings-{self._scenes}.log"

    def log_text(self) -> str:
        """SUMO's warnings and errors of every scene so far; the current scene's are complete only
        after the next load or :meth:`close` (libsumo writes the file out then)."""
        if self._closed_log or not self.directory.is_dir():
            return self._closed_log
        files = [self.directory / f"warnings-{k}.log" for k in range(1, self._scenes + 1)]
        return "".join(f.read_text() for f in files if f.is_file())

    def close(self) -> None:
        """Stop SUMO and delete the generated files."""
        if self._started:
            try:
                self.libsumo.close()
            finally:
                self._started = False
                if self in _OPEN:
                    _OPEN.remove(self)
        if self.directory.is_dir():
            self._closed_log = self.log_text()  # complete now; kept after the files are gone
        self._cleanup()
