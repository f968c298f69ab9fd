"""What a crane can do: each link's range and drive limits, and the check of a plan
against them (an impossible pose or motion is refused, never simulated)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from .errors import PlanError
from .links import LINK_BY_NAME, LINK_NAMES
from .plan import MotionPlan


@dataclass(frozen=True)
class DriveLimits:
    """One link's reach and drive, SI (rad or m, and their rates).

    Attributes
    ----------
    low, high : float
        Range of the coordinate.
    max_speed : float
        Fastest motion.
    max_acceleration : float
        Largest acceleration or braking.
    """

    low: float
    high: float
    max_speed: float
    max_acceleration: float


def limit_violations(plan: MotionPlan, limits: Mapping[str, DriveLimits],
                     parameter: str = "[crane] {link}_{what}") -> list[str]:
    """Every way ``plan`` leaves the crane's ``limits``, in words with the link, the plan
    field, the value and what is allowed (``parameter`` names the limit's setting).

    Positions: a rest-to-rest move stays between its start and end, so those are checked.
    Speed: the peak the resolved profile reaches (a declared limit the move never reaches
    is harmless). Acceleration and braking: the declared limits, which a trapezoid move
    reaches.
    """
    out = []
    for name in LINK_NAMES:
        info, m, lim = LINK_BY_NAME[name], plan.links[name], limits[name]
        u, k = info.unit, info.to_si
        for field, value in ((f"start_{u}", m.start), (f"end_{u}", m.end)):
            if not lim.low - 1e-12 <= value <= lim.high + 1e-12:
                out.append(f"{name} {field} = {value / k:g} {u} is outside the crane's range "
                           f"{lim.low / k:g} to {lim.high / k:g} {u} ("
                           + parameter.format(link=name, what=f"min_{u}") + ", "
                           + parameter.format(link=name, what=f"max_{u}") + ")")
        if m.distance == 0:
            continue
        peak = plan.profiles[name].peak_speed
        if peak > lim.max_speed * (1 + 1e-9):
            out.append(f"{name} moves at up to {peak / k:.4g} {u}/s (max_speed_{u}_s = "
                       f"{m.max_speed / k:g}), above the crane's {lim.max_speed / k:g} {u}/s ("
                       + parameter.format(link=name, what=f"max_speed_{u}_s") + ")")
        for field, value in ((f"max_acceleration_{u}_s2", m.max_acceleration),
                             (f"max_braking_{u}_s2", m.max_braking)):
            if value > lim.max_acceleration * (1 + 1e-9):
                out.append(f"{name} {field} = {value / k:g} {u}/s2 is above the crane's "
                           f"{lim.max_acceleration / k:g} {u}/s2 ("
                           + parameter.format(link=name, what=f"max_acceleration_{u}_s2")
                           + ")")
    return out


def check_within(plan: MotionPlan, limits: Mapping[str, DriveLimits], where: str) -> None:
    """Raise ``PlanError`` (exit 2) naming every way ``plan`` leaves ``limits``."""
    bad = limit_violations(plan, limits)
    if bad:
        raise PlanError(f"{where}: the plan asks what the crane cannot do: " + "; ".join(bad))


def crane_limits(values: Mapping[str, float]) -> dict[str, DriveLimits]:
    """The limits a parameter set's ``[crane]`` table gives (boundary units in, SI out)."""
    out = {}
    for name in LINK_NAMES:
        info = LINK_BY_NAME[name]
        u, k = info.unit, info.to_si
        out[name] = DriveLimits(values[f"{name}_min_{u}"] * k, values[f"{name}_max_{u}"] * k,
                                values[f"{name}_max_speed_{u}_s"] * k,
                                values[f"{name}_max_acceleration_{u}_s2"] * k)
    return out


__all__ = ["DriveLimits", "check_within", "crane_limits", "limit_violations"]
