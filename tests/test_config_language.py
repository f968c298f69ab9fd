"""One config language: a site file is a config file plus the task and its requirements."""

import json
from pathlib import Path

import pytest

from anchorsim.cli import EXIT_OK, main
from anchorsim.model.parameters import ParameterError, load_parameters
from anchorsim.optimize import load_site

EXAMPLES = Path(__file__).parent.parent / "examples"


def test_a_site_file_is_a_config_file():
    site = load_site(EXAMPLES / "site.toml")
    params = load_parameters(EXAMPLES / "site.toml")
    assert dict(params.values) == dict(site.params.values)
    assert params["rope_breaking_force_kN"] == 160 and params["pretension_kN"] == 15
    # [anchor] species: the species' root plate, the capacity from the tree
    assert params["anchor_c_reg_N_m_kg"] == 136 and params["anchor_capacity_kN"] == 0
    assert site.requirements.min_wheel_load_kN == 0.5
    assert site.pretension_range_kN == (5, 40)


def test_base_may_be_a_file_and_loops_are_refused(tmp_path):
    (tmp_path / "machine.toml").write_text('base = "paper-fit"\n[harvester]\n'
                                           'harvester_mass_kg = 24000\n')
    (tmp_path / "site.toml").write_text('base = "machine.toml"\n[site]\nslope_percent = 70\n')
    p = load_parameters(tmp_path / "site.toml")
    assert p["harvester_mass_kg"] == 24000 and p["slope_percent"] == 70
    assert p["wheel_friction"] == load_parameters("paper-fit")["wheel_friction"]
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ParameterError, match="loop"):
        load_parameters(tmp_path / "a.toml")


def test_simulate_runs_a_site_file_with_its_plan_and_requirements(tmp_path):
    site = tmp_path / "site.toml"
    site.write_text('base = "paper-fit"\n[requirements]\nrope_safety_factor = 50\n'
                    '[task]\nplan = "idle"\ncycle_time_s = 0.5\nsettle_time_s = 0.1\n')
    out = tmp_path / "sim"
    assert main(["simulate", "--config", str(site), "--no-plots", "--out", str(out)]) == EXIT_OK
    s = json.loads((out / "summary.json").read_text())
    assert s["provenance"]["inputs"]["plan"]["name"] == "idle"
    assert s["provenance"]["inputs"]["duration_s"] == pytest.approx(0.6)
    assert s["verdict"]["requirements"]["rope_safety_factor"] == 50
    assert "rope" in s["verdict"]["failed"]
    # an option given on the command line wins over the file
    assert main(["simulate", "--config", str(site), "--required-rope-factor", "2",
                 "--no-plots", "--out", str(tmp_path / "sim2")]) == EXIT_OK
    s2 = json.loads((tmp_path / "sim2" / "summary.json").read_text())
    assert s2["verdict"]["requirements"]["rope_safety_factor"] == 2


def test_optimize_takes_the_requirement_options_over_the_site_files(tmp_path):
    """An option given on the command line is what the optimiser judges by (statics alone
    decide this one, no NLP: the record says which requirement it was held to)."""
    out = tmp_path / "opt"
    assert main(["optimize", "--config", "paper", "--required-anchor-factor", "5",
                 "--no-plots", "--out", str(out)]) == 3
    rec = json.loads((out / "optimum.json").read_text())
    assert rec["required_anchor_safety_factor"] == 5


def test_the_optimisers_step_is_settable_and_checked_against_rk4s_bound(tmp_path):
    from anchorsim.model.simulation import UnstableStepError
    from anchorsim.optimize.nlp import site_evaluator

    p = tmp_path / "site.toml"
    p.write_text('base = "paper-fit"\n[optimize]\ntime_step_s = 2.5e-4\n')
    assert site_evaluator(load_site(p)).dt == 2.5e-4
    p.write_text('base = "paper-fit"\n[optimize]\ntime_step_s = 0.01\n')
    with pytest.raises(UnstableStepError, match=r"\[optimize\] time_step_s"):
        site_evaluator(load_site(p))


def test_a_config_file_is_read_once_per_content_and_its_task_sets_the_run(tmp_path):
    from anchorsim.config import load_run_config
    from anchorsim.model import parameters

    f = tmp_path / "site.toml"
    f.write_text('base = "paper-fit"\n[task]\ncycle_time_s = 9.5\nsettle_time_s = 1.5\n'
                 '[requirements]\nrope_safety_factor = 3\n')
    before = parameters._parsed.cache_info().misses
    run = load_run_config(f)
    load_run_config(f)
    assert parameters._parsed.cache_info().misses == before + 1
    assert run.duration_s == pytest.approx(11.0)
    assert run.requirements.rope_safety_factor == 3 and run.params.name == "site"
    f.write_text('base = "paper-fit"\n')  # new content: read again; no task, no horizon
    run = load_run_config(f)
    assert parameters._parsed.cache_info().misses == before + 2
    # no task: the plan's duration and the default settling, as the optimiser judges it
    assert run.duration_s == pytest.approx(8.5 + 2.0) and run.plan == "paper"
    assert run.requirements.rope_safety_factor == 2.0
