"""Validating a configuration against the schema (:mod:`highway_lc.config.schema`): one line naming the
first unknown key or invalid value.

The checks of one backend beyond the schema (its env class's extra keys and refusals) need the env
classes: :mod:`highway_lc.envs.backend_config` applies them.
"""

from __future__ import annotations

import difflib
import math
from typing import Any, cast

from highway_lc.config.loading import short_text
from highway_lc.config.schema import ALL_KEYS, Key, plain_value


def _shown(value: Any) -> str:
    """A value as a message shows it: its ``repr``, cut short (a config's value can be huge)."""
    return short_text(repr(value), 80)


def check_value(name: str, key: Key, value: Any, what: str = "config") -> None:
    """Raise ``ValueError`` if ``value`` is not allowed by ``key``; the message names ``what`` key ``name``.

    :param name: the key's name
    :param key: its schema row
    :param value: the value to check (numpy scalars count as Python ones)
    :param what: the schema's name in messages (``config``, ``training config``)
    """
    value = plain_value(value)
    label = f"{what} key {name!r}"
    if value is None:
        if key.nullable:
            return
        raise ValueError(f"{label} must not be null; allowed: {key.range_text()}")
    numeric = any(t in (int, float) for t in key.kind)
    if isinstance(value, bool) and bool not in key.kind:
        raise ValueError(f"{label} must be {key.range_text()}, got the boolean {_shown(value)}")
    if not isinstance(value, key.kind):
        raise ValueError(f"{label} must be of type {key.type_text()}, got {type(value).__name__} {_shown(value)}")
    if numeric and not isinstance(value, bool):
        number = cast(float, value)  # an int or a float: the isinstance check above
        unit = f" {key.unit}" if key.unit != "-" else ""  # "-": dimensionless
        if not math.isfinite(number):  # inf passes the range checks of open-ended keys, NaN passes every comparison
            raise ValueError(f"{label} = {_shown(value)} is not a finite number; allowed: {key.range_text()}{unit}")
        if (key.low is not None and number < key.low) or (key.high is not None and number > key.high):
            raise ValueError(f"{label} = {_shown(value)} is out of range; allowed: {key.range_text()}{unit}")
    if key.choices and value not in key.choices:
        raise ValueError(f"{label} = {_shown(value)}; allowed: {key.range_text()}")


def check_names(names, keys: dict[str, Key], what: str = "config", source: str | None = None) -> None:
    """Raise ``ValueError`` naming the first name that is not a key of ``keys`` (with a "did you mean").

    :param names: the names to check (a config's keys)
    :param keys: the schema
    :param what: the schema's name in messages
    :param source: where the names come from (a file), for the message
    """
    for name in names:
        if not isinstance(name, str):
            raise ValueError(
                f"{what} key {_shown(name)} must be a string, got {type(name).__name__} (in YAML, quote it)"
            )
        if name not in keys:
            close = difflib.get_close_matches(name, list(keys), n=1)
            where = f" in {source}" if source else ""
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"unknown {what} key {_shown(name)}{where}{hint}")


def check_values(config: dict, keys: dict[str, Key], what: str = "config") -> None:
    """:func:`check_value` for every key of ``keys`` that ``config`` sets, in the schema's order."""
    for name, key in keys.items():
        if name in config:
            check_value(name, key, config[name], what)


def _cross_checks(config: dict) -> None:
    """Constraints between keys."""
    lanes, offset = config["lanes_count"], config["start_lane_offset"]
    if offset >= lanes:
        raise ValueError(
            f"config key 'start_lane_offset' = {offset} must be < lanes_count = {lanes}; allowed: [1, {lanes - 1}]"
        )
    # A change needs its duration at up to the speed limit, plus room to react: 150 m per lane to cross.
    minimum = 150.0 * offset
    if config["distance_to_exit"] < minimum:
        raise ValueError(
            f"config key 'distance_to_exit' = {config['distance_to_exit']} m is too short to change "
            f"{offset} lane(s); allowed: >= {minimum:g} m (150 m per lane)"
        )
    ramp_end = config["onramp_position"] + config["onramp_length"]
    if ramp_end > config["distance_to_exit"] - 50.0:
        raise ValueError(
            f"config keys 'onramp_position' + 'onramp_length' = {ramp_end:g} m must end at least 50 m "
            f"before the exit ('distance_to_exit' = {config['distance_to_exit']:g} m)"
        )
    if config["simulation_frequency"] % config["policy_frequency"]:
        raise ValueError(
            "config key 'policy_frequency' must divide 'simulation_frequency' "
            f"(got {config['policy_frequency']} and {config['simulation_frequency']})"
        )
    for name in ("observation", "action"):  # fixed dicts: a typo inside one would otherwise be ignored
        check_names(config[name], {"type": ALL_KEYS[name]}, f"config {name!r}")
    if config["observation"].get("type") != "LaneChangeObservation":
        raise ValueError("config key 'observation' is fixed to {'type': 'LaneChangeObservation'}")
    if config["action"].get("type") != "LaneChangeAction":
        raise ValueError("config key 'action' is fixed to {'type': 'LaneChangeAction'}")
    if config["manual_control"]:
        raise ValueError("config key 'manual_control' is not supported by this environment")
    centering = plain_value(config["centering_position"])
    if len(centering) != 2 or not all(
        isinstance(c, (int, float)) and not isinstance(c, bool) and 0.0 <= c <= 1.0
        for c in centering  # NaN fails too
    ):
        raise ValueError(
            f"config key 'centering_position' must be a pair [x, y] of numbers in [0, 1], got {centering!r}"
        )


def validate_config(config: dict, extra_keys: dict[str, Key] | None = None) -> None:
    """Raise ``ValueError`` naming the first unknown key or invalid value.

    :param config: a full configuration (defaults merged with overrides)
    :param extra_keys: keys a subclass adds to the schema
    """
    keys = {**ALL_KEYS, **(extra_keys or {})}
    check_names(config, keys)
    check_values(config, keys)
    _cross_checks(config)
