"""A fast drop-in replacement of highway-env's ``Road``, with the same results up to rounding.

highway-env's stock :class:`~highway_env.road.road.Road` spends nearly all of a dense simulation in
O(N^2) Python: ``neighbour_vehicles`` projects every vehicle on every searched lane for every query,
``Road.step`` tests every pair of vehicles for a collision, and every vehicle relocates itself on every
lane of the network after each step, all with NumPy calls on 2-vectors and scalars.

:class:`FastRoad` answers the same questions with the same floating-point operations, in the same
order, but

- keeps a *snapshot* of the scene per simulation step: for each searched lane, the objects on it
  (same ``on_lane(margin=1)`` test) sorted by their longitudinal coordinate, so that a neighbour query
  is a bisection plus a short scan (ties and the stock loop's first-match-over-connected-lanes rule
  are reproduced exactly);
- runs a sort-and-sweep broad phase on x before the stock collision test, and calls
  ``handle_collisions`` for the surviving pairs in the stock (i, j) order; a pair it drops is one whose
  stock spherical pre-check (``distance > (d1 + d2) / 2 + speed * dt``) would have failed, which makes
  ``handle_collisions`` a no-op;
- gives the vehicles on it a fast subclass (see :func:`fast_vehicle_class`) whose IDM / MOBIL,
  steering, kinematics and lane-localisation code does scalar ``math`` instead of NumPy. Only methods
  the vehicle's class inherits unchanged from highway-env are replaced, so subclass overrides (such as
  ``TrafficVehicle.change_lane_policy``) still run.

Every replaced formula performs the same IEEE-754 operations in the same order as the stock one
when NumPy evaluates ``np.dot(a, b)`` of 2-vectors as ``a[0] * b[0] + a[1] * b[1]`` and its scalar
``sin``, ``tan``, ``arctan``, ``arctan2``, ``power`` ... as the C library does. What that buys, on
every CPU NumPy supports:

- FastRoad's own arithmetic is the same everywhere (Python floats and ``math``: one rounding per
  operation, never a fused multiply-add);
- against a stock road whose NumPy computes that way (no FMA, no SIMD maths), trajectories are
  bit-identical;
- where NumPy rounds differently (BLAS dot products with fused multiply-add on x86-64 with FMA3 and
  ARM64, NumPy's SIMD ``tan`` / ``arctan`` / ``power`` on AVX-512), states differ in the last bits
  (the tests bound them by 1e-9 over 300 steps) and all discrete events (vehicles, lanes, lane changes, crashes,
  episode ends) are the same on the tested seeds. A decision exactly at a threshold could in principle
  go the other way; none has been observed.

``tests/test_fast_road.py`` checks exactly that, with stock references computing in both float
behaviours (``tests/float_reference.py``), and mutation tests show the checks catch a wrong fast road.

Assumptions (the stock simulation loop satisfies them): positions do not change while
:meth:`FastRoad.act` runs; lanes are not mutated after they are added to the network.

:func:`accelerate` puts a FastRoad into highway-env's own environments.

Modules: :mod:`~.lanes` (scalar lane maths), :mod:`~.geometry_cache` (each lane's geometry, cached),
:mod:`~.collisions` (the collision broad phase), :mod:`~.road` (:class:`FastRoad`), :mod:`~.vehicles` (the fast
vehicle methods, their class factory and pickling), :mod:`~.acceleration` (:func:`accelerate`).
"""

from __future__ import annotations

from highway_lc.backends.fast_road.acceleration import accelerate
from highway_lc.backends.fast_road.lanes import _power  # noqa: F401  (its identities are tested from here)
from highway_lc.backends.fast_road.road import FastRoad
from highway_lc.backends.fast_road.vehicles import fast_vehicle_class, steering_angle

__all__ = ["FastRoad", "accelerate", "fast_vehicle_class", "steering_angle"]
