"""The profile family the optimiser searches: Ruckig's rest-to-rest trapezoids.

For a move of length ``D`` with speed limit ``v``, acceleration limit ``a`` and braking
limit ``b`` and no jerk limit, Ruckig's time-optimal profile is a trapezoid that
reaches ``v`` (or a triangle peaking at ``sqrt(2 D a b / (a + b))`` when it cannot):
phases ``T_a = v_p / a``, ``T_c = (D - v_p^2/(2a) - v_p^2/(2b)) / v_p``, ``T_b = v_p / b``.
The optimiser varies the limits and the start time; the exported plan gives Ruckig the
same limits, so Ruckig reproduces the same phases (tested).

Inside the optimiser the link acceleration is smoothed by a triangular moving average of
base ``width`` seconds (default 5 ms, ≫ the step): sampled at the RK4 stage times, a step
in acceleration would otherwise make the simulation piecewise constant in the phase times
and their gradient meaningless (a single box leaves kinks where samples meet its edges).
Positions and speeds stay those of the trapezoid outside ``width / 2`` of each corner,
and the end point is exact; the re-simulation of the exported (unsmoothed) plan checks
the effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

SMOOTHING_WIDTH = 5e-3  # [s]


@dataclass(frozen=True)
class Trapezoid:
    """Resolved phases of one link's move (SI, times in s)."""

    start_time: float
    acceleration_time: float
    steady_time: float
    braking_time: float
    peak_speed: float

    @property
    def end_time(self) -> float:
        """When the link comes to rest [s]."""
        return self.start_time + self.acceleration_time + self.steady_time + self.braking_time


def phases(distance: float | ca.SX, v: float | ca.SX, a: float | ca.SX,
           b: float | ca.SX):
    """Peak speed and phase durations of Ruckig's time-optimal trapezoid."""
    symbolic = isinstance(v, ca.MX | ca.SX)
    fmin, sqrt = (ca.fmin, ca.sqrt) if symbolic else (min, math.sqrt)
    vp = fmin(v, sqrt(2 * distance * a * b / (a + b)))
    ta, tb = vp / a, vp / b
    tc = (distance - vp**2 / (2 * a) - vp**2 / (2 * b)) / vp
    return vp, ta, tc, tb


def trapezoid(start_time: float, distance: float, v: float, a: float, b: float) -> Trapezoid:
    """Numeric phases of one move (``distance`` > 0)."""
    vp, ta, tc, tb = phases(distance, v, a, b)
    return Trapezoid(start_time, ta, max(tc, 0.0), tb, vp)


def _box_integrals(x: ca.SX, c: float) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Step and its 1st-3rd integrals, each smoothed by a box of width ``c`` (exact)."""
    y = ca.fmin(ca.fmax(x + c / 2, 0), c)
    u = ca.fmax(x - c / 2, 0)
    return (y / c, y**2 / (2 * c) + u, y**3 / (6 * c) + u**2 / 2 + u * c / 2,
            y**4 / (24 * c) + c**2 * u / 6 + u**3 / 6 + u**2 * c / 4)


def _smoothed(x: ca.SX, w: float) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Step, ramp and half-parabola smoothed by a triangle of base ``w`` (two boxes of
    ``w / 2``): the acceleration becomes C1 in time and in the phase times, so that sampled
    at fixed stage times it is differentiable in the decision variables (no kinks)."""
    c = w / 2
    hi, lo = _box_integrals(x + c / 2, c), _box_integrals(x - c / 2, c)
    return tuple((hi[i + 1] - lo[i + 1]) / c for i in range(3))  # type: ignore[return-value]


def link_motion_expr(t: ca.SX, start: ca.SX, end: ca.SX, t0: ca.SX, v: ca.SX, a: ca.SX,
                     b: ca.SX, width: float = SMOOTHING_WIDTH) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Smoothed (q, q', q'') at times ``t`` of a move from ``start`` to ``end``.

    ``start`` and ``end`` may be symbolic; a move of zero length stays at rest.
    """
    distance = ca.fabs(end - start)
    sign = ca.sign(end - start)
    vp, ta, _, tb = phases(distance, v, a, b)
    # A zero-length move: every phase has zero length, and no 0/0 on the way.
    tc = ca.fmax(distance - vp**2 / (2 * a) - vp**2 / (2 * b), 0) / ca.fmax(vp, 1e-12)
    t1 = t0 + ta
    t2 = t1 + tc
    t3 = t2 + tb
    parts = [_smoothed(t - tk, width) for tk in (t0, t1, t2, t3)]
    acc = a * (parts[0][0] - parts[1][0]) - b * (parts[2][0] - parts[3][0])
    vel = a * (parts[0][1] - parts[1][1]) - b * (parts[2][1] - parts[3][1])
    pos = a * (parts[0][2] - parts[1][2]) - b * (parts[2][2] - parts[3][2])
    return start + sign * pos, sign * vel, sign * acc


def trapezoid_samples(t: np.ndarray, start: float, end: float, tr: Trapezoid) -> np.ndarray:
    """Exact (unsmoothed) trapezoid (q, q', q'') at times ``t``, shape (3, n)."""
    t = np.asarray(t, dtype=float)
    d = abs(end - start)
    sign = 1.0 if end >= start else -1.0
    a = tr.peak_speed / tr.acceleration_time if tr.acceleration_time > 0 else 0.0
    b = tr.peak_speed / tr.braking_time if tr.braking_time > 0 else 0.0
    t1 = tr.start_time + tr.acceleration_time
    t2 = t1 + tr.steady_time
    t3 = t2 + tr.braking_time
    tau = t - tr.start_time
    q = np.select(
        [t < tr.start_time, t < t1, t < t2, t < t3],
        [0.0, a * tau**2 / 2, a * tr.acceleration_time**2 / 2 + tr.peak_speed * (t - t1),
         d - b * (t3 - t) ** 2 / 2], d)
    qd = np.select([t < tr.start_time, t < t1, t < t2, t < t3],
                   [0.0, a * tau, tr.peak_speed, b * (t3 - t)], 0.0)
    qdd = np.select([t < tr.start_time, t < t1, t < t2, t < t3], [0.0, a, 0.0, -b], 0.0)
    return np.vstack([start + sign * q, sign * qd, sign * qdd])
