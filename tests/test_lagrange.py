"""The Lagrange assembler on textbook systems, and the RK4 step's order."""

import math

import casadi as ca
import numpy as np
import pytest

from anchorsim.model.lagrange import MechanicalSystem, assemble
from anchorsim.model.rk import RK4, rk_step

EMPTY = ca.SX(0, 1)


def system(q, qd, p, T, V, D=None, Q=None, theta=EMPTY, thetad=EMPTY, thetadd=EMPTY):
    return MechanicalSystem(
        q=q, qd=qd, theta=theta, thetad=thetad, thetadd=thetadd, z=EMPTY, p=p, T=T, V=V,
        D=D if D is not None else ca.SX(0), Q=Q if Q is not None else ca.SX.zeros(q.numel()),
        zdot=EMPTY,
    )


def double_pendulum():
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    p = ca.SX.sym("p", 5)  # m1, m2, l1, l2, g
    m1, m2, l1, l2, g = (p[i] for i in range(5))
    r1 = ca.vertcat(l1 * ca.sin(q[0]), -l1 * ca.cos(q[0]))
    r2 = r1 + ca.vertcat(l2 * ca.sin(q[1]), -l2 * ca.cos(q[1]))
    v1, v2 = ca.jtimes(r1, q, qd), ca.jtimes(r2, q, qd)
    T = 0.5 * m1 * ca.dot(v1, v1) + 0.5 * m2 * ca.dot(v2, v2)
    V = g * (m1 * r1[1] + m2 * r2[1])
    return system(q, qd, p, T, V)


def double_pendulum_textbook(x, p):
    """Closed-form accelerations of a double pendulum (absolute angles)."""
    t1, t2, w1, w2 = x
    m1, m2, l1, l2, g = p
    d = t1 - t2
    den = 2 * m1 + m2 - m2 * math.cos(2 * d)
    a1 = (-g * (2 * m1 + m2) * math.sin(t1) - m2 * g * math.sin(t1 - 2 * t2)
          - 2 * math.sin(d) * m2 * (w2**2 * l2 + w1**2 * l1 * math.cos(d))) / (l1 * den)
    a2 = (2 * math.sin(d) * (w1**2 * l1 * (m1 + m2) + g * (m1 + m2) * math.cos(t1)
          + w2**2 * l2 * m2 * math.cos(d))) / (l2 * den)
    return a1, a2


def test_double_pendulum_matches_textbook_equations():
    dyn = assemble(double_pendulum())
    assert not dyn.constant_mass  # M depends on the angle difference
    p = np.array([1.3, 0.7, 1.1, 0.8, 9.81])
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform(-2, 2, 4)
        xdot = np.asarray(dyn.rhs(x, [], dyn.constants(p))).ravel()
        assert xdot[2:] == pytest.approx(double_pendulum_textbook(x, p), rel=1e-10, abs=1e-10)


def test_point_masses_by_projection_match_the_textbook_and_their_energy():
    """The same pendulum declared as point masses (``points``: M = sum m J^T J, forces
    -m J^T a_c) instead of by its kinetic energy, with a prescribed pivot motion
    theta(t) to exercise the rheonomic terms: equal to the AD of T, and T itself."""
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    th, thd, thdd = (ca.SX.sym(n) for n in ("th", "thd", "thdd"))
    p = ca.SX.sym("p", 5)
    m1, m2, l1, l2, g = (p[i] for i in range(5))
    pivot = ca.vertcat(th, 0.5 * th**2)
    r1 = pivot + ca.vertcat(l1 * ca.sin(q[0]), -l1 * ca.cos(q[0]))
    r2 = r1 + ca.vertcat(l2 * ca.sin(q[1]), -l2 * ca.cos(q[1]))
    V = g * (m1 * r1[1] + m2 * r2[1])

    def vel(r):
        return ca.jtimes(r, q, qd) + ca.jtimes(r, th, thd)

    T = 0.5 * m1 * ca.dot(vel(r1), vel(r1)) + 0.5 * m2 * ca.dot(vel(r2), vel(r2))
    kw = {"theta": th, "thetad": thd, "thetadd": thdd}
    by_energy = assemble(system(q, qd, p, T, V, **kw))
    proj = MechanicalSystem(q=q, qd=qd, theta=th, thetad=thd, thetadd=thdd, z=EMPTY, p=p,
                            T=ca.SX(0), V=V, D=ca.SX(0), Q=ca.SX.zeros(2), zdot=EMPTY,
                            points=((m1, r1), (m2, r2)))
    by_points = assemble(proj)
    pv = np.array([1.3, 0.7, 1.1, 0.8, 9.81])
    rng = np.random.default_rng(5)
    for _ in range(10):
        x, u = rng.uniform(-2, 2, 4), rng.uniform(-1, 1, 3)
        a = np.asarray(by_energy.rhs(x, u, by_energy.constants(pv))).ravel()
        b = np.asarray(by_points.rhs(x, u, by_points.constants(pv))).ravel()
        assert b == pytest.approx(a, rel=1e-10, abs=1e-10)
        assert float(by_points.energy(x, u, pv)[0]) == pytest.approx(
            float(by_energy.energy(x, u, pv)[0]), rel=1e-12)


