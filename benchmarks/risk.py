"""Benchmark: `anchorsim risk` on the paper-fit baseline site with the default
uncertainty set, N samples on 2 local Dask workers (cluster start-up included), against
the same samples' serial cost measured on the first 20 in this process (after 10 others
to warm it up).

Prints the wall time, runs per second, the parallel efficiency and P(unsafe), P(tip-over).
Run: ``.venv/bin/python benchmarks/risk.py [--samples 1000]`` (about 6 minutes for 1,000
on two cores).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from anchorsim.config import command_horizon, load_run_config
    from anchorsim.risk import run_risk
    from anchorsim.trajectories import load_plan as plan_of

    with tempfile.TemporaryDirectory() as tmp:
        site = Path(tmp) / "site.toml"
        site.write_text('base = "paper-fit"\n[uncertain]\nuse_defaults = true\n')
        run = load_run_config(str(site))
    plan = plan_of("paper")
    horizon = command_horizon(run, plan=plan)
    # Warm up first (the model, its statics systems per contact pattern, the compiled
    # step): the serial reference is the runs' own cost, as the workers' is after their
    # first samples.
    run_risk(run.params, plan, run.uncertain, samples=10, seed=1, duration=horizon,
             plots=False)
    t0 = time.perf_counter()
    serial = run_risk(run.params, plan, run.uncertain, samples=20, seed=0,
                      duration=horizon, plots=False)
    serial_s = time.perf_counter() - t0
    per_run = serial_s / 20
    t0 = time.perf_counter()
    res = run_risk(run.params, plan, run.uncertain, samples=args.samples, seed=0,
                   duration=horizon, workers=args.workers, plots=False)
    wall = time.perf_counter() - t0
    n = len(res.table)
    same = (serial.table["rope_tension_max_kN"].to_numpy()
            == res.table["rope_tension_max_kN"].to_numpy()[:20]).all()
    p, tip = res.probabilities["unsafe"], res.probabilities["tip_over"]
    print(f"risk on paper-fit's baseline site with the default uncertainty set "
          f"({len(run.uncertain)} inputs), {n} samples, seed 0")
    own = float(serial.table["elapsed_s"].mean())  # a sample's own run, without the
    in_workers = float(res.table["elapsed_s"].mean())  # command's fixed work
    print(f"serial, the first 20 samples in this process (warmed up): {serial_s:.1f} s -> "
          f"{per_run:.3f} s per sample with the command's own work (its statistics), "
          f"{own:.3f} s per judged run alone ({1 / own:.2f} runs/s on one core); the same "
          f"numbers as the parallel run's first 20: {bool(same)}")
    print(f"Dask, {args.workers} workers (cluster start included): {wall:.1f} s -> "
          f"{n / wall:.2f} runs/s; {own * n / wall:.2f}x the serial runs' own rate "
          f"(efficiency {own * n / wall / args.workers:.0%}); a run in a worker "
          f"{in_workers:.3f} s ({in_workers / own - 1:+.0%})")
    print(f"P(unsafe) {p['p']:.3f} [{p['low']:.3f}, {p['high']:.3f}]; P(tip-over) "
          f"{tip['p']:.3f} [{tip['low']:.3f}, {tip['high']:.3f}]; not computed "
          f"{res.summary['not_computed']}")


if __name__ == "__main__":
    main()
