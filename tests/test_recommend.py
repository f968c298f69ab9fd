"""The recommendation: no figure rounded across its limit, the solver's words kept out of
the sentence, remedies ranked safety first, and the anchor tree the model sizes the
smallest that keeps the margin."""

import pytest

from anchorsim.anchor_size import _margin, _tree, size_anchor
from anchorsim.model.anchor_tree import SPECIES
from anchorsim.model.horizon import Horizon
from anchorsim.model.judge import Requirements
from anchorsim.model.parameters import load_parameters
from anchorsim.recommend import for_optimum, for_run, no_cross, remedies_for
from anchorsim.trajectories import load_plan


@pytest.mark.parametrize("value, limit, larger_is_better, shown", [
    (1.996, 2.0, True, "1.99"),   # fails >= 2: never "2.00"
    (2.004, 2.0, True, "2.00"),   # passes: may read as its limit, not below it
    (0.472, 0.5, True, "0.47"),
    (10.004, 10.0, False, "10.01"),  # fails <= 10: never "10.00"
    (9.996, 10.0, False, "10.00"),   # passes <= 10 and reads so
])
def test_a_figure_is_never_rounded_across_its_limit(value, limit, larger_is_better, shown):
    assert no_cross(value, limit, larger_is_better) == shown
    passes = value >= limit if larger_is_better else value <= limit
    assert (float(shown) >= limit if larger_is_better else float(shown) <= limit) == passes


def test_the_optimum_is_said_without_the_solvers_words():
    record = {"status": "feasible", "feasible": True, "pretension_kN": 23.46,
              "winch_mode": "locked", "peak_rope_tension_kN": 22.9,
              "baseline_peak_rope_tension_kN": 31.3, "rope_safety_factor": 5.97,
              "anchor_safety_factor": 1.9996, "required_rope_safety_factor": 2.0,
              "required_anchor_safety_factor": 2.0, "diagnosis": [],
              "solver": {"ipopt_status": "Maximum_Iterations_Exceeded", "iterations": 30},
              "verdict": {"safe": True, "reasons": [], "failed": []},
              "links": {"column": {"start_time_s": 1.0, "end_time_s": 7.5,
                                   "peak_speed_deg_s": 21.0, "max_speed_deg_s": 40.0}}}
    rec = for_optimum(record)
    text = rec.text()
    assert "Maximum_Iterations" not in text and "ipopt" not in text.lower()
    assert "pre-tension 23.5 kN" in text and "column: move from 1.00 s to 7.50 s" in text
    assert "anchor margin 1.99" in text  # 1.9996 is not 2.00
    infeasible = dict(record, feasible=False, diagnosis=[
        "anchor margin 1.48 < 2 at best: an anchor resisting at least 62.6 kN, or a second "
        "anchor, is needed"])
    rec = for_optimum(infeasible)
    assert rec.verdict == "no safe setting"
    assert rec.remedies[0].startswith("an anchor resisting at least 62.6 kN")


def test_remedies_come_safety_first_and_each_once():
    r = remedies_for(["tip_over", "anchor", "slide"])
    assert r[0].startswith("slew the loaded crane")
    assert len(r) == len(set(r))
    bigger = next(i for i, x in enumerate(r) if x.startswith("a bigger anchor tree"))
    assert bigger < r.index("more pre-tension, with an anchor that takes it")
    # Two criteria asking for the same change say it once.
    both = remedies_for(["tip_over", "stability"])
    assert both.count("a longer cycle time, so the links brake more gently") == 1


def test_a_run_recommendation_names_its_slope_in_both_units():
    summary = {"verdict": {"safe": False, "limiting": "anchor", "failed": ["anchor"],
                           "reasons": ["anchor margin 1.48 < 2"]},
               "provenance": {"inputs": {"parameters": {
                   "site": {"slope_percent": 57.735}, "rope": {"pretension_kN": 10.0},
                   "winch": {"winch_mode": "locked"}}}}}
    rec = for_run(summary)
    assert "57.7 % (30.0 deg)" in rec.headline and rec.verdict == "unsafe"
    assert rec.remedies[0].startswith("a bigger anchor tree")


@pytest.mark.slow
def test_the_sized_anchor_tree_is_the_smallest_whole_centimetre_that_keeps_the_margin():
    params = load_parameters("paper-fit").replace(slope_percent=30.0)
    plan, horizon, req = load_plan("idle"), Horizon(settle_s=0.5), Requirements()
    (size,) = size_anchor(params, plan, horizon, req)
    assert size.species in SPECIES and size.margin >= req.anchor_safety_factor
    p = params.replace(anchor_capacity_kN=0.0, **SPECIES[size.species])
    smaller = _margin(p, plan, horizon, 5e-4, (size.diameter_cm - 1) / 100)
    assert smaller < req.anchor_safety_factor
    # as slender as the site's tree
    assert size.height_m == pytest.approx(_tree(p, size.diameter_cm / 100)
                                          ["anchor_tree_height_m"])


def test_a_site_refused_before_the_search_says_why_and_what_would_change_it():
    record = {"status": "infeasible", "diagnosis": {"limited_by": "wheel lift-off"},
              "message": "in the task's end pose wheel 2 carries -20.0 kN at rest (< 0.5 kN): "
                         "no timing keeps every wheel loaded; accept lift-off "
                         "(allow_wheel_lift_off = true) or change the task"}
    rec = for_optimum(record)
    assert rec.verdict == "no safe setting" and "wheel 2 carries -20.0 kN" in rec.headline
    assert rec.remedies == ("no timing keeps every wheel loaded; accept lift-off "
                            "(allow_wheel_lift_off = true) or change the task",)
