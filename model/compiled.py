"""Compile CasADi functions to native code once, cached on disk under a structural key.

The key hashes the function's serialised expression graph (not the parameter values,
which are inputs), CasADi's version and the compiler flags, so a second run with any
parameters loads the shared library in milliseconds and compiles nothing. Without a C
compiler the function runs in CasADi's virtual machine (about 8x slower) with a warning.
"""

from __future__ import annotations

import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

CFLAGS = ("-O3", "-march=native", "-fPIC", "-shared")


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
    """Hash of the function's structure, CasADi version and compiler flags."""
    h = hashlib.sha256()
    h.update(fn.serialize().encode())
    h.update(ca.__version__.encode())
    h.update(" ".join(CFLAGS).encode())
    # -march=native code runs only on the processor it was built for.
    h.update(f"{platform.machine()} {_cpu_model()}".encode())
    return h.hexdigest()[:20]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _writable(lib: Path) -> Path:
    """``lib``, or the same name in a temporary cache when its folder cannot be written
    (a read-only home, a full disk): the run goes on, compiling once per process."""
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        probe = lib.parent / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return lib
    except OSError as exc:
        fallback = Path(tempfile.gettempdir()) / f"anchorsim-cache-{os.getuid()}"
        fallback.mkdir(parents=True, exist_ok=True)
        log.warning("cannot write the model cache %s (%s); using %s for this run (set "
                    "ANCHORSIM_CACHE to a writable folder to keep compiled models)",
                    lib.parent, exc.strerror or exc, fallback)
        return fallback / lib.name


def compile_function(fn: ca.Function) -> tuple[ca.Function, bool]:
    """A native-code version of ``fn`` (from the cache when present).

    Returns
    -------
    (function, compiled)
        ``compiled`` is False when no compiler was available and ``fn`` itself is returned.
    """
    key = structural_key(fn)
    lib = cache_dir() / f"{fn.name()}_{key}.so"
    if lib.exists():
        return ca.external(fn.name(), str(lib)), True
    fallback = Path(tempfile.gettempdir()) / f"anchorsim-cache-{os.getuid()}" / lib.name
    if fallback.exists():  # compiled by an earlier run that could not write the cache
        return ca.external(fn.name(), str(fallback)), True
    cc = compiler()
    if cc is None:
        log.warning("no C compiler found: running the model in CasADi's virtual machine "
                    "(~8x slower); install gcc for full speed")
        return fn, False
    lib = _writable(lib)
    with tempfile.TemporaryDirectory(prefix="anchorsim-cg-") as tmp:
        src = Path(tmp) / f"{fn.name()}.c"
        gen = ca.CodeGenerator(src.name, {"with_header": False})
        gen.add(fn)
        gen.generate(tmp + os.sep)
        out = Path(tmp) / lib.name
        log.info("compiling %s (%s) once; cached in %s", fn.name(), key, lib.parent)
        subprocess.run([cc, *CFLAGS, str(src), "-o", str(out), "-lm"], check=True,
                       capture_output=True)
        # Atomic publish: a concurrent run sees either no library or a complete one.
        tmp_lib = lib.with_suffix(f".{os.getpid()}.tmp")
        shutil.copyfile(out, tmp_lib)
        os.replace(tmp_lib, lib)
    return ca.external(fn.name(), str(lib)), True
