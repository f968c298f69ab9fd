"""Parameter sweeps: many simulations in parallel on Dask, streamed and resumable.

Each point is one simulation of the same plan with some parameters changed. Points run on
a Dask cluster (a local one, one process per core, by default; or an existing scheduler),
each worker building the compiled model once and loading it from the disk cache. Rows
stream to ``sweep.csv`` as points finish; a failed point records its error and the rest go
on; running the same sweep into the same folder again skips the points already there.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import itertools
import json
import math
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from anchorsim.model.horizon import Horizon, as_horizon
from anchorsim.model.judge import Requirements, Verdict, judge
from anchorsim.model.parameters import (
    DEFINITION_BY_KEY,
    ParameterError,
    ParameterSet,
    _known,
    choice_text,
)
from anchorsim.model.simulation import DEFAULT_DT
from anchorsim.trajectories import MotionPlan, plan_to_dict

from .batch import METRICS, run_point
from .output import claims_output, json_text

MAX_POINTS = 100_000
# A local cluster's workers without Dask's sampling profiler (every 10 ms) and with its
# event-loop ticks and memory and system monitors once a second (20-500 ms): on 2 cores
# they made each point 30-40 % slower than in a plain process (tried: an 11-point slope
# sweep's points took 4.05-4.45 s of worker time against 3.1 s serially; with these,
# 3.4-3.6 s; benchmarks/risk.py's 1,000 samples 209 s without, 186-189 s with). Nor
# does a worker get Dask's MALLOC_TRIM_THRESHOLD_=65536: setting it turns off glibc's
# adaptive mmap threshold, so every run's large arrays came from fresh, zeroed pages (the
# same 11 points in one plain process: 3.70-3.78 s without it, 4.08-4.27 s with it).
# Dask's other settings (one thread per worker process) stay; a MALLOC_TRIM_THRESHOLD_ in
# this process's own environment is inherited as ever. (Workers of a ``--scheduler``
# cluster are started by whoever runs it, with that cluster's settings.)
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "1s",
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,  # None: unset
}


@dataclass(frozen=True)
class SweepAxis:
    """One swept parameter: its TOML name and its values (boundary units)."""

    name: str
    values: tuple[float, ...]


def parse_axis(name: str, spec: str, option: str | None = None) -> SweepAxis:
    """``PARAM`` and ``START:STOP:STEP`` (STOP included) -> ``SweepAxis``.

    A single number is a one-value axis. Raises ``ParameterError`` naming what is wrong
    and where: the command's ``option`` (e.g. "--slopes") when it has one for the axis,
    else "sweep NAME".
    """
    where = f"sweep {name}" if option is None else f"{option} ({name})"
    _known(name, "sweep")
    d = DEFINITION_BY_KEY[name]
    if d.choices:
        raise ParameterError(
            f"{where}: a setting ({' or '.join(map(choice_text, d.choices))}), not a "
            f"quantity to sweep: set it in the config (e.g. [{d.group}] {name} = "
            f"{choice_text(d.choices[-1])}) and sweep a number")
    parts = spec.split(":")
    try:
        nums = [float(x) for x in parts]
    except ValueError:
        raise ParameterError(
            f"{where}: '{spec}' is not START:STOP:STEP in {d.unit} (e.g. 50:100:5)"
        ) from None
    if len(nums) == 1:
        values = (nums[0],)
    elif len(nums) == 3:
        start, stop, step = nums
        if not all(math.isfinite(v) for v in nums) or step <= 0 or stop < start:
            raise ParameterError(
                f"{where}: need finite START <= STOP and STEP > 0, got '{spec}'")
        ratio = (stop - start) / step
        if not math.isfinite(ratio) or ratio + 1 > MAX_POINTS:
            raise ParameterError(f"{where}: '{spec}' is {ratio + 1:.3g} values, more "
                                 f"than {MAX_POINTS}")
        n = math.floor(ratio + 1e-9) + 1
        values = tuple(float(np.round(start + i * step, 12)) for i in range(n))
    else:
        raise ParameterError(f"{where}: '{spec}' is not START:STOP:STEP or a number in "
                             f"{d.unit} (e.g. 50:100:5)")
    outside = [v for v in values if not _admissible(d, v)]
    if outside:
        lo = "(" if d.low_open else "["
        hi = f"{d.high:g}]" if math.isfinite(d.high) else "inf)"
        raise ParameterError(
            f"{where}: {', '.join(f'{v:g}' for v in outside[:3])}"
            f"{', ...' if len(outside) > 3 else ''} {d.unit} outside the admissible range "
            f"{lo}{d.low:g}, {hi} ({d.description})")
    return SweepAxis(name, values)


def _admissible(d: Any, v: float) -> bool:
    return (v > d.low if d.low_open else v >= d.low) and v <= d.high


def sweep_points(axes: Iterable[SweepAxis]) -> list[dict[str, float]]:
    """Cartesian product of the axes, as one override dict per point."""
    axes = list(axes)
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ParameterError(f"sweep: a parameter is swept twice ({', '.join(names)})")
    points = [dict(zip(names, combo, strict=True))
              for combo in itertools.product(*(a.values for a in axes))]
    if len(points) > MAX_POINTS:
        raise ParameterError(f"sweep: {len(points)} points is more than {MAX_POINTS}")
    return points


def row_verdict(row: dict[str, Any], req: Requirements) -> Verdict:
    """The judge's verdict on a sweep row (a failed point: "not computed")."""
    return judge(row, req, error=None if _computed(row) else str(row.get("error")))


