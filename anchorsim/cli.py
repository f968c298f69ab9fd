"""The ``anchorsim`` command line: a thin layer over the Python API.

Conventions shared by every sub-command:

* exit codes: 0 ok, 2 bad input (message names what, where and what is allowed),
  3 infeasible or unsafe result, 1 internal error or numerical failure (``--debug``
  shows the traceback);
* output folders are written atomically: a failed run leaves ``--out`` as it was;
* SI inside; every option names its unit.
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from anchorsim.model.simulation import DEFAULT_DT

from . import __version__
from .errors import (
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_UNSAFE,
    input_error_types,
    numerical_error_types,
    unsafe_error_types,
)

if TYPE_CHECKING:
    from anchorsim.model.parameters import ParameterSet

log = logging.getLogger("anchorsim")



@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="anchorsim")
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only warnings and errors.")
@click.option("--debug", is_flag=True, help="Show tracebacks of internal errors.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool, debug: bool) -> None:
    """Rope tension, safety margins and crane motion of a harvester on a steep slope held
    by a winch rope tied to an anchor tree."""
    level = logging.WARNING if quiet else (logging.INFO, logging.DEBUG)[min(verbose, 1)]
    # Our own loggers at the chosen level; libraries (Dask's are chatty) at warnings.
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s",
                        stream=sys.stderr)
    logging.getLogger("anchorsim").setLevel(level)  # and anchorsim.model, ... below it
    ctx.obj = {"debug": debug}


CONFIG_OPTION = click.option(
    "--config", default=None, metavar="paper|paper-fit|FILE.toml",
    help="Parameter set: a built-in name or a TOML file of overrides (default: paper).",
)
PLAN_OPTION = click.option(
    "--plan", "plan_name", default=None, metavar="paper|idle|FILE.json",
    help="Crane motion plan: a built-in name or a plan file (default: the config file's "
         "[task] plan, else paper).",
)
class _Finite(click.ParamType):
    """A finite number (nan and inf are refused at the boundary, with the option's name),
    above ``low`` when one is given."""

    name = "number"

    def __init__(self, low: float | None = None, inclusive: bool = False) -> None:
        self.low, self.inclusive = low, inclusive

    def convert(self, value, param, ctx):
        try:
            x = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(x):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.low is not None and not (x > self.low or (self.inclusive and x == self.low)):
            self.fail(f"{value!r} must be {'>=' if self.inclusive else '>'} {self.low:g}",
                      param, ctx)
        return x


FINITE, POSITIVE, NON_NEGATIVE = _Finite(), _Finite(0.0), _Finite(0.0, inclusive=True)


class _TimeOrPeak(_Finite):
    """A time [s] >= 0, or ``peak``."""

    name = "seconds|peak"

    def convert(self, value, param, ctx):
        if isinstance(value, str) and value.strip().lower() == "peak":
            return "peak"
        try:
            float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is neither a time in seconds nor 'peak'", param, ctx)
        return super().convert(value, param, ctx)


def _slope_deg(ctx, param, value):
    """--slope-deg X as the slope in % (one of --slope-percent and --slope-deg)."""
    if value is None:
        return None
    if ctx.params.get("slope") is not None:
        raise click.UsageError("give --slope-percent or --slope-deg, not both")
    if not 0 <= value <= 45:
        raise click.BadParameter(f"{value:g} deg: give 0 to 45 deg (the model's 0 to 100 %)",
                                 ctx, param)
    ctx.params["slope"] = min(math.tan(math.radians(value)) * 100.0, 100.0)
    return value


def SLOPE_OPTION(f):  # a decorator, named as the other options
    """--slope-percent X or --slope-deg X: the ground slope."""
    f = click.option("--slope-deg", "slope_deg", type=FINITE, default=None, metavar="DEG",
                     expose_value=False, callback=_slope_deg,
                     help="Override the ground slope in degrees (30 deg = 57.7 %).")(f)
    return click.option("--slope-percent", "slope", type=FINITE, default=None, metavar="X",
                        is_eager=True,
                        help="Override the ground slope [%] (100 % = 45 deg).")(f)
PRETENSION_OPTION = click.option(
    "--pretension-kN", "pretension", type=FINITE, default=None, metavar="X",
    help="Override the rope pre-tension S_r0 [kN] (a constant-pull winch's set-point).")
WINCH_OPTION = click.option(
    "--winch", type=click.Choice(["locked", "constant-pull"]), default=None,
    help="Override the winch mode: locked once pre-tensioned (the paper's) or constant "
         "pull, holding the pre-tension ([winch] in the config sets its limits).")
DT_OPTION = click.option("--dt", type=POSITIVE, default=DEFAULT_DT, show_default=True,
                         metavar="SECONDS", help="Fixed RK4 time step [s].")
DURATION_OPTION = click.option(
    "--duration", type=FINITE, default=None, metavar="SECONDS",
    help="Simulated time [s] of one operation, no settling added (default: the config's "
         "[task], its cycle and settling time, else the plan's duration and 2 s of "
         "settling, each then on until the machine rests; longer keeps the crane still).")
SETTLE_MAX_OPTION = click.option(
    "--settle-max", "settle_max", type=FINITE, default=None, metavar="SECONDS",
    help="After the last move, go on with the crane still until the machine rests, for at "
         "most this long [s] (default: the config's [task] settle_max_s, else 30; with "
         "--duration: none). A run that ends moving is never judged safe.")
_REQUIREMENT_OPTIONS = (
    click.option("--required-rope-factor", "rope_safety_factor", type=FINITE, default=None,
                 metavar="N", help="Required rope margin [n_r] (breaking force / tension); "
                 "default: the config file's [requirements], else 2."),
    click.option("--required-anchor-factor", "anchor_safety_factor", type=FINITE,
                 default=None, metavar="N",
                 help="Required anchor margin [n_at] (uprooting force / pull across the "
                      "stem); default: the file's, else 2."),
    click.option("--slide-tolerance-mm", "slide_tolerance_mm", type=FINITE, default=None,
                 metavar="MM",
                 help="Largest admissible movement along the slope [mm] (settling when "
                      "parked plus the operation's slide); default: the file's, else 10."),
    click.option("--min-wheel-load-kN", "min_wheel_load_kN", type=FINITE, default=None,
                 metavar="KN",
                 help="Smallest admissible load on any wheel [kN]; default: the file's, "
                      "else 0.5."),
    click.option("--allow-wheel-lift-off", "allow_wheel_lift_off", is_flag=True,
                 default=None, help="Accept wheels leaving the ground (tipping over never "
                 "is)."),
    click.option("--min-energy-margin", "min_energy_margin", type=FINITE, default=None,
                 metavar="X",
                 help="Smallest admissible energy margin (1 - rolling energy towards a "
                      "tipping line / the barrier to tip over it, <= 1); default: the "
                      "file's, else 0."),
)


def _say_nominal(uncertain: tuple) -> None:
    """A command that runs a file's nominal values says so when the file also has an
    [uncertain] table (read, not silently dropped)."""
    if uncertain:
        click.echo(f"nominal values: the config's [uncertain] table "
                   f"({', '.join(u.name for u in uncertain)}) is what `anchorsim risk` "
                   "samples")


def _out(out_dir: Path | None, command: str) -> Path:
    """--out, else a new folder ``out/COMMAND-DATE-TIME`` of its own: a run replaces only
    a result folder the user named."""
    if out_dir is not None:
        return out_dir
    import time

    stamp = time.strftime("%Y%m%d-%H%M%S")
    path, n = Path("out") / f"{command}-{stamp}", 2
    while path.exists():
        path, n = Path("out") / f"{command}-{stamp}-{n}", n + 1
    return path


def _run_config(config: str | None):
    """The run a --config names (``config.load_run_config``: the file is read once)."""
    from .config import load_run_config

    return load_run_config(config)


def _plan(plan_name: str | None, run):
    """--plan, else the config's task plan (a ``MotionPlan``)."""
    from anchorsim.trajectories import MotionPlan, load_plan

    plan = plan_name or run.plan
    return plan if isinstance(plan, MotionPlan) else load_plan(plan)


def requirement_options(f):
    """The requirement options every judging command takes, passed on as one
    ``requirements`` argument (``model.judge.Requirements``)."""
    import functools

    @functools.wraps(f)
    def wrapper(*args, **kwargs):
        import dataclasses

        given = {k: kwargs.pop(k) for k in ("rope_safety_factor", "anchor_safety_factor",
                                             "slide_tolerance_mm", "min_wheel_load_kN",
                                             "allow_wheel_lift_off", "min_energy_margin")}
        # Defaults from the site or config file the command reads (one language).
        site_file = kwargs.get("site_file")
        if site_file:
            from anchorsim.optimize import load_site

            base = load_site(site_file).requirements
        else:
            base = _run_config(kwargs.get("config")).requirements
        try:
            req = dataclasses.replace(base, **{k: v for k, v in given.items()
                                               if v is not None})
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None
        return f(*args, requirements=req, **kwargs)

    for option in reversed(_REQUIREMENT_OPTIONS):
        wrapper = option(wrapper)
    return wrapper
WORKERS_OPTION = click.option(
    "--workers", type=click.IntRange(min=1), default=None, metavar="N",
    help="Local Dask worker processes (default: one per core; 1 = serial).")
SCHEDULER_OPTION = click.option(
    "--scheduler", default=None, metavar="ADDRESS",
    help="Use an existing Dask scheduler (e.g. tcp://host:8786) instead.")


def _parameters(params: ParameterSet, slope: float | None,
                pretension: float | None, winch: str | None = None) -> ParameterSet:
    """The config's parameters with the command line's slope, pre-tension and winch."""
    given = (("slope_percent", slope, "--slope-percent"), ("pretension_kN", pretension,
             "--pretension-kN"), ("winch_mode", winch, "--winch"))
    changes = {k: v for k, v, _ in given if v is not None}
    if not changes:
        return params
    from anchorsim.model.parameters import ParameterError

    try:
        return params.replace(source="command line", **changes)
    except ParameterError as exc:  # say that the command line set it, not the config
        opts = " ".join(f"{o} {v}" for _, v, o in given if v is not None)
        raise ParameterError(f"{opts} on {exc}") from None


@cli.command()
@click.option(
    "--plan", "plan_name", default="paper", show_default=True, metavar="paper|idle|FILE.json",
    help="Built-in plan name or a plan file (JSON, degrees/metres and seconds).",
)
@click.option(
    "--rate", "rate_hz", type=POSITIVE, default=100.0,
    show_default=True, metavar="HZ", help="Sampling rate of plan.csv set-points [Hz].",
)
@click.option(
    "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True,
    metavar="DIR", help="Output folder for plan.json, plan.csv and plan.png.",
)
@click.option("--no-plots", is_flag=True, help="Skip plan.png.")
@CONFIG_OPTION
def plan(plan_name: str, rate_hz: float, out_dir: Path, no_plots: bool,
         config: str | None) -> None:
    """Resolve a motion plan with Ruckig and export it.

    Writes DIR/plan.json (inputs and resolved phases), DIR/plan.csv (time_s and each link's
    coordinate, speed and acceleration at --rate, for a machine controller) and DIR/plan.png.
    Prints the resolved phase durations beside the paper's Tab. 2. The plan must stay
    within the crane's reach and drive limits (--config's [crane] table; default the
    paper's machine).
    """
    from anchorsim.trajectories import (
        check_within,
        crane_limits,
        dumps_plan,
        load_plan,
        setpoints_frame,
    )

    from .output import atomic_output_dir, check_output_dir
    from .report import format_phase_table

    check_output_dir(out_dir, "plan")  # before the work, not after it
    motion = load_plan(plan_name)
    params = _run_config(config).params  # the crane the plan is for
    check_within(motion, crane_limits(params.values), f"plan '{plan_name}' on '{params.name}'")

    click.echo(format_phase_table(motion))
    frame = setpoints_frame(motion, rate_hz)
    with atomic_output_dir(out_dir, "plan") as tmp:
        (tmp / "plan.json").write_text(dumps_plan(motion), encoding="utf-8")
        frame.to_csv(tmp / "plan.csv", index=False, float_format="%.10g")
        if not no_plots:
            from anchorsim.trajectories.plotting import plot_plan

            fig = plot_plan(motion)
            fig.savefig(tmp / "plan.png", dpi=110)
    click.echo(f"wrote {out_dir}/plan.json, plan.csv ({len(frame)} rows at {rate_hz:g} Hz)"
               + ("" if no_plots else ", plan.png"))


@cli.command()
@CONFIG_OPTION
@PLAN_OPTION
@SLOPE_OPTION
@PRETENSION_OPTION
@WINCH_OPTION
@DT_OPTION
@DURATION_OPTION
@SETTLE_MAX_OPTION
@click.option("--csv-rate", type=POSITIVE, default=1000.0,
              show_default=True, metavar="HZ",
              help="Sampling rate of timeseries.csv [Hz]; the parquet file has every step.")
@click.option("--fail-unsafe", is_flag=True,
              help="Exit with code 3 when a margin is not met or a wheel lifts off.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, metavar="DIR",
              help="Output folder (default: a new out/simulate-DATE-TIME; a run replaces "
                   "only a folder you name).")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option("--cycles", type=click.IntRange(min=1), default=None, metavar="N",
              help="Repeat the plan there and back N times, the state carried over (the "
              "verdict covers every cycle; summary.json lists each, fig_cycles.png).")
@click.option("--pause-s", type=NON_NEGATIVE, default=None, metavar="SECONDS",
              help="More rest after each leg of a cycle, beyond the cycle time (the config's "
              "[task] cycle_time_s, else the plan's duration) [s] (default: the config's "
              "[task] pause_s, else 0).")
@click.option("--return-plan", default=None, metavar="FILE.json",
              help="The way back of a cycle (default: the plan played backwards in time).")
@click.option("--rope-fails-at", "rope_fails_at", type=_TimeOrPeak(0.0, inclusive=True),
              default=None, metavar="SECONDS|peak",
              help="The rope (or the anchor) gives way at this time of the plan [s], or at "
              "its peak tension: what the machine does without it (stops on its brakes, "
              "tips over or runs away; summary.json rope_failure, fig_rope_failure.png).")
@click.option("--size-anchor", "size_anchor", is_flag=True,
              help="Also find the smallest anchor tree per species that keeps the anchor "
              "margin (a few more runs of the same task; the site tree's slenderness).")
@click.option("--watch-s", "watch_s", type=POSITIVE, default=None, metavar="SECONDS",
              help="With --rope-fails-at: how long to watch the machine after the failure "
              "or the crane's last move, whichever is later [s] (default 10, at most 30).")
@requirement_options
def simulate(config: str | None, plan_name: str, slope: float | None,
             pretension: float | None, winch: str | None, dt: float, duration: float | None,
             settle_max: float | None, csv_rate: float,
             fail_unsafe: bool, out_dir: Path | None, no_plots: bool, cycles: int | None,
             pause_s: float | None, return_plan: str | None, rope_fails_at: float | str | None,
             size_anchor: bool, watch_s: float | None, requirements) -> None:
    """Simulate one crane operation: rope tension, margins, displacements, wheel loads.

    With no options: the paper's baseline (Tab. 1 parameters, Tab. 2 motion, 2 s of
    settling after it and then on until the machine rests, up to 30 s; RK4 at 0.5 ms).
    Writes DIR/timeseries.parquet (every step), DIR/timeseries.csv (at --csv-rate),
    DIR/summary.json (key figures, Tab. 3 beside the paper, all inputs, version) and the
    plots of the paper's Fig. 2, 3, S3-S5 and S6.
    """
    from anchorsim.trajectories import load_plan

    from .api import run_simulation
    from .config import command_horizon

    run = _run_config(config)
    params = _parameters(run.params, slope, pretension, winch)
    motion = _plan(plan_name, run)
    out_dir = _out(out_dir, "simulate")
    if rope_fails_at is not None:
        _rope_failure(params, motion, run, rope_fails_at, watch_s, dt=dt, out_dir=out_dir,
                      plots=not no_plots, csv_rate=csv_rate,
                      refused={"--duration": duration, "--settle-max": settle_max,
                               "--cycles": cycles, "--pause-s": pause_s,
                               "--return-plan": return_plan, "--fail-unsafe": fail_unsafe
                               or None, "--size-anchor": size_anchor or None})
        return
    if watch_s is not None:
        raise click.UsageError("--watch-s goes with --rope-fails-at")
    horizon = command_horizon(run, plan=motion, duration=duration, cycles=cycles,
                              pause_s=pause_s,
                              back=load_plan(return_plan) if return_plan else None,
                              settle_max=settle_max)
    _say_nominal(run.uncertain)
    if size_anchor:
        from .anchor_size import size_anchor as sized

        for a in sized(params, motion, horizon, requirements, dt=dt):
            click.echo(f"anchor: {a.text()}")
    run_simulation(params, motion, dt=dt, horizon=horizon, out_dir=out_dir,
                   plots=not no_plots, csv_rate=csv_rate, requirements=requirements,
                   fail_unsafe=fail_unsafe, echo=click.echo)


def _rope_failure(params: ParameterSet, motion, run, at: float | str, watch_s: float | None,
                  *, refused: dict, **kw) -> None:
    """``simulate --rope-fails-at``: one operation up to the failure, then the watch."""
    from anchorsim.model.rope_failure import DEFAULT_WATCH_S

    from .api import run_rope_failure

    given = [k for k, v in refused.items() if v is not None]
    if given:
        raise click.UsageError(f"--rope-fails-at watches one operation's failure: "
                               f"{', '.join(given)} cannot be used with it (--watch-s sets "
                               "how long the machine is watched after it)")
    if run.horizon.cycles is not None:
        click.echo(f"note: the config's [task] asks {run.horizon.cycles} cycles; the rope "
                   "fails within the first operation of the plan")
    _say_nominal(run.uncertain)
    run_rope_failure(params, motion, at, watch_s=DEFAULT_WATCH_S if watch_s is None
                     else watch_s, echo=click.echo, **kw)


@cli.command()
@CONFIG_OPTION
@PLAN_OPTION
@SLOPE_OPTION
@PRETENSION_OPTION
@DT_OPTION
@click.option("--max-hz", type=FINITE, default=300.0, show_default=True, metavar="HZ",
              help="List modes up to this frequency [Hz].")
def modes(config: str | None, plan_name: str, slope: float | None, pretension: float | None,
          dt: float, max_hz: float) -> None:
    """Natural frequencies of the model linearised at its initial state.

    Each mode with its damping ratio and dominant coordinates, and the RK4 stability bound
    for the time step.
    """
    from .api import run_modes
    from .report import format_modes

    run = _run_config(config)
    params = _parameters(run.params, slope, pretension)
    _say_nominal(run.uncertain)
    modal = run_modes(params, plan_name or run.plan)
    click.echo(format_modes(params, modal, dt=dt, max_hz=max_hz))


# Unknown options pass as arguments: an axis may start below zero (-1.5:-0.5:0.5); a
# mistyped option is then refused by name among the axes.
@cli.command(context_settings={"ignore_unknown_options": True})
@click.argument("axes", nargs=-1, required=True, metavar="PARAM START:STOP:STEP [...]")
@CONFIG_OPTION
@PLAN_OPTION
@DT_OPTION
@DURATION_OPTION
@SETTLE_MAX_OPTION
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("out/sweep"), show_default=True, metavar="DIR",
              help="Folder for sweep.csv (streamed, resumable), sweep.json and sweep.png.")
