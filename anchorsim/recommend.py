"""The answer a planner acts on: what to set, where it is safe, which anchor tree is big
enough, how likely it fails, or why nothing is safe here and what would change that.

One function per result (a run's summary, an optimum, an envelope, a risk summary) turns
its record (the JSON the command writes) into a ``Recommendation``; ``combine`` joins
several. The command line prints ``Recommendation.text()``, the web page shows the same
fields, and result files carry ``as_dict()``. A figure beside its limit is never rounded
across it (``no_cross``); the optimiser's solver status stays in its JSON.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from anchorsim.model.judge import no_cross

# What would change each failed criterion, most direct first (the judge's names).
REMEDIES: dict[str, tuple[str, ...]] = {
    "tip_over": ("slew the loaded crane more slowly, or with less reach, towards the "
                 "stacking side (`anchorsim optimize` finds the timing)",
                 "a longer cycle time, so the links brake more gently",
                 "a lighter head and log"),
    "stability": ("slow the slew at full reach (`anchorsim optimize`)",
                  "a longer cycle time, so the links brake more gently"),
    "rope": ("a rope with a higher breaking force", "a gentler crane motion that lowers the "
             "peak tension (`anchorsim optimize`)"),
    "anchor": ("a bigger anchor tree (`simulate --size-anchor` sizes one per species, as the "
               "page's result does) or a second anchor",
               "a gentler crane motion that lowers the peak tension (`anchorsim optimize`)",
               "less pre-tension, if the machine still holds"),
    "winch": ("a constant-pull set-point above what the parked machine needs on this slope",),
    "slide": ("more pre-tension, with an anchor that takes it",
              "a gentler or longer crane cycle (`anchorsim optimize`)",
              "a larger slide tolerance, if the site allows it"),
    "wheel_load": ("a longer cycle time or less reach when slewing with the log",
                   "accept a wheel lifting off (allow_wheel_lift_off), if the site allows"),
    "still_moving": ("watch longer (--settle-max): the machine had not come to rest",),
    "partial": ("run the whole operation (--duration at least the plan's)",),
}
# How a criterion's figure stands to its limit: True where a larger value is better.
LARGER_IS_BETTER = {"rope": True, "anchor": True, "wheel_load": True, "stability": True,
                    "slide": False}


@dataclass(frozen=True)
class AnchorSize:
    """The smallest stem of a species that keeps the anchor margin, found by the model."""

    species: str
    diameter_cm: float  # breast height, rounded up to a whole cm
    height_m: float  # its height, at the site's tree's slenderness
    margin: float  # the anchor margin the run with that stem gave
    required: float
    capacity_kN: float

    def text(self) -> str:
        return (f"a {self.species.replace('_', ' ')} of at least {self.diameter_cm:.0f} cm "
                f"breast-height diameter (about {self.height_m:.0f} m tall, as slender as "
                "the site's tree) keeps the anchor margin "
                f">= {self.required:g} (the model gives "
                f"{no_cross(self.margin, self.required, True)} with it; it holds "
                f"{self.capacity_kN:.1f} kN at the tie point)")


@dataclass(frozen=True)
class Recommendation:
    """The answer in words.

    Attributes
    ----------
    verdict : str
        ``"safe"``, ``"unsafe"``, ``"no safe setting"`` or ``"not computed"``.
    headline : str
        One sentence: what to do.
    settings : tuple of str
        What to set, each with its value and unit.
    safe_slopes_percent : tuple of (low, high)
        Where the setup is safe (an envelope), empty if not known.
    anchor : tuple of AnchorSize
        Trees big enough, per species (when sized).
    risk : str or None
        How likely it fails (when risk ran).
    reasons : tuple of str
        Why it is not safe (the judge's reasons, or the optimiser's diagnosis).
    remedies : tuple of str
        What would change that, most direct first.
    """

    verdict: str
    headline: str
    settings: tuple[str, ...] = ()
    safe_slopes_percent: tuple[tuple[float, float], ...] = ()
    anchor: tuple[AnchorSize, ...] = ()
    risk: str | None = None
    reasons: tuple[str, ...] = ()
    remedies: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default=())

    def as_dict(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "headline": self.headline,
                "settings": list(self.settings),
                "safe_slopes_percent": [list(r) for r in self.safe_slopes_percent],
                "safe_slopes_deg": [[_deg(a), _deg(b)] for a, b in self.safe_slopes_percent],
                "anchor": [{"species": a.species, "diameter_cm": a.diameter_cm,
                            "height_m": a.height_m, "margin": a.margin,
                            "required": a.required, "capacity_kN": a.capacity_kN,
                            "text": a.text()} for a in self.anchor],
                "risk": self.risk, "reasons": list(self.reasons),
                "remedies": list(self.remedies), "notes": list(self.notes)}

    def text(self) -> str:
        """The recommendation as the command line prints it."""
        lines = [f"RECOMMENDATION: {self.headline}"]
        lines += [f"  set {s}" for s in self.settings]
        if self.safe_slopes_percent:
            lines.append("  safe on " + slopes_text(self.safe_slopes_percent))
        lines += [f"  anchor: {a.text()}" for a in self.anchor]
        if self.risk:
            lines.append(f"  risk: {self.risk}")
        lines += [f"  why not safe: {r}" for r in self.reasons]
        lines += [f"  {i}. {r}" for i, r in enumerate(self.remedies, 1)]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _deg(percent: float) -> float:
    return math.degrees(math.atan(percent / 100.0))


def slopes_text(runs: tuple[tuple[float, float], ...] | list) -> str:
    """Slope intervals in % and degrees."""
    return ", ".join(f"{a:.1f}-{b:.1f} % ({_deg(a):.1f}-{_deg(b):.1f} deg)" for a, b in runs)


def remedies_for(failed: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """What would change each failed criterion, in the judge's rank order, each once."""
    out: list[str] = []
    for c in failed:
        for r in REMEDIES.get(c, ()):
            if r not in out:
                out.append(r)
    return tuple(out)


