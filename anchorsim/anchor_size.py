"""Which anchor tree is big enough: the smallest breast-height diameter per species that
keeps the anchor margin, found by the model (the run judged as every command judges it).

A smaller or larger tree of the site's slenderness (its height over its diameter kept:
the model has no height-diameter relation of its own) has a capacity growing as its stem
mass, D^2 H ~ D^3 (``model.anchor_tree``), and the peak pull across the stem hardly
changes with the tree's stiffness, so the margin grows about as D^3: a first guess
D0 (n_required / n0)^(1/3), refined by the secant of the margin in D^3 until it is met,
then rounded up to a whole centimetre and run once more to confirm. The capacity is the
tree's (a fixed ``anchor_capacity_kN`` is set aside).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from anchorsim.model.anchor_tree import SPECIES, capacity_kN
from anchorsim.model.horizon import Horizon
from anchorsim.model.judge import Requirements
from anchorsim.model.parameters import ParameterSet
from anchorsim.model.simulation import DEFAULT_DT
from anchorsim.trajectories import MotionPlan

from .batch import run_point
from .recommend import AnchorSize

MAX_RUNS = 6
SMALLEST_CM, LARGEST_CM = 5.0, 250.0


class AnchorSizeError(RuntimeError):
    """The margin could not be computed (the run failed) or no stem in range keeps it."""


def size_anchor(params: ParameterSet, plan: MotionPlan, horizon: Horizon | None,
                requirements: Requirements | None = None, *, dt: float = DEFAULT_DT,
                species: tuple[str, ...] | None = None,
                progress: Callable[[int], None] | None = None) -> tuple[AnchorSize, ...]:
    """The smallest stem per species (``model.anchor_tree.SPECIES``) whose anchor margin
    over the run is at least the required one, at the site's tree height."""
    req = requirements or Requirements()
    out = []
    for name in species or tuple(SPECIES):
        p = params.replace(source=f"anchor sizing ({name})", anchor_capacity_kN=0.0,
                           **SPECIES[name])
        out.append(_smallest(p, plan, horizon, req, dt, name, progress))
    return tuple(out)


def _tree(p: ParameterSet, diameter_m: float) -> dict[str, float]:
    """A tree of ``p``'s slenderness with this diameter (its tie point kept below the
    top)."""
    slender = p["anchor_tree_height_m"] / p["anchor_tree_diameter_m"]
    return {"anchor_tree_diameter_m": diameter_m, "anchor_tree_height_m": slender * diameter_m}


def _margin(p: ParameterSet, plan: MotionPlan, horizon: Horizon | None, dt: float,
            diameter_m: float) -> float:
    row = run_point(p, plan, _tree(p, diameter_m), dt, horizon)
    if not row["computed"]:
        raise AnchorSizeError(f"the run with a {diameter_m * 100:.0f} cm stem failed: "
                              f"{row['error']}")
    return float(row["anchor_safety_factor_min"])


def _smallest(p: ParameterSet, plan: MotionPlan, horizon: Horizon | None, req: Requirements,
              dt: float, name: str, progress: Callable[[int], None] | None) -> AnchorSize:
    need = req.anchor_safety_factor
    d0 = p["anchor_tree_diameter_m"]
    n0 = _margin(p, plan, horizon, dt, d0)
    tried = [(d0, n0)]
    d = d0 * (need / n0) ** (1 / 3)
    for _ in range(MAX_RUNS):
        d = min(max(d, SMALLEST_CM / 100), LARGEST_CM / 100)
        n = _margin(p, plan, horizon, dt, d)
        tried.append((d, n))
        if progress:
            progress(len(tried))
        if need <= n <= need * 1.01:
            break
        (da, na), (db, nb) = tried[-2], tried[-1]
        if nb == na:
            break
        # the margin linear in D^3 through the last two runs
        d3 = db**3 + (need * 1.005 - nb) * (db**3 - da**3) / (nb - na)
        d = max(d3, (SMALLEST_CM / 100) ** 3) ** (1 / 3)
    # round up to a whole cm, and confirm it holds (else one cm more, a few times)
    ok = [x for x in tried if x[1] >= need]
    d = min(ok)[0] if ok else max(tried)[0]
    cm = math.ceil(d * 100 - 1e-9)
    for _ in range(5):
        if cm > LARGEST_CM:
            raise AnchorSizeError(f"no {name} up to {LARGEST_CM:.0f} cm keeps the anchor "
                                  f"margin {need:g}")
        n = _margin(p, plan, horizon, dt, cm / 100)
        if n >= need:
            break
        cm += 1
    else:
        raise AnchorSizeError(f"the {name} margin did not reach {need:g} near {cm} cm")
    sized = p.replace(**_tree(p, cm / 100))
    return AnchorSize(name, float(cm), float(sized["anchor_tree_height_m"]), n, need,
                      capacity_kN(sized.values))


__all__ = ["AnchorSizeError", "size_anchor"]
