"""One horizon and one task in every command: simulate, sweep, envelope and the optimiser
judge the same run of a site (its cycles, pause and settling; its [links] moves), and a
command line that contradicts the file is refused, never half honoured."""

import json

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anchorsim.cli import EXIT_INPUT, EXIT_OK, main

SITE = '''base = "paper-fit"
[requirements]
anchor_safety_factor = 2
[task]
plan = "idle"
cycle_time_s = 2.5
settle_time_s = 0.4
cycles = 2
pause_s = 0.1
[links.boom]
start_deg = 10
end_deg = 25
max_speed_deg_s = 20
max_acceleration_deg_s2 = 40
max_braking_deg_s2 = 40
'''
DT = "5e-4"


@pytest.fixture
def site(tmp_path):
    f = tmp_path / "site.toml"
    f.write_text(SITE)
    return f


def test_simulate_sweep_envelope_and_the_optimiser_judge_the_same_run(site, tmp_path,
                                                                      monkeypatch):
    from anchorsim import envelope
    from anchorsim.optimize import load_site
    from anchorsim.optimize.nlp import site_horizon

    sim = tmp_path / "sim"
    assert main(["simulate", "--config", str(site), "--dt", DT, "--no-plots",
                 "--out", str(sim)]) in (EXIT_OK,)
    summary = json.loads((sim / "summary.json").read_text())
    duration = 2 * 2 * (2.5 + 0.1) + 0.4  # 2 cycles there and back, then the settling
    ran = summary["provenance"]["inputs"]["duration_s"]  # then on until it rests
    assert duration - 1e-9 <= ran <= duration + 30.0 - 0.4 + 1e-9
    assert summary["rest"]["at_rest"] or summary["verdict"]["failed"][0] == "still moving"
    assert len(summary["cycles"]) == 2
    moved = summary["provenance"]["inputs"]["plan"]["links"]["boom"]
    assert (moved["start_deg"], moved["end_deg"]) == pytest.approx((10, 25))  # [links] win

    slope = f"{load_site(site).params['slope_percent']!r}"
    sw = tmp_path / "sweep"
    assert main(["sweep", "slope_percent", slope, "--config", str(site), "--dt", DT,
                 "--workers", "1", "--no-plots", "--out", str(sw)]) == EXIT_OK
    row = pd.read_csv(sw / "sweep.csv").to_dict("records")[0]
    assert row["anchor_safety_factor_min"] == pytest.approx(
        summary["anchor_safety_factor"]["min"], rel=1e-5)  # csv keeps 6 digits
    assert row["ground_slip_mm"] == pytest.approx(summary["ground_slip_mm"], rel=1e-5)
    assert bool(row["safe"]) == summary["verdict"]["safe"]
    assert row["failed"] == "+".join(summary["verdict"]["failed"])

    monkeypatch.setattr(envelope, "max_safe_slope", lambda *a, **k: envelope.SlopeLimit(
        (), float("nan"), (), 0, 0.5, 5.0))
    env = tmp_path / "env"
    assert main(["envelope", "--config", str(site), "--dt", DT, "--no-map", "--no-plots",
                 "--out", str(env)]) == EXIT_OK
    rec = json.loads((env / "envelope.json").read_text())
    assert rec["verdict"] == summary["verdict"]

    assert site_horizon(load_site(site)).duration == pytest.approx(duration)


def test_the_optimisers_parked_pose_is_the_simulated_one(site):
    import numpy as np

    from anchorsim.config import load_run_config
    from anchorsim.model.simulation import parked_inputs
    from anchorsim.optimize import load_site
    from anchorsim.optimize.nlp import site_evaluator

    ev = site_evaluator(load_site(site))
    u0 = parked_inputs(load_run_config(str(site)).plan)
    np.testing.assert_allclose(ev.u0, u0)
    assert u0[1] == pytest.approx(np.radians(10))  # the boom parked at the links' start


@pytest.mark.parametrize("change,args,needle", [
    # a cycle ending before the plan's moves (the boom needs 2.25 s): refused
    ("cycle_time_s = 2.5", "cycle_time_s = 0.5", "ends before the moves"),
    ("cycles = 2\npause_s = 0.1\n", "", None),  # control: one operation, no pause: runs
    ("cycles = 2\n", "", "pause_s = 0.1 s: a pause after each leg"),
])
def test_a_task_that_contradicts_itself_is_refused(site, tmp_path, capsys, change, args,
                                                   needle):
    site.write_text(SITE.replace(change, args))
    for cmd in (["simulate", "--dt", DT, "--no-plots"], ["optimize", "--no-plots",
                                                          "--pretension-only"]):
        out = tmp_path / cmd[0]
        if needle is None:
            if cmd[0] == "optimize":
                continue
            assert main([*cmd, "--config", str(site), "--out", str(out)]) == EXIT_OK
            continue
        assert main([*cmd, "--config", str(site), "--out", str(out)]) == EXIT_INPUT
        err = capsys.readouterr().err
        assert needle in err and not out.exists()


@pytest.mark.parametrize("args,needle", [
    (["--duration", "3"], "[task] cycles = 2"),
    (["--duration", "3", "--cycles", "1"], "not both"),
])
def test_the_command_line_never_drops_the_files_cycles(site, tmp_path, capsys, args,
                                                       needle):
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(site), "--dt", DT, "--no-plots", *args,
                 "--out", str(out)]) == EXIT_INPUT
    assert needle in capsys.readouterr().err and not out.exists()


