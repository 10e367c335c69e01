"""Stress perturbations of the traffic's drivers (``highway-lc stress``): reaction latency, brake checks and a
spread of IDM parameters, each off at its config key's default (:data:`highway_lc.config.schema.STRESS_KEYS`).

- **Reaction latency** (``traffic_reaction_delay``): a driver applies the acceleration its IDM/MOBIL computed
  ``round(delay / dt)`` simulation steps ago: a FIFO of commanded accelerations per vehicle, filled at the
  vehicle's first step with that step's command (it was already driving so).
- **Brake checks** (``brake_check_rate``, ``_decel``, ``_duration``): each vehicle starts one with probability
  ``1 - exp(-rate dt)`` a step (a Poisson process of that rate); for the duration its acceleration is
  ``min(command, -decel)``. A check is drawn after the latency: it is the driver's deliberate act.
- **IDM spread** (``idm_spread``): each vehicle's time headway and maximum acceleration are multiplied by
  independent lognormal factors ``exp(sigma z)``.

All their randomness comes from one stream of their own, derived from the env's seeded generator without
drawing from it: a perturbed episode keeps the nominal one's arrivals and desired speeds, and at every key's
default no number is drawn, so the nominal episode is exactly the unperturbed one.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


def independent_stream(rng: np.random.Generator) -> np.random.Generator:
    """A generator determined by ``rng``'s state that leaves ``rng`` untouched (its bit generator jumped ahead).

    :param rng: the env's seeded generator
    """
    bits = rng.bit_generator
    jumped = getattr(bits, "jumped", None)
    if jumped is not None:  # PCG64 (gymnasium's), MT19937, Philox: a new state 2**127 or more draws ahead
        return np.random.Generator(jumped())
    return np.random.default_rng(bits.seed_seq.spawn(1)[0])  # SFC64: a child of its seed sequence


def driver_parameters(config: dict) -> tuple[int, float, float, int, float]:
    """The perturbations of a config in simulation steps: (latency steps, a brake check's probability a step,
    its deceleration [m/s^2], its steps, the IDM spread's sigma) (one computation for every backend).

    :param config: a (validated) full config
    """
    dt = 1.0 / config["simulation_frequency"]
    delay_steps = int(round(float(config["traffic_reaction_delay"]) / dt))
    rate = float(config["brake_check_rate"])
    probability = -math.expm1(-rate * dt) if rate > 0 else 0.0
    brake_check_steps = max(int(round(float(config["brake_check_duration"]) / dt)), 1)
    return delay_steps, probability, float(config["brake_check_decel"]), brake_check_steps, float(config["idm_spread"])


class DriverPerturbation:
    """The latency and brake checks of one traffic driver's longitudinal command.

    :param delay_steps: simulation steps between computing an acceleration and applying it
    :param brake_check_probability: probability that a brake check starts at a step (0: never)
    :param brake_check_decel: a check's deceleration [m/s^2]
    :param brake_check_steps: simulation steps a check lasts
    :param rng: the perturbations' generator (shared by the vehicles of an episode)
    """

    def __init__(
        self,
        delay_steps: int,
        brake_check_probability: float,
        brake_check_decel: float,
        brake_check_steps: int,
        rng: np.random.Generator,
    ) -> None:
        self.delay_steps = delay_steps
        self.brake_check_probability = brake_check_probability
        self.brake_check_decel = brake_check_decel
        self.brake_check_steps = brake_check_steps
        self.rng = rng
        self.commands: deque[float] = deque(maxlen=delay_steps + 1)
        self.brake_check_left = 0  # steps of the running check (0: none)
        self.brake_checks = 0  # checks started (for tests and statistics)

    def apply(self, commanded: float) -> float:
        """The acceleration applied this step, for the one the driver's model commands now [m/s^2]."""
        if self.delay_steps:
            if not self.commands:
                self.commands.extend([commanded] * self.delay_steps)
            self.commands.append(commanded)
            acceleration = self.commands[0]
        else:
            acceleration = commanded
        if self.brake_check_left == 0 and self.brake_check_probability > 0.0:
            if self.rng.random() < self.brake_check_probability:
                self.brake_check_left = self.brake_check_steps
                self.brake_checks += 1
        if self.brake_check_left > 0:
            self.brake_check_left -= 1
            acceleration = min(acceleration, -self.brake_check_decel)
        return acceleration


class TrafficPerturbations:
    """The perturbations of an episode's traffic, from the config; :meth:`configure` applies them to a new vehicle.

    :param config: the env's (validated) configuration
    :param rng: the env's seeded generator (not drawn from: see :func:`independent_stream`)
    """

    def __init__(self, config: dict, rng: np.random.Generator) -> None:
        (
            self.delay_steps,
            self.brake_check_probability,
            self.brake_check_decel,
            self.brake_check_steps,
            self.idm_spread,
        ) = driver_parameters(config)
        self.politeness = float(config["traffic_politeness"])
        self.nominal_driver = self.delay_steps == 0 and self.brake_check_probability == 0.0
        needs_rng = not self.nominal_driver or self.idm_spread > 0
        self.rng = independent_stream(rng) if needs_rng else None

    def configure(self, vehicle) -> None:
        """Give a new traffic vehicle its politeness, IDM factors and driver perturbation (``None``: nominal).

        :param vehicle: a :class:`~highway_lc.road.traffic.TrafficVehicle` after ``configure_behaviour``
        """
        vehicle.POLITENESS = self.politeness
        if self.idm_spread > 0:
            assert self.rng is not None
            headway, acceleration = np.exp(self.idm_spread * self.rng.standard_normal(2))
            vehicle.TIME_WANTED = vehicle.TIME_WANTED * float(headway)
            vehicle.COMFORT_ACC_MAX = vehicle.COMFORT_ACC_MAX * float(acceleration)
        vehicle.perturbation = None
        if not self.nominal_driver:
            assert self.rng is not None
            vehicle.perturbation = DriverPerturbation(
                self.delay_steps,
                self.brake_check_probability,
                self.brake_check_decel,
                self.brake_check_steps,
                self.rng,
            )
