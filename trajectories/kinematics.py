"""Forward kinematics of the harvester crane (four links, MODEL.md §5).

Frame: the harvester frame, origin at the harvester's centre of gravity, ``x`` forward
(towards the cutting site, downhill when parked as in MODEL.md §1), ``y`` normal to the
frame (up), ``z`` lateral towards the stacking site. With the frame undeflected it
coincides with the slope frame of the model.

Chain (reconstructed, the paper gives only L1..L4):

* column (q1): slews about the frame's ``y`` axis at the crane base; q1 = 0 points the
  crane along ``+x``, q1 = 90 deg along ``+z``; the boom pivot sits ``L1`` above the base;
* boom (q2): elevation above the frame plane, length ``L2``;
* handle (q3): angle relative to the boom, same sense (positive raises the tip), length
  ``L3``;
* telescope (q4): extension beyond its retracted length ``L4``, along the handle.

The head (harvester head + log centre of gravity) is taken at the telescope tip.
Derivatives are exact: CasADi differentiates the position symbolically.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class CraneGeometry:
    """Crane dimensions [m].

    Attributes
    ----------
    base_x, base_y, base_z : float
        Crane base (column foot) relative to the harvester c.g. in the harvester frame.
        Reconstructed: over the middle axle (x_t2 = 1.9 m, Tab. 1), on top of the frame
        1.2 m above the c.g., on the centre line.
    l1, l2, l3, l4 : float
        Column height, boom, handle and retracted telescope lengths (Tab. 1:
        1.0 / 4.9 / 3.4 / 1.4 m).
    """

    base_x: float = 1.9
    base_y: float = 1.2
    base_z: float = 0.0
    l1: float = 1.0
    l2: float = 4.9
    l3: float = 3.4
    l4: float = 1.4


@dataclass(frozen=True)
class CraneJoints:
    """Positions along the chain in the harvester frame [m]: the column foot, the boom
    pivot (``l1`` above it), the elbow (boom to handle), the wrist (handle to telescope)
    and the tip (the head), and the chain's unit directions."""

    base: ca.SX | ca.MX
    pivot: ca.SX | ca.MX
    elbow: ca.SX | ca.MX
    wrist: ca.SX | ca.MX
    tip: ca.SX | ca.MX
    radial: ca.SX | ca.MX  # horizontal direction the column points in
    boom: ca.SX | ca.MX  # along the boom
    handle: ca.SX | ca.MX  # along the handle and telescope

    def rods(self) -> tuple[tuple[ca.SX | ca.MX, ca.SX | ca.MX], ...]:
        """Each link's ends: column, boom, handle, telescope."""
        return ((self.base, self.pivot), (self.pivot, self.elbow), (self.elbow, self.wrist),
                (self.wrist, self.tip))


def crane_joints(q: ca.SX | ca.MX, geometry: CraneGeometry) -> CraneJoints:
    """The whole kinematic chain for link coordinates ``q`` (rad, m): the one place the
    crane's geometry is written (the head's motion and the model's link rods use it)."""
    g = geometry
    q1, q2, q3, q4 = q[0], q[1], q[2], q[3]
    base = ca.vertcat(g.base_x, g.base_y, g.base_z)
    radial = ca.vertcat(ca.cos(q1), 0, ca.sin(q1))
    up = ca.vertcat(0, 1, 0)
    d_boom = ca.cos(q2) * radial + ca.sin(q2) * up
    d_handle = ca.cos(q2 + q3) * radial + ca.sin(q2 + q3) * up
    pivot = base + g.l1 * up
    elbow = pivot + g.l2 * d_boom
    wrist = elbow + g.l3 * d_handle
    tip = wrist + (g.l4 + q4) * d_handle
    return CraneJoints(base, pivot, elbow, wrist, tip, radial, d_boom, d_handle)


def head_position(q: ca.SX | ca.MX, geometry: CraneGeometry) -> ca.SX | ca.MX:
    """Head position in the harvester frame [m] for link coordinates ``q`` (rad, m)."""
    return crane_joints(q, geometry).tip


def head_kinematics_function(geometry: CraneGeometry) -> ca.Function:
    """CasADi function ``(q, qd, qdd) -> (p, v, a)`` of the head in the harvester frame.

    ``v = J(q) qd`` and ``a = J(q) qdd + (dJ/dt) qd``, both by automatic differentiation,
    so the centrifugal, tangential and Coriolis terms of the paper's eqn. 8 are exact.
    """
    q = ca.SX.sym("q", 4)
    qd = ca.SX.sym("qd", 4)
    qdd = ca.SX.sym("qdd", 4)
    p = head_position(q, geometry)
    v = ca.jtimes(p, q, qd)
    a = ca.jtimes(v, q, qd) + ca.jtimes(v, qd, qdd)
    return ca.Function(
        "head_kinematics", [q, qd, qdd], [p, v, a], ["q", "qd", "qdd"], ["p", "v", "a"]
    )


def head_kinematics(
    geometry: CraneGeometry, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised head position, velocity and acceleration.

    Parameters
    ----------
    geometry : CraneGeometry
    q, qd, qdd : numpy.ndarray
        Link coordinates and their first two time derivatives, shape ``(n, 4)``
        (rad, m and their rates).

    Returns
    -------
    p, v, a : numpy.ndarray
        Shape ``(n, 3)``, in m, m/s, m/s^2 in the harvester frame.
    """
    f = head_kinematics_function(geometry)
    out = f(np.atleast_2d(q).T, np.atleast_2d(qd).T, np.atleast_2d(qdd).T)
    return tuple(np.asarray(x).T for x in out)  # type: ignore[return-value]
