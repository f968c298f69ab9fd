"""The four manipulator links and their rest-to-rest motion specification.

Rotary links (column, boom, handle) are given in degrees at the boundary and held in
radians inside; the telescope is in metres throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

LinkKind = Literal["rotary", "linear"]


@dataclass(frozen=True)
class LinkInfo:
    """Static description of one manipulator link (paper Fig. 1, MODEL.md §5)."""

    name: str
    index: int  # paper: link 1..4
    kind: LinkKind
    description: str

    @property
    def unit(self) -> str:
        """Unit of the coordinate at the user boundary."""
        return "deg" if self.kind == "rotary" else "m"

    @property
    def to_si(self) -> float:
        """Factor from the boundary unit to SI (rad or m)."""
        return math.pi / 180.0 if self.kind == "rotary" else 1.0


LINKS: tuple[LinkInfo, ...] = (
    LinkInfo("column", 1, "rotary", "slewing of the column about the frame's vertical axis"),
    LinkInfo("boom", 2, "rotary", "elevation of the boom above the frame plane"),
    LinkInfo("handle", 3, "rotary", "angle of the handle (stick) relative to the boom"),
    LinkInfo("telescope", 4, "linear", "extension of the telescope beyond its retracted length"),
)
LINK_NAMES: tuple[str, ...] = tuple(link.name for link in LINKS)
LINK_BY_NAME: dict[str, LinkInfo] = {link.name: link for link in LINKS}


@dataclass(frozen=True)
class LinkMotion:
    """One link's rest-to-rest move, in SI units (rad or m, s).

    Attributes
    ----------
    start_time : float
        Time at which the link starts moving [s].
    start, end : float
        Coordinate at rest before and after the move [rad or m].
    max_speed : float
        Steady-speed limit [rad/s or m/s], > 0.
    max_acceleration : float
        Acceleration limit while speeding up [rad/s^2 or m/s^2], > 0.
    max_braking : float
        Deceleration limit while braking, as a positive magnitude [rad/s^2 or m/s^2].
    max_jerk : float
        Jerk limit [rad/s^3 or m/s^3]; ``math.inf`` (the default) gives the paper's
        piecewise-linear velocity (trapezoid).
    """

    start_time: float
    start: float
    end: float
    max_speed: float
    max_acceleration: float
    max_braking: float
    max_jerk: float = math.inf

    @property
    def distance(self) -> float:
        """Signed travel [rad or m]."""
        return self.end - self.start
