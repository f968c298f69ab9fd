"""Benchmark: the paper's baseline (8.5 s of operation at the default 0.5 ms step, and at the
paper's 0.1 ms).

Prints, measured in this one run on this machine:

* build + compile time of the RK4 block into a fresh cache, and the load time when cached;
* the time from a new process's start to its first simulated block (cached library);
* run time of the baseline and the real-time factor (8.5 s / run time), at the default
  step and at the paper's; a whole ``simulate()`` call (statics, modes, outputs) beside it;
* ratios against (a) a plain C loop over the same generated RK4 step, edited and compiled
  as ours (``model.compiled``), its state kept in cache (the floor),
  (b) a Python loop calling the compiled step through zero-copy buffers, and
  (c) SciPy's solve_ivp (RK45) on the same compiled right-hand side at equal accuracy.

(b) and (c) run over a shorter horizon and are scaled; that is said where it is printed.
(d) many cycles against one long run, (e) the constant-pull winch against the locked one.
Run: ``.venv/bin/python benchmarks/simulate.py``.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from anchorsim.model.compiled import CFLAGS, _edit_source

DT, T_END = 5e-4, 8.5  # DEFAULT_DT (checked in main)
N = round(T_END / DT)
PAPER_DT = 1e-4


def timed(fn, repeat: int = 1) -> float:
    """The fastest of ``repeat`` runs: on this shared machine a run's time swings by tens
    of per cent with what else runs; the fastest is the code's own cost."""
    best = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best.append(time.perf_counter() - t0)
    return min(best)


