"""The initial state: static equilibrium of the parked harvester (MODEL.md §9, §11).

How the friction is loaded (reconstructed, documented in docs/model.md):

1. The harvester is parked with its brakes on and the crane in its starting pose; the
   winch takes in rope until the load pin reads the pre-tension ``S_r0``. The weight
   component along the slope that the rope does not carry loads the tyres' tangential
   springs elastically from the unloaded state (no slip), shared among the wheels by
   stiffness and geometry.
2. A wheel whose whole tangential force (along x and z together) this asks more of than
   its friction limit ``mu N`` slides, in the direction of that trial force, until its
   force is at the limit; the others take more, and the winch goes on until the pin reads
   ``S_r0`` again: the rope's rest length is solved with the pose, so the parked tension
   is ``S_r0`` however many wheels slide.
3. If every wheel must slide, no rest state holds the machine at ``S_r0``: it slides down
   until the rope (at the rest length of step 1) holds it; the rope tension is then the
   static minimum ``M g (sin a - mu cos a)`` (adjusted for the rope's angle and the
   friction circles' lateral shares), above ``S_r0`` (``friction_saturated``).

Coordinates are reported relative to this state.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

from .build_cache import cached_build
from .coordinates import INDEX, NZ
from .harvester import HarvesterModel
from .parameters import ParameterError, ParameterSet


class EquilibriumError(RuntimeError):
    """No static equilibrium was found (e.g. the machine tips over or lifts every wheel).

    ``last``: where Newton's method stopped (``_newton``), for a caller that can tell why."""

    last: np.ndarray | None = None


class NoRestStateError(ParameterError):
    """The parked machine has no rest state near its parked pose: every wheel slides and
    the static solve finds no pose where friction and rope hold it (bad input, exit 2)."""


@dataclass(frozen=True)
class InitialState:
    """The static equilibrium the simulation starts from.

    Attributes
    ----------
    x0 : numpy.ndarray
        State ``[q; q'; slip; payout]`` (q' = 0, payout 0), coordinates from the unloaded
        configuration.
    p : numpy.ndarray
        Full parameter vector (SI) including the rope rest length.
    rope_rest_length : float
        Unstretched rope length [m] set by the winch at the pre-tension.
    rope_tension : float
        Rope tension at the initial state [N].
    friction_saturated : bool
        True when every wheel is at its friction limit: the pre-tension is below what
        statics requires and the harvester has slid until the rope holds it (step 2).
    slide : float
        How far the body c.g. moved down the slope in step 2 [m] (0 if no wheel slipped).
    friction_use : numpy.ndarray
        Tangential force over friction limit per wheel after step 1 (no slip).
    """

    x0: np.ndarray
    p: np.ndarray
    rope_rest_length: float
    rope_tension: float
    friction_saturated: bool
    slide: float
    friction_use: np.ndarray


def initial_state(model: HarvesterModel, params: ParameterSet, u0: np.ndarray) -> InitialState:
    """Solve the parked harvester's static equilibrium for the crane pose in ``u0``.

    Raises ``ParameterError`` when no equilibrium exists because the inputs leave the
    model's ground (a rope too slack to hang taut, wheels sinking deeper than their
    radius), ``EquilibriumError`` when the solve fails otherwise.
    """
    model.check(params)
    try:
        return _initial_state(model, params, u0)
    except EquilibriumError:
        _explain_no_equilibrium(params)
        raise


def _explain_no_equilibrium(params: ParameterSet) -> None:
    """Raise ``ParameterError`` if the inputs are outside what the model describes."""
    weight = params["rope_linear_mass_kg_m"] * params["rope_length_m"] * 9.81
    if params.si("pretension_kN") < weight:
        raise ParameterError(
            f"{params.name}: 'pretension_kN' = {params['pretension_kN']:g} kN is below the "
            f"rope's own weight ({weight / 1e3:.2g} kN): a rope this slack lies on the "
            "ground, and the model's rope hangs taut between winch and tree; give at least "
            f"{weight / 1e3:.2g} kN") from None
    load = params["harvester_mass_kg"] * 9.81 / 6  # one wheel's share, level
    sink = load / radial_stiffness(params)
    if sink > params["wheel_radius_m"]:
        raise ParameterError(
            f"{params.name}: the wheels would sink about {sink:.2g} m into the ground (one "
            f"wheel's {load / 1e3:.3g} kN on tyre and soil in series, "
            f"{radial_stiffness(params):.3g} N/m), deeper than their radius "
            f"{params['wheel_radius_m']:g} m: 'soil_stiffness_N_m' = "
            f"{params['soil_stiffness_N_m']:g} N/m is too soft for this model") from None


