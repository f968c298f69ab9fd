"""Simulation of a candidate (pre-tension, link timing) and its exact gradients.

The crane's link motion is computed inside the compiled step from the decision
variables (the smoothed Ruckig trapezoids of ``profiles.py``), so one reverse sweep of
CasADi's adjoint of the compiled block, block by block backwards from the end, gives the
gradient of any function of the outputs with respect to every timing variable: reverse
mode through the whole horizon, with states stored only at block starts (two-level
checkpointing). The pre-tension acts through the initial equilibrium; its sensitivity
(34 coordinates and the rope's rest length against one number) is a central difference
of the statics, the rest AD (the set-point of a constant-pull drum too: the pre-tension
is a parameter of its equations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from anchorsim.model.build_cache import MODEL_SOURCES
from anchorsim.model.compiled import compiler
from anchorsim.model.harvester import INTERNAL_KEYS
from anchorsim.model.integrate import (
    Drive,
    Integrator,
    build_integrator,
    cached_integrator,
    integrate,
    integrate_adjoint,
)
from anchorsim.model.modes import parked_modes
from anchorsim.model.parameters import MODEL_KEYS, ParameterError, ParameterSet
from anchorsim.model.simulation import check_step, compiled_integrator, memory_budget_bytes
from anchorsim.model.statics import (
    WHEEL_Y,
    InitialState,
    compression_wheel_loads,
    initial_state,
    radial_stiffness,
)
from anchorsim.model.topology import PAPER, Topology, topology_of
from anchorsim.trajectories import LINK_NAMES

from .profiles import SMOOTHING_WIDTH, link_motion_expr

NLP_DT = 5e-4  # [s] default step inside the optimiser (Site.time_step); re-simulated at DEFAULT_DT
BETA_KN = 50.0  # [1/kN] sharpness of the smooth max/min (gap <= ln(n) / beta)
NPL = 6  # per link: start time, speed, acceleration, braking, start, end (SI)


def _link_drive(width: float) -> Drive:
    """Raw link inputs ``[q; q'; q'']`` at the stage input ``w = (tau, s)`` from the timing
    ``d = P``: the operation at its time ``tau``, played forwards (``s = 1``) or backwards
    (``s = -1``: the way back of a cycle, whose speeds change sign; ``Horizon.stage``)."""

    def fn(w: ca.SX, d: ca.SX) -> ca.SX:
        parts: list[list[ca.SX]] = [[], [], []]
        for i in range(len(LINK_NAMES)):
            t0, v, a, b, s0, s1 = (d[NPL * i + m] for m in range(NPL))
            q, qd, qdd = link_motion_expr(w[0], s0, s1, t0, v, a, b, width)
            for lst, val in zip(parts, (q, w[1] * qd, qdd), strict=True):
                lst.append(val)
        return ca.vertcat(*parts[0], *parts[1], *parts[2])

    return Drive(fn, 2, NPL * len(LINK_NAMES))


@cache
def opt_integrator(width: float = SMOOTHING_WIDTH, topology: Topology = PAPER) -> Integrator:
    """The optimiser's compiled block (link motion inside) and its adjoint with one
    direction per measure (``Evaluator.MEASURES``): one backward sweep gives all three
    gradients (its step, the RK4 step's reverse mode for three directions, has 6.6 times
    the forward step's instructions: benchmarks/optimize.py measures the sweep against a
    simulation). Built once per topology and kept on disk (``model.build_cache``)."""
    def build() -> Integrator:
        model, _ = compiled_integrator(False, topology)
        return build_integrator(model.dynamics, model.outputs, model.prescribed,
                                drive=_link_drive(width), name="opt_block",
                                adjoint_directions=len(Evaluator.MEASURES), compile=False)

    return cached_integrator("optimiser", (width, topology), build,
                             (*MODEL_SOURCES, "anchorsim.optimize"))


@dataclass(frozen=True)
class Horizon:
    """What the optimiser simulates: one operation for ``duration`` s, or ``cycles`` crane
    cycles, each the operation there and back, each leg ``cycle_time + pause`` s long; the
    way back is the operation played backwards about the cycle time (as
    ``trajectories.mirrored`` plays the exported plan, whose duration is the cycle time).
    """

    duration: float
    cycles: int | None = None
    cycle_time: float = 0.0
    pause: float = 0.0

    @classmethod
    def of_cycles(cls, cycles: int, cycle_time: float, pause: float = 0.0,
                  settle: float = 0.0) -> Horizon:
        """``cycles`` there and back, then ``settle`` s at rest after the last leg."""
        return cls(2 * cycles * (cycle_time + pause) + settle, cycles, cycle_time, pause)

    def stage(self, t: np.ndarray) -> np.ndarray:
        """Stage inputs ``(tau, s)`` at times ``t`` (``_link_drive``)."""
        if self.cycles is None:
            return np.column_stack([t, np.ones_like(t)])
        leg = self.cycle_time + self.pause
        k = np.minimum(np.floor(t / leg), 2 * self.cycles - 1)
        into = t - k * leg
        back = k % 2 == 1
        return np.column_stack([np.where(back, self.cycle_time - into, into),
                                np.where(back, -1.0, 1.0)])


@dataclass(frozen=True)
class Candidate:
    """Pre-tension [kN, the parameter set's unit] and per-link (start time [s], speed,
    acceleration, braking) in SI."""

    pretension_kN: float
    timing: dict[str, tuple[float, float, float, float]]


@dataclass
class Run:
    """One simulated candidate: its initial state, constants, timing, states, outputs, measures."""

    init: InitialState
    k: np.ndarray
    P: np.ndarray
    X: np.ndarray  # (n + 1, nx)
    Y: np.ndarray  # (n, ny)
    measures: dict[str, float]


# Copies of a step's states and outputs one start's process holds at once: a run's and the
# seeds of its three measures, read in place by the adjoint's C loop [x 8 bytes].
# Measured: a run and its gradients peak at 4.2 copies (tracemalloc,
# tests/test_hostile_round2.py). Without a C compiler the adjoint in CasADi's virtual
# machine also stacks and pads the seeds: 10.2 copies measured. Two starts side by side
# hold twice that (``fits_twice``).
EVALUATOR_ARRAYS = 5
EVALUATOR_ARRAYS_WITHOUT_COMPILER = 13


def evaluator_bytes(n_steps: int, integ: Integrator) -> int:
    """Memory the optimiser's runs over ``n_steps`` take [bytes] (``EVALUATOR_ARRAYS``)."""
    copies = EVALUATOR_ARRAYS if compiler() is not None else EVALUATOR_ARRAYS_WITHOUT_COMPILER
    return int(n_steps) * (integ.nx + integ.ny) * 8 * copies


def fits_twice(n_steps: int, integ: Integrator) -> bool:
    """Whether two starts' processes fit in memory side by side."""
    return 2 * evaluator_bytes(n_steps, integ) <= memory_budget_bytes(whole_machine=True)


def check_memory(n_steps: int, integ: Integrator, dt: float) -> None:
    """Refuse, before the work, a horizon whose runs would not fit in memory (as
    ``simulate`` does; ``$ANCHORSIM_MEMORY_GB``), saying how much it needs."""
    need, budget = evaluator_bytes(n_steps, integ), memory_budget_bytes(whole_machine=True)
    if need > budget:
        raise ParameterError(
            f"the optimiser's horizon of {n_steps * dt:g} s at its step {dt:g} s "
            f"({n_steps} steps) takes about {need / 2**30:.3g} GiB in memory, over the "
            f"{budget / 2**30:.3g} GiB this machine allows ($ANCHORSIM_MEMORY_GB sets it): "
            "give fewer [task] cycles, a shorter cycle or settling time, or a larger "
            "[optimize] time_step_s")


class Evaluator:
    """Measures of a candidate and their gradients (``MEASURES``)."""

    MEASURES = ("peak_kN", "slide_mm", "min_wheel_load_kN")

    def __init__(self, params: ParameterSet, links: dict, duration: float | Horizon,
                 u0: np.ndarray, dt: float = NLP_DT, width: float = SMOOTHING_WIDTH) -> None:
        self.model, plain = compiled_integrator(True, topology_of(params))
        self.horizon = duration if isinstance(duration, Horizon) else Horizon(duration)
        self.n = round(self.horizon.duration / dt)
        check_memory(self.n, plain, dt)  # before any work (the same states and outputs)
        self.integ = opt_integrator(width, topology_of(params))
        self.params, self.links, self.u0 = params, links, u0
        self.dt = dt
        # The same stability check as the simulator's (model.simulation.check_step).
        check_step(parked_modes(self.model, params, u0)[2], dt,
                   "[optimize] time_step_s")
        self.i_tension = self.model.output_names.index("rope_tension_N")
        self.slip_x = self.model.layout.slip_x  # each wheel's ground slip along x in X
        self.i_rest = len(MODEL_KEYS) + INTERNAL_KEYS.index("rope_rest_length_m")
        # The pre-tension is also the constant-pull drum's set-point, read by the equations.
        self.i_pull = MODEL_KEYS.index("pretension_kN")
        self.k_radial = radial_stiffness(params)
        self._sensitivity: tuple[float, tuple[np.ndarray, float, float]] | None = None

    def tyre_loads_kN(self, X: np.ndarray) -> np.ndarray:
        """Wheel loads [kN] from the tyre and soil compression of states ``X`` (..., nx):
        negative, not zero, once a wheel lifts off, so a lift-off keeps a gradient."""
        return compression_wheel_loads(self.params, X) / 1e3

    # --- forward
    def P(self, cand: Candidate) -> np.ndarray:
        rows = []
        for name in LINK_NAMES:
            lim = self.links[name]
            rows += [*cand.timing[name], lim.start, lim.end]
        return np.array(rows, dtype=float)

    def initial(self, pretension_kN: float) -> InitialState:
        return initial_state(self.model, self.params.replace(pretension_kN=pretension_kN),
                             self.u0)

    def run(self, cand: Candidate) -> Run:
        init = self.initial(cand.pretension_kN)
        k = self.model.dynamics.constants(init.p)
        P = self.P(cand)
        X, Y = integrate(self.integ, init.x0, self.horizon.stage, np.concatenate([k, P]),
                         self.dt, self.n)
        return Run(init, k, P, X, Y, self._measures(init, X, Y))

    def _measures(self, init: InitialState, X: np.ndarray, Y: np.ndarray) -> dict[str, float]:
        s = Y[:, self.i_tension] / 1e3
        loads = self.tyre_loads_kN(X[1:])
        return {
            "peak_kN": _lse(s),
            # As the judge's: settling plus the wheels' ground slip in the operation.
            "slide_mm": (init.slide + np.mean(X[-1, self.slip_x] - X[0, self.slip_x])) * 1e3,
            "min_wheel_load_kN": -_lse(-loads.ravel()),
            "true_peak_kN": float(s.max()),
            "true_min_wheel_load_kN": float(loads.min()),
            "min_tension_kN": float(s.min()),
        }

    # --- gradients
    def seeds(self, run: Run, measure: str, aX: np.ndarray | None = None,
              aY: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """d(measure)/dX and d(measure)/dY (same shapes as run.X and run.Y), written into
        ``aX`` and ``aY`` (zeros) when given."""
        if aX is None or aY is None:
            aX, aY = np.zeros_like(run.X), np.zeros_like(run.Y)
        if measure == "peak_kN":
            s = run.Y[:, self.i_tension] / 1e3
            aY[:, self.i_tension] = _softmax(s) / 1e3
        elif measure == "slide_mm":
            aX[-1, self.slip_x] += 1e3 / len(self.slip_x)
            aX[0, self.slip_x] -= 1e3 / len(self.slip_x)
        elif measure == "min_wheel_load_kN":
            loads = self.tyre_loads_kN(run.X[1:])
            w = _softmax(-loads.ravel()).reshape(loads.shape)
            aX[1:, WHEEL_Y] = w * (-self.k_radial / 1e3)  # d(load)/d(wheel y)
        else:
            raise KeyError(measure)
        return aX, aY

    def gradients(self, cand: Candidate, run: Run,
                  with_pretension: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Gradients of every measure (rows in ``MEASURES`` order): (d/d pretension [per kN],
        shape (3,); d/d P, shape (3, nP)), from one adjoint sweep."""
        m = len(self.MEASURES)
        aX, aY = np.zeros((m, *run.X.shape)), np.zeros((m, *run.Y.shape))
        for i, measure in enumerate(self.MEASURES):
            self.seeds(run, measure, aX[i], aY[i])
        gx0, gkP = integrate_adjoint(self.integ, run.X, self.horizon.stage,
                                     np.concatenate([run.k, run.P]), self.dt, aX, aY)
        gk, gP = gkP[:, : run.k.size], gkP[:, run.k.size :]
        if not with_pretension:
            return np.zeros(len(self.MEASURES)), gP
        dx0, dL, dslide = self.pretension_sensitivity(cand.pretension_kN)
        g = gx0 @ dx0 + gk[:, self.i_rest] * dL + gk[:, self.i_pull] * 1e3  # per kN
        g[self.MEASURES.index("slide_mm")] += dslide * 1e3
        return g, gP

    def pretension_sensitivity(self, pretension_kN: float) -> tuple[np.ndarray, float, float]:
        """d(x0), d(rope rest length), d(settling slide) per kN of pre-tension: a central
        difference of the statics, computed once per pre-tension for every measure."""
        if self._sensitivity is None or self._sensitivity[0] != pretension_kN:
            d = max(1e-3, 1e-4 * pretension_kN)
            try:
                lo, hi, span = self.initial(pretension_kN - d), self.initial(pretension_kN + d), 2
            except ParameterError:  # at an admissible bound (the winch's): one-sided
                at = self.initial(pretension_kN)
                try:
                    lo, hi, span = at, self.initial(pretension_kN + d), 1
                except ParameterError:
                    lo, hi, span = self.initial(pretension_kN - d), at, 1
            self._sensitivity = (pretension_kN, (
                (hi.x0 - lo.x0) / (span * d),
                (hi.rope_rest_length - lo.rope_rest_length) / (span * d),
                (hi.slide - lo.slide) / (span * d)))
        return self._sensitivity[1]


def _lse(x: np.ndarray) -> float:
    m = float(np.max(x))
    return m + math.log(np.sum(np.exp(BETA_KN * (x - m)))) / BETA_KN


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(BETA_KN * (x - np.max(x)))
    return e / e.sum()


__all__ = ["Candidate", "Evaluator", "Horizon", "opt_integrator"]
