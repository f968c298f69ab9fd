"""Plots of sweeps: curves for one swept parameter, heat maps for two."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from .sweeps import SweepResult


def plot_sweep(res: SweepResult) -> Figure:
    """Max, mean and oscillation range of the rope tension, and the margins."""
    df = res.table[res.table["computed"].astype(bool)]
    axes = [a for a in res.axes if len(a.values) > 1] or list(res.axes)
    if len(axes) == 1:
        return _curves(df, axes[0].name, res)
    return _heatmaps(df, axes[0].name, axes[1].name)


def _curves(df, x: str, res: SweepResult) -> Figure:
    fig = Figure(figsize=(13, 4.8), layout="constrained")
    (a1, a2) = fig.subplots(1, 2)
    xs = df[x]
    a1.plot(xs, df["rope_tension_max_kN"], "o-", label="max")
    a1.plot(xs, df["rope_tension_mean_kN"], "s-", label="mean")
    a1.plot(xs, df["rope_tension_range_kN"], "^-", label="oscillation range (eqn. 16)")
    for k in res.knees:
        if np.isfinite(k["knee_slope_percent"]) and x == "slope_percent":
            a1.axvline(k["knee_slope_percent"], color="0.5", ls=":",
                       label=f"knee {k['knee_slope_percent']:.1f} %")
    a1.set_xlabel(x)
    a1.set_ylabel("rope tension [kN]")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    a2.plot(xs, df["rope_safety_factor_min"], "o-", label="rope margin n_r,min")
    a2.plot(xs, df["anchor_safety_factor_min"], "s-", label="anchor margin n_at,min")
    req = res.requirements
    a2.axhline(req.rope_safety_factor, color="C0", ls="--", lw=0.8,
               label=f"[n_r] = {req.rope_safety_factor:g}")
    a2.axhline(req.anchor_safety_factor, color="C1", ls=":", lw=0.8,
               label=f"[n_at] = {req.anchor_safety_factor:g}")
    a2.set_xlabel(x)
    a2.set_ylabel("safety factor [-]")
    a2.set_yscale("log")
    a2.grid(alpha=0.3, which="both")
    a2.legend(fontsize=8)
    fig.suptitle(f"Sweep of {x}")
    return fig


def _heatmaps(df, x: str, y: str) -> Figure:
    fields = (("rope_tension_max_kN", "max rope tension [kN]"),
              ("rope_safety_factor_min", "rope margin n_r,min"),
              ("anchor_safety_factor_min", "anchor margin n_at,min"),
              ("harvester_slide_mm", "harvester slide [mm]"))
    fig = Figure(figsize=(18, 4.5), layout="constrained")
    axs = fig.subplots(1, 4)
    for ax, (col, label) in zip(axs, fields, strict=True):
        grid = df.pivot_table(index=y, columns=x, values=col)
        im = ax.pcolormesh(grid.columns, grid.index, grid.to_numpy(), shading="nearest")
        fig.colorbar(im, ax=ax, label=label)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(label)
    return fig
