"""Fit the wheel friction of ``paper-fit`` to the paper's Fig. 4 (MODEL.md §9).

Fig. 4 puts the knee (the slope above which the rope, not the wheels, holds the machine)
at about 55 % and the mean rope tension at 100 % slope at 65 kN. Statics of this model
give both as functions of the wheel friction mu: the knee is the slope at which the
rope tension needed with every wheel at its friction limit equals the pre-tension, and
at 100 % the mean dynamic tension is close to that static need. The fit minimises the
sum of the squared relative misfits of the two.

Run: ``python -m anchorsim.model.fit_friction`` (prints the table and the fitted value).
"""

from __future__ import annotations

import math

import numpy as np

from .harvester import model_for
from .parameters import ParameterSet, builtin
from .reference import FIG4
from .statics import knee_slope, static_need

START_POSE = np.array([0.0, math.radians(10), math.radians(60), 0.0] + [0.0] * 8)


def _static_need(params: ParameterSet, slope_percent: float, mu: float) -> float:
    return static_need(model_for(params), params.replace(wheel_friction=mu), START_POSE,
                       slope_percent)


def misfit(params: ParameterSet, mu: float) -> tuple[float, float, float]:
    """(objective, knee [%], static need at 100 % [kN]) for friction ``mu``."""
    k = knee_slope(model_for(params), params.replace(wheel_friction=mu), START_POSE)
    s100 = _static_need(params, 100.0, mu) / 1e3
    obj = ((k - FIG4["knee_percent"]) / FIG4["knee_percent"]) ** 2 + (
        (s100 - FIG4["mean_kN"][1]) / FIG4["mean_kN"][1]) ** 2
    return obj, k, s100


def fit(params: ParameterSet | None = None, lo: float = 0.40, hi: float = 0.65,
        tol: float = 1e-4) -> float:
    """Golden-section search for the friction minimising ``misfit``."""
    params = params or fit_base()
    g = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = misfit(params, c)[0], misfit(params, d)[0]
    while b - a > tol:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = misfit(params, c)[0]
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = misfit(params, d)[0]
    return 0.5 * (a + b)


def fit_base() -> ParameterSet:
    """What the fit varies the friction of: ``paper-fit``'s machine as built (its wide
    tyres; MODEL.md §11), everything else the paper's."""
    return builtin("paper-fit")


def main() -> None:
    params = fit_base()
    print("wheel friction -> knee [%] and static rope tension at 100 % slope [kN]")
    print(f"paper Fig. 4: knee {FIG4['knee_percent']:g} %, mean {FIG4['mean_kN'][1]:g} kN at 100 %")
    for mu in (0.40, 0.45, 0.50, 0.55, 0.60):
        _, k, s = misfit(params, mu)
        print(f"  mu = {mu:.2f}: knee {k:5.1f} %, {s:5.1f} kN")
    mu = fit(params)
    _, k, s = misfit(params, mu)
    print(f"fitted: mu = {mu:.3f} (knee {k:.1f} %, {s:.1f} kN at 100 %)")


if __name__ == "__main__":
    main()