@WORKERS_OPTION
@SCHEDULER_OPTION
@click.option("--no-plots", is_flag=True, help="Skip sweep.png.")
@requirement_options
def sweep(axes: tuple[str, ...], config: str | None, plan_name: str, dt: float,
          duration: float | None, settle_max: float | None, out_dir: Path,
          workers: int | None, scheduler: str | None,
          no_plots: bool, requirements) -> None:
    """Simulate a cartesian product of parameter values, in parallel on Dask.

    Each PARAM is a parameter name of the TOML file (slope_percent, pretension_kN,
    rope_length_m, harvester_mass_kg, wheel_friction, log_length_m, anchor_capacity_kN,
    ...; see docs/parameters.md) followed by START:STOP:STEP in its unit (STOP included).
    Rows stream to DIR/sweep.csv; running the same sweep again into DIR resumes it. Every
    point is judged like `simulate` judges a run (columns safe, limiting, failed). With
    slope_percent swept, the knee (the slope above which the rope, not the wheels, holds
    the machine) is printed and written to DIR/knee.json.
    """

    from anchorsim.model.parameters import ParameterError

    from .output import progress_bar
    from .report import format_sweep
    from .sweeps import parse_axis, run_sweep

    if workers is not None and scheduler is not None:
        raise click.UsageError("give either --workers or --scheduler, not both")
    for name in axes[::2]:
        if name.startswith("-"):
            raise click.UsageError(f"No such option: {name} (see anchorsim sweep --help)")
    if len(axes) % 2:
        raise ParameterError(
            f"sweep: expected pairs PARAM START:STOP:STEP, got {' '.join(axes)}")
    parsed = [parse_axis(axes[i], axes[i + 1]) for i in range(0, len(axes), 2)]
    from .config import command_horizon

    run = _run_config(config)
    params, motion = run.params, _plan(plan_name, run)
    horizon = command_horizon(run, plan=motion, duration=duration, settle_max=settle_max)
    _say_nominal(run.uncertain)
    with progress_bar("sweep", "point") as progress:
        res = run_sweep(parsed, params, motion, out_dir=out_dir, dt=dt, duration=horizon,
                        workers=workers, scheduler=scheduler, progress=progress,
                        plots=not no_plots, requirements=requirements)
    bad = (~res.table["computed"].astype(bool)).sum()
    click.echo(format_sweep(res.table, res.knees))
    n = len(res.table)
    again = f"; {res.resumed} kept from the earlier run there" if res.resumed else ""
    click.echo(f"wrote {out_dir}/sweep.csv ({n} point{'s' if n != 1 else ''}, {bad} failed"
               f"{again})")