def for_run(summary: dict[str, Any]) -> Recommendation:
    """From a run's summary.json (``anchorsim simulate``)."""
    v = summary["verdict"]
    params = summary["provenance"]["inputs"]["parameters"]
    slope = _value(params, "slope_percent")
    s_r0 = _value(params, "pretension_kN")
    where = f"on {slope:.1f} % ({_deg(slope):.1f} deg)"
    pull = "constant-pull set-point" if _value(params, "winch_mode") == "constant-pull" \
        else "pre-tension"
    if v["safe"]:
        return Recommendation(
            "safe", f"this setup meets every requirement {where}: set the {pull} to "
            f"{s_r0:g} kN and run the crane on this plan",
            settings=(f"{pull} {s_r0:g} kN",))
    if v["limiting"] == "not computed":
        return Recommendation("not computed", "the run could not be computed: no verdict",
                              reasons=tuple(v["reasons"]))
    return Recommendation(
        "unsafe", f"not safe as set {where} ({pull} {s_r0:g} kN): "
        + "; ".join(v["reasons"][:1]), reasons=tuple(v["reasons"]),
        remedies=remedies_for(v["failed"]))


def for_optimum(record: dict[str, Any]) -> Recommendation:
    """From an optimum.json (``anchorsim optimize``): what to set, or why nothing is safe."""
    if record.get("status") == "infeasible" and "pretension_kN" not in record:
        # refused before the search: the message says why and what would change it
        message = str(record.get("message", "the site is infeasible"))
        _, _, remedy = message.rpartition(": ")
        return Recommendation("no safe setting", f"no safe setting here: {message}",
                              reasons=(message,), remedies=(remedy,) if remedy else ())
    pull = ("constant-pull set-point" if record.get("winch_mode") == "constant-pull"
            else "pre-tension")
    settings = [f"{pull} {record['pretension_kN']:.1f} kN"]
    for link, t in record.get("links", {}).items():
        unit = "m/s" if "max_speed_m_s" in t else "deg/s"
        peak = t.get("peak_speed_m_s", t.get("peak_speed_deg_s"))
        limit = t.get("max_speed_m_s", t.get("max_speed_deg_s"))
        settings.append(f"{link}: move from {t['start_time_s']:.2f} s to "
                        f"{t['end_time_s']:.2f} s, at most {peak:.3g} {unit} (its limit "
                        f"{limit:g} {unit})")
    req_r, req_a = record["required_rope_safety_factor"], record["required_anchor_safety_factor"]
    figures = (f"peak rope tension {record['peak_rope_tension_kN']:.1f} kN (was "
               f"{record['baseline_peak_rope_tension_kN']:.1f}), rope margin "
               f"{no_cross(record['rope_safety_factor'], req_r, True)} (>= {req_r:g}), "
               f"anchor margin {no_cross(record['anchor_safety_factor'], req_a, True)} "
               f"(>= {req_a:g})")
    if record.get("feasible"):
        return Recommendation(
            "safe", f"set the {pull} to {record['pretension_kN']:.1f} kN and run the "
            f"crane on the exported timings (plan.json, plan.csv): {figures}",
            settings=tuple(settings))
    diagnosis = tuple(record.get("diagnosis", ()))
    return Recommendation(
        "no safe setting", "no safe setting here: the best the optimiser found still "
        + (diagnosis[0] if diagnosis else "fails a requirement") + f" ({figures})",
        settings=(), reasons=diagnosis or tuple(record["verdict"]["reasons"]),
        remedies=_ranked_diagnosis(diagnosis) or remedies_for(record["verdict"]["failed"]),
        notes=(f"the best point found: {'; '.join(settings)}",))


