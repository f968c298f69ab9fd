"""The harvester – manipulator – anchor system – natural anchor – log – soil model.

Twelve masses and 34 generalised coordinates (``coordinates.py``, MODEL.md §2), declared
component by component as mass points, rotors, springs and forces (``elements.py``), one
module per component (``body.py``; ``running_gear.py``: wheels, tyres and soil;
``crane.py``: crane and head; ``winch_rope_tree.py``), and assembled here by Lagrange's
equations (``lagrange.py``). Geometry (reconstructed where the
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

from dataclasses import dataclass
from functools import cache

import casadi as ca

from .body import (  # noqa: F401  (re-exported: the model's public names)
    I_A,
    Frame,
    G,
    body_angular_velocity,
    body_axes_spring,
    body_elements,
    body_rate_matrix,
    body_rotation,
    masses,
)
from .build_cache import cached_build
from .coordinates import NZ, Layout
from .crane import LINK_MASS_FRACTIONS, crane_and_head_elements, crane_points  # noqa: F401
from .elements import MassPoint, collect, rate
from .lagrange import Dynamics, MechanicalSystem, assemble
from .parameters import MODEL_KEYS, ParameterSet
from .running_gear import wheel_elements
from .stability import stability_signals
from .topology import PAPER, Topology, topology_of
from .winch_rope_tree import (  # noqa: F401  (re-exported)
    BRAKE_SLIP_TIME_S,
    drum_line_speed,
    winch_rope_tree_elements,
)

# Internal inputs set at initialisation, appended to the parameter vector.
INTERNAL_KEYS: tuple[str, ...] = ("rope_rest_length_m",)
NP = len(MODEL_KEYS) + len(INTERNAL_KEYS)

# Prescribed inputs of the dynamics: head pivot (3) and manipulator c.g. (3) in the body
# frame, the crane's last link angular velocity in body axes (3), and the links' slewing
# inertia beyond that of the c.g. point mass (1).
NPOINTS = 10


@dataclass(frozen=True, eq=False)  # identity hash: holds CasADi objects
class HarvesterModel:
    """The assembled model and its output expressions.

    Attributes
    ----------
    dynamics : Dynamics
        ``xdot = rhs(x, u_points, k)``; state ``x = [q (nq); q' (nq); slip (12); payout
        (1)]`` (``layout``: the paper's 34 coordinates, then the topology's); input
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
    state_jacobian : casadi.Function
        ``A = d rhs / dx (x, u_points, k)``, for the modes (``model.modes``).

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
    state_jacobian: ca.Function
    topology: Topology = PAPER

    @property
    def layout(self) -> Layout:
        """Where each coordinate sits in this model's state (the paper's 34 first)."""
        return self.topology.layout

    def check(self, params: ParameterSet) -> None:
        """Refuse parameters whose topology is not this model's (a model of point contacts
        handed a set with wide tyres would quietly ignore their width)."""
        want = topology_of(params)
        if want != self.topology:
            raise ValueError(f"'{params.name}' asks for a model with {want.describe()}, "
                             f"this one has {self.topology.describe()}: build_model("
                             "topology_of(params))")


@cache
def build_model(topology: Topology = PAPER) -> HarvesterModel:
    """Declare every component, assemble the equations and the outputs (cached per
    ``topology``: ``model.topology``; the paper's by default; built once and kept on disk:
    ``model.build_cache``)."""
    return cached_build("harvester-model", (topology,), lambda: _build_model(topology))


def _build_model(topology: Topology) -> HarvesterModel:
    layout = topology.layout
    q, qd = ca.SX.sym("q", layout.nq), ca.SX.sym("qd", layout.nq)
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
        return q[layout.index[name]]

    def q3(first: str) -> ca.SX:
        i = layout.index[first]
        return q[i : i + 3]

    tan_a = par("slope_percent")
    cos_a = 1 / ca.sqrt(1 + tan_a**2)
    sin_a = tan_a * cos_a
    g_vec = G * ca.vertcat(sin_a, -cos_a, 0)
    g_dir = ca.vertcat(sin_a, -cos_a, 0)

    m = masses(par)
    m_head = m.m_head
    angles = (qv("body_roll"), qv("body_yaw"), qv("body_pitch"))
    R = body_rotation(*angles)
    W = body_rate_matrix(*angles)
    f = Frame(q=q, qd=qd, theta=theta, thetad=thetad, z=z, par=par, cos_a=cos_a, sin_a=sin_a,
               g_dir=g_dir, c=q3("body_x"), R=R, W=W,
               omega_b=ca.mtimes(W, qd[I_A : I_A + 3]), h_cg=par("cg_height_m"),
               index=layout.index)
    gear, wheels = wheel_elements(f, m, topology)
    rope_elements, rope = winch_rope_tree_elements(f)
    elements = [*body_elements(f, m), *gear, *crane_and_head_elements(f, m, topology),
                *rope_elements]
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
    rhs = dynamics.rhs
    xs, us, ks = (ca.SX.sym(n, rhs.sparsity_in(i)) for i, n in enumerate(("x", "u", "k")))
    state_jacobian = ca.Function("A", [xs, us, ks], [ca.jacobian(rhs(xs, us, ks), xs)])
    return HarvesterModel(dynamics=dynamics, prescribed=prescribed, outputs=outputs,
                          output_names=tuple(signals), statics=statics, energy=energy,
                          mass_points=mass_points,
                          mass_point_names=tuple(e.name for e in points), topology=topology,
                          state_jacobian=state_jacobian)


def model_for(params: ParameterSet) -> HarvesterModel:
    """The model a parameter set asks for (its ``topology_of``), cached."""
    return build_model(topology_of(params))
