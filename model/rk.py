"""Fixed-step explicit Runge–Kutta steps; the method is data (a Butcher tableau)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


@dataclass(frozen=True)
class ButcherTableau:
    """Coefficients of an explicit Runge–Kutta method (``a`` strictly lower triangular)."""

    name: str
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    order: int

    @property
    def nodes(self) -> tuple[float, ...]:
        """Distinct stage times as fractions of the step, in increasing order."""
        return tuple(sorted(set(self.c)))


RK4 = ButcherTableau(
    name="classical 4th-order Runge–Kutta",
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
    c=(0.0, 0.5, 0.5, 1.0),
    order=4,
)


def rk_step(rhs: ca.Function, tableau: ButcherTableau = RK4) -> ca.Function:
    """One step ``x1 = step(x0, U, k, h)`` of ``x' = rhs(x, u, k)``.

    ``U`` holds the prescribed inputs at the tableau's distinct stage times, one column
    each (for RK4: the start, the middle and the end of the step), so that the inputs are
    exact at every stage rather than held constant over the step.
    """
    nx, nu, nk = (rhs.sparsity_in(i).numel() for i in range(3))
    nodes = tableau.nodes
    x0 = ca.SX.sym("x0", nx)
    U = ca.SX.sym("U", nu, len(nodes))
    k = ca.SX.sym("k", nk)
    h = ca.SX.sym("h")
    stages = []
    for i, ci in enumerate(tableau.c):
        xi = x0
        for aij, kj in zip(tableau.a[i], stages, strict=True):
            if aij:
                xi = xi + h * aij * kj
        stages.append(rhs(xi, U[:, nodes.index(ci)], k))
    x1 = x0
    for bi, ki in zip(tableau.b, stages, strict=True):
        x1 = x1 + h * bi * ki
    return ca.Function("step", [x0, U, k, h], [x1], ["x0", "U", "k", "h"], ["x1"])
