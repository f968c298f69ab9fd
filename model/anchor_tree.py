"""The anchor tree as a vertical stem on its root plate (MODEL.md §7, §10): one formula set.

The stem stands vertical (not normal to the slope) and leans, as a rigid body, about its
root plate; the plate's rotational stiffness is its secant stiffness up to failure,
``k_plate = M_crit / theta_fail``, with the critical turning moment from the stem mass,
``M_crit = C_reg m_stem`` (ForestGALES). Below the tie point the stem also bends as a
cantilever; that compliance, ``h_tie / (3 E I)`` per unit moment, adds in series to the
plate's, so the one lean coordinate keeps the tie point's quasi-static stiffness. The
capacity at the tie point is the force whose moment about the plate reaches M_crit,
``F_at = M_crit / h_tie``, unless the parameter set gives ``anchor_capacity_kN`` (> 0).

Plain arithmetic on floats or CasADi symbols (SI), so the model and the site files use
the very same formulas.
"""

from __future__ import annotations

import math
from typing import Any

# Root-plate anchorage by species (ForestGALES; MODEL.md §7): the parameters that
# ``[anchor] species = "..."`` sets in a config or site file.
SPECIES: dict[str, dict[str, float]] = {
    # C_reg: middle of 112-161 N m/kg; fresh wood density; stem form factor
    "norway_spruce": {"anchor_c_reg_N_m_kg": 136.0, "anchor_wood_density_kg_m3": 800.0,
                      "anchor_stem_form_factor": 0.45},
}


def stem_mass(diameter: Any, height: Any, density: Any, form_factor: Any) -> Any:
    """Stem mass [kg]: ``rho f pi/4 D^2 H`` (form factor f on the cylinder)."""
    return density * form_factor * math.pi / 4 * diameter**2 * height


def critical_moment(c_reg: Any, mass: Any) -> Any:
    """Critical turning moment of the root plate [N m]: ``C_reg m_stem``."""
    return c_reg * mass


def lean_stiffness(m_crit: Any, theta_fail: Any, modulus: Any, diameter: Any,
                   h_tie: Any) -> Any:
    """Rotational stiffness of the tree at its tie point [N m/rad]: root plate
    (``M_crit / theta_fail``) in series with the stem's bending below the tie point."""
    second_moment = math.pi / 64 * diameter**4
    return 1 / (theta_fail / m_crit + h_tie / (3 * modulus * second_moment))


def tie_point_capacity(m_crit: Any, h_tie: Any) -> Any:
    """Force at the tie point, perpendicular to the stem, that uproots the tree [N]."""
    return m_crit / h_tie


def lean_damping(damping_ratio: Any, stiffness: Any, inertia: Any) -> Any:
    """Rotational damping [N m s/rad] giving the lean mode ``damping_ratio``."""
    return 2 * damping_ratio * (stiffness * inertia) ** 0.5


def properties(v: dict[str, float]) -> dict[str, float]:
    """The derived tree of a parameter set's values (boundary units in ``v``; SI out)."""
    d, h = v["anchor_tree_diameter_m"], v["anchor_tree_height_m"]
    h_tie, h_cg = v["anchor_attachment_height_m"], v["anchor_cg_height_m"]
    mass = stem_mass(d, h, v["anchor_wood_density_kg_m3"], v["anchor_stem_form_factor"])
    m_crit = critical_moment(v["anchor_c_reg_N_m_kg"], mass)
    k = lean_stiffness(m_crit, math.radians(v["anchor_root_plate_failure_rotation_deg"]),
                       v["anchor_stem_modulus_GPa"] * 1e9, d, h_tie)
    derived = tie_point_capacity(m_crit, h_tie)
    override = v["anchor_capacity_kN"] * 1e3
    inertia = mass * h_cg**2
    stiffness_net = k - mass * 9.81 * h_cg  # the leaning weight takes some back
    return {
        "mass_kg": mass,
        "critical_moment_N_m": m_crit,
        "lean_stiffness_N_m_rad": k,
        "capacity_N": override if override > 0 else derived,
        "capacity_from_root_plate_N": derived,
        "lean_frequency_Hz": math.sqrt(max(stiffness_net, 0.0) / inertia) / (2 * math.pi),
    }


def capacity_kN(v: dict[str, float]) -> float:
    """The anchor's capacity F_at [kN] of a parameter set's values: the override, or the
    root plate's ``M_crit / h_tie``."""
    return properties(v)["capacity_N"] / 1e3