def main() -> None:
    os.environ["ANCHORSIM_CACHE"] = tempfile.mkdtemp(prefix="anchorsim-bench-")
    from anchorsim.model import simulation
    from anchorsim.model.compiled import compile_function
    from anchorsim.model.integrate import integrate
    from anchorsim.model.parameters import load_parameters
    from anchorsim.model.rk import rk_step
    from anchorsim.model.statics import initial_state
    from anchorsim.trajectories import load_plan

    assert DT == simulation.DEFAULT_DT, "benchmark DT is not the default step"
    t0 = time.perf_counter()
    model, integ = simulation.compiled_integrator()
    compile_s = time.perf_counter() - t0
    simulation.compiled_integrator.cache_clear()
    t0 = time.perf_counter()
    simulation.compiled_integrator()
    cached_s = time.perf_counter() - t0

    plan = load_plan("paper")
    inputs = simulation.plan_inputs(plan)
    u0 = inputs(np.array([0.0]))[0]
    params = load_parameters("paper")
    init = initial_state(model, params, u0)
    k = model.dynamics.constants(init.p)
    run_s = timed(lambda: integrate(integ, init.x0, inputs, k, DT, N), repeat=5)
    X, _ = integrate(integ, init.x0, inputs, k, DT, N)
    n_paper = round(T_END / PAPER_DT)
    paper_s = timed(lambda: integrate(integ, init.x0, inputs, k, PAPER_DT, n_paper), repeat=3)
    whole_s = timed(lambda: simulation.simulate(params, plan), repeat=5)
    # After a whole run, so that everything a run builds is in the cache (model.build_cache)
    first_block = min(_first_block_in_new_process() for _ in range(3))

    # (a) plain C loops over the same generated step: the RK4 step alone, and the step with
    # the crane kinematics at its stage times and the outputs, i.e. the work of ours.
    npar = model.prescribed.sparsity_in(1).numel()
    up = np.asarray(model.prescribed(u0, k[:npar])).ravel()
    floor_bare = _c_loop(rk_step(model.dynamics.rhs), init.x0, np.tile(up, 3), k)
    floor_s = _c_loop(integ.step, init.x0, np.tile(u0, 3), k)

    # (b) Python loop over the compiled step (buffers, no conversions), 5,000 steps scaled.
    cstep, _ = compile_function(integ.step)
    buf, run = cstep.buffer()
    x = np.ascontiguousarray(init.x0.copy())
    out = np.empty_like(x)
    kk = np.ascontiguousarray(k)
    hh = np.array([DT])
    nodes = np.array([0.0, 0.5, 1.0])
    m = 5000
    U_all = inputs((np.arange(m)[:, None] + nodes[None, :]).ravel() * DT)

    def py_loop() -> None:
        xx = x.copy()
        buf.set_arg(2, memoryview(kk))
        buf.set_arg(3, memoryview(hh))
        buf.set_res(0, memoryview(out))
        for i in range(m):
            u = np.ascontiguousarray(U_all[3 * i : 3 * i + 3].T.ravel(order="F"))
            buf.set_arg(0, memoryview(xx))
            buf.set_arg(1, memoryview(u))
            run()
            xx[:] = out

    py_s = timed(py_loop, repeat=3) * N / m

    # (c) solve_ivp RK45 at the accuracy of RK4 at 0.1 ms, on 0.5 s, scaled to 8.5 s.
    ivp_s, ivp_note = _solve_ivp(model, init, k, inputs, X)

    print(f"baseline: {T_END} s of operation at dt = {DT * 1e3:g} ms ({N} RK4 steps), "
          f"parameter set 'paper', plan 'paper'")
    print(f"build + compile (fresh cache): {compile_s:.2f} s; load when cached: {cached_s:.2f} s")
    print(f"new process (the interpreter's start included) to its first simulated block "
          f"(cached, fastest of 3): {first_block:.2f} s (target < 0.5 s)")
    print(f"run: {run_s:.3f} s (fastest of 5) -> real-time factor {T_END / run_s:.1f}x "
          f"(target >= 100x, i.e. <= {T_END / 100:.3f} s); per step {run_s / N * 1e6:.1f} us")
    print(f"whole simulate() call (statics, modes, inputs, outputs): {whole_s:.3f} s -> "
          f"real-time factor {T_END / whole_s:.1f}x; its set-up {whole_s - run_s:.3f} s")
    print(f"at the paper's {PAPER_DT * 1e3:g} ms ({n_paper} steps): {paper_s:.3f} s -> "
          f"real-time factor {T_END / paper_s:.1f}x ({paper_s / run_s:.1f}x the default's "
          f"time; per step {paper_s / n_paper * 1e6:.1f} us)")
    print(f"(a) plain C loop over the same step with kinematics and outputs: {floor_s:.3f} s "
          f"-> ours / floor = {run_s / floor_s:.2f} (target <= 1.3); the bare RK4 step "
          f"alone: {floor_bare:.3f} s ({run_s / floor_bare:.2f})")
    print(f"(b) Python loop over the compiled step: {py_s:.2f} s (5,000 steps scaled) -> "
          f"{py_s / run_s:.1f}x slower than ours")
    print(f"(c) solve_ivp RK45 at equal accuracy: {ivp_s:.1f} s ({ivp_note}) -> "
          f"{ivp_s / run_s:.0f}x slower than ours (target >= 100x)")
    # (f) the machine as built: paper-fit's wide tyres (three radial contacts per tyre)
    # and its head swinging both ways
    # against the point contacts above, the same steps of the same plan.
    fit_params = load_parameters("paper-fit")
    wide_model, wide_s = _time_topology(fit_params, u0, inputs)
    print(f"(f) wide tyres, head both ways (paper-fit, "
          f"{wide_model.dynamics.rhs.n_instructions():,} instructions per right-hand side "
          f"against {model.dynamics.rhs.n_instructions():,}): "
          f"{wide_s:.3f} s for the same {N} steps -> {wide_s / run_s:.2f}x the point "
          f"contacts' (nothing stops either run early)")
    # (g) the running gear as built too: bogies and a pendulum axle (three coordinates
    # more) under paper-fit, against (f).
    built_model, built_s = _time_topology(fit_params.replace(running_gear="bogie"), u0,
                                          inputs)
    print(f"(g) bogies, pendulum axle and a head swinging both ways on wide tyres "
          f"({built_model.layout.nq} coordinates, "
          f"{built_model.dynamics.rhs.n_instructions():,} instructions): {built_s:.3f} s for "
          f"the same {N} steps -> {built_s / wide_s:.2f}x (f), {built_s / run_s:.2f}x the "
          "paper's")
    # (d) many cycles: the idle plan there and back, 10 cycles of 2 x 8.5 s, in segments
    # with the per-cycle figures, against 170 s of one parked run in memory.
    from anchorsim.model.statistics import RunStatistics

    def cycles() -> None:
        per: dict[int, RunStatistics] = {}
        for piece in simulation.simulate_cycles("paper", "idle", 10):
            per.setdefault(piece.cycle, RunStatistics(frames=False)).feed(piece.result)
        [st.key_figures() for st in per.values()]

    def one_run() -> None:
        st = RunStatistics(frames=False)
        for seg in simulation.simulate_segments("paper", "idle", duration=170.0):
            st.feed(seg)
        st.key_figures()

    cyc_s = timed(cycles)
    one_s = timed(one_run)
    print(f"(d) 10 cycles (idle plan there and back, 170 s, in 5 s segments with per-cycle "
          f"figures): {cyc_s:.2f} s vs one 170 s run in segments {one_s:.2f} s (ratio "
          f"{cyc_s / one_s:.2f}); RTF {170 / cyc_s:.1f}x vs the baseline's "
          f"{T_END / run_s:.1f}x")
    # (e) the constant-pull winch: the same operation with the drum's loop working (no
    # deadband: it acts at every step), against the locked winch, per simulated second.
    plan = Path(__file__).parent.parent / "examples" / "paper-half-speed.json"
    fit = load_parameters("paper-fit")
    pull = fit.replace(winch_mode="constant-pull", winch_deadband_kN=0.0)
    times: dict[str, list[float]] = {"locked": [], "constant-pull": []}
    for _ in range(5):  # interleaved, so that a busy moment hits both alike
        for name, params in (("locked", fit), ("constant-pull", pull)):
            times[name].append(timed(lambda params=params: simulation.simulate(params, plan)))
    # The fastest of each: a run's time here swings by +-30 % with the allocation of its
    # 180 MB of results, whichever mode it is.
    sims = {k: min(v) for k, v in times.items()}
    span = simulation.simulate(pull, plan).time[-1]
    print(f"(e) constant-pull winch (paper-fit, half-speed plan, {span:g} s, fastest of 5): "
          f"{sims['constant-pull']:.3f} s vs locked {sims['locked']:.3f} s (ratio "
          f"{sims['constant-pull'] / sims['locked']:.2f}; one compiled step serves both, "
          f"{wide_model.dynamics.rhs.n_instructions():,} instructions per right-hand side); RTF "
          f"{span / sims['constant-pull']:.1f}x")