def _initial_state(model: HarvesterModel, params: ParameterSet, u0: np.ndarray
                   ) -> InitialState:
    # At rest damping does nothing, except that the tyres' tangential damping acts against
    # the slip rate, which is not zero where step 1 overloads a wheel, and the rope's
    # against the drum's line speed, not zero off the set-point: leave them out here.
    pu = params.replace(tyre_damping_x_N_s_m=0.0, tyre_damping_z_N_s_m=0.0,
                        rope_damping_N_s_m=0.0).vector()
    s_r0 = params.si("pretension_kN")
    nq = model.layout.nq
    kit = _kit(model, pu.size, np.size(u0))
    st = model.statics
    numbers = _RunNumbers(kit, params, pu, u0)
    args = numbers.args

    # Step 1: no slip (patches where the tyres first touched), rope at S_r0; a wheel that
    # the equilibrium lifts off carries nothing.
    c_rope = _rope_stiffness(params)
    guess = np.concatenate([_settled_guess(params, nq),
                            [params.si("rope_length_m") - s_r0 / c_rope]])
    # A light rope sags: start from the taut-string sag of its own weight.
    m_rope = params["rope_linear_mass_kg_m"] * params["rope_length_m"]
    guess[INDEX["rope_sag"]] = m_rope * 9.81 * params["rope_length_m"] / (12 * s_r0)
    airborne = np.zeros(6, dtype=bool)
    trial_failed = False
    for _ in range(7):
        stuck = np.zeros(6, dtype=bool)
        try:
            sol1 = _newton(kit.pinned(stuck, airborne), guess, args(),
                           "no-slip equilibrium")
        except EquilibriumError as exc:
            # Stuck where a wheel is about to lift (its load's kink; a bogie's uphill
            # wheel on steep ground): let it go up, as step 2 does.
            nearly = _nearly_lifting(kit, exc.last, args(), nq) & ~airborne
            if nearly.any():
                airborne, guess = airborne | nearly, exc.last
                continue
            if _slope_need_N(params) <= ALL_SLIDE_MARGIN * s_r0:
                raise
            # The slope asks the rope for far more than S_r0: every wheel slides (step
            # 2), and the no-slip trial, whose tangential forces would be far above their
            # limits, need not exist (on bogies at 100 % the machine, its rear wheels up,
            # pitches over its bogies' pivots). Start from the settled machine.
            trial_failed = True
            break
        q1, rest1 = sol1[:nq], float(sol1[nq])
        p_full = np.concatenate([pu, [rest1]])
        x1, t1, n1, tang1, lim1 = _evaluate(st, kit.slips(stuck, airborne), q1, u0,
                                            p_full, args())
        if np.all(n1 <= 0):
            raise EquilibriumError("no wheel touches the ground in the initial equilibrium")
        lifted = n1 <= 0
        if np.array_equal(lifted, airborne):
            break
        airborne = lifted
        guess = sol1
    else:
        raise EquilibriumError("which wheels lift off in the initial equilibrium did not settle")
    if trial_failed:
        # The settled machine moved down the slope as its tyres' tangential springs
        # would take the slope's pull less S_r0, the rope let out with it: its patches
        # point the way it will slide.
        e0x = _chord_x(params)
        a = np.arctan(params["slope_percent"] / 100)
        k_tangential = 6 * params.si("tyre_stiffness_x_N_m")
        dx = max(params["harvester_mass_kg"] * 9.81 * np.sin(a) - s_r0, 0.0) / k_tangential
        q1 = _shifted(_settled_guess(params, nq), dx, e0x)
        q1[INDEX["rope_sag"]] = guess[INDEX["rope_sag"]]
        q1, rest1 = _rope_at(kit, q1, float(guess[nq]) - dx * e0x, args)
        use = np.full(6, np.inf)  # no trial: every wheel is taken to slide
        numbers.sign_x = np.ones(6) * np.sign(params["slope_percent"] or 1.0)
        airborne = np.zeros(6, dtype=bool)
    else:
        use = np.linalg.norm(tang1, axis=0) / np.maximum(lim1, 1e-12)
        if np.max(use) <= 1.0:
            p_model = np.concatenate([params.vector(), [rest1]])
            return InitialState(x1, p_model, rest1, t1, False, 0.0, use)

    # Step 2: wheels asked for more than their limit slip to it and the others take more,
    # until no wheel is overloaded, the winch holding S_r0 (the rest length solved anew);
    # if every wheel slips, the machine slides and the rope (at the rest length of step 1)
    # takes the rest. A wheel in the air in step 1 comes
    # down once the machine slides and the rope takes the load: it starts step 2 sliding
    # (its force vanishes with its load if it stays up).
    if not trial_failed:
        numbers.sign_x = np.where(tang1[0] != 0, np.sign(tang1[0]), np.sign(tang1[0].sum()))
    slipping = (use > 1.0) | airborne
    airborne = np.zeros(6, dtype=bool)
    q_prev, rest_prev = q1, rest1
    held_up = np.zeros(6, dtype=bool)
    for _ in range(10):
        if (slipping | airborne).all():
            # Every wheel slides or is up: all slide (one in the air holds nothing, and
            # takes its share at its limit if the sliding machine puts it down).
            slipping, airborne = np.ones(6, dtype=bool), np.zeros(6, dtype=bool)
        if slipping.all():
            try:
                q2 = _solve_sliding(kit, args, slipping, airborne, q1, rest1, params)
            except EquilibriumError as exc:
                raise _no_rest_state(params, exc) from None
            rest2 = rest1
        else:  # the winch takes in or pays out until the pin reads S_r0 again
            try:
                sol2 = _newton(kit.pinned(slipping, airborne), np.append(q_prev, rest_prev),
                               args(), "equilibrium with slipping wheels at their friction "
                               "limit")
            except EquilibriumError as exc:
                # Stuck where a wheel is about to lift (its load's kink): let it go up.
                last = exc.last
                nearly = _nearly_lifting(kit, last, args(), nq) & ~airborne
                if not nearly.any():
                    raise
                held_up |= nearly  # from now on in the air (or all but: < 2 % of a share)
                airborne = airborne | nearly
                slipping = slipping & ~nearly
                q_prev, rest_prev = last[:nq], float(last[nq])
                continue
            q2, rest2 = sol2[:nq], float(sol2[nq])
        p_full = np.concatenate([pu, [rest2]])
        x2, t2, n2, tang2, lim2 = _evaluate(st, kit.slips(slipping, airborne), q2, u0,
                                            p_full, args())
        use2 = np.linalg.norm(tang2, axis=0) / np.maximum(lim2, 1e-12)
        lifted = (n2 <= 0) | held_up
        newly = (use2 > 1.0 + 1e-9) & ~slipping & ~lifted
        if slipping.all() or (not newly.any() and np.array_equal(lifted, airborne)):
            break  # (every wheel sliding: a wheel in the air there holds nothing anyway)
        slipping |= newly
        airborne = lifted
        q_prev, rest_prev = q2, rest2
    else:
        raise EquilibriumError("the friction redistribution among the wheels did not settle")
    saturated = bool((slipping | airborne).all())  # a wheel in the air holds nothing
    p_model = np.concatenate([params.vector(), [rest2]])
    return InitialState(x2, p_model, rest2, t2, saturated, float(q2[0] - q1[0]), use)