def _computed(row: dict[str, Any]) -> bool:
    """Whether a row (fresh, or read back from sweep.csv: "True"/True) was computed."""
    return str(row.get("computed", True)).lower() == "true"


def judged(table: pd.DataFrame, req: Requirements) -> pd.DataFrame:
    """``table`` with the judge's columns: ``safe``, ``limiting`` (first failed criterion,
    "none" when safe), ``failed`` (all, joined by "+") and ``wheel_lift_off``."""
    out = table.drop(columns=[c for c in JUDGED if c in table], errors="ignore")
    verdicts = [row_verdict(r, req) for r in out.to_dict("records")]
    out["safe"] = [v.safe for v in verdicts]
    out["limiting"] = [v.limiting for v in verdicts]
    out["failed"] = ["+".join(v.failed) for v in verdicts]
    out["wheel_lift_off"] = out["min_wheel_load_kN"] <= 0.0
    return out


JUDGED = ("safe", "limiting", "failed", "wheel_lift_off")


def _key(point: dict[str, float], names: list[str]) -> tuple[float, ...]:
    return tuple(float(f"{float(point[n]):.12g}") for n in names)


def _definition(axes: list[SweepAxis], params: ParameterSet, plan: MotionPlan, dt: float,
                duration: float | Horizon | None) -> dict[str, Any]:
    horizon = as_horizon(duration)
    base = {"axes": {a.name: list(a.values) for a in axes}, "parameters": dict(params.values),
            "plan": plan_to_dict(plan), "time_step_s": dt,
            "duration_s": horizon.duration_s(plan), "horizon": horizon.as_dict()}
    digest = hashlib.sha256(json.dumps(base, sort_keys=True).encode()).hexdigest()[:16]
    return {**base, "parameter_set": params.name, "fingerprint": digest}


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per point: swept inputs, metrics (units in the names), status.
    axes : tuple[SweepAxis, ...]
    path : pathlib.Path or None
        The folder written, if any.
    knees : list[dict]
        Slope above which the rope holds the machine, per combination of the other axes
        (when ``slope_percent`` is swept).
    requirements : model.judge.Requirements
        What the rows were judged against (``safe``, ``limiting`` columns; plot limits).
    resumed : int
        How many of the rows came from an earlier run of the same sweep in the folder.
    """

    table: pd.DataFrame
    axes: tuple[SweepAxis, ...]
    path: Path | None
    knees: list[dict[str, float]]
    requirements: Requirements = field(default_factory=Requirements)
    resumed: int = 0

    def plot(self):
        """Curves of max/mean/range (one axis) or heat maps (two axes)."""
        from .plots import plot_sweep

        return plot_sweep(self)


@claims_output(None, in_place=True)
def run_sweep(axes: list[SweepAxis], params: ParameterSet, plan: MotionPlan, *,
              out_dir: Path | None, dt: float = DEFAULT_DT,
              duration: float | Horizon | None = None,
              workers: int | None = None, scheduler: str | None = None,
              progress: Callable[[int, int], None] | None = None,
              plots: bool = True, requirements: Requirements | None = None) -> SweepResult:
    """Run the sweep (see module docstring); ``workers=1`` runs serially in-process.
    Every row is judged (``requirements``, default ``Requirements()``): columns ``safe``,
    ``limiting``, ``failed``, ``wheel_lift_off``."""
    from anchorsim.model.simulation import check_horizon

    check_horizon(plan, as_horizon(duration), dt)  # an input error, not a failed point
    if out_dir is not None:  # the folder it names ('missing/..' creates nothing)
        out_dir = Path(os.path.realpath(out_dir))
    points = sweep_points(axes)
    names = [a.name for a in axes]
    columns = [*names, *METRICS, "computed", "error", "elapsed_s"]
    rows: list[dict[str, Any]] = []
    done: set[tuple[float, ...]] = set()
    csv_path = None
    if out_dir is not None:
        _check_sweep_folder(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        definition = _definition(axes, params, plan, dt, duration)
        meta = out_dir / "sweep.json"
        csv_path = out_dir / "sweep.csv"
        if meta.exists() and csv_path.exists():
            grid = {_key(p, names): p for p in points}
            rows = []
            for r in _resumable_rows(out_dir, meta, csv_path, definition, names, columns):
                key = _key(r, names)
                if key in grid and key not in done:  # a hand-edited table: no duplicate,
                    done.add(key)                    # no point off the sweep's grid
                    rows.append({**r, **grid[key]})  # its inputs exactly the grid's
            # Rewrite the file with the rows kept: a torn last line must not swallow the
            # next row appended to it.
            _atomic_write(csv_path, pd.DataFrame(rows, columns=columns).to_csv(index=False))
        else:
            from .output import provenance

            _atomic_write(meta, json_text({**definition, "provenance": provenance(
                {"sweep": definition["axes"]})}))
            with csv_path.open("w", newline="") as fh:
                csv.writer(fh).writerow(columns)
    todo = [p for p in points if _key(p, names) not in done]
    total, finished = len(points), len(points) - len(todo)
    if progress:
        progress(finished, total)

    def record(row: dict[str, Any]) -> None:
        nonlocal finished
        rows.append(row)
        if csv_path is not None:
            with csv_path.open("a", newline="") as fh:  # one whole line per point
                csv.writer(fh).writerow([row.get(c, "") for c in columns])
        finished += 1
        if progress:
            progress(finished, total)

    if todo:
        if workers == 1 and scheduler is None:
            for p in todo:
                record(run_point(params, plan, p, dt, duration))
        else:
            _run_dask(todo, params, plan, dt, duration, workers, scheduler, record)
    table = pd.DataFrame(rows, columns=columns)
    order = table[names].apply(tuple, axis=1).map({_key(p, names): i for i, p in
                                                   enumerate(points)}.get)
    table = table.assign(_o=order).sort_values("_o").drop(columns="_o").reset_index(drop=True)
    requirements = requirements or Requirements()
    table = judged(table, requirements)
    knees = _knees(axes, params, plan)
    result = SweepResult(table, tuple(axes), out_dir, knees, requirements,
                         resumed=len(points) - len(todo))
    if out_dir is not None:
        _atomic_write(out_dir / "sweep.csv", table.to_csv(index=False))
        if knees:
            _atomic_write(out_dir / "knee.json", json_text(knees))
        if plots:
            atomic_figure(result.plot(), out_dir / "sweep.png")
    return result


def _resumable_rows(out_dir: Path, meta: Path, csv_path: Path, definition: dict[str, Any],
                    names: list[str], columns: list[str]) -> list[dict[str, Any]]:
    """The finished rows of an interrupted sweep in ``out_dir``: each validated (a torn or
    invalid row is dropped and recomputed); a corrupt folder is an input error saying what
    is wrong and what to do."""
    what_to_do = "remove the folder or choose another --out"
    try:
        old = json.loads(meta.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{meta} is not a readable sweep record ({exc}); "
                             f"{what_to_do}") from None
    if not isinstance(old, dict) or old.get("fingerprint") != definition["fingerprint"]:
        raise ParameterError(f"{out_dir} holds a different sweep (other axes, parameters, "
                             f"plan or step); {what_to_do}")
    try:
        prev = _read_rows(csv_path)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError,
            pd.errors.EmptyDataError) as exc:
        raise ParameterError(f"{csv_path} is not a readable sweep table ({exc}); "
                             f"{what_to_do}") from None
    missing = [c for c in (*names, "computed", "error") if c not in prev.columns]
    if missing:
        raise ParameterError(f"{csv_path} lacks the columns {', '.join(missing)}; "
                             f"{what_to_do}")
    rows = [r for r in prev.to_dict("records") if _valid_row(r, names)]
    for r in rows:  # as a fresh row has them (CSV reads an empty error as NaN, and one
        r["computed"] = _computed(r)  # hand-edited cell turns a column into text)
        r["error"] = "" if r["computed"] else str(r["error"])
        for n in names:
            r[n] = float(r[n])
        for m in METRICS:
            r[m] = _as_value(r.get(m))
    return rows


def _read_rows(csv_path: Path) -> pd.DataFrame:
    """sweep.csv as written, less the lines that are not whole rows: one with more or fewer
    cells than the header, and a last line torn inside a quoted cell (a killed run's
    append), which are recomputed."""
    # A byte that is not UTF-8 (a hand edit, a row torn in a character) spoils its row only.
    text = csv_path.read_text(encoding="utf-8-sig", errors="replace")
    lines = text.splitlines(keepends=True)
    rows = list(csv.reader(lines[:1]))
    if not rows:
        raise pd.errors.EmptyDataError("no header")
    width = len(rows[0])
    kept = [lines[0]]
    for line in lines[1:]:
        try:
            cells = next(csv.reader([line], strict=True), [])
        except csv.Error:  # torn inside a quoted cell
            continue
        if len(cells) == width:
            kept.append(line if line.endswith("\n") else line + "\n")
    return pd.read_csv(io.StringIO("".join(kept)))


def _as_value(v: Any) -> Any:
    """A metric read back from sweep.csv as a fresh row holds it: a bool or a float."""
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, str) and v.strip().lower() in ("true", "false"):
        return v.strip().lower() == "true"
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


SWEEP_FILES = ("sweep.csv", "sweep.json", "sweep.png", "knee.json")


def _check_sweep_folder(out: Path) -> None:
    """A sweep fills its folder row by row and resumes there: refuse, before the work, a
    folder that holds anything else (another command's result, someone's files)."""
    check_resumable_folder(out, SWEEP_FILES, ".sweep", "sweep")


def check_resumable_folder(out: Path, files: tuple[str, ...], hidden: str, what: str) -> None:
    """Refuse, before the work, a folder a resumable command (``what``: "sweep", "risk
    run") would fill row by row that holds anything but its ``files`` and its hidden
    ``hidden*`` files."""
    from .errors import OutputFolderError

    # (claims_output has checked it as any output folder: a file, an unwritable parent)
    if out.is_dir():
        other = sorted(e.name for e in out.iterdir()
                       if e.name not in files and not e.name.startswith(hidden))
        if other:
            raise OutputFolderError(
                f"--out {out} holds files that are not this {what}'s ({', '.join(other[:3])}"
                f"{', ...' if len(other) > 3 else ''}); a {what} resumes in its own folder: "
                "choose a new or an empty one")


def _valid_row(row: dict[str, Any], names: list[str]) -> bool:
    """A whole row: its inputs, and either every metric finite or a recorded error."""
    try:
        if not all(math.isfinite(float(row[n])) for n in names):
            return False
    except (TypeError, ValueError):
        return False
    if str(row.get("computed")).lower() == "true":
        return all(isinstance(row.get(m), bool | np.bool_) or (
            _is_number(row.get(m)) and math.isfinite(float(row[m]))) for m in METRICS)
    error = row.get("error")
    return str(row.get("computed")).lower() == "false" and isinstance(error, str) and bool(
        error.strip())


def _is_number(v: Any) -> bool:
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True


def _topology(params: ParameterSet, point: dict[str, float]) -> Any:
    """The model topology a sweep point asks for (the base's if the point is bad: it
    fails in its own row)."""
    from anchorsim.model.topology import topology_of

    try:
        return topology_of(params.replace(**{k: v for k, v in point.items()
                                              if k != "sample"}))
    except Exception:
        return topology_of(params)


def _run_dask(todo: list[dict[str, float]], params: ParameterSet, plan: MotionPlan,
              dt: float, duration: float | Horizon | None, workers: int | None,
              scheduler: str | None,
              record: Callable[[dict[str, Any]], None],
              point_fn: Callable[..., dict[str, Any]] = run_point,
              enough: Callable[[], bool] | None = None) -> None:
    """Run ``point_fn(params, plan, point, dt, duration)`` for every point of ``todo`` on
    Dask (``workers`` local processes, or ``scheduler``), ``record`` each row as it
    finishes; stop (the rest cancelled) once ``enough()`` says so."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    from anchorsim.model.simulation import compiled_integrator

    logging.getLogger("distributed").setLevel(logging.WARNING)
    # Compile once here, for each topology the points ask for: the workers load it from the
    # disk cache.
    for topology in {_topology(params, point) for point in todo}:
        compiled_integrator(True, topology)
    if scheduler:
        client, cluster = Client(scheduler), None
    else:
        n = workers or os.cpu_count() or 1
        with _children_ignore_ctrl_c(), dask.config.set(WORKER_CONFIG):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR,
                                   preload=["anchorsim._dask_worker"])
        client = Client(cluster)
    futures = []
    try:
        p_f, plan_f = client.scatter(params, broadcast=True), client.scatter(plan, broadcast=True)
        futures = [client.submit(point_fn, p_f, plan_f, p, dt, duration, pure=False)
                   for p in todo]
        for fut in as_completed(futures):
            record(fut.result())
            if enough is not None and enough():
                break
    finally:
        # Interrupted or done: the rest cancelled, the workers stopped without a word
        # (what finished is in sweep.csv; the command says how to resume).
        with contextlib.suppress(Exception):
            client.cancel(futures)
        quiet = logging.getLogger("distributed")
        level, quiet.level = quiet.level, logging.CRITICAL
        try:
            client.close()
            if cluster is not None:
                cluster.close()
        finally:
            quiet.setLevel(level)


