"""Reference float behaviours of NumPy, so the fast road is checked against more than this CPU's.

highway-env's stock road computes 2-vector dot products and norms with NumPy (BLAS: one fused
multiply-add on CPUs that have it, x86-64 with FMA3 or ARM64; a rounded product and a sum otherwise)
and scalar ``sin``, ``tan``, ``arctan``, ``arctan2``, ``arcsin``, ``power`` with NumPy's own SIMD code
on some CPUs (AVX-512, NEON), the C library's on others. These differ in the last bits. FastRoad uses
Python's ``math`` (the C library) and plain IEEE operations on every CPU.

:func:`use_float_model` makes NumPy compute those operations one way for the duration of a test:

- ``"native"``: NumPy as it is on this machine (nothing patched);
- ``"plain"``: as on a CPU with neither FMA nor SIMD maths: products rounded before the sum, the C
  library's functions. FastRoad must then give the stock road's results bit for bit, on any CPU;
- ``"fused"``: dot products and norms as ``fma(x1, y1, x0 * y0)`` (exactly what OpenBLAS's FMA
  kernels return for 2-vectors), the C library's functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

FLOAT_MODELS = ("native", "plain", "fused")


def fma(a: float, b: float, c: float) -> float:
    """``a * b + c`` rounded once (``math.fma`` is Python >= 3.13).

    Before 3.13: exact integer arithmetic on the floats' ratios (their denominators are powers of
    two), and Python's int / int true division, which rounds correctly.
    """
    if hasattr(math, "fma"):
        return math.fma(a, b, c)
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return a * b + c  # inf or nan involved: no rounding question
    na, da = a.as_integer_ratio()
    nb, db = b.as_integer_ratio()
    nc, dc = c.as_integer_ratio()
    return (na * nb * dc + nc * da * db) / (da * db * dc)


def plain_dot2(x0: float, x1: float, y0: float, y1: float) -> float:
    return x0 * y0 + x1 * y1


def fused_dot2(x0: float, x1: float, y0: float, y1: float) -> float:
    return fma(x1, y1, x0 * y0)


def _is_2vector(x: object) -> bool:
    return isinstance(x, np.ndarray) and x.shape == (2,) and x.dtype == np.float64


def _is_scalar(x: object) -> bool:
    return isinstance(x, (float, int, np.floating, np.integer)) and not isinstance(x, bool)


def _libm(function: Callable[..., float]) -> Callable[..., float]:
    """The C library's function, NaN where it raises (NumPy's convention)."""

    def call(*args: float) -> float:
        try:
            return function(*args)
        except (ValueError, OverflowError):
            return math.nan

    return call


def _libm_power(x: float, e: float) -> float:
    """NumPy's float64 power without SIMD: its special cases, else the C library's ``pow``."""
    if e == 2:
        return x * x
    if e == 0.5:
        return math.sqrt(x) if x >= 0 else math.nan
    if e == -1:
        return 1.0 / x if x != 0 else math.copysign(math.inf, x)
    return _libm(math.pow)(x, e)


_SCALAR_FUNCTIONS = {
    "sin": _libm(math.sin),
    "cos": _libm(math.cos),
    "tan": _libm(math.tan),
    "arctan": _libm(math.atan),
    "arcsin": _libm(math.asin),
    "arctan2": _libm(math.atan2),
    "power": _libm_power,
}


def use_float_model(monkeypatch, model: str) -> None:
    """Make NumPy's 2-vector ``dot`` / ``linalg.norm`` and scalar functions follow ``model``.

    Only 2-vectors of float64 and scalar arguments are redirected; anything else reaches NumPy.

    :param monkeypatch: pytest's fixture (undone at the end of the test)
    :param model: one of :data:`FLOAT_MODELS`
    """
    if model not in FLOAT_MODELS:
        raise ValueError(f"unknown float model {model!r}; expected one of {FLOAT_MODELS}")
    if model == "native":
        return
    dot2 = fused_dot2 if model == "fused" else plain_dot2
    numpy_dot, numpy_norm = np.dot, np.linalg.norm

    def dot(a, b, *args, **kwargs):
        if not args and not kwargs and _is_2vector(a) and _is_2vector(b):
            return np.float64(dot2(float(a[0]), float(a[1]), float(b[0]), float(b[1])))
        return numpy_dot(a, b, *args, **kwargs)

    def norm(x, *args, **kwargs):  # NumPy: sqrt(x.dot(x)) for a vector
        if not args and not kwargs and _is_2vector(x):
            x0, x1 = float(x[0]), float(x[1])
            return np.float64(math.sqrt(dot2(x0, x1, x0, x1)))
        return numpy_norm(x, *args, **kwargs)

    monkeypatch.setattr(np, "dot", dot)
    monkeypatch.setattr(np.linalg, "norm", norm)
    for name, scalar in _SCALAR_FUNCTIONS.items():
        monkeypatch.setattr(np, name, _scalar_or_numpy(scalar, getattr(np, name)))


def _scalar_or_numpy(scalar: Callable[..., float], ufunc: Callable) -> Callable:
    def call(*args, **kwargs):
        if not kwargs and all(map(_is_scalar, args)):
            return np.float64(scalar(*map(float, args)))
        return ufunc(*args, **kwargs)

    return call
