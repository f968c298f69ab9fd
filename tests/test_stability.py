"""Stability measures (MODEL.md §11, model/stability.py) against hand statics of the
machine's own mass points: the static tipping point, the barrier and the moment ratio."""

import math

import numpy as np
import pytest

from anchorsim.model.coordinates import INDEX, NQ, NZ
from anchorsim.model.harvester import G, build_model
from anchorsim.model.parameters import load_parameters
from anchorsim.model.statics import EquilibriumError, initial_state, static_wheel_loads

MODEL = build_model()
SLEWED = np.zeros(12)
SLEWED[:4] = [math.radians(90), math.radians(40), 0.0, 1.0]  # the crane over the +z side
START = np.zeros(12)
START[:4] = [0.0, math.radians(10), math.radians(60), 0.0]
STIFF = ("suspension_stiffness_N_m", "tyre_stiffness_y_N_m", "soil_stiffness_N_m",
         "crane_stiffness_N_m", "head_mount_stiffness_N_m", "axle_guidance_stiffness_N_m")


def machine_points(params, x, u, p):
    """Masses and slope-frame positions of the machine's mass points (no rope, no tree)."""
    pos, _, mass = (np.asarray(v) for v in MODEL.mass_points(x, u, p))
    keep = [i for i, n in enumerate(MODEL.mass_point_names)
            if not n.startswith(("rope", "anchor"))]
    return mass[0, keep], pos[:, keep]


def output(x, u, p, name):
    return float(np.asarray(MODEL.outputs(x, u, p)).ravel()[MODEL.output_names.index(name)])


def rigid(log_density):
    base = load_parameters("paper-fit")
    return base.replace(slope_percent=0.0, pretension_kN=1.0, log_density_kg_m3=log_density,
                        **{k: base[k] * 100 for k in STIFF})


def test_a_stiff_machine_tips_where_the_weights_resultant_reaches_the_tipping_line():
    # By hand, on the unloaded geometry: the log density at which the machine's c.g. is
    # over the +z wheels' contact line (masses are linear in it).
    def moment(rho):
        p = rigid(rho)
        mass, pos = machine_points(p, np.zeros(2 * NQ + NZ), SLEWED,
                                   np.concatenate([p.vector(), [30.0]]))
        return float(mass @ (pos[2] - p["track_width_m"] / 2))

    m0, m1 = moment(100.0), moment(3000.0)
    rho_hand = 100.0 - m0 * 2900.0 / (m1 - m0)

    def far_side(rho):  # what the -z side's wheels carry at rest (0: the side has lifted)
        try:
            return np.maximum(static_wheel_loads(MODEL, rigid(rho), SLEWED)[1::2], 0).sum()
        except EquilibriumError:  # no rest state: it has tipped
            return 0.0

    lo, hi = 0.5 * rho_hand, 1.2 * rho_hand
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if far_side(mid) > 0 else (lo, mid)
    assert lo == pytest.approx(rho_hand, rel=0.01)
    assert far_side(0.95 * rho_hand) > 500.0  # [N] 5 % lighter, it stands on both sides
    # Just before it lifts, the moment and load-transfer ratios have reached 1.
    p = rigid(0.999 * lo).replace(wheel_friction=2.0)
    init = initial_state(MODEL, p, SLEWED)
    assert output(init.x0, SLEWED, init.p, "moment_ratio") == pytest.approx(1.0, abs=0.02)
    assert output(init.x0, SLEWED, init.p, "load_transfer_ratio") > 0.98
    p = rigid(0.8 * lo).replace(wheel_friction=2.0)
    init = initial_state(MODEL, p, SLEWED)
    assert output(init.x0, SLEWED, init.p, "moment_ratio") < 0.95


@pytest.mark.parametrize("slope", [0.0, 50.0])
def test_at_rest_the_barrier_and_moment_ratio_are_those_of_hand_statics(slope):
    params = load_parameters("paper-fit").replace(slope_percent=slope, pretension_kN=1.0)
    u = SLEWED
    init = initial_state(MODEL, params, u)
    mass, pos = machine_points(params, init.x0, u, init.p)
    cg = pos @ mass / mass.sum()
    # The +z side's line: its contacts under the wheel centres, on the ground plane.
    q = init.x0[:NQ]
    half = params["track_width_m"] / 2
    contacts = [np.array([params[f"axle_{a}_x_m"] + q[INDEX[f"wheel{2 * a - 1}_x"]],
                          -params["cg_height_m"], half + q[INDEX[f"wheel{2 * a - 1}_z"]]])
                for a in (1, 2, 3)]
    line_z = np.mean([c[2] for c in contacts])
    d = line_z - cg[2]
    h = cg[1] + params["cg_height_m"]
    a = math.atan(slope / 100)
    barrier = mass.sum() * G * math.cos(a) * (math.hypot(d, h) - h)
    assert output(init.x0, u, init.p, "tip_distance_m") == pytest.approx(d, abs=2e-3)
    assert output(init.x0, u, init.p, "tip_barrier_J") == pytest.approx(barrier, rel=0.01)
    assert output(init.x0, u, init.p, "energy_margin") == pytest.approx(1.0)
    loads = np.array([output(init.x0, u, init.p, f"wheel{k}_load_N") for k in range(1, 7)])
    m_far = loads[1::2].sum() * 2 * half
    inside = np.maximum(line_z - pos[2], 0)  # each point's lever inside the line
    ratio = 1 - m_far / (G * math.cos(a) * mass @ inside)
    assert output(init.x0, u, init.p, "moment_ratio") == pytest.approx(ratio, abs=0.01)
