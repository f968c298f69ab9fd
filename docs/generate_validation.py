"""Write docs/validation.md: our results beside the paper's, and why they differ.

Run: ``.venv/bin/python docs/generate_validation.py`` (about half a minute).
"""

from __future__ import annotations

import math
from pathlib import Path

from anchorsim import __version__
from model.harvester import G
from model.modes import parked_modes
from model.parameters import load_parameters
from model.plotting import fig_rope_tension
from model.simulation import compiled_integrator, parked_inputs, simulate
from trajectories import load_plan

DOCS = Path(__file__).parent
SETS = ("paper", "paper-fit")


def static_need_kN(name: str) -> float:
    """MODEL.md §9's force balance, with the rope's pull towards the ground."""
    p = load_parameters(name)
    a = math.atan(p["slope_percent"] / 100)
    m = p["harvester_mass_kg"] + p["log_density_kg_m3"] * math.pi / 4 * p[
        "log_diameter_m"] ** 2 * p["log_length_m"]
    mu = p["wheel_friction"]
    drop = p["winch_y_m"] + p["cg_height_m"] - p["anchor_attachment_height_m"]
    sb = drop / p["rope_length_m"]
    return m * G * (math.sin(a) - mu * math.cos(a)) / (math.sqrt(1 - sb**2) + mu * sb) / 1e3


