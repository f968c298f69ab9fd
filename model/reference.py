"""The paper's reported results (Tab. 3, Fig. 4), as printed, for comparison."""

# Tab. 3, 30 deg slope: (our column, paper's row, paper minimum, paper maximum, unit)
TAB3: tuple[tuple[str, str, float, float, str], ...] = (
    ("body_x_mm", "movement of the c.g. of harvester along x", -0.9, 0.5, "mm"),
    ("body_y_mm", "movement of the c.g. of harvester along y", -15.3, 0.0, "mm"),
    ("body_z_mm", "movement of the c.g. of harvester along z", -35.3, -0.4, "mm"),
    ("body_pitch_deg", "turning of the harvester around z", -14.8, 3.7, "deg"),
    ("manipulator_x_mm", "movement of the c.g. of manipulator along x", -5.5, 1.8, "mm"),
    ("manipulator_y_mm", "movement of the c.g. of manipulator along y", -10.2, 32.5, "mm"),
    ("head_x_mm", "movement of the c.g. of harvester head along x", -11.7, 12.5, "mm"),
    ("head_y_mm", "movement of the c.g. of harvester head along y", -13.7, 9.5, "mm"),
    ("winch_x_mm", "movement of the winch shell along x", -12.5, 2.4, "mm"),
    ("tree_mm", "movement of the c.g. of anchor tree along x", -1.9, 1.7, "mm"),
    ("rope_tension_kN", "tensile force in the anchor rope", 13.2, 19.5, "kN"),
    ("rope_stress_MPa", "axial tensile stress in the anchor rope", 153.2, 226.1, "MPa"),
    ("rope_safety_factor", "strength margin factor of the rope", 7.0, 10.4, "-"),
    ("anchor_safety_factor", "margin factor for the overturning force on the tree", 2.1, 3.1, "-"),
)

# Fig. 4 as described in the text: slope [%] -> rope tension [kN].
FIG4 = {
    "slope_percent": (50.0, 100.0),
    "max_kN": (19.0, 72.0),
    "mean_kN": (16.0, 65.0),
    "range_kN": (6.0, 14.0),
    "knee_percent": 55.0,
}
