"""When the machine is at rest (MODEL.md §11: judged until it rests).

After the crane's last move a run goes on, the crane still, until the machine's kinetic
energy (every mass; the crane's prescribed motion has stopped) and its body's rates and
speed stay below ``RestThresholds`` over a whole window, up to a maximum settling time.
A run that ends moving is "still moving": partial, never safe (model/judge.py).

Thresholds (chosen, docs/model.md): 10 J is the kinetic energy of a 20 t machine rocking
at 0.1 deg of roll amplitude at its 0.7 Hz roll mode, three orders of magnitude below the
barrier to tip it on its tipping line at rest (60 kJ on the paper's machine); 0.5 deg/s
of body rate and 5 mm/s of c.g. speed are that motion's rates. The window, 1.5 s, is
longer than the slowest mode's period (the roll at 0.70 Hz: 1.43 s), so a swing passing
through zero speed is not taken for rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .compiled import compile_function
from .coordinates import PAPER_LAYOUT, Layout

# [s] the most settling after the last move that a command simulates, waiting for rest,
# where a task names none ([task] settle_max_s, --settle-max): the paper machine's roll
# decays with a time constant of about 4 s in energy (2.8 % of critical damping, `anchorsim
# modes`), from a few kJ after a slew to 10 J in about 25 s.
DEFAULT_SETTLE_MAX_S = 30.0
# Rows of the window the kinetic energy is evaluated at (every k-th step, k for ~2 ms).
REST_SAMPLE_S = 2e-3


@dataclass(frozen=True)
class RestThresholds:
    """Below all of these over ``window_s``, the machine is at rest."""

    kinetic_energy_J: float = 10.0
    body_rate_deg_s: float = 0.5
    speed_mm_s: float = 5.0
    window_s: float = 1.5


REST = RestThresholds()

# Per energy function: the function and its kinetic energy over n columns, compiled
# (evaluated in CasADi's virtual machine it cost 28 ms a window, a fifth of a judged run).
_KINETIC: dict[int, tuple[ca.Function, ca.Function, dict[int, ca.Function]]] = {}


def kinetic_energies(energy: ca.Function, x: np.ndarray, u: np.ndarray, p: np.ndarray
                     ) -> np.ndarray:
    """The kinetic energy ``T`` of ``(T, V) = energy(x, u, p)`` at each column of ``x``
    (``u`` and ``p`` the same for all) [J]."""
    found = _KINETIC.get(id(energy))
    if found is None or found[0] is not energy:
        xs, us, ps = (ca.SX.sym(n, energy.sparsity_in(i)) for i, n in
                      enumerate(("x", "u", "p")))
        kinetic = ca.Function("kinetic_energy", [xs, us, ps], [energy(xs, us, ps)[0]])
        found = _KINETIC[id(energy)] = (energy, compile_function(kinetic)[0], {})
    _, kinetic, maps = found
    n = x.shape[1]
    if n not in maps:
        maps[n] = kinetic.map(f"kinetic_energy_{n}", "serial", n, [1, 2], [])
    # Through CasADi's buffers: converting the columns to a DM cost 20 times the work.
    buf, run = maps[n].buffer()
    columns = np.ascontiguousarray(x.T, dtype=float)  # column-major x
    u, p = np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(p, dtype=float)
    out = np.empty(n)
    for i, a in enumerate((columns.reshape(-1), u, p)):
        buf.set_arg(i, memoryview(a))
    buf.set_res(0, memoryview(out))
    run()
    return out


@dataclass(frozen=True)
class RestState:
    """How still the machine was over the last window of a run (or since the crane's
    last move, if that is shorter).

    Attributes
    ----------
    at_rest : bool
        Every figure below its threshold.
    kinetic_energy_J, body_rate_deg_s, speed_mm_s : float
        Their maxima over the window.
    window_s : float
        The time the figures cover [s] (the crane still throughout).
    settle_s : float
        The run's time after the crane's last move [s].
    thresholds : RestThresholds
    """

    at_rest: bool
    kinetic_energy_J: float
    body_rate_deg_s: float
    speed_mm_s: float
    window_s: float
    settle_s: float
    thresholds: RestThresholds = REST

    def describe(self) -> str:
        """Words for a verdict's reason."""
        t = self.thresholds
        return (f"still moving {self.settle_s:.1f} s after the crane's last move: over the "
                f"last {self.window_s:.2g} s kinetic energy up to {self.kinetic_energy_J:.3g} J "
                f"(at rest: <= {t.kinetic_energy_J:g}), body rate "
                f"{self.body_rate_deg_s:.3g} deg/s (<= {t.body_rate_deg_s:g}), c.g. speed "
                f"{self.speed_mm_s:.3g} mm/s (<= {t.speed_mm_s:g})")

    def as_dict(self) -> dict[str, Any]:
        return {"at_rest": self.at_rest, "kinetic_energy_max_J": self.kinetic_energy_J,
                "body_rate_max_deg_s": self.body_rate_deg_s, "speed_max_mm_s": self.speed_mm_s,
                "window_s": self.window_s, "settle_s": self.settle_s,
                "thresholds": {"kinetic_energy_J": self.thresholds.kinetic_energy_J,
                               "body_rate_deg_s": self.thresholds.body_rate_deg_s,
                               "speed_mm_s": self.thresholds.speed_mm_s,
                               "window_s": self.thresholds.window_s}}