@cli.command()
@CONFIG_OPTION
@PLAN_OPTION
@click.option("--samples", type=click.IntRange(min=2), required=True, metavar="N",
              help="How many independent draws of the config's [uncertain] parameters.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the draws: the same seed, the same samples and numbers.")
@click.option("--target-ci", "target_ci", type=click.FloatRange(0, 1, min_open=True,
              max_open=True), default=None, metavar="WIDTH",
              help="Stop at the first N (at most --samples) at which every probability's "
                   "95 % interval is at most this wide (e.g. 0.1).")
@DT_OPTION
@DURATION_OPTION
@SETTLE_MAX_OPTION
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, metavar="DIR",
              help="Folder for risk.csv (streamed, resumable), risk.json and risk.png "
                   "(default out/risk: resumed by the same command, never replaced by "
                   "another).")
@WORKERS_OPTION
@SCHEDULER_OPTION
@click.option("--no-plots", is_flag=True, help="Skip risk.png.")
@requirement_options
def risk(config: str | None, plan_name: str, samples: int, seed: int,
         target_ci: float | None, dt: float,
         duration: float | None, settle_max: float | None, out_dir: Path | None,
         workers: int | None, scheduler: str | None, no_plots: bool, requirements) -> None:
    """How likely the setup fails: Monte-Carlo over the config's [uncertain] table.

    Each sample draws every uncertain parameter (independently, seeded) and is judged as
    `simulate` judges a run. Prints P(unsafe) and P(each criterion fails) with exact 95 %
    binomial intervals, and the inputs that drive them (rank correlations). Rows stream
    to DIR/risk.csv; running the same command into DIR resumes it.
    """
    from .config import command_horizon
    from .output import progress_bar
    from .report import format_risk
    from .risk import run_risk

    if workers is not None and scheduler is not None:
        raise click.UsageError("give either --workers or --scheduler, not both")
    run = _run_config(config)
    if not run.uncertain:
        from anchorsim.model.parameters import ParameterError

        raise ParameterError(f"{config or 'paper'}: no [uncertain] table: nothing to sample "
                             "(see README, `anchorsim risk`)")
    motion = _plan(plan_name, run)
    horizon = command_horizon(run, plan=motion, duration=duration, settle_max=settle_max)
    with progress_bar("risk", "sample") as progress:
        res = run_risk(run.params, motion, run.uncertain, samples=samples, seed=seed,
                       out_dir=out_dir or Path("out/risk"), replace=out_dir is not None,
                       dt=dt, duration=horizon,
                       workers=workers, scheduler=scheduler, requirements=requirements,
                       progress=progress,
                       plots=not no_plots, target_ci=target_ci)
    click.echo(format_risk(res.summary))
    from .recommend import for_risk

    click.echo(for_risk(res.summary).text())
    click.echo(f"wrote {res.path}/risk.csv ({len(res.table)} samples), risk.json"
               + ("" if no_plots else ", risk.png"))


