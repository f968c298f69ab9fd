"""Which model a parameter set builds: the structural choices the equations are written for
(MODEL.md §11), as data. A choice's paper value gives the paper's model; a value that is a
number elsewhere (a tyre's width) is still read symbolically, so one compiled model serves
every value on the same side of the choice."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .parameters import ParameterSet


@dataclass(frozen=True)
class Topology:
    """The model's structure.

    Attributes
    ----------
    wide_tyres : bool
        False (the paper's): each tyre touches the ground at one point under its centre,
        the normal force through the centre (a round wheel). True (``tyre_width_m`` > 0):
        at its two edges and its centre, each with a third of the radial stiffness and
        damping, on the tyre's lowest line turning with the body (a disc); the load moves
        to the outer edge as the body rolls, and the tipping line is the outer edges'.
    """

    wide_tyres: bool = False

    def describe(self) -> str:
        """One line for result files."""
        return "wide tyres (edges and centre)" if self.wide_tyres else "point contacts"

    def as_dict(self) -> dict[str, object]:
        return {"wide_tyres": self.wide_tyres}


PAPER = Topology()


def topology_of(params: ParameterSet) -> Topology:
    """The topology a parameter set asks for."""
    return Topology(wide_tyres=params["tyre_width_m"] > 0)


__all__ = ["PAPER", "Topology", "topology_of"]
