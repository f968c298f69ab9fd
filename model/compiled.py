"""Compile CasADi functions to native code once, cached on disk under a structural key.

The key hashes the function's serialised expression graph (not the parameter values,
which are inputs), CasADi's version, the compiler flags and this module's edits of the
generated source, so a second run with any parameters loads the shared library in
milliseconds and compiles nothing. Without a C compiler the function runs in CasADi's
virtual machine (about 8x slower) with a warning.

Two edits of CasADi's generated C, each measured (benchmarks/simulate.py): ``fmax`` and
``fmin`` become inline comparisons with the C99 functions' own NaN rule (libm's were 282
calls per RK4 step), and ``-fno-math-errno`` lets ``sqrt`` be one instruction. Neither
changes a value beyond the round-off the compiler's contraction into fused multiply-adds
already moves. ``compile_loop`` writes the time loop itself in C, so a block of steps
runs as the plain C loop does, without the copies of CasADi's nested ``mapaccum``.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import hashlib
import logging
import os
import platform
import re
import shutil
import stat
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)

CFLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fno-semantic-interposition", "-fPIC",
          "-shared")
# C99's fmax/fmin: the larger (smaller) of two numbers, the number when one is NaN.
_INLINE_MINMAX = {
    "return fmax(x, y);": "return x > y ? x : (y == y ? y : x);",
    "return fmin(x, y);": "return x < y ? x : (y == y ? y : x);",
}


def cache_dir() -> Path:
    """Folder of compiled models: ``$ANCHORSIM_CACHE`` or ``~/.cache/anchorsim``."""
    root = os.environ.get("ANCHORSIM_CACHE") or Path.home() / ".cache" / "anchorsim"
    return Path(root)


def compiler() -> str | None:
    """The C compiler to use (``$CC``, else gcc or cc on the PATH), or None."""
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return cc
    return shutil.which("gcc") or shutil.which("cc")


def structural_key(fn: ca.Function) -> str:
    """Hash of the function's structure, CasADi version, compiler flags, this module's
    edits and loops, and the processor (``build_signature``)."""
    h = hashlib.sha256()
    h.update(fn.serialize().encode())
    h.update(build_signature().encode())
    return h.hexdigest()[:20]


@functools.cache
def build_signature() -> str:
    """What compiled code depends on beyond a function's structure: CasADi's version, the
    compiler flags, the text of this module's source edits and C loops, and the processor
    (``-march=native`` code runs only on the processor it was built for)."""
    h = hashlib.sha256()
    for part in (ca.__version__, " ".join(CFLAGS), repr(sorted(_INLINE_MINMAX.items())),
                 _LOOP_C, _ADJOINT_LOOP_C, platform.machine(), _cpu_model()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def trusted(path: Path) -> str | None:
    """Why code at ``path`` (a compiled model or its folder) must not be loaded, or None.

    Loaded code runs with the user's rights, so it must come from a place only the user
    (or root) can change: the file and every folder above it owned by the user or root,
    none writable by others (unless sticky, as ``/tmp``: others can't replace what is in
    it), and the file itself no link."""
    uid = os.geteuid()
    try:
        st = path.lstat()
    except OSError as exc:
        return f"{path}: {exc.strerror}"
    if path.suffix == ".so" and not stat.S_ISREG(st.st_mode):
        return f"{path} is not a regular file"
    real = path.resolve()  # a link's own folders count, and so do its target's
    chain = dict.fromkeys((path, *path.absolute().parents, real, *real.parents))
    for p in chain:
        try:
            st = p.stat()
        except OSError as exc:
            return f"{p}: {exc.strerror}"
        if st.st_uid not in (uid, 0):
            return f"{p} belongs to another user (uid {st.st_uid})"
        others_write = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
        if others_write and not (p not in (path, real) and st.st_mode & stat.S_ISVTX):
            return f"{p} is writable by others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


@functools.cache
def _private_cache() -> Path:
    """A private folder (0700, unpredictable name) for this process's compiled models
    when the cache folder cannot be used; removed at exit."""
    path = Path(tempfile.mkdtemp(prefix="anchorsim-cache-"))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


def _usable_cache() -> Path:
    """The cache folder (made private if new), or this process's private folder when it
    cannot be written or is not the user's alone (with a warning saying why)."""
    folder = cache_dir()
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        why = f"cannot write the model cache {folder} ({exc.strerror or exc})"
    else:
        why = trusted(folder)
        if why is None:
            _remove_stale_temporaries(folder)
            return folder
        why = f"will not load compiled code from {folder}: {why}"
    fallback = _private_cache()
    log.warning("%s; compiling into the private folder %s for this run (set ANCHORSIM_CACHE "
                "to a folder only you can write to keep compiled models)", why, fallback)
    return fallback


