"""Ruckig link profiles: closed-form trapezoids, jerk limits and exact sampling."""

import math

import numpy as np
import pytest

from anchorsim.trajectories import LinkMotion, compute_profile, load_plan
from anchorsim.trajectories.profile import ruckig_at_time

DEG = math.pi / 180


def trapezoid(t, q0, q1, vmax, acc, brake):
    """Closed-form rest-to-rest trapezoid (piecewise-linear velocity), positive move."""
    ta, tb = vmax / acc, vmax / brake
    tc = (q1 - q0 - vmax * ta / 2 - vmax * tb / 2) / vmax
    assert tc >= 0
    t = np.asarray(t)
    q = np.where(
        t < ta,
        q0 + acc * t**2 / 2,
        np.where(
            t < ta + tc,
            q0 + vmax * ta / 2 + vmax * (t - ta),
            q1 - brake * np.clip(ta + tc + tb - t, 0, None) ** 2 / 2,
        ),
    )
    return q, (ta, tc, tb)


def test_tab2_link2_is_the_closed_form_trapezoid():
    boom = load_plan("paper").profiles["boom"]
    assert boom.acceleration_time == pytest.approx(1.0, abs=1e-12)
    assert boom.steady_time == pytest.approx(2.25, abs=1e-12)
    assert boom.braking_time == pytest.approx(0.5, abs=1e-12)
    assert boom.duration == pytest.approx(3.75, abs=1e-12)
    t = np.linspace(0, 4, 4001)
    ref, _ = trapezoid(t, 10 * DEG, 40 * DEG, 10 * DEG, 10 * DEG, 20 * DEG)
    q, qd, qdd, _ = boom.sample(t)
    np.testing.assert_allclose(q, ref, atol=1e-12)
    assert np.max(qd) == pytest.approx(10 * DEG, rel=1e-12)
    assert np.min(qdd) == pytest.approx(-20 * DEG, rel=1e-12)
    assert np.max(qdd) == pytest.approx(10 * DEG, rel=1e-12)


def test_tab2_inconsistency_is_resolved_by_ruckig():
    # Link 1: 40 deg/s cannot be reached with 10 deg/s^2 over 90 deg: a triangle at 30 deg/s.
    column = load_plan("paper").profiles["column"]
    assert column.peak_speed == pytest.approx(30 * DEG, rel=1e-12)
    assert column.steady_time == pytest.approx(0.0, abs=1e-12)
    assert column.end_time == pytest.approx(7.0, abs=1e-12)


def test_jerk_limited_profile_peaks_at_the_jerk_limit():
    jmax = 50 * DEG
    m = LinkMotion(0.5, 10 * DEG, 40 * DEG, 10 * DEG, 10 * DEG, 20 * DEG, max_jerk=jmax)
    prof = compute_profile(m)
    t = np.linspace(0, 6, 60001)
    q, qd, qdd, qddd = prof.sample(t)
    assert np.max(np.abs(qddd)) == pytest.approx(jmax, rel=1e-12)
    # Acceleration is continuous (no step larger than jerk * dt) and within its limits.
    assert np.max(np.abs(np.diff(qdd))) <= jmax * 1e-4 * (1 + 1e-9)
    assert np.max(qdd) <= 10 * DEG * (1 + 1e-12) and np.min(qdd) >= -20 * DEG * (1 + 1e-12)
    assert prof.duration > 3.75  # slower than the trapezoid with the same limits
    assert q[-1] == pytest.approx(40 * DEG, abs=1e-12) and qd[-1] == 0.0


def test_negative_move_uses_braking_limit_for_deceleration():
    m = LinkMotion(0.0, 40 * DEG, 10 * DEG, 10 * DEG, 10 * DEG, 20 * DEG)
    prof = compute_profile(m)
    _, qd, qdd, _ = prof.sample(np.linspace(0, 4, 40001))
    assert np.min(qd) == pytest.approx(-10 * DEG, rel=1e-12)
    # Speeding up (towards negative) at 10 deg/s^2, braking (positive accel) at 20 deg/s^2.
    assert np.min(qdd) == pytest.approx(-10 * DEG, rel=1e-12)
    assert np.max(qdd) == pytest.approx(20 * DEG, rel=1e-12)
    assert prof.acceleration_time == pytest.approx(1.0) and prof.braking_time == pytest.approx(0.5)


@pytest.mark.parametrize("link", ["column", "boom", "handle", "telescope"])
def test_vectorised_sampling_is_identical_to_ruckig_at_time(link):
    plan = load_plan("paper")
    prof = plan.profiles[link]
    rng = np.random.default_rng(7)
    times = np.concatenate(([0.0, prof.motion.start_time, prof.end_time, 9.0, -1.0],
                            rng.uniform(-0.5, 9.0, 200)))
    q, qd, qdd, _ = prof.sample(times)
    for i, t in enumerate(times):
        p, v, a = ruckig_at_time(prof.motion, float(t))
        assert (q[i], qd[i], qdd[i]) == pytest.approx((p, v, a), abs=1e-15, rel=1e-14)


def test_idle_plan_never_moves():
    s = load_plan("idle").sample(np.linspace(0, 8.5, 851))
    assert np.all(s.qd == 0) and np.all(s.qdd == 0)
    np.testing.assert_array_equal(s.q, np.broadcast_to(s.q[0], s.q.shape))
