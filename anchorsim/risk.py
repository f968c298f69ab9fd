"""How likely a setup fails: Monte-Carlo over what is uncertain (``anchorsim risk``).

Each sample (``model.uncertainty.sample``: seeded, independent draws) is one run as every
command judges it (``batch.run_point``: the config's plan and horizon), judged by the one
judge. The probabilities are the shares of the computed samples that fail, each with its
exact (Clopper-Pearson) 95 % interval, which holds because the draws are independent. A
sample that could not be computed is counted apart, never as a failure.

Sensitivity: Spearman rank correlations of each input with each margin and each failure,
with bootstrap 95 % intervals (seeded). Not Sobol indices: those need a sampling design of
N (k + 2) runs for k inputs (Saltelli) to estimate, where this command's independent
draws give every run to the probabilities; rank correlations tell the direction and
strength of a monotone effect from the same runs.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from anchorsim.model.horizon import Horizon, as_horizon
from anchorsim.model.judge import CRITERIA, PARTIAL, STILL_MOVING, Requirements
from anchorsim.model.parameters import ParameterError, ParameterSet
from anchorsim.model.simulation import DEFAULT_DT
from anchorsim.model.uncertainty import Uncertain, sample
from anchorsim.trajectories import MotionPlan, plan_to_dict

from .batch import METRICS, run_point
from .output import claims_output, json_text
from .sweeps import (
    _atomic_write,
    _run_dask,
    atomic_figure,
    check_resumable_folder,
    judged,
)

LEVEL = 0.95
# The figures whose spread a risk result reports, and their sensitivities.
FIGURES = ("rope_tension_max_kN", "rope_safety_factor_min", "anchor_safety_factor_min",
           "ground_slip_mm", "min_wheel_load_kN", "tip_distance_min_mm", "energy_margin_min")
QUANTILES = (0.05, 0.5, 0.95)
BOOTSTRAP = 200
RISK_FILES = ("risk.csv", "risk.json", "risk.png")
DEFINITION = ".risk-definition.json"  # what the rows in risk.csv are samples of
RUN_FILES = (*RISK_FILES, DEFINITION)  # everything one risk run keeps in its folder
# A replaced run's files are named with this prefix until the new run is written whole
# (hidden, and still a result's names: *.csv, *.json, *.png).
PREVIOUS = ".risk-previous."


def binomial_interval(failures: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a probability seen ``failures`` times in
    ``n`` independent trials."""
    low, high = binomial_bounds(np.asarray(failures), np.asarray(n), level)
    return float(low), float(high)


