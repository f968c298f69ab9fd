"""The initial state: static equilibrium of the parked harvester (MODEL.md §9).

How the friction is loaded (reconstructed, documented in docs/model.md):

1. The harvester is parked with its brakes on and the crane in its starting pose; the
   winch takes in rope until it holds the pre-tension ``S_r0``. The weight component along
   the slope that the rope does not carry loads the tyres' tangential springs elastically
   from the unloaded state (no slip), shared among the wheels by stiffness and geometry.
   This fixes the rope's rest length.
2. If that asks more of any wheel than its friction limit ``mu N``, the harvester cannot
   stand there: it slides down until the rope holds it. The initial state is then the
   equilibrium with every wheel's friction at its limit (direction as in step 1) and the
   rope, at the rest length of step 1, stretched further; the rope tension is then the
   static minimum ``M g (sin a - mu cos a)`` (adjusted for the rope's angle), above
   ``S_r0``.

Coordinates are reported relative to this state.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .coordinates import INDEX, NQ, NZ
from .harvester import HarvesterModel
from .parameters import ParameterSet


class EquilibriumError(RuntimeError):
    """No static equilibrium was found (e.g. the machine tips over or lifts every wheel)."""


@dataclass(frozen=True)
class InitialState:
    """The static equilibrium the simulation starts from.

    Attributes
    ----------
    x0 : numpy.ndarray
        State ``[q; q'; slip]`` (q' = 0), coordinates from the unloaded configuration.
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
    """Solve the parked harvester's static equilibrium for the crane pose in ``u0``."""
    # At rest damping does nothing, except that the tyres' tangential damping acts against
    # the slip rate, which is not zero where step 1 overloads a wheel: leave it out here.
    pu = params.replace(tyre_damping_x_N_s_m=0.0, tyre_damping_z_N_s_m=0.0).vector()
    s_r0 = params.si("pretension_kN")
    qs, rest = ca.SX.sym("q", NQ), ca.SX.sym("L")
    zero = ca.SX.zeros(NQ + NZ)
    st = model.statics

    # Step 1: no slip (patches where the tyres first touched), rope at S_r0; a wheel that
    # the equilibrium lifts off carries nothing: its patch follows it (slip = patch).
    patch_of = ca.Function("patch", [qs], [st(ca.vertcat(qs, zero), u0, np.append(pu, 0.0))[5]])
    c_rope = params.si("rope_modulus_GPa") * params.si("rope_metallic_area_mm2") / params.si(
        "rope_length_m")
    guess = np.concatenate([_settled_guess(params), [params.si("rope_length_m") - s_r0 / c_rope]])
    # A light rope sags: start from the taut-string sag of its own weight.
    m_rope = params["rope_linear_mass_kg_m"] * params["rope_length_m"]
    guess[INDEX["rope_sag"]] = m_rope * 9.81 * params["rope_length_m"] / (12 * s_r0)
    settled = guess[:NQ].copy()
    airborne = np.zeros(6, dtype=bool)
    for _ in range(7):
        slips = _slips(patch_of(qs), airborne)
        f, tension, *_ = st(ca.vertcat(qs, ca.SX.zeros(NQ), slips), u0, ca.vertcat(pu, rest))
        g1 = ca.Function("g1", [ca.vertcat(qs, rest)], [ca.vertcat(f, tension - s_r0)])
        sol1 = _newton(g1, guess, "no-slip equilibrium")
        q1, rest1 = sol1[:NQ], float(sol1[NQ])
        p_full = np.concatenate([pu, [rest1]])
        z1 = np.asarray(ca.Function("z", [qs], [slips])(q1)).ravel()
        x1 = np.concatenate([q1, np.zeros(NQ), z1])
        _, t1, n1, tang1, lim1, _ = (np.asarray(v) for v in st(x1, u0, p_full))
        n1 = n1.ravel()
        if np.all(n1 <= 0):
            raise EquilibriumError("no wheel touches the ground in the initial equilibrium")
        lifted = n1 <= 0
        if np.array_equal(lifted, airborne):
            break
        airborne = lifted
        guess = sol1
    else:
        raise EquilibriumError("which wheels lift off in the initial equilibrium did not settle")
    p_model = np.concatenate([params.vector(), [rest1]])
    use = np.linalg.norm(tang1, axis=0) / np.maximum(lim1.ravel(), 1e-12)
    if np.max(use) <= 1.0:
        return InitialState(x1, p_model, rest1, float(t1.squeeze()), False, 0.0, use)

    # Step 2: wheels asked for more than their limit slip to it and the others take more,
    # until no wheel is overloaded; if every wheel slips, the machine slides and the rope
    # (at the rest length of step 1) takes the rest. Along the slope a slipping wheel
    # carries what its limit leaves beside its (elastic) lateral force.
    # (a wheel in the air in step 1 slides the way the machine does)
    sign_x = np.where(tang1[0] != 0, np.sign(tang1[0]), np.sign(tang1[0].sum()))
    kx, kz = params.si("tyre_stiffness_x_N_m"), params.si("tyre_stiffness_z_N_m")
    _, _, normal_s, _, _, patch_s = st(ca.vertcat(qs, ca.SX.zeros(NQ + NZ)), u0, p_full)
    # A wheel in the air in step 1 comes down once the machine slides and the rope takes
    # the load: it starts step 2 sliding (its force vanishes with its load if it stays up).
    slipping = (use > 1.0) | airborne
    airborne = np.zeros(6, dtype=bool)
    q_prev = _slid_guess(settled, params, c_rope) if slipping.all() else q1
    mu = params["wheel_friction"]

    def slips_at(mu_k: float) -> ca.SX:
        slips = []
        for k in range(6):
            px, pz = patch_s[0, k], patch_s[1, k]
            if airborne[k]:
                slips += [px, pz]
            elif slipping[k]:
                limit_k = mu_k * normal_s[k]
                # (+1 N^2 keeps the root differentiable where a wheel lifts off, N -> 0)
                f_x = sign_x[k] * ca.sqrt(ca.fmax(limit_k**2 - (kz * pz) ** 2, 0) + 1.0)
                slips += [px - f_x / kx, ca.SX(0)]
            else:
                slips += [ca.SX(0), ca.SX(0)]
        return ca.vertcat(*slips)

    def solve_at(mu_k: float, start: np.ndarray) -> np.ndarray:
        x2 = ca.vertcat(qs, ca.SX.zeros(NQ), slips_at(mu_k))
        g2 = ca.Function("g2", [qs], [st(x2, u0, p_full)[0]])
        return _newton(g2, start, "equilibrium with slipping wheels at their friction limit")

    for _ in range(10):
        slips = slips_at(mu)
        try:
            q2 = solve_at(mu, q_prev)
        except EquilibriumError:
            # Continuation in the friction: a lower mu lets the rope take more of the load
            # and is in Newton's reach; walk back up from there.
            q2 = q_prev
            for mu_k in mu * np.array([0.6, 0.7, 0.8, 0.9, 1.0]):
                q2 = solve_at(float(mu_k), q2)
        z2 = np.asarray(ca.Function("z", [qs], [slips])(q2)).ravel()
        x2n = np.concatenate([q2, np.zeros(NQ), z2])
        _, t2, _, tang2, lim2, _ = (np.asarray(v) for v in st(x2n, u0, p_full))
        use2 = np.linalg.norm(tang2, axis=0) / np.maximum(lim2.ravel(), 1e-12)
        lifted = np.asarray(st(x2n, u0, p_full)[2]).ravel() <= 0
        newly = (use2 > 1.0 + 1e-9) & ~slipping & ~lifted
        if not newly.any() and np.array_equal(lifted, airborne):
            break
        if not slipping.all() and (slipping | newly | lifted).all():
            # Every wheel at its limit or lifted: the machine slides until the rope holds
            # it. Start that solve afresh (all wheels down, sliding) near its answer.
            slipping[:] = True
            airborne = np.zeros(6, dtype=bool)
            q_prev = _slid_guess(settled, params, c_rope)
            continue
        slipping |= newly
        airborne = lifted
        q_prev = q2
    else:
        raise EquilibriumError("the friction redistribution among the wheels did not settle")
    saturated = bool((slipping | airborne).all())  # a wheel in the air holds nothing
    return InitialState(x2n, p_model, rest1, float(t2.squeeze()), saturated,
                        float(q2[0] - q1[0]), use)


