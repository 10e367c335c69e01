"""Jerk-bounded lateral trajectories: quintic polynomials from any lateral state to a lane centre.

A lane change, an abort and a resumed change are all one thing here: a quintic ``y(t)`` that starts at
the vehicle's current lateral position, speed and acceleration (so acceleration is continuous when a
manoeuvre is reversed) and ends at rest on a lane centre. Its duration is the shortest one, from the
nominal duration up, whose peak lateral acceleration and jerk stay within the bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Resolution of the duration search [s].
DURATION_STEP = 0.1
#: Samples per trajectory used to check the bounds.
CHECK_SAMPLES = 64


def quintic_coefficients(T: float, y0: float, v0: float, a0: float, y1: float) -> tuple:
    """c_0 .. c_5 of the quintic from (y0, v0, a0) to (y1, 0, 0) in T seconds (scalar code: the batched
    backend compiles this very function)."""
    d = y1 - y0 - v0 * T - 0.5 * a0 * T**2
    dv = -v0 - a0 * T
    da = -a0
    # Solve for c3, c4, c5 (closed form of the standard boundary-value problem).
    c3 = (10 * d - 4 * dv * T + 0.5 * da * T**2) / T**3
    c4 = (-15 * d + 7 * dv * T - da * T**2) / T**4
    c5 = (6 * d - 3 * dv * T + 0.5 * da * T**2) / T**5
    return (y0, v0, 0.5 * a0, c3, c4, c5)


@dataclass(frozen=True)
class QuinticProfile:
    """``y(t0 + tau) = sum_k c_k tau^k`` for ``0 <= tau <= duration``, then constant.

    :param t0: start time [s]
    :param duration: duration [s]
    :param coefficients: c_0 .. c_5
    """

    t0: float
    duration: float
    coefficients: tuple[float, float, float, float, float, float]

    @classmethod
    def between(cls, t0: float, duration: float, y0: float, v0: float, a0: float, y1: float) -> QuinticProfile:
        """The quintic from (y0, v0, a0) at t0 to (y1, 0, 0) at t0 + duration."""
        return cls(t0, duration, quintic_coefficients(duration, y0, v0, a0, y1))

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration

    def state(self, t: float) -> tuple[float, float, float, float]:
        """Lateral position, speed, acceleration and jerk at time t."""
        tau = min(max(t - self.t0, 0.0), self.duration)
        c0, c1, c2, c3, c4, c5 = self.coefficients
        y = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
        if t - self.t0 >= self.duration:
            return y, 0.0, 0.0, 0.0
        v = c1 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
        a = 2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
        j = 6 * c3 + tau * (24 * c4 + tau * 60 * c5)
        return y, v, a, j

    def peaks(self) -> tuple[float, float]:
        """Peak |acceleration| and |jerk| over the profile."""
        taus = np.linspace(0.0, self.duration, CHECK_SAMPLES)
        _, _, c2, c3, c4, c5 = self.coefficients
        a = 2 * c2 + taus * (6 * c3 + taus * (12 * c4 + taus * 20 * c5))
        j = 6 * c3 + taus * (24 * c4 + taus * 60 * c5)
        return float(np.max(np.abs(a))), float(np.max(np.abs(j)))


def plan_lateral(
    t0: float,
    y0: float,
    v0: float,
    a0: float,
    y1: float,
    nominal_duration: float,
    max_acceleration: float,
    max_jerk: float,
) -> QuinticProfile:
    """Shortest quintic to ``y1`` that keeps within the bounds, no shorter than ``nominal_duration``.

    :param t0: start time [s]
    :param y0: lateral position [m]
    :param v0: lateral speed [m/s]
    :param a0: lateral acceleration [m/s^2]
    :param y1: lateral position to reach, at rest [m]
    :param nominal_duration: the shortest allowed duration [s]
    :param max_acceleration: bound on |lateral acceleration| [m/s^2]
    :param max_jerk: bound on |lateral jerk| [m/s^3]
    :return: the profile
    """
    duration = max(nominal_duration, DURATION_STEP)
    best, best_excess = None, np.inf
    for _ in range(int(4 * nominal_duration / DURATION_STEP) + 40):
        profile = QuinticProfile.between(t0, duration, y0, v0, a0, y1)
        acc, jerk = profile.peaks()
        excess = max(acc / max_acceleration, jerk / max_jerk)
        if excess <= 1.0:
            return profile
        if excess < best_excess:
            best, best_excess = profile, excess
        duration += DURATION_STEP
    # Unreachable within bounds (e.g. a huge initial acceleration): the least violating profile.
    return best
