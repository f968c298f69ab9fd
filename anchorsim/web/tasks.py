"""What a job's worker process does: run the command the form asked for into the job's
``result/`` folder (the command's own writer, published whole), then write the
recommendation (``anchorsim.recommend``) and, for a run, the time series the page plots.

It runs in its own process (``jobs.JobStore``): SIGTERM unwinds it like the command
line's Ctrl-C, so a cancelled job leaves no temporary behind.
"""

from __future__ import annotations

import os
import signal
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from .jobs import read_json, write_json_atomic

SERIES_POINTS = 3000  # points per time series on the page
ENVELOPE_SLOPES = "30:100:5"


def run_job(job_dir: str, server_pid: int | None = None) -> None:
    """Run the job in ``job_dir`` and record how it ended in its ``job.json``; end when the
    server (``server_pid``) is gone."""
    folder = Path(job_dir)
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C stops the server
    if server_pid is not None:
        threading.Thread(target=_watch_server, args=(server_pid,), daemon=True).start()
    job = read_json(folder / "job.json")
    log = (folder / "log.txt").open("a")

    def echo(text: str) -> None:
        log.write(text + "\n")
        log.flush()

    def progress(label: str, done: int, total: int | None) -> None:
        write_json_atomic(folder / "progress.json",
                          {"label": label, "done": done, "total": total, "time": time.time()})

    from anchorsim.errors import input_error_types, numerical_error_types

    try:
        recommendation = _KINDS[job["kind"]](folder, job["inputs"], echo, progress)
        write_json_atomic(folder / "recommendation.json", recommendation)
        _finish(folder, "done", recommendation["headline"])
    except input_error_types() as exc:
        _finish(folder, "failed", f"error: {exc}")
    except numerical_error_types() as exc:
        _finish(folder, "failed", f"numerical failure (not a verdict on the machine): {exc}")
    except Exception as exc:  # an internal error: its trace goes to the log
        echo(traceback.format_exc())
        _finish(folder, "failed", f"internal error: {type(exc).__name__}: {exc}")
    finally:
        log.close()
        (folder / "progress.json").unlink(missing_ok=True)


def _watch_server(server_pid: int) -> None:
    """End this worker (as SIGTERM does: its temporaries removed) when its server dies."""
    while True:
        time.sleep(0.5)
        if os.getppid() != server_pid:
            os.kill(os.getpid(), signal.SIGTERM)
            return


def _terminate(signum: int, frame: object) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise SystemExit(128 + signum)


def _finish(folder: Path, status: str, message: str) -> None:
    job = read_json(folder / "job.json")
    if job.get("status") != "running":  # cancelled or interrupted meanwhile: that stands
        return
    job.update(status=status, message=message, ended=time.time())
    write_json_atomic(folder / "job.json", job)


def _run(folder: Path):
    from anchorsim.config import load_run_config

    return load_run_config(folder / "config.toml")


def _plan(run):
    from anchorsim.trajectories import MotionPlan, load_plan

    return run.plan if isinstance(run.plan, MotionPlan) else load_plan(run.plan)


def _simulate(folder: Path, inputs: dict, echo, progress) -> dict[str, Any]:
    from anchorsim.anchor_size import AnchorSizeError, size_anchor
    from anchorsim.api import run_simulation
    from anchorsim.config import command_horizon
    from anchorsim.errors import UnsafeResultError
    from anchorsim.model.simulation import DEFAULT_DT
    from anchorsim.recommend import combine, for_run

    run = _run(folder)
    plan = _plan(run)
    horizon = command_horizon(run, plan=plan)
    try:
        res = run_simulation(run.params, plan, dt=DEFAULT_DT, horizon=horizon,
                             out_dir=folder / "result", requirements=run.requirements,
                             echo=echo, observer=progress)
    except UnsafeResultError:
        res = None
    summary = read_json(folder / "result" / "summary.json")
    if res is not None:
        write_json_atomic(folder / "series.json", series(res, run.requirements))
    rec = for_run(summary)
    try:
        progress("sizing the anchor tree", 0, None)
        rec = combine(rec, _with_anchor(size_anchor(
            run.params, plan, horizon, run.requirements,
            progress=lambda n: progress("sizing the anchor tree", n, None))))
    except AnchorSizeError as exc:
        rec = combine(rec, _note(f"anchor size not found: {exc}"))
    return rec.as_dict()


