"""Linearisation at the initial state: natural frequencies and the RK4 step bound."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .harvester import BRAKE_SLIP_TIME_S, HarvesterModel
from .parameters import ParameterSet
from .statics import InitialState, initial_state


@dataclass(frozen=True)
class Mode:
    """One eigenpair of the linearised model."""

    frequency_hz: float  # damped natural frequency (0 for a real eigenvalue)
    damping_ratio: float
    eigenvalue: complex
    dominant: tuple[tuple[str, float], ...]  # (coordinate, share of the mode's energy-like norm)


@dataclass(frozen=True)
class ModalAnalysis:
    """Eigenvalues of ``d xdot / d x`` at the initial state, and what they imply for RK4."""

    modes: tuple[Mode, ...]
    eigenvalues: np.ndarray
    fastest_rate: float  # largest |lambda| [1/s], including the slip relaxation

    def rk4_step_bound(self) -> float:
        """Largest step [s] for which every eigenvalue lies in RK4's stability region."""
        return rk4_step_bound(np.append(self.eigenvalues, -self.fastest_rate))


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``."""
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def rk4_step_bound(eigenvalues: np.ndarray) -> float:
    """Bisection for the largest stable step (|R(h lambda)| <= 1 for all lambda)."""
    lam = np.asarray(eigenvalues, dtype=complex)
    # A growing mode grows whatever the step (physics, not the integrator's doing): only
    # its oscillation bounds the step. Round-off of a neutral mode (a sliding machine and
    # its paying-out drum) comes out as +-1e-9: the zero it is, or it would bound the step
    # at 1e-12 / lambda.
    lam = np.where(lam.real > 0, 1j * lam.imag, lam)
    lam = lam[np.abs(lam) > 1e-9 * max(1.0, float(np.max(np.abs(lam), initial=0.0)))]
    if lam.size == 0:
        return np.inf
    lo, hi = 0.0, 3.0 / np.max(np.abs(lam))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.max(rk4_amplification(mid * lam)) <= 1 + 1e-12:
            lo = mid
        else:
            hi = mid
    return lo


def parked_modes(model: HarvesterModel, params: ParameterSet,
                 u0: np.ndarray) -> tuple[InitialState, np.ndarray, ModalAnalysis]:
    """Initial equilibrium, the right-hand side's constants and the modes there (with the
    slip relaxation rate of the parameters)."""
    init = initial_state(model, params, u0)
    k = model.dynamics.constants(init.p)
    modal = modal_analysis(model, init.x0, u0, k,
                           max(sliding_relaxation_rate(params), winch_rate(params)))
    return init, k, modal


def winch_rate(params: ParameterSet) -> float:
    """Fastest rate [1/s] of the winch drum's payout off its set-point or above its brake's
    limit (``harvester.drum_line_speed``): ``1 / tau`` on a rigid anchor and machine, less
    on a compliant one; zero at rest in the deadband, so it is not in the linearisation."""
    loop = 1 / params.si("winch_time_constant_s") if params.constant_pull else 0.0
    return max(loop, 1 / BRAKE_SLIP_TIME_S)


def sliding_relaxation_rate(params: ParameterSet) -> float:
    """Rate [1/s] at which a sliding contact sheds an excess over mu N: ``c / (eta + beta)``
    per direction, with ``eta = c_x tau`` the friction regularisation and ``beta`` the
    tyre's tangential damping, which the friction limit bounds too (harvester.py)."""
    eta = params.si("tyre_stiffness_x_N_m") * params.si("friction_relaxation_time_s")
    return max(params.si(f"tyre_stiffness_{a}_N_m") / (eta + params.si(f"tyre_damping_{a}_N_s_m"))
               for a in "xz")


def modal_analysis(model: HarvesterModel, x0: np.ndarray, u0: np.ndarray, k: np.ndarray,
                   slip_rate: float) -> ModalAnalysis:
    """Eigen-analysis of the model linearised at ``(x0, u0)``.

    ``slip_rate`` [1/s] is the relaxation rate of a sliding contact
    (``sliding_relaxation_rate``): zero in the linearisation at rest, it bounds the step
    once a wheel slides, so it enters the step bound.
    """
    npar = model.prescribed.sparsity_in(1).numel()
    u_points = np.asarray(model.prescribed(u0, k[:npar])).ravel()
    A = np.asarray(model.state_jacobian(x0, u_points, k))
    coordinates = model.layout.coordinates
    nq = len(coordinates)
    lam, vec = np.linalg.eig(A)
    modes = []
    for i in np.argsort(np.abs(lam)):
        li = lam[i]
        if li.imag < 0:
            continue  # one of each conjugate pair
        shape = np.abs(vec[:nq, i])
        if shape.sum() == 0:
            continue  # pure internal (slip) state
        share = shape / shape.sum()
        top = np.argsort(share)[::-1][:3]
        modes.append(Mode(
            frequency_hz=abs(li.imag) / (2 * np.pi),
            damping_ratio=float(-li.real / abs(li)) if abs(li) > 0 else 0.0,
            eigenvalue=complex(li),
            dominant=tuple((coordinates[j].name, float(share[j])) for j in top),
        ))
    return ModalAnalysis(tuple(modes), lam, max(float(np.max(np.abs(lam))), slip_rate))