def fig4_section(img: Path) -> list[str]:
    """Fig. 4: rope tension against slope for both sets, the knee, the boom moment."""
    import matplotlib.pyplot as plt

    from anchorsim.sweeps import parse_axis, run_sweep
    from model.reference import FIG4

    plan = load_plan("paper")
    axis = parse_axis("slope_percent", "50:100:5")
    tables, knees = {}, {}
    for name in SETS:
        res = run_sweep([axis], load_parameters(name), plan, out_dir=None, workers=2,
                        plots=False)
        tables[name], knees[name] = res.table, res.knees[0]["knee_slope_percent"]
    moment = run_sweep([parse_axis("slope_percent", "27:100:73")], load_parameters("paper-fit"),
                       plan, out_dir=None, workers=1, plots=False).table
    m27, m100 = moment["boom_lifting_moment_max_kNm"]
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True, sharey=True)
    for ax, name in zip(axs, SETS, strict=True):
        t = tables[name]
        for col, mk, lab in (("rope_tension_max_kN", "o-", "max"),
                             ("rope_tension_mean_kN", "s-", "mean"),
                             ("rope_tension_range_kN", "^-", "range")):
            ax.plot(t["slope_percent"], t[col], mk, label=f"ours: {lab}")
        for key, mk in (("max_kN", "o"), ("mean_kN", "s"), ("range_kN", "^")):
            ax.plot(FIG4["slope_percent"], FIG4[key], mk, ms=10, mfc="none", mec="k")
        ax.axvline(knees[name], color="0.5", ls=":", label=f"our knee {knees[name]:.1f} %")
        ax.axvline(FIG4["knee_percent"], color="k", ls="--", lw=0.8, label="paper's knee 55 %")
        ax.set_title(f"`{name}`")
        ax.set_xlabel("slope [%]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axs[0].set_ylabel("rope tension [kN] (open black: the paper's end points)")
    fig.savefig(img / "fig4.png", dpi=100)
    out = [
        "## 5. Fig. 4: rope tension against slope",
        "",
        "`anchorsim sweep slope_percent 50:100:5 --config paper-fit` (and `--config paper`). "
        "Range: the largest difference of adjacent extrema (eqn. 16).",
        "",
        "![Fig. 4](img/fig4.png)",
        "",
        "| slope [%] | paper: max / mean / range [kN] | `paper` max / mean / range | "
        "`paper-fit` max / mean / range |",
        "|---|---|---|---|",
    ]
    for i, slope in enumerate(axis.values):
        paper = "19 / 16 / 6" if slope == 50 else ("72 / 65 / 14" if slope == 100 else "")
        cells = [" / ".join(f"{tables[n].iloc[i][c]:.1f}" for c in (
            "rope_tension_max_kN", "rope_tension_mean_kN", "rope_tension_range_kN"))
            for n in SETS]
        out.append(f"| {slope:g} | {paper} | {cells[0]} | {cells[1]} |")
    out += [
        "",
        f"**Knee** (the slope above which the rope, not the wheels, holds the parked machine "
        f"at S_r0 = 10 kN): paper ~55 %; ours {knees['paper']:.1f} % (`paper`) and "
        f"{knees['paper-fit']:.1f} % (`paper-fit`, whose friction is fitted to the paper's "
        "knee and its 65 kN mean at 100 %).",
        "",
        "**Why the curves differ.** Below the knee both agree in kind: the tension stays near "
        "the pre-tension. Above it our machine is at its friction limit and slides a few "
        "centimetres during the operation (more when the far wheels lift off with the crane "
        "at the side), so the rope takes the dynamic surplus as well: our maxima and ranges "
        "are higher than the paper's, and our mean exceeds the static need, which the "
        "paper's mean follows. The paper's model must hold the machine more firmly "
        "(section 2).",
        "",
        f"**Boom lifting moment** (head + log about the boom pivot, the maximum over the "
        f"operation): {m27:.1f} kN m at 27 % and {m100:.1f} kN m at 100 % slope, "
        f"{(m100 / m27 - 1) * 100:+.0f} %; the paper reports about +30 %. Ours counts only the "
        "head and log; with the crane pointing downhill the slope tilts their weight "
        "towards the boom's lever arm, but most of the operation is spent slewed to the "
        "side, where the slope changes the lever little.",
        "",
    ]
    return out


def main() -> None:
    runs = {name: simulate(name) for name in SETS}
    fine = simulate("paper-fit", dt=5e-5)
    summaries = {n: r.summary() for n, r in runs.items()}
    img = DOCS / "img"
    img.mkdir(exist_ok=True)
    for name, res in runs.items():
        fig_rope_tension(res).savefig(img / f"rope_tension_{name}.png", dpi=100)

    lines = [
        "# Validation: anchorsim beside the paper",
        "",
        f"Generated by `docs/generate_validation.py` with anchorsim {__version__}. Baseline: "
        "Tab. 2 motion plan, 8.5 s, RK4 at 0.1 ms, 30 deg slope, S_r0 = 10 kN.",
        "",
        "## 1. Statics first (MODEL.md §9)",
        "",
        "A harvester at rest on the slope must satisfy the force balance along it. With every "
        "wheel at its friction limit the rope must carry at least "
        "`M g (sin a - mu cos a) / (cos b + mu sin b)` (b: the rope's small angle to the "
        "ground, which adds to the normal load).",
        "",
        "| parameter set | wheel friction | static need at 30 deg | initial rope tension "
        "(ours) | paper Tab. 3 |",
        "|---|---|---|---|---|",
    ]
    for name in SETS:
        s = summaries[name]
        p = load_parameters(name)
        lines.append(
            f"| `{name}` | {p['wheel_friction']:g} | {static_need_kN(name):.1f} kN | "
            f"{s['initial_state']['rope_tension_kN']:.1f} kN | 13.2-19.5 kN |")
    lines += [
        "",
        "With Tab. 1 as printed (`paper`, mu = 0.4) statics alone put ~30 kN in the rope, "
        "above Tab. 3's whole range: no dynamics can give 13.2-19.5 kN with these inputs. "
        "The `paper-fit` set (mu fitted to Fig. 4 by `python -m model.fit_friction`) sits "
        "just above the knee at 30 deg, so its static need is close to the pre-tension.",
        "",
        "## 2. Tab. 3 (30 deg, whole operation)",
        "",
        "Displacements are measured from the initial equilibrium.",
        "",
        "| quantity | unit | paper min | paper max | `paper` min | `paper` max | "
        "`paper-fit` min | `paper-fit` max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, row in enumerate(summaries["paper"]["tab3"]):
        fit = summaries["paper-fit"]["tab3"][i]
        lines.append(
            f"| {row['quantity']} | {row['unit']} | {row['paper_min']:g} | {row['paper_max']:g}"
            f" | {row['min']:.3g} | {row['max']:.3g} | {fit['min']:.3g} | {fit['max']:.3g} |")
    fs, ps = summaries["paper-fit"], summaries["paper"]
    lines += [
        "",
        f"Other key figures: harvester slide along the slope {ps['harvester_slide_mm']:.1f} mm "
        f"(`paper`) and {fs['harvester_slide_mm']:.1f} mm (`paper-fit`); smallest wheel load "
        f"{ps['min_wheel_load_kN']:.1f} kN and {fs['min_wheel_load_kN']:.1f} kN.",
        "",
        "![rope tension, paper-fit](img/rope_tension_paper-fit.png)",
        "",
        "### Why they differ",
        "",
        "* **Rope tension level.** Set by statics (section 1), not by the dynamics: `paper` "
        f"starts at the static need ({ps['initial_state']['rope_tension_kN']:.1f} kN), "
        f"`paper-fit` at {fs['initial_state']['rope_tension_kN']:.1f} kN, near Tab. 3's "
        "minimum of 13.2 kN.",
        "* **Rise during the operation.** In both sets the friction is at its limit at 30 deg "
        "(the slope is above the knee), so every downhill push of the moving crane lets the "
        "machine slip a little until the rope takes the extra load: the rope tension ratchets "
        "up while the harvester slides tens of millimetres. When the crane slews the log to "
        "the side at full reach (t > 4 s) the wheels on the far side lift off (the crane's "
        "moment, ~16 kN at ~8 m, is close to the machine's side stability on a 2.6 m track); "
        "their friction is lost and the machine slides further. The paper reports a nearly "
        "motionless machine (c.g. x within 1 mm); its model must have held the wheels "
        "(stiffer contact, more friction or no lift-off). Our peak tension is therefore "
        "higher than Tab. 3's 19.5 kN.",
        "* **Head, manipulator and tree displacements.** Ours are tens to hundreds of "
        "millimetres: the body rolls by a few degrees with the crane at the side, which moves "
        "the crane tip sideways by roll x tip height; the paper's millimetre ranges imply a "
        "much stiffer machine (its kHz frequencies, section 3).",
        "* **Turning about z.** Tab. 3 gives -14.8 to 3.7 degrees, which cannot be a rigid "
        "harvester's pitch on its tyres; ours stays within "
        f"{max(abs(r['max']) for r in fs['tab3'] if 'around z' in r['quantity']):.1f} degrees.",
        "",
        "## 3. Frequencies",
        "",
        "The paper reports rope and winch oscillations at ~1.8 kHz, the head at ~5 kHz and "
        "the tree at 5.3 kHz and 440 Hz, with a 0.1 ms step. 5 kHz is the Nyquist frequency "
        "of a 0.1 ms step (MODEL.md §8): we treat these as numerical. Our natural "
        "frequencies, from the model linearised at the initial state (`anchorsim modes`):",
        "",
        "| mode (dominant coordinate) | ours [Hz] | damping ratio | paper [Hz] |",
        "|---|---|---|---|",
    ]
    model, _ = compiled_integrator()
    params = load_parameters("paper-fit")
    _, _, modal = parked_modes(model, params, parked_inputs(load_plan("paper")))
    paper_f = {"winch": "~1800", "rope_sag": "~1800 (rope)", "tree": "5300 / 440",
               "head_x": "~5000", "head_swing": "-"}
    for coord, f_paper in paper_f.items():
        m = max(modal.modes, key=lambda m, c=coord: dict(m.dominant).get(c, 0.0))
        lines.append(f"| {coord} | {m.frequency_hz:.2f} | {m.damping_ratio:.2f} | {f_paper} |")
    lines += [
        "",
        f"The fastest mode (axle guidance, ~{max(m.frequency_hz for m in modal.modes):.0f} Hz) "
        f"and the slip relaxation set RK4's stability bound at "
        f"{modal.rk4_step_bound() * 1e3:.2f} ms.",
        "",
        "## 4. Our results do not depend on the step",
        "",
        f"Peak rope tension of `paper-fit`: {fs['rope_tension_kN']['max']:.4f} kN at 0.1 ms, "
        f"{fine.summary()['rope_tension_kN']['max']:.4f} kN at 0.05 ms. The paper's "
        "oscillations at the Nyquist frequency of its step would change with the step; ours "
        "do not (tested in `tests/test_model_physics.py`).",
        "",
    ]
    lines += fig4_section(img)
    (DOCS / "validation.md").write_text("\n".join(lines))
    print(f"wrote {DOCS / 'validation.md'}")


if __name__ == "__main__":
    main()
