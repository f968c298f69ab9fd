"""One judgement for every command (model/judge.py): the same inputs, the same verdict."""

import json
import math

import pytest

from anchorsim.cli import EXIT_OK, EXIT_UNSAFE, main
from anchorsim.model.judge import CRITERIA, Requirements, judge

GOOD = {"rope_safety_factor_min": 5.0, "anchor_safety_factor_min": 3.0,
        "initial_slide_mm": 1.0, "harvester_slide_mm": -2.0, "min_wheel_load_kN": 3.0,
        "tipped_over": False}


def test_each_requirement_fails_alone_and_the_safety_margins_rank_first():
    req = Requirements()
    assert judge(GOOD, req).safe and judge(GOOD, req).limiting == "none"
    cases = {
        "tip_over": {"tipped_over": True},
        "stability": {"energy_margin_min": -0.2},
        "rope": {"rope_safety_factor_min": 1.99},
        "anchor": {"anchor_safety_factor_min": 1.5},
        "winch": {"winch_holds": False, "winch_hold_limit_kN": 12.0,
                  "initial_rope_tension_kN": 30.0},
        "slide": {"harvester_slide_mm": -9.5},  # 1 + 9.5 mm moved, up or down
        "wheel_load": {"min_wheel_load_kN": 0.4},
    }
    assert set(cases) == set(CRITERIA)
    for name, change in cases.items():
        v = judge({**GOOD, **change}, req)
        assert not v.safe and v.failed == (name,), name
    worst = judge({**GOOD, **{k: v for c in cases.values() for k, v in c.items()}}, req)
    assert worst.failed == CRITERIA and worst.limiting == "tip_over"


def test_requirements_are_what_they_say():
    loose = Requirements(rope_safety_factor=1.5, anchor_safety_factor=1.2,
                         slide_tolerance_mm=20, allow_wheel_lift_off=True)
    v = judge({**GOOD, "rope_safety_factor_min": 1.6, "anchor_safety_factor_min": 1.3,
               "harvester_slide_mm": 15.0, "min_wheel_load_kN": -1.0}, loose)
    assert v.safe
    strict = Requirements(rope_safety_factor=6.0)
    assert judge(GOOD, strict).failed == ("rope",)
    with pytest.raises(ValueError, match="rope_safety_factor"):
        Requirements(rope_safety_factor=0.0)
    with pytest.raises(ValueError, match="slide_tolerance_mm"):
        Requirements(slide_tolerance_mm=math.nan)


def test_a_run_that_failed_is_not_computed_never_unsafe():
    v = judge({**GOOD, "rope_safety_factor_min": math.nan}, Requirements())
    assert not v.safe and v.limiting == "not computed" and not v.computed
    v = judge(GOOD, Requirements(), error="Newton's method did not converge")
    assert v.reasons == ("not computed: Newton's method did not converge",)

@pytest.mark.slow
def test_simulate_sweep_and_envelope_agree_on_the_same_point(tmp_path):
    """The review's contradiction: paper-fit at 30 % / 10 kN was safe in the envelope
    and unsafe in simulate. Now all three judge the same figures the same way."""
    args = ["--config", "paper-fit", "--plan", "idle", "--duration", "2.0"]
    rc = main(["simulate", *args, "--slope-percent", "30", "--pretension-kN", "10",
               "--no-plots", "--out", str(tmp_path / "sim")])
    verdict = json.loads((tmp_path / "sim" / "summary.json").read_text())["verdict"]
    assert rc == EXIT_OK
    assert main(["sweep", "slope_percent", "30", "pretension_kN", "10", *args, "--workers",
                 "1", "--no-plots", "--out", str(tmp_path / "sw")]) == EXIT_OK
    import pandas as pd

    row = pd.read_csv(tmp_path / "sw" / "sweep.csv").iloc[0]
    assert bool(row["safe"]) == verdict["safe"] and row["limiting"] == verdict["limiting"]
    assert main(["envelope", *args, "--slopes", "30:30:1", "--pretensions", "10:10:1",
                 "--no-plots", "--out", str(tmp_path / "env")]) == EXIT_OK
    env = pd.read_csv(tmp_path / "env" / "envelope.csv").iloc[0]
    assert bool(env["safe"]) == verdict["safe"] and env["limiting"] == verdict["limiting"]
    # and a stricter requirement changes all three alike
    rc = main(["simulate", *args, "--slope-percent", "30", "--pretension-kN", "10",
               "--required-rope-factor", "50", "--fail-unsafe", "--no-plots",
               "--out", str(tmp_path / "sim2")])
    assert rc == EXIT_UNSAFE


def test_a_run_shorter_than_the_crane_motion_is_never_safe(tmp_path):
    """The review's case: --duration 3 on an 8.5 s plan printed SAFE for a run whose full
    operation is unsafe. A partial run now says so and is never safe."""
    rc = main(["simulate", "--config", "paper-fit", "--duration", "3", "--no-plots",
               "--fail-unsafe", "--out", str(tmp_path / "short")])
    v = json.loads((tmp_path / "short" / "summary.json").read_text())["verdict"]
    assert rc == EXIT_UNSAFE and not v["safe"] and v["limiting"] == "partial"
    assert judge({**GOOD, "partial": True}, Requirements()).limiting == "partial"


def test_the_cg_sway_on_the_way_is_not_judged_as_sliding():
    """The c.g. sways far more than the machine slides (it rocks on its tyres: measured on
    the small task at 50 %, -16.9 to +8.4 mm of c.g. against 0 to 2.0 mm of ground slip):
    the judge reads where the machine ends, the sway is reported beside it."""
    v = judge({**GOOD, "harvester_slide_mm": 2.0, "harvester_excursion_mm": 12.0},
              Requirements())
    assert v.safe
    assert not judge({**GOOD, "harvester_slide_mm": 9.5}, Requirements()).safe
