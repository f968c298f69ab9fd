"""The safe operating envelope: where a setup meets every requirement.

A point (slope, pre-tension, ...) is safe when ``model.judge`` says so over the whole
operation (the same judgement as ``simulate`` and ``optimize``): no tip-over, both
margins, the movement along the slope within its tolerance, every wheel loaded.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from anchorsim.model.judge import Requirements
from anchorsim.model.parameters import ParameterSet
from anchorsim.model.simulation import DEFAULT_DT
from anchorsim.report import format_envelope
from anchorsim.trajectories import MotionPlan

from .sweeps import SweepAxis, row_verdict, run_point, run_sweep


def limits(row: dict[str, Any], req: Requirements) -> list[str]:
    """The criteria a simulated point fails, in the judge's order ([] = safe)."""
    return list(row_verdict(row, req).failed)


@dataclass(frozen=True)
class SlopeLimit:
    """Result of the bisection on the slope for one setup."""

    max_safe_slope_percent: float  # nan if not safe even at the lowest slope
    limited_by: tuple[str, ...]  # criteria that fail just above it
    simulations: int
    tolerance_percent: float


def max_safe_slope(params: ParameterSet, plan: MotionPlan, req: Requirements, *,
                   dt: float = DEFAULT_DT, duration: float | None = None, lo: float = 0.0,
                   hi: float = 100.0, tol: float = 0.5,
                   progress: Callable[[int], None] | None = None) -> SlopeLimit:
    """Largest slope in [lo, hi] at which the setup is safe, by bisection on the model.

    Assumes safety is lost only once as the slope rises (steeper is never safer).
    """
    n = 0

    def check(slope: float) -> list[str]:
        nonlocal n
        n += 1
        if progress:
            progress(n)
        return limits(run_point(params, plan, {"slope_percent": slope}, dt, duration), req)

    bad_hi = check(hi)
    if not bad_hi:
        return SlopeLimit(hi, (), n, tol)
    bad_lo = check(lo)
    if bad_lo:
        return SlopeLimit(math.nan, tuple(bad_lo), n, tol)
    failing = bad_hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        bad = check(mid)
        if bad:
            hi, failing = mid, bad
        else:
            lo = mid
    return SlopeLimit(lo, tuple(failing), n, tol)


