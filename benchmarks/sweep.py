"""Benchmark: an 11-point slope sweep (50..100 %, paper-fit, the paper's plan, each point
judged as the commands judge it: the plan, 2 s and on until the machine rests; the
default step).

Prints wall times and parallel efficiency, in this one run: serial in-process, 2 local
Dask worker processes (cluster start-up included, and without it), and the runs per
second per core, serially: judged points, and baseline runs (the plan only) against
their C loop alone.
Run: ``.venv/bin/python benchmarks/sweep.py``.
"""

from __future__ import annotations

import time

from anchorsim.batch import run_point
from anchorsim.model.horizon import DEFAULT_SETTLE_S, Horizon
from anchorsim.model.inputs import SampledInputs
from anchorsim.model.integrate import integrate
from anchorsim.model.parameters import load_parameters
from anchorsim.model.rest import DEFAULT_SETTLE_MAX_S
from anchorsim.model.simulation import DEFAULT_DT, _prepare, compiled_integrator
from anchorsim.model.topology import topology_of
from anchorsim.sweeps import WORKER_CONFIG, parse_axis, run_sweep
from anchorsim.trajectories import load_plan

DT = DEFAULT_DT
JUDGED = Horizon(settle_s=DEFAULT_SETTLE_S, settle_max_s=DEFAULT_SETTLE_MAX_S)


def main() -> None:
    params, plan = load_parameters("paper-fit"), load_plan("paper")
    axis = parse_axis("slope_percent", "50:100:5")
    compiled_integrator(True, topology_of(params))  # compile outside the timings
    run_point(params, plan, {"slope_percent": 50.0}, DT, JUDGED)  # warm caches

    t0 = time.perf_counter()
    serial = run_sweep([axis], params, plan, out_dir=None, workers=1, plots=False,
                       duration=JUDGED)
    t_serial = time.perf_counter() - t0

    t0 = time.perf_counter()
    parallel = run_sweep([axis], params, plan, out_dir=None, workers=2, plots=False,
                         duration=JUDGED)
    t_dask = time.perf_counter() - t0

    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    with dask.config.set(WORKER_CONFIG), LocalCluster(
            n_workers=2, threads_per_worker=1, dashboard_address=None,
            silence_logs=logging.WARNING) as cluster, Client(cluster) as client:
        # Workers warm up as the serial run did (model loaded, one point simulated).
        client.run(lambda: run_point(params, plan, {"slope_percent": 50.0}, DT, JUDGED)
                   and None)
        futs = [client.submit(run_point, params, plan, {"slope_percent": s}, DT, JUDGED,
                              pure=False) for s in axis.values]
        t0 = time.perf_counter()
        rows = client.gather(futs)
        t_dask_warm = time.perf_counter() - t0
    in_workers = sum(r["elapsed_s"] for r in rows)

    t_base, t_loop = _baseline_runs(params, plan)

    assert (parallel.table["rope_tension_max_kN"].to_numpy()
            == serial.table["rope_tension_max_kN"].to_numpy()).all()
    simulated = float(serial.table["elapsed_s"].sum())
    n = len(axis.values)
    print(f"11-point slope sweep, each point judged (the plan, 2 s, on until it rests) at "
          f"{DT * 1e3:g} ms, on 2 cores")
    print(f"serial in-process:             {t_serial:6.2f} s ({n / t_serial:.2f} runs/s on "
          f"one core; the points' own time {simulated:.2f} s, the sweep's overhead "
          f"{t_serial - simulated:.2f} s)")
    print(f"Dask, 2 workers (incl. start): {t_dask:6.2f} s -> speed-up "
          f"{t_serial / t_dask:.2f}x, efficiency {t_serial / t_dask / 2:.0%}")
    print(f"Dask, 2 warm workers:          {t_dask_warm:6.2f} s -> speed-up "
          f"{t_serial / t_dask_warm:.2f}x, efficiency {t_serial / t_dask_warm / 2:.0%} "
          "(target >= 1.8x); against the points' own serial time (the warm run does not "
          f"do the sweep's own work): {simulated / t_dask_warm:.2f}x")
    print(f"baseline runs (the plan only, {plan.total_duration:g} s), summaries only: "
          f"{1 / t_base:.2f} runs/s on one core (target >= 10); its C loop alone "
          f"{t_loop * 1e3:.0f} ms a run (at most {1 / t_loop:.1f} runs/s), the rest of a run "
          f"(statics, modes, statistics) {(t_base - t_loop) * 1e3:.0f} ms")
    own = serial.table["elapsed_s"].to_list()
    in_order, longest_first = _makespan(own, 2), _makespan(sorted(own, reverse=True), 2)
    print(f"the points' own time in the warm workers: {in_workers:.2f} s against "
          f"{simulated:.2f} s serially ({in_workers / simulated - 1:+.0%} per point); the "
          f"points take {min(own):.2f}-{max(own):.2f} s each: handed out in order to 2 "
          f"workers they could end at best after {in_order:.2f} s "
          f"({simulated / in_order:.2f}x), longest first {longest_first:.2f} s "
          f"({simulated / longest_first:.2f}x; a point's length is known only once it ran)")


def _baseline_runs(params, plan, n: int = 11) -> tuple[float, float]:
    """Seconds per baseline run (the plan only, summaries only: ``run_point``) and per run
    of its C loop alone (the same steps from the same state, nothing else)."""
    t0 = time.perf_counter()
    for _ in range(n):
        run_point(params, plan, {}, DT, None)
    per_run = (time.perf_counter() - t0) / n
    run = _prepare(params, plan, DT, None, True)
    inputs = SampledInputs().of(plan)
    integrate(run.integ, run.init.x0, inputs, run.k, DT, run.n_steps)  # sampled once
    t0 = time.perf_counter()
    for _ in range(n):
        integrate(run.integ, run.init.x0, inputs, run.k, DT, run.n_steps)
    return per_run, (time.perf_counter() - t0) / n


def _makespan(durations: list[float], workers: int) -> float:
    """When ``durations``, each handed in turn to the first free of ``workers``, end."""
    free = [0.0] * workers
    for d in durations:
        free[free.index(min(free))] += d
    return max(free)


if __name__ == "__main__":
    main()