@contextlib.contextmanager
def _children_ignore_ctrl_c() -> Iterator[None]:
    """Worker processes started in here ignore the terminal's Ctrl-C, which reaches the
    whole foreground process group (an ignored signal stays ignored across exec, and
    Python then installs no KeyboardInterrupt; ``anchorsim._dask_worker`` keeps it so
    in each worker): this process stops them itself, without their tracebacks. The price:
    a Ctrl-C while the workers start (a few seconds) is ignored too."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: leave it
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _knees(axes: list[SweepAxis], params: ParameterSet, plan: MotionPlan) -> list[dict]:
    """Knee slope per combination of the non-slope axes (if slope is swept; <= 50)."""
    if "slope_percent" not in [a.name for a in axes]:
        return []
    others = [a for a in axes if a.name != "slope_percent"]
    combos = sweep_points(others) if others else [{}]
    if len(combos) > 50:
        return []
    from anchorsim.model.harvester import model_for
    from anchorsim.model.simulation import parked_inputs
    from anchorsim.model.statics import knee_slope

    u0 = parked_inputs(plan)
    out = []
    for c in combos:
        try:
            point = params.replace(source="sweep", **c)
            k = knee_slope(model_for(point), point, u0)
        except Exception:  # reported as unknown, the sweep itself stands
            k = float("nan")
        out.append({**c, "knee_slope_percent": k if math.isfinite(k) else None,
                    "knee": knee_words(k)})
    return out


def knee_words(knee_percent: float) -> str:
    """What a knee slope says, in words (``inf``: friction holds the machine at its
    pre-tension on every slope of the model's range; ``nan``: the statics failed)."""
    if math.isnan(knee_percent):
        return "unknown: the static equilibrium was not found"
    if math.isinf(knee_percent):
        return ("no knee up to 100 % slope: the wheels' friction alone holds the machine "
                "at this pre-tension on every slope")
    return f"the rope holds the machine above {knee_percent:.1f} % slope"


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def atomic_figure(fig: Any, path: Path) -> None:
    """Save ``fig`` to ``path`` whole or not at all (a hidden temporary, then a rename)."""
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
