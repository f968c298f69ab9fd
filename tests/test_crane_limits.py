"""Plans are checked against the crane's reach and drive limits before anything runs."""

import copy

import pytest

from anchorsim.cli import EXIT_INPUT, main
from anchorsim.model.parameters import ParameterError, builtin, load_parameters
from anchorsim.optimize.site import site_from_mapping
from anchorsim.trajectories import crane_limits, load_plan, plan_from_dict, plan_to_dict
from anchorsim.trajectories.limits import limit_violations

PAPER = plan_to_dict(load_plan("paper"))


def _plan(**changes):
    d = copy.deepcopy(PAPER)
    d.pop("duration_s")  # the moves' own end
    for path, value in changes.items():
        link, field = path.split("__")
        d["links"][link][field] = value
    return plan_from_dict(d, source="test")


@pytest.mark.parametrize("name", ["paper", "idle"])
@pytest.mark.parametrize("params", ["paper", "paper-fit"])
def test_the_built_in_plans_are_within_the_built_in_cranes(name, params):
    assert limit_violations(load_plan(name), crane_limits(builtin(params).values)) == []


@pytest.mark.parametrize("changes,expected", [
    ({"boom__end_deg": -90.0}, "boom end_deg = -90 deg is outside the crane's range -30 to 80"),
    ({"column__end_deg": 500.0}, "column end_deg = 500 deg is outside"),
    ({"telescope__start_m": -3.0}, "telescope start_m = -3 m is outside the crane's range 0 to 2"),
    ({"telescope__end_m": 100.0}, "telescope end_m = 100 m is outside"),
    # 1e6 deg/s declared, with an acceleration that lets the move reach 90 deg/s
    ({"column__max_speed_deg_s": 1e6, "column__max_acceleration_deg_s2": 60.0,
      "column__max_braking_deg_s2": 60.0}, "column moves at up to 73.48 deg/s"),
    ({"handle__max_braking_deg_s2": 1e6}, "handle max_braking_deg_s2 = 1e+06 deg/s2 is above"),
])
def test_an_impossible_plan_names_the_link_the_field_and_the_range(changes, expected):
    bad = limit_violations(_plan(**changes), crane_limits(builtin("paper").values))
    assert len(bad) == 1 and expected in bad[0], bad
    assert "[crane] " in bad[0]  # the setting to change, if the crane really can


def test_a_declared_speed_the_move_never_reaches_is_harmless():
    # 30 deg at 10 deg/s2: the triangle peaks at 17.3 deg/s whatever speed is declared
    plan = _plan(boom__max_speed_deg_s=1e6)
    assert limit_violations(plan, crane_limits(builtin("paper").values)) == []


def test_simulate_refuses_an_impossible_plan_before_any_work_and_writes_nothing(tmp_path,
                                                                                  capsys):
    f = tmp_path / "bad.json"
    d = copy.deepcopy(PAPER)
    d.pop("duration_s")
    d["links"]["boom"]["end_deg"] = -90.0
    import json

    f.write_text(json.dumps(d))
    out = tmp_path / "out"
    assert main(["simulate", "--plan", str(f), "--out", str(out)]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "boom end_deg = -90 deg" in err and "Traceback" not in err
    assert not out.exists()
    assert main(["plan", "--plan", str(f), "--out", str(out)]) == EXIT_INPUT
    assert not out.exists()


def test_the_config_sets_the_crane_limits_and_refuses_a_range_upside_down(tmp_path):
    f = tmp_path / "crane.toml"
    f.write_text("[crane]\nboom_min_deg = -95\n")
    params = load_parameters(f)
    assert limit_violations(_plan(boom__end_deg=-90.0), crane_limits(params.values)) == []
    f.write_text("[crane]\nboom_min_deg = 85\n")
    with pytest.raises(ParameterError, match="'boom_min_deg' = 85 deg must be below "
                                             "'boom_max_deg' = 80 deg"):
        load_parameters(f)


def test_a_site_asking_more_than_the_crane_can_is_refused():
    with pytest.raises(ParameterError, match=r"\[links.column\]: max_speed_deg_s = 90 beyond"):
        site_from_mapping({"links": {"column": {"max_speed_deg_s": 90.0}}}, source="s.toml")
