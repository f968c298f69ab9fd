"""The nonlinear program: pre-tension and link timing for the lowest peak rope tension.

The decision vector is ``decision.py``'s (pre-tension [kN], per moving link its start
and phase durations [s]); the simulation and its exact gradients enter as a CasADi
callback (``callback.py``). Objective: the peak rope tension over the operation as a
smooth maximum (log-sum-exp, sharpness ``BETA_KN``; its gap to the true maximum is
reported). Constraints: the peak below what the rope and anchor margins allow (eqn.
17-18), the harvester's movement along the slope within the tolerance, every wheel
loaded (a smooth minimum of the wheel loads, negative once one lifts off), every link at
its target by the cycle time within the machine's speed and acceleration limits, and the
ordering rules; judged over the cycle time and a settling time after it, or over the
site's cycles there and back (``site_horizon``). IPOPT with a
limited-memory Hessian, from two starts; the answer is the best point any simulation saw.
A start ends at IPOPT's convergence, at the iteration limit, or once its best point has
stopped improving (``STALL_ITERATIONS``: the sharp smooth maximum and the friction make
the measures rough; on the example sites the winning starts' best points came at
iteration 6-8, and IPOPT went on 22-24 iterations without a better one:
``benchmarks/optimizer_trace.py``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from queue import Empty, Queue
from typing import Any

import casadi as ca
import numpy as np

from anchorsim.model import anchor_tree
from anchorsim.model.simulation import parked_inputs
from anchorsim.model.statics import static_need, static_wheel_loads
from anchorsim.trajectories import LINK_BY_NAME, LINK_NAMES, LinkMotion, MotionPlan

from .callback import SimulationCallback
from .decision import Layout, candidate, gentle_start, layout, limits_from_phases
from .evaluate import Candidate, Evaluator, Horizon, Run, fits_twice
from .profiles import trapezoid
from .site import Site

log = logging.getLogger(__name__)


class InfeasibleSiteError(RuntimeError):
    """No pre-tension and timing meets the requirements; the message says why."""

    def __init__(self, message: str, diagnosis: dict[str, Any]) -> None:
        super().__init__(message)
        self.diagnosis = diagnosis


def screened_start(site: Site, lay: Layout, sim: SimulationCallback, incumbent: _Incumbent,
                   band_kN: tuple[float, float], points: int = 5) -> np.ndarray:
    """The gentle start at the pre-tension that violates the requirements least, among
    ``points`` between the static need and the peak allowed (clipped to the winch's range);
    a handful of simulations that tell IPOPT where the feasible side is."""
    z = gentle_start(site, lay)
    if not lay.free_pretension:
        return z
    lo = max(band_kN[0], lay.lower[0])
    hi = min(band_kN[1], lay.upper[0])
    best = None
    for s in np.linspace(lo, hi, points) if hi > lo else [lo]:
        zi = z.copy()
        zi[0] = s
        sc, _ = incumbent.score(zi, sim.run(zi))
        if best is None or sc < best[0]:
            best = (sc, zi)
    return best[1]


def _analytic_constraints(site: Site, lay: Layout, z: ca.MX) -> tuple[list, list, list, list]:
    """Cycle time (linear in the phases), machine limits and ordering rules, as MX of z."""
    exprs, lo, hi, names = [], [], [], []
    starts, ends = {}, {}
    i = lay.first_timing
    for n in LINK_NAMES:
        lim = site.links[n]
        d = lay.distances[n]
        if lay.free_timing and n in lay.moving:
            t0, ta, tc, tb = z[i], z[i + 1], z[i + 2], z[i + 3]
            i += 4
            starts[n], ends[n] = t0, t0 + ta + tc + tb
            v, a, b = limits_from_phases(d, ta, tc, tb)
            for val, cap, what in ((v, lim.max_speed, "speed"), (a, lim.max_acceleration,
                                                                 "acceleration"),
                                   (b, lim.max_braking, "braking")):
                exprs.append(val / cap)
                lo.append(-np.inf)
                hi.append(1.0)
                names.append(f"{n} {what} within the machine's limit")
            exprs.append(ends[n])
            lo.append(-np.inf)
            hi.append(site.cycle_time)
            names.append(f"{n} reaches its target by the cycle time")
        else:
            t0, v, a, b = lay.fixed.timing[n]
            starts[n] = t0
            ends[n] = trapezoid(t0, d, v, a, b).end_time if d > 0 else t0
    for r in site.rules:
        ref = ends[r.other] if r.after_end else starts[r.other]
        e = starts[r.link] - ref - r.delay
        if isinstance(e, ca.MX):
            exprs.append(e)
            lo.append(0.0)
            hi.append(np.inf)
            names.append(f"{r.link} starts after {r.other} {'ends' if r.after_end else 'starts'}")
    return exprs, lo, hi, names


def violation(g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray, scale: np.ndarray) -> float:
    """Sum of the constraint violations, each relative to its scale."""
    return float(np.sum((np.maximum(g - ubg, 0) + np.maximum(lbg - g, 0)) / scale))


FEASIBILITY_TOL = 1e-3  # summed scaled violation still counted as feasible
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# A start also ends when its best point has stopped improving: no gain of more than
# STALL_PEAK_REL of the peak, or of STALL_VIOLATION in a summed scaled violation (the
# margins' or all), over STALL_ITERATIONS IPOPT iterations in a row.
STALL_ITERATIONS = 8
STALL_PEAK_REL = 1e-3
STALL_VIOLATION = 1e-3
STALLED = "Stalled"  # the start's status when the stall rule ended it


class _Incumbent:
    """The best point any simulation has seen: IPOPT returns its last iterate, which after
    an iteration limit may be worse than one it passed. Feasible first, then the lowest
    peak; between infeasible points the safety margins rank first (the peak within what
    the rope and anchor allow: model.judge.SAFETY_CRITERIA), then the summed violation, so
    an infeasible answer never trades a margin for the slide or a wheel's load."""

    def __init__(self, analytic: ca.Function, lbg: np.ndarray, ubg: np.ndarray,
                 scale: np.ndarray) -> None:
        self.analytic, self.lbg, self.ubg, self.scale = analytic, lbg, ubg, scale
        self.best: tuple[tuple, np.ndarray, np.ndarray] | None = None
        self.gains = 0  # how often the best point improved by more than the stall rule's
        self._mark: tuple | None = None  # the score at the last such gain

    def score(self, z: np.ndarray, run: Run) -> tuple[tuple, np.ndarray]:
        m = run.measures
        g = np.concatenate([[m["peak_kN"], m["slide_mm"], m["min_wheel_load_kN"]],
                            np.asarray(self.analytic(z)).ravel()])
        v = violation(g, self.lbg, self.ubg, self.scale)
        if v <= FEASIBILITY_TOL:
            return (False, 0.0, 0.0, m["peak_kN"]), g
        safety = violation(g[:1], self.lbg[:1], self.ubg[:1], self.scale[:1])  # the margins
        return (True, safety, v, m["peak_kN"]), g

    def __call__(self, z: np.ndarray, run: Run) -> None:
        sc, g = self.score(z, run)
        if self.best is None or sc < self.best[0]:
            self.best = (sc, z.copy(), g)
            if self._mark is None or _gain(self._mark, sc):
                self._mark = sc
                self.gains += 1
            elif _gain(sc, self._mark):
                # Better in the ranking's first entries, but worse by more than a tolerance
                # in a later one than the mark (e.g. margins a little better, the summed
                # violation much worse): measure the next gains from here, counting none.
                self._mark = sc


def _gain(old: tuple, new: tuple) -> bool:
    """Whether score ``new`` beats ``old`` by more than the stall rule's tolerances: it is
    feasible where ``old`` was not, or in the first of (margins' violation, violation,
    peak) that differs by more than its tolerance it is the lower."""
    if old[0] != new[0]:
        return new[0] < old[0]
    tol = (STALL_VIOLATION, STALL_VIOLATION, STALL_PEAK_REL * abs(old[3]))
    for a, b, t in zip(old[1:], new[1:], tol, strict=True):
        if abs(a - b) > t:
            return b < a
    return False


class _StallWatch(ca.Callback):
    """IPOPT's iteration callback: ends the solve (``stalled``) once the incumbent has
    had no gain (``_Incumbent.gains``) for ``STALL_ITERATIONS`` iterations in a row.

    IPOPT also calls it on entering and leaving its restoration phase, at the same
    iterate: a call at the iterate of the one before does not count. CasADi swallows an
    exception raised here (IPOPT then just stops), so a Ctrl-C that lands here is kept
    in ``interrupted`` for the NLP to raise after the solve. A start stopped at the
    iterate where IPOPT would have converged is reported Stalled, not converged."""

    def __init__(self, incumbent: _Incumbent, nx: int, ng: int) -> None:
        ca.Callback.__init__(self)
        self.incumbent, self.nx, self.ng = incumbent, nx, ng
        self.stalled = False
        self.interrupted = False
        self._gains, self._since = -1, 0
        self._x: np.ndarray | None = None
        self.construct("stall_watch", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = {"x": self.nx, "f": 1, "g": self.ng, "lam_x": self.nx, "lam_g": self.ng,
             "lam_p": 0}[ca.nlpsol_out(i)]
        return ca.Sparsity.dense(n, 1)

    def eval(self, arg: list) -> list:
        try:
            x = np.asarray(arg[0], dtype=float).ravel()
            if self.incumbent.gains != self._gains:
                self._gains, self._since = self.incumbent.gains, 0
            elif self._x is None or not np.array_equal(x, self._x):
                self._since += 1
            self._x = x
            self.stalled = self._since >= STALL_ITERATIONS
        except KeyboardInterrupt:
            self.interrupted = True
        # non-zero: IPOPT stops (User_Requested_Stop)
        return [1 if self.stalled or self.interrupted else 0]


@dataclass
class Optimum:
    """Result of ``optimize``."""

    candidate: Candidate
    measures: dict[str, float]
    baseline_measures: dict[str, float]
    success: bool  # every requirement holds at the point returned
    status: str  # IPOPT's return status per start, or STALLED (the stall rule ended it)
    iterations: int
    wall_time_s: float
    simulations: int
    gradients: int
    active: list[str]
    peak_limit_kN: float
    plan: MotionPlan
    baseline_plan: MotionPlan
    mode: str
    z: np.ndarray
    names: tuple[str, ...]
    extra: dict[str, Any] = field(default_factory=dict)
    converged: bool = False  # some start met IPOPT's optimality tolerance


def peak_limit_kN(site: Site, sin_to_stem: float = 1.0) -> tuple[float, str]:
    """Largest peak tension the margins allow [kN], and which margin sets it (the anchor's
    for a pull at the angle whose sine to the stem is ``sin_to_stem``; 1: the worst)."""
    req = site.requirements
    rope = site.params["rope_breaking_force_kN"] / req.rope_safety_factor
    anchor = anchor_tree.capacity_kN(site.params.values) / (req.anchor_safety_factor
                                                            * sin_to_stem)
    return (rope, "rope") if rope <= anchor else (anchor, "anchor")


def site_horizon(site: Site) -> Horizon:
    """What the optimiser judges for ``site``: the site's horizon (``Site.horizon``, the
    one every command judges), its legs the cycle time: one operation and the settling
    time after it (what a stop does after the cycle counts too), or the site's ``[task]
    cycles`` there and back, each leg the cycle time and ``pause_s`` at rest, and the
    settling after the last."""
    h = site.horizon
    if h.cycles is None:
        return Horizon(site.cycle_time + h.settle_s)
    return Horizon.of_cycles(h.cycles, site.cycle_time, h.pause_s, h.settle_s)


def site_evaluator(site: Site) -> Evaluator:
    """The optimiser's evaluator for ``site``: the parked baseline pose, the site's
    horizon (``site_horizon``)."""
    return Evaluator(site.params, site.links, site_horizon(site),
                     parked_inputs(site.baseline), dt=site.time_step)


def check_statics(site: Site, ev: Evaluator) -> tuple[float, np.ndarray]:
    """The peak can never fall below what holds the machine: refuse a hopeless site.

    Returns the static rope need [kN] and the wheel loads at rest in the task's end pose
    [kN] (``end_pose_wheel_loads``).
    """
    req = site.requirements
    need = static_need(ev.model, site.params, ev.u0) / 1e3
    floor = max(need, site.pretension_range_kN[0])
    limit, which = peak_limit_kN(site)
    if floor > limit:
        p = site.params
        achievable_r = p["rope_breaking_force_kN"] / floor
        achievable_a = anchor_tree.capacity_kN(p.values) / floor
        diag = {
            "static_rope_tension_kN": need,
            "lowest_possible_peak_kN": floor,
            "peak_allowed_kN": limit,
            "limited_by": which,
            "best_rope_safety_factor": achievable_r,
            "best_anchor_safety_factor": achievable_a,
            "anchor_capacity_needed_kN": req.anchor_safety_factor * floor,
            "rope_breaking_force_needed_kN": req.rope_safety_factor * floor,
        }
        if which == "anchor":
            msg = (f"anchor margin at best {achievable_a:.2f} < {req.anchor_safety_factor:g}: "
                   f"holding the machine on this slope takes at least {floor:.1f} kN in the "
                   f"rope whatever the pre-tension or timing, so an anchor resisting at least "
                   f"{req.anchor_safety_factor * floor:.1f} kN (this one: "
                   f"{anchor_tree.capacity_kN(p.values):.3g} kN), or a second anchor, is "
                   "needed")
        else:
            msg = (f"rope margin at best {achievable_r:.2f} < {req.rope_safety_factor:g}: a "
                   f"rope with a breaking force of at least "
                   f"{req.rope_safety_factor * floor:.1f} kN is needed")
        raise InfeasibleSiteError(msg, diag)
    loads = end_pose_wheel_loads(site, ev)
    if not req.allow_wheel_lift_off and loads.min() < req.min_wheel_load_kN:
        k = int(np.argmin(loads))
        pose = ", ".join(f"{n} {site.links[n].end / LINK_BY_NAME[n].to_si:g} "
                         f"{LINK_BY_NAME[n].unit}" for n in LINK_NAMES)
        raise InfeasibleSiteError(
            f"in the task's end pose ({pose}) wheel {k + 1} carries {loads[k]:.1f} kN at "
            f"rest (< {req.min_wheel_load_kN:g} kN): no timing keeps every wheel loaded; "
            "accept lift-off (allow_wheel_lift_off = true) or change the task",
            {"end_pose_wheel_loads_kN": loads.tolist(), "limited_by": "wheel lift-off"})
    return need, loads


def end_pose_wheel_loads(site: Site, ev: Evaluator) -> np.ndarray:
    """Wheel loads [kN] at rest with the crane in the task's end pose (negative: lifted)."""
    u = np.array([site.links[n].end for n in LINK_NAMES] + [0.0] * 8)
    return static_wheel_loads(ev.model, ev.params, u) / 1e3


@dataclass
class _Problem:
    """What both starts share: the evaluator, the decision layout, the constraints' bounds
    and scales, and the baseline's figures (``_problem``)."""

    site: Site
    mode: str
    ev: Evaluator
    lay: Layout
    need: float
    end_loads: np.ndarray
    base_run: Run
    sin_stem: float
    limit: float
    lbg: np.ndarray
    ubg: np.ndarray
    scale: np.ndarray
    g_names: list[str]
    z: ca.MX
    extra_g: list


def _problem(site: Site, mode: str) -> _Problem:
    req = site.requirements
    ev = site_evaluator(site)
    need, end_loads = check_statics(site, ev)
    lay = layout(site, mode)
    base_run = ev.run(lay.fixed)
    sin_stem = _max_sin_to_stem(ev, base_run)
    limit, _ = peak_limit_kN(site, sin_stem)
    z = ca.MX.sym("z", len(lay.names))
    extra_g, extra_lo, extra_hi, extra_names = _analytic_constraints(site, lay, z)
    wheel_lo = -np.inf if req.allow_wheel_lift_off else req.min_wheel_load_kN
    lbg = np.array([-np.inf, -req.slide_tolerance_mm, wheel_lo, *extra_lo], dtype=float)
    ubg = np.array([limit, req.slide_tolerance_mm, np.inf, *extra_hi], dtype=float)
    g_names = ["peak within the margins", "slide within the tolerance",
               "every wheel loaded", *extra_names]
    # Violations are compared in units that mean the same to every requirement: the peak
    # allowed, the slide tolerance, the mean wheel load at rest, the bound (at least 1).
    wheel_mean = float(np.mean(ev.tyre_loads_kN(base_run.init.x0)))
    scale = np.array([limit, req.slide_tolerance_mm, wheel_mean,
                      *np.maximum(1.0, np.abs(np.where(np.isfinite(extra_hi), extra_hi,
                                                       extra_lo)))])
    return _Problem(site, mode, ev, lay, need, end_loads, base_run, sin_stem, limit, lbg,
                    ubg, scale, g_names, z, extra_g)


@dataclass
class _StartResult:
    """One start's outcome: the best point its simulations saw, IPOPT's report."""

    best: tuple[tuple, np.ndarray, np.ndarray] | None
    statuses: list[str]
    iterations: int
    simulations: int
    gradients: int


def _after(progress: Any, done: int) -> Any:
    """``progress`` counting on from ``done`` simulations (None stays None)."""
    if progress is None:
        return None
    return lambda n, measures: progress(done + n, measures)


def _solve_start(pb: _Problem, which: int, max_iter: int, progress: Any = None
                 ) -> _StartResult:
    """Start ``which`` (0: the baseline; 1: the gentle start at the screened pre-tension)
    solved by IPOPT up to ``max_iter`` iterations, or until it stalls (``_StallWatch``)."""
    lay = pb.lay
    counter = {"simulations": 0, "gradients": 0}
    incumbent = _Incumbent(ca.Function("analytic", [pb.z], [ca.vertcat(*pb.extra_g)]),
                           pb.lbg, pb.ubg, pb.scale)
    sim = SimulationCallback(pb.ev, lay, counter, progress, incumbent)
    y = sim(pb.z)
    g = ca.vertcat(y[0], y[1], y[2], *pb.extra_g)
    watch = _StallWatch(incumbent, len(lay.names), g.numel())
    opts = {
        "iteration_callback": watch,
        "ipopt.hessian_approximation": "limited-memory",
        "ipopt.max_iter": max_iter,
        "ipopt.tol": 1e-3,
        "ipopt.acceptable_tol": 1e-2,
        "ipopt.acceptable_iter": 3,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "error_on_fail": False,
    }
    solver = ca.nlpsol("anchorsim", "ipopt", {"x": pb.z, "f": y[0], "g": g}, opts)
    x0 = lay.start if which == 0 else screened_start(pb.site, lay, sim, incumbent,
                                                     (pb.need, pb.limit))
    solver(x0=x0, lbx=lay.lower, ubx=lay.upper, lbg=pb.lbg, ubg=pb.ubg)
    if sim.interrupted or watch.interrupted:  # Ctrl-C inside IPOPT: stop here, not
        raise KeyboardInterrupt                # after the next start
    stats = solver.stats()
    status = STALLED if watch.stalled else str(stats["return_status"])
    return _StartResult(incumbent.best, [status],
                        int(stats["iter_count"]), counter["simulations"],
                        counter["gradients"])


def optimize_site(site: Site, mode: str = "both", max_iter: int = 30,
                  progress: Any = None, workers: int = 1) -> Optimum:
    """Solve the NLP for ``site`` (see module docstring).

    ``progress(n, measures)`` is called after each new simulation (``n`` counts both
    starts'). ``workers`` = 2 solves the second start in a second process while this one
    solves the first (when memory holds both); the answer is the one the starts in turn
    give. Raises
    ``InfeasibleSiteError`` when statics alone rule the requirements out.
    """
    t_start = time.perf_counter()
    pb = _problem(site, mode)
    lay = pb.lay
    # Multi-start (the problem is not convex): the baseline, and for timing a gentle start
    # spreading every move over the cycle at the screened pre-tension that violates least.
    # The answer is the best point any simulation saw (feasible first, then the lowest
    # peak; between equals the first start's). (A feasibility-only IPOPT phase from the
    # least violating point was tried on the paper-fit baseline: 30 more iterations, no
    # better point.)
    n_starts = 2 if lay.free_timing else 1
    # Side by side when asked and when memory holds both (else one after the other: the
    # same answer, later).
    side_by_side = n_starts == 2 and workers >= 2 and fits_twice(pb.ev.n, pb.ev.integ)
    if side_by_side:
        results = _parallel_starts(pb, max_iter, progress)
    else:
        results = []
        for which in range(n_starts):
            done = sum(r.simulations for r in results)
            results.append(_solve_start(pb, which, max_iter, _after(progress, done)))
    best = None
    for r in results:
        if r.best is not None and (best is None or r.best[0] < best[0]):
            best = r.best
    assert best is not None
    (infeasible, *_), z_opt, gv = best
    feasible = not infeasible
    cand = candidate(lay, z_opt)
    run = pb.ev.run(cand)
    active = [n for n, v, lo_, hi_ in zip(pb.g_names, gv, pb.lbg, pb.ubg, strict=True)
              if abs(v - lo_) < 1e-3 * max(1, abs(lo_)) or abs(v - hi_) < 1e-3 * max(1, abs(hi_))]
    span = lay.upper - lay.lower
    active += [f"{n} at its {'lower' if abs(v - lo_) <= abs(v - hi_) else 'upper'} bound"
               for n, v, lo_, hi_, s in zip(lay.names, z_opt, lay.lower, lay.upper, span,
                                            strict=True)
               if min(abs(v - lo_), abs(v - hi_)) < 1e-4 * s]
    statuses = [st for r in results for st in r.statuses]
    return Optimum(
        candidate=cand, measures=run.measures, baseline_measures=pb.base_run.measures,
        success=feasible, status=", ".join(statuses),
        converged=any(st in CONVERGED for st in statuses),
        iterations=sum(r.iterations for r in results),
        wall_time_s=time.perf_counter() - t_start,
        simulations=sum(r.simulations for r in results),
        gradients=sum(r.gradients for r in results), active=active,
        peak_limit_kN=pb.limit, plan=export_plan(site, cand),
        baseline_plan=export_plan(site, lay.fixed), mode=mode, z=z_opt,
        names=lay.names, extra={"feasible": feasible, "sin_to_stem_max": pb.sin_stem,
                                "starts": n_starts, "parallel_starts": side_by_side,
                                "end_pose_min_wheel_load_kN": float(pb.end_loads.min())},
    )


def second_start_main() -> None:
    """The second start, in its own process (``python -m anchorsim.optimize.second_start``,
    from ``_parallel_starts``): its arguments are a pickle on stdin, its progress and its
    result (or its exception) pickles on stdout. A terminal's Ctrl-C is the parent's to
    handle (it ends this process); this process ends with its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Messages go to the parent through the original stdout; anything else that writes
    # there (a library's print, at C level too) goes to stderr instead.
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    site, mode, max_iter, parent_pid = pickle.load(sys.stdin.buffer)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()

    def send(msg: tuple) -> None:
        pickle.dump(msg, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()

    try:
        pb = _problem(site, mode)
        send(("result", _solve_start(pb, 1, max_iter,
                                     lambda n, measures: send(("progress", n, measures)))))
    except BaseException as exc:  # all of it goes to the parent
        try:
            pickle.dumps(exc)
        except Exception:
            exc = RuntimeError(f"{type(exc).__name__}: {exc}")
        send(("error", exc))


def _parallel_starts(pb: _Problem, max_iter: int, progress: Any) -> list[_StartResult]:
    """The first start here, the second in a child process at the same time (a new
    interpreter, not ``multiprocessing``: it works from daemonic processes, such as the
    web page's jobs, and from scripts without a ``__main__`` guard). A child that cannot
    start or dies without a result (killed, crashed, an interpreter that cannot import
    anchorsim) costs time, not the answer: the second start then runs here, after the
    first, with a warning."""
    # Its own process group: ended as a whole (a compiler it runs too), and a terminal's
    # Ctrl-C reaches only this process, which ends it.
    proc = subprocess.Popen([sys.executable, "-m", "anchorsim.optimize.second_start"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            start_new_session=True)
    messages: Queue = Queue()

    def read() -> None:
        try:
            while True:
                messages.put(pickle.load(proc.stdout))
        except (EOFError, OSError, pickle.UnpicklingError):
            messages.put(("gone",))

    count = {"own": 0, "child": 0}
    ended: list[tuple] = []

    def handle(msg: tuple) -> None:
        if msg[0] == "progress":
            count["child"] = msg[1]
            if progress is not None:
                progress(count["own"] + count["child"], msg[2])
        else:
            ended.append(msg)

    def drain() -> None:
        while not ended:
            try:
                handle(messages.get_nowait())
            except Empty:
                return

    def own(n: int, measures: dict) -> None:
        drain()  # the other start's news first: each report counts one simulation more
        count["own"] = n
        if progress is not None:
            progress(count["own"] + count["child"], measures)

    try:
        try:
            pickle.dump((pb.site, pb.mode, max_iter, os.getpid()), proc.stdin)
            proc.stdin.close()
        except OSError:  # the child is gone already; its exit says why below
            ended.append(("gone",))
        threading.Thread(target=read, daemon=True).start()
        first = _solve_start(pb, 0, max_iter, own)
        while not ended:
            handle(messages.get())
    finally:
        _end_group(proc)
        proc.stdout.close()
    kind, *payload = ended[0]
    if kind == "error":
        raise payload[0]
    if kind == "gone":
        log.warning("the optimiser's second start ended in its own process without a "
                    "result (exit code %s); solving it here, after the first",
                    proc.returncode)
        second = _solve_start(pb, 1, max_iter,
                              _after(progress, count["own"] + count["child"]))
        second.simulations += count["child"]  # the lost process's simulations ran too
        return [first, second]
    return [first, payload[0]]


def _end_group(proc: subprocess.Popen) -> None:
    """End ``proc`` if it still runs, and whatever it started (SIGTERM, SIGKILL after 1 s:
    a compiler it runs would outlive it)."""
    if proc.poll() is not None:
        return
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(1.0)
            break
        except subprocess.TimeoutExpired:
            continue
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)  # the group's others, while it exists


def _max_sin_to_stem(ev: Evaluator, run: Run) -> float:
    """The pull's largest share perpendicular to the anchor's stem over the run."""
    i = ev.model.output_names.index("rope_angle_to_stem_rad")
    return float(np.abs(np.sin(run.Y[:, i])).max())


def export_plan(site: Site, cand: Candidate) -> MotionPlan:
    """The candidate as a Ruckig plan: the same limits give Ruckig the same phases."""
    links = {}
    for n in LINK_NAMES:
        lim = site.links[n]
        t0, v, a, b = cand.timing[n]
        links[n] = LinkMotion(start_time=float(t0), start=lim.start, end=lim.end,
                              max_speed=float(v), max_acceleration=float(a),
                              max_braking=float(b))
    plan = MotionPlan(links=links, name="optimum",
                      description="pre-tension and link timing optimised by anchorsim")
    return MotionPlan(links=links, duration=max(site.cycle_time, plan.moves_end_time),
                      name="optimum", description=plan.description)


__all__ = ["InfeasibleSiteError", "Optimum", "export_plan", "layout", "optimize_site"]
