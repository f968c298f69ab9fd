"""Compile CasADi functions to native code once, cached on disk under a structural key.

The key hashes the function's serialised expression graph (not the parameter values,
which are inputs), CasADi's version and the compiler flags, so a second run with any
parameters loads the shared library in milliseconds and compiles nothing. Without a C
compiler the function runs in CasADi's virtual machine (about 8x slower) with a warning.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import hashlib
import logging
import os
import platform
import shutil
import stat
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
            return folder
        why = f"will not load compiled code from {folder}: {why}"
    fallback = _private_cache()
    log.warning("%s; compiling into the private folder %s for this run (set ANCHORSIM_CACHE "
                "to a folder only you can write to keep compiled models)", why, fallback)
    return fallback


def compile_function(fn: ca.Function) -> tuple[ca.Function, bool]:
    """A native-code version of ``fn`` (from the cache when present).

    Returns
    -------
    (function, compiled)
        ``compiled`` is False when no compiler was available and ``fn`` itself is returned.
    """
    key = structural_key(fn)
    folder = _usable_cache()
    lib = folder / f"{fn.name()}_{key}.so"
    if lib.exists() or lib.is_symlink():
        why = trusted(lib)
        if why is None:
            return ca.external(fn.name(), str(lib)), True
        log.warning("will not load %s (%s); compiling it anew", lib, why)
        with contextlib.suppress(OSError):  # in the user's own folder: safe to replace
            lib.unlink()
    cc = compiler()
    if cc is None:
        log.warning("no C compiler found: running the model in CasADi's virtual machine "
                    "(~8x slower); install gcc for full speed")
        return fn, False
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
        tmp_lib.chmod(0o700)
        os.replace(tmp_lib, lib)
    return ca.external(fn.name(), str(lib)), True
