"""A file's meaning does not depend on how it is reached or named: the site tables
([requirements], [task], [optimize], [links]) of every file a config builds on through
``base`` count, key by key, the nearer file winning; a config is a config whatever its
name ends in."""

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anchorsim.cli import EXIT_UNSAFE, main
from anchorsim.config import load_run_config
from anchorsim.model.parameters import ParameterError
from anchorsim.optimize import load_site

STRICT_PARENT = ('base = "paper"\n[requirements]\nrope_safety_factor = 20\n'
                 'anchor_safety_factor = 5\n[task]\nplan = "idle"\ncycle_time_s = 0.3\n'
                 'settle_time_s = 0.2\n')
NAMES = ["parent.toml", "PARENT.TOML", "parent_noext", "parent.toml.bak", "ünï cödé.cfg"]


@pytest.mark.parametrize("name", NAMES)
def test_a_parents_tables_reach_the_child_whatever_the_files_are_called(tmp_path, name):
    (tmp_path / name).write_text(STRICT_PARENT)
    child = tmp_path / "child.toml"
    child.write_text(f'base = "{name}"\n[site]\nslope_percent = 40\n')
    for config in (child, tmp_path / name):  # reached through base, or named directly
        run = load_run_config(str(config))
        assert run.requirements.rope_safety_factor == 20
        assert run.requirements.anchor_safety_factor == 5
        assert run.plan.name == "idle" and run.duration_s == pytest.approx(0.5)
    assert load_run_config(str(child)).params["slope_percent"] == 40


def test_a_child_of_an_unsafe_parent_is_judged_unsafe(tmp_path, capsys):
    """The case found: the child was judged SAFE (exit 0) with the defaults."""
    (tmp_path / "parent_noext").write_text(STRICT_PARENT)
    child = tmp_path / "child.toml"
    child.write_text('base = "parent_noext"\n')
    out = tmp_path / "out"
    rc = main(["simulate", "--config", str(child), "--dt", "5e-4", "--no-plots",
               "--fail-unsafe", "--out", str(out)])
    assert rc == EXIT_UNSAFE, capsys.readouterr().err
    verdict = json.loads((out / "summary.json").read_text())["verdict"]
    assert verdict["requirements"]["rope_safety_factor"] == 20
    assert "rope" in verdict["failed"] and "anchor" in verdict["failed"]


def test_a_plan_file_is_relative_to_the_file_that_names_it(tmp_path):
    from anchorsim.trajectories import dumps_plan, load_plan

    (tmp_path / "machine").mkdir()
    (tmp_path / "machine" / "slow.json").write_text(dumps_plan(load_plan("idle")))
    (tmp_path / "machine" / "base.toml").write_text('[task]\nplan = "slow.json"\n')
    (tmp_path / "site.toml").write_text('base = "machine/base.toml"\n')
    assert load_site(tmp_path / "site.toml").baseline.name == load_plan("idle").name


def test_the_child_wins_key_by_key_and_link_by_link(tmp_path):
    (tmp_path / "a.toml").write_text(
        '[requirements]\nrope_safety_factor = 3\nslide_tolerance_mm = 20\n'
        '[links.boom]\nmax_speed_deg_s = 30\n[links.column]\nmax_speed_deg_s = 41\n'
        '[optimize]\npretension_min_kN = 4\npretension_max_kN = 30\n')
    (tmp_path / "b.toml").write_text(
        'base = "a.toml"\n[requirements]\nslide_tolerance_mm = 15\n'
        '[links.boom]\nmax_speed_deg_s = 25\n[optimize]\npretension_max_kN = 35\n')
    site = load_site(tmp_path / "b.toml")
    assert site.requirements.rope_safety_factor == 3
    assert site.requirements.slide_tolerance_mm == 15
    assert site.pretension_range_kN == (4, 35)
    import math
    assert site.links["boom"].max_speed == pytest.approx(math.radians(25))
    assert site.links["column"].max_speed == pytest.approx(math.radians(41))


@pytest.mark.parametrize("text,needle", [
    ("task = 5\n", "[task] must be a table"),
    ("requirements = 3\n", "[requirements] must be a table"),
    ("links = 5\n", "[links] must be a table"),
    ("optimize = \"x\"\n", "[optimize] must be a table"),
    ("[links]\ncolumn = 5\n", "[links.column] must be a table"),
    ("[task]\nrule = [1, 2]\n", "[[task.rule]] #1 must be a table"),
    ("[task]\nrule = \"column after boom\"\n", "array of tables"),
])
def test_a_table_given_as_a_value_is_refused_by_name(tmp_path, capsys, text, needle):
    f = tmp_path / "site.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as exc:
        load_run_config(str(f))
    assert needle in str(exc.value)
    # reached through base: the same refusal, naming the parent
    (tmp_path / "child.toml").write_text('base = "site.toml"\n')
    with pytest.raises(ParameterError, match=r"site\.toml"):
        load_run_config(str(tmp_path / "child.toml"))


REQUIREMENT_VALUES = {"rope_safety_factor": st.sampled_from([1.5, 2.0, 3.0, 20.0]),
                      "anchor_safety_factor": st.sampled_from([1.2, 2.0, 5.0]),
                      "slide_tolerance_mm": st.sampled_from([0.0, 5.0, 10.0, 40.0]),
                      "min_wheel_load_kN": st.sampled_from([0.0, 0.5, 2.0])}
TASK_VALUES = {"settle_time_s": st.sampled_from([0.0, 0.5, 2.0]),
               "cycle_time_s": st.sampled_from([9.0, 10.0, 12.0])}
level = st.fixed_dictionaries({}, optional={
    "requirements": st.fixed_dictionaries({}, optional=REQUIREMENT_VALUES),
    "task": st.fixed_dictionaries({}, optional=TASK_VALUES),
    "name": st.sampled_from(NAMES[1:]),
})


def _toml(tables):
    lines = []
    for table, values in tables.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {v!r}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(levels=st.lists(level, min_size=1, max_size=4))
def test_fuzz_every_levels_tables_survive(tmp_path_factory, levels):
    """A chain of 1-4 files (the first the nearest), each writing some keys: the run reads
    the nearest file's value of every key, from whichever level wrote it."""
    folder = tmp_path_factory.mktemp("chain")
    names = [f"{i}-{lv.get('name', 'level.toml')}" for i, lv in enumerate(levels)]
    for i, lv in enumerate(levels):
        base = f'base = "{names[i + 1]}"\n' if i + 1 < len(levels) else 'base = "paper"\n'
        tables = {k: lv[k] for k in ("requirements", "task") if lv.get(k)}
        (folder / names[i]).write_text(base + _toml(tables))
    expected = {"requirements": {}, "task": {}}
    for lv in reversed(levels):
        for t in expected:
            expected[t].update(lv.get(t, {}))
    run = load_run_config(str(folder / names[0]))
    for k, v in expected["requirements"].items():
        assert getattr(run.requirements, k) == v, (k, names)
    if expected["task"]:
        t = expected["task"]
        assert run.duration_s == pytest.approx(t.get("cycle_time_s", 8.5)
                                               + t.get("settle_time_s", 2.0))
    else:  # no task: the plan and the default settling, as the optimiser judges it
        assert run.duration_s == pytest.approx(8.5 + 2.0)
