"""Site files: the machine, the site, the task and the requirements of one optimisation.

TOML, every name carrying its unit::

    base = "paper-fit"            # parameter set the machine and site start from
    [site]                        # any model parameter, as in a --config file
    slope_percent = 57.7
    [anchor]                      # either a capacity ...
    capacity_kN = 41
    # ... or a tree: species, diameter_m, height_m, attachment_height_m
    [rope]                        # diameter_mm, breaking_force_kN, length_m
    [requirements]
    rope_safety_factor = 2        # [n_r]
    anchor_safety_factor = 2      # [n_at]
    slide_tolerance_mm = 10
    min_wheel_load_kN = 0.5       # every wheel keeps at least this load ...
    allow_wheel_lift_off = false  # ... unless lift-off is accepted
    [winch]
    pretension_kN = 10            # the baseline's, where the search starts
    pretension_min_kN = 5
    pretension_max_kN = 40
    [task]
    cycle_time_s = 8.5            # default: the baseline plan's duration
    settle_time_s = 2.0           # also judged: this long after the cycle (residual sway)
    [links.boom]                  # machine limits and the move, per link
    start_deg = 10, end_deg = 40, max_speed_deg_s = 10, ...
    [[task.rule]]                 # optional ordering
    link = "column"
    starts_after_end_of = "boom"  # or starts_after_start_of, with delay_s

Anything not given is the paper's baseline (Tab. 1-2 through the base set and the plan).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from model import anchor_tree
from model.judge import Requirements
from model.parameters import ParameterError, ParameterSet, parameters_from_mapping
from trajectories import LINK_BY_NAME, LINK_NAMES, MotionPlan, load_plan

# Root-plate anchorage by species (ForestGALES; MODEL.md §7): the tree's parameters that a
# site file's ``species`` sets; the model derives stiffness and capacity from them.
SPECIES: dict[str, dict[str, float]] = {
    # C_reg: middle of 112-161 N m/kg; fresh wood density; stem form factor
    "norway_spruce": {"anchor_c_reg_N_m_kg": 136.0, "anchor_wood_density_kg_m3": 800.0,
                      "anchor_stem_form_factor": 0.45},
}


@dataclass(frozen=True)
class LinkLimits:
    """One link's move and machine limits (SI: rad or m, s)."""

    start: float
    end: float
    max_speed: float
    max_acceleration: float
    max_braking: float


@dataclass(frozen=True)
class Rule:
    """``link`` may start only ``delay`` s after ``other`` starts (or ends)."""

    link: str
    other: str
    after_end: bool
    delay: float = 0.0


@dataclass(frozen=True)
class Site:
    """Everything one optimisation needs.

    Attributes
    ----------
    params : ParameterSet
        Machine and site (pre-tension is a decision variable, its value the start).
    links : dict[str, LinkLimits]
    baseline : MotionPlan
        The plan to start from and compare against.
    cycle_time : float
        Every link must be at its target by then [s].
    settle_time : float
        How long after the cycle time the requirements are still judged [s]: with the crane
        at rest the machine and the log still sway, and a hard stop just before the end
        must not hide its consequences.
    pretension_range_kN : tuple[float, float]
    requirements : model.judge.Requirements
        What the optimum must meet (the same judge as every command).
    rules : tuple[Rule, ...]
    anchor_capacity_source : str
    name : str
    """

    params: ParameterSet
    links: dict[str, LinkLimits]
    baseline: MotionPlan
    cycle_time: float
    pretension_range_kN: tuple[float, float]
    settle_time: float = 2.0
    requirements: Requirements = field(default_factory=Requirements)
    rules: tuple[Rule, ...] = field(default_factory=tuple)
    anchor_capacity_source: str = "parameter set"
    name: str = "baseline"


_TABLES = {"site", "anchor", "rope", "requirements", "winch", "task", "links", "base",
           "harvester", "crane"}


