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

    # Step 1: no slip (patches where the tyres first touched), rope at S_r0.
    x = ca.vertcat(qs, zero)
    f, tension, *_ = st(x, u0, ca.vertcat(pu, rest))
    g1 = ca.Function("g1", [ca.vertcat(qs, rest)], [ca.vertcat(f, tension - s_r0)])
    c_rope = params.si("rope_modulus_GPa") * params.si("rope_metallic_area_mm2") / params.si(
        "rope_length_m")
    guess = np.concatenate([_settled_guess(params), [params.si("rope_length_m") - s_r0 / c_rope]])
    # A light rope sags: start from the taut-string sag of its own weight.
    m_rope = params["rope_linear_mass_kg_m"] * params["rope_length_m"]
    guess[INDEX["rope_sag"]] = m_rope * 9.81 * params["rope_length_m"] / (12 * s_r0)
    sol1 = _newton(g1, guess, "no-slip equilibrium")
    q1, rest1 = sol1[:NQ], float(sol1[NQ])
    p_full = np.concatenate([pu, [rest1]])
    p_model = np.concatenate([params.vector(), [rest1]])
    x1 = np.concatenate([q1, np.zeros(NQ + NZ)])
    _, t1, n1, tang1, lim1 = (np.asarray(v) for v in st(x1, u0, p_full))
    use = np.linalg.norm(tang1, axis=0) / np.maximum(lim1.ravel(), 1e-12)
    n1 = n1.ravel()
    if np.all(n1 <= 0):
        raise EquilibriumError("no wheel touches the ground in the initial equilibrium")
    if np.max(use) <= 1.0:
        return InitialState(x1, p_model, rest1, float(t1.squeeze()), False, 0.0, use)

    # Step 2: wheels asked for more than their limit slip to it and the others take more,
    # until no wheel is overloaded; if every wheel slips, the machine slides and the rope
    # (at the rest length of step 1) takes the rest. Along the slope a slipping wheel
    # carries what its limit leaves beside its (elastic) lateral force.
    sign_x = np.sign(tang1[0])
    kx, kz = params.si("tyre_stiffness_x_N_m"), params.si("tyre_stiffness_z_N_m")
    _, _, normal_s, _, _ = st(ca.vertcat(qs, ca.SX.zeros(NQ + NZ)), u0, p_full)
    slipping = use > 1.0
    q_prev = q1
    for _ in range(7):
        slips = []
        for k in range(6):
            wx, wz = qs[INDEX[f"wheel{k + 1}_x"]], qs[INDEX[f"wheel{k + 1}_z"]]
            if slipping[k]:
                limit_k = params["wheel_friction"] * normal_s[k]
                # (+1 N^2 keeps the root differentiable where a wheel lifts off, N -> 0)
                f_x = sign_x[k] * ca.sqrt(ca.fmax(limit_k**2 - (kz * wz) ** 2, 0) + 1.0)
                slips += [wx - f_x / kx, ca.SX(0)]
            else:
                slips += [ca.SX(0), ca.SX(0)]
        x2 = ca.vertcat(qs, ca.SX.zeros(NQ), *slips)
        g2 = ca.Function("g2", [qs], [st(x2, u0, p_full)[0]])
        q2 = _newton(g2, q_prev, "equilibrium with slipping wheels at their friction limit")
        z2 = np.asarray(ca.Function("z", [qs], [ca.vertcat(*slips)])(q2)).ravel()
        x2n = np.concatenate([q2, np.zeros(NQ), z2])
        _, t2, _, tang2, lim2 = (np.asarray(v) for v in st(x2n, u0, p_full))
        use2 = np.linalg.norm(tang2, axis=0) / np.maximum(lim2.ravel(), 1e-12)
        newly = (use2 > 1.0 + 1e-9) & ~slipping
        if not newly.any():
            break
        slipping |= newly
        q_prev = q2
    else:
        raise EquilibriumError("the friction redistribution among the wheels did not settle")
    return InitialState(x2n, p_model, rest1, float(t2.squeeze()), bool(slipping.all()),
                        float(q2[0] - q1[0]), use)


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
