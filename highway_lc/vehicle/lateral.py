"""Jerk-bounded lateral trajectories: quintic polynomials from any lateral state to a lane centre.

A lane change, an abort and a resumed change are all one thing here: a quintic ``y(t)`` that starts at
the vehicle's current lateral position, speed and acceleration (so acceleration is continuous when a
manoeuvre is reversed) and ends at rest on a lane centre. Its duration is the shortest one, from the
nominal duration up, whose peak lateral acceleration and jerk stay within the bounds.

**Feasibility at low speed: a time-scaled quintic.** A car moves sideways only by moving forward: its
lateral speed is at most ``v * tan(theta_max)`` for a bounded heading ``theta_max`` (config key
``max_heading``). The quintic ``q`` is a plan in its own *plan time* ``s``; the vehicle follows its path
exactly, but the plan's clock advances at a rate ``r <= 1`` per second of simulated time, so that the
lateral speed ``r * q'(s)`` never exceeds ``v * tan(theta_max)``. Where speed allows it
(``|q'| <= v tan(theta_max)``: above 5.7 m/s for a 4 s change of a 3.75 m lane at the default 0.3 rad)
``r = 1``, and the motion is the unchanged time quintic, with its duration, acceleration and jerk.
Slower, the same path takes longer; at standstill the plan freezes until the car moves again.
Reversing a manoeuvre re-plans from the plan-time state ``(q, q', q'')`` at the current ``s``; the rate
depends only on ``|q'|`` and ``v``, so the physical lateral speed stays continuous.

Why this model and not a path parametrised in distance or a bicycle model tracking the plan: it keeps
the paper's 4 s quintic *exactly* wherever that is feasible, needs no tracking controller (nothing
new to tune, no tracking error), and keeps the plan the single lateral truth shared by aborts, the
shield's prediction and the SUMO backend. :func:`time_scaled_step` is the per-step update, a pure
function of scalars, which the ego and the shield both call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Resolution of the duration search [s].
DURATION_STEP = 0.1
#: Samples per trajectory used to check the bounds.
CHECK_SAMPLES = 64


def quintic_coefficients(T: float, y0: float, v0: float, a0: float, y1: float) -> tuple:
    """c_0 .. c_5 of the quintic from (y0, v0, a0) to (y1, 0, 0) in T seconds (scalar code: the batched
    backend compiles this very function)."""
    # The powers as products: Python's ``T**3`` is the C library's pow, Numba's repeated multiplication,
    # which round differently (the batched ego's plans parted from these by an ulp).
    T2 = T * T
    T3 = T2 * T
    T4 = T3 * T
    T5 = T4 * T
    d = y1 - y0 - v0 * T - 0.5 * a0 * T2
    dv = -v0 - a0 * T
    da = -a0
    # Solve for c3, c4, c5 (closed form of the standard boundary-value problem).
    c3 = (10 * d - 4 * dv * T + 0.5 * da * T2) / T3
    c4 = (-15 * d + 7 * dv * T - da * T2) / T4
    c5 = (6 * d - 3 * dv * T + 0.5 * da * T2) / T5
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
        """Lateral position, speed, acceleration and jerk at (plan) time t."""
        return quintic_state(*self.coefficients, self.t0, self.duration, t)

    def step(
        self,
        clock: float,
        speed: float,
        dt: float,
        tan_max_heading: float,
        lateral_speed: float,
        lateral_acceleration: float,
    ) -> tuple[float, ...]:
        """:func:`time_scaled_step` on this profile (the same parameters after the profile's own)."""
        return time_scaled_step(
            *self.coefficients,
            self.t0,
            self.duration,
            clock,
            speed,
            dt,
            tan_max_heading,
            lateral_speed,
            lateral_acceleration,
        )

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


def quintic_state(
    c0: float, c1: float, c2: float, c3: float, c4: float, c5: float, t0: float, duration: float, t: float
) -> tuple[float, float, float, float]:
    """Position, speed, acceleration and jerk of ``q(t) = sum_k c_k tau^k``, ``tau = clip(t - t0, 0, duration)``.

    After the end the profile is at rest: speed, acceleration and jerk are 0.

    :param c0: coefficient c_0 (``c1`` .. ``c5`` likewise)
    :param t0: start time [s]
    :param duration: duration [s]
    :param t: (plan) time [s]
    """
    tau = min(max(t - t0, 0.0), duration)
    y = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
    if t - t0 >= duration:
        return y, 0.0, 0.0, 0.0
    v = c1 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
    a = 2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
    j = 6 * c3 + tau * (24 * c4 + tau * 60 * c5)
    return y, v, a, j


def progress_rate(plan_speed: float, speed: float, tan_max_heading: float) -> float:
    """Rate of the plan's clock: 1, or less where the plan asks for more lateral speed than is feasible.

    ``rho = 1 if |plan_speed| <= speed * tan_max_heading else speed * tan_max_heading / |plan_speed|``

    :param plan_speed: the plan's lateral speed ``q'(s)`` [m/s]
    :param speed: longitudinal speed [m/s] (>= 0)
    :param tan_max_heading: tan of the heading bound
    """
    cap = max(speed, 0.0) * tan_max_heading
    return 1.0 if abs(plan_speed) <= cap else cap / abs(plan_speed)


def time_scaled_step(
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    t0: float,
    duration: float,
    clock: float,
    speed: float,
    dt: float,
    tan_max_heading: float,
    lateral_speed: float,
    lateral_acceleration: float,
) -> tuple[float, float, float, float, float, float]:
    """One step of the time-scaled quintic: the lateral state after ``dt`` at longitudinal speed ``speed``.

    With ``q`` the quintic (:func:`quintic_state`), ``rho`` the rate (:func:`progress_rate`) and ``v`` the
    longitudinal speed over the step (the one that moves x by ``v dt``)::

        r       = min(rho(q'(s), v), rho(q'(s + dt), v))   # both ends: no sideways creep at standstill
        s_new   = s + r dt                                 # the plan's clock
        rho_new = rho(q'(s_new), v)
        y       = q(s_new)
        vy      = rho_new q'(s_new)                        # |vy| <= v tan(theta_max), exactly
        ay, jy  = q''(s_new), q'''(s_new)                  if r == rho_new == 1 (the unscaled quintic)
                  (vy - vy_prev) / dt, (ay - ay_prev) / dt otherwise (includes the rate's own change)
        heading = atan2(vy, max(v, 1e-3))                  # |heading| <= theta_max

    :param c0: quintic coefficient c_0 (``c1`` .. ``c5`` likewise)
    :param t0: the quintic's start (plan) time [s]
    :param duration: its duration [s]
    :param clock: plan time ``s`` before the step [s]
    :param speed: longitudinal speed during the step [m/s] (>= 0)
    :param dt: step [s]
    :param tan_max_heading: tan of the heading bound
    :param lateral_speed: ``vy`` before the step [m/s]
    :param lateral_acceleration: ``ay`` before the step [m/s^2]
    :return: ``(s_new, y, vy, ay, jy, heading)``
    """
    plan_speed_now = quintic_state(c0, c1, c2, c3, c4, c5, t0, duration, clock)[1]
    plan_speed_ahead = quintic_state(c0, c1, c2, c3, c4, c5, t0, duration, clock + dt)[1]
    rate = min(
        progress_rate(plan_speed_now, speed, tan_max_heading), progress_rate(plan_speed_ahead, speed, tan_max_heading)
    )
    clock += rate * dt
    y, plan_speed, plan_acceleration, plan_jerk = quintic_state(c0, c1, c2, c3, c4, c5, t0, duration, clock)
    rate_new = progress_rate(plan_speed, speed, tan_max_heading)
    vy = rate_new * plan_speed
    if rate == 1.0 and rate_new == 1.0:
        ay, jy = plan_acceleration, plan_jerk
    else:
        ay = (vy - lateral_speed) / dt
        jy = (ay - lateral_acceleration) / dt
    return clock, y, vy, ay, jy, math.atan2(vy, max(speed, 1e-3))