@cli.command()
@CONFIG_OPTION
@PLAN_OPTION
@click.option("--slopes", default="30:100:5", show_default=True, metavar="START:STOP:STEP",
              help="Slopes of the map [%].")
@click.option("--pretensions", default="5:50:5", show_default=True,
              metavar="START:STOP:STEP", help="Pre-tensions of the map [kN].")
@DT_OPTION
@DURATION_OPTION
@SETTLE_MAX_OPTION
@WORKERS_OPTION
@SCHEDULER_OPTION
@click.option("--no-map", is_flag=True, help="Only the largest safe slope, no map.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, metavar="DIR",
              help="Folder for envelope.csv, envelope.png, envelope.json (default: a new "
                   "out/envelope-DATE-TIME).")
@click.option("--no-plots", is_flag=True, help="Skip envelope.png.")
@requirement_options
def envelope(config: str | None, plan_name: str, slopes: str,
             pretensions: str, dt: float, duration: float | None,
             settle_max: float | None, workers: int | None,
             scheduler: str | None, no_map: bool, out_dir: Path | None, no_plots: bool,
             requirements) -> None:
    """The safe operating envelope of a setup.

    First the slopes at which the setup (its own pre-tension) meets every requirement: a
    scan every 5 % with each change of verdict refined to 0.5 % (the safe set need not be
    one interval); then a slope x pre-tension map marking what limits where.
    """


    from .config import command_horizon
    from .envelope import run_envelope
    from .sweeps import parse_axis

    if workers is not None and scheduler is not None:
        raise click.UsageError("give either --workers or --scheduler, not both")
    run = _run_config(config)
    params, motion = run.params, _plan(plan_name, run)
    _say_nominal(run.uncertain)
    run_envelope(params, motion, requirements,
                 parse_axis("slope_percent", slopes, "--slopes"),
                 parse_axis("pretension_kN", pretensions, "--pretensions"),
                 out_dir=_out(out_dir, "envelope"),
                 dt=dt,
                 duration=command_horizon(run, plan=motion, duration=duration,
                                          settle_max=settle_max),
                 workers=workers,
                 scheduler=scheduler,
                 with_map=not no_map, plots=not no_plots, echo=click.echo)


