"""Running gear, tyres and soil: suspension and axle guidance of each wheel to the body,
the tyre and soil's radial contact with the ground and the braked tyre's tangential force
at its contact patch, whose slip is an elastic-plastic friction state (MODEL.md §4, §10)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .body import I_A, I_C, Frame, Masses, body_axes_spring
from .coordinates import INDEX, NQ
from .elements import (
    GeneralizedForce,
    MassPoint,
    OneSidedSpring,
    forward_jacobian,
    one_sided_force,
    ramp,
)


@dataclass(frozen=True, eq=False)
class Wheels:
    """What the outputs read of the wheels, per wheel."""

    normal_loads: list
    tangential: list
    limits: list
    zdot: list
    patches: list
    contacts: list


def wheel_elements(f: Frame, m: Masses) -> tuple[list, Wheels]:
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

    return elements, Wheels(normal_loads, tangential, limits, zdot, patches, contacts)
