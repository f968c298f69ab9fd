"""`anchorsim optimize`: run the NLP, check the exported plan, write the result folder."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anchorsim.model.horizon import Horizon
from anchorsim.model.judge import judge, moved_mm
from anchorsim.model.simulation import DEFAULT_DT, SimulationResult, simulate_over
from anchorsim.model.statistics import PlotRows, RunStatistics, ground_slip
from anchorsim.optimize import InfeasibleSiteError, Optimum, Site, optimize_site
from anchorsim.optimize.evaluate import BETA_KN
from anchorsim.optimize.nlp import STALL_ITERATIONS, STALL_PEAK_REL, STALL_VIOLATION
from anchorsim.optimize.profiles import SMOOTHING_WIDTH
from anchorsim.report import format_optimum
from anchorsim.trajectories import LINKS, MotionPlan, dumps_plan, plan_to_dict, setpoints_frame

from . import __version__
from .output import atomic_output_dir, claims_output, config_toml, provenance, write_json


def site_inputs(site: Site) -> dict[str, Any]:
    """What defines the optimisation, for the result file."""
    req = site.requirements
    return {
        "site": site.name,
        "parameters": site.params.as_dict(),
        "parameter_sources": dict(site.params.sources),
        "anchor_capacity_source": site.anchor_capacity_source,
        "links": {n: {k: v for k, v in vars(lim).items()} for n, lim in site.links.items()},
        "cycle_time_s": site.cycle_time,
        "settle_time_s": site.settle_time,
        "cycles": site.cycles,
        "pause_s": site.pause_s,
        "pretension_range_kN": list(site.pretension_range_kN),
        "required_rope_safety_factor": req.rope_safety_factor,
        "required_anchor_safety_factor": req.anchor_safety_factor,
        "slide_tolerance_mm": req.slide_tolerance_mm,
        "min_wheel_load_kN": req.min_wheel_load_kN,
        "allow_wheel_lift_off": req.allow_wheel_lift_off,
        "rules": [vars(r) for r in site.rules],
        "baseline_plan": plan_to_dict(site.baseline),
    }


@dataclass(frozen=True)
class OptimizationResult:
    """An optimisation, checked by re-simulating its exported plan at the default step
    (``DEFAULT_DT``).

    Attributes
    ----------
    record : dict
        The content of optimum.json (pre-tension, peaks, margins, timings, solver report).
    optimum : optimize.Optimum
    plan : MotionPlan
        The exported plan (Ruckig reproduces its phases).
    check, baseline : SimulationResult
        The exported plan and the baseline, simulated at the default step (over many cycles: every
        k-th step of them, for the plots).
    figures, baseline_figures : dict
        Their key figures (``SimulationResult.key_figures``), over every step.
    """

    record: dict[str, Any]
    optimum: Optimum
    plan: MotionPlan
    check: SimulationResult
    baseline: SimulationResult
    figures: dict[str, Any]
    baseline_figures: dict[str, Any]

    @property
    def feasible(self) -> bool:
        """Whether every requirement holds."""
        return bool(self.record["feasible"])

    def plot(self):
        """Rope tension before and after."""
        from .plots import optimum_tension_figure

        return optimum_tension_figure(self.optimum, self.check, self.baseline)


def optimize_and_check(site: Site, mode: str, *, max_iter: int = 30,
                       progress: Callable[[int, dict[str, float]], None] | None = None,
                       workers: int = 1) -> OptimizationResult:
    """Optimise and re-simulate the exported plan and the baseline at the default step
    (``workers`` = 2: the optimiser's two starts at the same time, ``optimize_site``)."""
    check_resimulation_memory(site)  # before the work, as the optimiser's own runs
    opt = optimize_site(site, mode, max_iter=max_iter, progress=progress, workers=workers)
    params = site.params.replace(source="optimum", pretension_kN=opt.candidate.pretension_kN)
    # Over the optimiser's horizon (the cycle time and the settling time after it, or the
    # site's cycles), at the model's full resolution; the baseline the same way.
    check, stats = resimulate(site, params, opt.plan)
    base, base_stats = resimulate(site, site.params, opt.baseline_plan)
    kf, bf = stats.key_figures(), base_stats.key_figures()
    record = optimum_record(site, opt, check, base, kf, bf)
    record["winch"] = stats.winch()  # what the drum did in the re-simulation
    return OptimizationResult(record, opt, opt.plan, check, base, kf, bf)


PLOT_ROWS = 100_000  # rows kept for the plots of a many-cycle check (up to twice this)


def check_resimulation_memory(site: Site) -> None:
    """Refuse a site whose one-operation check at the default step would not fit in memory (many
    cycles are re-simulated in streamed segments)."""
    from anchorsim.model.parameters import ParameterError
    from anchorsim.model.simulation import compiled_integrator, memory_budget_bytes, step_bytes
    from anchorsim.model.topology import topology_of

    if site.horizon.cycles is not None:
        return
    seconds = max(site.baseline.total_duration, site.cycle_time) + site.settle_time
    n = round(seconds / DEFAULT_DT)
    need, budget = (n * step_bytes(*compiled_integrator(True, topology_of(site.params))),
                    memory_budget_bytes())
    if need > budget:
        raise ParameterError(
            f"the optimum's check over {seconds:g} s at {DEFAULT_DT:g} s ({n} steps) takes "
            f"about {need / 2**30:.3g} GiB in memory, over the {budget / 2**30:.3g} GiB limit "
            "($ANCHORSIM_MEMORY_GB): give a shorter cycle or settling time")


def check_horizon_of(site: Site, plan: MotionPlan) -> Horizon:
    """The horizon the optimum is checked over: the site's, each leg the plan's duration
    or the cycle time, whichever is longer, then on until the machine rests."""
    return dataclasses.replace(site.horizon, leg_s=max(plan.total_duration, site.cycle_time))


def resimulate(site: Site, params: Any, plan: MotionPlan
               ) -> tuple[SimulationResult, RunStatistics]:
    """``plan`` at the default step over the optimiser's horizon (``optimize.nlp.site_horizon``):
    the result (over many cycles every k-th step of it, streamed) and its statistics."""
    stats = RunStatistics(frames=False)
    horizon = check_horizon_of(site, plan)
    rows = PlotRows(PLOT_ROWS)  # then on until the machine rests (site.horizon)
    for piece in simulate_over(params, plan, horizon, dt=DEFAULT_DT):
        stats.feed(piece.result)
        rows.add(piece.result)
    return rows.result()[0], stats


def risk_at_optimum(site: Site, res: OptimizationResult, samples: int, seed: int = 0,
                    workers: int | None = 1, scheduler: str | None = None,
                    progress: Callable[[int, int], None] | None = None):
    """The optimum (its pre-tension and plan) re-judged over the site's ``[uncertain]``
    inputs, as ``anchorsim risk`` judges a setup (``risk.RiskResult``): the search itself
    is on the nominal values."""
    from .risk import run_risk

    return run_risk(res.check.params, res.plan, site.uncertain, samples=samples, seed=seed,
                    dt=DEFAULT_DT, duration=check_horizon_of(site, res.plan),
                    workers=workers, scheduler=scheduler, requirements=site.requirements,
                    progress=progress, plots=False)


def risk_record(risk: Any) -> dict[str, Any]:
    """optimum.json's ``risk`` block: the optimum's probabilities over the uncertainty."""
    s = risk.summary
    return {"probabilities": s["probabilities"], "samples": len(risk.table),
            "seed": s["inputs"]["seed"], "not_computed": s["not_computed"],
            "interval": s["interval"], "files": "risk.csv, risk.json",
            "search": "nominal: the optimiser meets the requirements at the nominal values; "
                      "the risk is the optimum re-judged over [uncertain] (a chance-"
                      "constrained search, P(unsafe) <= a target, is not built: it needs "
                      "the probability's gradient in the pre-tension and the timing, e.g. "
                      "a smoothed failure indicator over a fixed sample, at N simulations "
                      "per iterate)"}


@claims_output("optimize")
def run_optimization(site: Site, mode: str, out_dir: Path, *, plots: bool = True,
                     max_iter: int = 30, echo: Callable[[str], None] = print,
                     risk_samples: int | None = None, risk_seed: int = 0,
                     workers: int | None = 1,
                     observer: Callable[[str, int, int | None], None] | None = None
                     ) -> dict[str, Any]:
    """Optimise, re-simulate the exported plan at the default step (with ``risk_samples``:
    re-judge it over the site's ``[uncertain]`` inputs), write the folder atomically.
    ``workers``: processes for the two starts (at most 2 used) and the risk samples
    (None: one per core)."""
    req = site.requirements
    if risk_samples is not None:
        from anchorsim.model.parameters import ParameterError
        from anchorsim.model.uncertainty import MAX_SAMPLES

        if not site.uncertain:
            raise ParameterError(f"{site.name}: --risk-samples needs the site's [uncertain] "
                                 "table: nothing to sample")
        if not 2 <= risk_samples <= MAX_SAMPLES:
            raise ParameterError(f"--risk-samples must be from 2 to {MAX_SAMPLES:,}, got "
                                 f"{risk_samples}")
    from tqdm import tqdm

    from .errors import UnsafeResultError

    with tqdm(desc="optimising", unit="sim", disable=None) as bar:

        def progress(n: int, m: dict[str, float]) -> None:
            bar.update(1)
            if observer is not None:
                observer("optimising: simulations", bar.n, None)
            bar.set_postfix(peak_kN=f"{m['true_peak_kN']:.2f}", slide_mm=f"{m['slide_mm']:.1f}")

        try:
            res = optimize_and_check(site, mode, max_iter=max_iter, progress=progress,
                                     workers=workers or os.cpu_count() or 1)
        except InfeasibleSiteError as exc:
            record = {"status": "infeasible", "diagnosis": exc.diagnosis, "message": str(exc),
                      "required_rope_safety_factor": req.rope_safety_factor,
                      "required_anchor_safety_factor": req.anchor_safety_factor,
                      "provenance": provenance(site_inputs(site))}
            with atomic_output_dir(out_dir, "optimize") as tmp:
                write_json(tmp / "optimum.json", record)
            if risk_samples is not None:
                echo("--risk-samples: not run, the site is infeasible before any search")
            raise UnsafeResultError(f"infeasible site: {exc}") from None
    opt, check, base, record = res.optimum, res.check, res.baseline, res.record
    risk = None
    if risk_samples is not None:
        from .output import progress_bar

        with progress_bar("risk at the optimum", "sample", observer) as bar:
            risk = risk_at_optimum(site, res, risk_samples, risk_seed, workers=workers,
                                   progress=bar)
        record["risk"] = risk_record(risk)
    with atomic_output_dir(out_dir, "optimize") as tmp:
        write_json(tmp / "optimum.json", record)
        if risk is not None:
            from .risk import write_risk

            write_risk(risk, tmp, plots)
        (tmp / "plan.json").write_text(dumps_plan(opt.plan))
        # The site's machine at the optimal pre-tension, in the config language:
        # `anchorsim simulate --config DIR/config.toml` re-simulates the optimum.
        (tmp / "config.toml").write_text(config_toml(
            check.params, {"requirements": req.as_dict(),
                           "task": {"plan": "plan.json", "cycle_time_s": site.cycle_time,
                                    "settle_time_s": site.settle_time,
                                    "settle_max_s": site.horizon.settle_max_s,
                                    **({"cycles": site.cycles, "pause_s": site.pause_s or 0.0}
                                       if site.cycles is not None else {})}},
            f"anchorsim {__version__}: the optimum of site '{site.name}' "
            f"(pre-tension {record['pretension_kN']:.4g} kN, peak "
            f"{record['peak_rope_tension_kN']:.4g} kN over "
            + ("the cycle and settling time)" if site.cycles is None else
               f"{site.cycles} cycles there and back and the settling)")))
        setpoints_frame(opt.plan, 100.0).to_csv(tmp / "plan.csv", index=False,
                                                float_format="%.10g")
        if plots:
            from .plots import save_optimum_figures

            save_optimum_figures(tmp, site, opt, check, base)
    echo(format_optimum(record))
    from .recommend import for_optimum

    echo(for_optimum(record).text())
    if risk is not None:
        from .report import format_risk

        echo(f"over the site's [uncertain] inputs, the optimum ({risk_samples} samples, "
             f"seed {risk_seed}):")
        echo(format_risk(risk.summary))
    echo(f"wrote {out_dir}/: optimum.json, plan.json, plan.csv, config.toml"
         + (", risk.csv, risk.json" if risk is not None else "")
         + (", plots" if plots else ""))
    if not record["feasible"]:
        raise UnsafeResultError("no timing and pre-tension meets every requirement: "
                                + "; ".join(record["diagnosis"]))
    return record


def after_the_moves(site: Site, check: SimulationResult) -> dict[str, float] | None:
    """Peak tension, smallest wheel load and movement along the slope in the settling
    after the cycle (``settle_time`` and on until the machine rested), when only the
    residual sway of the machine and the log is left."""
    after = check.time > site.cycle_time
    if site.cycles is not None or not after.any():  # many cycles: the legs' rests
        return None
    loads = check.wheel_loads
    return {
        "duration_s": float(check.time[-1] - site.cycle_time),
        "rope_tension_max_kN": float(check.rope_tension[after].max() / 1e3),
        "min_wheel_load_kN": float(loads[after].min() / 1e3),
        "harvester_slide_mm": float(check.displacement("body_x")[-1] * 1e3),
        "ground_slip_mm": float(ground_slip(check)[-1] * 1e3),
    }


def _advice(site: Site, opt: Optimum, kf: dict[str, Any]) -> dict[str, str]:
    """Per judge criterion, what the site would need for the optimum to meet it."""
    req, peak = site.requirements, kf["rope_tension_max_kN"]
    pull = "a higher set-point" if site.params.constant_pull else "more pre-tension"
    timing = ("no timing within the cycle time keeps the machine upright; a longer cycle "
              "time or another task is needed" if opt.mode != "pretension" else
              "the baseline timing (not searched: pre-tension only) tips the machine over; "
              "search the timing too, or give a longer cycle time or another task")
    return {
        "tip_over": timing,
        "stability": "the machine turns towards a tipping line with more energy than the "
                     "barrier to tip over it: " + timing.split(";")[0].replace(
                         "keeps the machine upright", "keeps it calm enough"),
        "rope": f"a rope with a breaking force of at least {req.rope_safety_factor * peak:.1f}"
                " kN is needed",
        "anchor": f"an anchor resisting at least {req.anchor_safety_factor * peak:.1f} kN, or "
                  "a second anchor, is needed",
        "slide": f"a larger tolerance, {pull} (with an anchor that takes it) or a "
                 "longer cycle time would be needed",
        "wheel_load": f"at rest in the task's end pose the lightest wheel carries "
                      f"{opt.extra['end_pose_min_wheel_load_kN']:.1f} kN, so the motion must "
                      "stay within that: give the task a longer cycle time, change its end "
                      "pose, or accept lift-off (allow_wheel_lift_off = true)",
    }


def optimum_record(site: Site, opt: Optimum, check: SimulationResult,
                   base: SimulationResult, kf: dict[str, Any], bf: dict[str, Any]
                   ) -> dict[str, Any]:
    """optimum.json content (figures ``kf`` and the baseline's ``bf`` over the cycle and
    the settling time after it, or over the site's cycles)."""
    req = site.requirements
    nlp_peak = opt.measures["true_peak_kN"]
    links = {}
    for info in LINKS:
        prof = opt.plan.profiles[info.name]
        k = 1 / info.to_si
        m = opt.plan.links[info.name]
        links[info.name] = {
            "start_time_s": prof.motion.start_time, "end_time_s": prof.end_time,
            "acceleration_s": prof.acceleration_time, "steady_s": prof.steady_time,
            "braking_s": prof.braking_time,
            f"max_speed_{info.unit}_s": m.max_speed * k,
            f"max_acceleration_{info.unit}_s2": m.max_acceleration * k,
            f"max_braking_{info.unit}_s2": m.max_braking * k,
            f"peak_speed_{info.unit}_s": prof.peak_speed * k,
        }
    # The judge has the last word (what simulate would say of this plan); the diagnosis
    # adds to each failed criterion what would be needed to meet it.
    verdict = judge({**kf, "tip_over_description": check.tipped.describe()
                     if check.tipped else None}, req)
    advice = _advice(site, opt, kf)
    diagnosis = [f"{reason} {'with the best plan found' if c == 'tip_over' else 'at best'}"
                 + (f": {advice[c]}" if c in advice else "")
                 for c, reason in zip(verdict.failed, verdict.reasons, strict=True)]
    # The exported plan against every ordering rule of the site (a violation is an error
    # in the diagnosis, never a plan written as if it were fine).
    starts = {n: v["start_time_s"] for n, v in links.items()}
    ends = {n: v["end_time_s"] for n, v in links.items()}
    for rule in site.rules:
        late = rule.violation_s(starts, ends)
        if late > 1e-3:
            diagnosis.append(f"the plan breaks the rule '{rule.describe()}': {rule.link} "
                             f"starts {late:.3f} s too early")
    for n, link in links.items():
        if link["end_time_s"] > site.cycle_time * (1 + 1e-6):
            diagnosis.append(f"{n} reaches its target only at {link['end_time_s']:.2f} s "
                             f"(cycle time {site.cycle_time:g} s)")
    if not opt.success and not diagnosis:
        diagnosis.append("the best point found misses a requirement inside the optimiser "
                         "(0.5 ms step): a machine limit, an ordering rule, or the slide or "
                         "wheel loads by less than the re-simulation's resolution")
    return {
        # "optimal": IPOPT converged; "feasible": every requirement holds at the best point
        # found, but IPOPT ended without converging (the stall rule, the iteration limit
        # or another of its endings: a lower peak may exist).
        "status": ("infeasible" if diagnosis else "optimal" if opt.converged else "feasible"),
        "feasible": not diagnosis,
        "diagnosis": diagnosis,
        # The same judge as simulate, sweep and envelope, on the re-simulated optimum.
        "verdict": verdict.as_dict(),
        "mode": opt.mode,
        "pretension_kN": opt.candidate.pretension_kN,
        # locked: the pre-tension the winch locks at; constant-pull: the pull it holds
        "winch_mode": site.params["winch_mode"],
        "peak_rope_tension_kN": kf["rope_tension_max_kN"],
        "baseline_peak_rope_tension_kN": bf["rope_tension_max_kN"],
        "peak_allowed_kN": opt.peak_limit_kN,
        "rope_safety_factor": kf["rope_safety_factor_min"],
        "anchor_safety_factor": kf["anchor_safety_factor_min"],
        "required_rope_safety_factor": req.rope_safety_factor,
        "required_anchor_safety_factor": req.anchor_safety_factor,
        "harvester_slide_mm": kf["harvester_slide_mm"],
        "ground_slip_mm": kf["ground_slip_mm"],
        "harvester_excursion_mm": kf["harvester_excursion_mm"],
        "initial_slide_mm": kf["initial_slide_mm"],
        "moved_mm": moved_mm(kf),
        "min_wheel_load_kN": kf["min_wheel_load_kN"],
        "after_the_moves": after_the_moves(site, check),
        "baseline": {k: bf[k] for k in ("rope_tension_max_kN", "rope_safety_factor_min",
                                        "anchor_safety_factor_min", "harvester_slide_mm",
                                        "min_wheel_load_kN")},
        "links": links,
        "solver": {
            # per start, IPOPT's return status, or "Stalled": its best point gained less
            # than stall_rule's tolerances for stall_iterations iterations in a row, and the
            # start ended there
            "ipopt_status": opt.status, "success": opt.success, "iterations": opt.iterations,
            "stall_rule": {"stall_iterations": STALL_ITERATIONS,
                           "peak_relative": STALL_PEAK_REL,
                           "scaled_violation": STALL_VIOLATION},
            "wall_time_s": opt.wall_time_s, "simulations": opt.simulations,
            "gradient_sweeps": opt.gradients, "active_constraints": opt.active,
            "variables": dict(zip(opt.names, map(float, opt.z), strict=True)),
        },
        "reproduction": {
            "nlp_peak_kN": nlp_peak,
            "resimulated_peak_kN": kf["rope_tension_max_kN"],
            "relative_difference": (kf["rope_tension_max_kN"] - nlp_peak) / nlp_peak,
            "nlp_time_step_s": site.time_step, "resimulation_time_step_s": DEFAULT_DT,
            "acceleration_smoothing_s": SMOOTHING_WIDTH,
            "smooth_max_gap_kN": opt.measures["peak_kN"] - nlp_peak,
            "smooth_max_sharpness_per_kN": BETA_KN,
        },
        "provenance": provenance(site_inputs(site)),
    }