@cli.command()
@click.option("--site", "site_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, metavar="SITE.toml",
              help="Site file (machine, anchor, rope, requirements, task); default: the "
                   "paper's baseline site.")
@CONFIG_OPTION
@click.option("--pretension-only", is_flag=True, help="Keep the baseline timing.")
@click.option("--timing-only", is_flag=True, help="Keep the site's pre-tension.")
@click.option("--max-iter", type=click.IntRange(min=1), default=30, show_default=True,
              metavar="N", help="IPOPT iteration limit per start (two starts with timing); "
                                "a start also ends once its best point has not improved for "
                                "8 iterations (the stall rule).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, metavar="DIR",
              help="Folder for optimum.json, plan.json, plan.csv and the plots (default: a "
                   "new out/optimize-DATE-TIME).")
@click.option("--no-plots", is_flag=True, help="Skip the before/after plots.")
@click.option("--risk-samples", "risk_samples", type=click.IntRange(min=2), default=None,
              metavar="N", help="Re-judge the optimum over the site's [uncertain] inputs "
              "(N samples, as `anchorsim risk`): its P(unsafe) beside the nominal verdict "
              "(optimum.json risk, risk.csv, risk.json).")
@click.option("--risk-seed", "risk_seed", type=click.IntRange(min=0), default=None,
              help="Seed of --risk-samples' draws (default 0).")
