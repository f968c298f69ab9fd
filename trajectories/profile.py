"""Rest-to-rest link profiles computed by Ruckig and sampled with NumPy.

Ruckig (community edition, one degree of freedom per link, no intermediate waypoints)
returns the time-optimal profile within the speed, acceleration, braking and jerk
limits. Its seven phases are kept as data (durations, and position, velocity and
acceleration at each phase start, jerk in each phase), so that sampling on any time grid
is a vectorised polynomial evaluation identical to Ruckig's own ``at_time``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from .errors import PlanError
from .links import LinkMotion


@dataclass(frozen=True)
class LinkProfile:
    """A computed rest-to-rest profile of one link (SI units).

    Attributes
    ----------
    motion : LinkMotion
        The specification it was computed from.
    phase_durations : numpy.ndarray
        Durations of Ruckig's seven phases [s] (jerk-up, constant acceleration, jerk-down,
        cruise, then the mirror image for braking); with no jerk limit phases 0, 2, 4 and
        6 have zero length.
    p0, v0, a0 : numpy.ndarray
        Position, velocity and acceleration at the start of each phase (8 values, the
        last is the end state).
    jerk : numpy.ndarray
        Constant jerk in each phase (7 values).
    """

    motion: LinkMotion
    phase_durations: np.ndarray
    p0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    jerk: np.ndarray

    @property
    def duration(self) -> float:
        """Time from the start of the move to rest at the end [s]."""
        return float(self._phase_starts[-1])

    @property
    def end_time(self) -> float:
        """Absolute time at which the link comes to rest [s]."""
        return self.motion.start_time + self.duration

    @property
    def _phase_starts(self) -> np.ndarray:
        # Same accumulation order as Ruckig's std::partial_sum, so times agree exactly.
        return np.concatenate(([0.0], np.cumsum(self.phase_durations)))

    def _time_where(self, kind: int) -> float:
        # Classify phases by what they do to the speed magnitude, not by their index:
        # Ruckig lays out acceleration-limited (infinite-jerk) profiles differently.
        speed = np.abs(self.v0)
        change = np.sign(np.round(speed[1:] - speed[:-1], 12))
        moving = (speed[1:] + speed[:-1]) > 0
        return float(np.sum(self.phase_durations[(change == kind) & moving]))

    @property
    def acceleration_time(self) -> float:
        """Time spent speeding up [s]."""
        return self._time_where(1)

    @property
    def steady_time(self) -> float:
        """Time at steady speed [s]."""
        return self._time_where(0)

    @property
    def braking_time(self) -> float:
        """Time spent braking [s]."""
        return self._time_where(-1)

    @property
    def peak_speed(self) -> float:
        """Largest speed magnitude reached [rad/s or m/s]."""
        return float(np.max(np.abs(self.v0)))

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration and jerk at absolute times ``t`` [s].

        Before its start time the link rests at ``motion.start``; after its end it rests at
        ``motion.end``. Inside the move the values are those of Ruckig's ``at_time``.
        """
        t = np.asarray(t, dtype=float)
        starts = self._phase_starts
        tau = np.clip(t - self.motion.start_time, 0.0, starts[-1])
        # Ruckig's at_time: the phase whose start is the last one <= tau (upper_bound - 1).
        k = np.clip(np.searchsorted(starts[1:], tau, side="right"), 0, 6)
        dt = tau - starts[k]
        p, v, a, j = self.p0[k], self.v0[k], self.a0[k], self.jerk[k]
        q = p + dt * (v + dt * (a / 2 + dt * j / 6))
        qd = v + dt * (a + dt * j / 2)
        qdd = a + dt * j
        # At rest outside the move: before it at the start, after it at Ruckig's end state
        # (exactly (end, 0, 0)); the acceleration steps at the start instant as in Ruckig.
        rel = t - self.motion.start_time
        after, rest = rel >= starts[-1], (rel < 0) | (rel >= starts[-1])
        q = np.where(after, self.p0[-1], q)
        qd = np.where(rest, 0.0, qd)
        qdd = np.where(rest, 0.0, qdd)
        jk = np.where(rest, 0.0, j)
        return q, qd, qdd, jk


def _ruckig_trajectory(motion: LinkMotion) -> tuple[Result, Trajectory]:
    """Run Ruckig for one rest-to-rest move."""
    inp = InputParameter(1)
    inp.current_position = [motion.start]
    inp.current_velocity = [0.0]
    inp.current_acceleration = [0.0]
    inp.target_position = [motion.end]
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [motion.max_speed]
    # Ruckig's limits act on the signed acceleration; speeding up in the direction of
    # travel and braking use opposite signs, so map them by the direction of the move.
    if motion.end >= motion.start:
        inp.max_acceleration = [motion.max_acceleration]
        inp.min_acceleration = [-motion.max_braking]
    else:
        inp.max_acceleration = [motion.max_braking]
        inp.min_acceleration = [-motion.max_acceleration]
    # An infinite jerk limit is Ruckig's own switch to acceleration-limited profiles.
    inp.max_jerk = [motion.max_jerk]
    trajectory = Trajectory(1)
    result = Ruckig(1).calculate(inp, trajectory)
    return result, trajectory


def compute_profile(motion: LinkMotion, *, name: str = "link") -> LinkProfile:
    """Compute the time-optimal rest-to-rest profile of one link with Ruckig.

    Parameters
    ----------
    motion : LinkMotion
        Start and end coordinate and the limits, in SI units.
    name : str
        Link name, used in error messages.

    Returns
    -------
    LinkProfile

    Raises
    ------
    PlanError
        If Ruckig cannot compute the profile.
    """
    try:
        result, trajectory = _ruckig_trajectory(motion)
    except RuckigError as exc:  # inputs it cannot plan (e.g. 1e16 rad away)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PlanError(f"link '{name}': Ruckig cannot plan this move ({first}); check its "
                        "start, end and limits") from None
    if result not in (Result.Working, Result.Finished):
        raise PlanError(f"link '{name}': Ruckig could not compute a profile ({result})")
    prof = trajectory.profiles[0][0]
    if prof.brake.duration != 0.0:  # cannot happen for a start at rest
        raise PlanError(f"link '{name}': unexpected braking pre-phase from Ruckig")
    return LinkProfile(
        motion=motion,
        phase_durations=np.array(prof.t, dtype=float),
        p0=np.array(prof.p, dtype=float),
        v0=np.array(prof.v, dtype=float),
        a0=np.array(prof.a, dtype=float),
        jerk=np.array(prof.j, dtype=float),
    )


def ruckig_at_time(motion: LinkMotion, t: float) -> tuple[float, float, float]:
    """Reference: Ruckig's own ``at_time`` at one absolute time ``t`` [s] (slow; tests).

    Before the start time the link is at rest at its start coordinate.
    """
    if t < motion.start_time:
        return motion.start, 0.0, 0.0
    _, trajectory = _ruckig_trajectory(motion)
    p, v, a = trajectory.at_time(t - motion.start_time)
    return p[0], v[0], a[0]
