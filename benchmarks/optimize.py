"""Benchmark: `anchorsim optimize` on the baseline sites.

Prints, for the paper-fit baseline site (Tab. 1 with the fitted friction, Tab. 2's task,
margins 2 and 2, slide <= 10 mm, every wheel loaded): wall time, IPOPT iterations,
simulations and gradient sweeps, the peak rope tension before and after, and whether the
requirements were met; the time the paper set takes to be diagnosed infeasible; and, as
the reference measured in the same run, one simulation and one gradient sweep of the
optimiser (so the wall time reads as a number of simulations), the instructions of the
optimiser's step and of its reverse mode (a sweep's floor), and the peak memory.
Both modes, and the timing's two starts one after the other and side by side (2 workers).
Target (issue 21): 30 s, converged. Run: ``.venv/bin/python benchmarks/optimize.py
[MAX_ITER]``.
"""

from __future__ import annotations

import resource
import sys
import time

from anchorsim.optimize import InfeasibleSiteError, baseline_site, optimize_site
from anchorsim.optimize.decision import layout
from anchorsim.optimize.evaluate import opt_integrator
from anchorsim.optimize.nlp import site_evaluator
from anchorsim.optimize.site import Site


def reference_costs(site: Site) -> tuple[float, float]:
    """Best-of-3 wall time of one simulation and of one gradient sweep (3 measures)."""
    ev = site_evaluator(site)
    cand = layout(site, "both").fixed
    sims, grads = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        run = ev.run(cand)
        sims.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ev.gradients(cand, run)
        grads.append(time.perf_counter() - t0)
    return min(sims), min(grads)


def main() -> None:
    max_iter = int(sys.argv[1]) if len(sys.argv) > 1 else 30
    t0 = time.perf_counter()
    integ = opt_integrator()
    print(f"build + compile of the optimiser's blocks (or cache load): "
          f"{time.perf_counter() - t0:.1f} s")
    m = integ.adjoint_directions
    forward, reverse = integ.step.n_instructions(), integ.step.reverse(m).n_instructions()
    print(f"the optimiser's RK4 step: {forward:,} instructions; its reverse mode for the {m} "
          f"measures (what a gradient sweep runs per step, the step recomputed inside): "
          f"{reverse:,} ({reverse / forward:.1f}x; the floor of a sweep against a "
          "simulation, before memory traffic)")
    t0 = time.perf_counter()
    try:
        optimize_site(baseline_site("paper"))
    except InfeasibleSiteError as exc:
        print(f"paper: infeasible in {time.perf_counter() - t0:.1f} s: {exc}")
    site = baseline_site("paper-fit")
    t_sim, t_grad = reference_costs(site)
    print(f"reference: one simulation {t_sim:.3f} s (the optimiser's horizon: "
          f"{site.cycle_time:g} s cycle + {site.settle_time:g} s settling, at 0.5 ms), one "
          f"gradient sweep of all three measures {t_grad:.3f} s = {t_grad / t_sim:.1f} "
          "simulations")
    runs = {}
    for mode, workers in (("pretension", 1), ("both", 1), ("both", 2)):
        opt = runs[mode, workers] = optimize_site(site, mode, max_iter=max_iter,
                                                  workers=workers)
        m, b = opt.measures, opt.baseline_measures
        spent = opt.simulations * t_sim + opt.gradients * t_grad
        print(f"paper-fit, {mode}, {workers} worker(s): {opt.wall_time_s:.1f} s wall = "
              f"{opt.wall_time_s / t_sim:.0f} simulations' time; simulations and sweeps "
              f"account for {spent:.1f} s of work ({opt.simulations} x {t_sim:.3f} + "
              f"{opt.gradients} x {t_grad:.3f}; the rest, statics, IPOPT and Python: "
              f"{max(workers * opt.wall_time_s - spent, 0):.1f} s of {workers} core(s))")
        print(f"paper-fit, {mode}: {opt.wall_time_s:.1f} s = {opt.wall_time_s / t_sim:.0f} "
              f"simulations, {opt.iterations} iterations ({opt.status}), {opt.simulations} "
              f"simulations, {opt.gradients} gradient sweeps; peak "
              f"{b['true_peak_kN']:.2f} -> {m['true_peak_kN']:.2f} kN (allowed "
              f"{opt.peak_limit_kN:.2f}), slide {b['slide_mm']:.1f} -> {m['slide_mm']:.1f} mm, "
              f"smallest wheel load {b['true_min_wheel_load_kN']:.1f} -> "
              f"{m['true_min_wheel_load_kN']:.1f} kN; requirements met: "
              f"{opt.extra['feasible']}")
    serial, parallel = runs["both", 1], runs["both", 2]
    same = bool((serial.z == parallel.z).all())
    gain = serial.wall_time_s / parallel.wall_time_s
    print(f"the two starts side by side: {parallel.wall_time_s:.1f} s against "
          f"{serial.wall_time_s:.1f} s one after the other ({gain:.2f}x); the same point: "
          f"{same}")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory of this process: {rss:.0f} MB")


if __name__ == "__main__":
    main()