@click.option("--workers", type=click.IntRange(min=1), default=None, metavar="N",
              help="Processes for the two starts (at most 2 used: side by side) and "
                   "--risk-samples' Dask workers (default: one per core; 1 = serial).")
@requirement_options
def optimize(site_file: Path | None, config: str | None, pretension_only: bool,
             timing_only: bool, max_iter: int, out_dir: Path | None, no_plots: bool,
             risk_samples: int | None, risk_seed: int | None, workers: int | None,
             requirements) -> None:
    """Pre-tension and link timing with the lowest peak rope tension within the margins.

    Writes DIR/optimum.json (pre-tension, peak before and after, margins achieved and
    required, the verdict, per-link timings, solver report, inputs, version),
    DIR/plan.json (loadable by `anchorsim simulate --plan`), DIR/plan.csv (controller
    set-points), DIR/config.toml (`anchorsim simulate --config DIR/config.toml` re-simulates
    the optimum) and plots. The requirement options override the site file's
    [requirements]. An infeasible site gets a diagnosis and exit code 3.
    """
    from anchorsim.optimize import load_site

    from .optimization import run_optimization

    if pretension_only and timing_only:
        raise click.UsageError("give at most one of --pretension-only and --timing-only")
    mode = "pretension" if pretension_only else ("timing" if timing_only else "both")
    from .config import is_config_file

    if site_file is None and is_config_file(config):
        # One language: a config file is a site file (its machine, task and requirements).
        site = load_site(config)
    else:
        site = load_site(site_file, base=config)
    import dataclasses

    site = dataclasses.replace(site, requirements=requirements)  # options override the file
    if risk_seed is not None and risk_samples is None:
        raise click.UsageError("--risk-seed goes with --risk-samples")
    if risk_samples is None:
        _say_nominal(site.uncertain)
    run_optimization(site, mode, _out(out_dir, "optimize"), plots=not no_plots,
                     max_iter=max_iter,
                     echo=click.echo, risk_samples=risk_samples,
                     risk_seed=risk_seed or 0, workers=workers)


