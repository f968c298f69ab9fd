"""The safe operating envelope: where a setup meets every requirement.

A point (slope, pre-tension, ...) is safe when ``model.judge`` says so over the whole
operation (the same judgement as ``simulate`` and ``optimize``): no tip-over, both
margins, the movement along the slope within its tolerance, every wheel loaded.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from anchorsim.model.horizon import Horizon, as_horizon
from anchorsim.model.judge import Requirements
from anchorsim.model.parameters import ParameterSet
from anchorsim.model.simulation import DEFAULT_DT
from anchorsim.report import format_envelope
from anchorsim.trajectories import MotionPlan

from .batch import run_point
from .output import claims_output
from .sweeps import SweepAxis, row_verdict, run_sweep


def limits(row: dict[str, Any], req: Requirements) -> list[str]:
    """The criteria a simulated point fails, in the judge's order ([] = safe)."""
    return list(row_verdict(row, req).failed)


@dataclass(frozen=True)
class SlopeLimit:
    """The slopes at which one setup is safe: a scan, each change of verdict refined.

    Attributes
    ----------
    safe_slopes_percent : tuple of (float, float)
        The safe intervals of slope [%], each end within ``tolerance_percent`` of where
        the verdict changes (the model does not promise one interval: on gentle slopes the
        rope can pull the machine uphill).
    max_safe_slope_percent : float
        The top of the highest safe interval; nan if no slope is safe.
    limited_by : tuple of str
        What fails just above it (or at every slope, if none is safe).
    simulations : int
    tolerance_percent : float
    scan_step_percent : float
        The scan's spacing: a safe (or unsafe) island narrower than it can be missed.
    """

    safe_slopes_percent: tuple[tuple[float, float], ...]
    max_safe_slope_percent: float
    limited_by: tuple[str, ...]
    simulations: int
    tolerance_percent: float
    scan_step_percent: float

    @property
    def one_interval(self) -> bool:
        return len(self.safe_slopes_percent) <= 1


def max_safe_slope(params: ParameterSet, plan: MotionPlan, req: Requirements, *,
                   dt: float = DEFAULT_DT, duration: float | Horizon | None = None, lo: float = 0.0,
                   hi: float = 100.0, tol: float = 0.5, step: float = 5.0,
                   progress: Callable[[int], None] | None = None) -> SlopeLimit:
    """The safe slopes in [lo, hi] for one setup: the model on a scan every ``step`` %,
    then each change of verdict between neighbours bisected to ``tol`` (no assumption
    that steeper is never safer)."""
    n = 0
    seen: dict[float, list[str]] = {}

    def check(slope: float) -> list[str]:
        nonlocal n
        if slope not in seen:
            n += 1
            if progress:
                progress(n)
            seen[slope] = limits(run_point(params, plan, {"slope_percent": slope}, dt,
                                           duration), req)
        return seen[slope]

    grid = list(np.unique(np.append(np.arange(lo, hi, step), hi)))
    for x in grid:
        check(float(x))
    # Refine each change of verdict: (last slope with the left verdict, first with the
    # right one) shrinks to within tol.
    edges = []
    for a, b in itertools.pairwise(grid):
        a, b = float(a), float(b)
        if (not check(a)) == (not check(b)):
            continue
        left_safe = not check(a)
        while b - a > tol:
            mid = 0.5 * (a + b)
            if (not check(mid)) == left_safe:
                a = mid
            else:
                b = mid
        edges.append((a, b, left_safe))
    # Intervals from the refined edges.
    runs, start = [], (float(grid[0]) if not check(float(grid[0])) else None)
    for a, b, left_safe in edges:
        if left_safe:
            runs.append((start, a))
            start = None
        else:
            start = b
    if start is not None:
        runs.append((start, float(grid[-1])))
    if runs:
        top = runs[-1][1]
        above = [s for s in sorted(seen) if s > top]
        failing = tuple(check(above[0])) if above else ()
        return SlopeLimit(tuple(runs), top, failing, n, tol, step)
    return SlopeLimit((), math.nan, tuple(check(float(grid[-1]))), n, tol, step)