def test_a_pause_without_cycles_is_refused_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "--pause-s", "1", "--out", str(out)]) == EXIT_INPUT
    assert "go with cycles" in capsys.readouterr().err


def test_links_starting_together_are_accepted_and_a_rule_with_two_anchors_refused(tmp_path):
    from anchorsim.model.parameters import ParameterError
    from anchorsim.optimize import load_site

    f = tmp_path / "site.toml"
    together = ('[[task.rule]]\nlink = "column"\nstarts_after_start_of = "boom"\n'
                '[[task.rule]]\nlink = "boom"\nstarts_after_start_of = "column"\n')
    f.write_text(together)
    assert len(load_site(f).rules) == 2
    f.write_text(together.replace('"boom"\n[[', '"boom"\ndelay_s = 0.5\n[['))
    with pytest.raises(ParameterError, match="loop"):
        load_site(f)
    f.write_text('[[task.rule]]\nlink = "column"\nstarts_after_start_of = "boom"\n'
                 'starts_after_end_of = "telescope"\n')
    with pytest.raises(ParameterError, match="one of 'starts_after_end_of'"):
        load_site(f)


@settings(max_examples=3, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cycles=st.sampled_from([None, 1, 2]), settle=st.sampled_from([0.0, 0.3]),
       pause=st.sampled_from([0.0, 0.2]), slope=st.sampled_from([40.0, 70.0]))
def test_fuzz_simulate_and_sweep_agree_on_any_task(tmp_path_factory, cycles, settle, pause,
                                                   slope):
    """Any task a site may write (cycles or not, settling, pause, slope): the sweep's row
    and simulate's summary are the same run (duration, figures, verdict), and the
    optimiser's horizon is as long."""
    from anchorsim.optimize import load_site
    from anchorsim.optimize.nlp import site_horizon

    folder = tmp_path_factory.mktemp("pair")
    task = SITE.replace("cycles = 2\n", f"cycles = {cycles}\n" if cycles else "").replace(
        "pause_s = 0.1\n", f"pause_s = {pause}\n" if cycles else "").replace(
        "settle_time_s = 0.4", f"settle_time_s = {settle}").replace(
        "[task]", f"[site]\nslope_percent = {slope}\n[task]")
    f = folder / "site.toml"
    f.write_text(task)
    sim = folder / "sim"
    assert main(["simulate", "--config", str(f), "--dt", "1e-3", "--no-plots",
                 "--out", str(sim)]) == EXIT_OK
    summary = json.loads((sim / "summary.json").read_text())
    legs = 1 if cycles is None else 2 * cycles
    duration = legs * (2.5 + (pause if cycles else 0.0)) + settle
    ran = summary["provenance"]["inputs"]["duration_s"]  # then on until it rests
    assert duration - 1e-9 <= ran <= duration + 30.0 - settle + 1e-9
    # The optimiser's NLP runs the least horizon; its check waits for rest as simulate does.
    assert site_horizon(load_site(f)).duration == pytest.approx(duration)
    assert load_site(f).horizon.settle_max_s == 30.0
    sw = folder / "sweep"
    assert main(["sweep", "slope_percent", str(slope), "--config", str(f), "--dt", "1e-3",
                 "--workers", "1", "--no-plots", "--out", str(sw)]) == EXIT_OK
    row = pd.read_csv(sw / "sweep.csv").to_dict("records")[0]
    assert row["rope_tension_max_kN"] == pytest.approx(summary["rope_tension_kN"]["max"],
                                                       rel=1e-5)
    assert row["ground_slip_mm"] == pytest.approx(summary["ground_slip_mm"], rel=1e-5,
                                                  abs=1e-6)
    assert bool(row["safe"]) == summary["verdict"]["safe"]


@pytest.mark.parametrize("config", ["paper-fit", "file without a task"])
def test_without_a_task_every_command_judges_the_plan_and_the_default_settling(tmp_path,
                                                                              config):
    """A built-in set or a file without [task]: simulate, sweep and envelope judge the
    plan's duration and the default settling time after it, as the optimiser does."""
    from anchorsim.config import command_horizon, load_run_config
    from anchorsim.model.horizon import DEFAULT_SETTLE_S
    from anchorsim.optimize import load_site
    from anchorsim.optimize.nlp import site_horizon
    from anchorsim.trajectories import load_plan

    if config != "paper-fit":
        f = tmp_path / "machine.toml"
        f.write_text('base = "paper-fit"\n[site]\nslope_percent = 60\n')
        config, site = str(f), load_site(f)
    else:
        site = load_site(None, base=config)
    run = load_run_config(config)
    h = command_horizon(run, plan=load_plan("paper"))
    assert h.duration_s(load_plan("paper")) == pytest.approx(8.5 + DEFAULT_SETTLE_S)
    assert site_horizon(site).duration == pytest.approx(h.duration_s(load_plan("paper")))
    # --duration replaces it: one operation that long, no settling added
    assert command_horizon(run, duration=3.0).duration_s(load_plan("paper")) == 3.0