STALE_TMP_S = 24 * 3600.0  # a temporary is stale after this, whoever wrote it
DEAD_WRITER_TMP_S = 600.0  # ... and after this if its pid is gone here (a compile or a
# pickle takes well under a minute; a writer on another host sharing the cache, or in
# another pid namespace, looks gone from here)
_TMP_NAME = re.compile(r"[A-Za-z0-9_.-]+_[0-9a-f]{16,64}\.([0-9]{1,10})\.tmp")


@functools.cache
def _remove_stale_temporaries(folder: Path) -> None:
    """Once per process and folder: remove what writers killed mid-write left (the
    ``NAME_KEY.PID.tmp`` of ``_build_library`` and ``build_cache.cached_build``, written
    before an atomic rename): regular files of this user, older than
    ``DEAD_WRITER_TMP_S`` with their pid gone, or older than ``STALE_TMP_S``."""
    now = time.time()
    for tmp in folder.glob("*.tmp"):
        match = _TMP_NAME.fullmatch(tmp.name)
        if match is None or int(match[1]) == os.getpid():
            continue
        try:
            st = tmp.lstat()
            if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid():
                continue
            age = now - st.st_mtime
            if age > STALE_TMP_S or (age > DEAD_WRITER_TMP_S and not _alive(int(match[1]))):
                tmp.unlink()
        except (OSError, ValueError, OverflowError):  # gone meanwhile, or not ours: leave it
            continue


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs here (another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _edit_source(src: Path) -> None:
    """Inline CasADi's ``fmax``/``fmin`` helpers (they call libm's, not inlined)."""
    text = src.read_text()
    for old, new in _INLINE_MINMAX.items():
        text = text.replace(old, new)
    src.write_text(text)


def _cached_library(name: str, key: str) -> Path | None:
    """The cached library of ``name`` and ``key`` if present and safe to load, else None
    (an unsafe one is removed with a warning, to be compiled anew)."""
    lib = _usable_cache() / f"{name}_{key}.so"
    if lib.exists() or lib.is_symlink():
        why = trusted(lib)
        if why is None:
            return lib
        log.warning("will not load %s (%s); compiling it anew", lib, why)
        with contextlib.suppress(OSError):  # in the user's own folder: safe to replace
            lib.unlink()
    return None


def _build_library(fn: ca.Function, name: str, key: str, extra_c: str = "") -> Path:
    """Generate ``fn``'s C (plus ``extra_c``), compile it and publish it in the cache."""
    cc = compiler()
    assert cc is not None
    lib = _usable_cache() / f"{name}_{key}.so"
    with tempfile.TemporaryDirectory(prefix="anchorsim-cg-") as tmp:
        src = Path(tmp) / f"{name}.c"
        gen = ca.CodeGenerator(src.name, {"with_header": False})
        gen.add(fn)
        gen.generate(tmp + os.sep)
        _edit_source(src)
        if extra_c:
            src.write_text(src.read_text() + extra_c)
        out = Path(tmp) / lib.name
        log.info("compiling %s (%s) once; cached in %s", name, key, lib.parent)
        subprocess.run([cc, *CFLAGS, str(src), "-o", str(out), "-lm"], check=True,
                       capture_output=True)
        # Atomic publish: a concurrent run sees either no library or a complete one.
        tmp_lib = lib.with_suffix(f".{os.getpid()}.tmp")
        shutil.copyfile(out, tmp_lib)
        tmp_lib.chmod(0o700)
        os.replace(tmp_lib, lib)
    return lib


def _no_compiler_warning() -> None:
    log.warning("no C compiler found: running the model in CasADi's virtual machine "
                "(~8x slower); install gcc for full speed")


def compile_function(fn: ca.Function) -> tuple[ca.Function, bool]:
    """A native-code version of ``fn`` (from the cache when present).

    Returns
    -------
    (function, compiled)
        ``compiled`` is False when no compiler was available and ``fn`` itself is returned.
    """
    key = structural_key(fn)
    lib = _cached_library(fn.name(), key)
    if lib is None:
        if compiler() is None:
            _no_compiler_warning()
            return fn, False
        lib = _build_library(fn, fn.name(), key)
    return ca.external(fn.name(), str(lib)), True


_LOOP_C = """
#include <stdlib.h>
/* anchorsim: n steps of {step} in a plain loop, each step's state and outputs written
   straight into column i of X and Y (no copies); step i reads its {nw} inputs from
   W + i * w_stride (w_stride < {nw}: steps share inputs, as RK4's last stage time is the
   next step's first), k and h are the same for every step. Returns the step's error
   code, 0 when all went well. */
CASADI_SYMBOL_EXPORT int {loop}(const casadi_real* x0, const casadi_real* W,
    const casadi_real* k, const casadi_real* h, casadi_real* X, casadi_real* Y,
    long long n, long long w_stride) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * {sz_iw});
  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * {sz_w});
  long long i;
  int flag = !iw || !w;
  for (i = 0; i < n && !flag; ++i) {{
    arg[0] = i ? X + (i - 1) * {nx} : x0;
    arg[1] = W + i * w_stride;
    arg[2] = k;
    arg[3] = h;
    res[0] = X + i * {nx};
    res[1] = Y + i * {ny};
    flag = {step}(arg, res, iw, w, 0);
  }}
  free(iw);
  free(w);
  return flag;
}}
"""

_ADJOINT_LOOP_C = """
#include <stdlib.h>
/* anchorsim: the reverse sweep of n steps of {step} through the stored states X (row i
   the state before step i), for m = {m} seed directions at once: per step, the seeds on
   its end state (aX[d, i + 1], plus what the later steps carried back) and on its outputs
   (aY[d, i]) go through {rev}, the step's reverse mode; the derivative with respect to
   the step's start state is carried on, the one with respect to k summed in gk. aX is
   m x (n + 1) x nx and aY m x n x ny, row-major, as the caller keeps them; W as the
   forward loop's. Steps i1 - 1 down to i0 (a block at a time: the caller stays
   responsive to Ctrl-C between blocks). */
CASADI_SYMBOL_EXPORT int {loop}(const casadi_real* X, const casadi_real* W,
    const casadi_real* k, const casadi_real* h, const casadi_real* aX,
    const casadi_real* aY, casadi_real* carry, casadi_real* gk, long long n,
    long long w_stride, long long i0, long long i1) {{
  const casadi_real* arg[{sz_arg}];
  casadi_real* res[{sz_res}];
  casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * {sz_iw});
  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * {sz_w});
  casadi_real seed[{mx}], seed_y[{my}], ak[{mk}];
  long long i;
  int d, j, flag = !iw || !w;
  for (i = i1 - 1; i >= i0 && !flag; --i) {{
    for (d = 0; d < {m}; ++d) {{
      for (j = 0; j < {nx}; ++j)
        seed[d * {nx} + j] = aX[(d * (n + 1) + i + 1) * {nx} + j] + carry[d * {nx} + j];
      for (j = 0; j < {ny}; ++j) seed_y[d * {ny} + j] = aY[(d * n + i) * {ny} + j];
    }}
    arg[0] = X + i * {nx};
    arg[1] = W + i * w_stride;
    arg[2] = k;
    arg[3] = h;
    arg[4] = 0;
    arg[5] = 0;
    arg[6] = seed;
    arg[7] = seed_y;
    res[0] = carry;
    res[1] = 0;
    res[2] = ak;
    res[3] = 0;
    flag = {rev}(arg, res, iw, w, 0);
    for (j = 0; j < {mk}; ++j) gk[j] += ak[j];
  }}
  free(iw);
  free(w);
  return flag;
}}
"""


def _check(arrays: dict[str, tuple[np.ndarray, int]]) -> None:
    """Each array C-contiguous float64 with at least its size: the C loops read and write
    through bare pointers, without CasADi's checks."""
    for name, (a, size) in arrays.items():
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64
                and a.flags.c_contiguous and a.size >= size):
            raise ValueError(f"native loop: {name} must be a C-contiguous float64 array of "
                             f"at least {size} numbers")