@cli.command()
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (127.0.0.1: this computer only).")
@click.option("--port", type=click.IntRange(1, 65535), default=8765, show_default=True)
@click.option("--data", "data_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("anchorsim-serve"), show_default=True, metavar="DIR",
              help="Folder for the jobs' result folders (kept across restarts).")
@click.option("--workers", type=click.IntRange(min=1), default=None, metavar="N",
              help="Jobs run at once, each in its own process (default: one per core).")
@click.option("--queue", "queue_size", type=click.IntRange(min=1), default=8,
              show_default=True, metavar="N", help="Jobs that may wait for a worker.")
def serve(host: str, port: int, data_dir: Path, workers: int | None, queue_size: int) -> None:
    """A local web page: fill in a site, run simulate, envelope, optimize or risk, and read
    the recommendation, the verdict's reasons and the plots in a browser.

    Served by uvicorn at http://HOST:PORT/ (this computer only by default); every asset
    is local. The jobs' folders stay in DIR/jobs.
    """
    import os

    from .web.app import serve as run_server

    if host not in ("127.0.0.1", "localhost", "::1"):
        click.echo(f"note: listening on {host}: other computers on the network can use "
                   "this page and its results (there is no login)", err=True)
    shown = f"[{host}]" if ":" in host else host
    click.echo(f"anchorsim serve: http://{shown}:{port}/ (Ctrl-C stops it; jobs in "
               f"{data_dir}/jobs)")
    run_server(host, port, data_dir, workers or os.cpu_count() or 1, queue_size)


