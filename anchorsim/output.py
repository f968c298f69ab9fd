"""Atomic result folders and the provenance every result file records."""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import functools
import hashlib
import inspect
import json
import math
import os
import platform
import re
import shutil
import stat
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from . import __version__

F = TypeVar("F", bound=Callable[..., Any])
MARKER = ".anchorsim-result"  # in every result folder this writer makes
# What a result folder of this tool holds (older ones have no marker yet).
RESULT_PATTERNS = ("*.png", "*.json", "*.csv", "*.parquet", "config.toml", MARKER)
# Temporaries beside a result folder (short names: any --out name the system takes fits).
TMP_PREFIX, OLD_PREFIX, LOCK_PREFIX = ".anchorsim-tmp-", ".anchorsim-old-", ".anchorsim-lock-"
# The names mkdtemp gives them (8 random letters, digits or '_'): no other is swept.
_MKDTEMP_NAME = re.compile(r"\.anchorsim-(tmp|old)-[a-z0-9_]{8}")
TEMP_MARK = ".anchorsim-temporary"  # in each temporary while it is one
# An unlocked temporary younger than this may be one whose run is just starting.
YOUNG_S = 60.0


def _is_result_folder(out: Path) -> bool:
    entries = list(out.iterdir())
    return not entries or (out / MARKER).exists() or all(
        e.is_file() and any(e.match(p) for p in RESULT_PATTERNS) for e in entries)


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _locked_dir(path: Path) -> int:
    """An open descriptor of the folder ``path`` holding its lock: while this process
    lives, no other run takes the folder for a leftover."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(fd, fcntl.LOCK_EX)
    return fd


def _sweep_stale_temporaries(out: Path) -> None:
    """Remove this tool's temporaries beside ``out`` that a killed run left behind: those
    whose run no longer holds their lock (a lock dies with its process, however it
    ended), never a live run's however long it has been running."""
    now = time.time()
    # Only this tool's own names: a user's hidden folder beside --out is never touched.
    for pattern in (f"{TMP_PREFIX}*", f"{OLD_PREFIX}*"):
        for d in out.parent.glob(pattern):
            # this tool's by name and by its mark (a user's '.anchorsim-old-mybackup' is not)
            if not _MKDTEMP_NAME.fullmatch(d.name) or not (d / TEMP_MARK).is_file():
                continue
            with contextlib.suppress(OSError):
                if not d.is_dir() or d.is_symlink() or now - d.stat().st_mtime < YOUNG_S:
                    continue
                fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY)
                try:
                    if _try_lock(fd):
                        shutil.rmtree(d, ignore_errors=True)
                finally:
                    os.close(fd)


_HELD: dict[Path, list[int]] = {}  # folder claims of this process: [descriptor, depth]


def _real(out: Path) -> Path:
    """``out`` with every link resolved (the folder a link names is what is written)."""
    return Path(os.path.realpath(out))


def _lock_path(out: Path) -> Path:
    digest = hashlib.sha256(out.name.encode("utf-8", "surrogateescape")).hexdigest()[:16]
    return out.parent / f"{LOCK_PREFIX}{digest}"


@contextlib.contextmanager
def claim_output_dir(out: str | Path, kind: str | None = None, in_place: bool = False
                     ) -> Iterator[Path]:
    """Check ``--out`` (``check_output_dir``) and hold it for this run: a second command
    writing into the same folder at the same time is refused (``OutputFolderError``, exit
    2) instead of mixing its files with this one's. Re-entrant within a process; the lock
    dies with the process, however it ends."""
    from .errors import OutputFolderError

    out = Path(out)
    check_output_dir(out, kind, in_place)
    key = _real(out)  # a link to the folder is the same folder
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield out
        finally:
            _HELD[key][1] -= 1
        return
    key.parent.mkdir(parents=True, exist_ok=True)
    lock = _lock_path(key)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o600)
        if not _try_lock(fd):
            os.close(fd)
            raise OutputFolderError(
                f"--out {out}: another anchorsim run is writing this folder now; wait for "
                "it to finish or choose another folder")
        try:  # the file we locked is still the lock (not one a finishing run removed)
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    _HELD[key] = [fd, 1]
    try:
        # Again, holding the lock: a run that finished meanwhile may have published there.
        check_output_dir(out, kind, in_place)
        yield out
    finally:
        del _HELD[key]
        with contextlib.suppress(OSError):
            lock.unlink()
        os.close(fd)