def _with_anchor(sizes):
    from anchorsim.recommend import Recommendation

    return Recommendation("", "", anchor=tuple(sizes))


def _note(text: str):
    from anchorsim.recommend import Recommendation

    return Recommendation("", "", notes=(text,))


def _envelope(folder: Path, inputs: dict, echo, progress) -> dict[str, Any]:
    from anchorsim.config import command_horizon
    from anchorsim.envelope import run_envelope
    from anchorsim.model.simulation import DEFAULT_DT
    from anchorsim.recommend import for_envelope
    from anchorsim.sweeps import parse_axis

    run = _run(folder)
    plan = _plan(run)
    record = run_envelope(run.params, plan, run.requirements,
                          parse_axis("slope_percent", ENVELOPE_SLOPES),
                          parse_axis("pretension_kN", "5:50:5"), out_dir=folder / "result",
                          dt=DEFAULT_DT, duration=command_horizon(run, plan=plan), workers=1,
                          with_map=False, echo=echo, observer=progress)
    return for_envelope(record, run.params["pretension_kN"]).as_dict()


def _optimize(folder: Path, inputs: dict, echo, progress) -> dict[str, Any]:
    from anchorsim.errors import UnsafeResultError
    from anchorsim.optimization import run_optimization
    from anchorsim.optimize import load_site
    from anchorsim.recommend import for_optimum

    site = load_site(folder / "config.toml")
    try:
        run_optimization(site, "both", folder / "result", echo=echo, observer=progress,
                         workers=None)  # the two starts on the machine's cores
    except UnsafeResultError:
        pass  # infeasible: optimum.json says why
    return for_optimum(read_json(folder / "result" / "optimum.json")).as_dict()


def _risk(folder: Path, inputs: dict, echo, progress) -> dict[str, Any]:
    from anchorsim.config import command_horizon
    from anchorsim.model.simulation import DEFAULT_DT
    from anchorsim.recommend import for_risk
    from anchorsim.report import format_risk
    from anchorsim.risk import run_risk

    run = _run(folder)
    plan = _plan(run)
    options = inputs["options"]
    res = run_risk(run.params, plan, run.uncertain, samples=options["samples"],
                   seed=options["seed"], out_dir=folder / "result", dt=DEFAULT_DT,
                   duration=command_horizon(run, plan=plan), workers=1,
                   requirements=run.requirements,
                   progress=lambda d, n: progress("risk", d, n))
    echo(format_risk(res.summary))
    return for_risk(res.summary).as_dict()


_KINDS = {"simulate": _simulate, "envelope": _envelope, "optimize": _optimize,
          "risk": _risk}


def series(res: Any, req: Any) -> dict[str, Any]:
    """The run's time series for the page's interactive plot (at most ``SERIES_POINTS``
    rows), with the limits of the requirements that read them."""
    from anchorsim.model.plotting import tension_limits_kN

    df = res.frame()
    every = max(1, len(df) // SERIES_POINTS)
    df = df.iloc[::every]
    loads = df[[c for c in df.columns if c.startswith("wheel") and c.endswith("_load_kN")]]
    rope_kN, anchor_kN = tension_limits_kN(res, req)
    out = {
        "time_s": df["time_s"].round(4).tolist(),
        "rope_tension_kN": df["rope_tension_kN"].round(3).tolist(),
        "smallest_wheel_load_kN": loads.min(axis=1).round(3).tolist(),
        "rope_limit_kN": rope_kN,
        "anchor_limit_kN": anchor_kN,
        "min_wheel_load_kN": None if req.allow_wheel_lift_off else req.min_wheel_load_kN,
        "tip_over_s": None if res.tipped is None else res.tipped.time_s,
    }
    return out


__all__ = ["run_job", "series"]
