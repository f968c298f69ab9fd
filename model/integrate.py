"""Fixed-step RK4 over the horizon, folded into compiled blocks of steps.

One compiled block advances ``BLOCK`` steps: a loop in C over the generated step
(``compiled.compile_loop``), or, without a C compiler, CasADi's ``mapaccum`` in its
virtual machine. A Python loop over blocks feeds inputs and collects states in place,
shows progress and stops a diverging run at the first bad block. The block size is
fixed, so one compiled library serves every horizon, step size and parameter set.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from fractions import Fraction

import casadi as ca
import numpy as np

from .build_cache import MODEL_SOURCES, cached_build
from .compiled import (
    NativeAdjoint,
    NativeLoop,
    compile_adjoint_loop,
    compile_function,
    compile_loop,
    structural_key,
)
from .lagrange import Dynamics
from .rk import RK4, ButcherTableau, rk_step

BLOCK = 500


class DivergenceError(RuntimeError):
    """The integration produced non-finite or unphysical states."""


@dataclass(frozen=True)
class Drive:
    """How a block's per-stage input ``w`` becomes the model's raw inputs ``u = fn(w, d)``.

    ``w`` (``nw`` numbers) is given at every stage time, ``d`` (``nd`` numbers) is constant
    over the run and passed after the model's constants in ``k``. Without a drive, ``w`` is
    ``u`` itself (sampled outside); the optimiser's drive computes the link motion from the
    time into the operation and its direction (``w``, ``optimize.evaluate.Horizon``) and
    the timing variables (``d``) inside the compiled block.
    """

    fn: Callable[[ca.SX, ca.SX], ca.SX]
    nw: int
    nd: int


@dataclass(frozen=True)
class Integrator:
    """A compiled block of RK steps for one model, with the model's outputs per step.

    ``nu`` is the number of per-stage inputs the block takes (``w``) and ``nk`` the length
    of its constant vector (the model's constants, then the drive's); ``native`` is the
    step's loop in C and ``native_adjoint`` its reverse sweep for ``adjoint_directions``
    seed directions. Without a C compiler, ``block`` (CasADi's ``mapaccum`` of the step)
    and ``adjoint`` (its reverse mode) do their work, made from the step when first asked
    for (``vm_block`` and ``vm_adjoint``: those compiled as CasADi functions, if any).
    """

    step: ca.Function  # one step with its outputs: (x1, y1) = step(x0, W, k, h), SX
    nx: int
    nu: int
    nk: int
    ny: int
    steps: int
    nodes: tuple[float, ...]
    compiled: bool
    adjoint_directions: int = 0
    native: NativeLoop | None = None
    native_adjoint: NativeAdjoint | None = None
    vm_block: ca.Function | None = None
    vm_adjoint: ca.Function | None = None

    @functools.cached_property
    def block(self) -> ca.Function:
        """``(X, Y) = block(x0, W, k, h)``: ``steps`` steps (``build_integrator``)."""
        if self.vm_block is not None:
            return self.vm_block
        full, steps = self.step, self.steps
        x0 = ca.MX.sym("x0", self.nx)
        W = ca.MX.sym("W", full.sparsity_in(1).size1(), full.sparsity_in(1).size2() * steps)
        k = ca.MX.sym("k", self.nk)
        h = ca.MX.sym("h")
        X, Y = full.mapaccum("steps", steps)(x0, W, ca.repmat(k, 1, steps),
                                             ca.repmat(h, 1, steps))
        name = full.name().removesuffix("_step")
        return ca.Function(f"{name}{steps}", [x0, W, k, h], [X, Y], ["x0", "W", "k", "h"],
                           ["X", "Y"])

    @functools.cached_property
    def adjoint(self) -> ca.Function | None:
        """The block's reverse mode for ``adjoint_directions`` directions, if any."""
        if self.vm_adjoint is not None:
            return self.vm_adjoint
        m = self.adjoint_directions
        return self.block.reverse(m) if m else None


def build_integrator(dynamics: Dynamics, outputs: ca.Function, prescribed: ca.Function,
                     tableau: ButcherTableau = RK4, steps: int = BLOCK,
                     compile: bool = True, drive: Drive | None = None,
                     name: str = "rk_block", adjoint_directions: int = 0) -> Integrator:
    """Compile (or load from the cache) a block of ``steps`` RK steps.

    The block is ``(X, Y) = block(x0, W, k, h)``: ``W`` holds the per-stage inputs at every
    stage time (the raw inputs, or what ``drive`` maps to them), mapped once per stage time
    by ``prescribed(u, p)`` to what the right-hand side takes; ``X`` the states after each
    step and ``Y`` the outputs ``outputs(x, u, p)`` there (``p`` = the leading entries of
    ``k``; ``u`` the raw inputs at the step's end), so results need no second pass. With
    ``adjoint_directions`` > 0 the block's adjoint is compiled too (``integrate_adjoint``).
    """
    rhs = dynamics.rhs
    step = rk_step(rhs, tableau)
    nx, nk = rhs.sparsity_in(0).numel(), rhs.sparsity_in(2).numel()
    nu_raw = prescribed.sparsity_in(0).numel()
    npar = outputs.sparsity_in(2).numel()
    ny = outputs.sparsity_out(0).numel()
    ns = len(tableau.nodes)
    nw, nd = (drive.nw, drive.nd) if drive is not None else (nu_raw, 0)
    # One step with its input mapping and outputs as a single SX function, so that the
    # compiler sees straight-line code per step (the time loop itself is not unrolled).
    xs, Ws, ks, hs = (ca.SX.sym("x", nx), ca.SX.sym("W", nw, ns), ca.SX.sym("k", nk + nd),
                      ca.SX.sym("h"))
    U = [drive.fn(Ws[:, j], ks[nk:]) if drive is not None else Ws[:, j] for j in range(ns)]
    Up = ca.horzcat(*(prescribed(U[j], ks[:npar]) for j in range(ns)))
    x1 = step(xs, Up, ks[:nk], hs)
    y1 = outputs(x1, U[ns - 1], ks[:npar])  # the last node is the step's end (c = 1)
    full = ca.Function(f"{name}_step", [xs, Ws, ks, hs], [x1, y1], {"cse": True})
    integ = Integrator(full, nx, nw, nk + nd, ny, steps, tableau.nodes, False,
                       adjoint_directions)
    return compile_integrator(integ) if compile else integ


def cached_integrator(name: str, args: tuple, build: Callable[[], Integrator],
                      packages: tuple[str, ...] = MODEL_SOURCES, compile: bool = True
                      ) -> Integrator:
    """``build()`` (an uncompiled ``build_integrator``) kept on disk with its step's key
    (``model.build_cache``: ``name``, ``args`` and the source of ``packages``), then
    compiled (``compile_integrator``) unless ``compile`` is False."""
    def make() -> tuple[Integrator, str]:
        integ = build()
        return integ, structural_key(integ.step)

    integ, key = cached_build(name, args, make, packages)
    return compile_integrator(integ, key) if compile else integ


def compile_integrator(integ: Integrator, step_key: str | None = None) -> Integrator:
    """``integ`` with its native loops (from the cache when present; ``step_key``: the
    step's ``compiled.structural_key`` when known), or, without a C compiler, with its
    block and adjoint compiled as CasADi functions where possible."""
    native = compile_loop(integ.step, step_key)
    if native is not None:
        m = integ.adjoint_directions
        return replace(integ, compiled=True, native=native,
                       native_adjoint=compile_adjoint_loop(integ.step, m) if m else None)
    block, compiled = compile_function(integ.block)
    adjoint = compile_function(integ.adjoint)[0] if integ.adjoint is not None else None
    return replace(integ, vm_block=block, vm_adjoint=adjoint, compiled=compiled)


def stage_times(integ: Integrator, h: float, n_steps: int) -> np.ndarray:
    """Every stage time of ``n_steps`` steps, padded to whole blocks, step by step."""
    n_blocks = -(-n_steps // integ.steps)
    return ((np.arange(n_blocks * integ.steps)[:, None] + np.asarray(integ.nodes)[None, :])
            * h).ravel()


def _node_grid(integ: Integrator) -> tuple[int, list[int]] | None:
    """The stage nodes as whole offsets on a grid of ``1 / grid`` step, or None."""
    grid = math.lcm(*(Fraction(c).limit_denominator(1000).denominator for c in integ.nodes))
    offsets = [round(c * grid) for c in integ.nodes]
    if any(abs(o - c * grid) > 1e-12 for o, c in zip(offsets, integ.nodes, strict=True)):
        return None
    return grid, offsets


def _distinct_inputs(integ: Integrator, inputs: Callable[[np.ndarray], np.ndarray],
                     h: float, n_steps: int) -> tuple[np.ndarray, int] | None:
    """``inputs`` at the distinct stage times of ``n_steps`` steps (padded to whole blocks)
    and the rows a step advances, when each step's stage times are consecutive rows
    (RK4's 0, 1/2, 1 on a grid of half steps): a step's stage inputs are then ``rows``
    consecutive rows, read in place by the native loops. Else None."""
    layout = _node_grid(integ)
    if layout is None or layout[1] != list(range(len(integ.nodes))):
        return None
    grid = layout[0]
    n = -(-n_steps // integ.steps) * integ.steps
    times = np.arange(n * grid + len(integ.nodes)) * (h / grid)
    return np.ascontiguousarray(inputs(times), dtype=float), grid


def _native_inputs(integ: Integrator, inputs: Callable[[np.ndarray], np.ndarray], h: float,
                   n_steps: int) -> tuple[np.ndarray, int, int | None]:
    """Stage inputs for the native loops: the array, the rows a step advances and the
    numbers it advances (None: the loop's default, a step's own inputs), shared between
    steps where ``_distinct_inputs`` allows."""
    shared = _distinct_inputs(integ, inputs, h, n_steps)
    if shared is not None:
        W, rows = shared
        return W, rows, rows * W.shape[1]
    W = np.ascontiguousarray(stage_inputs(integ, inputs, h, n_steps), dtype=float)
    return W, len(integ.nodes), None


def stage_inputs(integ: Integrator, inputs: Callable[[np.ndarray], np.ndarray], h: float,
                 n_steps: int) -> np.ndarray:
    """``inputs`` at every stage time (``stage_times``), each distinct time sampled once:
    RK4's last stage is the next step's first, so a third of the samples repeat."""
    layout = _node_grid(integ)
    if layout is None:
        return inputs(stage_times(integ, h, n_steps))
    grid, offsets = layout
    n_blocks = -(-n_steps // integ.steps)
    n = n_blocks * integ.steps
    index = (np.arange(n)[:, None] * grid + np.asarray(offsets)[None, :]).ravel()
    distinct = inputs(np.arange(n * grid + max(offsets) + 1) * (h / grid))
    return distinct[index]


def integrate(integ: Integrator, x0: np.ndarray, inputs: Callable[[np.ndarray], np.ndarray],
              k: np.ndarray, h: float, n_steps: int,
              progress: Callable[[int], None] | None = None,
              bound: float = 1e3,
              stop: Callable[[np.ndarray], int | None] | None = None,
              t0: float = 0.0,
              ) -> tuple[np.ndarray, np.ndarray]:
    """States and outputs after each of ``n_steps`` steps of size ``h`` (``t0``: the time
    of ``x0``, for messages; ``inputs`` take the time from ``x0``).

    Returns ``X`` of shape ``(n_steps + 1, nx)`` (``X[0] = x0``) and ``Y`` of shape
    ``(n_steps, ny)`` (outputs at the end of each step).

    ``inputs(t)`` returns the prescribed inputs at times ``t`` as ``(len(t), nu)``.
    ``progress(n)`` is called after each block with the number of steps done.
    A state that is not finite, or whose magnitude exceeds ``bound``, stops the run with
    ``DivergenceError`` naming the time. ``stop(Y_block)`` may end the run early (a
    physical end such as the machine tipping over): it returns the index within the block
    of the first step to stop at, or None; the arrays then end at that step.
    """
    B = integ.steps
    nodes = integ.nodes
    n_blocks = -(-n_steps // B)
    # The block writes its states straight into the result: its (nx, B) column-major
    # output is the C-ordered (B, nx) rows of ``out`` (padded to whole blocks).
    out = np.empty((n_blocks * B + 1, integ.nx))
    out[0] = x0
    outy = np.empty((n_blocks * B, integ.ny))
    kin = np.ascontiguousarray(k, dtype=float)
    hin = np.array([h])
    native = integ.native
    if native is None:
        buf, run = integ.block.buffer()
        buf.set_arg(2, memoryview(kin))
        buf.set_arg(3, memoryview(hin))
    # All stage-time inputs in one vectorised call (padded to whole blocks), laid out as
    # the block wants them: per step, its stages' input columns (column-major); for the
    # native loop each distinct time once, a step reading its rows in place.
    if native is not None:
        U_all, rows, w_stride = _native_inputs(integ, inputs, h, n_steps)
    else:
        U_all = np.ascontiguousarray(stage_inputs(integ, inputs, h, n_steps), dtype=float)
        rows = len(nodes)
    per_block = B * len(nodes)
    done = 0
    while done < n_steps:
        n = min(B, n_steps - done)
        first = done * rows
        if native is not None:
            native(out[done], U_all[first:].reshape(-1), kin, hin,
                   out[done + 1 : done + B + 1], outy[done : done + B], n, w_stride)
        else:
            buf.set_arg(0, memoryview(out[done]))
            buf.set_arg(1, memoryview(U_all[first : first + per_block].reshape(-1)))
            buf.set_res(0, memoryview(out[done + 1 : done + B + 1].reshape(-1)))
            buf.set_res(1, memoryview(outy[done : done + B].reshape(-1)))
            run()
        X = out[done + 1 : done + n + 1]
        if not np.isfinite(X).all() or np.abs(X).max() > bound:
            bad = ~np.isfinite(X).all(axis=1) | (np.abs(X).max(axis=1) > bound)
            i = int(np.argmax(bad))
            what = "non-finite" if not np.isfinite(X[i]).all() else "unbounded"
            raise DivergenceError(f"the state became {what} at t = "
                                  f"{t0 + (done + i + 1) * h:.4f} s")
        if stop is not None and (i := stop(outy[done : done + n])) is not None:
            n_steps = done + i + 1
            break
        done += n
        if progress is not None:
            progress(done)
    return out[: n_steps + 1], outy[:n_steps]


def integrate_adjoint(integ: Integrator, X: np.ndarray, inputs: Callable[[np.ndarray], np.ndarray],
                      k: np.ndarray, h: float, aX: np.ndarray, aY: np.ndarray,
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Reverse-mode sweep through a run of ``integrate``: gradients w.r.t. ``x0`` and ``k``.

    ``X`` are the run's states (``(n + 1, nx)``); ``aX`` (``(m, n + 1, nx)``) and ``aY``
    (``(m, n, ny)``) the derivatives of ``m`` scalar functions of the states and outputs
    (``m = integ.adjoint_directions``). With the native adjoint, the step's reverse mode
    runs backwards over the stored states, each step recomputed from its start state;
    without it, blocks are swept backwards from the end, each recomputed from its stored
    start state inside CasADi's adjoint (two-level checkpointing).
    Returns ``(m, nx)`` and ``(m, nk)``.
    """
    if not integ.adjoint_directions:
        raise ValueError("this integrator was built without an adjoint")
    B, m = integ.steps, integ.adjoint_directions
    n = X.shape[0] - 1
    if aX.shape != (m, n + 1, integ.nx) or aY.shape != (m, n, integ.ny):
        raise ValueError(f"seeds must be ({m}, {n + 1}, {integ.nx}) and ({m}, {n}, {integ.ny})")
    if integ.native_adjoint is not None:
        W, _, w_stride = _native_inputs(integ, inputs, h, n)
        carry = np.zeros((m, integ.nx))
        gk = np.zeros((m, integ.nk))
        c = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731 (no copy if it is)
        args = (c(X), W.reshape(-1), c(k), np.array([h]), c(aX), c(aY), carry, gk, n,
                w_stride)
        for b in reversed(range(-(-n // B))):  # a block a call: Ctrl-C is heard between
            integ.native_adjoint(*args, steps=(b * B, min((b + 1) * B, n)))
        return carry + aX[:, 0], gk
    nb = -(-n // B)
    aXp = np.zeros((m, nb * B + 1, integ.nx))
    aXp[:, : n + 1] = aX
    aYp = np.zeros((m, nb * B, integ.ny))
    aYp[:, :n] = aY
    W = stage_inputs(integ, inputs, h, n)
    per_block = B * len(integ.nodes)
    carry = np.zeros((m, integ.nx))
    gk = np.zeros((m, integ.nk))
    empty_X, empty_Y = ca.DM(ca.Sparsity(integ.nx, B)), ca.DM(ca.Sparsity(integ.ny, B))
    for b in reversed(range(nb)):
        w = W[b * per_block : (b + 1) * per_block].T
        sX = aXp[:, b * B + 1 : (b + 1) * B + 1].transpose(0, 2, 1).copy()  # (m, nx, B)
        sX[:, :, -1] += carry
        sY = aYp[:, b * B : (b + 1) * B].transpose(0, 2, 1)
        # CasADi stacks the seed directions side by side: (nx, m * B).
        out = integ.adjoint(X[b * B], w, k, h, empty_X, empty_Y, np.hstack(list(sX)),
                            np.hstack(list(sY)))
        carry = np.asarray(out[0]).reshape(integ.nx, m, order="F").T
        gk += np.asarray(out[2]).reshape(-1, m, order="F").T
    return carry + aXp[:, 0], gk