def _slid_guess(q: np.ndarray, params: ParameterSet, c_rope: float) -> np.ndarray:
    """Where Newton starts when every wheel slips: the settled (level, unsheared) state
    moved down the slope by the rope stretch that the friction-limited balance needs, with
    the rope's sag at that tension. (The no-slip state of step 1 is far outside Newton's
    reach on steep slopes: the rope nearly slack, the machine pitched onto its front
    wheels with the rear ones in the air.)"""
    a = np.arctan(params["slope_percent"] / 100)
    weight = params["harvester_mass_kg"] * 9.81
    s_r0 = params.si("pretension_kN")
    need = max(weight * (np.sin(a) - params["wheel_friction"] * np.cos(a)), s_r0)
    dx = (need - s_r0) / c_rope
    out = q.copy()
    for name, i in INDEX.items():
        if name.endswith("_x") and not name.startswith("tree"):
            out[i] += dx
    dy = (params["anchor_attachment_height_m"] - params["cg_height_m"]) - params["winch_y_m"]
    e0x = -np.sqrt(params["rope_length_m"] ** 2 - dy**2) / params["rope_length_m"]
    out[INDEX["winch"]] += dx * e0x
    m_rope = params["rope_linear_mass_kg_m"] * params["rope_length_m"]
    out[INDEX["rope_sag"]] = m_rope * 9.81 * np.cos(a) * params["rope_length_m"] / (12 * need)
    return out


