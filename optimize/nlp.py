"""The nonlinear program: pre-tension and link timing for the lowest peak rope tension.

Decision variables (numbers of order 1-10 for IPOPT): the pre-tension [kN] and, per
moving link, its start time and the durations of its acceleration, steady and braking
phases [s]; the speed, acceleration and braking limits follow and must stay within the
machine's. Objective: the peak rope tension over the
operation as a smooth maximum (log-sum-exp, sharpness ``BETA_KN``; its gap to the true
maximum is reported). Constraints: the peak below what the rope and anchor margins allow
(eqn. 17-18), the harvester's movement along the slope within the tolerance, every wheel
loaded (a smooth minimum of the wheel loads, negative once one lifts off), every link at
its target by the cycle time, and the ordering rules; judged over the cycle time and a
settling time after it. IPOPT with exact gradients (``evaluate.py``) and a limited-memory
Hessian, from two starts; the answer is the best point any simulation saw.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from anchorsim.model import anchor_tree
from anchorsim.model.simulation import parked_inputs
from anchorsim.model.statics import static_need
from anchorsim.trajectories import LINK_BY_NAME, LINK_NAMES, LinkMotion, MotionPlan

from .evaluate import Candidate, Evaluator, Run
from .profiles import trapezoid
from .site import Site


class InfeasibleSiteError(RuntimeError):
    """No pre-tension and timing meets the requirements; the message says why."""

    def __init__(self, message: str, diagnosis: dict[str, Any]) -> None:
        super().__init__(message)
        self.diagnosis = diagnosis


@dataclass(frozen=True)
class Layout:
    """Which variables are free, their bounds and start values (boundary units)."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    start: np.ndarray
    moving: tuple[str, ...]
    free_pretension: bool
    free_timing: bool
    fixed: Candidate
    distances: dict[str, float] = field(default_factory=dict)


def layout(site: Site, mode: str) -> Layout:
    """Decision variables for ``mode`` = 'both', 'pretension' or 'timing'.

    Timing is parametrised by each move's start time and phase durations (acceleration,
    steady, braking): the cycle time is then a linear constraint, and the speed and
    acceleration limits Ruckig needs follow in closed form (``limits_from_phases``).
    """
    base = site.baseline
    pre = site.params["pretension_kN"]
    lo_s, hi_s = site.pretension_range_kN
    names, lower, upper, start = [], [], [], []
    free_s = mode in ("both", "pretension")
    free_t = mode in ("both", "timing")
    if free_s:
        names.append("pretension_kN")
        lower.append(lo_s)
        upper.append(hi_s)
        start.append(min(max(pre, lo_s), hi_s))
    moving = tuple(n for n in LINK_NAMES if site.links[n].end != site.links[n].start)
    timing = {}
    for n in LINK_NAMES:
        lim, m = site.links[n], base.links[n]
        t = (m.start_time, min(m.max_speed, lim.max_speed),
             min(m.max_acceleration, lim.max_acceleration), min(m.max_braking, lim.max_braking))
        timing[n] = t
        if free_t and n in moving:
            tr = trapezoid(t[0], abs(lim.end - lim.start), *t[1:])
            names += [f"{n}.start_time_s", f"{n}.acceleration_s", f"{n}.steady_s",
                      f"{n}.braking_s"]
            lower += [0.0, 0.05, 0.0, 0.05]
            upper += [site.cycle_time] * 4
            start += [tr.start_time, tr.acceleration_time, tr.steady_time, tr.braking_time]
    return Layout(tuple(names), np.array(lower), np.array(upper), np.array(start), moving,
                  free_s, free_t, Candidate(pre * 1e3, timing),
                  {n: abs(site.links[n].end - site.links[n].start) for n in LINK_NAMES})


def limits_from_phases(distance: float, ta, tc, tb):
    """Speed, acceleration and braking of the trapezoid with these phases (Ruckig, given
    exactly these limits, returns exactly these phases)."""
    s = ta / 2 + tc + tb / 2
    v = distance / s
    return v, v / ta, v / tb


def _limits_jacobian(distance: float, ta: float, tc: float, tb: float) -> np.ndarray:
    """d(t0, v, a, b) / d(t0, T_a, T_c, T_b)."""
    s = ta / 2 + tc + tb / 2
    d = distance
    return np.array([
        [1.0, 0.0, 0.0, 0.0],
        [0.0, -d / (2 * s**2), -d / s**2, -d / (2 * s**2)],
        [0.0, -d / (s * ta**2) - d / (2 * s**2 * ta), -d / (s**2 * ta), -d / (2 * s**2 * ta)],
        [0.0, -d / (2 * s**2 * tb), -d / (s**2 * tb), -d / (s * tb**2) - d / (2 * s**2 * tb)],
    ])