# Which command made a result folder: the marker says (line "command: ..."), or for an
# older folder its main file.
_KIND_FILES = (("optimize", "optimum.json"), ("simulate", "summary.json"),
               ("envelope", "envelope.json"), ("sweep", "sweep.json"), ("plan", "plan.json"))


def result_kind(out: Path) -> str | None:
    """The command whose result ``out`` holds, if it can tell."""
    marker = out / MARKER
    with contextlib.suppress(OSError, UnicodeDecodeError):
        for line in marker.read_text(encoding="utf-8").splitlines():
            if line.startswith("command: "):
                return line.removeprefix("command: ").strip()
    return next((k for k, f in _KIND_FILES if (out / f).exists()), None)


def check_output_dir(out: str | Path, kind: str | None = None, in_place: bool = False
                     ) -> None:
    """Refuse an --out this tool must not replace: a file, a folder holding anything but
    one of its results, or (given ``kind``, the command about to write) another
    command's result, or one the publish could not replace (the working folder, a mount
    point, a write-protected folder; ``in_place``: a sweep's folder, filled where it is,
    need only be writable). Commands call it before they compute."""
    from .errors import OutputFolderError

    given = Path(out)
    for part in given.absolute().parts:  # before anything asks the system about the path
        if len(part.encode("utf-8", "surrogateescape")) > 255:
            raise OutputFolderError(f"--out: the name '{part[:40]}...' is longer than the "
                                    "255 bytes a folder's name may have")
    if len(str(given.absolute()).encode("utf-8", "surrogateescape")) >= 4096:
        raise OutputFolderError("--out: the path is longer than the 4096 bytes the system "
                                "takes")
    # The folder the path names once '..' and links are resolved ('missing/..' is the
    # folder you are in): every check below is of what would be replaced.
    out = _real(given)
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"--out {out} exists and is not a folder")
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputFolderError(f"--out {out}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputFolderError(f"--out {out}: cannot write in {parent} (permission denied); "
                                "choose a folder you can write")
    with contextlib.suppress(OSError, ValueError):
        most = os.pathconf(parent, "PC_NAME_MAX")
        if len(out.absolute().name.encode("utf-8", "surrogateescape")) > most:
            raise OutputFolderError(f"--out {out}: the folder's name is longer than the "
                                    f"{most} bytes {parent} allows")
    # What the publish needs, checked before the work: a result folder is replaced by
    # renaming, which the folder one works in, a mount point or a protected folder refuse.
    if out.is_dir() and in_place:
        if not os.access(out, os.W_OK | os.X_OK):
            raise OutputFolderError(f"--out {out} is write-protected; choose another folder")
    elif out.is_dir():
        here = Path.cwd().resolve()
        if out.resolve() == here or out.resolve() in here.parents:
            raise OutputFolderError(
                f"--out {out} is the folder you are working in (or holds it): a result "
                "folder is replaced as a whole; name a folder inside it, e.g. --out "
                f"{Path(out, 'result')}")
        if os.path.ismount(out):
            raise OutputFolderError(f"--out {out} is a mount point: a result folder is "
                                    "replaced as a whole; name a folder inside it")
        if not os.access(out, os.W_OK | os.X_OK):
            raise OutputFolderError(f"--out {out} is write-protected: the earlier result "
                                    "there cannot be replaced; choose another folder")
        st, up = out.stat(), _real(out).parent.stat()
        if up.st_mode & stat.S_ISVTX and os.geteuid() not in (0, st.st_uid, up.st_uid):
            raise OutputFolderError(f"--out {out} belongs to another user in a shared "
                                    "folder (sticky, like /tmp): only they can replace it; "
                                    "choose another folder")
    if out.is_dir() and not _is_result_folder(out):
        foreign = sorted(e.name for e in out.iterdir())[:3]
        raise OutputFolderError(
            f"--out {out} holds files that are not an anchorsim result ({', '.join(foreign)}"
            f"{', ...' if len(foreign) == 3 else ''}); choose a new or an empty folder")
    other = result_kind(out) if out.is_dir() and kind is not None else None
    if other is not None and other != kind:
        raise OutputFolderError(
            f"--out {out} holds a result of `anchorsim {other}`; `anchorsim {kind}` would "
            "replace it: choose another folder (or delete that one first)")