class RestProbe:
    """Fed the rows of a run's last leg, keeps those of the last window with the crane
    still and says how still the machine is (``state``)."""

    def __init__(self, energy: Any, p: np.ndarray, u_still: np.ndarray, dt: float,
                 still_from_s: float, thresholds: RestThresholds = REST,
                 layout: Layout = PAPER_LAYOUT) -> None:
        self._energy, self._p, self._u = energy, np.asarray(p), np.asarray(u_still)
        rate = layout.rate
        self._body_rates = slice(rate("body_roll"), rate("body_roll") + 3)
        self._body_speed = slice(rate("body_x"), rate("body_x") + 3)
        self._dt, self._still_from = dt, still_from_s
        self.thresholds = thresholds
        self._every = max(1, round(REST_SAMPLE_S / dt))
        self._time = np.empty(0)
        self._states = np.empty((0, 0))
        self._t_end = 0.0

    def feed(self, time: np.ndarray, states: np.ndarray) -> None:
        """Rows of the run in time order (plan time: the leg's start is 0)."""
        if time.size:
            self._t_end = float(time[-1])
        keep = time >= self._still_from - 0.5 * self._dt
        time, states = time[keep], states[keep]
        if not time.size:
            return
        if self._states.size:
            time = np.concatenate([self._time, time])
            states = np.vstack([self._states, states])
        recent = time >= time[-1] - self.thresholds.window_s - 0.5 * self._dt
        self._time, self._states = time[recent], states[recent]

    def state(self) -> RestState:
        """How still the machine was over the window kept."""
        t = self.thresholds
        settle = max(self._t_end - self._still_from, 0.0)
        if not self._time.size:  # the run ended with the crane moving
            return RestState(False, math.inf, math.inf, math.inf, 0.0, settle, t)
        rows = self._states[::-1][:: self._every][::-1]
        kinetic = kinetic_energies(self._energy, rows.T, self._u, self._p)
        rate = float(np.degrees(np.abs(self._states[:, self._body_rates]).max()))
        speed = float(np.linalg.norm(self._states[:, self._body_speed], axis=1).max() * 1e3)
        ke = float(kinetic.max())
        window = float(self._time[-1] - self._time[0])
        still = (ke <= t.kinetic_energy_J and rate <= t.body_rate_deg_s
                 and speed <= t.speed_mm_s)
        return RestState(bool(still), ke, rate, speed, window, settle, t)


__all__ = ["DEFAULT_SETTLE_MAX_S", "REST", "RestProbe", "RestState", "RestThresholds"]
