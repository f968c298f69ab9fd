"""Hostile and malformed input: exit 2 with one message naming the place, no traceback,
nothing written, in bounded time and memory (specific cases, then a Hypothesis fuzz)."""

import copy
import json
import math
import os
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anchorsim.cli import EXIT_INPUT, EXIT_OK, main
from anchorsim.trajectories import load_plan, plan_to_dict

PAPER = plan_to_dict(load_plan("paper"))


def _plan_file(tmp_path, name="p.json", **changes):
    d = copy.deepcopy(PAPER)
    d.pop("duration_s")
    for path, value in changes.items():
        link, field = path.split("__")
        d["links"][link][field] = value
    f = tmp_path / name
    f.write_text(json.dumps(d))
    return f


def _refused(capsys, args, out, *, within_s=10.0):
    t = time.perf_counter()
    rc = main(args)
    elapsed = time.perf_counter() - t
    err = capsys.readouterr().err
    assert rc == EXIT_INPUT, err
    assert elapsed < within_s
    assert err.startswith("error: ") and "Traceback" not in err
    assert not out.exists()
    return err


@pytest.mark.parametrize("changes,args,expected", [
    # a link starting at 1e6 s: 1e8 set-points at 100 Hz (once 24 GB)
    ({"column__start_time_s": 1e6}, [], "samples"),
    # a crawling link: the move would take 3e10 s
    ({"telescope__max_speed_m_s": 1e-9, "telescope__max_acceleration_m_s2": 1e-9,
      "telescope__max_braking_m_s2": 1e-9}, [], "samples"),
    ({}, ["--rate", "1e7"], "samples"),  # 8.5 s at 10 MHz
])
def test_a_plan_too_long_to_sample_is_refused_with_the_figure(tmp_path, capsys, changes,
                                                              args, expected):
    f = _plan_file(tmp_path, **changes)
    out = tmp_path / "out"
    err = _refused(capsys, ["plan", "--plan", str(f), "--out", str(out), *args], out)
    assert expected in err and "GiB" in err


def test_a_simulation_the_disk_cannot_hold_is_refused(tmp_path, capsys):
    f = _plan_file(tmp_path, column__start_time_s=9e4)  # a day: ~0.9 TB, < 1e9 steps
    out = tmp_path / "out"
    err = _refused(capsys, ["simulate", "--plan", str(f), "--out", str(out)], out)
    assert "GiB on disk" in err


