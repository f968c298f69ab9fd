"""The prescribed inputs of a run: the four links' angles, rates and accelerations from a
motion plan, sampled at the integrator's stage times; and ``SampledInputs``, which keeps
them for the next run of the same plan and step (a batch of runs samples each leg once)."""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from anchorsim.trajectories import LINK_NAMES, MotionPlan

Inputs = Callable[[np.ndarray], np.ndarray]


def plan_inputs(plan: MotionPlan) -> Inputs:
    """``u(t) = [theta; theta'; theta'']`` of the four links; at rest after the plan."""

    def u(t: np.ndarray) -> np.ndarray:
        s = plan.sample(t)
        return np.hstack([s.q, s.qd, s.qdd])

    return u


def parked_inputs(plan: MotionPlan) -> np.ndarray:
    """Link inputs of the parked machine: the plan's start pose, every rate zero.

    The initial equilibrium is that of the crane at rest before it moves, even when a link
    starts at t = 0 (its acceleration steps up at that instant).
    """
    u = plan_inputs(plan)(np.array([0.0]))[0].copy()
    u[4:] = 0.0
    return u


def plan_key(plan: MotionPlan) -> tuple:
    """What a plan's samples depend on: every link's motion, exactly (not its name)."""
    return (plan.duration, tuple(dataclasses.astuple(plan.links[n]) for n in LINK_NAMES))


# The samples kept [bytes]: a judged baseline run at 0.5 ms samples about 5 MB in all
# (its leg and the chunks it grows by while it settles), a 10-cycle run about 40 MB.
KEEP_BYTES = 64 * 2**20


class SampledInputs:
    """Plans' inputs sampled once for many runs: a run asking for the same plan's inputs at
    the same times (bit for bit: their digest) gets the array sampled before, read-only. The oldest
    samples go once more than ``keep_bytes`` are kept. Safe to share between threads (a
    Dask worker may run several points at once)."""

    def __init__(self, keep_bytes: int = KEEP_BYTES) -> None:
        self._lock = threading.Lock()
        self._kept: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self._bytes, self._limit = 0, keep_bytes
        self.hits = self.misses = 0

    def of(self, plan: MotionPlan) -> Inputs:
        """``plan_inputs(plan)``, remembered."""
        key, sample = plan_key(plan), plan_inputs(plan)

        def u(t: np.ndarray) -> np.ndarray:
            t = np.ascontiguousarray(t, dtype=float)
            k = (key, t.shape, hashlib.blake2b(t, digest_size=20).digest())
            with self._lock:
                found = self._kept.get(k)
                if found is not None:
                    self.hits += 1
                    self._kept.move_to_end(k)
                    return found
                self.misses += 1
            found = np.ascontiguousarray(sample(t), dtype=float)  # outside the lock
            found.flags.writeable = False
            with self._lock:
                self._keep(k, found)
            return found

        return u

    def _keep(self, k: tuple, a: np.ndarray) -> None:
        if a.nbytes > self._limit or k in self._kept:  # (another thread sampled it too)
            return
        self._kept[k] = a
        self._bytes += a.nbytes
        while self._bytes > self._limit:
            _, old = self._kept.popitem(last=False)
            self._bytes -= old.nbytes


__all__ = ["Inputs", "SampledInputs", "parked_inputs", "plan_inputs", "plan_key"]
