"""Parameter set ``paper-fit``: ``paper`` with the wheel friction fitted to Fig. 4.

Tab. 1's mu = 0.4 cannot give Tab. 3's tensions under plain statics (MODEL.md §9); the
paper's Fig. 4 (knee at ~55 %, mean 65 kN at 100 %) is consistent with an effective mu
near 0.5. The value below is printed by ``python -m anchorsim.model.fit_friction``, which fits it
by least squares on the static rope tension of this model against those two points.
"""

from . import paper

FITTED_WHEEL_FRICTION = 0.513  # printed by `python -m anchorsim.model.fit_friction`


def values() -> tuple[dict[str, float], dict[str, str]]:
    """(values, sources) of this set."""
    vals, sources = paper.values()
    vals["wheel_friction"] = FITTED_WHEEL_FRICTION
    sources["wheel_friction"] = (
        "fitted to paper Fig. 4 (knee ~55 %, mean 65 kN at 100 %) by model/fit_friction.py"
    )
    return vals, sources
