"""Many crane cycles: the way back, the state carried over, the figures per cycle."""

import json
from dataclasses import replace

import numpy as np
import pytest

from anchorsim.cli import EXIT_INPUT, EXIT_OK, main
from anchorsim.model.horizon import DEFAULT_SETTLE_S
from anchorsim.model.simulation import simulate, simulate_cycles
from anchorsim.trajectories import dumps_plan, load_plan, mirrored


@pytest.mark.parametrize("name", ["paper", "idle"])
def test_the_way_back_is_the_plan_played_backwards(name):
    there = load_plan(name)
    back = mirrored(there)
    d = there.total_duration  # the paper's: 8.5 s, its moves end at 8.0 s
    t = np.linspace(0, d, 2001)
    fwd, rev = there.sample(d - t), back.sample(t)
    np.testing.assert_allclose(rev.q, fwd.q, atol=1e-9)
    np.testing.assert_allclose(rev.qd, -fwd.qd, atol=1e-9)
    # (the ends excluded: a link that starts at t = 0 steps its acceleration there)
    np.testing.assert_allclose(rev.qdd[1:-1], fwd.qdd[1:-1], atol=1e-9)
    assert back.total_duration == d
    for n, m in there.links.items():
        assert back.links[n].start == m.end and back.links[n].end == m.start


def test_idle_cycles_are_one_long_parked_run():
    """Nothing moves: three cycles carry the state over exactly as one run of the same
    length (the legs' time bookkeeping and the carried state, step for step)."""
    short = replace(load_plan("idle"), duration=0.2)
    pieces = list(simulate_cycles("paper-fit", short, 3, pause_s=0.1, segment_steps=1000))
    assert {p.cycle for p in pieces} == {0, 1, 2}
    assert pieces[0].leg == "there" and pieces[-1].leg == "back"
    states = np.vstack([p.result.states for p in pieces])
    time = np.concatenate([p.result.time for p in pieces])
    whole = simulate("paper-fit", "idle", duration=6 * (0.2 + 0.1))
    np.testing.assert_allclose(time, whole.time, atol=1e-12)
    np.testing.assert_allclose(states, whole.states, rtol=1e-9, atol=1e-12)


def test_the_summary_has_each_cycle_and_the_verdict_covers_them_all(tmp_path):
    out = tmp_path / "cyc"
    plan = tmp_path / "still.json"
    plan.write_text(dumps_plan(replace(load_plan("idle"), duration=0.3)))
    assert main(["simulate", "--config", "paper-fit", "--plan", str(plan), "--cycles", "2",
                 "--pause-s", "0.1", "--out", str(out)]) == EXIT_OK
    s = json.loads((out / "summary.json").read_text())
    cycles = s["cycles"]
    assert [c["cycle"] for c in cycles] == [1, 2]
    assert cycles[-1]["cumulative_slide_mm"] == pytest.approx(s["ground_slip_mm"])
    assert sum(c["slide_mm"] for c in cycles) == pytest.approx(s["ground_slip_mm"])
    assert cycles[-1]["cg_end_mm"] == pytest.approx(s["harvester_slide_mm"])
    assert min(c["rope_safety_factor_min"] for c in cycles) == pytest.approx(
        s["rope_safety_factor"]["min"])
    # two cycles there and back of 0.3 + 0.1 s, then the default settling (no task)
    assert s["duration_s"] == pytest.approx(4 * 0.4 + DEFAULT_SETTLE_S)
    assert s["horizon"]["settle_s"] == DEFAULT_SETTLE_S
    assert s["verdict"]["safe"] and (out / "fig_cycles.png").stat().st_size > 0


def test_cycle_options_without_cycles_are_refused(tmp_path):
    assert main(["simulate", "--pause-s", "1", "--out", str(tmp_path / "o")]) == EXIT_INPUT
    assert main(["simulate", "--cycles", "2", "--duration", "3",
                 "--out", str(tmp_path / "o")]) == EXIT_INPUT


def test_the_returned_run_samples_each_legs_plan_and_bad_pauses_are_input_errors(tmp_path,
                                                                                  monkeypatch):
    """Found by review: the joined result sampled the last leg's plan over the whole run;
    a nan pause through the API was an internal error."""
    import math

    import pandas as pd

    from anchorsim import api
    from anchorsim.model.horizon import Horizon
    from anchorsim.model.parameters import ParameterError, load_parameters

    monkeypatch.setattr(api, "SEGMENT_STEPS", 2_000)
    params = load_parameters("paper-fit")
    res = api.run_simulation(params, "paper", dt=1e-4, out_dir=tmp_path / "c", plots=False,
                             horizon=Horizon(cycles=1, pause_s=0.2), echo=lambda s: None)
    ts = pd.read_parquet(tmp_path / "c" / "timeseries.parquet").set_index("time_s")
    f = res.frame().set_index("time_s")
    both = f.index.intersection(ts.index)
    assert len(both) > 1000
    np.testing.assert_allclose(f.loc[both, "column_q_deg"], ts.loc[both, "column_q_deg"],
                               atol=1e-9)
    for pause in (math.nan, math.inf, -1.0):
        with pytest.raises(ParameterError, match="pause"):
            api.run_simulation(params, "paper", dt=1e-4, out_dir=tmp_path / "d", plots=False,
                               horizon=Horizon(cycles=1, pause_s=pause), echo=lambda s: None)
    assert not (tmp_path / "d").exists()


def test_a_sites_task_cycles_run_in_simulate_and_set_the_optimisers_horizon(tmp_path):
    from anchorsim.optimize import load_site
    from anchorsim.optimize.nlp import site_horizon

    f = tmp_path / "site.toml"
    f.write_text('base = "paper-fit"\n[task]\nplan = "idle"\ncycles = 2\npause_s = 0.3\n')
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(f), "--no-plots", "--out", str(out)]) == EXIT_OK
    s = json.loads((out / "summary.json").read_text())
    assert len(s["cycles"]) == 2 and s["cycle_plan"]["pause_s"] == 0.3
    h = site_horizon(load_site(f))  # the same cycles: 2 x there and back of 8.5 + 0.3 s
    assert (h.cycles, h.pause) == (2, 0.3) and h.duration == pytest.approx(s["duration_s"])
    f.write_text('base = "paper-fit"\n[task]\ncycles = 0\n')
    assert main(["simulate", "--config", str(f), "--out", str(out)]) == EXIT_INPUT
