"""Crane forward kinematics: a known pose and exact derivatives vs finite differences."""

import math

import numpy as np
import pytest

from anchorsim.trajectories import CraneGeometry, head_kinematics, load_plan


def test_straight_crane_along_x():
    g = CraneGeometry()
    p, v, a = head_kinematics(g, np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 4)))
    assert p[0] == pytest.approx([g.base_x + g.l2 + g.l3 + g.l4, g.base_y + g.l1, g.base_z])
    assert np.all(v == 0) and np.all(a == 0)


def test_column_at_90_deg_points_to_the_stacking_side():
    g = CraneGeometry()
    q = np.array([[math.pi / 2, 0.0, 0.0, 0.5]])
    p, _, _ = head_kinematics(g, q, np.zeros((1, 4)), np.zeros((1, 4)))
    assert p[0] == pytest.approx([g.base_x, g.base_y + g.l1, g.l2 + g.l3 + g.l4 + 0.5], abs=1e-12)


def test_velocity_and_acceleration_match_finite_differences_along_the_paper_plan():
    g = CraneGeometry()
    plan = load_plan("paper")
    h = 1e-5
    t = np.linspace(0.3, 7.9, 77)
    s0, sp, sm = (plan.sample(t + d) for d in (0.0, h, -h))
    _, v0, a0 = head_kinematics(g, s0.q, s0.qd, s0.qdd)
    pp, vp, _ = head_kinematics(g, sp.q, sp.qd, sp.qdd)
    pm, vm, _ = head_kinematics(g, sm.q, sm.qd, sm.qdd)
    # Link accelerations step where a phase switches; compare away from those instants,
    # where central differences are second-order accurate.
    smooth = np.all(np.abs(sp.qdd - sm.qdd) < 1e-9, axis=1)
    assert smooth.sum() > 60
    np.testing.assert_allclose(v0[smooth], ((pp - pm) / (2 * h))[smooth], atol=1e-8)
    np.testing.assert_allclose(a0[smooth], ((vp - vm) / (2 * h))[smooth], atol=1e-7)


def test_centripetal_acceleration_of_a_slewing_crane():
    # Column turning at constant rate w, other links fixed: |a| = w^2 * reach, towards the axis.
    g = CraneGeometry()
    w = 0.5
    q = np.array([[0.3, 0.2, 0.4, 0.6]])
    qd = np.array([[w, 0.0, 0.0, 0.0]])
    p, _, a = head_kinematics(g, q, qd, np.zeros((1, 4)))
    reach = g.l2 * math.cos(0.2) + (g.l3 + g.l4 + 0.6) * math.cos(0.6)
    radial = np.array([p[0, 0] - g.base_x, 0.0, p[0, 2] - g.base_z])
    np.testing.assert_allclose(a[0], -w**2 * radial, atol=1e-12)
    assert np.linalg.norm(a[0]) == pytest.approx(w**2 * reach)
