"""Benchmark: an 11-point slope sweep (50..100 %, paper-fit, the paper's plan, 0.1 ms).

Prints wall times and parallel efficiency, in this one run: serial in-process, 2 local
Dask worker processes (cluster start-up included, and without it), and CasADi's
``Function.map(n, "thread", 2)`` of the compiled block over the 11 points in one process.
Run: ``.venv/bin/python benchmarks/sweep.py``.
"""

from __future__ import annotations

import time

import numpy as np

from anchorsim.model.parameters import load_parameters
from anchorsim.model.simulation import compiled_integrator, plan_inputs
from anchorsim.model.statics import initial_state
from anchorsim.model.topology import topology_of
from anchorsim.sweeps import parse_axis, run_point, run_sweep
from anchorsim.trajectories import load_plan

DT = 1e-4


def casadi_thread_map(params, plan, slopes, threads: int = 2) -> tuple[float, np.ndarray]:
    """All points in lock-step through ``block.map(n, 'thread', threads)``."""
    model, integ = compiled_integrator(True, topology_of(params))
    inputs = plan_inputs(plan)
    u0 = inputs(np.array([0.0]))[0]
    t0 = time.perf_counter()
    inits = [initial_state(model, params.replace(slope_percent=s), u0) for s in slopes]
    n = len(slopes)
    X = np.stack([i.x0 for i in inits], axis=1)
    K = np.stack([model.dynamics.constants(i.p) for i in inits], axis=1)
    mapped = integ.block.map(n, "thread", threads)
    steps = round(plan.total_duration / DT)
    B, nodes = integ.steps, np.asarray(integ.nodes)
    n_blocks = -(-steps // B)
    t_stage = (np.arange(n_blocks * B)[:, None] + nodes[None, :]) * DT
    U_all = inputs(t_stage.ravel())
    peak = np.zeros(n)
    per = B * len(nodes)
    for b in range(n_blocks):
        U = U_all[b * per : (b + 1) * per].T
        Xb, Yb = mapped(X, np.tile(U, (1, n)), K, DT)
        Xb, Yb = np.asarray(Xb), np.asarray(Yb)
        X = Xb[:, B - 1 :: B]
        peak = np.maximum(peak, Yb[0].reshape(n, B).max(axis=1))
    return time.perf_counter() - t0, peak / 1e3


def main() -> None:
    params, plan = load_parameters("paper-fit"), load_plan("paper")
    axis = parse_axis("slope_percent", "50:100:5")
    compiled_integrator(True, topology_of(params))  # compile outside the timings
    run_point(params, plan, {"slope_percent": 50.0}, DT, None)  # warm caches

    t0 = time.perf_counter()
    serial = run_sweep([axis], params, plan, out_dir=None, workers=1, plots=False)
    t_serial = time.perf_counter() - t0

    t0 = time.perf_counter()
    dask = run_sweep([axis], params, plan, out_dir=None, workers=2, plots=False)
    t_dask = time.perf_counter() - t0

    import logging

    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.WARNING) as cluster, Client(cluster) as client:
        # Workers warm up as the serial run did (model loaded, one point simulated).
        client.run(lambda: run_point(params, plan, {"slope_percent": 50.0}, DT, None) and None)
        futs = [client.submit(run_point, params, plan, {"slope_percent": s}, DT, None,
                              pure=False) for s in axis.values]
        t0 = time.perf_counter()
        client.gather(futs)
        t_dask_warm = time.perf_counter() - t0

    t_map, peaks = casadi_thread_map(params, plan, axis.values)
    same = np.allclose(peaks, serial.table["rope_tension_max_kN"].to_numpy(), rtol=1e-9)
    assert np.allclose(dask.table["rope_tension_max_kN"], serial.table["rope_tension_max_kN"])

    print(f"11-point slope sweep, {plan.total_duration:g} s of operation each at "
          f"{DT * 1e3:g} ms, on {2} cores")
    print(f"serial in-process:             {t_serial:6.2f} s")
    print(f"Dask, 2 workers (incl. start): {t_dask:6.2f} s -> speed-up "
          f"{t_serial / t_dask:.2f}x, efficiency {t_serial / t_dask / 2:.0%}")
    print(f"Dask, 2 warm workers:          {t_dask_warm:6.2f} s -> speed-up "
          f"{t_serial / t_dask_warm:.2f}x, efficiency {t_serial / t_dask_warm / 2:.0%} "
          "(target >= 1.7x)")
    print(f"CasADi map 'thread' x2:        {t_map:6.2f} s -> speed-up "
          f"{t_serial / t_map:.2f}x (same peaks as serial: {same})")


if __name__ == "__main__":
    main()
