""":func:`accelerate`: a FastRoad in one instance of highway-env's own environments."""

from __future__ import annotations

from typing import Any

from highway_env.road.road import Road

from highway_lc.backends.fast_road.road import FastRoad


def accelerate(env: Any) -> Any:
    """Make a highway-env environment simulate on a :class:`FastRoad` (same results up to rounding, faster).

    Only this environment instance is changed: its ``_reset`` is wrapped so that after every reset
    ``env.unwrapped.road`` is converted in place to a FastRoad (same network, vehicles, objects,
    ``np_random``, ``record_history`` and ``neighbour_vehicles_connected_lanes``). No highway-env class
    is patched.

    :param env: a highway-env environment (wrapped or not) whose road is a stock ``Road``
    :return: ``env`` itself
    """
    base = env.unwrapped
    if getattr(base, "_fast_road_accelerated", False):
        return env
    original_reset = base._reset

    def _reset(*args: Any, **kwargs: Any) -> Any:
        result = original_reset(*args, **kwargs)
        if base.road is not None and type(base.road) is Road:
            FastRoad.convert(base.road)
        return result

    base._reset = _reset
    base._fast_road_accelerated = True
    if getattr(base, "road", None) is not None and type(base.road) is Road:
        FastRoad.convert(base.road)
    return env
