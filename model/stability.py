"""How far the machine is from tipping over sideways (MODEL.md §11), as output expressions.

About each side's tipping line (through the ground contacts of that side's wheels, their
mean point and the direction from the rear contact to the front one), and then about the
line the machine is closest to:

* ``tip_distance_m`` d: of the c.g. from the line across it, inside positive, measured in
  the plane the machine turns in about the line (normal to it);
* ``tip_barrier_J`` dV = M g' (sqrt(d^2 + h^2) - h): the work to lift the c.g. over the
  line, h its height above the line along gravity, g' gravity's share across the line
  (on a slope the line along the fall line is inclined: g' = g cos a there; for a line
  across gravity g' = g, MODEL.md's formula);
* ``roll_kinetic_energy_J`` T = 1/2 I w^2: the machine turning about the line, w the
  body's rate about it, I the machine's inertia about it (its mass points and the body's
  own inertia; not the crane's slewing inertia beyond its c.g.); 0 while it turns away
  from the line (chosen where MODEL.md is silent: turning away it cannot tip over that
  line, and the energy it has then comes back as potential the barrier already counts);
* ``energy_margin`` 1 - T / dV: 1 at rest, 0 with as much energy as the barrier, negative
  when it tips unless something else stops it; -1 with the c.g. past the line (clipped
  at -1);
* ``load_transfer_ratio`` |N+ - N-| / (N+ + N-): 0 with the sides loaded evenly, 1 with a
  side unloaded;
* ``moment_ratio`` M_overturning / M_restoring about the closest line: the weights of the
  mass points inside the line restore, M_r = sum m g' d_i (d_i > 0); quasi-statically the
  far side's ground loads hold what the overturning moment leaves of it, M_far = M_r -
  M_o, so the ratio is 1 - M_far / M_r (the overturning moment of the weights outside
  the line and of the crane's, the rope's and the inertial loads, as the far side's loads
  show it): 0 with the far side carrying its full share, 1 when it lifts.
"""

from __future__ import annotations

import casadi as ca

# A side whose wheels carry less than this in total is off the ground [N] (the contact
# force's smooth floor is 1 N per wheel).
AIRBORNE_SIDE_N = 3.0


def _unit(v: ca.SX) -> ca.SX:
    return v / ca.norm_2(v)


def _mean(points: list) -> ca.SX:
    return sum(points, ca.SX.zeros(3)) / len(points)


def _side(cg: ca.SX, contacts: list, other: list, g_dir: ca.SX) -> dict:
    """Geometry of one side's line: point, direction, inward normal in the turning plane,
    d, h and gravity's share across the line (``other``: the far side's contacts)."""
    p = _mean(contacts)
    e = _unit(contacts[0] - contacts[-1])  # along the side, first axle to last
    normal = ca.vertcat(0, 1, 0)  # the ground's
    inward = ca.cross(normal, e)  # in the ground plane, towards the far side
    inward = inward * ca.sign(ca.dot(inward, _mean(other) - p))
    g_across = g_dir - ca.dot(g_dir, e) * e
    g_hat = _unit(g_across)
    r = cg - p
    r_perp = r - ca.dot(r, e) * e
    across = _unit(inward - ca.dot(inward, g_hat) * g_hat)
    return {"p": p, "e": e, "inward": inward, "across": across, "r_perp": r_perp,
            "d": ca.dot(r_perp, across), "h": -ca.dot(r_perp, g_hat),
            "g_share": ca.norm_2(g_across)}


def stability_signals(cg: ca.SX, mass_points: list, contacts: list, normal_loads: list,
                      R: ca.SX, omega_b: ca.SX, j_body: ca.SX, g_dir: ca.SX, g: float
                      ) -> dict[str, ca.SX]:
    """The measures of the module docstring (SI).

    ``mass_points``: the machine's ``(mass, position)`` pairs (no rope, no tree);
    ``contacts``, ``normal_loads``: per wheel, the +z side's at even indices."""
    m_total = sum(m for m, _ in mass_points)
    sides = [_side(cg, contacts[s::2], contacts[1 - s::2], g_dir) for s in (0, 1)]
    loads = [sum(normal_loads[s::2]) for s in (0, 1)]
    omega = R @ omega_b  # slope frame

    def about(s: int) -> dict[str, ca.SX]:
        side, far = sides[s], 1 - s
        e, d, h = side["e"], side["d"], side["h"]
        barrier = m_total * g * side["g_share"] * (ca.sqrt(d**2 + h**2) - h)
        # Each mass point's offset from the line, across it: its share of the machine's
        # inertia about the line, and its lever when inside the line (restoring).
        inertia, m_restoring = ca.dot(R.T @ e, j_body * (R.T @ e)), 0
        for m, pos in mass_points:
            r = pos - side["p"]
            r_perp = r - ca.dot(r, e) * e
            inertia += m * ca.sumsqr(r_perp)
            m_restoring += m * ca.fmax(ca.dot(r_perp, side["across"]), 0)
        m_restoring *= g * side["g_share"]
        # Only a turn towards the line threatens to tip over it: turning away, the c.g.
        # rises on the inside and the energy comes back as the turn reverses, towards it.
        w_e = ca.dot(omega, e)
        towards = w_e * ca.dot(ca.cross(e, side["r_perp"]), side["across"]) < 0
        t_line = ca.if_else(towards, 0.5 * inertia * w_e**2, 0.0)
        margin = ca.if_else(d > 0, ca.fmax(1 - t_line / ca.fmax(barrier, 1e-9), -1.0), -1.0)
        m_far = sum(n * ca.dot(c - side["p"], side["inward"])
                    for n, c in zip(normal_loads[far::2], contacts[far::2], strict=True))
        ratio = 1 - m_far / ca.fmax(m_restoring, 1.0)
        return {"tip_distance_m": d, "tip_barrier_J": barrier, "roll_kinetic_energy_J": t_line,
                "energy_margin": margin,
                "moment_ratio": ratio}

    plus, minus = about(0), about(1)
    closer = sides[0]["d"] < sides[1]["d"]
    out = {k: ca.if_else(closer, plus[k], minus[k]) for k in plus}
    out["load_transfer_ratio"] = ca.fabs(loads[0] - loads[1]) / ca.fmax(loads[0] + loads[1], 1.0)
    return out


__all__ = ["AIRBORNE_SIDE_N", "stability_signals"]
