"""Simulate one crane operation: initial equilibrium, compiled RK4, named results."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np

from anchorsim.trajectories import (
    LINKS,
    MotionPlan,
    PlanError,
    check_within,
    crane_limits,
    load_plan,
)

from .coordinates import Layout
from .harvester import HarvesterModel, build_model
from .horizon import Horizon
from .inputs import SampledInputs, parked_inputs, plan_inputs
from .integrate import (
    DivergenceError,
    Integrator,
    build_integrator,
    cached_integrator,
    integrate,
)
from .modes import ModalAnalysis, parked_modes
from .parameters import ParameterError, ParameterSet, load_parameters
from .rest import RestProbe, RestState
from .stability import AIRBORNE_SIDE_N
from .statics import InitialState
from .statistics import RunStatistics
from .topology import PAPER, Topology, topology_of

if TYPE_CHECKING:  # pandas is imported where a table is made (0.4 s of start-up)
    import pandas as pd

# [s] chosen by accuracy: the largest step of 0.1 / 0.25 / 0.5 / 1 / 2 ms with every judged
# figure of the validation cases within model.accuracy's tolerances of a 0.025 ms run
# (benchmarks/accuracy.py, docs/validation.md section 4); the paper's 0.1 ms is --dt 1e-4.
DEFAULT_DT = 5e-4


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
def compiled_integrator(compile: bool = True, topology: Topology = PAPER
                        ) -> tuple[HarvesterModel, Integrator]:
    """The model of ``topology`` (``model.topology``; the paper's by default) and its
    compiled RK4 block (built once per process and topology, and kept on disk between
    processes: ``model.build_cache``)."""
    model = build_model(topology)
    integ = cached_integrator(
        "rk4-block", (topology,),
        lambda: build_integrator(model.dynamics, model.outputs, model.prescribed,
                                 compile=False), compile=compile)
    return model, integ


@dataclass(frozen=True)
class TipOver:
    """The run ended because the harvester tipped over sideways.

    ``time_s``: when the machine's c.g. passed over the tipping line of the side it fell
    to, with the other side's wheels all off the ground; ``side``: ``"+z"`` or ``"-z"``.
    """

    time_s: float
    side: str
    toward: str = ""  # the side in words (``side_words``), when the plan is known

    def describe(self) -> str:
        """One line for people."""
        words = f" ({self.toward})" if self.toward else ""
        return (f"the harvester tips over towards {self.side}{words} at "
                f"t = {self.time_s:.2f} s")


def stacking_side(plan: MotionPlan, params: ParameterSet) -> str | None:
    """The side (``"+z"`` or ``"-z"``) the plan's crane ends over, where it puts the log
    down (the stacking side); None when its head ends within 0.5 m of the body's middle
    plane."""
    from anchorsim.trajectories import CraneGeometry, head_kinematics

    geom = CraneGeometry(base_x=params["crane_base_x_m"], base_y=params["crane_base_y_m"],
                         base_z=0.0, l1=params["link_1_length_m"], l2=params["link_2_length_m"],
                         l3=params["link_3_length_m"], l4=params["link_4_length_m"])
    q = plan_inputs(plan)(np.array([plan.total_duration]))[:, :4]
    z = float(head_kinematics(geom, q, np.zeros_like(q), np.zeros_like(q))[0][0, 2])
    return None if abs(z) < 0.5 else ("+z" if z > 0 else "-z")


def side_words(side: str, plan: MotionPlan, params: ParameterSet) -> str:
    """``side`` in words: the stacking side (where the plan's crane ends) or the other."""
    stack = stacking_side(plan, params)
    if stack is None:
        return ""
    return ("the stacking side, where the plan puts the log" if side == stack else
            "away from the stacking side")


def tip_over_detector(output_names: tuple[str, ...]) -> Callable[[np.ndarray], int | None]:
    """``stop(Y)`` for ``integrate``: the first step at which the machine has tipped over
    (its c.g. beyond one side's tipping line and the other side's wheels in the air)."""
    margin = tip_margin(output_names)

    def stop(Y: np.ndarray) -> int | None:
        tipped = margin(Y) > 0
        return int(np.argmax(tipped)) if tipped.any() else None

    return stop


def tip_margin(output_names: tuple[str, ...]) -> Callable[[np.ndarray], np.ndarray]:
    """``margin(Y)`` per row, > 0 where the machine has tipped over: per side the smaller
    of how far its c.g. is past that side's tipping line [m] and how far the other side's
    load is below ``AIRBORNE_SIDE_N`` [N, scaled by 1e-6 m/N], the larger of the two
    sides. It changes sign where a tip-over starts, between steps too (``tip_over``)."""
    i_plus = output_names.index("tip_overhang_plus_z_m")
    i_minus = output_names.index("tip_overhang_minus_z_m")
    load_plus = output_names.index("side_load_plus_z_N")
    load_minus = output_names.index("side_load_minus_z_N")

    def margin(Y: np.ndarray) -> np.ndarray:
        plus = np.minimum(Y[:, i_plus], (AIRBORNE_SIDE_N - Y[:, load_minus]) * 1e-6)
        minus = np.minimum(Y[:, i_minus], (AIRBORNE_SIDE_N - Y[:, load_plus]) * 1e-6)
        return np.maximum(plus, minus)

    return margin


def tip_over(time: np.ndarray, outputs: np.ndarray, output_names: tuple[str, ...],
             before: tuple[float, np.ndarray] | None = None) -> TipOver | None:
    """The tip-over at the end of a run stopped by ``tip_over_detector``, if any. Its time
    is where the tip margin (``tip_margin``) crosses zero, linear between the last row
    and the one before it (``before``: the previous segment's last row, time and
    outputs, for a segment of one row), not the step it was found at: a figure to the
    millisecond at any step."""
    i = tip_over_detector(output_names)(outputs[-1:])
    if i is None:
        return None
    plus = outputs[-1, output_names.index("tip_overhang_plus_z_m")] > 0
    t_tip = float(time[-1])
    rows = outputs[-2:] if outputs.shape[0] > 1 else (
        np.vstack([before[1], outputs[-1]]) if before is not None else None)
    if rows is not None:
        t_prev = float(time[-2]) if outputs.shape[0] > 1 else float(before[0])
        m0, m1 = tip_margin(output_names)(rows)
        if m0 <= 0 < m1:
            t_tip = t_prev + (t_tip - t_prev) * float(-m0 / (m1 - m0))
    return TipOver(t_tip, "+z" if plus else "-z")


@dataclass(frozen=True)
class SimulationResult:
    """One simulated operation.

    Attributes
    ----------
    time : numpy.ndarray
        ``(n + 1,)`` [s], from 0.
    states : numpy.ndarray
        ``(n + 1, 81)``: coordinates ``q`` (34) from the unloaded configuration [m, rad],
        their rates, the 12 contact-patch slips [m] and the rope the winch drum has paid
        out [m].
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
    reference : numpy.ndarray or None
        The state displacements are measured from (the initial equilibrium); None: the
        first row (a whole run). A segment of a long run (``simulate_segments``) holds only
        its own rows and the run's initial state here.
    plan_t0 : float
        When ``plan`` starts [s] (a later cycle's leg starts after the earlier ones).
    rest : RestState or None
        On a run's last piece: how still the machine was at its end (``model.rest``);
        None on the other pieces and on a run that tipped over.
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
    reference: np.ndarray | None = None
    plan_t0: float = 0.0
    rest: RestState | None = None
    _frame: dict = field(default_factory=dict, repr=False, compare=False)

    def output(self, name: str) -> np.ndarray:
        """One output signal by name (SI)."""
        return self.outputs[:, self.output_names.index(name)]

    @property
    def layout(self) -> Layout:
        """Where each coordinate sits in ``states`` (the model's, by the set's topology)."""
        return topology_of(self.params).layout

    def displacement(self, coordinate: str) -> np.ndarray:
        """A coordinate relative to the initial equilibrium [m or rad]."""
        i = self.layout.index[coordinate]
        ref = self.states[0] if self.reference is None else self.reference
        return self.states[:, i] - ref[i]

    def plot(self, figure: str = "rope_tension"):
        """A figure of this run: ``rope_tension`` (Fig. 3), ``forces`` (Fig. 2),
        ``displacements`` (Fig. S3-S5), ``ranges`` (Fig. S6), ``wheel_loads`` or ``winch``."""
        from . import plotting

        makers = {"rope_tension": plotting.fig_rope_tension, "forces": plotting.fig_forces,
                  "displacements": plotting.fig_displacements, "ranges": plotting.fig_ranges,
                  "wheel_loads": plotting.fig_wheel_loads, "winch": plotting.fig_winch}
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
        for c in self.layout.coordinates:
            d = self.displacement(c.name)
            if c.kind == "translation":
                cols[f"{c.name}_mm"] = d * 1e3
            else:
                cols[f"{c.name}_deg"] = np.degrees(d)
        e0x = _rope_direction_x(self.params)
        cols["winch_x_mm"] = cols["winch_mm"] * e0x
        s = self.plan.sample(self.time - self.plan_t0)
        for i, info in enumerate(LINKS):
            cols[f"{info.name}_q_{info.unit}"] = s.q[:, i] / info.to_si
        import pandas as pd

        df = pd.DataFrame(cols)
        self._frame["df"] = df
        return df

    @property
    def wheel_loads(self) -> np.ndarray:
        """Normal load of each wheel [N], shape (steps, 6); 0 once a wheel lifts off."""
        return self.outputs[:, [self.output_names.index(f"wheel{k}_load_N") for k in range(1, 7)]]

    def key_figures(self) -> dict[str, float]:
        """The figures a sweep records, straight from the arrays (no table built)."""
        stats = RunStatistics(frames=False)
        stats.feed(self)
        return stats.key_figures()

    def summary(self) -> dict[str, Any]:
        """Key figures (eqn. 12-18), Tab. 3 beside the paper and the initial state."""
        stats = RunStatistics()
        stats.feed(self)
        return stats.summary()


def _rope_direction_x(params: ParameterSet) -> float:
    dy = (params["anchor_attachment_height_m"] - params["cg_height_m"]) - params["winch_y_m"]
    return -math.sqrt(params["rope_length_m"] ** 2 - dy**2) / params["rope_length_m"]


@dataclass(frozen=True)
class _Run:
    """A validated run, ready to integrate."""

    params: ParameterSet
    plan: MotionPlan
    dt: float
    n_steps: int
    model: HarvesterModel
    integ: Integrator
    init: InitialState
    k: np.ndarray
    modal: ModalAnalysis
    u0: np.ndarray


# Memory a run in memory takes per step [bytes]: its states and outputs, the stage inputs
# (two distinct stage times per RK4 step, sampled once, then gathered per stage) and the
# table (``frame``) built from them. The test
# holds it above what the arrays really take.
def step_bytes(model: HarvesterModel, integ: Integrator) -> int:
    nx, ny, nu = integ.nx, integ.ny, 12
    table = 1 + ny + model.layout.nq + 1 + len(LINKS)
    # x 1.5: the temporaries of a block and of the table's columns while it is built
    return 12 * (nx + ny + nu * (2 + len(integ.nodes)) + table)


def memory_budget_bytes(whole_machine: bool = False) -> int:
    """What one run may hold in memory: ``$ANCHORSIM_MEMORY_GB``, else half the machine's
    memory (at most 2 GiB: a longer run streams in segments); ``whole_machine`` (work that
    cannot stream, the optimiser's): three quarters of the machine's memory or of the
    process's address-space limit (``ulimit -v``), whichever is smaller."""
    env = os.environ.get("ANCHORSIM_MEMORY_GB")
    if env:
        try:
            value = float(env)
        except ValueError:
            raise ParameterError(f"ANCHORSIM_MEMORY_GB must be a number of GB, got {env!r}"
                                 ) from None
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(f"ANCHORSIM_MEMORY_GB must be > 0, got {env!r}")
        return int(value * 2**30)
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 4 * 2**30
    if not whole_machine:
        return int(min(total / 2, 2 * 2**30))
    import resource

    limit = resource.getrlimit(resource.RLIMIT_AS)[0]
    if limit != resource.RLIM_INFINITY:  # what is left of it: this process holds some
        total = min(total, limit - _address_space_bytes())
    return int(0.75 * max(total, 0))


def _address_space_bytes() -> int:
    """The address space this process holds now (what ``ulimit -v`` counts) [bytes]."""
    try:
        pages = int(open("/proc/self/statm").read().split()[0])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


MAX_STEPS = 10**9  # steps of one run (28 hours at the paper's 0.1 ms step)


def steps_of(plan: MotionPlan, dt: float, duration: float | None) -> int:
    """Steps of a run of ``duration`` (None: the plan's) at ``dt``, both checked."""
    if not (_real(dt) and dt > 0):
        raise ParameterError(f"time step must be a positive number of seconds, got {dt!r}")
    duration = plan.total_duration if duration is None else duration
    if not (_real(duration) and duration > 0):
        raise ParameterError(
            f"duration must be a positive number of seconds, got {duration!r}")
    return step_count(duration, dt)


def step_count(seconds: float, dt: float, what: str = "a run") -> int:
    """``seconds / dt`` steps (at least one), refused above ``MAX_STEPS`` (an overflowing
    duration, pause or step is bad input, not an internal error)."""
    n = float(seconds) / float(dt)
    if not math.isfinite(n) or n > MAX_STEPS:
        raise ParameterError(
            f"{what} of {float(seconds):g} s at a step of {float(dt):g} s is "
            f"{n:.3g} steps, more than the {MAX_STEPS:.0e} one run may take; give a shorter "
            "duration or pause, or a larger step")
    return max(1, round(n))


def _real(v: object) -> bool:
    """A finite real number, not a bool or text (the Python API's inputs)."""
    return (isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)
            and math.isfinite(v))


def _prepare(params: ParameterSet | str | None, plan: MotionPlan | str | None, dt: float,
             duration: float | None, compile: bool) -> _Run:
    params = params if isinstance(params, ParameterSet) else load_parameters(params)
    plan = plan if isinstance(plan, MotionPlan) else load_plan(plan or "paper")
    if _real(dt):
        dt = float(dt)  # a NumPy scalar (float32) is a number; CasADi takes a double
    check_within(plan, crane_limits(params.values), f"plan '{plan.name}' on '{params.name}'")
    n_steps = steps_of(plan, dt, duration)
    model, integ = compiled_integrator(compile, topology_of(params))
    u0 = parked_inputs(plan)
    init, k, modal = parked_modes(model, params, u0)
    check_step(modal, dt)
    return _Run(params, plan, dt, n_steps, model, integ, init, k, modal, u0)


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
        Fixed RK4 step [s] (default ``DEFAULT_DT``, 0.5 ms, chosen by accuracy; the
        paper's is 1e-4).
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
        Bad input, or a run that would not fit in memory (``memory_budget_bytes``; a long
        run goes through ``simulate_segments``); ``DivergenceError`` if the run diverges.
    """
    run = _prepare(params, plan, dt, duration, compile)
    check_in_memory(run.n_steps, run.dt, run.model, run.integ,
                    "simulate_segments streams it in bounded memory (the command line does)")
    return next(_segments(run, run.n_steps, progress))


def check_in_memory(n_steps: int, dt: float, model: HarvesterModel, integ: Integrator,
                    instead: str) -> None:
    """Refuse (``ParameterError``) a run of ``n_steps`` held in memory whole that would not
    fit (``memory_budget_bytes``); ``instead`` says what streams it."""
    need = n_steps * step_bytes(model, integ)
    if need > memory_budget_bytes():
        raise ParameterError(
            f"a run of {n_steps * dt:g} s at {dt:g} s ({n_steps} steps) takes "
            f"about {need / 2**30:.3g} GiB in memory, over the "
            f"{memory_budget_bytes() / 2**30:.3g} GiB limit ($ANCHORSIM_MEMORY_GB); {instead}")


def simulate_segments(
    params: ParameterSet | str | None = None,
    plan: MotionPlan | str | None = None,
    *,
    dt: float = DEFAULT_DT,
    duration: float | None = None,
    segment_steps: int = 50_000,
    progress: Callable[[int, int], None] | None = None,
    compile: bool = True,
) -> Iterator[SimulationResult]:
    """``simulate`` in pieces of at most ``segment_steps`` steps, each a
    ``SimulationResult`` holding only its new rows (the first one also t = 0), with the
    state carried over and displacements measured from the initial equilibrium
    (``reference``): memory is bounded by one segment, however long the run. Feed the
    pieces to ``statistics.RunStatistics`` for the whole run's figures. The last piece
    ends at the duration, or where the machine tipped over.
    """
    run = _prepare(params, plan, dt, duration, compile)
    return _segments(run, segment_steps, progress)


def _segments(run: _Run, segment_steps: int,
              progress: Callable[[int, int], None] | None) -> Iterator[SimulationResult]:
    """The run of ``run.plan`` in segments (one leg from the initial equilibrium)."""
    yield from _leg(run, run.plan, run.init.x0, 0, run.n_steps, segment_steps,
                    lambda d: progress(d, run.n_steps) if progress else None,
                    whole=segment_steps >= run.n_steps, settling=_Settling.of(run, run.plan))


@dataclass
class _Settling:
    """The watch on a run's last leg: a ``RestProbe`` fed its rows, and how many steps the
    leg may grow by in chunks of ``chunk`` until the machine rests (0: not at all)."""

    probe: RestProbe
    grow_to: int = 0
    chunk: int = 1

    @classmethod
    def of(cls, run: _Run, plan: MotionPlan, grow_to: int = 0) -> _Settling:
        u = plan_inputs(plan)(np.array([plan.total_duration]))[0].copy()
        u[4:] = 0.0  # the crane still after its last move
        probe = RestProbe(run.model.energy, run.init.p, u, run.dt, plan.moves_end_time,
                          layout=run.model.layout)
        return cls(probe, grow_to, max(1, round(probe.thresholds.window_s / run.dt)))

    def more(self, done: int, state: RestState) -> int:
        """Steps to add after ``done`` steps of the leg (0: the leg ends here)."""
        if state.at_rest or done >= self.grow_to:
            return 0
        return min(self.chunk, self.grow_to - done)


def _leg(run: _Run, plan: MotionPlan, x: np.ndarray, start: int, n_steps: int,
         segment_steps: int, report: Callable[[int], None], whole: bool = False,
         settling: _Settling | None = None, sampled: SampledInputs | None = None
         ) -> Iterator[SimulationResult]:
    """``n_steps`` steps of ``plan`` from state ``x`` at step ``start`` of the run (the
    plan's time 0), in segments of whole blocks (the pieces take exactly the steps of one
    long run). Each segment holds its new rows only; the run's first also t = 0. With
    ``settling`` (a run's last leg) the last segment says how still the machine was at
    its end, and the leg grows until it rests, up to ``settling.grow_to`` steps.
    ``sampled`` keeps the plan's inputs for the next run (a batch)."""
    B = run.integ.steps
    per = max(B, -(-segment_steps // B) * B)  # rounded up: simulate() takes one segment
    inputs = plan_inputs(plan) if sampled is None else sampled.of(plan)
    stop = tip_over_detector(run.model.output_names)
    t_plan = start * run.dt
    reference = None if whole else run.init.x0
    done = 0
    before: tuple[float, np.ndarray] | None = None  # the last row so far (tip_over)
    while done < n_steps:
        n = min(per, n_steps - done)
        t0 = (start + done) * run.dt
        step0 = start + done
        try:
            X, Y = integrate(run.integ, x, _shifted(inputs, done * run.dt), run.k, run.dt, n,
                             progress=lambda d, s=step0: report(s + d), stop=stop, t0=t0)
        except DivergenceError as exc:
            raise DivergenceError(
                f"{exc}; the step {run.dt:g} s is within the linear stability bound "
                f"{run.modal.rk4_step_bound():.3g} s, so the cause is nonlinear (e.g. a wheel "
                f"lifting off or the machine tipping); try --dt {_nice_below(run.dt / 2):g} "
                "to check") from None
        time = (step0 + np.arange(X.shape[0])) * run.dt
        if step0 == 0:
            y0 = np.asarray(run.model.outputs(run.init.x0, run.u0, run.init.p)).ravel()
            states, outputs = X, np.vstack([y0, Y])
        else:  # the first row is the previous segment's last
            states, outputs, time = X[1:], Y, time[1:]
        # Stopped early, or tipped on the segment's very last step: the last row says.
        tipped = tip_over(time, outputs, run.model.output_names, before)
        if tipped is not None:
            tipped = replace(tipped, toward=side_words(tipped.side, plan, run.params))
        before = (float(time[-1]), outputs[-1])
        seg = SimulationResult(
            time=time, states=states, outputs=outputs, output_names=run.model.output_names,
            initial=run.init, params=run.params, plan=plan, dt=run.dt, modal=run.modal,
            compiled=run.integ.compiled, tipped=tipped, reference=reference, plan_t0=t_plan)
        if tipped is not None:
            yield seg
            return
        x, done = X[-1], done + n
        if settling is not None:
            settling.probe.feed(time - t_plan, states)
            if done >= n_steps:
                state = settling.probe.state()
                more = settling.more(done, state)
                if more:
                    n_steps += more
                else:
                    seg = replace(seg, rest=state)
        yield seg


@dataclass(frozen=True)
class CycleSegment:
    """A piece of a many-cycle run: which cycle (from 0) and leg ("there" or "back")."""

    cycle: int
    leg: str
    result: SimulationResult


def simulate_cycles(
    params: ParameterSet | str | None,
    plan: MotionPlan | str | None,
    cycles: int,
    *,
    pause_s: float | None = None,
    back: MotionPlan | None = None,
    dt: float = DEFAULT_DT,
    segment_steps: int = 50_000,
    progress: Callable[[int, int], None] | None = None,
    compile: bool = True,
    leg_s: float | None = None,
    settle_s: float = 0.0,
) -> CycleRun:
    """``cycles`` crane cycles, state carried over: each the plan ("there", e.g. from the
    cutting to the stacking site) and the way back (``back``, default
    ``trajectories.mirrored``, the plan played backwards), each leg lasting ``leg_s``
    (default: its plan's own duration) and ``pause_s`` more at rest (default 0); after the
    last leg ``settle_s`` at rest. In segments as ``simulate_segments``; stops where the
    machine tips over.
    """
    horizon = Horizon(leg_s, settle_s, cycles, 0.0 if pause_s is None else pause_s, back)
    return simulate_over(params, plan, horizon, dt=dt, segment_steps=segment_steps,
                         progress=progress, compile=compile)


def check_horizon(plan: MotionPlan, horizon: Horizon, dt: float) -> int:
    """The steps of ``plan`` over ``horizon`` at ``dt``, refused (``ParameterError``)
    before any work when the step, the horizon or a leg cannot be run: what a sweep or an
    envelope checks once, not per point."""
    if horizon.cycles is not None:
        horizon.legs(plan)
    return steps_of(plan, dt, horizon.duration_s(plan))


def simulate_over(
    params: ParameterSet | str | None,
    plan: MotionPlan | str | None,
    horizon: Horizon,
    *,
    dt: float = DEFAULT_DT,
    segment_steps: int = 50_000,
    progress: Callable[[int, int], None] | None = None,
    compile: bool = True,
    sampled: SampledInputs | None = None,
) -> CycleRun:
    """The run every command judges: ``plan`` over ``horizon`` (one operation, or many
    cycles, and the settling after the last leg), validated before any work; iterate it
    for its pieces (``CycleSegment``: cycle, leg and the segment's result). ``sampled``:
    the plan's inputs sampled by an earlier run, kept for the next (``batch``)."""
    if not isinstance(horizon, Horizon):
        raise ParameterError(f"horizon must be a model.horizon.Horizon, got {horizon!r}")
    if horizon.cycles is None:
        loaded = plan if isinstance(plan, MotionPlan) else load_plan(plan or "paper")
        run = _prepare(params, loaded, dt, horizon.duration_s(loaded), compile)
        extra = _extra_steps(horizon, loaded, run.dt)
        return CycleRun(run, [("there", run.plan)], [run.n_steps], 1, 0.0, segment_steps,
                        progress, one_leg=True, extra_settle_steps=extra, sampled=sampled)
    run = _prepare(params, plan, dt, None, compile)
    there, back = horizon.legs(run.plan)
    check_within(back, crane_limits(run.params.values), f"return plan '{back.name}'")
    for name in there.links:
        if abs(back.links[name].start - there.links[name].end) > 1e-9 or abs(
                back.links[name].end - there.links[name].start) > 1e-9:
            raise PlanError(f"return plan '{back.name}': link '{name}' must go from the "
                            "plan's end pose back to its start pose")
    legs = [("there", there), ("back", back)]
    for _, p in legs:
        if p.total_duration < p.moves_end_time:
            raise PlanError(f"plan '{p.name}': its duration {p.total_duration:g} s ends before "
                            f"its moves do ({p.moves_end_time:g} s)")
    lengths = [step_count(p.total_duration + horizon.pause_s, run.dt, "a leg")
               for _, p in legs]
    step_count(horizon.duration_s(there), run.dt, f"{horizon.cycles} cycles")
    return CycleRun(run, legs, lengths, horizon.cycles, float(horizon.pause_s), segment_steps,
                    progress, settle_steps=round(horizon.settle_s / run.dt),
                    extra_settle_steps=_extra_steps(horizon, there, run.dt), sampled=sampled)


def _extra_steps(horizon: Horizon, plan: MotionPlan, dt: float) -> int:
    """The steps a run may add waiting for rest (``Horizon.settle_max_s``), checked."""
    if horizon.settle_max_s is None:
        return 0
    step_count(horizon.max_duration_s(plan), dt, "a run with its most settling")
    return round(horizon.extra_settle_s / dt)


class CycleRun:
    """The pieces of a run over a horizon (``simulate_over``, ``simulate_cycles``),
    iterated once; it knows its pause after each leg [s] and its steps in all before the
    work."""

    def __init__(self, run: _Run, legs: list, lengths: list[int], cycles: int,
                 pause_s: float, segment_steps: int,
                 progress: Callable[[int, int], None] | None, settle_steps: int = 0,
                 one_leg: bool = False, extra_settle_steps: int = 0,
                 sampled: SampledInputs | None = None) -> None:
        self._run, self._legs, self._lengths = run, legs, lengths
        self.cycles, self.pause_s = cycles, pause_s
        self._settle, self._extra = settle_steps, extra_settle_steps
        self.total_steps = cycles * sum(lengths) + settle_steps
        self._segment_steps, self._progress = segment_steps, progress
        self._one_leg = one_leg
        self._sampled = sampled

    @property
    def params(self) -> ParameterSet:
        return self._run.params

    @property
    def plan(self) -> MotionPlan:
        return self._run.plan

    def __iter__(self) -> Iterator[CycleSegment]:
        run, total, progress = self._run, self.total_steps, self._progress
        # Waiting for rest runs past the total it started with: the bar grows with it.
        report = (lambda d: progress(d, max(total, d))) if progress else (lambda d: None)
        if self._one_leg:  # one operation: a whole run in one segment when it fits
            settling = _Settling.of(run, run.plan, total + self._extra)
            for seg in _leg(run, run.plan, run.init.x0, 0, total, self._segment_steps,
                            report, whole=self._segment_steps >= total and not self._extra,
                            settling=settling, sampled=self._sampled):
                yield CycleSegment(0, "there", seg)
            return
        x, start = run.init.x0, 0
        for c in range(self.cycles):
            for i, ((leg, p), n) in enumerate(zip(self._legs, self._lengths, strict=True)):
                settling = None
                if c == self.cycles - 1 and i == len(self._legs) - 1:
                    n += self._settle  # the settling after the last leg
                    settling = _Settling.of(run, p, n + self._extra)
                seg = None
                for seg in _leg(run, p, x, start, n, self._segment_steps, report,
                                settling=settling, sampled=self._sampled):
                    yield CycleSegment(c, leg, seg)
                    if seg.tipped is not None:
                        return
                x = seg.states[-1]
                start += n


def _shifted(inputs: Callable[[np.ndarray], np.ndarray], t0: float
             ) -> Callable[[np.ndarray], np.ndarray]:
    return inputs if t0 == 0 else (lambda t: inputs(t + t0))


def _nice_below(x: float) -> float:
    """A round number (1, 2 or 5 times a power of ten) at most ``x``."""
    e = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10.0**e <= x:
            return m * 10.0**e
    return 10.0 ** (e - 1)


__all__ = ["CycleRun", "CycleSegment", "Horizon", "SimulationResult", "TipOver",
           "UnstableStepError",
           "memory_budget_bytes", "parked_inputs", "plan_inputs", "simulate", "simulate_cycles",
           "simulate_over", "simulate_segments", "step_bytes", "tip_over", "tip_over_detector"]
