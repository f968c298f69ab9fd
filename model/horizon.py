"""What a run covers, the same in every command: one operation, or many cycles there and
back, and the settling after the last move. The verdict is over all of it."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import Any

from anchorsim.trajectories import MotionPlan, mirrored

from .parameters import ParameterError

# [s] the crane at rest after the last move, judged too, where a task names no settling
# time ([task] settle_time_s): the machine and the log still sway (docs/model.md). Commands
# then go on until the machine rests, up to rest.DEFAULT_SETTLE_MAX_S.
DEFAULT_SETTLE_S = 2.0


@dataclass(frozen=True)
class Horizon:
    """The time a run simulates and judges.

    Attributes
    ----------
    leg_s : float or None
        One operation: the plan, then the crane at rest until ``leg_s`` [s] (a site's
        ``[task] cycle_time_s``); None: the plan's own duration. Over many cycles each leg
        (there and back) lasts this long; ending before the plan's moves it is refused
        over cycles, and makes one operation a partial run (never safe).
    settle_s : float
        The crane at rest after the last leg [s] (``[task] settle_time_s``): what the moves
        leave swinging is judged too.
    cycles : int or None
        None: the plan once. N: the plan there and back N times, the state carried over.
    pause_s : float
        More rest after each leg of a cycle [s] (``[task] pause_s``).
    back : MotionPlan or None
        The way back of a cycle; None: the plan played backwards about the leg's length.
    settle_max_s : float or None
        None: the settling is ``settle_s``, no more. A number (>= ``settle_s``): after
        ``settle_s`` the run goes on, the crane still, until the machine is at rest
        (``model.rest``), up to this much settling after the last leg [s]
        (``[task] settle_max_s``). Either way a run that ends moving is "still moving":
        never safe.
    """

    leg_s: float | None = None
    settle_s: float = 0.0
    cycles: int | None = None
    pause_s: float = 0.0
    back: MotionPlan | None = None
    settle_max_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("leg_s", "settle_s", "pause_s", "settle_max_s"):
            v = getattr(self, name)
            if v is None and name in ("leg_s", "settle_max_s"):
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) \
                    or v < 0 or (name == "leg_s" and v == 0):
                raise ParameterError(f"horizon {name}: a finite number of seconds "
                                     f"{'> 0' if name == 'leg_s' else '>= 0'}, got {v!r}")
        c = self.cycles
        if c is not None and (isinstance(c, bool) or not isinstance(c, numbers.Integral)
                              or c < 1):
            raise ParameterError(f"cycles must be a whole number >= 1, got {c!r}")
        if c is None and (self.pause_s or self.back is not None):
            raise ParameterError("a pause after each leg and a way back go with cycles")
        if self.settle_max_s is not None and self.settle_max_s < self.settle_s:
            raise ParameterError(
                f"the most settling, settle_max_s = {self.settle_max_s:g} s, is below the "
                f"settling time settle_s = {self.settle_s:g} s: give at least as much")

    def __hash__(self) -> int:  # a plan (the way back) is not hashable
        return hash((self.leg_s, self.settle_s, self.cycles, self.pause_s, self.settle_max_s))

    @property
    def extra_settle_s(self) -> float:
        """The settling the run may add after ``settle_s``, waiting for rest [s]."""
        return 0.0 if self.settle_max_s is None else self.settle_max_s - self.settle_s

    def leg_duration(self, plan: MotionPlan) -> float:
        """One leg [s]: ``leg_s``, or the plan's own duration."""
        return plan.total_duration if self.leg_s is None else float(self.leg_s)

    def max_duration_s(self, plan: MotionPlan) -> float:
        """The longest the run may last, waiting for rest [s]."""
        return self.duration_s(plan) + self.extra_settle_s

    def duration_s(self, plan: MotionPlan) -> float:
        """The whole horizon [s] (at its shortest: with ``settle_s`` of settling)."""
        leg = self.leg_duration(plan)
        if self.cycles is None:
            return leg + self.settle_s
        return 2 * self.cycles * (leg + self.pause_s) + self.settle_s

    def legs(self, plan: MotionPlan) -> tuple[MotionPlan, MotionPlan]:
        """A cycle's two plans, each lasting one leg (the way back mirrored about it);
        refuses a leg shorter than either plan."""
        leg = self.leg_duration(plan)
        there = plan if self.leg_s is None else _lasting(plan, leg, "the plan")
        back = mirrored(there) if self.back is None else self.back
        if self.leg_s is not None:
            back = _lasting(back, leg, "the way back")
        return there, back

    def as_dict(self) -> dict[str, Any]:
        """For result files (``summary.json``, ``sweep.json``)."""
        return {"leg_s": self.leg_s, "settle_s": self.settle_s,
                "settle_max_s": self.settle_max_s, "cycles": self.cycles,
                "pause_s": self.pause_s,
                "back": None if self.back is None else self.back.name}


def _lasting(plan: MotionPlan, leg: float, what: str) -> MotionPlan:
    if leg + 1e-9 < plan.moves_end_time:
        raise ParameterError(
            f"a leg of {leg:g} s (the cycle time) ends before the moves of {what} "
            f"'{plan.name}' do ({plan.moves_end_time:g} s): give a cycle time at least that "
            "long")
    return replace(plan, duration=max(leg, plan.moves_end_time))



def as_horizon(duration: float | Horizon | None) -> Horizon:
    """A horizon from what the Python API takes: None (the plan's own duration), a number
    of seconds (one operation that long) or a ``Horizon``."""
    if duration is None:
        return Horizon()
    if isinstance(duration, Horizon):
        return duration
    return Horizon(leg_s=duration)


__all__ = ["DEFAULT_SETTLE_S", "Horizon", "as_horizon"]
