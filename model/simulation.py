"""Simulate one crane operation: initial equilibrium, compiled RK4, named results."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np
import pandas as pd

from anchorsim.trajectories import LINKS, MotionPlan, check_within, crane_limits, load_plan

from .coordinates import COORDINATES, INDEX
from .harvester import HarvesterModel, build_model
from .integrate import DivergenceError, Integrator, build_integrator, integrate
from .modes import ModalAnalysis, parked_modes
from .parameters import ParameterError, ParameterSet, load_parameters
from .reference import TAB3
from .statics import InitialState

DEFAULT_DT = 1e-4  # [s] the paper's step


def check_step(modal: ModalAnalysis, dt: float, what: str = "--dt") -> None:
    """Refuse a step outside RK4's stability region for the model's modes (and the slip
    relaxation), naming a stable one: the simulator's and the optimiser's step alike."""
    bound = modal.rk4_step_bound()
    if dt > bound:
        raise UnstableStepError(
            f"time step {dt:g} s exceeds the RK4 stability bound {bound:.3g} s of this model "
            f"(fastest rate {modal.fastest_rate:.4g} 1/s); use {what} "
            f"{_nice_below(bound):g} or smaller")


class UnstableStepError(ValueError):
    """The time step is above RK4's stability bound for this model (bad input)."""


@cache
def compiled_integrator(compile: bool = True) -> tuple[HarvesterModel, Integrator]:
    """The model and its compiled RK4 block (built once per process)."""
    model = build_model()
    return model, build_integrator(model.dynamics, model.outputs, model.prescribed,
                                   compile=compile)


def plan_inputs(plan: MotionPlan) -> Callable[[np.ndarray], np.ndarray]:
    """``u(t) = [theta; theta'; theta'']`` of the four links; at rest after the plan."""

    def u(t: np.ndarray) -> np.ndarray:
        s = plan.sample(t)
        return np.hstack([s.q, s.qd, s.qdd])

    return u


def parked_inputs(plan: MotionPlan) -> np.ndarray:
    """Link inputs of the parked machine: the plan's start pose, every rate zero.

    The initial equilibrium is that of the crane at rest before it moves, even when a link
    starts at t = 0 (its acceleration steps up at that instant).
    """
    u = plan_inputs(plan)(np.array([0.0]))[0].copy()
    u[4:] = 0.0
    return u


@dataclass(frozen=True)
class TipOver:
    """The run ended because the harvester tipped over sideways.

    ``time_s``: when the machine's c.g. passed over the tipping line of the side it fell
    to, with the other side's wheels all off the ground; ``side``: ``"+z"`` or ``"-z"``.
    """

    time_s: float
    side: str

    def describe(self) -> str:
        """One line for people."""
        return f"the harvester tips over towards {self.side} at t = {self.time_s:.2f} s"


# A side whose wheels carry less than this in total is off the ground [N] (the contact
# force's smooth floor is 1 N per wheel).
AIRBORNE_SIDE_N = 3.0


def tip_over_detector(output_names: tuple[str, ...]) -> Callable[[np.ndarray], int | None]:
    """``stop(Y)`` for ``integrate``: the first step at which the machine has tipped over
    (its c.g. beyond one side's tipping line and the other side's wheels in the air)."""
    i_plus = output_names.index("tip_overhang_plus_z_m")
    i_minus = output_names.index("tip_overhang_minus_z_m")
    load_plus = output_names.index("side_load_plus_z_N")
    load_minus = output_names.index("side_load_minus_z_N")

    def stop(Y: np.ndarray) -> int | None:
        tipped = (((Y[:, i_plus] > 0) & (Y[:, load_minus] < AIRBORNE_SIDE_N))
                  | ((Y[:, i_minus] > 0) & (Y[:, load_plus] < AIRBORNE_SIDE_N)))
        return int(np.argmax(tipped)) if tipped.any() else None

    return stop