def _rope_at(kit: _Kit, q: np.ndarray, rest: float, args: Callable[..., np.ndarray]
             ) -> tuple[np.ndarray, float]:
    """The rope, winch drum and tree at rest on the machine held at ``q``, and the rest
    length at which the pin reads ``S_r0`` there (a light rope's sag takes centimetres of
    its length)."""
    sol = _newton(kit.rope(), np.append(q[list(ROPE_OWN)], rest), args(held_q=q),
                  "rope at the pre-tension")
    out = q.copy()
    out[list(ROPE_OWN)] = sol[:-1]
    return out, float(sol[-1])


def _nearly_lifting(kit: _Kit, last: np.ndarray, a: np.ndarray, nq: int) -> np.ndarray:
    """Wheels carrying under ``LIFTING_SHARE`` of the mean load where a solve stopped."""
    n_last = np.asarray(kit.normal(last[:nq], last[nq], a)).ravel()
    return n_last < LIFTING_SHARE * max(n_last.mean(), 1.0)


# The rope's own coordinates: what ``_rope_at`` solves on a machine held still.
ROPE_OWN = (INDEX["rope_sag"], INDEX["winch"], INDEX["tree"])


class _Kit:
    """The static solves' functions of one model, built once and kept for every run.

    Each run's numbers (parameters, crane pose, friction, tyre stiffness, S_r0, the
    wheels' sliding directions, a held position or rest length, a held pose) enter as one
    vector ``a`` (``_RunNumbers.args``), so that the functions and their Jacobians,
    whose symbolic construction cost more than the solves, are made once per model and
    pattern of sliding and lifted wheels.
    """

    def __init__(self, model: HarvesterModel, n_p: int, n_u: int) -> None:
        nq = model.layout.nq
        self.st, self.nq, self.n_p, self.n_u = model.statics, nq, n_p, n_u
        self.q, self.rest = ca.SX.sym("q", nq), ca.SX.sym("L")
        self.a = ca.SX.sym("a", n_p + n_u + 4 + 6 + 1 + nq)
        parts = ca.vertsplit(self.a, [0, n_p, n_p + n_u, n_p + n_u + 4, n_p + n_u + 10,
                                      n_p + n_u + 11, self.a.numel()])
        self.p, self.u, own, self.sign_x, self.held, self.held_q = parts
        self.mu, self.kx, self.kz, self.s_r0 = ca.vertsplit(own)
        _, _, self.normal_s, _, _, self.patch = self.st(
            ca.vertcat(self.q, ca.SX.zeros(nq + NZ)), self.u, ca.vertcat(self.p, self.rest))
        self.normal = ca.Function("normal", [self.q, self.rest, self.a], [self.normal_s])
        self._made: dict[tuple, Any] = {}
        self._topology = model.topology

    def _once(self, key: tuple, make: Callable[[], Any]) -> Any:
        """``make()`` once per process, and kept on disk (``model.build_cache``): the
        Jacobians cost more than the solves."""
        if key not in self._made:
            self._made[key] = cached_build(
                "statics", (self._topology, self.n_p, self.n_u, *map(_plain, key)), make)
        return self._made[key]

    def slip_expr(self, slipping: np.ndarray, airborne: np.ndarray, along_x: bool = False
                  ) -> ca.SX:
        """The slip states, one rule per wheel: stuck where the tyre first touched (slip
        0), in the air (slip = patch: no tangential force), or slipping at its friction
        limit in the direction of its trial force (the force with the patch stuck,
        ``k_t patch``; the dynamics' return mapping from zero slip), its whole tangential
        force ``mu N`` (MODEL.md §11: the friction circle). ``along_x``: the slipping
        wheels slide along x (direction ``sign_x``) beside an elastic lateral force, a
        start for the circle rule from a patch without strain."""
        mu, kx, kz = self.mu, self.kx, self.kz
        out = []
        for k in range(6):
            px, pz = self.patch[0, k], self.patch[1, k]
            if airborne[k]:
                out += [px, pz]
            elif slipping[k] and along_x:
                limit = mu * self.normal_s[k]
                f_x = self.sign_x[k] * ca.sqrt(ca.fmax(limit**2 - (kz * pz) ** 2, 0) + 1.0)
                out += [px - f_x / kx, ca.SX(0)]
            elif slipping[k]:
                limit = mu * ca.fmax(self.normal_s[k], 0)
                # The trial force's size (+1e-12 N^2: differentiable at a patch still at
                # its first touch, which has no direction and holds nothing).
                trial = ca.sqrt((kx * px) ** 2 + (kz * pz) ** 2 + 1e-12)
                dx, dz = kx * px / trial, kz * pz / trial
                # force = limit * direction; slip = patch - force / stiffness
                out += [px - limit * dx / kx, pz - limit * dz / kz]
            else:
                out += [ca.SX(0), ca.SX(0)]
        return ca.vertcat(*out, ca.SX(0))  # the drum has paid out nothing yet

    def _static(self, slipping: np.ndarray, airborne: np.ndarray, along_x: bool = False
                ) -> tuple[ca.SX, ca.SX]:
        """Generalised forces and rope tension at rest with these slip states."""
        slips = self.slip_expr(slipping, airborne, along_x)
        f, tension, *_ = self.st(ca.vertcat(self.q, ca.SX.zeros(self.nq), slips), self.u,
                                 ca.vertcat(self.p, self.rest))
        return f, tension

    def slips(self, slipping: np.ndarray, airborne: np.ndarray) -> ca.Function:
        key = ("slips", tuple(slipping), tuple(airborne))
        return self._once(key, lambda: ca.Function(
            "z", [self.q, self.rest, self.a], [self.slip_expr(slipping, airborne)]))

    def pinned(self, slipping: np.ndarray, airborne: np.ndarray) -> _System:
        """Equilibrium with the load pin at S_r0: unknowns the pose and the rest length."""
        def make() -> _System:
            f, tension = self._static(slipping, airborne)
            return _System(ca.vertcat(self.q, self.rest), self.a,
                           ca.vertcat(f, tension - self.s_r0))
        return self._once(("pinned", tuple(slipping), tuple(airborne)), make)

    def held_at(self, slipping: np.ndarray, airborne: np.ndarray, along_x: bool = False
                ) -> _System:
        """Equilibrium with the body's c.g. held at x = ``held`` and the rest length
        free."""
        def make() -> _System:
            f, _ = self._static(slipping, airborne, along_x)
            return _System(ca.vertcat(self.q, self.rest), self.a,
                           ca.vertcat(f, self.q[INDEX["body_x"]] - self.held))
        return self._once(("held", tuple(slipping), tuple(airborne), along_x), make)

    def free(self, slipping: np.ndarray, airborne: np.ndarray) -> _System:
        """Equilibrium of the pose at the rest length ``held``."""
        def make() -> _System:
            f, _ = self._static(slipping, airborne)
            fn = ca.Function("free", [self.q, self.rest, self.a], [f])
            return _System(self.q, self.a, fn(self.q, self.held, self.a))
        return self._once(("free", tuple(slipping), tuple(airborne)), make)

    def tension_along_x(self, slipping: np.ndarray, airborne: np.ndarray) -> ca.Function:
        def make() -> ca.Function:
            _, tension = self._static(slipping, airborne, along_x=True)
            return ca.Function("t", [self.q, self.rest, self.a], [tension])
        return self._once(("tension", tuple(slipping), tuple(airborne)), make)

    def rope(self) -> _System:
        """Rope, drum and tree at rest on the machine held at ``held_q``, the pin at
        S_r0: unknowns their coordinates and the rest length."""
        def make() -> _System:
            v = ca.SX.sym("v", len(ROPE_OWN) + 1)
            q_v = ca.vertcat(*[v[ROPE_OWN.index(i)] if i in ROPE_OWN else self.held_q[i]
                               for i in range(self.nq)])
            zeros = ca.SX.zeros(self.nq + NZ)  # at rest, nothing slipped or paid out
            f, tension, *_ = self.st(ca.vertcat(q_v, zeros), self.u,
                                     ca.vertcat(self.p, v[-1]))
            return _System(v, self.a, ca.vertcat(*[f[i] for i in ROPE_OWN],
                                                 tension - self.s_r0))
        return self._once(("rope",), make)


