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


def head_position(q: ca.SX | ca.MX, geometry: CraneGeometry) -> ca.SX | ca.MX:
    """Head position in the harvester frame [m] for link coordinates ``q`` (rad, m)."""
    g = geometry
    q1, q2, q3, q4 = q[0], q[1], q[2], q[3]
    reach = g.l2 * ca.cos(q2) + (g.l3 + g.l4 + q4) * ca.cos(q2 + q3)
    height = g.l1 + g.l2 * ca.sin(q2) + (g.l3 + g.l4 + q4) * ca.sin(q2 + q3)
    return ca.vertcat(
        g.base_x + reach * ca.cos(q1),
        g.base_y + height,
        g.base_z + reach * ca.sin(q1),
    )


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