def envelope_map(params: ParameterSet, plan: MotionPlan, req: Requirements,
                 slopes: SweepAxis, pretensions: SweepAxis, *, out_dir: Path | None,
                 dt: float = DEFAULT_DT, duration: float | None = None, workers: int | None = None,
                 scheduler: str | None = None,
                 progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """Slope x pre-tension map; each point judged (``safe``, ``limiting``, ``failed``)."""
    res = run_sweep([slopes, pretensions], params, plan, out_dir=out_dir, dt=dt,
                    duration=duration, workers=workers, scheduler=scheduler,
                    progress=progress, plots=False, requirements=req)
    return res.table


def plot_envelope(table: pd.DataFrame, req: Requirements, title: str):
    """Map of the limiting criterion over slope x pre-tension, with the safe boundary."""
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    label = table["failed"].where(~table["safe"], "safe")
    cats = sorted(set(label), key=lambda c: (c != "safe", c))
    colours = {"safe": "#4caf50", "tip_over": "#6a1b9a", "rope": "#e53935",
               "anchor": "#fb8c00", "slide": "#1e88e5", "wheel_load": "#8d6e63"}
    palette = [colours.get(c, colours.get(c.split("+")[0], "#777")) for c in cats]
    code = label.map({c: i for i, c in enumerate(cats)})
    grid = table.assign(code=code).pivot_table(index="pretension_kN", columns="slope_percent",
                                               values="code")
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    ax = fig.subplots()
    ax.pcolormesh(grid.columns, grid.index, grid.to_numpy(), shading="nearest",
                  cmap=ListedColormap(palette), vmin=-0.5, vmax=len(cats) - 0.5)
    multi = table[table["failed"].str.contains(r"\+")]
    ax.scatter(multi["slope_percent"], multi["pretension_kN"], marker="x", color="k", s=14,
               label="more than one criterion")
    lift = table[table["wheel_lift_off"]]
    ax.scatter(lift["slope_percent"], lift["pretension_kN"], marker=".", color="w", s=10,
               label="a wheel lifts off")
    handles = [Patch(color=p, label=c) for c, p in zip(cats, palette, strict=True)]
    ax.legend(handles=handles + ax.get_legend_handles_labels()[0], fontsize=8,
              loc="upper left", bbox_to_anchor=(1.01, 1))
    ax.set_xlabel("slope [%]")
    ax.set_ylabel("pre-tension [kN]")
    wheel = ("lift-off allowed" if req.allow_wheel_lift_off else
             f"wheels >= {req.min_wheel_load_kN:g} kN")
    ax.set_title(f"{title}: safe where n_r >= {req.rope_safety_factor:g}, n_at >= "
                 f"{req.anchor_safety_factor:g}, moved <= {req.slide_tolerance_mm:g} mm, "
                 f"{wheel}, no tip-over", fontsize=9)
    return fig


def write_envelope(out_dir: Path, table: pd.DataFrame, req: Requirements, title: str,
                   plots: bool) -> None:
    """envelope.csv and envelope.png into ``out_dir`` (the caller's temporary folder of
    ``atomic_output_dir``, which makes the whole result appear at once)."""
    table.to_csv(out_dir / "envelope.csv", index=False)
    if plots:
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


def run_envelope(params: ParameterSet, plan: MotionPlan, req: Requirements,
                 slopes: SweepAxis, pretensions: SweepAxis, *, out_dir: Path,
                 dt: float = DEFAULT_DT, duration: float | None = None,
                 workers: int | None = None, scheduler: str | None = None,
                 with_map: bool = True, plots: bool = True,
                 echo: Callable[[str], None] = print) -> dict[str, Any]:
    """The envelope command's work: the setup's own verdict, the largest safe slope, the
    map; the folder written atomically (envelope.json, envelope.csv, envelope.png).
    Returns the envelope.json record."""
    from tqdm import tqdm

    from .output import atomic_output_dir, check_output_dir, progress_bar, provenance, write_json

    check_output_dir(out_dir)
    with tqdm(desc="largest safe slope", unit="run", disable=None) as bar:
        lim = max_safe_slope(params, plan, req, dt=dt, duration=duration,
                             progress=lambda n: bar.update(1))
    # The setup itself, at its own slope and pre-tension: the same verdict block as
    # summary.json and optimum.json.
    own = row_verdict(run_point(params, plan, {}, dt, duration), req)
    record: dict[str, Any] = {
        "verdict": own.as_dict(), "max_safe_slope_percent": lim.max_safe_slope_percent,
        "tolerance_percent": lim.tolerance_percent, "limited_by": list(lim.limited_by),
        "simulations": lim.simulations + 1, "requirements": req.as_dict()}
    table = None
    if with_map:
        with progress_bar("map", "point") as progress:
            table = envelope_map(params, plan, req, slopes, pretensions, out_dir=None, dt=dt,
                                 duration=duration, workers=workers, scheduler=scheduler,
                                 progress=progress)
        b = boundary(table)
        record["map_boundary"] = b.to_dict("records")
        if not b["one_interval"].all():
            record["note"] = ("the safe set is not one interval of slopes at every "
                              "pre-tension (see map_boundary): the bisection's largest safe "
                              "slope assumes it is; trust the map")
    with atomic_output_dir(out_dir) as tmp:
        if table is not None:
            write_envelope(tmp, table, req, params.name, plots=plots)
        write_json(tmp / "envelope.json", {
            **record, "provenance": provenance({"parameters": params.as_dict(),
                                                "plan": plan.name, "time_step_s": dt})})
    echo(format_envelope(params, record))
    echo(f"wrote {out_dir}/")
    return record