def _step_sizes(step: ca.Function) -> tuple[int, int, int, int]:
    """``(nx, nw, nk, ny)`` of a dense step ``(x, w, k, h) -> (x1, y)``."""
    if not all(step.sparsity_in(i).is_dense() for i in range(4)) or not all(
            step.sparsity_out(i).is_dense() for i in range(2)):
        raise ValueError(f"{step.name()}: a native loop needs dense inputs and outputs")
    return (step.sparsity_in(0).numel(), step.sparsity_in(1).numel(),
            step.sparsity_in(2).numel(), step.sparsity_out(1).numel())


def _work_sizes(fn: ca.Function) -> dict[str, int]:
    return {"sz_arg": max(fn.sz_arg(), 8), "sz_res": max(fn.sz_res(), 4),
            "sz_iw": max(fn.sz_iw(), 1), "sz_w": max(fn.sz_w(), 1)}


def _native(fn: ca.Function, name: str, key: str, template: str, n_pointers: int,
            n_ints: int, **sizes: int) -> tuple[Path, ctypes._CFuncPtr] | None:
    """The library of ``fn`` with ``template`` (a loop named ``name``) appended, from the
    cache or compiled now, and its loop loaded; None without a C compiler."""
    lib = _cached_library(name, key)
    if lib is None:
        if compiler() is None:
            return None
        extra = template.format(loop=name, **sizes, **_work_sizes(fn))
        lib = _build_library(fn, name, key, extra)
    loop = getattr(ctypes.CDLL(str(lib)), name)
    loop.restype = ctypes.c_int
    loop.argtypes = [ctypes.c_void_p] * n_pointers + [ctypes.c_longlong] * n_ints
    return lib, loop