def _plain(v: Any) -> Any:
    """A key's part with a ``repr`` that does not depend on numpy's types."""
    if isinstance(v, tuple):
        return tuple(bool(b) for b in v)
    return bool(v) if isinstance(v, (bool, np.bool_)) else v


class _System:
    """Residual ``r(w; a)`` and its Jacobian in ``w``, as functions for Newton.

    ``step_at`` and ``residual_at`` evaluate them in place through CasADi's buffers, one
    set per thread: a call through ``Function.__call__`` spent about 90 us converting its
    arguments and results (as long as the residual itself), 16 ms of a baseline's 38 ms
    statics; the numbers are the same, bit for bit.
    """

    def __init__(self, w: ca.SX, a: ca.SX, r: ca.SX) -> None:
        self.n = w.numel()
        r = ca.densify(r)  # every entry stored: the buffers below read r as a dense vector
        self.step = ca.Function("newton_step", [w, a], [r, ca.jacobian(r, w)])
        self.residual = ca.Function("residual", [w, a], [r])

    def __getstate__(self) -> dict[str, Any]:
        return {"n": self.n, "step": self.step, "residual": self.residual}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def step_at(self, w: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual at ``w`` and its (dense) Jacobian."""
        b = self._buffers()
        b.w[:], b.a[:] = w, a
        b.run_step()
        jac = np.zeros((self.n, self.n))
        jac[b.rows, b.cols] = b.nonzeros
        return b.r.copy(), jac

    def residual_at(self, w: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The residual at ``w``."""
        b = self._buffers()
        b.w_try[:], b.a[:] = w, a
        b.run_residual()
        return b.r_try.copy()

    def _buffers(self) -> SimpleNamespace:
        """This thread's buffers, made on its first call and published only once complete
        (an interrupt half-way leaves none, not buffers bound to nothing)."""
        local = self.__dict__.get("_local")
        if local is None:
            local = self.__dict__.setdefault("_local", threading.local())
        made = getattr(local, "buffers", None)
        if made is None:
            for f in (self.step, self.residual):
                if not f.sparsity_out(0).is_dense():
                    raise ValueError(f"statics system {f.name()}: its residual is not dense")
            n, n_a = self.n, self.step.size1_in(1)
            b = SimpleNamespace(w=np.zeros(n), w_try=np.zeros(n), a=np.zeros(n_a),
                                r=np.zeros(n), r_try=np.zeros(n))
            sparsity = self.step.sparsity_out(1)
            b.rows, b.cols = (np.asarray(v, dtype=np.intp) for v in sparsity.get_triplet())
            b.nonzeros = np.zeros(sparsity.nnz())
            step, b.run_step = self.step.buffer()
            residual, b.run_residual = self.residual.buffer()
            for buf, w in ((step, b.w), (residual, b.w_try)):
                buf.set_arg(0, memoryview(w))
                buf.set_arg(1, memoryview(b.a))
            step.set_res(0, memoryview(b.r))
            step.set_res(1, memoryview(b.nonzeros))
            residual.set_res(0, memoryview(b.r_try))
            b.keep = (step, residual)  # the runners hold raw pointers: keep their buffers
            made = local.buffers = b
        return made


_KITS: dict[int, tuple[ca.Function, int, int, _Kit]] = {}


def _kit(model: HarvesterModel, n_p: int, n_u: int) -> _Kit:
    """The model's kit (``_Kit``), made on its first static solve."""
    key = id(model.statics)
    found = _KITS.get(key)
    if found is None or found[0] is not model.statics or found[1:3] != (n_p, n_u):
        found = _KITS[key] = (model.statics, n_p, n_u, _Kit(model, n_p, n_u))
    return found[3]


class _RunNumbers:
    """One run's numbers for the kit's functions (``_Kit``): its parameters, crane pose,
    friction, tyre stiffness and S_r0, and each wheel's sliding direction along x
    (``sign_x``, set as the solve finds it)."""

    def __init__(self, kit: _Kit, params: ParameterSet, pu: np.ndarray, u0: np.ndarray
                 ) -> None:
        self.kit = kit
        self.fixed = np.concatenate([pu, np.ravel(u0), [
            params["wheel_friction"], params.si("tyre_stiffness_x_N_m"),
            params.si("tyre_stiffness_z_N_m"), params.si("pretension_kN")]])
        self.sign_x = np.ones(6)

    def args(self, held: float = 0.0, held_q: np.ndarray | None = None) -> np.ndarray:
        """The vector ``a``: ``held`` a held c.g. position or rest length, ``held_q`` a
        held pose (``_Kit.rope``)."""
        q = np.zeros(self.kit.nq) if held_q is None else held_q
        return np.concatenate([self.fixed, self.sign_x, [held], q])


def _evaluate(st: ca.Function, slips: ca.Function, q: np.ndarray, u0: np.ndarray,
              p_full: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, float, np.ndarray,
                                                          np.ndarray, np.ndarray]:
    """State, rope tension, normal loads, tangential forces and limits of a solved pose."""
    z = np.asarray(slips(q, p_full[-1], a)).ravel()
    x = np.concatenate([q, np.zeros(q.size), z])
    _, tension, normal, tang, limit, _ = (np.asarray(v) for v in st(x, u0, p_full))
    return x, float(tension.squeeze()), normal.ravel(), tang, limit.ravel()


def _solve_sliding(kit: _Kit, args: Callable[..., np.ndarray], slipping: np.ndarray,
                   airborne: np.ndarray, q1: np.ndarray, rest1: float, params: ParameterSet
                   ) -> np.ndarray:
    """Equilibrium with every wheel at its friction limit and the rope at ``rest1``.

    Where the machine sits along the slope is then set by the rope's stretch alone, a
    soft direction that Newton's method from a far start cannot find; and each wheel's
    force points where its patch has moved since it first touched, a direction a start
    without strain does not have. So first the machine is held in place (its c.g. along x
    fixed) and the rope's rest length solved instead, from the first start that
    converges: step 1's pose ``q1`` moved down by the slide the rope's static need asks;
    ``q1`` itself; the machine settled on its tyres with the wheels sliding along x (lateral
    forces elastic), whose answer starts the friction-circle solve. Then the rest length
    is let out to ``rest1`` in steps, the machine released and moved down the slope with
    it.
    """
    nq = kit.nq
    i_x = INDEX["body_x"]
    held = kit.held_at(slipping, airborne)
    what = "equilibrium with every wheel sliding (machine held in place)"
    # Held where the slide to the need would take it, so every patch has moved the way
    # the machine slides (a patch at its first touch has no direction to slide in).
    a = np.arctan(params["slope_percent"] / 100)
    need = max(_slope_need_N(params), params.si("pretension_kN"))
    c_rope = _rope_stiffness(params)
    e0x = _chord_x(params)
    dx = max(need - params.si("pretension_kN"), 0.0) / c_rope / -e0x + 1e-3
    sol = None
    # Moved on by the slide to come first, then where step 1 left it: from step 1's pose
    # the patches barely point the way they slide, and Newton's steps creep (98
    # iterations at 100 %, against 59 from the slide's start; the same answer to 1e-13).
    for shift in (dx, 0.0):
        try:
            sol = _newton(held, np.append(_shifted(q1, shift, e0x), rest1),
                          args(held=q1[i_x] + shift), what)
            break
        except EquilibriumError:
            continue
    if sol is None:  # from the machine settled on its tyres, sliding along x
        start = _shifted(_settled_guess(params, nq), q1[i_x] + dx, e0x)
        m_rope = params["rope_linear_mass_kg_m"] * params["rope_length_m"]
        start[INDEX["rope_sag"]] = (m_rope * 9.81 * np.cos(a) * params["rope_length_m"]
                                    / (12 * need))
        at = args(held=start[i_x])
        stretched = float(kit.tension_along_x(slipping, airborne)(start, 0.0, at))
        rest0 = (stretched - need) / c_rope
        sol_x = _newton(kit.held_at(slipping, airborne, along_x=True),
                        np.append(start, rest0), at, what)
        sol = _newton(held, sol_x, at, what)
    q, rest_held = sol[:nq], float(sol[nq])
    free = kit.free(slipping, airborne)
    # Let the rope out in steps, halving a step whose solve fails (the wheels' force
    # directions turn as the machine slides).
    r, step, q_r = rest_held, (rest1 - rest_held) / SLIDE_CONTINUATION_STEPS, q
    while r != rest1:
        r_j = rest1 if abs(rest1 - r) <= abs(step) * (1 + 1e-9) else r + step
        try:
            q_r = _newton(free, _shifted(q_r, (r_j - r) / -e0x, e0x), args(held=r_j),
                          "equilibrium with every wheel sliding at its friction limit")
        except EquilibriumError:
            step /= 2
            if abs(step) < abs(rest1 - rest_held) * 1e-4:
                raise
            continue
        r = r_j
    return q_r


def without_rope(params: ParameterSet) -> dict[str, Any]:
    """Whether the parked machine would stand on its braked wheels if the rope gave way
    (the premise of ISO 19472-2 for traction-aid winches), and by what margin: the
    friction the wheels can give over what the slope asks, ``mu cos a / sin a`` (>= 1:
    it stands; None on level ground, where nothing pulls it down). Rigid-body statics:
    the normal loads sum to ``M g cos a`` in any crane pose, so the crane's reach moves
    the loads between the wheels, not the total friction."""
    a = np.arctan(abs(params["slope_percent"]) / 100)
    margin = params["wheel_friction"] * np.cos(a) / np.sin(a) if a > 0 else None
    return {"stands_without_rope": bool(margin is None or margin >= 1.0),
            "friction_margin_without_rope": None if margin is None else float(margin)}


def _rope_stiffness(params: ParameterSet) -> float:
    """The rope's axial stiffness c_r = E f / L [N/m] (paper; model/winch_rope_tree.py)."""
    return params.si("rope_modulus_GPa") * params.si("rope_metallic_area_mm2") / params.si(
        "rope_length_m")


def _slope_need_N(params: ParameterSet) -> float:
    """``M g (sin a - mu cos a)`` [N]: what holds the machine on the slope with every wheel
    at its friction limit, the rope along the slope."""
    a = np.arctan(params["slope_percent"] / 100)
    return params["harvester_mass_kg"] * 9.81 * (np.sin(a) - params["wheel_friction"]
                                                 * np.cos(a))


# Step 1's no-slip trial may fail to converge where the slope asks the rope for more than
# this many times S_r0 (``_slope_need_N``): every wheel slides then anyway.
ALL_SLIDE_MARGIN = 1.5
# A wheel carrying less than this share of the mean load where a solve with slipping
# wheels stalls is taken for one about to lift (it goes up, the solve goes on).
LIFTING_SHARE = 0.02
# Steps in which the all-sliding solve lets the rope out from the held rest length to the
# parked one (each a Newton solve from the last; one step fails where the wheels' force
# directions turn much on the way).
SLIDE_CONTINUATION_STEPS = 4


def _no_rest_state(params: ParameterSet, exc: EquilibriumError) -> NoRestStateError:
    mu = params["wheel_friction"]
    need = _slope_need_N(params) / 1e3
    return NoRestStateError(
        f"{params.name}: the parked machine has no rest state near its parked pose: at "
        f"{params['slope_percent']:g} % slope with wheel_friction = {mu:g} every wheel "
        f"slides (the rope must hold about {need:.3g} kN along the slope against "
        f"pretension_kN = {params['pretension_kN']:g}), and no pose was found where the "
        "wheels' friction circles and the rope hold it still (the slewed crane's turning "
        "moment can exceed what sliding wheels resist: the machine then turns on its rope "
        f"before it rests) [{exc}]; park with the crane in its transport pose, on a lower "
        "slope or with more grip")


def _chord_x(params: ParameterSet) -> float:
    """x component of the unloaded rope chord's direction, winch -> anchor (< 0)."""
    a = np.arctan(params["slope_percent"] / 100)  # the tie point on a vertical stem
    dy = (params["anchor_attachment_height_m"] * np.cos(a) - params["cg_height_m"]
          - params["winch_y_m"])
    return -np.sqrt(params["rope_length_m"] ** 2 - dy**2) / params["rope_length_m"]


def _shifted(q: np.ndarray, dx: float, e0x: float) -> np.ndarray:
    """The machine (body, wheels, crane, head; not the tree) moved by ``dx`` down the
    slope, the winch drum with it (its coordinate runs along the rope chord)."""
    out = q.copy()
    for name, i in INDEX.items():
        if name.endswith("_x") and not name.startswith("tree"):
            out[i] += dx
    out[INDEX["winch"]] += dx * e0x
    return out


def _settled_guess(params: ParameterSet, nq: int) -> np.ndarray:
    """Start Newton with the tyres and suspension compressed by the weight (in the
    unloaded configuration the tyres only touch the ground and carry no stiffness)."""
    weight = params["harvester_mass_kg"] * 9.81 / 6
    k_ty, k_gr = params["tyre_stiffness_y_N_m"], params["soil_stiffness_N_m"]
    tyre = weight * (1 / k_ty + 1 / k_gr)
    body = tyre + weight / params["suspension_stiffness_N_m"]
    q = np.zeros(nq)  # (a topology's added angles start at 0)
    for name, i in INDEX.items():
        if name.endswith("_y"):
            q[i] = -(tyre if name.startswith("wheel") else body)
    return q


def _newton(system: _System, guess: np.ndarray, a: np.ndarray, what: str) -> np.ndarray:
    """Newton's method with a backtracking line search on the residual norm, on
    ``system`` with the run's numbers ``a``. (Each search starts at the full step: one
    started at 4 times the last step's length saved residuals where steps creep, but
    climbed back too slowly after a collapse and failed where this converges.)"""
    n = system.n
    x = np.array(guess, dtype=float)
    r = np.full(n, np.inf)
    for _ in range(100):
        r, jac = system.step_at(x, a)
        try:
            dx = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            dx = np.linalg.lstsq(jac, -r, rcond=None)[0]
        norm0, t = np.linalg.norm(r), 1.0
        while t > 1e-6 and norm0 >= 1e-6:
            r_try = system.residual_at(x + t * dx, a)
            if np.all(np.isfinite(r_try)) and np.linalg.norm(r_try) < norm0 * (1 - 1e-4 * t):
                break
            t /= 2
        x = x + t * dx
        if np.max(np.abs(t * dx)) < 1e-13 * max(1.0, np.max(np.abs(x))) and np.max(
                np.abs(r)) < 1e-3:
            return x
    exc = EquilibriumError(f"{what}: Newton's method did not converge (residual "
                           f"{np.max(np.abs(r)):.3g} N)")
    exc.last = x  # where it stopped, for a caller that can tell why
    raise exc


def static_need(model: HarvesterModel, params: ParameterSet, u0: np.ndarray,
                slope_percent: float | None = None) -> float:
    """Rope tension [N] the parked machine needs with every wheel at its friction limit.

    Zero where friction alone holds the machine (step 1 of ``initial_state`` suffices
    even with a nearly slack rope).
    """
    # Well below the need, so every wheel ends at its limit; the drum held (what it does
    # later does not change the statics).
    changes: dict[str, float | str] = {"pretension_kN": 1.0, "winch_mode": "locked"}
    if slope_percent is not None:
        changes["slope_percent"] = slope_percent
    init = initial_state(model, params.replace(**changes), u0)
    return init.rope_tension if init.friction_saturated else 0.0


def knee_slope(model: HarvesterModel, params: ParameterSet, u0: np.ndarray,
               tol: float = 0.05) -> float:
    """Slope [%] above which the rope, not the wheels, holds the machine at ``S_r0``.

    The static need rises with the slope; the knee is where it equals the pre-tension
    (bisection to ``tol`` percent). ``inf`` if friction holds the machine up to 100 %.
    """
    target = params.si("pretension_kN")
    lo, hi = 0.0, 100.0
    if static_need(model, params, u0, hi) < target:
        return float("inf")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if static_need(model, params, u0, mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


__all__ = ["EquilibriumError", "InitialState", "NoRestStateError", "initial_state", "knee_slope",
           "static_need"]


WHEEL_Y = [INDEX[f"wheel{k + 1}_y"] for k in range(6)]


def radial_stiffness(params: ParameterSet) -> float:
    """Tyre and soil in series under one wheel [N/m]."""
    k_ty, k_gr = params.si("tyre_stiffness_y_N_m"), params.si("soil_stiffness_N_m")
    return k_ty * k_gr / (k_ty + k_gr)


def compression_wheel_loads(params: ParameterSet, X: np.ndarray) -> np.ndarray:
    """Wheel loads [N] from the tyre and soil compression of states ``X`` (..., nx), one
    column per wheel: negative, not zero, once a wheel lifts off (how far it would have
    to be pulled down), so a lift-off keeps a gradient."""
    step = np.zeros(6)
    step[0] = params["ground_step_wheel_1_m"]
    return (step - X[..., WHEEL_Y]) * radial_stiffness(params)


def static_wheel_loads(model: HarvesterModel, params: ParameterSet, u: np.ndarray
                       ) -> np.ndarray:
    """Wheel loads [N] of the machine at rest in pose ``u`` with nothing slipping (only
    the normal loads matter: the friction is raised until it holds); a lifted wheel's
    load is negative (``compression_wheel_loads``)."""
    init = initial_state(model, params.replace(wheel_friction=2.0), u)
    y = np.asarray(model.outputs(init.x0, u, init.p)).ravel()
    loads = y[[model.output_names.index(f"wheel{k + 1}_load_N") for k in range(6)]]
    return np.minimum(loads, compression_wheel_loads(params, init.x0))