def test_two_masses_and_springs_frequencies():
    # Wall -k1- m1 -k2- m2: the eigenfrequencies of M^-1 K.
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    p = ca.SX.sym("p", 4)
    m1, m2, k1, k2 = (p[i] for i in range(4))
    T = 0.5 * m1 * qd[0] ** 2 + 0.5 * m2 * qd[1] ** 2
    V = 0.5 * k1 * q[0] ** 2 + 0.5 * k2 * (q[1] - q[0]) ** 2
    dyn = assemble(system(q, qd, p, T, V))
    assert dyn.constant_mass
    pv = np.array([2.0, 1.0, 300.0, 100.0])
    jac = ca.Function("A", [dyn.system.state], [ca.jacobian(
        dyn.rhs(dyn.system.state, ca.SX(0, 1), dyn.constants(pv)), dyn.system.state)])
    lam = np.linalg.eigvals(np.asarray(jac(np.zeros(4))))
    K = np.array([[400.0, -100.0], [-100.0, 100.0]])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag([2.0, 1.0]), K)).real)
    assert np.sort(np.abs(lam.imag))[::2] == pytest.approx(np.sqrt(w2), rel=1e-12)


def test_prescribed_support_motion_gives_the_inertial_force():
    # A mass on a spring whose support moves as s(t): m x'' = -k (x - s), with x absolute
    # and the kinetic energy written in a frame moving with the support (x = s + y).
    y, yd = ca.SX.sym("y"), ca.SX.sym("yd")
    s, sd, sdd = ca.SX.sym("s"), ca.SX.sym("sd"), ca.SX.sym("sdd")
    p = ca.SX.sym("p", 2)
    T = 0.5 * p[0] * (sd + yd) ** 2
    V = 0.5 * p[1] * y**2
    dyn = assemble(system(y, yd, p, T, V, theta=s, thetad=sd, thetadd=sdd))
    out = dyn.rhs([0.01, 0.0], [0.0, 0.0, 3.0], dyn.constants([2.0, 50.0]))
    assert float(out[1]) == pytest.approx((-50.0 * 0.01) / 2.0 - 3.0)


def test_rk4_is_fourth_order_on_the_double_pendulum():
    dyn = assemble(double_pendulum())
    k = dyn.constants(np.array([1.0, 1.0, 1.0, 1.0, 9.81]))
    step = rk_step(dyn.rhs, RK4)
    x0 = np.array([0.5, -0.3, 0.0, 0.2])

    def run(h, t_end=2.0):
        n = round(t_end / h)
        sim = step.mapaccum(n)
        X = sim(x0, np.zeros((0, 3 * n)), np.tile(k[:, None], (1, n)), h)
        return np.asarray(X[:, -1]).ravel()

    ref = run(2.5e-4)
    errs = [np.linalg.norm(run(h) - ref) for h in (0.004, 0.002, 0.001)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(14 < r < 18 for r in ratios), ratios