def binomial_bounds(k: np.ndarray, n: np.ndarray, level: float = LEVEL
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``binomial_interval`` for arrays of failures ``k`` in ``n`` trials (n = 0: [0, 1]):
    the beta quantiles of Clopper and Pearson."""
    from scipy.stats import beta

    a = (1 - level) / 2
    low = np.where(k > 0, beta.ppf(a, np.maximum(k, 1), n - k + 1), 0.0)
    high = np.where(k < n, beta.ppf(1 - a, k + 1, np.maximum(n - k, 1)), 1.0)
    return low, high


def _probability(failed: np.ndarray) -> dict[str, float]:
    k, n = int(failed.sum()), int(failed.size)
    low, high = binomial_interval(k, n)
    return {"p": k / n if n else float("nan"), "low": low, "high": high, "n": n,
            "failures": k}


@dataclass(frozen=True)
class RiskResult:
    """A finished risk run.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per sample: ``sample``, the drawn inputs, the figures, the judge's
        ``safe``, ``limiting``, ``failed``.
    probabilities : dict
        ``{"unsafe": {p, low, high, n, failures}, <criterion>: {...}}`` over the computed
        samples (``low``, ``high``: the exact 95 % interval).
    summary : dict
        What risk.json holds (probabilities, quantiles, convergence, sensitivity,
        inputs).
    path : pathlib.Path or None
    """

    table: pd.DataFrame
    probabilities: dict[str, dict[str, float]]
    summary: dict[str, Any]
    path: Path | None

    def plot(self):
        """The margins' distributions against their limits, the convergence of P(unsafe)
        and the sensitivities (``plots.plot_risk``)."""
        from .plots import plot_risk

        return plot_risk(self)


def _events(table: pd.DataFrame) -> dict[str, np.ndarray]:
    """Per row of a judged table: unsafe, and each criterion (and partial, still moving)
    failed."""
    failed = table["failed"].fillna("").astype(str).str.split("+")
    out = {"unsafe": ~table["safe"].astype(bool).to_numpy()}
    for c in (*CRITERIA, PARTIAL, STILL_MOVING):
        out[c] = failed.map(lambda f, c=c: c in f).to_numpy(dtype=bool)
    return out


def _computed(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of a judged table that were computed."""
    return table[table["limiting"] != "not computed"].reset_index(drop=True)


def risk_probabilities(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    """P(unsafe) and P(each criterion fails) over the computed rows of a judged table."""
    ok = _computed(table)
    out = {name: _probability(e) for name, e in _events(ok).items()}
    if "stands_without_rope" in ok:  # (ISO 19472-2's premise; not a criterion)
        stands = ok["stands_without_rope"].astype(str).str.lower() == "true"
        out["runs_away_without_rope"] = _probability(~stands.to_numpy())
    return out


def convergence(table: pd.DataFrame) -> list[dict[str, float]]:
    """P(unsafe) and its interval after the first 10, 20, 50, 100, ... computed samples."""
    unsafe = _events(_computed(table).sort_values("sample"))["unsafe"]
    sizes = sorted({n for n in (10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000)
                    if n < unsafe.size} | {unsafe.size})
    return [{"samples": n, **_probability(unsafe[:n])} for n in sizes if n > 0]


def sensitivity(table: pd.DataFrame, inputs: list[str], seed: int) -> dict[str, Any]:
    """Spearman rank correlation of each input with each figure and each failure, with a
    bootstrap 95 % interval (``BOOTSTRAP`` resamples, seeded)."""
    from scipy.stats import spearmanr

    ok = _computed(table)
    if len(ok) < 2:
        return {}
    events = _events(ok)
    targets = {f: ok[f].to_numpy(dtype=float) for f in FIGURES}
    targets["unsafe"] = events["unsafe"].astype(float)
    for c in CRITERIA:
        targets[f"fails_{c}"] = events[c].astype(float)
    if "stands_without_rope" in ok:
        targets["fails_runs_away_without_rope"] = (
            ok["stands_without_rope"].astype(str).str.lower() != "true").to_numpy(float)
    rng = np.random.default_rng(seed + 1)
    idx = rng.integers(0, len(ok), size=(BOOTSTRAP, len(ok)))
    out: dict[str, Any] = {}
    for name, y in targets.items():
        per = {}
        for x_name in inputs:
            x = ok[x_name].to_numpy(dtype=float)
            rho = _spearman(spearmanr, x, y)
            boot = np.array([_spearman(spearmanr, x[i], y[i]) for i in idx])
            boot = boot[np.isfinite(boot)]
            low, high = (np.quantile(boot, [0.025, 0.975]) if boot.size
                         else (float("nan"), float("nan")))
            per[x_name] = {"rank_correlation": rho, "low": float(low), "high": float(high)}
        out[name] = per
    return out


def _spearman(spearmanr, x: np.ndarray, y: np.ndarray) -> float:
    """The rank correlation; NaN where either side is constant (nothing to rank)."""
    if x.size < 2 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        return float("nan")
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y).statistic)


