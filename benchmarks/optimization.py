"""Benchmark: `anchorsim optimize` on the baseline sites.

Prints, for the paper-fit baseline site (Tab. 1 with the fitted friction, Tab. 2's task,
margins 2 and 2, slide <= 10 mm, every wheel loaded): wall time, IPOPT iterations,
simulations and gradient sweeps, the peak rope tension before and after, and whether the
requirements were met; and the time the paper set takes to be diagnosed infeasible.
Target: under 2 minutes. Run: ``.venv/bin/python benchmarks/optimization.py [MAX_ITER]``.
"""

from __future__ import annotations

import sys
import time

from optimize import InfeasibleSiteError, baseline_site, optimize_site
from optimize.evaluate import opt_blocks


def main() -> None:
    max_iter = int(sys.argv[1]) if len(sys.argv) > 1 else 30
    t0 = time.perf_counter()
    opt_blocks()
    print(f"build + compile of the optimiser's blocks (or cache load): "
          f"{time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    try:
        optimize_site(baseline_site("paper"))
    except InfeasibleSiteError as exc:
        print(f"paper: infeasible in {time.perf_counter() - t0:.1f} s: {exc}")
    for mode in ("pretension", "both"):
        opt = optimize_site(baseline_site("paper-fit"), mode, max_iter=max_iter)
        m, b = opt.measures, opt.baseline_measures
        print(f"paper-fit, {mode}: {opt.wall_time_s:.1f} s, {opt.iterations} iterations "
              f"({opt.status}), {opt.simulations} simulations, {opt.gradients} gradient sweeps; "
              f"peak {b['true_peak_kN']:.2f} -> {m['true_peak_kN']:.2f} kN (allowed "
              f"{opt.peak_limit_kN:.2f}), slide {b['slide_mm']:.1f} -> {m['slide_mm']:.1f} mm, "
              f"smallest wheel load {b['true_min_wheel_load_kN']:.1f} -> "
              f"{m['true_min_wheel_load_kN']:.1f} kN; requirements met: "
              f"{opt.extra['feasible']}")


if __name__ == "__main__":
    main()