@pytest.mark.parametrize("option,value", [
    ("--duration", "nan"), ("--duration", "inf"), ("--duration", "-1"), ("--dt", "0"),
    ("--dt", "nan"), ("--slope-percent", "nan"), ("--slope-percent", "inf"),
    ("--pretension-kN", "nan"), ("--pretension-kN", "-5"), ("--csv-rate", "inf"),
])
def test_non_finite_or_negative_options_are_refused(tmp_path, capsys, option, value):
    out = tmp_path / "out"
    rc = main(["simulate", option, value, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == EXIT_INPUT, err
    assert "Traceback" not in err and not out.exists()


def test_out_under_a_file_is_refused_before_the_work(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("x")
    out = f / "run"
    err = _refused(capsys, ["simulate", "--out", str(out)], out, within_s=2.0)
    assert "is a file, not a folder" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_out_is_refused_before_the_work(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        out = locked / "run"
        err = _refused(capsys, ["simulate", "--out", str(out)], out, within_s=2.0)
        assert "cannot write" in err
    finally:
        locked.chmod(0o700)


def test_duplicate_keys_are_refused_in_plan_json_and_toml(tmp_path, capsys):
    text = json.dumps(PAPER)
    dup = text.replace('"start_deg": 0.0,', '"start_deg": 0.0, "start_deg": 30.0,', 1)
    assert dup != text
    f = tmp_path / "dup.json"
    f.write_text(dup)
    out = tmp_path / "out"
    err = _refused(capsys, ["plan", "--plan", str(f), "--out", str(out)], out)
    assert "'start_deg' appears twice" in err
    t = tmp_path / "dup.toml"
    t.write_text("[site]\nslope_percent = 50\nslope_percent = 60\n")
    err = _refused(capsys, ["plan", "--config", str(t), "--out", str(out)], out)
    assert "dup.toml" in err and "not valid TOML" in err


def test_empty_files(tmp_path, capsys):
    empty_plan = tmp_path / "empty.json"
    empty_plan.write_text("")
    out = tmp_path / "out"
    _refused(capsys, ["plan", "--plan", str(empty_plan), "--out", str(out)], out)
    # an empty config file overrides nothing: the paper's machine
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert main(["plan", "--config", str(empty), "--out", str(out), "--no-plots"]) == EXIT_OK


# --- fuzz ------------------------------------------------------------------------------
HOSTILE = st.one_of(
    st.none(), st.booleans(), st.text(max_size=8),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**30, max_value=10**30),
    st.sampled_from([0, -1, 1e-300, 1e300, -0.0, 1e6, 720, -720]),
    st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=4), st.integers(),
                                                         max_size=2),
)
FIELDS = [f for link in PAPER["links"].values() for f in link]


@st.composite
def malformed_plans(draw):
    d = copy.deepcopy(PAPER)
    d.pop("duration_s", None)
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(["set", "drop", "add", "duration"]))
        link = draw(st.sampled_from(list(d["links"])))
        if action == "set":
            d["links"][link][draw(st.sampled_from(FIELDS))] = draw(HOSTILE)
        elif action == "drop" and d["links"][link]:
            d["links"][link].pop(draw(st.sampled_from(sorted(d["links"][link]))))
        elif action == "add":
            d["links"][link][draw(st.text(min_size=1, max_size=12))] = draw(HOSTILE)
        else:
            d["duration_s"] = draw(HOSTILE)
    if draw(st.integers(0, 4)) == 0:  # now and then, a broken top level
        d[draw(st.sampled_from(["format", "links", "name", "extra"]))] = draw(HOSTILE)
    return d


TABLES = {"site": ["slope_percent", "wheel_friction"], "rope": ["pretension_kN",
          "rope_length_m", "rope_breaking_force_kN"], "crane": ["boom_max_deg",
          "column_max_speed_deg_s"], "anchor": ["species", "anchor_capacity_kN"],
          "requirements": ["rope_safety_factor", "slide_tolerance_mm",
                           "allow_wheel_lift_off"],
          "task": ["plan", "cycle_time_s", "settle_time_s", "cycles", "pause_s"],
          "optimize": ["pretension_min_kN", "time_step_s"], "winch": ["pull_kN"],
          "nonsense": ["x"]}


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return '""'


@st.composite
def malformed_configs(draw):
    lines = []
    if draw(st.booleans()):
        base = draw(st.one_of(st.sampled_from(["paper", "paper-fit", "nope", "../x.toml"]),
                              HOSTILE))
        lines.append(f"base = {_toml_value(base)}")
    for table in draw(st.lists(st.sampled_from(sorted(TABLES)), min_size=1, max_size=3,
                               unique=True)):
        lines.append(f"[{table}]")
        for key in draw(st.lists(st.sampled_from(TABLES[table]), min_size=1, max_size=2,
                                 unique=True)):
            if draw(st.booleans()):
                v = draw(HOSTILE)
            else:
                v = draw(st.floats(min_value=-1e3, max_value=1e3))
            lines.append(f"{key} = {_toml_value(v) if v is not None else chr(34) * 2}")
    if draw(st.integers(0, 9)) == 0:  # now and then, not TOML at all
        lines.append(draw(st.text(max_size=20)))
    return "\n".join(lines) + "\n"


# Examples per fuzz test (400 in CI, a few seconds; FUZZ_EXAMPLES=3000 for a deeper run).
FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 400)), deadline=None,
                derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def _either_ok_or_a_clean_refusal(capsys, args, out):
    t = time.perf_counter()
    rc = main(args)
    elapsed = time.perf_counter() - t
    err = capsys.readouterr().err
    assert rc in (EXIT_OK, EXIT_INPUT), err  # never an internal error
    assert "Traceback" not in err
    assert elapsed < 20.0  # the largest plan allowed (2e6 set-points) writes in seconds
    if rc == EXIT_INPUT:
        assert err.startswith("error: ") and err.count("\n") == 1, err  # one message
        assert not out.exists()


