"""Plan files: human-editable JSON that round-trips exactly, and CSV set-point export.

A plan file holds, per link, the inputs in boundary units (degrees or metres, seconds),
each field's name carrying its unit, and, for reading only, the phase durations Ruckig
resolved from them (``resulting_phases``, rewritten on every save, ignored on load).
"""

from __future__ import annotations

import difflib
import json
import math
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import PlanError
from .links import LINK_NAMES, LINKS, LinkInfo, LinkMotion
from .plan import MotionPlan

if TYPE_CHECKING:
    import pandas as pd

FORMAT = "anchorsim-plan/1"
BUILTIN_PLANS: tuple[str, ...] = ("paper", "idle")

# (LinkMotion attribute, field suffix template, required)
_FIELDS: tuple[tuple[str, str, bool], ...] = (
    ("start_time", "start_time_s", True),
    ("start", "start_{u}", True),
    ("end", "end_{u}", True),
    ("max_speed", "max_speed_{u}_s", True),
    ("max_acceleration", "max_acceleration_{u}_s2", True),
    ("max_braking", "max_braking_{u}_s2", True),
    ("max_jerk", "max_jerk_{u}_s3", False),
)
_TOP_KEYS = ("format", "name", "description", "source", "duration_s", "links", "resulting_phases")


def _field_names(info: LinkInfo) -> list[tuple[str, str, bool]]:
    return [(attr, tmpl.format(u=info.unit), req) for attr, tmpl, req in _FIELDS]


def _field_scale(attr: str, info: LinkInfo) -> float:
    # Times are seconds for every link; coordinates and their rates scale deg -> rad.
    return 1.0 if attr == "start_time" else info.to_si


