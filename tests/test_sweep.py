"""Sweeps: axes, the cartesian product, streaming, resume, failures, Dask, the knee."""

import json

import pandas as pd
import pytest

import anchorsim.model.simulation as model_simulation
from anchorsim import sweeps as sw
from anchorsim.cli import EXIT_INPUT, EXIT_OK, main
from anchorsim.model.parameters import ParameterError, load_parameters
from anchorsim.trajectories import load_plan


def test_axis_parsing_includes_the_stop_value():
    assert sw.parse_axis("slope_percent", "50:100:25").values == (50.0, 75.0, 100.0)
    assert sw.parse_axis("pretension_kN", "12.5").values == (12.5,)
    assert sw.parse_axis("wheel_friction", "0.4:0.5:0.05").values == (0.4, 0.45, 0.5)


@pytest.mark.parametrize("name,spec,needle", [
    ("slope_percnt", "50:60:5", "did you mean 'slope_percent'"),
    ("slope_percent", "60:50:5", "START <= STOP"),
    ("slope_percent", "50:60:0", "STEP > 0"),
    ("slope_percent", "fifty", "START:STOP:STEP"),
])
def test_bad_axes_are_refused_clearly(name, spec, needle):
    with pytest.raises(ParameterError, match=needle):
        sw.parse_axis(name, spec)


def test_cartesian_product():
    pts = sw.sweep_points([sw.parse_axis("slope_percent", "50:60:10"),
                           sw.parse_axis("pretension_kN", "10:30:10")])
    assert len(pts) == 6 and pts[1] == {"slope_percent": 50.0, "pretension_kN": 20.0}


REAL_SIMULATE = model_simulation.simulate_over


def _tiny(tmp_path, monkeypatch, calls, fail_at=None):
    def counting(params, plan, horizon, **kw):
        calls.append(params["slope_percent"])
        if params["slope_percent"] == fail_at:
            raise RuntimeError("boom")
        return REAL_SIMULATE(params, plan, horizon, **kw)

    monkeypatch.setattr(model_simulation, "simulate_over", counting)
    axes = [sw.parse_axis("slope_percent", "40:60:10")]
    return sw.run_sweep(axes, load_parameters("paper-fit"), load_plan("paper"),
                        out_dir=tmp_path, duration=0.3, workers=1, plots=False)


def test_rows_stream_and_an_interrupted_sweep_resumes(tmp_path, monkeypatch):
    calls = []
    first = _tiny(tmp_path, monkeypatch, calls)
    assert calls == [40.0, 50.0, 60.0]
    csv = tmp_path / "sweep.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(lines[:2]) + "\n")  # as if stopped after the first point
    calls.clear()
    again = _tiny(tmp_path, monkeypatch, calls)
    assert calls == [50.0, 60.0]
    assert (first.resumed, again.resumed) == (0, 1)  # what the command says it kept
    pd.testing.assert_frame_equal(again.table.drop(columns="elapsed_s"),
                                  first.table.drop(columns="elapsed_s"))


def test_a_failed_point_is_recorded_and_the_rest_go_on(tmp_path, monkeypatch):
    res = _tiny(tmp_path, monkeypatch, [], fail_at=50.0)
    t = res.table.set_index("slope_percent")
    assert t.loc[40.0, "computed"] and t.loc[60.0, "computed"]
    assert not t.loc[50.0, "computed"] and t.loc[50.0, "error"].startswith("RuntimeError: boom")
    assert t.loc[50.0, "limiting"] == "not computed" and not t.loc[50.0, "safe"]


def test_a_different_sweep_into_the_same_folder_is_refused(tmp_path, capsys):
    args = ["sweep", "slope_percent", "40:50:10", "--duration", "0.2", "--workers", "1",
            "--no-plots", "--out", str(tmp_path)]
    assert main(args) == EXIT_OK
    args[2] = "40:60:10"
    assert main(args) == EXIT_INPUT
    assert "holds a different sweep" in capsys.readouterr().err