def claims_output(kind: str | None, in_place: bool = False) -> Callable[[F], F]:
    """Decorate a command's work so that it holds its ``out_dir`` argument
    (``claim_output_dir``) from its first check to its publish (``out_dir=None``: no
    folder, nothing held)."""

    def decorate(f: F) -> F:
        signature = inspect.signature(f)

        @functools.wraps(f)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            out = signature.bind(*args, **kwargs).arguments.get("out_dir")
            with (claim_output_dir(out, kind, in_place) if out is not None
                  else contextlib.nullcontext()):
                return f(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate


@contextlib.contextmanager
def atomic_output_dir(out: str | Path, kind: str | None = None) -> Iterator[Path]:
    """Yield a temporary folder beside ``out``; on success it becomes ``out``.

    Afterwards ``out`` holds exactly this run's files: an earlier result there is replaced
    as a whole (two renames), never mixed with the new one. On any exception (Ctrl-C,
    SIGTERM and SIGHUP included, see ``cli.main``), and when the publish itself fails, the
    temporary folder is removed and ``out`` is left as it was. A folder holding anything
    but a result of this tool, or one another run is writing, is refused
    (``OutputFolderError``) before anything is computed into it.
    """
    with claim_output_dir(out, kind):
        out = _real(Path(out))  # a link to a result folder: that folder is replaced
        out.parent.mkdir(parents=True, exist_ok=True)
        _sweep_stale_temporaries(out)
        tmp = Path(tempfile.mkdtemp(prefix=TMP_PREFIX, dir=out.parent))
        fd = _locked_dir(tmp)
        (tmp / TEMP_MARK).touch()
        try:
            umask = os.umask(0)
            os.umask(umask)
            tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; a result should not be
            yield tmp
            (tmp / MARKER).write_text(f"anchorsim {__version__}\n"
                                      + (f"command: {kind}\n" if kind else ""))
            (tmp / TEMP_MARK).unlink()  # a result now (still locked until it is published)
            _publish(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        finally:
            os.close(fd)


def _publish(tmp: Path, out: Path) -> None:
    """``tmp`` becomes ``out`` (an earlier result there replaced as a whole); on failure
    everything is as before and nothing of this tool's is left behind."""
    from .errors import OutputFolderError

    if not out.exists():
        try:
            os.replace(tmp, out)
        except OSError as exc:
            raise OutputFolderError(f"--out {out}: cannot publish the result there "
                                    f"({exc.strerror})") from None
        return
    old = Path(tempfile.mkdtemp(prefix=OLD_PREFIX, dir=out.parent))
    fd = _locked_dir(old)
    (old / TEMP_MARK).touch()
    try:
        try:
            os.replace(out, old / "result")
        except OSError as exc:
            raise OutputFolderError(f"--out {out}: cannot replace the earlier result there "
                                    f"({exc.strerror}); it is left as it was") from None
        try:
            os.replace(tmp, out)
        except OSError as exc:
            os.replace(old / "result", out)  # the earlier result back
            raise OutputFolderError(f"--out {out}: cannot publish the result there "
                                    f"({exc.strerror}); the earlier result is left as it "
                                    "was") from None
    finally:
        shutil.rmtree(old, ignore_errors=True)
        os.close(fd)


@contextlib.contextmanager
def progress_bar(desc: str, unit: str,
                 observer: Callable[[str, int, int | None], None] | None = None,
                 **kw: Any) -> Iterator[Any]:
    """A tqdm bar (hidden when not on a terminal) and a ``progress(done, total)`` setter;
    ``observer(desc, done, total)`` is told too (the web page's progress)."""
    from tqdm import tqdm

    with tqdm(total=1, desc=desc, unit=unit, disable=None, **kw) as bar:

        def progress(done: int, total: int) -> None:
            bar.total, bar.n = total, done
            bar.refresh()
            if observer is not None:
                observer(desc, done, total)

        yield progress


def json_default(o: Any) -> Any:
    """``json.dumps(default=...)`` for NumPy scalars; anything else is an error."""
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def strict_json(data: Any) -> Any:
    """``data`` with every non-finite number as null: strict JSON (RFC 8259) has no NaN or
    Infinity, and strict parsers reject the bare tokens."""
    if isinstance(data, dict):
        return {k: strict_json(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [strict_json(v) for v in data]
    if hasattr(data, "item") and not isinstance(data, str):
        data = data.item()
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


def json_text(data: Any) -> str:
    """Indented, newline-terminated, strict JSON (non-finite numbers -> null)."""
    return json.dumps(strict_json(data), indent=2, default=json_default,
                      allow_nan=False) + "\n"


def write_json(path: Path, data: Any) -> None:
    """A strict JSON result file (``json_text``)."""
    path.write_text(json_text(data), encoding="utf-8")


def provenance(inputs: dict[str, Any]) -> dict[str, Any]:
    """What made a result: package version, interpreter, time and the full inputs."""
    import casadi
    import numpy
    import ruckig

    return {
        "anchorsim_version": __version__,
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "libraries": {
            "casadi": casadi.__version__,
            "numpy": numpy.__version__,
            "ruckig": getattr(ruckig, "__version__", "unknown"),
        },
        "command": " ".join(Path(sys.argv[0]).name.split() + sys.argv[1:]),
        "inputs": inputs,
    }


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):  # a count ([task] cycles) stays whole
        return str(v)
    if isinstance(v, float):
        return repr(v)
    return json.dumps(str(v))  # a TOML basic string


def config_toml(params: Any, tables: dict[str, dict[str, Any]], comment: str) -> str:
    """A config file (the one language of ``--config`` and site files) holding every
    parameter of ``params`` by its table, then the site ``tables`` (``requirements``,
    ``task``, ...): loading it gives back exactly these values."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines.append('base = "paper"  # every value below overrides it')
    for group, values in params.as_dict().items():
        lines += ["", f"[{group}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items())]
    for name, values in tables.items():
        lines += ["", f"[{name}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items())]
    return "\n".join(lines) + "\n"


CSV_FLOAT_FORMAT = "%.9g"


def csv_text(df: Any, header: bool) -> str:
    """``df.to_csv(index=False, float_format=CSV_FLOAT_FORMAT, header=header)``, the same
    text; a table of finite-or-infinite floats only is formatted a row at a time (pandas
    formats every value through Python: 4-5x slower, the bulk of a simulate command's
    writing), anything else by pandas itself."""
    import numpy as np

    values = df.to_numpy(dtype=float) if all(dt == np.float64 for dt in df.dtypes) else None
    if values is None or np.isnan(values).any():  # pandas writes NaN as an empty field
        return df.to_csv(index=False, float_format=CSV_FLOAT_FORMAT, header=header)
    head = df.iloc[:0].to_csv(index=False) if header else ""  # its quoting of names
    row = ",".join([CSV_FLOAT_FORMAT] * values.shape[1])
    body = "".join(row % tuple(r) + os.linesep for r in values.tolist())
    return head + body


class TimeseriesWriter:
    """A run's time series written as it is computed: ``timeseries.parquet`` (every row,
    one row group per piece) and ``timeseries.csv`` (every ``csv_every``-th row of the
    whole run), so a long run never holds its whole table."""

    def __init__(self, folder: Path, csv_every: int) -> None:
        self.folder, self.csv_every = Path(folder), max(1, int(csv_every))
        self.rows = 0
        self.csv_rows = 0
        self._parquet: Any = None

    def append(self, df: Any) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        if self._parquet is None:
            self._parquet = pq.ParquetWriter(self.folder / "timeseries.parquet", table.schema)
        self._parquet.write_table(table)
        first = (-self.rows) % self.csv_every  # the piece's first row on the csv grid
        part = df.iloc[first :: self.csv_every]
        with (self.folder / "timeseries.csv").open("a", encoding="utf-8", newline="") as f:
            f.write(csv_text(part, header=self.rows == 0))
        self.rows += len(df)
        self.csv_rows += len(part)

    def close(self) -> None:
        if self._parquet is not None:
            self._parquet.close()
            self._parquet = None


def check_free_space(folder: Path, need_bytes: float, what: str) -> None:
    """Refuse (exit 2) a result the disk under ``folder`` cannot hold, before the work."""
    from .errors import OutputFolderError

    probe = Path(folder)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if need_bytes > free:
        raise OutputFolderError(f"{what} needs about {need_bytes / 2**30:.3g} GiB on disk; "
                                f"{probe} has {free / 2**30:.3g} GiB free")
