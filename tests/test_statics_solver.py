"""The statics' Newton method, and its starts for the all-sliding solve: robust where
full steps overshoot, the same equilibrium from either start."""

import inspect

import casadi as ca
import numpy as np
import pytest

import anchorsim.model.statics as statics
from anchorsim.model.parameters import load_parameters
from anchorsim.model.simulation import DEFAULT_DT, _prepare
from anchorsim.model.statics import EquilibriumError, _newton, _System
from anchorsim.trajectories import load_plan, mirrored


def _atan(target: float = 0.0) -> tuple[_System, np.ndarray]:
    w, a = ca.SX.sym("w"), ca.SX.sym("a")
    return _System(w, a, ca.atan(w) - a), np.array([target])


def test_newton_converges_where_its_full_steps_overshoot():
    # Newton's full steps on atan(w) = 0 from |w| > 1.39 diverge; the line search shrinks
    # them, and near the root the full step is taken again: quadratic convergence.
    for start in (1.5, 20.0, -300.0):
        system, a = _atan()
        w = _newton(system, np.array([start]), a, "atan")
        assert abs(w[0]) < 1e-12
    system, a = _atan(0.5)
    assert _newton(system, np.array([20.0]), a, "atan")[0] == pytest.approx(np.tan(0.5),
                                                                            rel=1e-14)


def test_newton_says_where_it_stopped_when_there_is_no_root():
    w, a = ca.SX.sym("w"), ca.SX.sym("a")
    with pytest.raises(EquilibriumError, match="did not converge") as exc:
        _newton(_System(w, a, w**2 + 1 + a), np.array([3.0]), np.array([0.0]), "no root")
    # Each accepted step lowers |w^2 + 1|: where it stopped is nearer 0 than the start.
    assert np.isfinite(exc.value.last).all() and abs(exc.value.last[0]) < 1.0


def test_a_steep_site_slewed_still_finds_its_sliding_rest_state():
    # The paper's set at 95 %, the crane parked slewed (the way back's start): Newton's
    # steps collapse to t ~ 1e-6 on the way; a line search that did not retry the full step
    # each iteration failed here.
    params = load_parameters("paper").replace(slope_percent=95.0, pretension_kN=10.0)
    init = _prepare(params, mirrored(load_plan("paper")), DEFAULT_DT, None, True).init
    assert init.friction_saturated and init.rope_tension > params.si("pretension_kN")


def test_the_all_sliding_solve_gives_the_same_rest_state_from_either_start():
    # It starts from step 1's pose moved by the slide to come, then from that pose as it
    # is: where both converge they must agree (the start only changes the iterations).
    params, plan = load_parameters("paper-fit").replace(slope_percent=100.0), load_plan("paper")
    moved = _prepare(params, plan, DEFAULT_DT, None, True).init
    source = inspect.getsource(statics._solve_sliding)
    assert "for shift in (dx, 0.0):" in source
    unmoved: dict = {}
    exec(source.replace("for shift in (dx, 0.0):", "for shift in (0.0, dx):"),
         statics.__dict__, unmoved)
    original = statics._solve_sliding
    statics._solve_sliding = unmoved["_solve_sliding"]
    try:
        other = _prepare(params, plan, DEFAULT_DT, None, True).init
    finally:
        statics._solve_sliding = original
    assert moved.friction_saturated and other.friction_saturated
    assert np.max(np.abs(moved.x0 - other.x0)) < 1e-12
    assert moved.rope_tension == pytest.approx(other.rope_tension, rel=1e-12)


def _kit_systems():
    params, plan = load_parameters("paper-fit"), load_plan("paper")
    _prepare(params, plan, DEFAULT_DT, None, True)  # every system the baseline needs
    systems = [v for found in statics._KITS.values() for v in found[3]._made.values()
               if isinstance(v, _System)]
    assert systems
    return systems