@FUZZ
@given(plan=malformed_plans())
def test_fuzz_plan_files(tmp_path_factory, capsys, plan):
    d = tmp_path_factory.mktemp("fuzz")
    f = d / "plan.json"
    f.write_text(json.dumps(plan))  # NaN and Infinity as JSON writes them
    _either_ok_or_a_clean_refusal(capsys, ["plan", "--plan", str(f), "--out", str(d / "out"),
                                           "--no-plots"], d / "out")


@FUZZ
@given(text=malformed_configs())
def test_fuzz_config_and_site_files(tmp_path_factory, capsys, text):
    d = tmp_path_factory.mktemp("fuzz")
    f = d / "site.toml"
    f.write_text(text)
    _either_ok_or_a_clean_refusal(capsys, ["plan", "--config", str(f), "--out",
                                           str(d / "out"), "--no-plots"], d / "out")


EXTREME = {  # parameter: (low, high) of what the loader accepts, stretched to extremes
    "slope_percent": (0.0, 100.0), "wheel_friction": (0.0, 2.0),
    "pretension_kN": (0.01, 150.0), "rope_length_m": (2.0, 200.0),
    "harvester_mass_kg": (2e3, 8e4), "log_length_m": (0.0, 20.0),
    "anchor_tree_diameter_m": (0.05, 1.5), "soil_stiffness_N_m": (1e4, 1e9),
}


@settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 400)) // 20, deadline=None,
          derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=st.fixed_dictionaries({}, optional={
    k: st.floats(min_value=lo, max_value=hi) for k, (lo, hi) in EXTREME.items()}))
def test_fuzz_extreme_machines_simulate_or_say_why(tmp_path_factory, capsys, values):
    """Admissible but extreme machines and sites: a result, a refusal (exit 2: e.g. a
    step above RK4's bound for a stiff soil), an unsafe verdict, or a numerical failure
    said as such (exit 1), never an internal error."""
    d = tmp_path_factory.mktemp("fuzz")
    f = d / "machine.toml"
    f.write_text('base = "paper-fit"\n' + "".join(f"{k} = {v!r}\n" for k, v in values.items()))
    t = time.perf_counter()
    rc = main(["simulate", "--config", str(f), "--duration", "0.05", "--no-plots", "--out",
               str(d / "out")])
    err = capsys.readouterr().err
    assert time.perf_counter() - t < 60
    assert "internal error" not in err and "Traceback" not in err, err
    assert rc in (0, 1, 2, 3)
    if os.environ.get("FUZZ_REPORT"):
        print(rc, err.strip()[:150], file=open(os.environ["FUZZ_REPORT"], "a"))
    if rc == 1:
        assert err.startswith("numerical failure"), err
    if rc in (1, 2):
        assert not (d / "out").exists()


@pytest.mark.parametrize("kwargs", [{"dt": "0.1"}, {"dt": True}, {"duration": "8"},
                                    {"duration": math.nan}, {"dt": -1e-4}])
def test_the_python_api_refuses_what_the_command_line_refuses(kwargs):
    from anchorsim.model.parameters import ParameterError
    from anchorsim.model.simulation import simulate

    with pytest.raises(ParameterError, match="must be a positive number of seconds"):
        simulate("paper-fit", "idle", **kwargs)


@pytest.mark.parametrize("field,value", [("rope_safety_factor", True),
                                         ("slide_tolerance_mm", "10"),
                                         ("min_wheel_load_kN", math.inf),
                                         ("allow_wheel_lift_off", "yes")])
def test_requirements_refuse_bools_text_and_non_finite_numbers(field, value):
    from anchorsim.model.judge import Requirements

    with pytest.raises(ValueError, match=field):
        Requirements(**{field: value})


def test_an_unwritable_out_is_refused_even_for_root(tmp_path, capsys, monkeypatch):
    """As root the permission test above is skipped: here os.access says no."""
    real = os.access
    locked = tmp_path / "locked"
    locked.mkdir()
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(locked)
                        else real(p, mode))
    out = locked / "run"
    err = _refused(capsys, ["simulate", "--out", str(out)], out, within_s=2.0)
    assert "cannot write" in err


