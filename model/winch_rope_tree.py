"""The winch on its frame and its drum, the rope with its sag and mass, and the anchor tree
on its root plate (MODEL.md §4, §10)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from . import anchor_tree
from .body import Frame, G
from .coordinates import NSLIP
from .elements import MassPoint, OneSidedSpring, Spring, one_sided_force, ramp

# How fast a slipping winch brake sheds the pull above its holding force [s]: a
# regularisation (the pull overshoots the holding force by c_r BRAKE_SLIP_TIME_S per m/s of
# slip, 2.9 kN on the paper's rope). Its rate, 1 / 0.01 s (up to 4/3 of it on the ramp's
# onset), is of the order of a sliding wheel's (~100 1/s) and far below the model's
# fastest modes (~1,450 1/s): it does not bound the RK4 step (model.modes).
BRAKE_SLIP_TIME_S = 0.01
# Gauss-Legendre points (s, weight) on [0, 1]: exact for polynomials up to degree 5.
ROPE_GAUSS_POINTS = ((0.5 - 0.5 * 0.6**0.5, 5 / 18), (0.5, 8 / 18),
                     (0.5 + 0.5 * 0.6**0.5, 5 / 18))


@dataclass(frozen=True, eq=False)
class Rope:
    """What the outputs read of the winch, rope and tree."""

    tension: ca.SX
    chord: ca.SX
    length: ca.SX
    sag: ca.SX
    n0: ca.SX
    stretch: ca.SX
    area: ca.SX
    stem: ca.SX
    lean: ca.SX
    capacity: ca.SX
    payout: ca.SX
    line_speed: ca.SX  # the payout's rate (> 0: paying out)
    brake_slip: ca.SX  # the part of it the brake lets slip


def winch_rope_tree_elements(f: Frame) -> tuple[list, Rope]:
    """The winch on its frame, the rope with its sag and mass, the anchor tree."""
    q, qd, theta, thetad, par, qv = f.q, f.qd, f.theta, f.thetad, f.par, f.qv
    h_cg, g_dir, cos_a, sin_a, body_point = f.h_cg, f.g_dir, f.cos_a, f.sin_a, f.body_point
    elements: list = []
    # --- winch, rope and anchor tree
    # The tree stands vertical (slope frame: up = -g_dir) on its root plate, at the point
    # of the ground that puts the tie point a rope length from the winch's exit; it leans
    # as a rigid stem about the plate, downhill along the horizontal h_dir (MODEL.md §10).
    up, h_dir = -g_dir, ca.vertcat(cos_a, sin_a, 0)
    h_tie, h_tree = par("anchor_attachment_height_m"), par("anchor_cg_height_m")
    w_exit0 = ca.vertcat(par("winch_x_m"), par("winch_y_m"), 0)
    y_attach = -h_cg + h_tie * cos_a
    dy = y_attach - w_exit0[1]
    a0 = ca.vertcat(w_exit0[0] - ca.sqrt(par("rope_length_m") ** 2 - dy**2), y_attach, 0)
    e0 = (a0 - w_exit0) / par("rope_length_m")  # chord direction, winch -> anchor
    n0 = ca.vertcat(-e0[1], e0[0], 0)  # chord normal pointing down in the x-y plane
    mount = body_point(w_exit0)
    winch = qv("winch")
    along_mount = ca.dot(mount - w_exit0, e0)
    r_drum = mount + (winch - along_mount) * e0
    elements += [
        MassPoint("winch", par("winch_mass_kg"), r_drum),
        Spring("winch frame", winch - along_mount, par("winch_frame_stiffness_N_m"),
               par("winch_frame_damping_N_s_m")),
    ]
    # Before it uproots the stem leans at most by the plate's failure rotation (2.5 deg by
    # default; in the baseline under 1 deg, tests/test_anchor_tree.py): its points move
    # along h_dir linear in the lean, and the leaning weight's moment -m g h_cg lean enters
    # the plate's stiffness, exact to second order in the lean (relative error < 1e-3 at
    # 2.5 deg). This keeps the tree's mass constant in M: ~700 fewer instructions per
    # right-hand side than the exact rotation.
    root = a0 - h_tie * up
    lean = qv("tree") / h_tree  # the coordinate is the c.g.'s displacement along h_dir
    stem = up + lean * h_dir
    r_attach = root + h_tie * stem
    m_tree = anchor_tree.stem_mass(par("anchor_tree_diameter_m"), par("anchor_tree_height_m"),
                                   par("anchor_wood_density_kg_m3"),
                                   par("anchor_stem_form_factor"))
    m_crit = anchor_tree.critical_moment(par("anchor_c_reg_N_m_kg"), m_tree)
    k_lean = anchor_tree.lean_stiffness(m_crit, par("anchor_root_plate_failure_rotation_deg"),
                                        par("anchor_stem_modulus_GPa"),
                                        par("anchor_tree_diameter_m"), h_tie)
    k_net = k_lean - m_tree * G * h_tree  # less the leaning weight's moment
    b_lean = anchor_tree.lean_damping(par("anchor_damping_ratio"), k_net, m_tree * h_tree**2)
    capacity = ca.if_else(par("anchor_capacity_kN") > 0, par("anchor_capacity_kN"),
                          anchor_tree.tie_point_capacity(m_crit, h_tie))
    elements += [
        # The weight's moment about the plate is in the spring (above), not in V.
        MassPoint("anchor tree", m_tree, root + h_tree * stem, weighed=False),
        Spring("anchor tree root plate", lean, k_net, b_lean),
    ]
    chord = r_attach - r_drum
    length = ca.norm_2(chord)
    sag = qv("rope_sag")
    # Parabolic sag: arc length exceeds the chord by 8 f_max^2 / (3 L) = 6 f_cg^2 / L. The
    # rope's rest length is the initial one plus what the drum has paid out since.
    payout = f.z[NSLIP]
    stretch = length + 6 * sag**2 / length - (par("rope_rest_length_m") + payout)
    area = par("rope_metallic_area_mm2")
    c_rope = par("rope_modulus_GPa") * area / par("rope_length_m")  # paper: c_r = E f / L
    width = par("rope_slack_smoothing_mm")
    line_speed, brake_slip = drum_line_speed(par, c_rope * ramp(stretch, width), c_rope)
    rope = OneSidedSpring("rope", stretch, c_rope, par("rope_damping_N_s_m"), width=width,
                          extra_rate=-line_speed)
    m_rope = par("rope_linear_mass_kg_m") * par("rope_length_m")
    elements.append(rope)
    # The rope's mass spread along its parabolic shape r(s) = (1-s) drum + s attach +
    # 6 s (1-s) sag n0 (sag = the c.g.'s offset), integrated exactly by three Gauss points
    # (|r'(s)|^2 is a quartic): the sag mode's modal mass is 1.2 m, as the shape's.
    for j, (s_j, w_j) in enumerate(ROPE_GAUSS_POINTS):
        elements.append(MassPoint(f"rope {j + 1}", w_j * m_rope,
                                  (1 - s_j) * r_drum + s_j * r_attach
                                  + 6 * s_j * (1 - s_j) * sag * n0))
    tension = one_sided_force(rope, q, qd, theta, thetad)

    return elements, Rope(tension, chord, length, sag, n0, stretch, area, stem, lean,
                           capacity, payout, line_speed, brake_slip)


def drum_line_speed(par: Callable[[str], ca.SX], pull: ca.SX, c_rope: ca.SX
                    ) -> tuple[ca.SX, ca.SX]:
    """The winch drum's line speed [m/s, > 0 paying out] and the part of it that is brake
    slip, for the rope's elastic pull ``pull`` [N] (what the winch's load pin reads).

    A first-order pull loop (docs/model.md): outside the deadband ``delta`` around the
    set-point ``S_set`` the drum runs at ``(pull - S_set -+ delta) / (c_r tau)``, within
    its line-speed limits; on a rigid anchor and machine the pull then relaxes to the
    band's edge as ``exp(-t / tau)``. A locked drum is this drum with both limits zero
    (``parameters.LOCKED_DRUM_KEYS``). Above the brake's holding force the drum slips in
    either mode, shedding the excess within ``BRAKE_SLIP_TIME_S`` (a regularisation, like
    a sliding wheel's).
    """
    band = par("winch_deadband_kN")
    error = pull - par("pretension_kN")
    beyond = error - ca.fmin(ca.fmax(error, -band), band)  # 0 within the deadband
    loop = ca.fmin(ca.fmax(beyond / (c_rope * par("winch_time_constant_s")),
                           -par("winch_max_line_speed_in_m_s")),
                   par("winch_max_line_speed_out_m_s"))
    slip = ramp(pull - par("winch_brake_force_kN"), par("friction_smoothing_N")) / (
        c_rope * BRAKE_SLIP_TIME_S)
    return loop + slip, slip