@dataclass(frozen=True, eq=False)
class _NativeStep:
    """A loop in C over a step ``(x, w, k, h) -> (x1, y)`` of these sizes, loaded from
    ``path``."""

    nx: int
    nw: int
    nk: int
    ny: int
    path: Path
    _fn: ctypes._CFuncPtr

    _what = "loop"  # for the message when the compiled code fails

    def _run(self, *args: int) -> None:
        if self._fn(*args):
            raise RuntimeError(f"the compiled {self._what} in {self.path} failed")


class NativeLoop(_NativeStep):
    """``n`` steps of a step function ``(x, w, k, h) -> (x1, y)`` in compiled C.

    Call with C-contiguous float64 arrays: ``x0`` (nx), ``W`` (step i's nw inputs from
    number ``i * w_stride``; default nw), ``k`` (nk), ``h`` (1), and the results ``X``
    (n × nx) and ``Y`` (n × ny), written in place.
    """

    _what = "step"

    def __call__(self, x0, W, k, h, X, Y, n: int, w_stride: int | None = None) -> None:
        w_stride = self.nw if w_stride is None else w_stride
        _check({"x0": (x0, self.nx), "W": (W, (n - 1) * w_stride + self.nw), "h": (h, 1),
                "X": (X, n * self.nx), "Y": (Y, n * self.ny)})
        if k.size != self.nk:
            raise ValueError(f"native loop: k has {k.size} numbers, not {self.nk}")
        _check({"k": (k, self.nk)})
        self._run(x0.ctypes.data, W.ctypes.data, k.ctypes.data, h.ctypes.data,
                  X.ctypes.data, Y.ctypes.data, n, w_stride)