def envelope_map(params: ParameterSet, plan: MotionPlan, req: Requirements,
                 slopes: SweepAxis, pretensions: SweepAxis, *, out_dir: Path | None,
                 dt: float = DEFAULT_DT, duration: float | Horizon | None = None,
                 workers: int | None = None, scheduler: str | None = None,
                 progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """Slope x pre-tension map; each point judged (``safe``, ``limiting``, ``failed``)."""
    res = run_sweep([slopes, pretensions], params, plan, out_dir=out_dir, dt=dt,
                    duration=duration, workers=workers, scheduler=scheduler,
                    progress=progress, plots=False, requirements=req)
    return res.table


def write_envelope(out_dir: Path, table: pd.DataFrame, req: Requirements, title: str,
                   plots: bool) -> None:
    """envelope.csv and envelope.png into ``out_dir`` (the caller's temporary folder of
    ``atomic_output_dir``, which makes the whole result appear at once)."""
    table.to_csv(out_dir / "envelope.csv", index=False)
    if plots:
        from .plots import plot_envelope

        plot_envelope(table, req, title).savefig(out_dir / "envelope.png", dpi=110)


def safe_intervals(slopes: np.ndarray, safe: np.ndarray) -> list[tuple[float, float]]:
    """The runs of safe map points along the slope, as (first, last) slopes [%]: the
    model does not promise one interval (on gentle slopes the rope pulls the machine
    uphill), so the map says what it found."""
    order = np.argsort(slopes)
    out: list[tuple[float, float]] = []
    start = prev = None
    for s, ok in zip(np.asarray(slopes)[order], np.asarray(safe)[order], strict=True):
        if ok and start is None:
            start = s
        if not ok and start is not None:
            out.append((float(start), float(prev)))
            start = None
        prev = s
    if start is not None:
        out.append((float(start), float(prev)))
    return out


def boundary(table: pd.DataFrame) -> pd.DataFrame:
    """Per pre-tension, the largest safe slope of the map (nan if none), the safe runs of
    slopes, and whether they are one interval."""
    rows = []
    for s_r0, g in table.groupby("pretension_kN"):
        runs = safe_intervals(g["slope_percent"].to_numpy(), g["safe"].to_numpy(bool))
        rows.append({"pretension_kN": s_r0,
                     "max_safe_slope_percent": runs[-1][1] if runs else np.nan,
                     "safe_slopes_percent": "; ".join(f"{a:g}-{b:g}" for a, b in runs)
                     or "none",
                     "one_interval": len(runs) <= 1})
    return pd.DataFrame(rows)


@claims_output("envelope")
def run_envelope(params: ParameterSet, plan: MotionPlan, req: Requirements,
                 slopes: SweepAxis, pretensions: SweepAxis, *, out_dir: Path,
                 dt: float = DEFAULT_DT, duration: float | Horizon | None = None,
                 workers: int | None = None, scheduler: str | None = None,
                 with_map: bool = True, plots: bool = True,
                 echo: Callable[[str], None] = print,
                 observer: Callable[[str, int, int | None], None] | None = None
                 ) -> dict[str, Any]:
    """The envelope command's work: the setup's own verdict, the largest safe slope, the
    map; the folder written atomically (envelope.json, envelope.csv, envelope.png).
    Returns the envelope.json record."""
    from tqdm import tqdm

    from anchorsim.model.simulation import check_horizon

    from .output import atomic_output_dir, progress_bar, provenance, write_json

    check_horizon(plan, as_horizon(duration), dt)  # an input error, not "not computed"
    with tqdm(desc="safe slopes", unit="run", disable=None) as bar:

        def one_more(n: int) -> None:
            bar.update(1)
            if observer is not None:
                observer("safe slopes", bar.n, None)

        lim = max_safe_slope(params, plan, req, dt=dt, duration=duration,
                             progress=one_more)
    # The setup itself, at its own slope and pre-tension: the same verdict block as
    # summary.json and optimum.json.
    own = row_verdict(run_point(params, plan, {}, dt, duration), req)
    record: dict[str, Any] = {
        "verdict": own.as_dict(),
        "safe_slopes_percent": [list(r) for r in lim.safe_slopes_percent],
        "one_interval": lim.one_interval,
        "max_safe_slope_percent": lim.max_safe_slope_percent,
        "tolerance_percent": lim.tolerance_percent,
        "scan_step_percent": lim.scan_step_percent, "limited_by": list(lim.limited_by),
        "simulations": lim.simulations + 1, "requirements": req.as_dict()}
    table = None
    if with_map:
        with progress_bar("map", "point", observer) as progress:
            table = envelope_map(params, plan, req, slopes, pretensions, out_dir=None, dt=dt,
                                 duration=duration, workers=workers, scheduler=scheduler,
                                 progress=progress)
        b = boundary(table)
        record["map_boundary"] = b.to_dict("records")
        if not b["one_interval"].all():
            record["note"] = ("the safe set is not one interval of slopes at every "
                              "pre-tension of the map (see map_boundary)")
    with atomic_output_dir(out_dir, "envelope") as tmp:
        if table is not None:
            write_envelope(tmp, table, req, params.name, plots=plots)
        write_json(tmp / "envelope.json", {
            **record, "provenance": provenance({"parameters": params.as_dict(),
                                                "plan": plan.name, "time_step_s": dt,
                                                "horizon": as_horizon(duration).as_dict()})})
    echo(format_envelope(params, record))
    from .recommend import for_envelope

    echo(for_envelope(record, params["pretension_kN"]).text())
    echo(f"wrote {out_dir}/")
    return record