def tip_over(time: np.ndarray, outputs: np.ndarray,
             output_names: tuple[str, ...]) -> TipOver | None:
    """The tip-over at the end of a run stopped by ``tip_over_detector``, if any."""
    i = tip_over_detector(output_names)(outputs[-1:])
    if i is None:
        return None
    plus = outputs[-1, output_names.index("tip_overhang_plus_z_m")] > 0
    return TipOver(float(time[-1]), "+z" if plus else "-z")


@dataclass(frozen=True)
class SimulationResult:
    """One simulated operation.

    Attributes
    ----------
    time : numpy.ndarray
        ``(n + 1,)`` [s], from 0.
    states : numpy.ndarray
        ``(n + 1, 80)``: coordinates ``q`` (34) from the unloaded configuration [m, rad],
        their rates, and the 12 contact-patch slips [m].
    outputs : numpy.ndarray
        ``(n + 1, len(output_names))`` model outputs in SI.
    output_names : tuple[str, ...]
    initial : InitialState
    params : ParameterSet
    plan : MotionPlan
    dt : float
        Step [s].
    modal : ModalAnalysis
    compiled : bool
        Whether the native-code integrator ran (else CasADi's virtual machine).
    tipped : TipOver or None
        Set when the machine tipped over; the run ends there (``time[-1]``), short of the
        plan's duration.
    """

    time: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    output_names: tuple[str, ...]
    initial: InitialState
    params: ParameterSet
    plan: MotionPlan
    dt: float
    modal: ModalAnalysis
    compiled: bool
    tipped: TipOver | None = None
    _frame: dict = field(default_factory=dict, repr=False, compare=False)

    def output(self, name: str) -> np.ndarray:
        """One output signal by name (SI)."""
        return self.outputs[:, self.output_names.index(name)]

    def displacement(self, coordinate: str) -> np.ndarray:
        """A coordinate relative to the initial equilibrium [m or rad]."""
        i = INDEX[coordinate]
        return self.states[:, i] - self.states[0, i]

    def plot(self, figure: str = "rope_tension"):
        """A figure of this run: ``rope_tension`` (Fig. 3), ``forces`` (Fig. 2),
        ``displacements`` (Fig. S3-S5), ``ranges`` (Fig. S6) or ``wheel_loads``."""
        from . import plotting

        makers = {"rope_tension": plotting.fig_rope_tension, "forces": plotting.fig_forces,
                  "displacements": plotting.fig_displacements, "ranges": plotting.fig_ranges,
                  "wheel_loads": plotting.fig_wheel_loads}
        if figure not in makers:
            raise ValueError(f"unknown figure '{figure}' (known: {', '.join(makers)})")
        return makers[figure](self)

    @property
    def rope_tension(self) -> np.ndarray:
        """Rope tension [N]."""
        return self.output("rope_tension_N")

    def frame(self) -> pd.DataFrame:
        """Time series with units in the column names (``time_s`` first)."""
        if "df" in self._frame:
            return self._frame["df"]
        cols: dict[str, np.ndarray] = {"time_s": self.time}
        conv = {"_N": ("_kN", 1e-3), "_Pa": ("_MPa", 1e-6), "_N_m": ("_kNm", 1e-3),
                "_rad": ("_deg", 180 / math.pi)}
        for j, name in enumerate(self.output_names):
            for suffix, (new, k) in conv.items():
                if name.endswith(suffix):
                    cols[name.removesuffix(suffix) + new] = self.outputs[:, j] * k
                    break
            else:
                cols[name] = self.outputs[:, j]
        for c in COORDINATES:
            d = self.displacement(c.name)
            if c.kind == "translation":
                cols[f"{c.name}_mm"] = d * 1e3
            else:
                cols[f"{c.name}_deg"] = np.degrees(d)
        e0x = _rope_direction_x(self.params)
        cols["winch_x_mm"] = cols["winch_mm"] * e0x
        s = self.plan.sample(self.time)
        for i, info in enumerate(LINKS):
            cols[f"{info.name}_q_{info.unit}"] = s.q[:, i] / info.to_si
        df = pd.DataFrame(cols)
        self._frame["df"] = df
        return df

    @property
    def wheel_loads(self) -> np.ndarray:
        """Normal load of each wheel [N], shape (steps, 6); 0 once a wheel lifts off."""
        return self.outputs[:, [self.output_names.index(f"wheel{k}_load_N") for k in range(1, 7)]]

    def key_figures(self) -> dict[str, float]:
        """The figures a sweep records, straight from the arrays (no table built)."""
        t = self.rope_tension * 1e-3
        ranges = oscillation_ranges(t)
        loads = self.wheel_loads
        lift = self.output("boom_lifting_moment_N_m") * 1e-3
        return {
            "rope_tension_min_kN": float(t.min()),
            "rope_tension_max_kN": float(t.max()),
            "rope_tension_mean_kN": float(t.mean()),
            "rope_tension_range_kN": float(ranges.max(initial=0.0)),
            "rope_safety_factor_min": float(self.output("rope_safety_factor").min()),
            "anchor_safety_factor_min": float(self.output("anchor_safety_factor").min()),
            "harvester_slide_mm": float(self.displacement("body_x")[-1] * 1e3),
            "min_wheel_load_kN": float(loads.min() * 1e-3),
            "stability_margin_min": float(self.output("stability_margin").min()),
            "tipped_over": self.tipped is not None,
            # The run ends before the crane stops (a --duration shorter than the plan's
            # moves) and not because the machine tipped: a verdict would cover less than
            # the operation.
            "partial": bool(self.tipped is None
                            and self.time[-1] < self.plan.moves_end_time - 0.5 * self.dt),
            "boom_lifting_moment_max_kNm": float(lift.max()),
            "initial_rope_tension_kN": self.initial.rope_tension * 1e-3,
            "initial_slide_mm": self.initial.slide * 1e3,
            "initial_friction_saturated": bool(self.initial.friction_saturated),
        }

    def summary(self) -> dict[str, Any]:
        """Key figures (eqn. 12-18), Tab. 3 beside the paper and the initial state."""
        df = self.frame()
        kf = self.key_figures()
        t = df["rope_tension_kN"]
        ranges = oscillation_ranges(t.to_numpy())
        out: dict[str, Any] = {
            "rope_tension_kN": _mmm(t),
            "rope_tension_range_kN": {"max": kf["rope_tension_range_kN"],
                                      "mean": float(ranges.mean()) if ranges.size else 0.0},
            "rope_stress_MPa": _mm(df["rope_stress_MPa"]),
            "rope_safety_factor": _mm(df["rope_safety_factor"]),
            "anchor_safety_factor": _mm(df["anchor_safety_factor"]),
            "harvester_slide_mm": kf["harvester_slide_mm"],
            "min_wheel_load_kN": kf["min_wheel_load_kN"],
            "stability_margin_min": kf["stability_margin_min"],
            "tipped_over": kf["tipped_over"],
            "tip_over": ({"time_s": self.tipped.time_s, "side": self.tipped.side,
                          "description": self.tipped.describe()} if self.tipped else None),
            "operational_force_kN": _mmm(df["operational_force_kN"]),
            "boom_lifting_moment_kNm": _mmm(df["boom_lifting_moment_kNm"]),
            "initial_state": {
                "rope_tension_kN": self.initial.rope_tension * 1e-3,
                "friction_saturated": self.initial.friction_saturated,
                "settled_slide_mm": self.initial.slide * 1e3,
            },
            "tab3": [
                {"quantity": row, "unit": unit, "paper_min": lo, "paper_max": hi,
                 "min": float(df[col].min()), "max": float(df[col].max())}
                for col, row, lo, hi, unit in TAB3
            ],
            "time_step_s": self.dt,
            "duration_s": float(self.time[-1]),
            "rk4_step_bound_s": self.modal.rk4_step_bound(),
            "compiled": self.compiled,
        }
        return out