def _time_topology(params, u0: np.ndarray, inputs) -> tuple:
    """The model ``params`` asks for, and the fastest of 5 runs over the baseline's steps."""
    from anchorsim.model import simulation
    from anchorsim.model.integrate import integrate
    from anchorsim.model.statics import initial_state
    from anchorsim.model.topology import topology_of

    model, integ = simulation.compiled_integrator(True, topology_of(params))
    init = initial_state(model, params, u0)
    k = model.dynamics.constants(init.p)
    return model, timed(lambda: integrate(integ, init.x0, inputs, k, DT, N, stop=None),
                        repeat=5)


def _c_loop(step: ca.Function, x0: np.ndarray, U: np.ndarray, k: np.ndarray) -> float:
    """Median time of a C program looping N steps of ``step`` (fixed inputs ``U``)."""
    n_out = step.n_out()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("step.c", {"with_header": True})
        gen.add(step)
        gen.generate(tmp + os.sep)
        _edit_source(Path(tmp) / "step.c")  # the same source and flags as ours
        arr = lambda name, v: f"static casadi_real {name}[{len(v)}] = {{{', '.join(map(repr, map(float, v)))}}};"  # noqa: E731,E501
        main_c = f"""
#include <stdio.h>
#include <time.h>
#include "step.h"
{arr('x', x0)}
{arr('U', U)}
{arr('k', k)}
static casadi_real h = {DT!r}, out[{len(x0)}], y[1000];
int main(void) {{
  const casadi_real* arg[4] = {{x, U, k, &h}};
  casadi_real* res[2] = {{out, {"y" if n_out > 1 else "0"}}};
  casadi_int iw[1000]; casadi_real w[100000];
  struct timespec a, b; clock_gettime(CLOCK_MONOTONIC, &a);
  for (int n = 0; n < {N}; ++n) {{
    {step.name()}(arg, res, iw, w, 0);
    for (int i = 0; i < {len(x0)}; ++i) x[i] = out[i];
  }}
  clock_gettime(CLOCK_MONOTONIC, &b);
  printf("%.6f %.17g\\n", (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec), x[0]);
  return 0;
}}
"""
        (Path(tmp) / "main.c").write_text(main_c)
        exe = Path(tmp) / "loop"
        flags = [f for f in CFLAGS if f not in ("-fPIC", "-shared")]
        subprocess.run(["gcc", *flags, str(Path(tmp) / "step.c"),
                        str(Path(tmp) / "main.c"), "-o", str(exe), "-lm"], check=True)
        times = [float(subprocess.run([str(exe)], capture_output=True, text=True,
                                      check=True).stdout.split()[0]) for _ in range(5)]
    return statistics.median(times)


