"""Parameter set ``paper``: the worked example of the paper, Tab. 1 as printed.

Every value that Tab. 1 does not give is an engineering estimate or a literature value,
with the reasoning beside it (MODEL.md §7). "Derived" values follow from the paper's own
tables; "reconstructed" ones are choices where the paper is silent.
"""

PAPER = "paper Tab. 1"

VALUES: dict[str, tuple[float, str]] = {
    # site and soil
    "slope_percent": (57.735026918962575, f"{PAPER}: a_s = 30 deg (100 tan 30 deg)"),
    "wheel_friction": (0.4, f"{PAPER}: 'wheel slip' mu_gr, read as a Coulomb coefficient"),
    "soil_stiffness_N_m": (2.0e6, "estimate: forest soil under a 600 mm tyre, plate-load moduli ~ 20-50 MPa/m over ~0.1 m2"),
    "soil_damping_N_s_m": (3.0e4, "estimate: with the tyre's, ~5 % damping of the machine's rocking on its wheels"),
    # harvester
    "harvester_mass_kg": (20000.0, f"{PAPER}: M_h, read as the whole machine (the abstract's '20 tons'; MODEL.md §9)"),
    "wheel_mass_kg": (300.0, "estimate: 600/55-26.5 forestry tyre on its rim, 250-350 kg"),
    "frame_length_m": (7.8, f"{PAPER}: L_f"),
    "frame_width_m": (2.0, f"{PAPER}: D_f"),
    "body_height_m": (2.5, "estimate: height of the body's mass for its inertia (box model)"),
    "track_width_m": (2.6, f"{PAPER}: D_h"),
    "axle_1_x_m": (3.8, f"{PAPER}: x_t1, measured from the body c.g. (reconstructed reference)"),
    "axle_2_x_m": (1.9, f"{PAPER}: x_t2"),
    "axle_3_x_m": (-0.9, f"{PAPER}: x_t3"),
    "cg_height_m": (1.3, "estimate: body c.g. of a 20 t wheeled harvester above ground"),
    "wheel_radius_m": (0.7, "estimate: 26.5 in rim with a 600/55 tyre"),
    "suspension_stiffness_N_m": (2.0e6, "estimate: bogie/axle mount; the stiffest compliant link in series with tyre and soil"),
    "suspension_damping_N_s_m": (1.0e4, "estimate: ~10 % damping of body bounce"),
    "axle_guidance_stiffness_N_m": (5.0e8, "reconstructed: the axles are rigid rods (paper); a stiff spring, 1.3 krad/s with a wheel, within RK4's bound at 0.1 ms"),
    "axle_guidance_damping_N_s_m": (2.0e4, "estimate: ~3 % damping of the axle guidance mode"),
    "tyre_stiffness_x_N_m": (1.0e6, "estimate: longitudinal stiffness of a braked forestry tyre, 0.5-1.5 MN/m"),
    "tyre_stiffness_y_N_m": (1.0e6, "estimate: radial stiffness of a 600/55-26.5 tyre at ~3 bar"),
    "tyre_stiffness_z_N_m": (6.0e5, "estimate: lateral stiffness ~60 % of the longitudinal"),
    "tyre_damping_x_N_s_m": (1.0e4, "estimate: ~5 % damping of the machine's pitch and surge on its tyres"),
    "tyre_damping_y_N_s_m": (1.5e4, "estimate: tyre hysteresis, ~5 % damping of the machine's roll and bounce on its wheels"),
    "tyre_damping_z_N_s_m": (6.0e3, "estimate: ~5 % damping of the machine's lateral and yaw modes"),
    "friction_relaxation_time_s": (2.5e-4, "regularisation (MODEL.md §4): an overloaded contact sheds its excess in 0.25 ms; the peak tension changes < 0.3 % when halved (tested)"),
    "friction_smoothing_N": (10.0, "regularisation: smooth onset of slip over 10 N above mu N (~0.05 % of a wheel's limit)"),
    # crane
    "manipulator_mass_kg": (2100.0, f"{PAPER}: M_m"),
    "head_mass_kg": (1500.0, f"{PAPER}: M_hh"),
    "crane_base_x_m": (1.9, "reconstructed: column foot over the middle axle"),
    "crane_base_y_m": (1.2, "reconstructed: on top of the frame, 1.2 m above the body c.g."),
    "link_1_length_m": (1.0, f"{PAPER}: L1"),
    "link_2_length_m": (4.9, f"{PAPER}: L2"),
    "link_3_length_m": (3.4, f"{PAPER}: L3"),
    "link_4_length_m": (1.4, f"{PAPER}: L4"),
    # Reach and drive limits: bounds that refuse impossible plans, not a hydraulic model.
    "column_min_deg": (-120.0, "estimate (no range in the paper): wheeled-harvester cranes slew about 220-270 deg in all; +-120 deg about the forward direction"),
    "column_max_deg": (120.0, "estimate: as column_min_deg"),
    "column_max_speed_deg_s": (60.0, "estimate: 1.5 x Tab. 2's 40 deg/s, a fast slewing drive"),
    "column_max_acceleration_deg_s2": (60.0, "estimate: a slewing drive's start and stop; Tab. 2 uses 10 deg/s2"),
    "boom_min_deg": (-30.0, "estimate: boom lowered below the frame plane to reach down the slope"),
    "boom_max_deg": (80.0, "estimate: boom raised near vertical"),
    "boom_max_speed_deg_s": (40.0, "estimate: lift cylinder at full flow; Tab. 2 uses 10 deg/s"),
    "boom_max_acceleration_deg_s2": (60.0, "estimate: as the column's; Tab. 2 uses up to 20 deg/s2"),
    "handle_min_deg": (-150.0, "estimate: handle folded down against the boom"),
    "handle_max_deg": (90.0, "estimate: handle raised above the boom's line; Tab. 2 starts at 60 deg"),
    "handle_max_speed_deg_s": (40.0, "estimate: stick cylinder at full flow; Tab. 2 uses 20 deg/s"),
    "handle_max_acceleration_deg_s2": (60.0, "estimate: as the column's; Tab. 2 uses 15 deg/s2"),
    "telescope_min_m": (0.0, "retracted (the extension is measured from the retracted length L4)"),
    "telescope_max_m": (2.0, "estimate: harvester crane telescopes extend 1.5-2.5 m; Tab. 2 extends 1 m"),
    "telescope_max_speed_m_s": (1.0, "estimate: telescope cylinder at full flow; Tab. 2 uses 0.2 m/s"),
    "telescope_max_acceleration_m_s2": (2.0, "estimate: Tab. 2 uses 0.2 m/s2"),
    "crane_stiffness_N_m": (1.5e6, "estimate: cylinders (k = E_oil A^2/V ~ 5-20 MN/m each) in series with link bending; ~4 Hz crane mode"),
    "crane_damping_N_s_m": (2.0e4, "estimate: ~5 % damping of the crane mode"),
    "head_mount_stiffness_N_m": (2.0e6, "estimate: rotator link and head frame"),
    "head_mount_damping_N_s_m": (5.0e3, "estimate: ~5 % damping of the head mount"),
    "head_swing_arm_m": (0.8, "estimate: rotator pivot to the c.g. of head + log"),
    "head_damper_N_m_s_rad": (3.0e3, "estimate: swing damper F_d giving ~30 % damping of the head's pendulum swing"),
    "log_length_m": (6.0, f"{PAPER}: l_tr"),
    "log_diameter_m": (0.3, "estimate: mean diameter of a 6 m spruce log (not in the paper)"),
    "log_density_kg_m3": (400.0, f"{PAPER}: rho_tr"),
    # winch and rope
    "winch_mass_kg": (600.0, "estimate: traction winch with wound rope"),
    "winch_x_m": (-3.5, "reconstructed: rope exit at the rear of the 7.8 m frame"),
    "winch_y_m": (0.6, "reconstructed: rope exit 0.6 m above the body c.g."),
    "winch_frame_stiffness_N_m": (2.0e7, "estimate: welded winch frame and its mounting"),
    "winch_frame_damping_N_s_m": (2.0e4, "estimate: ~10 % damping of the drum on its frame"),
    "rope_length_m": (30.0, f"{PAPER}: L_r"),
    "rope_diameter_mm": (15.0, f"{PAPER}: d_r"),
    "rope_metallic_area_mm2": (86.2, "derived from paper Tab. 3: 19.5 kN / 226.1 MPa = 13.2 kN / 153.2 MPa"),
    "rope_modulus_GPa": (100.0, "literature: steel wire rope modulus on the metallic area 90-110 GPa (MODEL.md §7)"),
    "rope_breaking_force_kN": (137.0, f"{PAPER}: T_r"),
    "rope_linear_mass_kg_m": (0.85, "literature: 15 mm steel wire rope, ~0.85 kg/m"),
    "rope_damping_N_s_m": (3.0e3, "estimate: ~3 % damping of the rope's axial mode"),
    "rope_slack_smoothing_mm": (0.5, "regularisation: taut/slack transition over 0.5 mm of stretch (tested)"),
    "pretension_kN": (10.0, f"{PAPER}: S_r0"),
    # anchor tree
    "anchor_tree_height_m": (26.0, f"{PAPER}: H_at"),
    "anchor_tree_diameter_m": (0.4, f"{PAPER}: D_at"),
    "anchor_cg_height_m": (10.0, "estimate: ~0.4 of the tree height (stem and crown)"),
    "anchor_attachment_height_m": (1.0, "estimate: rope tied about 1 m above ground"),
    "anchor_wood_density_kg_m3": (800.0, "literature: fresh Norway spruce ~750-850 kg/m3"),
    "anchor_stem_form_factor": (0.45, "literature: stem form factor of Norway spruce ~0.42-0.48"),
    "anchor_c_reg_N_m_kg": (136.0, "literature: ForestGALES C_reg for Norway spruce 112-161 N m/kg, middle (MODEL.md §7)"),
    "anchor_root_plate_failure_rotation_deg": (2.5, "literature: static pulling tests, root plates reach their maximum turning moment at ~2-3 deg stem-base inclination (Wessolly's tipping curve)"),
    "anchor_stem_modulus_GPa": (12.0, "literature: fresh Norway spruce stem modulus 10.6-15.6 GPa (MODEL.md §7)"),
    "anchor_damping_ratio": (0.10, "estimate: ~10 % damping of a tree's leaning mode (pulling-test release and sway decay)"),
    "anchor_capacity_kN": (41.0, "derived from paper Tab. 3: F_at / cos psi_L = 2.1 x 19.5 = 3.1 x 13.2 kN (the root-plate rule would give 163 kN at a 1 m tie point; docs/model.md)"),
}


def values() -> tuple[dict[str, float], dict[str, str]]:
    """(values, sources) of this set."""
    return {k: v for k, (v, _) in VALUES.items()}, {k: s for k, (_, s) in VALUES.items()}