def _mm(s: pd.Series) -> dict[str, float]:
    return {"min": float(s.min()), "max": float(s.max())}


def _mmm(s: pd.Series) -> dict[str, float]:
    return {**_mm(s), "mean": float(s.mean())}


def _rope_direction_x(params: ParameterSet) -> float:
    dy = (params["anchor_attachment_height_m"] - params["cg_height_m"]) - params["winch_y_m"]
    return -math.sqrt(params["rope_length_m"] ** 2 - dy**2) / params["rope_length_m"]


def oscillation_ranges(signal: np.ndarray) -> np.ndarray:
    """Differences between adjacent extrema (paper eqn. 16)."""
    d = np.diff(signal)
    nz = np.flatnonzero(d != 0)
    if nz.size < 2:
        return np.zeros(0)
    s = np.sign(d[nz])
    turns = nz[1:][s[1:] != s[:-1]]  # index of the first step after a turn
    extrema = signal[turns]
    return np.abs(np.diff(extrema))


def simulate(
    params: ParameterSet | str | None = None,
    plan: MotionPlan | str | None = None,
    *,
    dt: float = DEFAULT_DT,
    duration: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    compile: bool = True,
) -> SimulationResult:
    """Simulate the crane operation of ``plan`` for the machine and site ``params``.

    Parameters
    ----------
    params : ParameterSet, str or None
        A parameter set, a built-in name or a TOML path (default ``paper``).
    plan : MotionPlan, str or None
        A motion plan, a built-in name or a JSON path (default ``paper``).
    dt : float
        Fixed RK4 step [s] (default 1e-4, the paper's).
    duration : float or None
        Simulated time [s]; default the plan's duration. Longer than the plan keeps the
        crane at rest after its last move.
    progress : callable, optional
        ``progress(done_steps, total_steps)`` after each block of steps.
    compile : bool
        Use the native-code integrator (default); False runs CasADi's virtual machine.

    Raises
    ------
    ParameterError, PlanError, UnstableStepError
        Bad input; ``DivergenceError`` if the run diverges anyway.
    """
    params = params if isinstance(params, ParameterSet) else load_parameters(params)
    plan = plan if isinstance(plan, MotionPlan) else load_plan(plan or "paper")
    check_within(plan, crane_limits(params.values), f"plan '{plan.name}' on '{params.name}'")
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"time step must be a positive number of seconds, got {dt}")
    duration = plan.total_duration if duration is None else duration
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration must be a positive number of seconds, got {duration}")
    n_steps = max(1, round(duration / dt))
    model, integ = compiled_integrator(compile)
    inputs = plan_inputs(plan)
    u0 = parked_inputs(plan)
    init, k, modal = parked_modes(model, params, u0)
    check_step(modal, dt)
    report = (lambda done: progress(done, n_steps)) if progress else None
    try:
        X, Y = integrate(integ, init.x0, inputs, k, dt, n_steps, progress=report,
                         stop=tip_over_detector(model.output_names))
    except DivergenceError as exc:
        raise DivergenceError(
            f"{exc}; the step {dt:g} s is within the linear stability bound "
            f"{modal.rk4_step_bound():.3g} s, so "
            f"the cause is nonlinear (e.g. a wheel lifting off or the machine tipping); try "
            f"--dt {_nice_below(dt / 2):g} to check"
        ) from None
    y0 = np.asarray(model.outputs(init.x0, u0, init.p)).ravel()
    time = np.arange(X.shape[0]) * dt
    outputs = np.vstack([y0, Y])
    return SimulationResult(
        time=time,
        states=X,
        outputs=outputs,
        output_names=model.output_names,
        initial=init,
        params=params,
        plan=plan,
        dt=dt,
        modal=modal,
        compiled=integ.compiled,
        tipped=(tip_over(time, outputs, model.output_names) if X.shape[0] <= n_steps
                else None),
    )


def _nice_below(x: float) -> float:
    """A round number (1, 2 or 5 times a power of ten) at most ``x``."""
    e = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10.0**e <= x:
            return m * 10.0**e
    return 10.0 ** (e - 1)


__all__ = ["SimulationResult", "TipOver", "UnstableStepError", "parked_inputs", "plan_inputs",
           "simulate", "tip_over", "tip_over_detector"]