def _definition(params: ParameterSet, plan: MotionPlan, uncertain: tuple[Uncertain, ...],
                samples: int, seed: int, dt: float, horizon: Horizon,
                req: Requirements) -> dict[str, Any]:
    base = {"parameters": dict(params.values), "plan": plan_to_dict(plan),
            "uncertain": {u.name: u.as_dict() for u in uncertain}, "samples": samples,
            "seed": seed, "time_step_s": dt, "horizon": horizon.as_dict(),
            "requirements": req.as_dict(), "sampling": "independent draws (numpy PCG64)"}
    correlations = getattr(uncertain, "correlations", ())
    if correlations:  # (absent without: a folder of an earlier run still resumes)
        base["correlations"] = [c.as_dict() for c in correlations]
        base["sampling"] += ", rank correlations through a Gaussian copula"
    digest = hashlib.sha256(json.dumps(base, sort_keys=True, default=str).encode()
                            ).hexdigest()[:16]
    return {**base, "parameter_set": params.name, "fingerprint": digest}


@claims_output(None, in_place=True)
def run_risk(params: ParameterSet, plan: MotionPlan, uncertain: tuple[Uncertain, ...], *,
             samples: int, seed: int = 0, out_dir: Path | None = None,
             dt: float = DEFAULT_DT, duration: float | Horizon | None = None,
             workers: int | None = 1, scheduler: str | None = None,
             requirements: Requirements | None = None,
             progress: Callable[[int, int], None] | None = None,
             plots: bool = True, target_ci: float | None = None,
             replace: bool = True) -> RiskResult:
    """Run ``samples`` draws of ``uncertain`` (seed ``seed``) on ``params`` and ``plan``
    over ``duration`` (the command's horizon), judge each by ``requirements``, and
    return the probabilities; with ``out_dir`` the rows stream to ``risk.csv`` there
    (a run killed part-way resumes from it) and ``risk.json`` (and ``risk.png``) follow.
    With ``target_ci`` the run stops at the first N (of at most ``samples``, from 10) at
    which every probability's 95 % interval is at most that wide: the first N samples in
    their order, whatever order the workers finish them in. ``replace=False`` (a folder
    the user did not name) refuses a folder holding a different run instead of replacing
    it; a finished run replaced is kept aside until this one is written whole, and put
    back if this one fails or is interrupted."""
    from anchorsim.model.simulation import check_horizon

    if not uncertain:
        raise ParameterError("nothing is uncertain: give the config an [uncertain] table")
    if target_ci is not None and not 0 < target_ci < 1:
        raise ParameterError(f"--target-ci must be a width between 0 and 1, got {target_ci:g}")
    horizon = as_horizon(duration)
    check_horizon(plan, horizon, dt)
    req = requirements or Requirements()
    draws = sample(uncertain, samples, seed)
    names = [u.name for u in uncertain]
    _check_samples(params, plan, draws)
    columns = ["sample", *names, *METRICS, "computed", "error", "elapsed_s"]
    definition = _definition(params, plan, uncertain, samples, seed, dt, horizon, req)
    definition["target_ci"] = target_ci
    rows: dict[int, dict[str, Any]] = {}
    csv_path, previous = None, False
    new_run = False
    if out_dir is not None:
        out_dir = Path(os.path.realpath(out_dir))
        _check_risk_folder(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        csv_path, meta = out_dir / "risk.csv", out_dir / DEFINITION
        if meta.exists() and csv_path.exists() and json.loads(
                meta.read_text()).get("fingerprint") == definition["fingerprint"]:
            rows = _done_rows(csv_path, draws, names)
            _atomic_write(csv_path, pd.DataFrame(list(rows.values()), columns=columns)
                          .to_csv(index=False))
        else:  # a new run: no file of an earlier one stays beside it (set aside below)
            if not replace and any((out_dir / f).exists() for f in RISK_FILES):
                raise ParameterError(
                    f"{out_dir} holds a different risk run (other inputs, samples or seed); "
                    "give --out DIR for this one (a folder you name is replaced), or remove "
                    "it")
            new_run = True
    try:
        if new_run:
            previous = _set_aside(out_dir)
            _atomic_write(meta, json_text(definition))
            with csv_path.open("w", newline="") as fh:
                csv.writer(fh).writerow(columns)
        todo = [i for i in range(samples) if i not in rows]
        if progress:
            progress(samples - len(todo), samples)

        def record(row: dict[str, Any]) -> None:
            i = int(row["sample"])
            rows[i] = row
            if csv_path is not None:
                with csv_path.open("a", newline="") as fh:  # one whole line per sample
                    csv.writer(fh).writerow([row.get(c, "") for c in columns])
            if progress:
                progress(len(rows), samples)

        checked = [0]  # the prefix length last checked (judging it is O(N): not every row)

        def enough() -> bool:
            if target_ci is None:
                return False
            n = _done_prefix(rows)
            if n < checked[0] + max(5, checked[0] // 20):
                return False
            checked[0] = n
            return _first_narrow(rows, columns, req, target_ci) is not None

        points = [{"sample": i, **draws[i]} for i in todo]
        if not enough():
            if workers == 1 and scheduler is None:
                for p in points:
                    record(_sample_row(params, plan, p, dt, horizon))
                    if enough():
                        break
            else:
                _run_dask(points, params, plan, dt, horizon, workers, scheduler, record,
                          point_fn=_sample_row, enough=enough)
        used = sorted(rows)
        if target_ci is not None:
            first = _first_narrow(rows, columns, req, target_ci)
            used = list(range(first)) if first is not None else used
        table = pd.DataFrame([rows[i] for i in used], columns=columns)
        table = judged(table, req)
        probabilities = risk_probabilities(table)
        computed = table[table["limiting"] != "not computed"]
        summary = {
            "probabilities": probabilities,
            "not_computed": int((table["limiting"] == "not computed").sum()),
            "quantiles": {f: dict(zip(map(str, QUANTILES),
                                      computed[f].quantile(QUANTILES).astype(float).tolist(),
                                      strict=True)) for f in FIGURES},
            "convergence": convergence(table),
            "sensitivity": sensitivity(table, names, seed),
            "sensitivity_method": "Spearman rank correlation, bootstrap 95 % interval "
                                  f"({BOOTSTRAP} resamples)" + (
                                      "; correlated inputs share their effects"
                                      if getattr(uncertain, "correlations", ()) else ""),
            "interval": "exact binomial (Clopper-Pearson), 95 %",
            "sampling": definition["sampling"],
            "inputs": definition,
        }
        result = RiskResult(table, probabilities, summary, out_dir)
        if out_dir is not None:
            write_risk(result, out_dir, plots)
    except BaseException:  # failed or interrupted: the replaced run comes back whole
        if previous:
            _restore(out_dir)
        raise
    if out_dir is not None:
        _drop_previous(out_dir)
    return result


def write_risk(result: RiskResult, folder: Path, plots: bool = True) -> list[str]:
    """``risk.csv`` (every sample), ``risk.json`` (the summary and its provenance) and
    ``risk.png`` into ``folder``, each written whole; the file names."""
    from .output import provenance

    _atomic_write(folder / "risk.csv", result.table.to_csv(index=False))
    _atomic_write(folder / "risk.json", json_text(
        {**result.summary, "provenance": provenance(result.summary["inputs"])}))
    if plots:
        atomic_figure(result.plot(), folder / "risk.png")
    return ["risk.csv", "risk.json", *(["risk.png"] if plots else [])]


def _first_narrow(rows: dict[int, dict[str, Any]], columns: list[str], req: Requirements,
                  width: float) -> int | None:
    """The smallest N (>= 10) whose first N samples are all done and give every
    probability a 95 % interval at most ``width`` wide; None if none does yet."""
    n = _done_prefix(rows)
    if n < 10:
        return None
    table = judged(pd.DataFrame([rows[i] for i in range(n)], columns=columns), req)
    ok = (table["limiting"] != "not computed").to_numpy()
    m = np.cumsum(ok)  # computed samples among the first N
    widest = np.zeros(n)
    for e in _events(table).values():
        low, high = binomial_bounds(np.cumsum(e & ok), m)
        widest = np.maximum(widest, np.where(m > 0, high - low, 1.0))
    hit = np.nonzero(widest[9:] <= width)[0]
    return int(hit[0]) + 10 if hit.size else None


def _done_prefix(rows: dict[int, Any]) -> int:
    """How many samples from the first are all done (0, 1, ... in ``rows``)."""
    n = 0
    while n in rows:
        n += 1
    return n


def _check_samples(params: ParameterSet, plan: MotionPlan, draws: list[dict[str, float]]
                   ) -> None:
    """Refuse, before any run, samples the parameters or the plan refuse (a value that
    breaks a rule between parameters, a crane range the plan leaves): an input error of
    the [uncertain] table, named with the sample, never a sample "not computed"."""
    from anchorsim.trajectories import PlanError, check_within, crane_limits

    for i, d in enumerate(draws):
        try:
            drawn = params.replace(source=f"risk sample {i}", **d)
            check_within(plan, crane_limits(drawn.values), f"plan '{plan.name}'")
        except (ParameterError, PlanError) as exc:
            values = ", ".join(f"{k} = {v:.6g}" for k, v in d.items())
            raise ParameterError(
                f"[uncertain]: sample {i} ({values}) cannot be run: {exc}; narrow the "
                "distributions to what the machine, its other parameters and the plan "
                "allow") from None


def _sample_row(params: ParameterSet, plan: MotionPlan, point: dict[str, Any], dt: float,
                horizon: Horizon) -> dict[str, Any]:
    """One sample's row: its index, its inputs and the run's figures (``run_point``)."""
    i = point["sample"]
    draw = {k: v for k, v in point.items() if k != "sample"}
    return {"sample": i, **run_point(params, plan, draw, dt, horizon)}


def _done_rows(csv_path: Path, draws: list[dict[str, float]], names: list[str]
               ) -> dict[int, dict[str, Any]]:
    """The rows of an earlier run of the same definition that are whole and whose inputs
    are the samples' own (a torn or hand-edited line is simulated again)."""
    try:
        old = pd.read_csv(csv_path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError):
        return {}
    out: dict[int, dict[str, Any]] = {}
    for r in old.to_dict("records"):
        try:
            i = int(r["sample"])
        except (KeyError, TypeError, ValueError):
            continue
        if not 0 <= i < len(draws) or i in out or any(
                not np.isclose(float(r.get(n, np.nan)), draws[i][n], rtol=1e-12, atol=0)
                for n in names) or str(r.get("computed")) not in ("True", "False"):
            continue
        if any(pd.isna(r.get(m)) for m in METRICS) and str(r.get("computed")) == "True":
            continue
        out[i] = {**r, **draws[i], "sample": i}
    return out


def _set_aside(out: Path) -> bool:
    """Before a new run replaces ``out``'s: a finished run (its ``risk.json`` written) is
    renamed to ``.risk-previous.NAME`` beside it, to come back if the new one does not
    finish (``_restore``); an unfinished run's rows are dropped (a finished one set aside
    before stays). Whether a run is set aside."""
    files = [f for f in RUN_FILES if (out / f).exists()]
    if (out / "risk.json").exists():
        _drop_previous(out)  # an older one: this finished run is newer
        for f in files:
            os.replace(out / f, out / (PREVIOUS + f))
    else:
        for f in files:
            (out / f).unlink()
    return any((out / (PREVIOUS + f)).exists() for f in RUN_FILES)


def _restore(out: Path) -> None:
    """Put the run set aside back in ``out``, in place of the unfinished one."""
    for f in RUN_FILES:
        (out / f).unlink(missing_ok=True)
        if (out / (PREVIOUS + f)).exists():
            os.replace(out / (PREVIOUS + f), out / f)


def _drop_previous(out: Path) -> None:
    for f in RUN_FILES:
        (out / (PREVIOUS + f)).unlink(missing_ok=True)


def _check_risk_folder(out: Path) -> None:
    """A risk run fills its folder sample by sample and resumes there: refuse, before
    the work, a folder holding anything else."""
    check_resumable_folder(out, RISK_FILES, ".risk", "risk run")


__all__ = ["RiskResult", "binomial_interval", "risk_probabilities", "run_risk"]