def _slips(patch: ca.SX, airborne: np.ndarray) -> ca.SX:
    """Slip states of step 1: zero (stuck where the tyre first touched) or, for a wheel
    in the air, its patch itself (no tangential force)."""
    return ca.vertcat(*(patch[:, k] if airborne[k] else ca.SX.zeros(2) for k in range(6)))


def _settled_guess(params: ParameterSet) -> np.ndarray:
    """Start Newton with the tyres and suspension compressed by the weight (in the
    unloaded configuration the tyres only touch the ground and carry no stiffness)."""
    weight = params["harvester_mass_kg"] * 9.81 / 6
    k_ty, k_gr = params["tyre_stiffness_y_N_m"], params["soil_stiffness_N_m"]
    tyre = weight * (1 / k_ty + 1 / k_gr)
    body = tyre + weight / params["suspension_stiffness_N_m"]
    q = np.zeros(NQ)
    for name, i in INDEX.items():
        if name.endswith("_y"):
            q[i] = -(tyre if name.startswith("wheel") else body)
    return q


def _newton(g: ca.Function, guess: np.ndarray, what: str) -> np.ndarray:
    """Newton's method with a backtracking line search on the residual norm."""
    n = g.sparsity_in(0).numel()
    w = ca.SX.sym("w", n)
    res = g(w)
    solver = ca.Function("newton_step", [w], [res, ca.jacobian(res, w)])
    residual = ca.Function("residual", [w], [res])
    x = np.array(guess, dtype=float)
    r = np.full(n, np.inf)
    for _ in range(100):
        r, jac = (np.asarray(v) for v in solver(x))
        r = r.ravel()
        try:
            dx = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            dx = np.linalg.lstsq(jac, -r, rcond=None)[0]
        norm0, t = np.linalg.norm(r), 1.0
        while t > 1e-6 and norm0 >= 1e-6:
            r_try = np.asarray(residual(x + t * dx)).ravel()
            if np.all(np.isfinite(r_try)) and np.linalg.norm(r_try) < norm0 * (1 - 1e-4 * t):
                break
            t /= 2
        x = x + t * dx
        if np.max(np.abs(t * dx)) < 1e-13 * max(1.0, np.max(np.abs(x))) and np.max(
                np.abs(r)) < 1e-3:
            return x
    raise EquilibriumError(f"{what}: Newton's method did not converge (residual "
                           f"{np.max(np.abs(r)):.3g} N)")


def static_need(model: HarvesterModel, params: ParameterSet, u0: np.ndarray,
                slope_percent: float | None = None) -> float:
    """Rope tension [N] the parked machine needs with every wheel at its friction limit.

    Zero where friction alone holds the machine (step 1 of ``initial_state`` suffices
    even with a nearly slack rope).
    """
    changes = {"pretension_kN": 1.0}  # well below the need: every wheel ends at its limit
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


__all__ = ["EquilibriumError", "InitialState", "initial_state", "knee_slope", "static_need"]
