"""Application functions behind the command line: run, judge, write results."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from anchorsim.model.horizon import Horizon, as_horizon
from anchorsim.model.judge import Requirements, judge
from anchorsim.model.parameters import ParameterError, ParameterSet
from anchorsim.model.simulation import DEFAULT_DT, SimulationResult
from anchorsim.model.simulation import simulate as _simulate
from anchorsim.model.statistics import PlotRows, RunStatistics
from anchorsim.report import format_summary
from anchorsim.trajectories import MotionPlan, load_plan, plan_to_dict

from .output import (
    atomic_output_dir,
    claims_output,
    progress_bar,
    provenance,
    write_json,
)


def simulate(config: str | Path | Mapping | ParameterSet | None = None,
             plan: str | Path | MotionPlan | None = None, *,
             slope_percent: float | None = None, pretension_kN: float | None = None,
             dt: float = DEFAULT_DT, duration: float | None = None,
             **overrides: float) -> SimulationResult:
    """Simulate one crane operation.

    Parameters
    ----------
    config : str, path, mapping, ParameterSet or None
        ``"paper"`` (default), ``"paper-fit"``, a config (site) file, a mapping of the
        same (``{"base": "paper-fit", "site": {"slope_percent": 70}}``), or a set. A
        file's or mapping's ``[task]`` sets the plan and the horizon, as on the command
        line (over many cycles: ``anchorsim simulate --config``, or
        ``model.simulation.simulate_cycles``).
    plan : str, path, MotionPlan or None
        ``"paper"``, ``"idle"``, a plan file, or a plan; None: the config's task plan,
        else ``"paper"``.
    slope_percent, pretension_kN : float, optional
        Shortcuts for the two most changed inputs [%], [kN].
    dt : float
        RK4 step [s].
    duration : float, optional
        Simulated time [s] (default: the config's task, its cycle and settling time, else
        the plan's duration and the default settling time after it, 2 s: what every
        command judges).
    **overrides : float
        Any other parameter by its name (e.g. ``rope_length_m=40``).

    Returns
    -------
    model.simulation.SimulationResult
        ``.time`` [s], ``.frame()`` (units in the column names), ``.summary()``,
        ``.plot()``.
    """
    run, motion, horizon = _task(config, plan, duration)
    if horizon.cycles is not None:
        raise ParameterError(
            f"the config's [task] has cycles = {horizon.cycles}: one SimulationResult is one "
            "operation; run the cycles with `anchorsim simulate --config` or "
            "model.simulation.simulate_cycles")
    changes = {k: v for k, v in (("slope_percent", slope_percent),
                                 ("pretension_kN", pretension_kN)) if v is not None}
    changes.update(overrides)
    params = run.params.replace(source="Python API", **changes) if changes else run.params
    if horizon.settle_max_s is None:
        return _simulate(params, motion, dt=dt, duration=horizon.duration_s(motion))
    return _until_rest(params, motion, horizon, dt)


def _until_rest(params: ParameterSet, motion: MotionPlan, horizon: Horizon, dt: float
                ) -> SimulationResult:
    """The run the commands judge (on until the machine rests), held in memory: its
    pieces joined into one result (refused, as ``simulate`` is, if its longest would not
    fit in memory)."""
    from anchorsim.model.simulation import check_in_memory, compiled_integrator, simulate_over
    from anchorsim.model.topology import topology_of

    longest = round(horizon.max_duration_s(motion) / dt)
    check_in_memory(longest, dt, *compiled_integrator(True, topology_of(params)),
                    "`anchorsim simulate` streams it to disk (its longest, waiting for rest)")
    rows = PlotRows(longest + 1)  # every row kept
    for piece in simulate_over(params, motion, horizon, dt=dt):
        rows.add(piece.result)
    res, _ = rows.result()
    return res


def _task(config: Any, plan: Any, duration: float | None):
    """The run a Python API call names: its config (a name, a file, a mapping or a set),
    the plan (given, else the task's) and the horizon (``config.command_horizon``)."""
    from .config import RunConfig, command_horizon, load_run_config

    run = RunConfig(config) if isinstance(config, ParameterSet) else load_run_config(config)
    motion = (plan if isinstance(plan, MotionPlan) else load_plan(plan) if plan is not None
              else run.plan if isinstance(run.plan, MotionPlan) else load_plan(run.plan))
    return run, motion, command_horizon(run, plan=motion, duration=duration)


def sweep(axes: dict[str, str | float], config: str | Path | Mapping | ParameterSet | None = None,
          plan: str | Path | MotionPlan | None = None, *, workers: int | None = 1,
          scheduler: str | None = None, out_dir: str | Path | None = None, dt: float = DEFAULT_DT,
          duration: float | None = None, requirements: Requirements | None = None):
    """Simulate every combination of parameter values.

    ``axes`` maps parameter names to ``"START:STOP:STEP"`` strings (STOP included) or single
    values, e.g. ``{"slope_percent": "50:100:5"}``. ``config`` and ``plan`` as in
    ``simulate`` (a config's task sets the plan and the horizon, its cycles included).
    ``workers=1`` runs in this process; ``None`` starts a local Dask cluster with one
    process per core; ``scheduler`` uses an existing Dask scheduler. Returns a
    ``SweepResult`` (``.table`` with every point judged by ``requirements``, default the
    config's: ``safe``, ``limiting``; ``.knees``, ``.plot()``); with ``out_dir`` the rows
    also stream to ``sweep.csv`` there (resumable).
    """
    from .sweeps import parse_axis, run_sweep

    run, motion, horizon = _task(config, plan, duration)
    parsed = [parse_axis(k, str(v)) for k, v in axes.items()]
    return run_sweep(parsed, run.params, motion,
                     out_dir=Path(out_dir) if out_dir else None, dt=dt, duration=horizon,
                     workers=workers, scheduler=scheduler, plots=out_dir is not None,
                     requirements=requirements or run.requirements)


def optimize(site: str | Path | None = None, config: str | None = None, *,
             mode: str = "both", max_iter: int = 30, workers: int | None = None):
    """Pre-tension and link timing with the lowest peak rope tension within the margins.

    ``site`` is a site file (default: the paper's baseline site built on ``config``, or
    ``config`` itself when it is a file: a config file is a site file);
    ``mode`` is ``"both"``, ``"pretension"`` or ``"timing"``. Returns an
    ``OptimizationResult`` (``.record`` as in optimum.json, ``.plan`` to export,
    ``.feasible``, ``.plot()``). The two starts run side by side in two processes
    (``workers``: default one per core, at most 2 used; 1: one after the other). Raises
    ``optimize.InfeasibleSiteError`` with a diagnosis when statics alone rule the
    requirements out.
    """
    from anchorsim.optimize import load_site

    from .optimization import optimize_and_check

    if mode not in ("both", "pretension", "timing"):
        raise ValueError(f"mode must be 'both', 'pretension' or 'timing', got {mode!r}")
    from .config import is_config_file

    if site is None and (is_config_file(config) or isinstance(config, Mapping)):
        site, config = config, None  # one language: a config file is a site file
    return optimize_and_check(load_site(site, base=config), mode, max_iter=max_iter,
                              workers=workers or os.cpu_count() or 1)


def run_figures(stats: RunStatistics) -> dict[str, Any]:
    """The figures the judge reads, with the tip-over said in words."""
    return {**stats.key_figures(),
            "tip_over_description": stats.tipped.describe() if stats.tipped else None}


def run_inputs(params: ParameterSet, plan: MotionPlan, dt: float) -> dict[str, Any]:
    """What a run's result records of its inputs: the set, its values and sources, the
    plan, the step."""
    return {"parameter_set": params.name, "parameters": params.as_dict(),
            "parameter_sources": dict(params.sources), "plan": plan_to_dict(plan),
            "time_step_s": dt}


def simulation_report(stats: RunStatistics, req: Requirements,
                      plan: MotionPlan | None = None) -> dict[str, Any]:
    """summary.json content: key figures, verdict, inputs (``plan``: the plan run, over
    many cycles the way there; default the last piece's) and provenance."""
    res = stats.last
    summary = stats.summary()
    summary["verdict"] = judge(run_figures(stats), req).as_dict()
    inputs = {**run_inputs(res.params, plan or res.plan, res.dt),
              "duration_s": float(res.time[-1]), "requirements": req.as_dict()}
    return {**summary, "provenance": provenance(inputs)}


SEGMENT_STEPS = 50_000  # steps held in memory at once (25 s at the default 0.5 ms)
PLOT_ROWS = 100_000  # rows kept for the plots (up to twice this): every k-th step
# On disk per step: the parquet table (about 8 bytes per column before compression) and
# the csv rows (about 12 characters per value).
DISK_BYTES_PER_VALUE = 8


def cycle_records(per_cycle: dict[int, RunStatistics]) -> list[dict[str, Any]]:
    """Each cycle's figures (``summary.json`` ``cycles``), from its statistics by cycle
    number (from 0): what moved in each cycle, and since the start."""
    records: list[dict[str, Any]] = []
    for c in sorted(per_cycle):
        records.append(cycle_record(c, per_cycle[c], records[-1] if records else None))
    return records


def cycle_record(cycle: int, stats: RunStatistics, previous: dict[str, Any] | None
                 ) -> dict[str, Any]:
    """One cycle's figures; ``previous`` is the cycle before's record (None: the first)."""
    kf = stats.key_figures()
    before_mm = previous["cumulative_slide_mm"] if previous else 0.0
    before_payout_m = previous["winch_payout_m"] if previous else 0.0
    return {"cycle": cycle + 1,
            "rope_tension_max_kN": kf["rope_tension_max_kN"],
            "rope_tension_mean_kN": kf["rope_tension_mean_kN"],
            "rope_safety_factor_min": kf["rope_safety_factor_min"],
            "anchor_safety_factor_min": kf["anchor_safety_factor_min"],
            # the wheels' ground slip, the judge's slide (the c.g.'s: cg_end_mm)
            "slide_mm": kf["ground_slip_mm"] - before_mm,
            "cumulative_slide_mm": kf["ground_slip_mm"],
            "cg_end_mm": kf["harvester_slide_mm"],
            # the farthest from the parked position in the cycle, up or down
            "farthest_mm": kf["harvester_excursion_mm"],
            "min_wheel_load_kN": kf["min_wheel_load_kN"],
            "tip_distance_min_mm": kf["tip_distance_min_mm"],
            "energy_margin_min": kf["energy_margin_min"],
            "winch_payout_m": kf["winch_payout_m"],  # at the cycle's end, from the start
            "winch_payout_cycle_m": kf["winch_payout_m"] - before_payout_m,
            "tipped_over": kf["tipped_over"]}


@claims_output("simulate")
def run_simulation(params: ParameterSet, plan: MotionPlan | str, *, dt: float,
                   horizon: Horizon | float | None = None, out_dir: Path, plots: bool = True,
                   csv_rate: float = 1000.0, requirements: Requirements | None = None,
                   fail_unsafe: bool = False,
                   echo: Callable[[str], None] = print,
                   observer: Callable[[str, int, int | None], None] | None = None
                   ) -> SimulationResult:
    """Simulate over ``horizon`` (``model.horizon.Horizon``; a number: one operation that
    long; None: the plan's duration), streaming the time series into the result folder
    (written atomically), judge and print the key figures. Memory stays bounded by one
    segment however long the run; a run longer than ``PLOT_ROWS`` steps is plotted (and
    returned) every k-th step (summary.json ``plots_every_steps``). Over many cycles the
    verdict covers them all and summary.json lists each. ``observer(what, done, total)``
    hears the progress (the web page's)."""
    from anchorsim.model.simulation import simulate_over

    from .errors import UnsafeResultError
    from .output import TimeseriesWriter, check_free_space

    req = requirements or Requirements()
    plan = plan if isinstance(plan, MotionPlan) else load_plan(plan)
    horizon = as_horizon(horizon)
    cycles = horizon.cycles
    legs = simulate_over(params, plan, horizon, dt=dt, segment_steps=SEGMENT_STEPS,
                         progress=lambda d, n: progress(d, n))  # checked before the work
    n_steps, pause = legs.total_steps, legs.pause_s
    pieces = ((p.cycle, p.result) for p in legs)
    every = max(1, round(min(1.0 / (csv_rate * dt), n_steps)))  # at least the first row
    columns = 110  # the table's columns, about
    check_free_space(out_dir.parent, n_steps * columns * DISK_BYTES_PER_VALUE * (1 + 1.5 / every),
                     f"a run of {n_steps} steps")
    kept = PlotRows(PLOT_ROWS)
    stats = RunStatistics()
    per_cycle: dict[int, RunStatistics] = {}
    with progress_bar("simulating", "step", observer, unit_scale=True, leave=False
                      ) as progress, \
            atomic_output_dir(out_dir, "simulate") as tmp:
        writer = TimeseriesWriter(tmp, every)
        try:
            for c, seg in pieces:
                stats.feed(seg)
                if c not in per_cycle:
                    per_cycle[c] = RunStatistics(frames=False)
                per_cycle[c].feed(seg)
                writer.append(seg.frame())
                kept.add(seg)
        finally:
            writer.close()
        res, plot_every = kept.result()
        report = simulation_report(stats, req, legs.plan)
        report["plots_every_steps"] = plot_every
        report["horizon"] = horizon.as_dict()
        if cycles is not None:
            report["cycles"] = cycle_records(per_cycle)
            report["cycle_plan"] = {"count": cycles, "pause_s": pause,
                                    "leg_s": horizon.leg_duration(plan),
                                    "settle_s": horizon.settle_s,
                                    "back": plan_to_dict(horizon.back) if horizon.back
                                    else "the plan played backwards in time"}
        write_json(tmp / "summary.json", report)
        names = []
        if plots:
            from anchorsim.model.plotting import fig_cycles, save_figures

            names = save_figures(res, tmp, req)
            if cycles is not None:
                fig_cycles(report["cycles"], res.params, req).savefig(tmp / "fig_cycles.png",
                                                                      dpi=110)
                names.append("fig_cycles.png")
    echo(format_summary(report))
    from .recommend import for_run

    echo(for_run(report).text())
    echo(f"wrote {out_dir}/: timeseries.parquet ({writer.rows} rows), timeseries.csv "
         f"(every {every} steps), summary.json" + (f", {len(names)} plots" if names else "")
         + (f" (plotted every {plot_every} steps)" if names and plot_every > 1 else ""))
    if fail_unsafe and not report["verdict"]["safe"]:
        raise UnsafeResultError("; ".join(report["verdict"]["reasons"]))
    return res


@claims_output("simulate")
def run_rope_failure(params: ParameterSet, plan: MotionPlan | str, at: float | str, *,
                     dt: float, watch_s: float, out_dir: Path, plots: bool = True,
                     csv_rate: float = 1000.0,
                     echo: Callable[[str], None] = print):
    """The rope gives way at ``at`` (a time [s] or ``"peak"``): the plan up to then, the
    machine without the rope for ``watch_s`` (``model.rope_failure``); write its time
    series, summary.json (``rope_failure``: what the machine did, with all inputs) and
    fig_rope_failure.png beside the run's figures, and say what happened."""
    from anchorsim.model.rope_failure import simulate_rope_failure

    from .output import TimeseriesWriter
    from .report import format_rope_failure

    plan = plan if isinstance(plan, MotionPlan) else load_plan(plan)
    with atomic_output_dir(out_dir, "simulate") as tmp:
        failure = simulate_rope_failure(params, plan, at, dt=dt, watch_s=watch_s)
        res = failure.result
        every = max(1, round(min(1.0 / (csv_rate * dt), res.time.size)))
        writer = TimeseriesWriter(tmp, every)
        try:
            writer.append(res.frame())
        finally:
            writer.close()
        inputs = {**run_inputs(params, plan, dt), "rope_fails_at": at, "watch_s": watch_s}
        record = {"rope_failure": failure.as_dict(), "provenance": provenance(inputs)}
        write_json(tmp / "summary.json", record)
        names = []
        if plots:
            from anchorsim.model.plotting import fig_rope_failure

            fig_rope_failure(failure).savefig(tmp / "fig_rope_failure.png", dpi=110)
            names.append("fig_rope_failure.png")
    echo(format_rope_failure(record["rope_failure"]))
    echo(f"wrote {out_dir}/: timeseries.parquet ({writer.rows} rows), timeseries.csv "
         f"(every {every} steps), summary.json" + (", fig_rope_failure.png" if names else ""))
    return failure


def run_modes(params: ParameterSet, plan: MotionPlan | str):
    """Modes of the model linearised at the initial equilibrium (crane in the plan's
    start pose): a ``model.modes`` modal analysis."""
    from anchorsim.model.modes import parked_modes
    from anchorsim.model.simulation import compiled_integrator, parked_inputs
    from anchorsim.model.topology import topology_of

    plan = plan if isinstance(plan, MotionPlan) else load_plan(plan)
    model, _ = compiled_integrator(True, topology_of(params))
    return parked_modes(model, params, parked_inputs(plan))[2]