def _suggest(word: str, choices: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(word, choices, n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


def _shortest_in_unit(x_si: float, scale: float) -> float:
    """The shortest decimal value ``d`` with ``d * scale == x_si`` (exact round trip)."""
    if scale == 1.0 or not math.isfinite(x_si):
        return x_si
    for digits in range(12, 18):
        d = float(f"{x_si / scale:.{digits}g}")
        if d * scale == x_si:
            return d
    return x_si / scale


def _check_known(keys: Any, allowed: tuple[str, ...] | list[str], what: str, where: str) -> None:
    for key in keys:
        if key not in allowed:
            shown = json.dumps(key, ensure_ascii=False)[1:-1]  # control characters escaped
            raise PlanError(f"{where}: unknown {what} '{shown}' (allowed: {', '.join(allowed)})"
                            + _suggest(key, allowed))


def _number(value: Any, where: str, *, positive: bool, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PlanError(f"{where}: expected a number, got {json.dumps(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise PlanError(f"{where}: must be a finite number, got {value}")
    if positive and not (x > 0 or (allow_zero and x == 0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise PlanError(f"{where}: must be {bound}, got {x:g}")
    return x


def plan_from_dict(data: Any, *, source: str = "plan") -> MotionPlan:
    """Build a validated ``MotionPlan`` from the parsed JSON of a plan file.

    Raises
    ------
    PlanError
        With the source, link and field named, for any invalid content.
    """
    if not isinstance(data, dict):
        raise PlanError(f"{source}: the top level must be a JSON object with a 'links' entry")
    _check_known(data, _TOP_KEYS, "entry", source)
    if data.get("format", FORMAT) != FORMAT:
        raise PlanError(f"{source}: format must be '{FORMAT}', got {data['format']!r}")
    links = data.get("links")
    if not isinstance(links, dict):
        raise PlanError(f"{source}: missing 'links' object with entries {', '.join(LINK_NAMES)}")
    _check_known(links, LINK_NAMES, "link", source)
    motions = {}
    for info in LINKS:
        if info.name not in links:
            raise PlanError(f"{source}: link '{info.name}' is missing")
        motions[info.name] = _motion_from_dict(links[info.name], info, f"{source}: link")
    duration = data.get("duration_s")
    if duration is not None:
        duration = _number(duration, f"{source}: field 'duration_s'", positive=True)
    try:
        return MotionPlan(
            links=motions,
            duration=duration,
            name=str(data.get("name", Path(source).stem)),
            description=str(data.get("description", "")),
        )
    except PlanError as exc:
        raise PlanError(f"{source}: {exc}") from None


def _motion_from_dict(entry: Any, info: LinkInfo, where: str) -> LinkMotion:
    here = f"{where} '{info.name}'"
    if not isinstance(entry, dict):
        raise PlanError(f"{here}: expected an object of fields, got {json.dumps(entry)}")
    fields = _field_names(info)
    names = [f for _, f, _ in fields]
    _check_known(entry, names, "field", here)
    values: dict[str, float] = {}
    for attr, fname, required in fields:
        if fname not in entry or (not required and entry[fname] is None):
            if required:
                raise PlanError(f"{here}: field '{fname}' is missing")
            continue
        is_limit = attr.startswith("max_")
        x = _number(
            entry[fname], f"{here}, field '{fname}'", positive=is_limit or attr == "start_time",
            allow_zero=attr == "start_time",
        )
        values[attr] = x * _field_scale(attr, info)
    return LinkMotion(**values)


def plan_to_dict(plan: MotionPlan) -> dict[str, Any]:
    """The JSON-ready content of a plan file (inputs plus the resolved phases)."""
    links = {}
    for info in LINKS:
        m = plan.links[info.name]
        entry: dict[str, Any] = {}
        for attr, fname, _ in _field_names(info):
            x = getattr(m, attr)
            entry[fname] = None if math.isinf(x) else _shortest_in_unit(x, _field_scale(attr, info))
        links[info.name] = entry
    phases = {row.pop("link"): row for row in plan.phase_table()}
    return {
        "format": FORMAT,
        "name": plan.name,
        "description": plan.description,
        "duration_s": plan.duration,
        "links": links,
        "resulting_phases": phases,
    }


def dumps_plan(plan: MotionPlan) -> str:
    """Plan file text (JSON, indented, newline-terminated)."""
    return json.dumps(plan_to_dict(plan), indent=2) + "\n"


def read_plan_file(path: str | Path) -> MotionPlan:
    """Load and validate a plan file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanError(f"{path}: no such plan file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"{path}: cannot read the plan file ({exc})") from None
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys, parse_int=_plain_int)
    except json.JSONDecodeError as exc:
        raise PlanError(
            f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    except _DuplicateKey as exc:
        raise PlanError(f"{path}: the key '{exc}' appears twice in one object (which one "
                        "counts would be a guess)") from None
    except RecursionError:
        raise PlanError(f"{path}: nested too deeply to be a plan file") from None
    except ValueError as exc:  # e.g. an integer of thousands of digits
        raise PlanError(f"{path}: not a plan file ({exc})") from None
    return plan_from_dict(data, source=str(path))


def _plain_int(text: str) -> int:
    """A JSON integer, refused beyond 30 digits (it overflows every float it meets)."""
    if len(text.lstrip("-")) > 30:
        raise ValueError(f"an integer of {len(text)} digits is not a value a plan has")
    return int(text)


class _DuplicateKey(ValueError):
    pass


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def load_plan(name_or_path: str | Path) -> MotionPlan:
    """A built-in plan by name (``paper``, ``idle``) or a plan file by path."""
    if not isinstance(name_or_path, str | Path):
        raise PlanError(f"a plan is a built-in plan's name ({', '.join(BUILTIN_PLANS)}) or a "
                        f"plan file's path, got {type(name_or_path).__name__} {name_or_path!r}")
    if str(name_or_path) in BUILTIN_PLANS:
        name = str(name_or_path)
        text = resources.files(__package__).joinpath("plans", f"{name}.json").read_text("utf-8")
        return plan_from_dict(json.loads(text), source=f"built-in plan '{name}'")
    path = Path(name_or_path)
    if not path.exists() and path.suffix.lower() != ".json":
        raise PlanError(
            f"unknown plan '{name_or_path}': not a built-in ({', '.join(BUILTIN_PLANS)}) "
            "and no such file"
        )
    return read_plan_file(path)


def setpoints_frame(plan: MotionPlan, rate_hz: float) -> pd.DataFrame:
    """Link set-points sampled at ``rate_hz`` [Hz] in boundary units, for a controller.

    Columns: ``time_s``, then per link ``<link>_q_<u>``, ``<link>_qd_<u>_s``,
    ``<link>_qdd_<u>_s2`` with ``u`` = deg (rotary links) or m (telescope).
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise PlanError(f"sampling rate must be a positive number of Hz, got {rate_hz:g}")
    s = plan.sample(plan.time_grid(rate_hz))
    cols: dict[str, np.ndarray] = {"time_s": s.time}
    for i, info in enumerate(LINKS):
        k, u = 1.0 / info.to_si, info.unit
        cols[f"{info.name}_q_{u}"] = s.q[:, i] * k
        cols[f"{info.name}_qd_{u}_s"] = s.qd[:, i] * k
        cols[f"{info.name}_qdd_{u}_s2"] = s.qdd[:, i] * k
    import pandas as pd

    return pd.DataFrame(cols)
