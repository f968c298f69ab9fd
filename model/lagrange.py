"""Lagrange's equations of the 2nd kind, assembled by automatic differentiation.

A system declares its kinetic energy ``T(q, q', theta, theta')``, potential energy
``V(q, theta, z)``, Rayleigh dissipation ``D(q, q', theta, theta', z)``, further
generalised forces ``Q`` (friction, unilateral contacts, ...) and the rates of any
first-order internal states ``z``; ``theta`` are prescribed (rheonomic) coordinates such
as the crane's link angles, supplied with their first two time derivatives as inputs.
The assembler forms

    d/dt(dT/dq') - dT/dq + dV/dq + dD/dq' = Q

i.e. ``M(q, theta) q'' = f`` with ``M = d^2 T / dq'^2`` and

    f = Q - dV/dq - dD/dq' + dT/dq - (d(dT/dq')/dq) q'
        - (d(dT/dq')/dtheta) theta' - (d(dT/dq')/dtheta') theta''.

Nothing about the structure of ``M`` is assumed: when it depends on the state the
right-hand side solves ``M q'' = f`` symbolically; when it depends only on the
parameters (the harvester model, whose kinetic energy is taken about the initial
configuration), its inverse is computed numerically once per run and passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True, eq=False)  # identity hash: holds CasADi objects
class MechanicalSystem:
    """Symbols and energy expressions of a system (all CasADi SX column vectors).

    Attributes
    ----------
    q, qd : casadi.SX
        Generalised coordinates and velocities, ``(n, 1)``.
    theta, thetad, thetadd : casadi.SX
        Prescribed coordinates and their rates, ``(m, 1)`` (may be empty).
    z : casadi.SX
        First-order internal states, ``(k, 1)`` (may be empty).
    p : casadi.SX
        Parameters, ``(np, 1)``.
    T, V, D : casadi.SX
        Kinetic energy, potential energy and Rayleigh dissipation function (scalars).
    Q : casadi.SX
        Non-potential generalised forces, ``(n, 1)``.
    zdot : casadi.SX
        Rates of the internal states, ``(k, 1)``.
    """

    q: ca.SX
    qd: ca.SX
    theta: ca.SX
    thetad: ca.SX
    thetadd: ca.SX
    z: ca.SX
    p: ca.SX
    T: ca.SX
    V: ca.SX
    D: ca.SX
    Q: ca.SX
    zdot: ca.SX

    @property
    def n(self) -> int:
        """Number of generalised coordinates."""
        return self.q.numel()

    @property
    def state(self) -> ca.SX:
        """State vector ``x = [q; q'; z]``."""
        return ca.vertcat(self.q, self.qd, self.z)

    @property
    def inputs(self) -> ca.SX:
        """Input vector ``u = [theta; theta'; theta'']``."""
        return ca.vertcat(self.theta, self.thetad, self.thetadd)


@dataclass(frozen=True, eq=False)  # identity hash: holds CasADi objects
class Dynamics:
    """Assembled equations of motion.

    Attributes
    ----------
    system : MechanicalSystem
    mass_matrix : casadi.Function
        ``M(x, u, p)``.
    constant_mass : bool
        True when ``M`` depends only on the parameters; the right-hand side then takes
        ``vec(M^-1)`` appended to the parameters (see ``constants``).
    rhs : casadi.Function
        ``xdot = rhs(x, u, k)`` with ``k = constants(p)``.
    generalized_force : casadi.Function
        ``f(x, u, p)``, the right-hand side of ``M q'' = f`` (zero at equilibrium).
    energy : casadi.Function
        ``(T, V)(x, u, p)``.
    """

    system: MechanicalSystem
    mass_matrix: ca.Function
    constant_mass: bool
    rhs: ca.Function
    generalized_force: ca.Function
    energy: ca.Function
    inverse_sparsity: ca.Sparsity

    def constants(self, p: np.ndarray) -> np.ndarray:
        """Numeric constants vector ``k`` for ``rhs`` from parameter values ``p``."""
        p = np.asarray(p, dtype=float).ravel()
        if not self.constant_mass:
            return p
        x0 = np.zeros(self.system.state.numel())
        u0 = np.zeros(self.system.inputs.numel())
        minv = np.linalg.inv(np.asarray(self.mass_matrix(x0, u0, p)))
        rows, cols = self.inverse_sparsity.get_triplet()
        return np.concatenate([p, minv[rows, cols]])


def assemble(system: MechanicalSystem) -> Dynamics:
    """Form ``M q'' = f`` from the system's energies and forces by AD."""
    s = system
    x, u = s.state, s.inputs
    dT_dqd = ca.gradient(s.T, s.qd)
    M = ca.jacobian(dT_dqd, s.qd)
    f = (
        s.Q
        - ca.gradient(s.V, s.q)
        - ca.gradient(s.D, s.qd)
        + ca.gradient(s.T, s.q)
        - ca.jtimes(dT_dqd, s.q, s.qd)
    )
    if s.theta.numel():
        f -= ca.jtimes(dT_dqd, s.theta, s.thetad) + ca.jtimes(dT_dqd, s.thetad, s.thetadd)
    constant_mass = not (
        ca.depends_on(M, s.q) or ca.depends_on(M, s.qd) or (
            s.theta.numel() and (ca.depends_on(M, s.theta) or ca.depends_on(M, s.thetad))
        )
    )
    inverse_sparsity = block_inverse_sparsity(M.sparsity())
    if constant_mass:
        # M^-1 is an input, its nonzeros (column-major) appended to the parameters.
        minv_nz = ca.SX.sym("minv", inverse_sparsity.nnz())
        k = ca.vertcat(s.p, minv_nz)
        qdd = ca.mtimes(ca.SX(inverse_sparsity, minv_nz), f)
    else:
        k = s.p
        qdd = ca.solve(M, f)
    xdot = ca.vertcat(s.qd, qdd, s.zdot)
    return Dynamics(
        system=s,
        mass_matrix=ca.Function("mass_matrix", [x, u, s.p], [M], ["x", "u", "p"], ["M"]),
        constant_mass=bool(constant_mass),
        # Common-subexpression elimination roughly halves the instructions of this model.
        rhs=ca.Function("rhs", [x, u, k], [xdot], ["x", "u", "k"], ["xdot"], {"cse": True}),
        generalized_force=ca.Function("gforce", [x, u, s.p], [f], ["x", "u", "p"], ["f"]),
        energy=ca.Function("energy", [x, u, s.p], [s.T, s.V], ["x", "u", "p"], ["T", "V"]),
        inverse_sparsity=inverse_sparsity,
    )


def block_inverse_sparsity(sp: ca.Sparsity) -> ca.Sparsity:
    """Structural pattern of the inverse of a symmetric matrix: dense within each block of
    coordinates coupled through the pattern ``sp``, zero between blocks."""
    n = sp.size1()
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    rows, cols = sp.get_triplet()
    for r, c in zip(rows, cols, strict=True):
        parent[find(r)] = find(c)
    roots = [find(i) for i in range(n)]
    pairs = [(i, j) for j in range(n) for i in range(n) if roots[i] == roots[j]]
    return ca.Sparsity.triplet(n, n, [i for i, _ in pairs], [j for _, j in pairs])
