"""Compiled code is loaded only from a folder nobody else can write: a library planted in
any place the code looks (the cache, the old shared fallback, a folder others can write,
a file others can write, a link) never runs."""

import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import pytest

from anchorsim.model import compiled

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")


def _function(name: str) -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function(name, [x], [3 * x])


def _plant(lib: Path, marker: Path) -> None:
    """A shared library whose constructor writes ``marker`` when it is loaded."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    src = lib.with_suffix(".c")
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void planted(void)'
                   f' {{ FILE *f = fopen("{marker}", "w"); if (f) {{ fputs("PLANTED", f); '
                   'fclose(f); } }\n')
    subprocess.run(["gcc", "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    src.unlink()


def _load(fn: ca.Function) -> float:
    f, ok = compiled.compile_function(fn)
    assert ok
    return float(f(2.0))


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("ANCHORSIM_CACHE", str(cache))
    compiled._private_cache.cache_clear()
    yield cache
    compiled._private_cache.cache_clear()


def test_the_old_shared_fallback_is_never_read(tmp_path, fresh_cache):
    fn = _function("plant_shared")
    marker = tmp_path / "ran"
    shared = Path(tempfile.gettempdir()) / f"anchorsim-cache-{os.getuid()}"
    lib = shared / f"{fn.name()}_{compiled.structural_key(fn)}.so"
    _plant(lib, marker)
    try:
        assert _load(fn) == 6.0
        assert not marker.exists()
        assert (fresh_cache / lib.name).is_file()  # compiled into the user's own cache
        assert oct((fresh_cache / lib.name).stat().st_mode & 0o777) == "0o700"
    finally:
        lib.unlink()


@pytest.mark.parametrize("damage", ["folder others write", "file others write", "link"])
def test_a_library_others_could_have_written_is_not_loaded(tmp_path, fresh_cache, damage,
                                                           caplog):
    fn = _function("plant_" + damage.replace(" ", "_"))
    marker = tmp_path / "ran"
    name = f"{fn.name()}_{compiled.structural_key(fn)}.so"
    if damage == "link":
        elsewhere = tmp_path / "elsewhere" / name
        _plant(elsewhere, marker)
        fresh_cache.mkdir(mode=0o700)
        (fresh_cache / name).symlink_to(elsewhere)
    else:
        _plant(fresh_cache / name, marker)
        if damage == "folder others write":
            fresh_cache.chmod(0o777)
        else:
            fresh_cache.chmod(0o700)
            (fresh_cache / name).chmod(0o666)
    with caplog.at_level(logging.WARNING, logger="anchorsim"):
        assert _load(fn) == 6.0
    assert not marker.exists()
    assert "will not load" in caplog.text


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to give a file to another user")
def test_a_library_of_another_user_is_not_loaded(tmp_path, fresh_cache):
    fn = _function("plant_other_user")
    marker = tmp_path / "ran"
    lib = fresh_cache / f"{fn.name()}_{compiled.structural_key(fn)}.so"
    _plant(lib, marker)
    fresh_cache.chmod(0o700)
    os.chown(lib, 65534, 65534)
    assert _load(fn) == 6.0
    assert not marker.exists()


def test_a_fresh_cache_is_private_and_reused(fresh_cache):
    fn = _function("plant_reuse")
    assert _load(fn) == 6.0
    assert fresh_cache.stat().st_mode & 0o077 == 0
    lib = fresh_cache / f"{fn.name()}_{compiled.structural_key(fn)}.so"
    first = lib.stat().st_mtime_ns
    assert _load(fn) == 6.0
    assert lib.stat().st_mtime_ns == first  # loaded, not compiled again


def test_an_unwritable_cache_compiles_into_a_private_folder_with_a_warning(
        tmp_path, monkeypatch, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("ANCHORSIM_CACHE", str(blocker / "cache"))
    compiled._private_cache.cache_clear()
    with caplog.at_level(logging.WARNING, logger="anchorsim"):
        folder = compiled._usable_cache()
    assert folder.is_dir() and folder.stat().st_mode & 0o077 == 0
    assert folder.name.startswith("anchorsim-cache-") and folder.name != (
        f"anchorsim-cache-{os.getuid()}")  # unpredictable, never the shared name
    assert "cannot write the model cache" in caplog.text
    compiled._private_cache.cache_clear()


def test_a_cache_reached_through_a_link_is_judged_by_its_real_folders(tmp_path, monkeypatch,
                                                                      caplog):
    shared = tmp_path / "ww"
    shared.mkdir()
    shared.chmod(0o777)  # others may replace what is in it
    (shared / "cache").mkdir(mode=0o700)
    link = tmp_path / "link"
    link.symlink_to(shared / "cache")
    monkeypatch.setenv("ANCHORSIM_CACHE", str(link))
    compiled._private_cache.cache_clear()
    with caplog.at_level(logging.WARNING, logger="anchorsim"):
        folder = compiled._usable_cache()
    assert folder != link and "writable by others" in caplog.text
    compiled._private_cache.cache_clear()


def test_a_writers_leftover_temporaries_are_removed_once_it_is_gone(tmp_path, monkeypatch):
    """A process killed mid-write leaves NAME_KEY.PID.tmp; the next process to use the
    cache removes those whose writer is gone (after 10 minutes: a writer on another host
    looks gone from here) or which are a day old, and nothing else: not a fresh one, not a
    live writer's, not a file or a link of another name, not an odd pid."""
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    monkeypatch.setenv("ANCHORSIM_CACHE", str(cache))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    key = "0123456789abcdef0123"
    gone = cache / f"rk4-block_{key}.{dead.pid}.tmp"
    old = cache / f"harvester-model_{key}.{os.getppid()}.tmp"  # a day old, pid alive
    fresh_gone = cache / f"optimiser_{key}.{dead.pid}.tmp"  # its writer may be elsewhere
    alive = cache / f"rk4-block_{key}.{os.getppid()}.tmp"
    huge = cache / f"rk4-block_{key}.9999999999.tmp"
    others = [cache / f"model_{key}.pickle", cache / "report.2024.tmp", cache / "notes.tmp"]
    for path in (gone, old, fresh_gone, alive, huge, *others):
        path.write_bytes(b"x")
    link = cache / f"link_{key}.{dead.pid}.tmp"
    link.symlink_to(others[0])
    for path, age in ((gone, compiled.DEAD_WRITER_TMP_S), (old, compiled.STALE_TMP_S),
                      (huge, compiled.DEAD_WRITER_TMP_S), (others[1], compiled.STALE_TMP_S)):
        then = time.time() - age - 60
        os.utime(path, (then, then))
    compiled._remove_stale_temporaries.cache_clear()
    assert compiled._usable_cache() == cache
    assert not gone.exists() and not old.exists()
    assert all(p.exists() for p in (fresh_gone, alive, huge, *others)) and link.is_symlink()
    compiled._remove_stale_temporaries.cache_clear()