def _ranked_diagnosis(diagnosis: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The diagnosis' remedies (each says what 'is needed' or 'would be needed'), safety
    first, in the order the optimiser gave."""
    out = []
    for d in diagnosis:
        _, _, after = d.partition(" at best: ")
        out.append(after or d)
    return tuple(out)


def for_envelope(record: dict[str, Any], pretension_kN: float) -> Recommendation:
    """From an envelope.json (``anchorsim envelope``): where the setup is safe."""
    runs = tuple(tuple(r) for r in record["safe_slopes_percent"])
    notes = []
    for row in record.get("map_boundary", []):
        if row["safe_slopes_percent"] != "none":
            notes.append(f"with {row['pretension_kN']:g} kN: safe on "
                         f"{row['safe_slopes_percent']} %")
    if not runs:
        return Recommendation(
            "no safe setting", f"no slope from 0 to 100 % is safe at {pretension_kN:g} kN "
            "pre-tension", reasons=tuple(record.get("limited_by", ())),
            remedies=remedies_for(record.get("limited_by", ())), notes=tuple(notes))
    own = record["verdict"]["safe"]
    return Recommendation(
        "safe" if own else "unsafe",
        ("" if own else "not safe on its own slope; ")
        + f"at {pretension_kN:g} kN pre-tension this setup is safe on "
        + slopes_text(runs) + (" (not one interval: steeper is not always less safe)"
                               if not record["one_interval"] else ""),
        settings=(f"pre-tension {pretension_kN:g} kN",), safe_slopes_percent=runs,
        reasons=() if record["verdict"]["safe"] else tuple(record["verdict"]["reasons"]),
        notes=tuple(notes))


def risk_text(summary: dict[str, Any]) -> str:
    """How likely it fails, and what drives it most, from a risk summary."""
    probs = summary["probabilities"]
    u = probs["unsafe"]
    text = (f"unsafe in {u['failures']} of {u['n']} samples of what is uncertain: "
            f"P = {u['p']:.2f} (95 % {u['low']:.2f}-{u['high']:.2f})")
    worst = [(c, p) for c, p in probs.items() if c != "unsafe" and p["failures"]
             and c != "runs_away_without_rope"]
    if worst:
        c, p = max(worst, key=lambda cp: cp[1]["p"])
        text += f"; most often {c.replace('_', ' ')} ({p['p']:.2f})"
        sens = {k: v for k, v in summary["sensitivity"].get(f"fails_{c}", {}).items()
                if v["rank_correlation"] == v["rank_correlation"]}
        if sens and 0 < p["failures"] < p["n"]:
            top = max(sens, key=lambda k: abs(sens[k]["rank_correlation"]))
            text += f", driven most by {top} (rank correlation " \
                    f"{sens[top]['rank_correlation']:+.2f})"
    away = probs.get("runs_away_without_rope")
    if away and away["failures"]:
        text += (f"; without its rope the machine would run away in {away['failures']} of "
                 f"{away['n']}")
    return text


def for_risk(summary: dict[str, Any]) -> Recommendation:
    """From a risk.json (``anchorsim risk``)."""
    u = summary["probabilities"]["unsafe"]
    verdict = "safe" if u["failures"] == 0 else "unsafe"
    return Recommendation(verdict, ("no sample of what is uncertain fails" if not
                                    u["failures"] else "this setup fails in "
                                    f"{u['failures']} of {u['n']} samples"),
                          risk=risk_text(summary))


def combine(first: Recommendation, *more: Recommendation) -> Recommendation:
    """``first`` with the safe slopes, anchor sizes, risk and notes of the others."""
    out = first
    for r in more:
        out = replace(out, safe_slopes_percent=out.safe_slopes_percent or r.safe_slopes_percent,
                      anchor=out.anchor + r.anchor, risk=out.risk or r.risk,
                      notes=out.notes + r.notes)
    return out


def _value(params: dict[str, Any], key: str) -> Any:
    """A parameter from a result's ``parameters`` block (by group, as written)."""
    for group in params.values():
        if isinstance(group, dict) and key in group:
            return group[key]
    raise KeyError(key)


__all__ = ["AnchorSize", "Recommendation", "combine", "for_envelope", "for_optimum",
           "for_risk", "for_run", "no_cross", "remedies_for", "risk_text", "slopes_text"]
