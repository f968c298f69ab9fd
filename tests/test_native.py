"""The native loops (model.compiled): the C time loop and its reverse sweep give what
CasADi's own block and adjoint give, the edited source keeps C99's fmax/fmin, and the
built model read back from disk is the model built anew (model.build_cache)."""

import logging
import math
import shutil

import casadi as ca
import numpy as np
import pytest
from test_cache_security import fresh_cache  # noqa: F401  (a fixture)
from test_integrate import D, H, N, P, driven_spring, sine_drive

from anchorsim.model import build_cache, compiled
from anchorsim.model.integrate import build_integrator, integrate, integrate_adjoint

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def pair():
    """The driven spring's block with its adjoint: in CasADi's virtual machine, native."""
    dyn, prescribed, outputs = driven_spring()
    kw = dict(prescribed=prescribed, outputs=outputs, steps=40, drive=sine_drive(),
              name="native_test", adjoint_directions=2)
    vm = build_integrator(dyn, compile=False, **kw)
    native = build_integrator(dyn, compile=True, **kw)
    assert vm.native is None and native.native is not None
    assert native.native_adjoint is not None
    k = np.concatenate([np.asarray(dyn.constants(P)).ravel(), D])
    return vm, native, k


def time_input(t):
    return t[:, None]


def test_the_native_loop_gives_the_blocks_states_and_outputs(pair):
    vm, native, k = pair
    x0 = np.array([0.01, -0.02])
    Xv, Yv = integrate(vm, x0, time_input, k, H, N)
    Xn, Yn = integrate(native, x0, time_input, k, H, N)
    assert Xn.shape == Xv.shape and Yn.shape == Yv.shape
    np.testing.assert_allclose(Xn, Xv, rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(Yn, Yv, rtol=1e-12, atol=1e-14)


def test_the_native_loops_refuse_arrays_they_would_read_past(pair):
    """The C loops take bare pointers: a constant vector one number short, or integer
    arrays, are refused before they run (CasADi's own buffers check the same)."""
    _, native, k = pair
    x0 = np.array([0.01, -0.02])
    with pytest.raises(ValueError, match="k has"):
        integrate(native, x0, time_input, k[:-1], H, N)
    X, _ = integrate(native, x0, time_input, k, H, N)
    seeds = np.zeros((2, N + 1, 2)), np.zeros((2, N, 2))
    with pytest.raises(ValueError, match="wrong size"):
        integrate_adjoint(native, X, time_input, k[:-1], H, *seeds)
    W = np.zeros((N, native.native.nw), dtype=np.int64)
    with pytest.raises(ValueError, match="float64"):
        native.native(x0, W, k, np.array([H]), np.empty((N, 2)), np.empty((N, 2)), N)


def test_the_native_reverse_sweep_gives_the_adjoints_gradients(pair):
    """Seeds on every state and output, and on the first and last state alone."""
    vm, native, k = pair
    x0 = np.array([0.01, -0.02])
    X, _ = integrate(native, x0, time_input, k, H, N)
    rng = np.random.default_rng(3)
    aX, aY = rng.normal(size=(2, N + 1, 2)), rng.normal(size=(2, N, 2))
    aX[1] = 0.0
    aX[1, 0, 0], aX[1, -1, 1] = 1.0, -2.0
    gv = integrate_adjoint(vm, X, time_input, k, H, aX, aY)
    gn = integrate_adjoint(native, X, time_input, k, H, aX, aY)
    for a, b in zip(gn, gv, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
    # and against central differences of the last state's second entry in d (omega)
    def last(d):
        Xd, _ = integrate(native, x0, time_input, np.concatenate([k[:-2], d]), H, N)
        return Xd[-1, 1]
    seeds = np.zeros((2, N + 1, 2))
    seeds[0, -1, 1] = 1.0
    _, gk = integrate_adjoint(native, X, time_input, k, H, seeds, np.zeros((2, N, 2)))
    e = np.array([0.0, 1e-6])
    fd = (last(D + e) - last(D - e)) / 2e-6
    assert gk[0, -1] == pytest.approx(fd, rel=1e-6)


def test_inline_fmax_and_fmin_keep_the_c99_rule(tmp_path, monkeypatch):
    """The larger (smaller) of two numbers; the number, when the other is NaN."""
    monkeypatch.setenv("ANCHORSIM_CACHE", str(tmp_path))
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    fn, ok = compiled.compile_function(
        ca.Function("minmax_rule", [x, y], [ca.fmax(x, y), ca.fmin(x, y)]))
    assert ok
    nan = math.nan
    for a, b in [(2.0, 1.0), (1.0, 2.0), (nan, 1.0), (1.0, nan), (-3.0, nan),
                 (nan, nan), (math.inf, 1.0), (-math.inf, nan)]:
        hi, lo = (float(v) for v in fn(a, b))
        np.testing.assert_equal([hi, lo], [np.fmax(a, b), np.fmin(a, b)])


def test_the_compiled_kinetic_energy_is_the_models():
    """Near the paper's parked state, each column's energy as the model's own function
    gives it (finite: a NaN everywhere would pass a comparison of NaNs)."""
    from anchorsim.model.parameters import load_parameters
    from anchorsim.model.rest import kinetic_energies
    from anchorsim.model.simulation import compiled_integrator, parked_inputs
    from anchorsim.model.statics import initial_state
    from anchorsim.trajectories import load_plan

    model, integ = compiled_integrator()
    u = parked_inputs(load_plan("paper"))
    init = initial_state(model, load_parameters("paper"), u)
    rng = np.random.default_rng(1)
    x = init.x0[:, None] + rng.normal(scale=0.05, size=(integ.nx, 7))
    got = kinetic_energies(model.energy, x, u, init.p)
    want = [float(model.energy(x[:, i], u, init.p)[0]) for i in range(7)]
    assert np.isfinite(want).all() and min(want) > 0
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # a strided view of states, as the rest probe passes them
    rows = np.ascontiguousarray(x.T)[::-2]
    np.testing.assert_allclose(kinetic_energies(model.energy, rows.T, u, init.p),
                               np.array(want)[::-2], rtol=1e-12)


def _counted():
    calls = []

    def make():
        calls.append(1)
        x = ca.SX.sym("x")
        return {"f": ca.Function("f", [x], [2 * x]), "x": x, "n": len(calls)}

    return calls, make


def test_a_build_is_read_back_and_only_the_same_build(fresh_cache):  # noqa: F811
    calls, make = _counted()
    first = build_cache.cached_build("probe", (1,), make)
    again = build_cache.cached_build("probe", (1,), make)
    assert len(calls) == 1 and again["n"] == 1
    assert float(again["f"](3.0)) == 6.0 and again["x"].name() == "x"
    other = build_cache.cached_build("probe", (2,), make)  # other arguments: built anew
    assert len(calls) == 2 and other["n"] == 2 and first["n"] == 1
    assert build_cache.build_key(("anchorsim.model",), 1) != build_cache.build_key(
        ("anchorsim.model", "anchorsim.optimize"), 1)


def test_a_damaged_or_unsafe_build_file_is_not_read(fresh_cache, caplog):  # noqa: F811
    _, make = _counted()
    build_cache.cached_build("probe", (1,), make)
    (path,) = fresh_cache.glob("probe_*.pickle")
    path.write_bytes(b"not a pickle")
    with caplog.at_level(logging.WARNING):
        assert build_cache.cached_build("probe", (1,), make)["n"] == 2
    assert "could not read" in caplog.text
    path.chmod(0o666)  # others may write it: it may hold anybody's code
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert build_cache.cached_build("probe", (1,), make)["n"] == 3
    assert "will not load" in caplog.text and "writable by others" in caplog.text
    assert path.stat().st_mode & 0o077 == 0  # replaced by a private file
