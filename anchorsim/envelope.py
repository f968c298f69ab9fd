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


def boundary(table: pd.DataFrame) -> pd.DataFrame:
    """Per pre-tension, the largest slope of the map that is safe (nan if none)."""
    rows = []
    for s_r0, g in table.groupby("pretension_kN"):
        safe = g[g["safe"]]["slope_percent"]
        rows.append({"pretension_kN": s_r0,
                     "max_safe_slope_percent": float(safe.max()) if len(safe) else np.nan})
    return pd.DataFrame(rows)