def test_found_by_a_new_user(tmp_path, capsys):
    """A sweep into someone's folder, modes with a negative step, plan printing its table
    before refusing its --out, a negative pause: all refused before any work."""
    foreign = tmp_path / "mydata"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["sweep", "slope_percent", "60:60:10", "--workers", "1", "--no-plots",
                 "--duration", "0.1", "--out", str(foreign)]) == EXIT_INPUT
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    assert "not an anchorsim result" in capsys.readouterr().err
    result = tmp_path / "sim"  # another command's result is not a sweep to resume either
    assert main(["simulate", "--plan", "idle", "--duration", "0.05", "--no-plots", "--out",
                 str(result)]) == EXIT_OK
    capsys.readouterr()
    assert main(["sweep", "slope_percent", "60:60:10", "--workers", "1", "--no-plots",
                 "--duration", "0.1", "--out", str(result)]) == EXIT_INPUT
    assert "not this sweep's" in capsys.readouterr().err
    assert not (result / "sweep.csv").exists()
    before = sorted(p.name for p in result.iterdir())
    assert main(["envelope", "--plan", "idle", "--duration", "0.05", "--no-map", "--out",
                 str(result)]) == EXIT_INPUT  # would have replaced the simulate result
    assert "holds a result of `anchorsim simulate`" in capsys.readouterr().err
    assert sorted(p.name for p in result.iterdir()) == before
    assert main(["simulate", "--plan", "idle", "--duration", "0.05", "--no-plots", "--out",
                 str(result)]) == EXIT_OK  # the same command replaces its own result
    for dt in ("-1", "0"):
        assert main(["modes", "--dt", dt]) == EXIT_INPUT
    capsys.readouterr()
    assert main(["plan", "--out", str(foreign)]) == EXIT_INPUT
    out, err = capsys.readouterr()
    assert out == "" and "not an anchorsim result" in err
    assert main(["simulate", "--cycles", "1", "--pause-s", "-1", "--out",
                 str(tmp_path / "x")]) == EXIT_INPUT
    assert ">= 0" in capsys.readouterr().err


def test_a_pretension_below_the_ropes_weight_is_refused_when_the_rope_cannot_hang_taut(
        tmp_path, capsys):
    """Found by the fuzz: 10 N on a 30 m, 0.85 kg/m rope (250 N of rope) with friction
    that holds the machine: no taut-rope equilibrium exists. That is bad input (exit 2,
    what to give), not a numerical failure; 0.1 kN where the machine slides onto the rope
    (issue 12's case: 30 deg, paper-fit) still works."""
    f = tmp_path / "slack.toml"
    f.write_text('base = "paper-fit"\n[site]\nwheel_friction = 1.171\n[rope]\n'
                 "pretension_kN = 0.01\n")
    out = tmp_path / "out"
    err = _refused(capsys, ["simulate", "--config", str(f), "--duration", "0.05", "--out",
                            str(out)], out)
    assert "below the rope's own weight (0.25 kN)" in err
    assert main(["simulate", "--config", "paper-fit", "--pretension-kN", "0.1", "--duration",
                 "0.05", "--no-plots", "--out", str(out)]) == EXIT_OK
    assert json.loads((out / "summary.json").read_text())["initial_state"][
        "friction_saturated"]  # it slid until the rope held it


def test_a_soil_too_soft_for_the_contact_model_is_refused_saying_why(tmp_path, capsys):
    """Found by the fuzz: 1e4 N/m under a 3.3 t wheel share is metres of sinkage; the
    equilibrium solve failed with 'Newton did not converge' (exit 1)."""
    f = tmp_path / "bog.toml"
    f.write_text('base = "paper-fit"\n[site]\nsoil_stiffness_N_m = 1e4\n')
    out = tmp_path / "out"
    err = _refused(capsys, ["simulate", "--config", str(f), "--duration", "0.05", "--out",
                            str(out)], out)
    assert "would sink about 3.3 m" in err and "too soft" in err
