"""The harvester – manipulator – anchor system – natural anchor – log – soil model.

Twelve masses and 34 generalised coordinates (``coordinates.py``, MODEL.md §2), declared
component by component as mass points, rotors, springs and forces (``elements.py``) and
assembled by Lagrange's equations (``lagrange.py``). Geometry (reconstructed where the
paper is silent, MODEL.md §1):

* slope frame: ``x`` downhill along the fall line, ``y`` normal to the ground, ``z`` along
  the contour; gravity ``g (sin a, -cos a, 0)``; origin at the body c.g. of the unloaded
  configuration, ground plane at ``y = -cg_height``;
* the harvester faces downhill; wheels at ``x = axle_i_x``, ``z = +-track/2``, their
  centres ``wheel_radius`` above the ground; winch rope exit at (winch_x, winch_y);
* the rope runs uphill from the winch to the anchor tree, ``rope_length`` away, tied
  ``anchor_attachment_height`` above ground;
* in the unloaded configuration (all ``q = 0``) springs are relaxed, tyres just touch the
  ground and the rope is straight and unstretched at its rest length (a separate input,
  set by the initial equilibrium so that the rope holds the pre-tension).

The crane's link coordinates are prescribed (inputs ``theta``); the manipulator and the
head + log ride on their nominal paths with elastic displacements, so the operational load
``M (g - p'')`` of MODEL.md §5 arises from the kinetic energy by Lagrange's equations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import casadi as ca

from anchorsim.trajectories import CraneGeometry
from anchorsim.trajectories.kinematics import crane_joints

from . import anchor_tree
from .coordinates import INDEX, NQ, NSLIP, NZ
from .elements import (
    Damper,
    GeneralizedForce,
    MassPoint,
    OneSidedSpring,
    Rotor,
    Spring,
    collect,
    forward_jacobian,
    one_sided_force,
    ramp,
    rate,
)
from .lagrange import Dynamics, MechanicalSystem, assemble
from .parameters import MODEL_KEYS
from .stability import stability_signals

G = 9.81  # [m/s^2] standard gravity (rounded as in the paper's era of tables)

# Internal inputs set at initialisation, appended to the parameter vector.
INTERNAL_KEYS: tuple[str, ...] = ("rope_rest_length_m",)
NP = len(MODEL_KEYS) + len(INTERNAL_KEYS)

# Mass fractions of the manipulator by link, to place its c.g. on the moving crane
# (reconstructed: column 20 %, boom 40 %, handle 30 %, telescope 10 %, each at mid-length).
LINK_MASS_FRACTIONS = (0.2, 0.4, 0.3, 0.1)
# Radius of gyration of the head about its c.g. for the swing inertia (estimate) [m].
HEAD_GYRATION_RADIUS = 0.3
# Prescribed inputs of the dynamics: head pivot (3) and manipulator c.g. (3) in the body
# frame, the crane's last link angular velocity in body axes (3), and the links' slewing
# inertia beyond that of the c.g. point mass (1).
NPOINTS = 10
# How fast a slipping winch brake sheds the pull above its holding force [s]: a
# regularisation (the pull overshoots the holding force by c_r BRAKE_SLIP_TIME_S per m/s of
# slip, 2.9 kN on the paper's rope). Its rate, 1 / 0.01 s (up to 4/3 of it on the ramp's
# onset), is of the order of a sliding wheel's (~100 1/s) and far below the model's
# fastest modes (~1,450 1/s): it does not bound the RK4 step (model.modes).
BRAKE_SLIP_TIME_S = 0.01
# Gauss-Legendre points (s, weight) on [0, 1]: exact for polynomials up to degree 5.
ROPE_GAUSS_POINTS = ((0.5 - 0.5 * 0.6**0.5, 5 / 18), (0.5, 8 / 18),
                     (0.5 + 0.5 * 0.6**0.5, 5 / 18))


@dataclass(frozen=True, eq=False)  # identity hash: holds CasADi objects
class HarvesterModel:
    """The assembled model and its output expressions.

    Attributes
    ----------
    dynamics : Dynamics
        ``xdot = rhs(x, u_points, k)``; state ``x = [q (34); q' (34); slip (12); payout
        (1)]``; input
        the nominal head-pivot and manipulator c.g. positions in the body frame and the
        last link's angular velocity, with their first two rates (27).
    prescribed : casadi.Function
        ``u_points = prescribed(u, p)`` from the link inputs ``u = [theta; theta'; theta'']``
        of column, boom, handle and telescope (rad, m): the nominal head pivot and
        manipulator c.g. and the last link's angular velocity, with their rates.
    outputs : casadi.Function
        ``y = outputs(x, u, p)``, the signals named in ``output_names`` (SI units).
    output_names : tuple[str, ...]
    statics : casadi.Function
        ``(f, rope_tension, normal_loads, tangential_forces, friction_limits, patches) =
        statics(x, u, p)`` for the initial equilibrium (``patches``: each braked wheel's
        contact-patch displacement along x and z, 2 x 6).
    energy : casadi.Function
        ``(T, V) = energy(x, u, p)``.
    mass_points : casadi.Function
        ``(positions 3 x n, velocities 3 x n, masses 1 x n) = mass_points(x, u, p)`` of every
        declared mass point (slope frame, exact kinematics), named in ``mass_point_names``.

    Every function but ``dynamics.rhs`` takes the link inputs ``u``.
    """

    dynamics: Dynamics
    prescribed: ca.Function
    outputs: ca.Function
    output_names: tuple[str, ...]
    statics: ca.Function
    energy: ca.Function
    mass_points: ca.Function
    mass_point_names: tuple[str, ...]


def crane_points(theta: ca.SX, par: Callable[[str], ca.SX]
                 ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Body-frame positions of the head pivot, the manipulator c.g. and the boom pivot,
    and the slewing inertia [kg m^2] the links have beyond their c.g.'s point mass.

    Each link is a uniform rod (mass fractions ``LINK_MASS_FRACTIONS``); a rod from A to
    B has ``m (|a|^2 + a.b + |b|^2) / 3`` about the column axis (a, b: the ends' offsets
    from the axis, normal to it), and the point mass at the c.g. ``M |c|^2`` of it
    (parallel axes): the difference is the links' own spread."""
    geom = CraneGeometry(
        base_x=par("crane_base_x_m"), base_y=par("crane_base_y_m"), base_z=0.0,
        l1=par("link_1_length_m"), l2=par("link_2_length_m"),
        l3=par("link_3_length_m"), l4=par("link_4_length_m"),
    )
    joints = crane_joints(theta, geom)
    tip, base, pivot, rods = joints.tip, joints.base, joints.pivot, joints.rods()
    cg = sum((w * 0.5 * (a + b) for w, (a, b) in zip(LINK_MASS_FRACTIONS, rods, strict=True)),
             ca.SX.zeros(3))

    def off_axis(r: ca.SX) -> ca.SX:
        return ca.vertcat(r[0] - base[0], r[2] - base[2])

    m_crane = par("manipulator_mass_kg")
    rods_j = sum((w * (ca.sumsqr(off_axis(a)) + ca.dot(off_axis(a), off_axis(b))
                       + ca.sumsqr(off_axis(b))) / 3
                  for w, (a, b) in zip(LINK_MASS_FRACTIONS, rods, strict=True)), ca.SX(0))
    j_extra = m_crane * (rods_j - ca.sumsqr(off_axis(cg)))
    return tip, cg, pivot, j_extra


def _rx(a: ca.SX) -> ca.SX:
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def _ry(a: ca.SX) -> ca.SX:
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def _rz(a: ca.SX) -> ca.SX:
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def body_rotation(roll: ca.SX, yaw: ca.SX, pitch: ca.SX) -> ca.SX:
    """Exact orientation of the body: ``R = Ry(yaw) Rz(pitch) Rx(roll)`` (body -> slope).

    Yaw about the ground normal first, then pitch about the turned transverse axis, then
    roll about the machine's own longitudinal axis; singular only at a pitch of +-90 deg,
    so the machine may roll as far as it tips. To first order ``I + [w]x`` with
    ``w = (roll, yaw, pitch)``, the paper's small rotations.
    """
    return _ry(yaw) @ _rz(pitch) @ _rx(roll)


def body_rate_matrix(roll: ca.SX, yaw: ca.SX, pitch: ca.SX) -> ca.SX:
    """``W`` with the body-axes angular velocity ``w = W (roll', yaw', pitch')`` of
    ``body_rotation``: ``w = e_x roll' + Rx^T Rz^T e_y yaw' + Rx^T e_z pitch'``."""
    ex, ey, ez = ca.DM([1, 0, 0]), ca.DM([0, 1, 0]), ca.DM([0, 0, 1])
    rx_t, rz_t = _rx(roll).T, _rz(pitch).T
    del yaw  # the rates' map does not depend on the first turn
    return ca.horzcat(ex, rx_t @ (rz_t @ ey), rx_t @ ez)


def body_angular_velocity(roll: ca.SX, yaw: ca.SX, pitch: ca.SX, rates: ca.SX) -> ca.SX:
    """Angular velocity in body axes of ``body_rotation`` for the angle rates
    ``(roll', yaw', pitch')`` (``body_rate_matrix``)."""
    return ca.mtimes(body_rate_matrix(roll, yaw, pitch), rates)


@dataclass(frozen=True)
class BodyAxesSpring:
    """Generalised forces of springs along the body's axes between the body and a point.

    The deformation is ``d = R^T (p - c) - b`` (the point ``p`` relative to its mount
    ``b`` in body axes), the force ``F = K d + B d'`` along the body axes. With
    ``d' = R^T (p' - c') - w x r`` (``r = R^T (p - c)``, ``w`` the body-axes angular
    velocity ``W a'``) Lagrange's forces are ``-R F`` on the point, ``R F`` on the body's
    c.g. and ``W^T (r x F)`` on its angles: written out instead of by AD of ``V`` and
    ``D`` (which forms the rotation's derivatives per spring), ~70 fewer instructions
    per mount; tested against AD in tests/test_model_rigid_body.py."""

    on_point: ca.SX  # (3,) slope frame
    on_body: ca.SX  # (3,) slope frame
    on_angles: ca.SX  # (3,) generalised, (roll, yaw, pitch)
    potential: ca.SX
    deformation: ca.SX  # (3,) body axes


def body_axes_spring(R: ca.SX, W: ca.SX, omega_b: ca.SX, c: ca.SX, c_rate: ca.SX,
                     p: ca.SX, p_rate: ca.SX, b: ca.SX, stiffness: ca.SX,
                     damping: ca.SX) -> BodyAxesSpring:
    """The forces of ``BodyAxesSpring`` (``stiffness``, ``damping``: per body axis)."""
    r = R.T @ (p - c)
    d = r - b
    d_rate = R.T @ (p_rate - c_rate) - ca.cross(omega_b, r)
    f = stiffness * d + damping * d_rate
    rf = R @ f
    return BodyAxesSpring(on_point=-rf, on_body=rf, on_angles=W.T @ ca.cross(r, f),
                          potential=0.5 * ca.sum1(stiffness * d**2), deformation=d)


@dataclass(frozen=True, eq=False)  # identity hash: holds CasADi objects
class _Frame:
    """The symbols every component is declared on, and the body's exact kinematics."""

    q: ca.SX
    qd: ca.SX
    theta: ca.SX
    thetad: ca.SX
    z: ca.SX
    par: Callable[[str], ca.SX]
    cos_a: ca.SX
    sin_a: ca.SX
    g_dir: ca.SX
    c: ca.SX  # body c.g.
    R: ca.SX  # body -> slope frame
    W: ca.SX  # angle rates -> body-axes angular velocity
    omega_b: ca.SX
    h_cg: ca.SX

    def qv(self, name: str) -> ca.SX:
        return self.q[INDEX[name]]

    def q3(self, first: str) -> ca.SX:
        i = INDEX[first]
        return self.q[i : i + 3]

    def body_point(self, b: ca.SX) -> ca.SX:
        return self.c + self.R @ b


@dataclass(frozen=True, eq=False)
class _Masses:
    m_wheel: ca.SX
    m_log: ca.SX
    m_head: ca.SX
    m_body: ca.SX
    j_body: ca.SX  # principal inertias (roll, yaw, pitch)
    j_swing: ca.SX


@dataclass(frozen=True, eq=False)
class _Wheels:
    """What the outputs read of the wheels, per wheel."""

    normal_loads: list
    tangential: list
    limits: list
    zdot: list
    patches: list
    contacts: list


@dataclass(frozen=True, eq=False)
class _Rope:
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


I_C, I_A = INDEX["body_x"], INDEX["body_roll"]


def _masses(par: Callable[[str], ca.SX]) -> _Masses:
    """Derived masses and inertias."""
    m_wheel = par("wheel_mass_kg")
    m_log = par("log_density_kg_m3") * ca.pi / 4 * par("log_diameter_m") ** 2 * par("log_length_m")
    m_head = par("head_mass_kg") + m_log
    m_body = (par("harvester_mass_kg") - par("manipulator_mass_kg") - par("head_mass_kg")
              - 6 * m_wheel - par("winch_mass_kg"))
    lf, wf, hb = par("frame_length_m"), par("frame_width_m"), par("body_height_m")
    j_roll, j_yaw, j_pitch = (m_body / 12 * (wf**2 + hb**2), m_body / 12 * (lf**2 + wf**2),
                              m_body / 12 * (lf**2 + hb**2))
    j_swing = (m_log * par("log_length_m") ** 2 / 12
               + par("head_mass_kg") * HEAD_GYRATION_RADIUS**2)

    return _Masses(m_wheel, m_log, m_head, m_body, ca.vertcat(j_roll, j_yaw, j_pitch), j_swing)


def _body(f: _Frame, m: _Masses) -> list:
    """The body: its mass at the c.g. and its principal inertias on the exact rotation."""
    return [
        MassPoint("body", m.m_body, f.c),
        Rotor("body", m.j_body, f.omega_b),
    ]


def _wheels(f: _Frame, m: _Masses) -> tuple[list, _Wheels]:
    """Suspension (body y) and axle guidance (body x, z) to the body; tyre + soil radial
    contact (one-sided, through the wheel centre: a round wheel) to the ground; tangential
    tyre springs from the braked wheel's lowest material point to its ground patch, whose
    slip is an elastic-plastic friction state. A braked wheel turns with the body, so its
    tangential ground force acts at ground level and its moment about the wheel centre
    reaches the axle (MODEL.md §10)."""
    q, qd, theta, thetad, z, par, q3 = f.q, f.qd, f.theta, f.thetad, f.z, f.par, f.q3
    c, R, W, omega_b, h_cg = f.c, f.R, f.W, f.omega_b, f.h_cg
    i_c, i_a = I_C, I_A
    elements: list = []
    m_wheel = m.m_wheel
    axles = (par("axle_1_x_m"), par("axle_2_x_m"), par("axle_3_x_m"))
    half_track = par("track_width_m") / 2
    k_ty, k_gr = par("tyre_stiffness_y_N_m"), par("soil_stiffness_N_m")
    k_radial = k_ty * k_gr / (k_ty + k_gr)
    # Series Kelvin–Voigt pair as one element, exact at low frequency (compliances add).
    b_radial = k_radial**2 * (par("tyre_damping_y_N_s_m") / k_ty**2
                              + par("soil_damping_N_s_m") / k_gr**2)
    c_guide, b_guide = par("axle_guidance_stiffness_N_m"), par("axle_guidance_damping_N_s_m")
    c_susp, b_susp = par("suspension_stiffness_N_m"), par("suspension_damping_N_s_m")
    mu = par("wheel_friction")
    eta = par("tyre_stiffness_x_N_m") * par("friction_relaxation_time_s")
    k_t = ca.vertcat(par("tyre_stiffness_x_N_m"), par("tyre_stiffness_z_N_m"))
    b_t = ca.vertcat(par("tyre_damping_x_N_s_m"), par("tyre_damping_z_N_s_m"))
    r_w = par("wheel_radius_m")
    bottom = R @ ca.vertcat(0, -r_w, 0) + ca.vertcat(0, r_w, 0)  # (R - I) of the radius
    normal_loads, tangential, limits, zdot, patches, contacts = [], [], [], [], [], []
    for k in range(6):
        axle, side = divmod(k, 2)
        centre0 = ca.vertcat(axles[axle], -h_cg + par("wheel_radius_m"),
                             (1 if side == 0 else -1) * half_track)
        w = q3(f"wheel{k + 1}_x")
        pos = centre0 + w
        i_w = INDEX[f"wheel{k + 1}_x"]
        # Suspension along the body's y, axle guidance along its x and z: the wheel
        # relative to its mount in body axes, R^T (pos - c) - b (R^T R = I).
        mount = body_axes_spring(R, W, omega_b, c, qd[i_c : i_c + 3], pos, qd[i_w : i_w + 3],
                                 centre0, ca.vertcat(c_guide, c_susp, c_guide),
                                 ca.vertcat(b_guide, b_susp, b_guide))
        force = ca.SX.zeros(NQ)
        force[i_w : i_w + 3] = mount.on_point
        force[i_c : i_c + 3] = mount.on_body
        force[i_a : i_a + 3] = mount.on_angles
        elements += [
            MassPoint(f"wheel {k + 1}", m_wheel, pos),
            GeneralizedForce(f"axle mount {k + 1}", force, potential=mount.potential),
        ]
        contact = OneSidedSpring(f"tyre and soil {k + 1}", -w[1], k_radial, b_radial,
                                 width=ca.SX(1e-4))
        elements.append(contact)
        n_k = one_sided_force(contact, q, qd, theta, thetad)
        # The patch (x, z) of the braked wheel: its centre's displacement plus the turn of
        # its radius with the body. Friction bounds the whole tangential force, elastic and
        # viscous: a trial force with the patch stuck, any excess over mu N slips away.
        patch = ca.vertcat(w[0] + bottom[0], w[2] + bottom[2])
        j_patch = forward_jacobian(patch, q)
        patch_rate = ca.mtimes(j_patch, qd)
        slip = z[2 * k : 2 * k + 2]
        trial = k_t * (patch - slip) + b_t * patch_rate
        f_norm = ca.sqrt(ca.sumsqr(trial) + 1e-6)
        excess = ramp(f_norm - mu * n_k, par("friction_smoothing_N"))
        slip_rate = excess * trial / f_norm / (eta + b_t)
        f_damp = b_t * (patch_rate - slip_rate)
        f_ground = k_t * (patch - slip) + f_damp
        elements.append(
            # The tangential ground force at the patch; its elastic part is a potential
            # with the slip state as its anchor.
            GeneralizedForce(f"tyre {k + 1} tangential", -ca.mtimes(j_patch.T, f_ground),
                             potential=0.5 * ca.sum1(k_t * (patch - slip) ** 2)))
        normal_loads.append(n_k)
        tangential.append(f_ground)
        limits.append(mu * n_k)
        zdot.append(slip_rate)
        patches.append(patch)
        # Ground contact under the wheel centre (slope frame), for the tipping lines.
        contacts.append(ca.vertcat(pos[0], -h_cg, pos[2]))

    return elements, _Wheels(normal_loads, tangential, limits, zdot, patches, contacts)


def _crane_and_head(f: _Frame, m: _Masses) -> list:
    """The manipulator's c.g. and the head + log on the prescribed crane, elastic."""
    qd, theta, thetad, par, qv, q3 = f.qd, f.theta, f.thetad, f.par, f.qv, f.q3
    R, W, omega_b, g_dir, body_point = f.R, f.W, f.omega_b, f.g_dir, f.body_point
    i_c, i_a = I_C, I_A
    elements: list = []
    m_head, j_swing = m.m_head, m.j_swing
    # --- manipulator: c.g. on the moving crane plus an elastic displacement, sprung to the
    # body-fixed point it would occupy on a rigid crane.
    tip_b, cg_b = theta[0:3], theta[3:6]
    r_m = cg_b + q3("manipulator_x")
    d_m = r_m - body_point(cg_b)
    elements += [
        MassPoint("manipulator", par("manipulator_mass_kg"), r_m),
        # The links' slewing inertia beyond the c.g.'s point mass, turning with the body
        # and the column (the crane's elasticity is the point mass's alone).
        Rotor("crane slewing inertia", theta[9], omega_b[1] + theta[7]),
    ]

    # --- head + log: pivot on the crane tip path plus displacement, sprung to the elastic
    # crane tip; the c.g. hangs swing_arm below the pivot along gravity, swinging about z.
    r_pivot = tip_b + q3("head_x")
    d_h = r_pivot - (body_point(tip_b) + d_m)
    swing = qv("head_swing")
    rz = ca.vertcat(ca.horzcat(ca.cos(swing), -ca.sin(swing), 0),
                    ca.horzcat(ca.sin(swing), ca.cos(swing), 0), ca.horzcat(0, 0, 1))
    r_head = r_pivot + par("head_swing_arm_m") * (rz @ g_dir)
    # The swing damper works between the head and the crane tip's last link: on the swing
    # rate relative to that link's rotation rate about z (body and crane turning together).
    tip_rate_z = (R @ (omega_b + theta[6:9]))[2]
    elements += [
        MassPoint("head and log", m_head, r_head),
        Rotor("head and log swing", j_swing, qd[INDEX["head_swing"]]),
        Damper("head swing damper", qd[INDEX["head_swing"]] - tip_rate_z,
               par("head_damper_N_m_s_rad")),
    ]
    # The crane (manipulator c.g. to its rigid-crane point) and the head mount (pivot to
    # the elastic crane tip), isotropic springs in the slope frame between free points and
    # points on the turning body: forces written out like body_axes_spring's (a force f at
    # the body point b acts on the angles as W^T (b x R^T f)); tested against AD.
    i_m, i_h = INDEX["manipulator_x"], INDEX["head_x"]
    c_rate = qd[i_c : i_c + 3]

    def body_point_rate(b: ca.SX, b_rate: ca.SX) -> ca.SX:
        return c_rate + R @ (ca.cross(omega_b, b) + b_rate)

    def on_angles(b: ca.SX, f: ca.SX) -> ca.SX:
        return W.T @ ca.cross(b, R.T @ f)

    d_m_rate = thetad[3:6] + qd[i_m : i_m + 3] - body_point_rate(cg_b, thetad[3:6])
    d_h_rate = (thetad[0:3] + qd[i_h : i_h + 3] - body_point_rate(tip_b, thetad[0:3])
                - d_m_rate)
    k_c, k_h = par("crane_stiffness_N_m"), par("head_mount_stiffness_N_m")
    f_m = k_c * d_m + par("crane_damping_N_s_m") * d_m_rate
    f_h = k_h * d_h + par("head_mount_damping_N_s_m") * d_h_rate
    force = ca.SX.zeros(NQ)
    force[i_m : i_m + 3] = f_h - f_m
    force[i_h : i_h + 3] = -f_h
    force[i_c : i_c + 3] = f_m
    force[i_a : i_a + 3] = on_angles(cg_b, f_m - f_h) + on_angles(tip_b, f_h)
    elements.append(GeneralizedForce(
        "crane and head mount", force,
        potential=0.5 * (k_c * ca.sumsqr(d_m) + k_h * ca.sumsqr(d_h))))

    return elements


def _winch_rope_tree(f: _Frame) -> tuple[list, _Rope]:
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

    return elements, _Rope(tension, chord, length, sag, n0, stretch, area, stem, lean,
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


@cache
def build_model() -> HarvesterModel:
    """Declare every component, assemble the equations and the outputs (cached)."""
    q, qd = ca.SX.sym("q", NQ), ca.SX.sym("qd", NQ)
    # Prescribed coordinates of the dynamics: the nominal (rigid-crane) positions of the
    # head pivot and the manipulator c.g. in the body frame, with their rates. They follow
    # from the link coordinates by the crane kinematics (``prescribed`` below), evaluated
    # once per stage time instead of inside every right-hand side.
    theta, thetad, thetadd = (ca.SX.sym("points", NPOINTS), ca.SX.sym("pointsd", NPOINTS),
                              ca.SX.sym("pointsdd", NPOINTS))
    links = ca.SX.sym("links", 12)  # [q; q'; q''] of column, boom, handle, telescope
    z = ca.SX.sym("slip", NZ)
    p = ca.SX.sym("p", NP)
    names = (*MODEL_KEYS, *INTERNAL_KEYS)

    def par(key: str) -> ca.SX:
        # Symbolic and in SI (ParameterSet.vector): one compiled model serves every value.
        return p[names.index(key)]

    def qv(name: str) -> ca.SX:
        return q[INDEX[name]]

    def q3(first: str) -> ca.SX:
        i = INDEX[first]
        return q[i : i + 3]

    tan_a = par("slope_percent")
    cos_a = 1 / ca.sqrt(1 + tan_a**2)
    sin_a = tan_a * cos_a
    g_vec = G * ca.vertcat(sin_a, -cos_a, 0)
    g_dir = ca.vertcat(sin_a, -cos_a, 0)

    m = _masses(par)
    m_head = m.m_head
    angles = (qv("body_roll"), qv("body_yaw"), qv("body_pitch"))
    R = body_rotation(*angles)
    W = body_rate_matrix(*angles)
    f = _Frame(q=q, qd=qd, theta=theta, thetad=thetad, z=z, par=par, cos_a=cos_a, sin_a=sin_a,
               g_dir=g_dir, c=q3("body_x"), R=R, W=W,
               omega_b=ca.mtimes(W, qd[I_A : I_A + 3]), h_cg=par("cg_height_m"))
    wheel_elements, wheels = _wheels(f, m)
    rope_elements, rope = _winch_rope_tree(f)
    elements = [*_body(f, m), *wheel_elements, *_crane_and_head(f, m), *rope_elements]
    normal_loads, tangential, limits = wheels.normal_loads, wheels.tangential, wheels.limits
    zdot, patches, contacts = wheels.zdot, wheels.patches, wheels.contacts
    tension, chord, length, sag, n0 = rope.tension, rope.chord, rope.length, rope.sag, rope.n0
    stretch, area, stem, lean, capacity = (rope.stretch, rope.area, rope.stem, rope.lean,
                                           rope.capacity)

    col = collect(elements, q, qd, theta, thetad, g_vec)
    system = MechanicalSystem(
        q=q, qd=qd, theta=theta, thetad=thetad, thetadd=thetadd, z=z, p=p,
        T=col.T, V=col.V, D=col.D, Q=col.Q, zdot=ca.vertcat(*zdot, rope.line_speed),
        V_in_Q=col.V_in_Q,
        points=col.points,
    )
    dynamics = assemble(system)
    x, u = system.state, system.inputs

    # --- the crane kinematics: links -> nominal points, exact rates by AD
    lq, lqd, lqdd = links[0:4], links[4:8], links[8:12]
    tip_l, cg_l, pivot_l, j_slew_l = crane_points(lq, par)
    pts = ca.vertcat(tip_l, cg_l)
    pts_d = ca.jtimes(pts, lq, lqd)
    pts_dd = ca.jtimes(pts_d, lq, lqd) + ca.jtimes(pts_d, lqd, lqdd)
    j_d = ca.jtimes(j_slew_l, lq, lqd)
    # The last link's angular velocity in body axes: slew about -y (a positive column
    # angle turns x towards +z, radial = (cos q1, 0, sin q1)), boom + handle about the
    # horizontal hinge (-sin q1, 0, cos q1) (tested: d(link)/dt = w x link).
    link_rate = (lqd[0] * ca.vertcat(0, -1, 0)
                 + (lqd[1] + lqd[2]) * ca.vertcat(-ca.sin(lq[0]), 0, ca.cos(lq[0])))
    # The link rate enters T (the slewing rotor below) as a value, so its "rate" is the
    # link's angular acceleration; nothing depends on its second derivative.
    link_acc = ca.jtimes(link_rate, lq, lqd) + ca.jtimes(link_rate, lqd, lqdd)
    zeros3 = ca.SX.zeros(3)
    u_points = ca.vertcat(pts, link_rate, j_slew_l, pts_d, link_acc, j_d, pts_dd, zeros3,
                          ca.jtimes(j_d, lq, lqd) + ca.jtimes(j_d, lqd, lqdd))
    prescribed = ca.Function("prescribed", [links, p], [u_points], ["links", "p"], ["u"],
                             {"cse": True})

    # --- outputs (SI): eqn. 12-16, the operational load (MODEL.md §5) and more
    tangent = -chord / length + 6 * sag / length * n0  # rope leaving the anchor, downhill
    t_hat = tangent / ca.norm_2(tangent)
    cos_psi = ca.fabs(t_hat[0])  # the paper's psi_L: to the slope's x axis
    # The pull's share perpendicular to the (leaning) stem turns the root plate.
    stem_hat = stem / ca.norm_2(stem)
    sin_stem = ca.sqrt(ca.fmax(1 - ca.dot(t_hat, stem_hat) ** 2, 0))
    # The head's nominal acceleration: the swing arm is a constant offset of the pivot.
    f_op = m_head * (g_vec - pts_dd[0:3])
    axis = ca.vertcat(-ca.sin(lq[0]), 0, ca.cos(lq[0]))  # boom pivot axis, horizontal
    head_l = tip_l + par("head_swing_arm_m") * g_dir
    lift_moment = -ca.dot(ca.cross(head_l - pivot_l, f_op), axis)
    # Side stability: gravity has no z component in the slope frame, so the machine's
    # c.g. is over a side's tipping line (the ground contacts of that side's wheels) when
    # their z coordinates meet; the measures of the distance to it in model.stability.
    machine = [e for e in elements if isinstance(e, MassPoint)
               and not e.name.startswith(("rope", "anchor"))]
    m_machine = sum(e.mass for e in machine)
    cg = sum((e.mass * e.position for e in machine), ca.SX.zeros(3)) / m_machine
    stability = stability_signals(cg, [(e.mass, e.position) for e in machine], contacts,
                                  normal_loads, R, f.omega_b, m.j_body, g_dir, G)
    n_plus, n_minus = (sum(normal_loads[side::2]) for side in (0, 1))
    z_plus, z_minus = (sum(ct[2] for ct in contacts[side::2]) / 3 for side in (0, 1))
    signals = {
        "rope_tension_N": tension,
        "rope_stress_Pa": tension / area,
        "rope_safety_factor": par("rope_breaking_force_kN") / ca.fmax(tension, 1e-9),
        "anchor_safety_factor": capacity / ca.fmax(tension * sin_stem, 1e-9),
        "rope_angle_at_anchor_rad": ca.acos(ca.fmin(cos_psi, 1.0)),
        "rope_angle_to_stem_rad": ca.acos(ca.fmin(ca.fmax(ca.dot(t_hat, stem_hat), -1), 1)),
        "anchor_lean_rad": lean,
        **{f"wheel{k + 1}_load_N": n for k, n in enumerate(normal_loads)},
        **{f"wheel{k + 1}_friction_use": ca.norm_2(t) / ca.fmax(lim, 1e-9)
           for k, (t, lim) in enumerate(zip(tangential, limits, strict=True))},
        "operational_force_x_N": f_op[0],
        "operational_force_y_N": f_op[1],
        "operational_force_z_N": f_op[2],
        "operational_force_N": ca.norm_2(f_op),
        "boom_lifting_moment_N_m": lift_moment,
        "rope_stretch_m": stretch,
        **stability,
        # > 0: the c.g. has passed over the +z (or -z) side's tipping line.
        "tip_overhang_plus_z_m": cg[2] - z_plus,
        "tip_overhang_minus_z_m": z_minus - cg[2],
        "side_load_plus_z_N": n_plus,
        "side_load_minus_z_N": n_minus,
        "winch_payout_m": rope.payout,
        "winch_line_speed_m_s": rope.line_speed,
        # The rope's power into the drum (> 0 paying out), and what of it the brake turns
        # into heat; the rest the motor takes (or gives, hauling in).
        "winch_power_W": tension * rope.line_speed,
        "winch_brake_power_W": tension * rope.brake_slip,
    }
    # Outputs, statics and energy take the link inputs, like the integrator's block.
    def on_links(expr: ca.SX) -> ca.SX:
        return ca.substitute(expr, u, u_points)

    outputs = ca.Function("outputs", [x, links, p], [on_links(ca.vertcat(*signals.values()))],
                          ["x", "u", "p"], ["y"], {"cse": True})
    statics = ca.Function(
        "statics", [x, links, p],
        [on_links(e) for e in (dynamics.generalized_force(x, u, p), tension,
                               ca.vertcat(*normal_loads), ca.horzcat(*tangential),
                               ca.vertcat(*limits), ca.horzcat(*patches))],
        ["x", "u", "p"], ["f", "tension", "normal", "tangential", "limit", "patch"],
    )
    energy = ca.Function("energy", [x, links, p],
                         [on_links(system.kinetic_energy), on_links(system.V + system.V_in_Q)],
                         ["x", "u", "p"], ["T", "V"])
    points = [e for e in elements if isinstance(e, MassPoint)]
    mass_points = ca.Function(
        "mass_points", [x, links, p],
        [on_links(ca.horzcat(*(e.position for e in points))),
         on_links(ca.horzcat(*(rate(e.position, q, qd, theta, thetad) for e in points))),
         ca.horzcat(*(e.mass for e in points))],
        ["x", "u", "p"], ["position", "velocity", "mass"])
    return HarvesterModel(dynamics=dynamics, prescribed=prescribed, outputs=outputs,
                          output_names=tuple(signals), statics=statics, energy=energy,
                          mass_points=mass_points,
                          mass_point_names=tuple(e.name for e in points))
