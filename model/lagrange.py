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

Point masses may be given as ``points`` (mass, position) instead of in ``T``: their terms
are formed by projection, ``M += m J^T J`` and ``f -= m J^T a_c`` (``J = dr/dq``,
``a_c = r'' - J q''``), which is Lagrange's equations for them exactly, without
differentiating their energy twice; springs may put their forces in ``Q`` from their one
gradient and their potential in ``V_in_Q`` (energy only). The harvester's right-hand
side shrank from 6,236 to 4,619 instructions this way (``benchmarks/simulate.py``).

Nothing about the structure of ``M`` is assumed. Its pattern splits the coordinates into
blocks that no mass couples; a block whose entries depend only on the parameters is
inverted numerically once per run and passed in (a wheel, the manipulator), a block that
depends on the configuration (a rotating body, a pendulum) is solved symbolically in the
right-hand side.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
        Non-potential generalised forces, ``(n, 1)``, and the forces of any potential
        that is given as ``V_in_Q``.
    zdot : casadi.SX
        Rates of the internal states, ``(k, 1)``.
    V_in_Q : casadi.SX
        Potential energy whose generalised force ``-dV/dq`` the system already put in
        ``Q`` (a spring's force from its one gradient is cheaper than AD of its energy):
        counted in the energy, not differentiated again.
    points : tuple of (mass, position)
        Point masses whose kinetic energy ``m |r'|^2 / 2`` (not in ``T``) the assembler
        forms by projection: with ``J = dr/dq`` and the velocity-product acceleration
        ``a_c = r'' - J q''``, Lagrange's terms of the point are ``m J^T J q'' + m J^T a_c``
        exactly, without differentiating its energy twice.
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
    V_in_Q: ca.SX = field(default_factory=lambda: ca.SX(0))
    points: tuple[tuple[ca.SX, ca.SX], ...] = ()

    def velocity(self, position: ca.SX) -> ca.SX:
        """Total time derivative of a position ``r(q, theta)``."""
        v = ca.jtimes(position, self.q, self.qd)
        return v + ca.jtimes(position, self.theta, self.thetad) if self.theta.numel() else v

    @property
    def kinetic_energy(self) -> ca.SX:
        """``T`` plus the points' kinetic energy."""
        out = self.T
        for m, r in self.points:
            v = self.velocity(r)
            out += 0.5 * m * ca.dot(v, v)
        return out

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
        True when ``M`` depends only on the parameters. The right-hand side takes the
        nonzeros of the inverse of ``M``'s constant blocks appended to the parameters
        (see ``constants``) and solves its configuration-dependent blocks itself.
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
        """Numeric constants vector ``k`` for ``rhs`` from parameter values ``p``: ``p`` and
        the nonzeros of the inverse of the constant blocks of ``M``."""
        p = np.asarray(p, dtype=float).ravel()
        if not self.inverse_sparsity.nnz():
            return p
        x0 = np.zeros(self.system.state.numel())
        u0 = np.zeros(self.system.inputs.numel())
        M = np.asarray(self.mass_matrix(x0, u0, p))
        rows, cols = self.inverse_sparsity.get_triplet()
        minv = np.zeros_like(M)
        idx = sorted(set(rows))
        minv[np.ix_(idx, idx)] = np.linalg.inv(M[np.ix_(idx, idx)])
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
    for m, r in s.points:
        jac = ca.jacobian(r, s.q)
        v = s.velocity(r)
        a_c = ca.jtimes(v, s.q, s.qd)
        if s.theta.numel():
            a_c += ca.jtimes(v, s.theta, s.thetad) + ca.jtimes(v, s.thetad, s.thetadd)
        M += m * ca.mtimes(jac.T, jac)
        f -= m * ca.mtimes(jac.T, a_c)
    state_syms = ca.vertcat(s.q, s.qd, *([s.theta, s.thetad] if s.theta.numel() else []))
    # Per block of coupled coordinates: V, the fewest coordinates whose rows and columns
    # hold every configuration-dependent entry (a rotating body's angles, a pendulum's
    # swing), and K the rest, whose block M_KK is constant. M_KK^-1 is computed once per
    # run and passed in; the right-hand side only solves the small Schur complement on V.
    splits = [_split_block(M, block, state_syms) for block in mass_blocks(M.sparsity())]
    pairs = [(i, j) for kk, _ in splits for j in kk for i in kk]
    inverse_sparsity = ca.Sparsity.triplet(s.n, s.n, [i for i, _ in pairs],
                                           [j for _, j in pairs])
    minv_nz = ca.SX.sym("minv", inverse_sparsity.nnz())
    k = ca.vertcat(s.p, minv_nz)
    minv = ca.SX(inverse_sparsity, minv_nz)
    qdd = ca.mtimes(minv, f)  # M_KK^-1 f_K on every K, 0 on V
    for kk, vv in splits:
        if not vv:
            continue
        b, c = M[kk, vv], M[vv, vv]
        zk = ca.mtimes(minv[kk, kk], b) if kk else ca.SX(0, len(vv))
        schur = c - ca.mtimes(b.T, zk) if kk else c
        rhs_v = f[vv] - ca.mtimes(b.T, qdd[kk]) if kk else f[vv]
        qdd_v = ca.solve(schur, rhs_v)
        if kk:
            qdd[kk] = qdd[kk] - ca.mtimes(zk, qdd_v)
        qdd[vv] = qdd_v
    xdot = ca.vertcat(s.qd, qdd, s.zdot)
    return Dynamics(
        system=s,
        mass_matrix=ca.Function("mass_matrix", [x, u, s.p], [M], ["x", "u", "p"], ["M"]),
        constant_mass=not any(vv for _, vv in splits),
        # Common-subexpression elimination roughly halves the instructions of this model.
        rhs=ca.Function("rhs", [x, u, k], [xdot], ["x", "u", "k"], ["xdot"], {"cse": True}),
        generalized_force=ca.Function("gforce", [x, u, s.p], [f], ["x", "u", "p"], ["f"]),
        energy=ca.Function("energy", [x, u, s.p], [s.kinetic_energy, s.V + s.V_in_Q],
                           ["x", "u", "p"], ["T", "V"]),
        inverse_sparsity=inverse_sparsity,
    )


def _block_roots(sp: ca.Sparsity) -> list[int]:
    """Union-find over the pattern of a symmetric matrix: one root per coupled block."""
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
    return [find(i) for i in range(n)]


def _split_block(M: ca.SX, block: list[int], state: ca.SX) -> tuple[list[int], list[int]]:
    """(K, V) of one block: V covers every entry of ``M`` that depends on ``state``
    (greedily, the coordinate in most such entries first), ``M_KK`` is constant."""
    varying = {(i, j) for i in block for j in block
               if M.sparsity().has_nz(i, j) and ca.depends_on(M[i, j], state)}
    cover: list[int] = []
    while varying:
        count: dict[int, int] = {}
        for i, j in varying:
            count[i] = count.get(i, 0) + 1
            count[j] = count.get(j, 0) + 1
        pick = max(count, key=lambda c: (count[c], -c))
        cover.append(pick)
        varying = {(i, j) for i, j in varying if pick not in (i, j)}
    return [i for i in block if i not in cover], sorted(cover)


def mass_blocks(sp: ca.Sparsity) -> list[list[int]]:
    """The coordinates of each block of a symmetric matrix that its pattern couples."""
    blocks: dict[int, list[int]] = {}
    for i, r in enumerate(_block_roots(sp)):
        blocks.setdefault(r, []).append(i)
    return list(blocks.values())
