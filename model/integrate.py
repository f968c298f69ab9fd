"""Fixed-step RK4 over the horizon, folded into compiled blocks of steps.

One compiled block advances ``BLOCK`` steps (``mapaccum``); a Python loop over blocks
feeds inputs and collects states through CasADi's zero-copy buffers, shows progress and
stops a diverging run at the first bad block. The block size is fixed, so one compiled
library serves every horizon, step size and parameter set.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .compiled import compile_function
from .lagrange import Dynamics
from .rk import RK4, ButcherTableau, rk_step

BLOCK = 500


class DivergenceError(RuntimeError):
    """The integration produced non-finite or unphysical states."""


@dataclass(frozen=True)
class Integrator:
    """A compiled block of RK steps for one model, with the model's outputs per step."""

    block: ca.Function
    step: ca.Function  # one step with its outputs: (x1, y1) = step(x0, U, k, h), SX
    nx: int
    nu: int
    nk: int
    ny: int
    steps: int
    nodes: tuple[float, ...]
    compiled: bool


def build_integrator(dynamics: Dynamics, outputs: ca.Function, prescribed: ca.Function,
                     tableau: ButcherTableau = RK4, steps: int = BLOCK,
                     compile: bool = True) -> Integrator:
    """Compile (or load from the cache) a block of ``steps`` RK steps.

    The block is ``(X, Y) = block(x0, U, k, h)``: ``U`` holds the raw inputs at every
    stage time, mapped once per stage time by ``prescribed(u, p)`` to what the
    right-hand side takes; ``X`` the states after each step and ``Y`` the outputs
    ``outputs(x, u, p)`` there (``p`` = the leading entries of ``k``; ``u`` the raw inputs
    at the step's end), so results need no second pass.
    """
    rhs = dynamics.rhs
    step = rk_step(rhs, tableau)
    nx, nk = rhs.sparsity_in(0).numel(), rhs.sparsity_in(2).numel()
    nu = prescribed.sparsity_in(0).numel()
    npar = outputs.sparsity_in(2).numel()
    ny = outputs.sparsity_out(0).numel()
    ns = len(tableau.nodes)
    # One step with its input mapping and outputs as a single SX function, so that the
    # compiler sees straight-line code per step (the time loop itself is not unrolled).
    xs, Us, ks, hs = (ca.SX.sym("x", nx), ca.SX.sym("U", nu, ns), ca.SX.sym("k", nk),
                      ca.SX.sym("h"))
    Up = ca.horzcat(*(prescribed(Us[:, j], ks[:npar]) for j in range(ns)))
    x1 = step(xs, Up, ks, hs)
    y1 = outputs(x1, Us[:, ns - 1], ks[:npar])  # the last node is the step's end (c = 1)
    full = ca.Function("step_out", [xs, Us, ks, hs], [x1, y1], {"cse": True})
    x0 = ca.MX.sym("x0", nx)
    U = ca.MX.sym("U", nu, ns * steps)
    k = ca.MX.sym("k", nk)
    h = ca.MX.sym("h")
    X, Y = full.mapaccum("steps", steps)(x0, U, ca.repmat(k, 1, steps),
                                         ca.repmat(h, 1, steps))
    block = ca.Function(f"rk_block{steps}", [x0, U, k, h], [X, Y], ["x0", "U", "k", "h"],
                        ["X", "Y"])
    compiled = False
    if compile:
        block, compiled = compile_function(block)
    return Integrator(block, full, nx, nu, nk, ny, steps, tableau.nodes, compiled)


def integrate(integ: Integrator, x0: np.ndarray, inputs: Callable[[np.ndarray], np.ndarray],
              k: np.ndarray, h: float, n_steps: int,
              progress: Callable[[int], None] | None = None,
              bound: float = 1e3) -> tuple[np.ndarray, np.ndarray]:
    """States and outputs after each of ``n_steps`` steps of size ``h``.

    Returns ``X`` of shape ``(n_steps + 1, nx)`` (``X[0] = x0``) and ``Y`` of shape
    ``(n_steps, ny)`` (outputs at the end of each step).

    ``inputs(t)`` returns the prescribed inputs at times ``t`` as ``(len(t), nu)``.
    ``progress(n)`` is called after each block with the number of steps done.
    A state that is not finite, or whose magnitude exceeds ``bound``, stops the run with
    ``DivergenceError`` naming the time.
    """
    B = integ.steps
    nodes = np.asarray(integ.nodes)
    out = np.empty((n_steps + 1, integ.nx))
    out[0] = x0
    buf, run = integ.block.buffer()
    xin = np.ascontiguousarray(x0, dtype=float)
    kin = np.ascontiguousarray(k, dtype=float)
    hin = np.array([h])
    res = np.empty(integ.nx * B)
    yres = np.empty(integ.ny * B)
    outy = np.empty((n_steps, integ.ny))
    buf.set_arg(2, memoryview(kin))
    buf.set_arg(3, memoryview(hin))
    buf.set_res(0, memoryview(res))
    buf.set_res(1, memoryview(yres))
    # All stage-time inputs in one vectorised call (padded to whole blocks), laid out as
    # the block wants them: per step, its stages' input columns (column-major).
    n_blocks = -(-n_steps // B)
    t_stage = (np.arange(n_blocks * B)[:, None] + nodes[None, :]) * h
    U_all = inputs(t_stage.ravel())  # (steps * nodes, nu)
    per_block = B * len(nodes)
    done = 0
    while done < n_steps:
        n = min(B, n_steps - done)
        first = done * len(nodes)
        u = np.ascontiguousarray(U_all[first : first + per_block]).ravel()
        buf.set_arg(0, memoryview(xin))
        buf.set_arg(1, memoryview(u))
        run()
        X = res.reshape((integ.nx, B), order="F").T
        bad = ~np.isfinite(X[:n]).all(axis=1) | (np.abs(X[:n]).max(axis=1) > bound)
        if bad.any():
            i = int(np.argmax(bad))
            what = "non-finite" if not np.isfinite(X[i]).all() else "unbounded"
            raise DivergenceError(f"the state became {what} at t = {(done + i + 1) * h:.4f} s")
        out[done + 1 : done + n + 1] = X[:n]
        outy[done : done + n] = yres.reshape((integ.ny, B), order="F").T[:n]
        xin = np.ascontiguousarray(X[n - 1])
        done += n
        if progress is not None:
            progress(done)
    return out, outy