def _num(value: Any, where: str, low: float = 0.0, open_low: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParameterError(f"{where}: expected a finite number, got {value!r}")
    if value < low or (open_low and value == low):
        raise ParameterError(f"{where}: must be {'>' if open_low else '>='} {low:g}, got {value:g}")
    return float(value)


def _only(table: dict, allowed: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ParameterError(f"{where}: unknown key '{key}' (allowed: "
                                 f"{', '.join(allowed)}){hint}")


def anchor_capacity_kN(species: str, diameter_m: float, height_m: float,
                       attachment_height_m: float) -> float:
    """Uprooting force at the tie point [kN]: ``C_reg * stem mass / h`` (ForestGALES),
    by the model's own formulas (``model.anchor_tree``)."""
    tree = anchor_tree.properties({
        **_species(species), "anchor_tree_diameter_m": diameter_m,
        "anchor_tree_height_m": height_m, "anchor_attachment_height_m": attachment_height_m,
        "anchor_cg_height_m": 0.4 * height_m, "anchor_root_plate_failure_rotation_deg": 2.5,
        "anchor_stem_modulus_GPa": 12.0, "anchor_capacity_kN": 0.0})
    return tree["capacity_from_root_plate_N"] / 1e3


def _species(species: str) -> dict[str, float]:
    if species not in SPECIES:
        raise ParameterError(f"anchor: unknown species '{species}' "
                             f"(known: {', '.join(SPECIES)})")
    return SPECIES[species]


def baseline_site(base: str = "paper", **requirements: Any) -> Site:
    """The paper's baseline: Tab. 1-2, margins 2 and 2, pre-tension 1-40 kN."""
    return site_from_mapping({"base": base, "requirements": requirements},
                             source=f"baseline ({base})")


def load_site(path: str | Path | None, base: str | None = None) -> Site:
    """A site file, or the paper's baseline site (``base``: a parameter set name)."""
    if path is None:
        return baseline_site(base or "paper")
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{path}: no such site file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML ({exc})") from None
    if base is not None:
        data.setdefault("base", base)
    return site_from_mapping(data, source=str(path))


def site_from_mapping(data: dict[str, Any], source: str) -> Site:
    """Validate a parsed site file."""
    data = dict(data)
    for key in data:
        if key not in _TABLES:
            close = difflib.get_close_matches(key, sorted(_TABLES), n=1)
            raise ParameterError(f"{source}: unknown table [{key}]"
                                 + (f"; did you mean [{close[0]}]?" if close else ""))
    model_part: dict[str, Any] = {"base": data.get("base", "paper")}
    for table in ("site", "harvester", "crane"):
        if table in data:
            model_part[table] = data[table]
    extra: dict[str, float] = {}
    anchor = data.get("anchor", {})
    _only(anchor, ("capacity_kN", "species", "diameter_m", "height_m", "attachment_height_m"),
          f"{source} [anchor]")
    capacity_source = "parameter set"
    if "capacity_kN" in anchor:
        if "species" in anchor:
            raise ParameterError(f"{source} [anchor]: give capacity_kN or a tree, not both")
        extra["anchor_capacity_kN"] = _num(anchor["capacity_kN"], f"{source} [anchor] capacity_kN")
        capacity_source = "site file"
    elif "species" in anchor:
        need = ("diameter_m", "height_m", "attachment_height_m")
        missing = [k for k in need if k not in anchor]
        if missing:
            raise ParameterError(f"{source} [anchor]: a tree needs {', '.join(missing)}")
        d, h, ha = (_num(anchor[k], f"{source} [anchor] {k}") for k in need)
        # The model derives the capacity (and the stiffness) from the tree: capacity 0.
        extra.update(_species(anchor["species"]), anchor_capacity_kN=0.0,
                     anchor_tree_diameter_m=d, anchor_tree_height_m=h,
                     anchor_attachment_height_m=ha)
        capacity_source = f"M_crit = C_reg x stem mass ({anchor['species']})"
    rope = data.get("rope", {})
    _only(rope, ("diameter_mm", "breaking_force_kN", "length_m"), f"{source} [rope]")
    for k, p in (("diameter_mm", "rope_diameter_mm"), ("breaking_force_kN",
                                                        "rope_breaking_force_kN"),
                 ("length_m", "rope_length_m")):
        if k in rope:
            extra[p] = _num(rope[k], f"{source} [rope] {k}")
    params = parameters_from_mapping(model_part, source=source)
    if extra:
        params = params.replace(source=source, **extra)

    req = data.get("requirements", {})
    _only(req, ("rope_safety_factor", "anchor_safety_factor", "slide_tolerance_mm",
                "min_wheel_load_kN", "allow_wheel_lift_off"), f"{source} [requirements]")
    lift = req.get("allow_wheel_lift_off", False)
    if not isinstance(lift, bool):
        raise ParameterError(f"{source} [requirements] allow_wheel_lift_off: true or false")
    winch = data.get("winch", {})
    _only(winch, ("pretension_kN", "pretension_min_kN", "pretension_max_kN"),
          f"{source} [winch]")
    if "pretension_kN" in winch:  # the baseline's pre-tension, where the search starts
        params = params.replace(source=source, pretension_kN=_num(
            winch["pretension_kN"], f"{source} [winch] pretension_kN"))
    lo = _num(winch.get("pretension_min_kN", 1.0), f"{source} [winch] pretension_min_kN")
    hi = _num(winch.get("pretension_max_kN", 40.0), f"{source} [winch] pretension_max_kN")
    if hi <= lo or hi >= params["rope_breaking_force_kN"]:
        raise ParameterError(f"{source} [winch]: need pretension_min_kN < pretension_max_kN < "
                             f"the rope's breaking force ({params['rope_breaking_force_kN']:g} kN)")

    baseline = load_plan("paper")
    task = data.get("task", {})
    _only(task, ("cycle_time_s", "settle_time_s", "rule"), f"{source} [task]")
    cycle = _num(task.get("cycle_time_s", baseline.total_duration), f"{source} [task] cycle_time_s")
    settle = _num(task.get("settle_time_s", 2.0), f"{source} [task] settle_time_s", 0.0, False)
    links: dict[str, LinkLimits] = {}
    given = data.get("links", {})
    for name in given:
        if name not in LINK_BY_NAME:
            close = difflib.get_close_matches(name, LINK_NAMES, n=1)
            raise ParameterError(f"{source}: unknown link [links.{name}]"
                                 + (f"; did you mean '{close[0]}'?" if close else ""))
    for name in LINK_NAMES:
        info, m = LINK_BY_NAME[name], baseline.links[name]
        u, k = info.unit, info.to_si
        g = given.get(name, {})
        keys = (f"start_{u}", f"end_{u}", f"max_speed_{u}_s", f"max_acceleration_{u}_s2",
                f"max_braking_{u}_s2")
        _only(g, keys, f"{source} [links.{name}]")
        where = f"{source} [links.{name}]"
        links[name] = LinkLimits(
            start=_num(g.get(keys[0], m.start / k), f"{where} {keys[0]}", -math.inf) * k,
            end=_num(g.get(keys[1], m.end / k), f"{where} {keys[1]}", -math.inf) * k,
            max_speed=_num(g.get(keys[2], m.max_speed / k), f"{where} {keys[2]}") * k,
            max_acceleration=_num(g.get(keys[3], m.max_acceleration / k), f"{where} {keys[3]}") * k,
            max_braking=_num(g.get(keys[4], m.max_braking / k), f"{where} {keys[4]}") * k,
        )
    rules = []
    for i, r in enumerate(task.get("rule", [])):
        where = f"{source} [[task.rule]] #{i + 1}"
        _only(r, ("link", "starts_after_end_of", "starts_after_start_of", "delay_s"), where)
        other = r.get("starts_after_end_of", r.get("starts_after_start_of"))
        if r.get("link") not in LINK_BY_NAME or other not in LINK_BY_NAME:
            raise ParameterError(f"{where}: 'link' and 'starts_after_end_of' (or "
                                 f"'starts_after_start_of') must name links of "
                                 f"{', '.join(LINK_NAMES)}")
        rules.append(Rule(r["link"], other, "starts_after_end_of" in r,
                          _num(r.get("delay_s", 0.0), f"{where} delay_s", 0.0, False)))
    return Site(
        params=params, links=links, baseline=baseline, cycle_time=cycle,
        pretension_range_kN=(lo, hi), settle_time=settle,
        requirements=Requirements(
            rope_safety_factor=_num(req.get("rope_safety_factor", 2.0),
                                    f"{source} rope_safety_factor"),
            anchor_safety_factor=_num(req.get("anchor_safety_factor", 2.0),
                                      f"{source} anchor_safety_factor"),
            slide_tolerance_mm=_num(req.get("slide_tolerance_mm", 10.0),
                                    f"{source} slide_tolerance_mm"),
            min_wheel_load_kN=_num(req.get("min_wheel_load_kN", 0.5),
                                   f"{source} min_wheel_load_kN", 0.0, False),
            allow_wheel_lift_off=lift),
        rules=tuple(rules), anchor_capacity_source=capacity_source,
        name=Path(source).stem if source.endswith(".toml") else source,
    )