def _terminate(signum: int, frame: object) -> None:
    # As Ctrl-C: a second TERM or HUP while the run unwinds (removing its temporaries) is
    # ignored instead of breaking the clean-up.
    import signal

    for sig in (signal.SIGTERM, signal.SIGHUP):
        with contextlib.suppress(ValueError, OSError):
            signal.signal(sig, signal.SIG_IGN)
    raise SystemExit(128 + signum)


def _interrupt(signum: int, frame: object) -> None:
    # One Ctrl-C stops the run; a second one while it unwinds (removing temporaries) is
    # ignored instead of breaking the clean-up with a traceback.
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the command line and map errors to exit codes."""
    import signal

    # SIGTERM and SIGHUP unwind like Ctrl-C: temporaries are removed, nothing half-written
    # stays (exit 143 = 128 + SIGTERM, 129 = 128 + SIGHUP). The command line may set
    # process-wide handlers; the library never does.
    handlers = {}
    with contextlib.suppress(ValueError):  # not in the main thread: leave it
        handlers = {signal.SIGTERM: signal.signal(signal.SIGTERM, _terminate),
                    # a closed terminal or ssh session: as TERM (exit 129)
                    signal.SIGHUP: signal.signal(signal.SIGHUP, _terminate),
                    signal.SIGINT: signal.signal(signal.SIGINT, _interrupt)}
    try:
        return _run(argv)
    finally:  # a caller's handlers back (main is also called in-process, by tests)
        for signum, handler in handlers.items():
            signal.signal(signum, handler)


def _run(argv: list[str] | None) -> int:
    args = list(argv if argv is not None else sys.argv[1:])
    debug = "--debug" in args
    if debug:  # a global option: accepted before or after the sub-command
        args = ["--debug", *(a for a in args if a != "--debug")]
    try:
        rc = cli.main(args=args, prog_name="anchorsim", standalone_mode=False)
        return int(rc or 0) if isinstance(rc, int) else EXIT_OK
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except (click.exceptions.Abort, KeyboardInterrupt):
        click.echo("interrupted (a sweep or a risk run resumes where it stopped: run the "
                   "same command again; any other command left its output folder as it was)",
                   err=True)
        return EXIT_INTERRUPTED
    except unsafe_error_types() as exc:
        click.echo(f"unsafe or infeasible: {exc}", err=True)
        return EXIT_UNSAFE
    except numerical_error_types() as exc:
        if debug:
            raise
        click.echo(f"numerical failure (not a verdict on the machine): {exc}", err=True)
        return EXIT_INTERNAL
    except input_error_types() as exc:
        click.echo(f"error: {exc}", err=True)
        return EXIT_INPUT
    except Exception as exc:
        if debug:
            raise
        click.echo(
            f"internal error: {type(exc).__name__}: {exc}\n(run again with --debug for the "
            "traceback, and please report it)", err=True
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