@pytest.mark.slow
def test_dask_workers_give_the_serial_numbers_and_the_knee(tmp_path):
    axes = [sw.parse_axis("slope_percent", "50:60:10")]
    params, plan = load_parameters("paper-fit"), load_plan("paper")
    serial = sw.run_sweep(axes, params, plan, out_dir=None, duration=0.5, workers=1)
    dask = sw.run_sweep(axes, params, plan, out_dir=tmp_path, duration=0.5, workers=2)
    cols = [c for c in serial.table.columns if c != "elapsed_s"]
    pd.testing.assert_frame_equal(dask.table[cols], serial.table[cols])
    assert (tmp_path / "sweep.png").exists()
    knee = json.loads((tmp_path / "knee.json").read_text())[0]["knee_slope_percent"]
    assert 55.0 < knee < 59.0  # Fig. 4: ~55 %; paper-fit is fitted to it (with 65 kN)

@pytest.mark.slow
def test_an_existing_scheduler_runs_the_same_sweep():
    import logging

    from dask.distributed import LocalCluster

    axes = [sw.parse_axis("slope_percent", "55")]
    params, plan = load_parameters("paper-fit"), load_plan("paper")
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.WARNING) as cluster:
        remote = sw.run_sweep(axes, params, plan, out_dir=None, duration=0.3,
                              scheduler=cluster.scheduler_address)
    local = sw.run_sweep(axes, params, plan, out_dir=None, duration=0.3, workers=1)
    assert remote.table["rope_tension_max_kN"][0] == local.table["rope_tension_max_kN"][0]


def test_a_torn_last_row_is_recomputed_not_trusted(tmp_path, monkeypatch):
    calls = []
    first = _tiny(tmp_path, monkeypatch, calls)
    csv = tmp_path / "sweep.csv"
    text = csv.read_text()
    csv.write_text(text[: text.rindex("\n", 0, len(text) - 1) + 25])  # cut mid-row
    calls.clear()
    again = _tiny(tmp_path, monkeypatch, calls)
    assert calls == [60.0]  # the torn point again, nothing else
    pd.testing.assert_frame_equal(again.table.drop(columns="elapsed_s"),
                                  first.table.drop(columns="elapsed_s"))


@pytest.mark.parametrize("damage", ["empty csv", "corrupt json"])
def test_a_corrupt_sweep_folder_is_an_input_error_saying_what_to_do(tmp_path, damage, capsys):
    args = ["sweep", "slope_percent", "40:50:10", "--duration", "0.2", "--workers", "1",
            "--no-plots", "--out", str(tmp_path)]
    assert main(args) == EXIT_OK
    if damage == "empty csv":
        (tmp_path / "sweep.csv").write_text("")
    else:
        (tmp_path / "sweep.json").write_text("{ not json")
    assert main(args) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "remove the folder or choose another --out" in err and "Traceback" not in err


def test_local_workers_keep_glibcs_adaptive_malloc_and_one_thread():
    """Dask's nanny sets MALLOC_TRIM_THRESHOLD_ in its workers, which turns off glibc's
    adaptive mmap threshold (every run's large arrays then come from fresh pages: 10-13 %
    per sweep point, the note in sweeps.WORKER_CONFIG); the sweeps' workers are started
    without it, with one thread each. In a fresh interpreter: the nanny also writes what
    it sets into its own process's environment, so an earlier cluster of this one's would
    hide the difference."""
    import subprocess
    import sys

    code = (
        "import json, logging, os\n"
        "import dask\n"
        "from dask.distributed import Client, LocalCluster\n"
        "from anchorsim.sweeps import WORKER_CONFIG\n"
        "os.environ.pop('MALLOC_TRIM_THRESHOLD_', None)\n"
        "if __name__ == '__main__':\n"
        "    with dask.config.set(WORKER_CONFIG), LocalCluster(n_workers=1,\n"
        "            threads_per_worker=1, dashboard_address=None,\n"
        "            silence_logs=logging.ERROR) as cluster, Client(cluster) as client:\n"
        "        env = next(iter(client.run(os.environ.copy).values()))\n"
        "    print(json.dumps({k: env.get(k) for k in ('MALLOC_TRIM_THRESHOLD_',\n"
        "                      'OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS')}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    env = json.loads(out.strip().splitlines()[-1])
    assert env == {"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": "1",
                   "OPENBLAS_NUM_THREADS": "1"}