def _first_block_in_new_process() -> float:
    """Seconds from starting a new interpreter to its first simulated block (read when
    the child reports the block, before it exits)."""
    code = (
        "from anchorsim.model.simulation import simulate\n"
        "class Stop(Exception): pass\n"
        "def p(done, total):\n"
        "    print('block', flush=True); raise Stop\n"
        "try:\n    simulate(progress=p)\nexcept Stop:\n    pass\n"
    )
    # Python's own bytecode cache counts as cached too: a shell that turns it off
    # (PYTHONDONTWRITEBYTECODE) would add the compile of every imported module (~70 ms).
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    t_start = time.perf_counter()
    with subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                          env=env) as proc:
        for line in proc.stdout:
            if line.strip() == "block":
                elapsed = time.perf_counter() - t_start
                break
        else:
            raise RuntimeError("the child simulated no block")
        proc.stdout.read()
    if proc.returncode:
        raise RuntimeError(f"the child failed (exit code {proc.returncode})")
    return elapsed


def _solve_ivp(model, init, k, inputs, X_ref):
    from scipy.integrate import solve_ivp

    rhs = model.dynamics.rhs
    npar = model.prescribed.sparsity_in(1).numel()
    p = k[:npar]
    buf, run = rhs.buffer()
    out = np.empty(rhs.sparsity_out(0).numel())
    kk = np.ascontiguousarray(k)
    buf.set_arg(2, memoryview(kk))
    buf.set_res(0, memoryview(out))
    presc = model.prescribed

    def f(t: float, x: np.ndarray) -> np.ndarray:
        u = np.ascontiguousarray(np.asarray(presc(inputs(np.array([t]))[0], p)).ravel())
        xx = np.ascontiguousarray(x)
        buf.set_arg(0, memoryview(xx))
        buf.set_arg(1, memoryview(u))
        run()
        return out.copy()

    t_end = 0.5
    n = round(t_end / DT)
    # Equal accuracy as in CASADI_NOTES.md: RK45 may not step further than our fixed step
    # (max_step = dt), with tight tolerances; both errors against RK4 at dt / 4.
    from anchorsim.model.integrate import integrate
    from anchorsim.model.simulation import compiled_integrator

    _, integ = compiled_integrator()
    ref, _ = integrate(integ, init.x0, inputs, k, DT / 4, 4 * n)
    err_ours = np.linalg.norm(X_ref[n, :34] - ref[-1, :34])
    t0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, t_end), init.x0, method="RK45", rtol=1e-8, atol=1e-11,
                    max_step=DT)
    el = time.perf_counter() - t0
    err = np.linalg.norm(sol.y[:34, -1] - ref[-1, :34])
    note = (f"max_step = dt, {sol.t.size} steps, error {err:.2g} m vs ours {err_ours:.2g} m "
            f"over 0.5 s, scaled to {T_END} s")
    return el * T_END / t_end, note


if __name__ == "__main__":
    main()