def test_in_place_evaluation_gives_the_functions_own_numbers_bit_for_bit():
    rng = np.random.default_rng(3)
    for system in _kit_systems():
        n_a = system.step.size1_in(1)
        for _ in range(3):
            w, a = rng.normal(size=system.n) * 0.1, rng.normal(size=n_a)
            r, jac = (np.asarray(v) for v in system.step(w, a))
            r_at, jac_at = system.step_at(w, a)
            assert np.isfinite(r).any()  # (random numbers: some entries are NaN)
            assert _same(r_at, r.ravel()) and _same(jac_at, jac)
            assert _same(system.residual_at(w, a), np.asarray(system.residual(w, a)).ravel())
        # A result stays as it was through later evaluations of either kind.
        r0, jac0 = system.step_at(w, a)
        kept = (r0.copy(), jac0.copy())
        res0 = system.residual_at(w, a)
        kept_res = res0.copy()
        system.step_at(w + 1.0, a)
        system.residual_at(w + 1.0, a)
        assert _same(r0, kept[0]) and _same(jac0, kept[1]) and _same(res0, kept_res)


def _same(x: np.ndarray, y: np.ndarray) -> bool:
    """Equal bit for bit (-0.0 is not 0.0; NaN equals the same NaN)."""
    x, y = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float)
    return x.shape == y.shape and x.tobytes() == y.tobytes()


def test_in_place_evaluation_is_safe_between_threads(race):
    system = _kit_systems()[0]
    rng = np.random.default_rng(4)
    cases = [(rng.normal(size=system.n) * 0.1, rng.normal(size=system.step.size1_in(1)))
             for _ in range(8)]
    expected = [[np.asarray(v) for v in system.step(w, a)] for w, a in cases]
    wrong = []

    def work(k):
        for i in range(200):
            j = (i + k) % len(cases)
            r, jac = system.step_at(*cases[j])
            if not (_same(r, expected[j][0].ravel()) and _same(jac, expected[j][1])
                    and _same(system.residual_at(*cases[j]), expected[j][0].ravel())):
                wrong.append(j)

    race(work, threads=4, switch_s=1e-6)  # threads switch inside an evaluation
    assert not wrong


def _fresh(system: _System) -> _System:
    """A copy of ``system`` without buffers (as a new process loads it)."""
    import pickle

    with ca.global_pickle_context():
        data = pickle.dumps(system)
    with ca.global_unpickle_context():
        return pickle.loads(data)


def test_a_system_pickles_without_its_buffers():
    system = _kit_systems()[0]
    w, a = np.zeros(system.n), np.zeros(system.step.size1_in(1))
    r = system.residual_at(w, a)  # buffers made
    again = _fresh(system)
    assert set(again.__dict__) == {"n", "step", "residual"}
    assert _same(again.residual_at(w, a), r)


def test_an_interrupt_while_the_buffers_are_made_leaves_none_half_made(monkeypatch):
    # Ctrl-C between making the buffers and binding their arrays must not leave this
    # thread with buffers bound to nothing (zeros, or freed memory, on the next call).
    system = _fresh(_kit_systems()[0])
    w = np.full(system.n, 0.01)
    a = np.linspace(0.1, 1.0, system.step.size1_in(1))
    expected = np.asarray(system.residual(w, a)).ravel()
    real, calls = ca.Function.buffer, []

    def interrupted(self):
        calls.append(self.name())
        if len(calls) == 2:  # the step's buffer made, the residual's not yet
            raise KeyboardInterrupt
        return real(self)

    monkeypatch.setattr(ca.Function, "buffer", interrupted)
    with pytest.raises(KeyboardInterrupt):
        system.residual_at(w, a)
    monkeypatch.setattr(ca.Function, "buffer", real)
    assert _same(system.residual_at(w, a), expected)
    assert _same(system.step_at(w, a)[0], expected)


def test_a_residual_with_a_structural_zero_is_read_as_it_is():
    w, a = ca.SX.sym("w", 3), ca.SX.sym("a", 1)
    system = _System(w, a, ca.vertcat(w[0] - a, ca.SX(1, 1), w[2] + w[1]))
    x, p = np.array([1.0, 2.0, 3.0]), np.array([10.0])
    assert _same(system.residual_at(x, p), np.array([-9.0, 0.0, 5.0]))
    r, jac = system.step_at(x, p)
    assert _same(r, np.array([-9.0, 0.0, 5.0]))
    assert _same(jac, np.array([[1.0, 0, 0], [0, 0, 0], [0, 1.0, 1.0]]))
