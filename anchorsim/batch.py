"""Many runs in one process: what sweeps, envelopes, anchor sizing and risk call per point.

A point is the command's judged run of one plan with some parameters changed, reduced to
its summary row (``METRICS``: no time series is kept). What the points share is made
once per process: the compiled model (``model.simulation.compiled_integrator``'s cache)
and each leg's prescribed inputs, sampled at the step's stage times
(``model.inputs.SampledInputs``: a point reads the arrays the first one sampled). What
depends on the point's parameters is made per point: the statics, the modes (the step's
stability check) and the run. Local Dask workers run their points through the same
functions, so each worker samples a plan once too.
"""

from __future__ import annotations

import time
from typing import Any

from anchorsim.model.horizon import Horizon, as_horizon
from anchorsim.model.inputs import SampledInputs
from anchorsim.model.parameters import ParameterSet
from anchorsim.trajectories import MotionPlan

# Every summary figure of a row, in the order the tables have them (units in the names).
METRICS: tuple[str, ...] = (
    "rope_tension_min_kN", "rope_tension_max_kN", "rope_tension_mean_kN",
    "rope_tension_range_kN", "rope_safety_factor_min", "anchor_safety_factor_min",
    "harvester_slide_mm", "ground_slip_mm", "harvester_excursion_mm", "min_wheel_load_kN",
    "tip_distance_min_mm", "energy_margin_min", "load_transfer_ratio_max", "moment_ratio_max",
    "roll_peak_deg", "airborne_time_s", "tipped_over", "partial",
    "still_moving", "settle_s", "rest_kinetic_energy_J", "boom_lifting_moment_max_kNm",
    "initial_rope_tension_kN", "initial_slide_mm", "initial_friction_saturated",
    "winch_holds", "winch_hold_limit_kN", "stands_without_rope", "friction_margin_without_rope",
)

# This process's sampled plans (pure: a plan's inputs at given times never change), so a
# worker's points, each a task of its own, share them too. Bounded (``KEEP_BYTES``).
_SAMPLED = SampledInputs()


def run_point(params: ParameterSet, plan: MotionPlan, overrides: dict[str, float],
              dt: float, duration: float | Horizon | None) -> dict[str, Any]:
    """Simulate one point over ``duration`` (a ``Horizon``, the command's: the same run
    ``simulate`` judges; a number: one operation that long; None: the plan's); returns its
    row (inputs, ``METRICS``, ``computed`` and ``error``: the exception's type and message
    when it could not be computed, and ``elapsed_s``). Never raises."""
    from anchorsim.model.simulation import simulate_over
    from anchorsim.model.statistics import RunStatistics

    t0 = time.perf_counter()
    row: dict[str, Any] = dict(overrides)
    try:
        stats = RunStatistics(frames=False)
        for piece in simulate_over(params.replace(source="sweep", **overrides), plan,
                                   as_horizon(duration), dt=dt, sampled=_SAMPLED):
            stats.feed(piece.result)
        row.update(stats.key_figures())
        row["computed"], row["error"] = True, ""
    except Exception as exc:  # a failed point is recorded, the sweep goes on
        row.update(dict.fromkeys(METRICS, float("nan")))
        row["computed"] = False
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    row["elapsed_s"] = round(time.perf_counter() - t0, 3)
    return row


__all__ = ["METRICS", "run_point"]
