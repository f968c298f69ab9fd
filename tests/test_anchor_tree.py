"""The anchor tree (MODEL.md §10): a vertical stem leaning on its root plate, its
stiffness and capacity from height, diameter, species and tie height."""

import math

import numpy as np
import pytest

from anchorsim.model.anchor_tree import properties
from anchorsim.model.coordinates import INDEX
from anchorsim.model.harvester import G
from anchorsim.model.modes import parked_modes
from anchorsim.model.parameters import load_parameters
from anchorsim.model.simulation import compiled_integrator, parked_inputs
from anchorsim.model.statics import initial_state
from anchorsim.model.topology import topology_of
from anchorsim.trajectories import load_plan

# The topology paper-fit builds (its wide tyres).
FIT = topology_of(load_parameters("paper-fit"))

U0 = parked_inputs(load_plan("idle"))


def outputs(model, x, p):
    return dict(zip(model.output_names, np.asarray(model.outputs(x, U0, p)).ravel(),
                    strict=True))


def _tree_alone(params):
    """The tree with the rope's stiffness and damping made negligible beside its own."""
    return params.replace(rope_modulus_GPa=1e-3, rope_damping_N_s_m=0.0,
                          anchor_damping_ratio=0.0, pretension_kN=0.05)


def test_lean_frequency_is_the_root_plate_pendulum():
    """omega^2 = (k_plate||stem - m g h_cg) / (m h_cg^2), from hand formulas: a rigid stem
    of mass rho f pi/4 D^2 H on a plate of stiffness C_reg m / theta_fail, the stem's
    bending h_tie / (3 E I) in series."""
    params = _tree_alone(load_parameters("paper-fit"))
    model, _ = compiled_integrator(True, FIT)
    _, _, modal = parked_modes(model, params, U0)
    tree = [m for m in modal.modes if m.dominant[0][0] == "tree" and m.frequency_hz > 0]
    assert tree
    d, h = params["anchor_tree_diameter_m"], params["anchor_tree_height_m"]
    mass = 800.0 * 0.45 * math.pi / 4 * d**2 * h
    k_plate = 136.0 * mass / math.radians(2.5)
    k_stem = 3 * 12e9 * math.pi / 64 * d**4 / params["anchor_attachment_height_m"]
    k = 1 / (1 / k_plate + 1 / k_stem)
    h_cg = params["anchor_cg_height_m"]
    f = math.sqrt((k - mass * G * h_cg) / (mass * h_cg**2)) / (2 * math.pi)
    assert tree[0].frequency_hz == pytest.approx(f, rel=2e-3)
    assert properties(params.values)["lean_frequency_Hz"] == pytest.approx(f, rel=1e-9)


def test_the_lean_mode_has_its_damping_ratio():
    params = _tree_alone(load_parameters("paper-fit")).replace(anchor_damping_ratio=0.10)
    model, _ = compiled_integrator(True, FIT)
    _, _, modal = parked_modes(model, params, U0)
    tree = [m for m in modal.modes if m.dominant[0][0] == "tree" and m.frequency_hz > 0]
    assert tree[0].damping_ratio == pytest.approx(0.10, rel=0.02)


@pytest.mark.parametrize("h_tie", [1.0, 2.0])
def test_derived_capacity_is_the_critical_moment_over_the_tie_height(h_tie):
    """With no override, n_at = (C_reg m_stem / h_tie) / (S sin(pull, stem)): doubling the
    tie height halves the capacity."""
    params = load_parameters("paper-fit").replace(anchor_capacity_kN=0.0,
                                                  anchor_attachment_height_m=h_tie)
    model, _ = compiled_integrator(True, FIT)
    init = initial_state(model, params, U0)
    y = outputs(model, init.x0, init.p)
    d, h = params["anchor_tree_diameter_m"], params["anchor_tree_height_m"]
    m_crit = 136.0 * 800.0 * 0.45 * math.pi / 4 * d**2 * h
    perpendicular = y["rope_tension_N"] * math.sin(y["rope_angle_to_stem_rad"])
    assert y["anchor_safety_factor"] == pytest.approx(m_crit / h_tie / perpendicular, rel=1e-9)


def test_the_stem_is_vertical_and_the_pull_angle_follows_the_slope():
    """A rope nearly parallel to the ground meets a vertical stem at 90 deg + the slope's
    angle (plus the chord's own tilt): sin of it is about cos(slope)."""
    model, _ = compiled_integrator(True, FIT)
    for slope in (0.0, 57.735, 100.0):
        params = load_parameters("paper-fit").replace(slope_percent=slope,
                                                      anchor_capacity_kN=0.0)
        init = initial_state(model, params, U0)
        y = outputs(model, init.x0, init.p)
        a = math.atan(slope / 100)
        # the chord rises from the tie point to the winch exit by ~1 m over 30 m
        assert y["rope_angle_to_stem_rad"] == pytest.approx(math.pi / 2 + a, abs=0.06)


def test_tree_lean_balances_the_pull_moment():
    """Statics of the tree alone: the plate's moment k theta equals the pull's moment
    about the plate, S h_tie sin(pull, stem), less the leaning weight m g h_cg theta."""
    params = load_parameters("paper-fit").replace(slope_percent=80.0)
    model, _ = compiled_integrator(True, FIT)
    init = initial_state(model, params, U0)
    y = outputs(model, init.x0, init.p)
    tree = properties(params.values)
    theta = init.x0[INDEX["tree"]] / params["anchor_cg_height_m"]
    assert theta == pytest.approx(y["anchor_lean_rad"], rel=1e-12)
    moment_pull = (y["rope_tension_N"] * params["anchor_attachment_height_m"]
                   * math.sin(y["rope_angle_to_stem_rad"]))
    restoring = (tree["lean_stiffness_N_m_rad"] * theta
                 - tree["mass_kg"] * G * params["anchor_cg_height_m"] * math.sin(theta))
    assert restoring == pytest.approx(moment_pull, rel=0.02)
    assert np.isfinite(y["anchor_safety_factor"])


def test_the_lean_stays_small_where_its_kinematics_are_linearised():
    """harvester.py moves the stem's points linearly in the lean: the baseline's largest
    lean is the pull's moment over the plate's stiffness, under 1 deg."""
    from anchorsim.model.simulation import simulate

    res = simulate("paper-fit", "paper")
    lean = np.abs(res.output("anchor_lean_rad")).max()
    tree = properties(res.params.values)
    peak = res.output("rope_tension_N").max()
    assert lean < math.radians(1.0)
    assert lean == pytest.approx(peak * res.params["anchor_attachment_height_m"]
                                 / tree["lean_stiffness_N_m_rad"], rel=0.3)
