"""Compiled stress perturbations of the traffic's drivers: :mod:`highway_lc.road.perturbations`' reaction
latency, brake checks and IDM spread, with a level per env (one batch can train on a mixture of levels).

- **Latency**: a ring of ``delay + 1`` commanded accelerations per vehicle, filled with the first step's
  command (``DriverPerturbation``'s FIFO); the vehicle applies the oldest.
- **Brake checks**: at each simulation step, every traffic vehicle not crashed and not already checking starts
  one with the level's probability, drawn in list order *before* the vehicles act: nothing before a
  vehicle's ``clip_actions`` in the step changes whether it may draw, so the draws are the object model's,
  in its order. The check then applies after the latency, ``min(command, -decel)``.
- **IDM spread**: a new vehicle's time headway and maximum acceleration times ``exp(sigma z)`` each (two
  normal draws, headway first), at reset in creation (slot) order and at each insertion.

Their draws come from each env's second generator, ``perturbations.independent_stream`` of the env's at its
reset, as on the highway-env backend. At a nominal level nothing is drawn and every value is the nominal
one (the IDM reads ``TIME_WANTED`` and ``max_acceleration`` from the vehicle's slot): the same operations
on the same numbers as the kernels without perturbations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from highway_lc import config as config_schema
from highway_lc.backends.batched.geometry import kernel
from highway_lc.backends.batched.state import C_ACC, TIME_WANTED, TRAFFIC
from highway_lc.road.perturbations import driver_parameters

# Columns of the per-env level (``BatchState.driver_params``).
D_DELAY, D_BRAKE_PROBABILITY, D_BRAKE_DECEL, D_BRAKE_STEPS, D_SPREAD = range(5)
#: The stress keys a level may set per env (the kernels implement them).
LEVEL_KEYS = ("traffic_reaction_delay", "brake_check_rate", "brake_check_decel", "brake_check_duration", "idm_spread")


def level_configs(config: dict, levels: list[dict] | None, num_envs: int) -> list[dict]:
    """The full config of each env: ``config`` with the level ``levels[e % len(levels)]`` over it.

    :param config: the batch's full (validated) config
    :param levels: stress overrides (keys of :data:`LEVEL_KEYS`), assigned round-robin; None or []: ``config``
    :param num_envs: envs of the batch
    :raises ValueError: a level that is no mapping, a key no level may set, or an invalid value
    """
    if not levels:
        return [config] * num_envs
    if not isinstance(levels, (list, tuple)):
        raise ValueError(f"the envs' levels must be a list of stress overrides, got {type(levels).__name__}")
    merged = []
    for n, level in enumerate(levels):
        if not isinstance(level, dict):
            raise ValueError(f"level {n} of the envs must be a mapping of stress keys, got {level!r}")
        for key in level:
            if key in config_schema.ALL_KEYS and key not in LEVEL_KEYS:
                raise ValueError(
                    f"config key {key!r} cannot differ between the envs of a batch (a level sets only "
                    f"{', '.join(LEVEL_KEYS)})"
                )
        config_schema.check_names(level, {k: config_schema.ALL_KEYS[k] for k in LEVEL_KEYS}, what="env level")
        full = {**config, **level}
        config_schema.validate_config(full)
        merged.append(full)
    return [merged[e % len(merged)] for e in range(num_envs)]


def level_parameters(configs: list[dict]) -> np.ndarray:
    """Each env's row of the kernels' level (``D_*`` columns) from its full config."""
    return np.array([driver_parameters(c) for c in configs], dtype=np.float64).reshape(len(configs), 5)


def hardest_braking(params: np.ndarray, braking: float) -> np.ndarray:
    """Each env's hardest braking of its traffic [m/s^2] (``worst_case.hardest_braking``): ``braking`` (the
    IDM's limit), or the level's brake checks' deceleration where it brake-checks and that is harder.

    :param params: the envs' levels (``D_*`` columns)
    :param braking: the IDM's braking limit [m/s^2], > 0
    """
    checks = params[:, D_BRAKE_PROBABILITY] > 0
    return np.where(checks, np.maximum(braking, params[:, D_BRAKE_DECEL]), braking)


def draws(params: np.ndarray) -> np.ndarray:
    """Which envs' levels draw random numbers (their drivers need the second generator)."""
    return (params[:, D_BRAKE_PROBABILITY] > 0) | (params[:, D_SPREAD] > 0)


