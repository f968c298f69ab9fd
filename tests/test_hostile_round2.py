"""The second round of hostile but realistic use (issue 20): each case failed before;
a user's mistake is exit 2 naming it (or it works), never an internal error, a made-up
point or a verdict for a machine that cannot exist."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from anchorsim.cli import EXIT_INPUT, EXIT_OK, main
from anchorsim.model.parameters import ParameterError, load_parameters
from anchorsim.model.topology import topology_of

# The topology paper-fit builds (its wide tyres).
FIT = topology_of(load_parameters("paper-fit"))

QUICK = ["--plan", "idle", "--duration", "0.1", "--dt", "5e-4", "--no-plots"]


def _refused(capsys, args, needle):
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == EXIT_INPUT, err
    assert err.startswith("error: ") or "Error:" in err
    assert "internal error" not in err and "Traceback" not in err
    assert needle in err, err
    return err


# --- winch settings the machine cannot have
def test_a_locked_winch_is_not_pre_tensioned_above_what_it_pulls(tmp_path, capsys):
    f = tmp_path / "site.toml"
    f.write_text('base = "paper-fit"\n[winch]\nwinch_rated_pull_kN = 12\n'
                 '[rope]\npretension_kN = 10\n')
    from anchorsim.optimize import load_site

    assert load_site(f).pretension_range_kN[1] == 12  # the search stays within the pull
    f.write_text('base = "paper-fit"\n[winch]\nwinch_rated_pull_kN = 12\n'
                 '[rope]\npretension_kN = 23.7\n')
    _refused(capsys, ["simulate", "--config", str(f), *QUICK, "--out", str(tmp_path / "o")],
             "above what the winch pulls")
    f.write_text('base = "paper-fit"\n[winch]\nwinch_rated_pull_kN = 12\n'
                 '[optimize]\npretension_max_kN = 30\n')
    _refused(capsys, ["optimize", "--config", str(f), "--out", str(tmp_path / "o")],
             "pretension_max_kN = 30 kN")


def test_limits_are_compared_beyond_rounding():
    p = load_parameters("paper-fit").replace(winch_rated_pull_kN=42.3, winch_deadband_kN=2.2)
    assert p.replace(winch_mode="constant-pull", pretension_kN=40.1)["pretension_kN"] == 40.1


# --- crashes that were internal errors
@pytest.mark.parametrize("args,needle", [
    (["simulate", "--duration", "1e305"], "steps"),
    (["simulate", "--dt", "1e-320"], "steps"),
    (["simulate", "--cycles", "1", "--pause-s", "1e305"], "steps"),
    (["sweep", "slope_percent", "40:60:1e-320"], "more than"),
    (["sweep", "slope_percent", "150:200:10"], "outside the admissible range"),
    (["envelope", "--slopes", "90:150:20"], "outside the admissible range"),
    (["sweep", "--worker", "2", "slope_percent", "40"], "No such option: --worker"),
])
def test_overflow_and_out_of_range_are_refused_before_the_work(tmp_path, capsys, args,
                                                               needle):
    out = tmp_path / "o"
    t = time.perf_counter()
    rc = main([*args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == EXIT_INPUT and needle in err and "internal error" not in err, err
    assert time.perf_counter() - t < 30 and not out.exists()


def test_a_negative_axis_start_is_an_axis_not_an_option(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "axle_3_x_m", "-1.6:-1.5:0.1", "--plan", "idle", "--duration",
                 "0.1", "--dt", "5e-4", "--workers", "1", "--no-plots",
                 "--out", str(out)]) == EXIT_OK, capsys.readouterr().err
    t = pd.read_csv(out / "sweep.csv")
    assert list(t["axle_3_x_m"]) == [-1.6, -1.5]


def test_numpy_scalars_a_mapping_and_plan_none_work_through_the_api():
    from anchorsim import api

    ref = api.simulate("paper-fit", "idle", dt=5e-4, duration=0.05)
    res = api.simulate({"base": "paper-fit"}, "idle",
                       dt=np.float32(5e-4), duration=np.float64(0.05))
    np.testing.assert_allclose(res.rope_tension, ref.rope_tension, rtol=1e-6)
    assert api.simulate("paper-fit", None, dt=1e-3, duration=np.float32(0.01)).plan.name \
        == "paper"


@pytest.mark.parametrize("config", [5, ["paper"], object()])
def test_a_config_of_the_wrong_type_is_refused_by_name(config):
    from anchorsim import api

    with pytest.raises(ParameterError, match="a config is a built-in set's name"):
        api.simulate(config)


def test_a_plan_of_the_wrong_type_is_refused_by_name():
    from anchorsim import api
    from anchorsim.trajectories import PlanError

    with pytest.raises(PlanError, match="a plan is a built-in plan's name"):
        api.simulate("paper", 42)


# --- strict JSON, words for no knee
def test_no_knee_is_said_in_words_and_json_stays_strict(tmp_path, capsys):
    out = tmp_path / "sw"
    # a pre-tension the wheels alone never need on the model's slopes at this friction
    assert main(["sweep", "slope_percent", "50", "--config", "paper-fit", "--plan", "idle",
                 "--duration", "0.05", "--dt", "5e-4", "--workers", "1", "--no-plots",
                 "--out", str(out)]) == EXIT_OK
    f = tmp_path / "strong.toml"
    f.write_text('base = "paper-fit"\n[site]\nwheel_friction = 2.0\n[rope]\n'
                 'pretension_kN = 60\n')
    out2 = tmp_path / "sw2"
    assert main(["sweep", "slope_percent", "50", "--config", str(f), "--plan", "idle",
                 "--duration", "0.05", "--dt", "5e-4", "--workers", "1", "--no-plots",
                 "--out", str(out2)]) == EXIT_OK
    text = capsys.readouterr().out
    for name in ("knee.json", "sweep.json"):
        raw = (out2 / name).read_text()
        json.loads(raw, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
        assert "Infinity" not in raw and "NaN" not in raw
    knee = json.loads((out2 / "knee.json").read_text())[0]
    assert knee["knee_slope_percent"] is None and "no knee up to 100 %" in knee["knee"]
    assert "inf %" not in text and "no knee up to 100 %" in text


# --- a hand-edited sweep.csv
def _idle_sweep(folder, name, spec, duration):
    """A short sweep of the parked machine into ``folder``, to run (and resume) again."""
    from anchorsim import sweeps as sw
    from anchorsim.trajectories import load_plan

    axes = [sw.parse_axis(name, spec)]
    params, plan = load_parameters("paper-fit"), load_plan("idle")
    return lambda: sw.run_sweep(axes, params, plan, out_dir=folder, duration=duration,
                                dt=5e-4, workers=1, plots=False)


def test_a_hand_edited_table_keeps_no_duplicate_or_off_grid_row(tmp_path, monkeypatch):
    run = _idle_sweep(tmp_path, "slope_percent", "40:60:10", 0.05)

    first = run()
    csv = tmp_path / "sweep.csv"
    t = pd.read_csv(csv)
    made_up = t.iloc[[0]].assign(slope_percent=45.0, rope_tension_max_kN=999.0)
    bad = t.iloc[[1]].astype({"rope_tension_max_kN": object}).assign(
        rope_tension_max_kN="abc")
    edited = pd.concat([t, t.iloc[[0]], made_up, bad])
    edited.to_csv(csv, index=False)
    again = run()
    assert list(again.table["slope_percent"]) == [40.0, 50.0, 60.0]
    assert again.table["rope_tension_max_kN"].max() < 999
    pd.testing.assert_series_equal(again.table["rope_tension_max_kN"],
                                   first.table["rope_tension_max_kN"], rtol=1e-5)
    assert pd.api.types.is_float_dtype(again.table["rope_tension_max_kN"])


# --- the optimiser's memory
def test_the_optimiser_refuses_a_horizon_that_would_not_fit_in_memory(tmp_path, capsys,
                                                                    monkeypatch):
    f = tmp_path / "site.toml"
    f.write_text('base = "paper-fit"\n[task]\nplan = "idle"\ncycle_time_s = 1\n'
                 'cycles = 400\n')
    monkeypatch.setenv("ANCHORSIM_MEMORY_GB", "4")
    t = time.perf_counter()
    err = _refused(capsys, ["optimize", "--config", str(f), "--no-plots", "--out",
                            str(tmp_path / "o")], "GiB in memory")
    assert "cycles" in err and time.perf_counter() - t < 60


def test_the_optimisers_memory_estimate_covers_what_it_takes(monkeypatch):
    """The estimate holds above what the optimiser's runs really take (tracemalloc over a
    forward run and its gradients), so the refusal above is not a guess."""
    import tracemalloc

    from anchorsim.model.simulation import compiled_integrator
    from anchorsim.optimize import load_site
    from anchorsim.optimize.evaluate import Candidate, evaluator_bytes
    from anchorsim.optimize.nlp import site_evaluator

    site = load_site(None, base="paper-fit")
    ev = site_evaluator(site)
    timing = {n: (m.start_time, m.max_speed, m.max_acceleration, m.max_braking)
              for n, m in site.baseline.links.items()}
    cand = Candidate(site.params["pretension_kN"], timing)
    tracemalloc.start()
    run = ev.run(cand)
    ev.gradients(cand, run)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    estimate = evaluator_bytes(ev.n, compiled_integrator(True, FIT)[1])
    # a run and its gradients; the optimiser also keeps the best of the other start
    assert peak < estimate < 3 * peak, (peak / 2**20, estimate / 2**20)


# --- Ctrl-C in a Dask sweep
@pytest.mark.slow
def test_ctrl_c_in_a_parallel_sweep_says_one_line_and_resumes(tmp_path):
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "anchorsim", "sweep", "slope_percent", "40:80:2",
           "--duration", "10", "--workers", "2", "--no-plots", "--out", str(out)]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                         start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline:
        csv = out / "sweep.csv"
        if csv.exists() and len(csv.read_text().splitlines()) >= 3:
            break
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    err = p.communicate(timeout=60)[1]
    assert p.returncode == 130
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0], err
    done = len(pd.read_csv(out / "sweep.csv"))
    assert 0 < done < 21 and math.isfinite(done)


# --- found by the review of the change
def test_links_without_a_task_table_are_the_task_in_every_command(tmp_path):
    from anchorsim.config import load_run_config
    from anchorsim.optimize import load_site

    f = tmp_path / "lk.toml"
    f.write_text('base = "paper-fit"\n[links.boom]\nstart_deg = 30\nend_deg = 30\n')
    run, site = load_run_config(str(f)), load_site(f)
    assert run.plan.links["boom"].start == pytest.approx(math.radians(30))
    assert run.plan == site.baseline and run.horizon == site.horizon
    f.write_text('base = "paper-fit"\n[task]\n')  # an empty [task] is a task: its defaults
    assert load_run_config(str(f)).duration_s == pytest.approx(8.5 + 2.0)


def test_a_base_file_named_like_a_built_in_set_is_the_file(tmp_path, monkeypatch):
    from anchorsim.config import load_run_config

    (tmp_path / "paper").write_text('base = "paper-fit"\n[site]\nslope_percent = 80\n'
                                    '[requirements]\nanchor_safety_factor = 5\n')
    (tmp_path / "child.toml").write_text('base = "./paper"\n')
    for cwd in (tmp_path, tmp_path.parent):
        monkeypatch.chdir(cwd)
        run = load_run_config(str(tmp_path / "child.toml"))
        assert run.params["slope_percent"] == 80 and run.requirements.anchor_safety_factor == 5


def test_a_deep_or_strange_base_is_refused_by_name(tmp_path):
    from anchorsim.config import load_run_config

    (tmp_path / "f0.toml").write_text('base = "paper-fit"\n')
    for i in range(1, 80):
        (tmp_path / f"f{i}.toml").write_text(f'base = "f{i - 1}.toml"\n')
    assert load_run_config(str(tmp_path / "f40.toml")).params.name == "f40"
    with pytest.raises(ParameterError, match="build on each other"):
        load_run_config(str(tmp_path / "f79.toml"))
    (tmp_path / "z.toml").write_text('base = "/dev/zero"\n')
    with pytest.raises(ParameterError, match="not a regular file"):
        load_run_config(str(tmp_path / "z.toml"))


def test_a_plan_longer_than_the_files_cycle_is_refused_in_every_command(tmp_path, capsys):
    f = tmp_path / "o.toml"
    f.write_text('[task]\nplan = "idle"\ncycle_time_s = 0.6\nsettle_time_s = 0.3\n')
    for cmd in (["simulate"], ["sweep", "slope_percent", "50", "--workers", "1"]):
        _refused(capsys, [*cmd, "--config", str(f), "--plan", "paper", "--no-plots",
                          "--out", str(tmp_path / "o")], "ends before the moves")


def test_the_users_own_hidden_folders_beside_out_are_never_touched(tmp_path):
    from anchorsim.output import atomic_output_dir

    mine = [tmp_path / ".res.old-backup", tmp_path / ".res.tmp-mine"]
    past = time.time() - 7200
    for d in mine:
        d.mkdir()
        (d / "data.txt").write_text("precious")
        os.utime(d, (past, past))
    with atomic_output_dir(tmp_path / "res") as tmp:
        (tmp / "summary.json").write_text("{}")
    assert all((d / "data.txt").read_text() == "precious" for d in mine)


def test_one_writer_per_folder_through_a_link_too(tmp_path, capsys):
    from anchorsim.output import claim_output_dir

    (tmp_path / "S").mkdir()
    (tmp_path / "L").symlink_to(tmp_path / "S")
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom anchorsim.output import "
         "claim_output_dir\nwith claim_output_dir(sys.argv[1]):\n    print('holding', "
         "flush=True)\n    time.sleep(30)\n", str(tmp_path / "S")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "holding"
        with pytest.raises(Exception, match="another anchorsim run is writing"), \
                claim_output_dir(tmp_path / "L"):
            pass
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("name", ["a" * 256, "é" * 200])
def test_an_out_name_too_long_for_the_system_is_refused_by_name(tmp_path, capsys, name):
    _refused(capsys, ["simulate", *QUICK, "--out", str(tmp_path / name)], "255 bytes")


def test_a_csv_rate_that_overflows_keeps_the_first_and_last_rows(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", *QUICK, "--csv-rate", "1e-320", "--out", str(out)]) == EXIT_OK
    assert list(pd.read_csv(out / "timeseries.csv")["time_s"]) == [0.0, 0.1]


@pytest.mark.parametrize("cmd", [["sweep", "slope_percent", "50", "--workers", "1"],
                                 ["envelope", "--slopes", "50:50:5", "--no-map"]])
@pytest.mark.parametrize("bad", [["--duration", "1e305"], ["--dt", "1e-320"]])
def test_a_sweep_or_envelope_over_an_impossible_horizon_is_bad_input(tmp_path, capsys, cmd,
                                                                     bad):
    _refused(capsys, [*cmd, "--plan", "idle", *bad, "--no-plots", "--out",
                      str(tmp_path / "o")], "steps")


def test_a_torn_quoted_last_row_or_an_extra_cell_is_recomputed(tmp_path):
    run = _idle_sweep(tmp_path, "pretension_kN", "80:90:5", 0.01)  # 90 kN: above the rated pull

    first = run()
    csv = tmp_path / "sweep.csv"
    lines = csv.read_text().splitlines()
    lines[1] += ",extra"
    quoted = next(i for i, line in enumerate(lines) if '"' in line)
    lines[quoted] = lines[quoted][: lines[quoted].index('"') + 12]  # torn in the quote
    csv.write_text("\n".join(lines))
    again = run()
    pd.testing.assert_frame_equal(again.table.drop(columns="elapsed_s"),
                                  first.table.drop(columns="elapsed_s"))


def test_the_python_api_reads_a_files_task_and_a_mappings_tables(tmp_path):
    from anchorsim import api

    f = tmp_path / "o.toml"
    f.write_text('base = "paper-fit"\n[task]\nplan = "idle"\ncycle_time_s = 0.3\n'
                 'settle_time_s = 0.2\n')
    res = api.simulate(str(f), dt=5e-4)
    assert res.plan.name == "idle" and res.time[-1] == pytest.approx(0.5)
    with pytest.raises(ParameterError, match=r"\[task\] must be a table"):
        api.simulate({"base": "paper-fit", "task": 5})
    with pytest.raises(ParameterError, match="keys are names"):
        api.simulate({1: 2})
    with pytest.raises(ParameterError, match="not a finite number"):
        api.simulate("paper-fit", "idle", slope_percent=10**400)
    (tmp_path / "c.toml").write_text(f.read_text() + "cycles = 2\n")
    with pytest.raises(ParameterError, match="cycles = 2"):
        api.simulate(str(tmp_path / "c.toml"))


def test_the_optimise_function_survives_its_subpackage():
    import anchorsim
    import anchorsim.optimize.nlp

    assert callable(anchorsim.optimize) and anchorsim.optimize.__module__ == "anchorsim.api"


def test_the_optimisers_memory_budget_leaves_what_the_process_holds(monkeypatch):
    import resource

    from anchorsim.model import simulation

    monkeypatch.delenv("ANCHORSIM_MEMORY_GB", raising=False)
    held = simulation._address_space_bytes()
    assert held > 50 * 2**20  # numpy, casadi and the model are in the address space
    limit = held + 2 * 2**30
    monkeypatch.setattr(resource, "getrlimit", lambda which: (limit, limit))
    assert simulation.memory_budget_bytes(whole_machine=True) == pytest.approx(
        0.75 * 2 * 2**30, rel=0.05)


# --- found by the second review
@pytest.mark.parametrize("out", ["nothere/..", "nope/../victim"])
def test_an_out_through_a_missing_folder_and_dotdot_is_judged_as_the_folder_it_names(
        tmp_path, capsys, monkeypatch, out):
    victim = tmp_path / "victim"
    (victim / "sub").mkdir(parents=True)
    (victim / "notes.txt").write_text("precious")
    monkeypatch.chdir(victim if out == "nothere/.." else tmp_path)
    for cmd in (["simulate", *QUICK], ["sweep", "slope_percent", "40", "--plan", "idle",
                                       "--duration", "0.1", "--workers", "1"]):
        assert main([*cmd, "--out", out]) == EXIT_INPUT, capsys.readouterr().err
        capsys.readouterr()
    assert (victim / "notes.txt").read_text() == "precious" and (victim / "sub").is_dir()
    assert not (victim / "nothere").exists() and not (tmp_path / "nope").exists()


@pytest.mark.parametrize("table,key", [("site", "slope_percent"),
                                       ("task", "settle_time_s"),
                                       ("requirements", "rope_safety_factor")])
def test_an_integer_too_large_for_a_float_is_bad_input(tmp_path, capsys, table, key):
    f = tmp_path / "big.toml"
    f.write_text(f"[{table}]\n{key} = {'9' * 400}\n")
    _refused(capsys, ["simulate", "--config", str(f), "--no-plots", "--out",
                      str(tmp_path / "o")], key)


@pytest.mark.parametrize("config", [{"base": "paper-fit", "site": {1: 2}},
                                    {"base": "paper-fit", "task": {1: 2}},
                                    {"base": "paper-fit", "links": {1: {}}}])
def test_a_nested_key_that_is_not_text_is_refused_by_name(config):
    from anchorsim import api

    with pytest.raises(ParameterError, match="keys are names"):
        api.simulate(config)


def test_a_path_longer_than_the_system_takes_is_refused(tmp_path, capsys):
    deep = tmp_path.joinpath(*["d" * 250] * 17, "res")
    _refused(capsys, ["simulate", *QUICK, "--out", str(deep)], "4096 bytes")


def test_a_users_folder_named_like_a_temporary_is_kept(tmp_path):
    from anchorsim.output import atomic_output_dir

    mine = tmp_path / ".anchorsim-old-mybackup"
    mine.mkdir()
    past = time.time() - 7200
    os.utime(mine, (past, past))
    with atomic_output_dir(tmp_path / "res") as tmp:
        (tmp / "summary.json").write_text("{}")
    assert mine.is_dir()


def test_a_resumed_row_takes_the_grids_inputs_and_a_bad_byte_spoils_one_row(tmp_path):
    run = _idle_sweep(tmp_path, "slope_percent", "50:60:5", 0.01)

    first = run()
    csv = tmp_path / "sweep.csv"
    raw = csv.read_bytes().replace(b"\n50.0,", b"\n50.0000000000001,", 1)
    csv.write_bytes(raw + b"caf\xe9,1,2\n")
    again = run()
    assert list(again.table["slope_percent"]) == [50.0, 55.0, 60.0]
    pd.testing.assert_frame_equal(again.table.drop(columns="elapsed_s"),
                                  first.table.drop(columns="elapsed_s"))


def test_a_built_in_set_or_a_folder_given_as_a_site_is_refused_saying_so(tmp_path):
    from anchorsim.optimize import load_site

    with pytest.raises(ParameterError, match="built-in parameter set, not a site file"):
        load_site("paper-fit")
    with pytest.raises(ParameterError, match="is a folder, not a site file"):
        load_site(tmp_path)
