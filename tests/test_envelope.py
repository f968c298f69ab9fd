"""The safe envelope: classification, the bisection on the slope, the command."""

import json

import pytest

from anchorsim.batch import run_point
from anchorsim.cli import EXIT_INPUT, EXIT_OK, main
from anchorsim.envelope import Requirements, limits, max_safe_slope
from anchorsim.model.parameters import load_parameters
from anchorsim.trajectories import load_plan

OK = {"computed": True, "error": "", "rope_safety_factor_min": 5.0, "anchor_safety_factor_min": 3.0,
      "initial_slide_mm": 0.0, "harvester_slide_mm": 2.0, "min_wheel_load_kN": 3.0,
      "tipped_over": False}


def test_limits_names_each_failing_criterion():
    req = Requirements()
    assert limits(OK, req) == []
    assert limits({**OK, "rope_safety_factor_min": 1.9}, req) == ["rope"]
    assert limits({**OK, "anchor_safety_factor_min": 1.0, "harvester_slide_mm": -12.0},
                  req) == ["anchor", "slide"]
    assert limits({**OK, "initial_slide_mm": 9.0}, req) == ["slide"]
    assert limits({**OK, "tipped_over": True, "min_wheel_load_kN": 0.0}, req) == [
        "tip_over", "wheel_load"]
    assert limits({"computed": False, "error": "x"}, req) == ["not computed"]


def test_the_scan_brackets_every_change_of_verdict():
    # The parked machine (a run shorter than a plan's moves is never judged safe): the
    # margins and the settling slide still change with the slope.
    params, plan, req = load_parameters("paper-fit"), load_plan("idle"), Requirements()
    lim = max_safe_slope(params, plan, req, duration=1.5, tol=2.0, step=10.0)
    assert lim.safe_slopes_percent and lim.limited_by
    s = lim.max_safe_slope_percent
    assert 0 < s < 100 and s == lim.safe_slopes_percent[-1][1]
    for lo, hi in lim.safe_slopes_percent:
        for inside in (lo, hi):
            assert limits(run_point(params, plan, {"slope_percent": inside}, 1e-4, 1.5),
                          req) == []
        if hi < 100:
            assert limits(run_point(params, plan, {"slope_percent": hi + 2.0}, 1e-4, 1.5),
                          req) != []
        if lo > 0:
            assert limits(run_point(params, plan, {"slope_percent": lo - 2.0}, 1e-4, 1.5),
                          req) != []


def test_a_safe_set_of_two_intervals_is_found_and_said(monkeypatch):
    """Steeper is not always less safe (the rope can pull the machine uphill on gentle
    slopes): the headline comes from what the model says at each slope."""
    from anchorsim import envelope

    def fake_limits(row, req):
        x = row["slope_percent"]
        return [] if 30 <= x <= 42 or 60 <= x <= 71 else ["slide"]

    monkeypatch.setattr(envelope, "run_point", lambda p, pl, ov, dt, dur: ov)
    monkeypatch.setattr(envelope, "limits", fake_limits)
    lim = max_safe_slope(None, None, Requirements(), tol=0.5, step=5.0)
    (a0, b0), (a1, b1) = lim.safe_slopes_percent
    for got, true in ((a0, 30), (b0, 42), (a1, 60), (b1, 71)):
        assert abs(got - true) <= 0.5
    assert not lim.one_interval and lim.max_safe_slope_percent == pytest.approx(71, abs=0.5)
    assert lim.limited_by == ("slide",)


def test_envelope_command_writes_its_record(tmp_path):
    out = tmp_path / "env"
    assert main(["envelope", "--config", "paper-fit", "--plan", "idle", "--duration", "0.5",
                 "--no-map",
                 "--out", str(out)]) == EXIT_OK
    rec = json.loads((out / "envelope.json").read_text())
    assert rec["requirements"]["rope_safety_factor"] == 2.0
    assert 0 < rec["max_safe_slope_percent"] <= 100


def test_envelope_json_is_strict_and_carries_the_setups_verdict(tmp_path):
    out = tmp_path / "env"
    assert main(["envelope", "--config", "paper-fit", "--plan", "idle", "--duration", "0.5",
                 "--no-map",
                 "--out", str(out)]) == EXIT_OK
    text = (out / "envelope.json").read_text()
    rec = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    assert set(rec["verdict"]) >= {"safe", "reasons", "limiting", "requirements"}
    assert "NaN" not in text and "Infinity" not in text


def test_the_map_reports_safe_sets_that_are_not_one_interval():
    """The model contradicts 'steeper is never safer' (the rope pulls the machine uphill on
    gentle slopes): the map says what it finds."""
    import numpy as np
    import pandas as pd

    from anchorsim.envelope import boundary, safe_intervals

    slopes = np.array([30.0, 35, 40, 45, 50, 55])
    assert safe_intervals(slopes, np.array([0, 1, 1, 0, 1, 0], bool)) == [(35.0, 40.0),
                                                                            (50.0, 50.0)]
    assert safe_intervals(slopes, np.zeros(6, bool)) == []
    table = pd.DataFrame({"pretension_kN": [10.0] * 6, "slope_percent": slopes,
                          "safe": [False, True, True, False, True, False]})
    b = boundary(table).iloc[0]
    assert b["max_safe_slope_percent"] == 50 and not b["one_interval"]
    assert b["safe_slopes_percent"] == "35-40; 50-50"


@pytest.mark.parametrize("option,spec,needle", [
    ("--slopes", "30:150:10", "--slopes (slope_percent): 110, 120, 130, ... % outside"),
    ("--pretensions", "0:10:5", "--pretensions (pretension_kN): 0 kN outside"),
    ("--slopes", "50:100", "--slopes (slope_percent): '50:100' is not START:STOP:STEP or a "
                           "number in %"),
])
def test_a_bad_grid_is_refused_naming_the_option_the_user_typed(tmp_path, capsys, option,
                                                                spec, needle):
    assert main(["envelope", "--config", "paper-fit", option, spec,
                 "--out", str(tmp_path / "env")]) == EXIT_INPUT
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "env").exists()