def compile_loop(step: ca.Function, key: str | None = None) -> NativeLoop | None:
    """A ``NativeLoop`` over ``step`` (from the cache when present), or None without a C
    compiler. ``step`` is ``(x, w, k, h) -> (x1, y)``, dense, as ``build_integrator``'s;
    ``key`` its ``structural_key``, when known (computing it costs 0.05 s)."""
    nx, nw, nk, ny = _step_sizes(step)
    name = f"{step.name()}_loop"
    found = _native(step, name, key or structural_key(step), _LOOP_C, 6, 2,
                    step=step.name(), nx=nx, nw=nw, ny=ny)
    return None if found is None else NativeLoop(nx, nw, nk, ny, *found)


@dataclass(frozen=True, eq=False)
class NativeAdjoint(_NativeStep):
    """The reverse sweep of a ``NativeLoop``'s ``n`` steps for ``m`` seed directions.

    Call with C-contiguous float64 arrays: the states ``X`` ((n + 1) × nx), ``W``
    (n × nw), ``k``, ``h`` (1), the seeds ``aX`` (m × (n + 1) × nx) and ``aY``
    (m × n × ny), and the results ``carry`` (m × nx: in, the seed already carried onto
    the last state, usually zeros; out, the derivative with respect to ``X[0]`` less its
    own seed) and ``gk`` (m × nk, summed into).
    """

    m: int
    _what = "adjoint"

    def __call__(self, X, W, k, h, aX, aY, carry, gk, n: int, w_stride: int | None = None,
                 steps: tuple[int, int] | None = None) -> None:
        """``steps`` = (i0, i1): only steps i1 - 1 down to i0 (default: all n)."""
        m = self.m
        i0, i1 = steps if steps is not None else (0, n)
        if not 0 <= i0 <= i1 <= n:
            raise ValueError(f"native adjoint: steps {i0}..{i1} outside 0..{n}")
        w_stride = self.nw if w_stride is None else w_stride
        _check({"X": (X, (n + 1) * self.nx), "W": (W, (n - 1) * w_stride + self.nw),
                "h": (h, 1),
                "aX": (aX, m * (n + 1) * self.nx), "aY": (aY, m * n * self.ny),
                "carry": (carry, m * self.nx), "gk": (gk, m * self.nk)})
        if k.size != self.nk or aX.size != m * (n + 1) * self.nx or aY.size != m * n * self.ny:
            raise ValueError("native adjoint: k, aX or aY of the wrong size")
        _check({"k": (k, self.nk)})
        self._run(X.ctypes.data, W.ctypes.data, k.ctypes.data, h.ctypes.data,
                  aX.ctypes.data, aY.ctypes.data, carry.ctypes.data, gk.ctypes.data, n,
                  w_stride, i0, i1)


def compile_adjoint_loop(step: ca.Function, m: int) -> NativeAdjoint | None:
    """A ``NativeAdjoint`` of ``step`` for ``m`` directions (from the cache when present),
    or None without a C compiler. The step's reverse mode recomputes the step from its
    stored start state, so the sweep needs the forward run's states and nothing else."""
    nx, nw, nk, ny = _step_sizes(step)
    rev = step.reverse(m)
    name = f"{step.name()}_adjoint{m}_loop"
    found = _native(rev, name, structural_key(rev), _ADJOINT_LOOP_C, 8, 4,
                    step=step.name(), rev=rev.name(), m=m, nx=nx, nw=nw, ny=ny,
                    mx=m * nx, my=m * ny, mk=m * nk)
    return None if found is None else NativeAdjoint(nx, nw, nk, ny, *found, m=m)