@kernel
def perturb_command(veh, drivers, e: int, i: int) -> None:
    """``DriverPerturbation.apply`` to traffic vehicle i's commanded acceleration, in place (before the
    kinematics clip it, as ``TrafficVehicle.clip_actions`` does)."""
    acceleration, crashed = veh[7], veh[19]
    params, brake_left, command_next, commands = drivers[0], drivers[1], drivers[2], drivers[3]
    if crashed[e, i]:
        return
    delay = int(params[e, D_DELAY])
    if delay > 0:
        length = delay + 1
        if command_next[e, i] == 0:  # the first step: it was already driving so
            for k in range(length):
                commands[e, i, k] = acceleration[e, i]
            command_next[e, i] = 1
        position = command_next[e, i] - 1
        commands[e, i, position] = acceleration[e, i]
        position = (position + 1) % length  # the oldest, next to be overwritten
        command_next[e, i] = position + 1
        acceleration[e, i] = commands[e, i, position]
    if brake_left[e, i] > 0:
        brake_left[e, i] -= 1
        acceleration[e, i] = min(acceleration[e, i], -params[e, D_BRAKE_DECEL])


@njit(cache=True)  # Numba's Generator methods need its runtime
def draw_brake_checks(veh, drivers, rng, e: int) -> None:
    """The brake checks that start at this simulation step in env ``e`` (before the vehicles act)."""
    params = drivers[0]
    probability = params[e, D_BRAKE_PROBABILITY]
    if probability <= 0.0:
        return
    kind, crashed, order, count = veh[15], veh[19], veh[21], veh[22]
    brake_left, brake_checks = drivers[1], drivers[4]
    steps = int(params[e, D_BRAKE_STEPS])
    for a in range(count[e]):
        i = order[e, a]
        if kind[e, i] != TRAFFIC or crashed[e, i] or brake_left[e, i] > 0:
            continue
        if rng.random() < probability:
            brake_left[e, i] = steps
            brake_checks[e] += 1


@njit(cache=True)
def configure_driver(cfg, veh, drivers, rng, e: int, i: int) -> None:
    """``TrafficPerturbations.configure`` of a new traffic vehicle in slot i: nominal IDM values (times the
    spread's factors), no command yet, no brake check."""
    time_wanted, comfort_acc = veh[24], veh[25]
    params, brake_left, command_next = drivers[0], drivers[1], drivers[2]
    time_wanted[e, i], comfort_acc[e, i] = TIME_WANTED, cfg[C_ACC]
    brake_left[e, i] = command_next[e, i] = 0
    sigma = params[e, D_SPREAD]
    if sigma > 0.0:
        headway = math.exp(sigma * rng.standard_normal())
        acceleration = math.exp(sigma * rng.standard_normal())
        time_wanted[e, i] = TIME_WANTED * headway
        comfort_acc[e, i] = cfg[C_ACC] * acceleration


@njit(cache=True)
def configure_arrivals(cfg, veh, drivers, rng, e: int, first: int) -> None:
    """:func:`configure_driver` of the vehicles inserted since list position ``first`` (in insertion order)."""
    order, count = veh[21], veh[22]
    for a in range(first, count[e]):
        configure_driver(cfg, veh, drivers, rng, e, order[e, a])


@njit(cache=True)
def configure_scene(cfg, veh, drivers, rng, e: int) -> None:
    """:func:`configure_driver` of a new scene's traffic, in creation (slot) order; the ego and the obstacle
    get the nominal IDM values."""
    kind, alive, time_wanted, comfort_acc = veh[15], veh[17], veh[24], veh[25]
    for i in range(kind.shape[1]):
        if alive[e, i] and kind[e, i] == TRAFFIC:
            configure_driver(cfg, veh, drivers, rng, e, i)
        else:
            time_wanted[e, i], comfort_acc[e, i] = TIME_WANTED, cfg[C_ACC]
