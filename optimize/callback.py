"""The simulation as a CasADi function of the decision vector, for IPOPT: the measures
[peak_kN, slide_mm, min_wheel_load_kN] and their exact Jacobian (one adjoint sweep per
point, ``evaluate.Evaluator.gradients``)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from anchorsim.trajectories import LINK_NAMES

from .decision import Layout, candidate, limits_jacobian
from .evaluate import Evaluator, Run

MEASURES = Evaluator.MEASURES  # the callback's outputs, in order


class SimulationCallback(ca.Callback):
    """``MEASURES`` of z, with an exact Jacobian. Each new point is simulated once;
    ``observer(z, run)`` and ``progress(n, measures)`` hear of every new simulation."""

    def __init__(self, ev: Evaluator, lay: Layout, counter: dict[str, int],
                 progress: Any = None, observer: Any = None) -> None:
        ca.Callback.__init__(self)
        self.ev, self.lay, self.counter, self.progress = ev, lay, counter, progress
        self.observer = observer
        self._cache: tuple[np.ndarray, Run] | None = None
        # IPOPT turns an exception in a callback (Ctrl-C too) into a failed solve and
        # returns; the NLP asks ``interrupted`` after each solve and stops the run.
        self.interrupted = False
        self.construct("simulation", {"enable_fd": False})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(len(self.lay.names), 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(len(MEASURES), 1)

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
        try:
            m = self.run(arg[0]).measures
        except KeyboardInterrupt:
            self.interrupted = True
            raise
        return [ca.DM([m[k] for k in MEASURES])]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        self._jac = _SimulationJacobian(name, self)  # CasADi keeps no reference of its own
        return self._jac


class _SimulationJacobian(ca.Callback):
    def __init__(self, name: str, sim: SimulationCallback) -> None:
        ca.Callback.__init__(self)
        self.sim = sim
        self._cache: tuple[np.ndarray, np.ndarray] | None = None
        self.construct(name, {})

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = len(self.sim.lay.names)
        return ca.Sparsity.dense(n, 1) if i == 0 else ca.Sparsity(len(MEASURES), 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(len(MEASURES), len(self.sim.lay.names))

    def eval(self, arg: list) -> list:
        z = np.asarray(arg[0], dtype=float).ravel()
        # IPOPT asks for the objective's gradient and the constraints' Jacobian at the same
        # point; both come from this one Jacobian: compute it once per point.
        if self._cache is None or not np.array_equal(self._cache[0], z):
            try:
                self._cache = (z.copy(), self._jacobian(z))
            except KeyboardInterrupt:
                self.sim.interrupted = True
                raise
        return [ca.DM(self._cache[1])]

    def _jacobian(self, z: np.ndarray) -> np.ndarray:
        lay, ev = self.sim.lay, self.sim.ev
        run = self.sim.run(z)
        jac = np.zeros((len(MEASURES), len(lay.names)))
        self.sim.counter["gradients"] += 1
        g_s, g_p = ev.gradients(candidate(lay, z), run, with_pretension=lay.free_pretension)
        if lay.free_pretension:
            jac[:, 0] = g_s
        if lay.free_timing:
            c = lay.first_timing
            for n in lay.moving:
                i = LINK_NAMES.index(n) * 6  # (t0, v, a, b, start, end) per link in P
                jac[:, c : c + 4] = g_p[:, i : i + 4] @ limits_jacobian(lay.distances[n],
                                                                        *z[c + 1 : c + 4])
                c += 4
        return jac


__all__ = ["MEASURES", "SimulationCallback"]
