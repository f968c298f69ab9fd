"""The built symbolic model, kept on disk between processes (issue 21: start-up).

Building the model from its declarations (Lagrange's equations, the RK4 step) costs
about 0.45 s in every new process; loading it back costs about 0.04 s. The file is
named by a hash of everything the build depends on: the source of the ``model`` and
``trajectories`` packages (and ``optimize`` for the optimiser's), CasADi's and Python's
versions, the compiler flags and processor (``compiled.build_signature``: a build holds
its libraries' keys), and the build's own arguments (the topology). A change to any of them builds
anew; nothing else is trusted to say the build is the same. The file is a pickle, i.e.
code: it is read only from a folder that ``compiled.trusted`` accepts, as the compiled
libraries are, and written atomically.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import logging
import os
import pickle
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import casadi as ca

from .compiled import _usable_cache, build_signature, trusted

log = logging.getLogger(__name__)

T = TypeVar("T")
FORMAT = "anchorsim-build/1"


MODEL_SOURCES = ("anchorsim.model", "anchorsim.trajectories")


@functools.cache
def source_hash(packages: tuple[str, ...] = MODEL_SOURCES) -> str:
    """Hash of the source files of ``packages``, those a build is made from."""
    h = hashlib.sha256()
    for name in packages:
        spec = importlib.util.find_spec(name)
        assert spec is not None and spec.submodule_search_locations, name
        folder = Path(next(iter(spec.submodule_search_locations)))
        for path in sorted(folder.rglob("*.py")):
            h.update(f"{name}/{path.relative_to(folder).as_posix()}".encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def build_key(packages: tuple[str, ...], *args: object) -> str:
    """The cache key of a build from ``packages`` with these (``repr``-stable) arguments."""
    h = hashlib.sha256()
    # build_signature: the pickles hold compiled libraries' keys, which name the processor
    for part in (FORMAT, source_hash(packages), build_signature(), sys.version,
                 *map(repr, args)):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def cached_build(name: str, args: tuple, make: Callable[[], T],
                 packages: tuple[str, ...] = MODEL_SOURCES) -> T:
    """``make()``, or what an earlier process's ``make()`` with the same ``args`` and the
    same source of ``packages`` returned, read back from the model cache folder."""
    path = _usable_cache() / f"{name}_{build_key(packages, name, *args)}.pickle"
    if path.exists() or path.is_symlink():
        why = "a link" if path.is_symlink() else trusted(path)
        if why is None:
            try:
                with path.open("rb") as f, ca.global_unpickle_context():
                    return pickle.load(f)
            except Exception as exc:  # a damaged file: build anew and replace it
                log.warning("could not read the built model %s (%s); building it anew",
                            path, exc)
        else:
            log.warning("will not load %s (%s); building it anew", path, why)
        with contextlib.suppress(OSError):
            path.unlink()
    value = make()
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    try:
        with tmp.open("wb") as f, ca.global_pickle_context():
            pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
        tmp.chmod(0o600)
        os.replace(tmp, path)
    except Exception as exc:  # a cache that cannot be written costs time, not the run
        log.warning("could not keep the built model in %s (%s)", path, exc)
        with contextlib.suppress(OSError):
            tmp.unlink()
    return value