def gentle_start(site: Site, lay: Layout) -> np.ndarray:
    """A second start: every moving link from t = 0, spread over 95 % of the cycle time as
    a triangle (the smallest acceleration that gets there); the baseline pre-tension."""
    z = lay.start.copy()
    i = 1 if lay.free_pretension else 0
    if not lay.free_timing:
        return z
    half = 0.95 * site.cycle_time / 2
    for _ in lay.moving:
        z[i : i + 4] = [0.0, half, 0.0, half]
        i += 4
    return np.clip(z, lay.lower, lay.upper)


def screened_start(site: Site, lay: Layout, sim: _Simulation, incumbent: _Incumbent,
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


def candidate(lay: Layout, z: np.ndarray) -> Candidate:
    """Decision vector -> candidate (SI)."""
    z = np.asarray(z, dtype=float).ravel()
    i = 0
    pre = lay.fixed.pretension
    if lay.free_pretension:
        pre = z[0] * 1e3
        i = 1
    timing = dict(lay.fixed.timing)
    if lay.free_timing:
        for n in lay.moving:
            d = abs(lay_distance(lay, n))
            timing[n] = (z[i], *limits_from_phases(d, z[i + 1], z[i + 2], z[i + 3]))
            i += 4
    return Candidate(pre, timing)


def lay_distance(lay: Layout, name: str) -> float:
    """Length of a link's move [rad or m] (kept with the layout's fixed candidate)."""
    return lay.distances[name]


class _Simulation(ca.Callback):
    """[peak_kN, slide_mm, min_wheel_load_kN] of z, with an exact Jacobian."""

    def __init__(self, ev: Evaluator, lay: Layout, counter: dict[str, int],
                 progress: Any = None, observer: Any = None) -> None:
        ca.Callback.__init__(self)
        self.ev, self.lay, self.counter, self.progress = ev, lay, counter, progress
        self.observer = observer
        self._cache: tuple[np.ndarray, Run] | None = None
        self.construct("simulation", {"enable_fd": False})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(len(self.lay.names), 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(3, 1)

    def run(self, z: np.ndarray) -> Run:
        z = np.asarray(z, dtype=float).ravel()
        if self._cache is None or not np.array_equal(self._cache[0], z):
            self.counter["simulations"] += 1
            self._cache = (z.copy(), self.ev.run(candidate(self.lay, z)))
            if self.observer is not None:
                self.observer(z, self._cache[1])
            if self.progress is not None:
                self.progress(self.counter["simulations"], self._cache[1].measures)
        return self._cache[1]

    def eval(self, arg: list) -> list:
        m = self.run(arg[0]).measures
        return [ca.DM([m["peak_kN"], m["slide_mm"], m["min_wheel_load_kN"]])]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        self._jac = _SimulationJacobian(name, self)
        return self._jac


class _SimulationJacobian(ca.Callback):
    def __init__(self, name: str, sim: _Simulation) -> None:
        ca.Callback.__init__(self)
        self.sim = sim
        self._cache: tuple[np.ndarray, np.ndarray] | None = None
        self.construct(name, {})

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(len(self.sim.lay.names), 1) if i == 0 else ca.Sparsity(3, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(3, len(self.sim.lay.names))

    def eval(self, arg: list) -> list:
        z = np.asarray(arg[0], dtype=float).ravel()
        # IPOPT asks for the objective's gradient and the constraints' Jacobian at the same
        # point; both come from this one Jacobian: compute it once per point.
        if self._cache is None or not np.array_equal(self._cache[0], z):
            self._cache = (z.copy(), self._jacobian(z))
        return [ca.DM(self._cache[1])]

    def _jacobian(self, z: np.ndarray) -> np.ndarray:
        lay, ev = self.sim.lay, self.sim.ev
        run = self.sim.run(z)
        cand = candidate(lay, z)
        jac = np.zeros((3, len(lay.names)))
        self.sim.counter["gradients"] += 1
        g_s, g_p = ev.gradients(cand, run, with_pretension=lay.free_pretension)
        c = 0
        if lay.free_pretension:
            jac[:, 0] = g_s * 1e3  # per kN
            c = 1
        if lay.free_timing:
            for n in lay.moving:
                i = LINK_NAMES.index(n) * 6
                dpz = _limits_jacobian(lay.distances[n], *z[c + 1 : c + 4])
                jac[:, c : c + 4] = g_p[:, i : i + 4] @ dpz
                c += 4
        return jac


def _analytic_constraints(site: Site, lay: Layout, z: ca.MX) -> tuple[list, list, list, list]:
    """Cycle time (linear in the phases), machine limits and ordering rules, as MX of z."""
    exprs, lo, hi, names = [], [], [], []
    starts, ends = {}, {}
    i = 1 if lay.free_pretension else 0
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


@dataclass
class Optimum:
    """Result of ``optimize``."""

    candidate: Candidate
    measures: dict[str, float]
    baseline_measures: dict[str, float]
    success: bool  # every requirement holds at the point returned
    status: str  # IPOPT's return status, per start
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


def site_evaluator(site: Site) -> Evaluator:
    """The optimiser's evaluator for ``site``: the parked baseline pose, and a horizon that
    runs past the cycle time (what a stop does after it counts too)."""
    return Evaluator(site.params, site.links, site.cycle_time + site.settle_time,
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
    """Wheel loads [kN] at rest with the crane in the task's end pose."""
    return _static_wheel_loads(ev, np.array([site.links[n].end for n in LINK_NAMES] + [0.0] * 8))


def _static_wheel_loads(ev: Evaluator, u: np.ndarray) -> np.ndarray:
    """Wheel loads [kN] of the machine at rest in pose ``u`` (no slip)."""
    from anchorsim.model.statics import initial_state

    # Friction high enough that nothing slips: only the normal loads matter here.
    p = ev.params.replace(wheel_friction=2.0)
    init = initial_state(ev.model, p, u)
    y = np.asarray(ev.model.outputs(init.x0, u, init.p)).ravel()
    idx = [ev.model.output_names.index(f"wheel{k + 1}_load_N") for k in range(6)]
    # A lifted wheel: report how far it would have to be pulled down, as a negative load.
    return np.minimum(y[idx] / 1e3, ev.tyre_loads_kN(init.x0))


def optimize_site(site: Site, mode: str = "both", max_iter: int = 30,
                  progress: Any = None) -> Optimum:
    """Solve the NLP for ``site`` (see module docstring).

    ``progress(n, measures)`` is called after each new simulation. Raises
    ``InfeasibleSiteError`` when statics alone rule the requirements out.
    """
    req = site.requirements
    t_start = time.perf_counter()
    ev = site_evaluator(site)
    need, end_loads = check_statics(site, ev)
    lay = layout(site, mode)
    counter = {"simulations": 0, "gradients": 0}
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
    incumbent = _Incumbent(ca.Function("analytic", [z], [ca.vertcat(*extra_g)]), lbg, ubg,
                           scale)
    sim = _Simulation(ev, lay, counter, progress, incumbent)
    y = sim(z)
    g = ca.vertcat(y[0], y[1], y[2], *extra_g)
    opts = {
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
    lowest_peak = ca.nlpsol("anchorsim", "ipopt", {"x": z, "f": y[0], "g": g}, opts)
    iterations = 0
    statuses: list[str] = []

    def solve(solver: ca.Function, x0: np.ndarray) -> None:
        nonlocal iterations
        solver(x0=x0, lbx=lay.lower, ubx=lay.upper, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        iterations += int(stats["iter_count"])
        statuses.append(str(stats["return_status"]))

    # Multi-start (the problem is not convex): the baseline, and for timing a gentle start
    # spreading every move over the cycle at the screened pre-tension that violates least.
    # The answer is the best point any simulation saw (feasible first, then the lowest
    # peak). (A feasibility-only IPOPT phase from the least violating point was tried on
    # the paper-fit baseline: 30 more iterations, no better point.)
    starts = [lay.start]
    if lay.free_timing:
        starts.append(screened_start(site, lay, sim, incumbent, (need, limit)))
    for x0 in starts:
        solve(lowest_peak, x0)
    (infeasible, *_), z_opt, gv = incumbent.best
    feasible = not infeasible
    cand = candidate(lay, z_opt)
    run = sim.run(z_opt)
    active = [n for n, v, lo_, hi_ in zip(g_names, gv, lbg, ubg, strict=True)
              if abs(v - lo_) < 1e-3 * max(1, abs(lo_)) or abs(v - hi_) < 1e-3 * max(1, abs(hi_))]
    span = lay.upper - lay.lower
    active += [f"{n} at its {'lower' if abs(v - lo_) <= abs(v - hi_) else 'upper'} bound"
               for n, v, lo_, hi_, s in zip(lay.names, z_opt, lay.lower, lay.upper, span,
                                            strict=True)
               if min(abs(v - lo_), abs(v - hi_)) < 1e-4 * s]
    return Optimum(
        candidate=cand, measures=run.measures, baseline_measures=base_run.measures,
        success=feasible, status=", ".join(statuses),
        converged=any(st in CONVERGED for st in statuses),
        iterations=iterations, wall_time_s=time.perf_counter() - t_start,
        simulations=counter["simulations"], gradients=counter["gradients"], active=active,
        peak_limit_kN=limit, plan=export_plan(site, cand),
        baseline_plan=export_plan(site, lay.fixed), mode=mode, z=z_opt,
        names=lay.names, extra={"feasible": feasible, "sin_to_stem_max": sin_stem,
                                "starts": len(starts),
                                "end_pose_min_wheel_load_kN": float(end_loads.min())},
    )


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
