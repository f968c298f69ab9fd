"""Plots of motion plans (matplotlib, no display needed)."""

from __future__ import annotations

from matplotlib.figure import Figure

from .links import LINKS
from .plan import MotionPlan


def plot_plan(plan: MotionPlan, rate_hz: float = 1000.0) -> Figure:
    """Coordinate, speed and acceleration of the four links over time (boundary units)."""
    # Enough points for the eye, however long the plan.
    s = plan.sample(plan.time_grid(min(rate_hz, 100_000 / max(plan.total_duration, 1e-9))))
    fig = Figure(figsize=(14, 7.5), layout="constrained")
    axes = fig.subplots(3, 4, sharex=True)
    rows = (("q", s.q, ""), ("speed", s.qd, "/s"), ("acceleration", s.qdd, "/s²"))
    for j, info in enumerate(LINKS):
        k = 1.0 / info.to_si
        end = plan.profiles[info.name].end_time
        for i, (label, data, rate_unit) in enumerate(rows):
            ax = axes[i, j]
            ax.plot(s.time, data[:, j] * k, color=f"C{j}", lw=1.4)
            ax.axvspan(plan.links[info.name].start_time, end, color=f"C{j}", alpha=0.07)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{label} [{info.unit}{rate_unit}]")
            if i == 0:
                ax.set_title(f"link {info.index}: {info.name}")
        axes[-1, j].set_xlabel("time [s]")
    fig.suptitle(f"Motion plan '{plan.name}' (Ruckig rest-to-rest profiles; shaded: moving)")
    return fig
