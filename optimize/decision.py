"""The decision vector: which variables are free, their bounds and start, and the
candidate (pre-tension and link timing) each vector stands for.

Numbers of order 1-10 for IPOPT, in the parameter set's units: the pre-tension [kN] and,
per moving link, its start time and the durations of its acceleration, steady and
braking phases [s]. The speed, acceleration and braking limits Ruckig needs follow in
closed form (``limits_from_phases``), so the cycle time is a linear constraint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from anchorsim.trajectories import LINK_NAMES

from .evaluate import Candidate
from .profiles import trapezoid
from .site import Site

MIN_PHASE_S = 0.05  # shortest acceleration or braking phase


@dataclass(frozen=True)
class Layout:
    """Which variables are free, their bounds and start values (boundary units)."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    start: np.ndarray
    moving: tuple[str, ...]
    free_pretension: bool
    free_timing: bool
    fixed: Candidate
    distances: dict[str, float] = field(default_factory=dict)

    @property
    def first_timing(self) -> int:
        """Index of the first timing variable."""
        return 1 if self.free_pretension else 0


def layout(site: Site, mode: str) -> Layout:
    """Decision variables for ``mode`` = 'both', 'pretension' or 'timing'."""
    base = site.baseline
    pre = site.params["pretension_kN"]
    lo_s, hi_s = site.pretension_range_kN
    names, lower, upper, start = [], [], [], []
    free_s = mode in ("both", "pretension")
    free_t = mode in ("both", "timing")
    if free_s:
        names.append("pretension_kN")
        lower.append(lo_s)
        upper.append(hi_s)
        start.append(min(max(pre, lo_s), hi_s))
    moving = tuple(n for n in LINK_NAMES if site.links[n].end != site.links[n].start)
    distances = {n: abs(site.links[n].end - site.links[n].start) for n in LINK_NAMES}
    timing = {}
    for n in LINK_NAMES:
        lim, m = site.links[n], base.links[n]
        t = (m.start_time, min(m.max_speed, lim.max_speed),
             min(m.max_acceleration, lim.max_acceleration), min(m.max_braking, lim.max_braking))
        timing[n] = t
        if free_t and n in moving:
            tr = trapezoid(t[0], distances[n], *t[1:])
            names += [f"{n}.start_time_s", f"{n}.acceleration_s", f"{n}.steady_s",
                      f"{n}.braking_s"]
            lower += [0.0, MIN_PHASE_S, 0.0, MIN_PHASE_S]
            upper += [site.cycle_time] * 4
            start += [tr.start_time, tr.acceleration_time, tr.steady_time, tr.braking_time]
    return Layout(tuple(names), np.array(lower), np.array(upper), np.array(start), moving,
                  free_s, free_t, Candidate(pre, timing), distances)


def limits_from_phases(distance: float, ta, tc, tb):
    """Speed, acceleration and braking of the trapezoid with these phases (Ruckig, given
    exactly these limits, returns exactly these phases)."""
    s = ta / 2 + tc + tb / 2
    v = distance / s
    return v, v / ta, v / tb


def limits_jacobian(distance: float, ta: float, tc: float, tb: float) -> np.ndarray:
    """d(t0, v, a, b) / d(t0, T_a, T_c, T_b)."""
    s = ta / 2 + tc + tb / 2
    d = distance
    return np.array([
        [1.0, 0.0, 0.0, 0.0],
        [0.0, -d / (2 * s**2), -d / s**2, -d / (2 * s**2)],
        [0.0, -d / (s * ta**2) - d / (2 * s**2 * ta), -d / (s**2 * ta), -d / (2 * s**2 * ta)],
        [0.0, -d / (2 * s**2 * tb), -d / (s**2 * tb), -d / (s * tb**2) - d / (2 * s**2 * tb)],
    ])


def candidate(lay: Layout, z: np.ndarray) -> Candidate:
    """Decision vector -> candidate."""
    z = np.asarray(z, dtype=float).ravel()
    pre = z[0] if lay.free_pretension else lay.fixed.pretension_kN
    timing = dict(lay.fixed.timing)
    if lay.free_timing:
        i = lay.first_timing
        for n in lay.moving:
            timing[n] = (z[i], *limits_from_phases(lay.distances[n], z[i + 1], z[i + 2],
                                                   z[i + 3]))
            i += 4
    return Candidate(float(pre), timing)


def gentle_start(site: Site, lay: Layout) -> np.ndarray:
    """A second start: every moving link from t = 0, spread over 95 % of the cycle time as
    a triangle (the smallest acceleration that gets there); the baseline pre-tension."""
    z = lay.start.copy()
    if not lay.free_timing:
        return z
    half = 0.95 * site.cycle_time / 2
    i = lay.first_timing
    for _ in lay.moving:
        z[i : i + 4] = [0.0, half, 0.0, half]
        i += 4
    return np.clip(z, lay.lower, lay.upper)


__all__ = ["Layout", "candidate", "gentle_start", "layout", "limits_from_phases",
           "limits_jacobian"]
