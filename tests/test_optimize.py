"""Optimiser: its profile family is Ruckig's, its gradients are exact, its verdicts hold."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from anchorsim.cli import EXIT_UNSAFE, main
from anchorsim.model.anchor_tree import capacity_kN
from anchorsim.model.parameters import ParameterError
from anchorsim.model.simulation import parked_inputs
from anchorsim.optimize import anchor_capacity_kN, baseline_site, export_plan, load_site
from anchorsim.optimize.evaluate import Candidate, Evaluator
from anchorsim.optimize.profiles import trapezoid, trapezoid_samples
from anchorsim.trajectories import LINK_NAMES, LinkMotion, compute_profile

DEG = math.pi / 180

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.mark.parametrize("limits", [(10, 10, 20), (40, 10, 10), (25, 7, 3), (5, 30, 30)])
def test_the_family_is_ruckigs_trapezoid(limits):
    v, a, b = (x * DEG for x in limits)
    m = LinkMotion(0.7, 10 * DEG, 70 * DEG, v, a, b)
    tr = trapezoid(m.start_time, abs(m.end - m.start), v, a, b)
    prof = compute_profile(m)
    assert tr.end_time == pytest.approx(prof.end_time, abs=1e-12)
    t = np.linspace(0, 12, 6001)
    ours = trapezoid_samples(t, m.start, m.end, tr)
    q, qd, _, _ = prof.sample(t)
    np.testing.assert_allclose(ours[0], q, atol=1e-12)
    np.testing.assert_allclose(ours[1], qd, atol=1e-12)


def test_exported_plan_resolves_to_the_optimisers_phases():
    site = baseline_site("paper-fit")
    timing = {"column": (1.2, 25 * DEG, 8 * DEG, 6 * DEG),
              "boom": (0.1, 9 * DEG, 9 * DEG, 15 * DEG),
              "handle": (3.3, 18 * DEG, 12 * DEG, 10 * DEG),
              "telescope": (1.5, 0.15, 0.1, 0.15)}
    plan = export_plan(site, Candidate(12.0, timing))
    for n in LINK_NAMES:
        lim = site.links[n]
        tr = trapezoid(timing[n][0], abs(lim.end - lim.start), *timing[n][1:])
        assert plan.profiles[n].end_time == pytest.approx(tr.end_time, abs=1e-12)
        assert plan.profiles[n].steady_time == pytest.approx(tr.steady_time, abs=1e-12)


@pytest.fixture(scope="module")
def short_evaluator():
    site = baseline_site("paper-fit")
    params = site.params.replace(slope_percent=30.0)
    u0 = parked_inputs(site.baseline)
    ev = Evaluator(params, site.links, 1.5, u0)
    timing = {n: (m.start_time, m.max_speed, m.max_acceleration, m.max_braking)
              for n, m in site.baseline.links.items()}
    return ev, timing


@pytest.mark.parametrize("measure", ["peak_kN", "slide_mm", "min_wheel_load_kN"])
def test_gradients_match_finite_differences(short_evaluator, measure):
    ev, timing = short_evaluator
    assert_gradients_match(ev, timing, 18.0, (measure,), (("boom", 0), ("boom", 1),
                                                          ("column", 2), ("telescope", 3)))


def assert_gradients_match(ev: Evaluator, timing: dict, pretension: float,
                           measures: tuple[str, ...], variables: tuple) -> object:
    """The adjoint's gradients of ``measures`` (one sweep for all) against central
    differences: per timing variable ``(link, index)`` and the pre-tension [kN]. The run."""
    cand = Candidate(pretension, timing)
    run = ev.run(cand)
    g_pre, g_timing = ev.gradients(cand, run)
    for link, j in variables:
        h = 1e-6 * max(1.0, abs(timing[link][j]))
        runs = []
        for sgn in (1, -1):
            t = dict(timing)
            x = list(t[link])
            x[j] += sgn * h
            t[link] = tuple(x)
            runs.append(ev.run(Candidate(pretension, t)).measures)
        for m in measures:
            fd = (runs[0][m] - runs[1][m]) / (2 * h)
            ad = g_timing[ev.MEASURES.index(m)][LINK_NAMES.index(link) * 6 + j]
            assert ad == pytest.approx(fd, rel=2e-3, abs=1e-6 * max(1.0, abs(fd))), (m, link, j)
    d = 0.005  # kN
    hi, lo = (ev.run(Candidate(pretension + sgn * d, timing)).measures for sgn in (1, -1))
    for m in measures:
        assert g_pre[ev.MEASURES.index(m)] == pytest.approx((hi[m] - lo[m]) / (2 * d),
                                                            rel=1e-2, abs=1e-9), m
    return run


def test_the_set_point_gradients_of_a_constant_pull_winch_match_finite_differences():
    """The pre-tension is the constant-pull drum's set-point: it acts through the initial
    state and through the equations (no deadband, so the loop works all the time)."""
    site = baseline_site("paper-fit")
    params = site.params.replace(slope_percent=30.0, winch_mode="constant-pull",
                                 winch_deadband_kN=0.0)
    ev = Evaluator(params, site.links, 1.5, parked_inputs(site.baseline))
    timing = {n: (m.start_time, m.max_speed, m.max_acceleration, m.max_braking)
              for n, m in site.baseline.links.items()}
    run = assert_gradients_match(ev, timing, 18.0, ev.MEASURES, ())
    assert np.ptp(run.X[:, ev.model.layout.i_payout]) > 1e-5  # the drum moves


def test_anchor_capacity_model():
    # 0.4 m x 26 m spruce: stem 0.45 * pi/4 * 0.16 * 26 m3 * 800 kg/m3 = 1176 kg; 136 N m/kg.
    assert anchor_capacity_kN("norway_spruce", 0.4, 26.0, 1.0) == pytest.approx(
        136 * 800 * 0.45 * math.pi / 4 * 0.16 * 26 / 1e3)
    with pytest.raises(ParameterError, match="unknown species"):
        anchor_capacity_kN("oak", 0.4, 26.0, 1.0)


@pytest.mark.parametrize("toml,needle", [
    ("[optimize]\npretension_min_kN = 30\npretension_max_kN = 10\n", "pretension_min_kN <"),
    ("[winch]\npretension_kN = 10\n", "belongs in table \\[rope\\], not \\[winch\\]"),
    ("[anchor]\ncapacity_kN = 50\n", "did you mean 'anchor_capacity_kN'"),
    ("[anchor]\nspecies = 'oak'\n", "unknown species 'oak'"),
    ("[rope]\nlength_m = 40\n", "unknown parameter 'length_m'"),
    ("base = 'nothere.toml'\n", "neither a built-in set"),
    ("[links.bom]\nmax_speed_deg_s = 5\n", "did you mean 'boom'"),
    ("[requirements]\nrope_safety_facto = 3\n", "did you mean 'rope_safety_factor'"),
    ("[[task.rule]]\nlink = 'column'\nstarts_after_end_of = 'arm'\n", "must name links"),
    ("[[task.rule]]\nlink = 'boom'\nstarts_after_end_of = 'boom'\n", "refers to its own link"),
    ("[[task.rule]]\nlink = 'boom'\nstarts_after_end_of = 'column'\n[[task.rule]]\n"
     "link = 'column'\nstarts_after_start_of = 'handle'\n[[task.rule]]\nlink = 'handle'\n"
     "starts_after_end_of = 'boom'\n", "in a loop"),
    ("[task]\nsettle_time_s = -1\n", "settle_time_s: must be >= 0"),
])
def test_bad_site_files(tmp_path, toml, needle):
    p = tmp_path / "site.toml"
    p.write_text(toml)
    with pytest.raises(ParameterError, match=needle):
        load_site(p)


def test_paper_site_is_infeasible_with_the_anchor_needed(tmp_path, capsys):
    out = tmp_path / "opt"
    assert main(["optimize", "--out", str(out)]) == EXIT_UNSAFE
    err = capsys.readouterr().err
    # Statics: ~30.1 kN hold the machine (MODEL.md §9), so F_at = 41 kN gives n_at <= ~1.36.
    import re

    best = float(re.search(r"anchor margin at best ([0-9.]+) < 2", err).group(1))
    needed = float(re.search(r"an anchor resisting at least ([0-9.]+) kN", err).group(1))
    assert needed / 2 == pytest.approx(30.1, rel=0.01)
    assert best == pytest.approx(41 / (needed / 2), abs=0.006) and "(this one: 41 kN)" in err
    rec = json.loads((out / "optimum.json").read_text())
    assert rec["status"] == "infeasible"
    # (60.1 kN with the ground forces at the patches; 60.2 kN before, at the wheel centres)
    assert rec["diagnosis"]["anchor_capacity_needed_kN"] == pytest.approx(60.1, abs=0.1)


SMALL_TASK = """
base = "paper-fit"
[site]
slope_percent = 50
[rope]
pretension_kN = 20
[optimize]
pretension_min_kN = 5
pretension_max_kN = 30
[requirements]
slide_tolerance_mm = 10
[task]
cycle_time_s = 4.5
[links.column]
end_deg = 0
[links.handle]
end_deg = 60
[links.telescope]
end_m = 0
"""

@pytest.mark.slow
def test_pretension_only_optimum_is_reproduced_by_its_exported_plan(tmp_path, capsys):
    site_file = tmp_path / "site.toml"
    site_file.write_text(SMALL_TASK)
    out = tmp_path / "opt"
    rc = main(["optimize", "--site", str(site_file), "--pretension-only", "--no-plots",
               "--out", str(out)])
    rec = json.loads((out / "optimum.json").read_text())
    assert rc == 0, rec["diagnosis"]
    assert rec["feasible"]
    assert abs(rec["reproduction"]["relative_difference"]) < 0.01
    assert rec["peak_rope_tension_kN"] <= rec["peak_allowed_kN"]
    # Lower than the baseline's 20 kN, and the peak with it.
    assert 5.0 <= rec["pretension_kN"] < 19.0
    assert rec["peak_rope_tension_kN"] < rec["baseline_peak_rope_tension_kN"] - 1.0
    assert rec["solver"]["iterations"] >= 1
    plan = json.loads((out / "plan.json").read_text())
    assert plan["links"]["boom"]["end_deg"] == pytest.approx(40.0)
    # config.toml is the site's machine at the optimal pre-tension, in the config
    # language, with its task: `simulate --config OUT/config.toml` gives the optimum back.
    capsys.readouterr()
    assert main(["simulate", "--config", str(out / "config.toml"), "--no-plots",
                 "--out", str(tmp_path / "again")]) == 0
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert again["rope_tension_kN"]["max"] == pytest.approx(rec["peak_rope_tension_kN"],
                                                            rel=0.01)
    assert again["verdict"]["safe"] == rec["verdict"]["safe"]


def test_ordering_rules_and_cycle_time_become_constraints(tmp_path):
    import casadi as ca

    from anchorsim.optimize.decision import layout
    from anchorsim.optimize.nlp import _analytic_constraints

    p = tmp_path / "site.toml"
    p.write_text("base = 'paper-fit'\n[task]\ncycle_time_s = 9\n[[task.rule]]\n"
                 "link = 'column'\nstarts_after_end_of = 'boom'\ndelay_s = 0.5\n")
    site = load_site(p)
    lay = layout(site, "timing")
    z = ca.MX.sym("z", len(lay.names))
    exprs, lo, hi, names = _analytic_constraints(site, lay, z)
    f = ca.Function("g", [z], [ca.vertcat(*exprs)])
    g = dict(zip(names, np.asarray(f(lay.start)).ravel(), strict=True))
    bound = dict(zip(names, zip(lo, hi, strict=True), strict=True))
    for n in LINK_NAMES:
        key = f"{n} reaches its target by the cycle time"
        assert g[key] == pytest.approx(site.baseline.profiles[n].end_time)
        assert bound[key] == (-np.inf, 9.0)
    # Tab. 2's limits as the start: the boom runs at its speed limit, the column does not.
    assert g["boom speed within the machine's limit"] == pytest.approx(1.0)
    assert g["column speed within the machine's limit"] == pytest.approx(30 / 40)
    # column starts at 1 s, the boom ends at 3.75 s: the rule is violated by 3.25 s.
    key = "column starts after boom ends"
    assert g[key] == pytest.approx(1.0 - 3.75 - 0.5) and bound[key] == (0.0, np.inf)


def test_the_example_site_file_loads():
    from pathlib import Path

    site = load_site(Path(__file__).parent.parent / "examples" / "site.toml")
    assert site.params["slope_percent"] == 60
    # a tree: the model derives its capacity (0 = no override) by the same formulas
    assert site.params["anchor_capacity_kN"] == 0.0
    assert capacity_kN(site.params.values) == pytest.approx(
        anchor_capacity_kN("norway_spruce", 0.4, 26.0, 1.0))
    assert site.rules[0].link == "column" and site.rules[0].after_end


def test_limits_from_phases_and_their_jacobian():
    from anchorsim.optimize.decision import limits_from_phases, limits_jacobian

    d, ph = 0.9, np.array([1.2, 0.7, 0.4])
    v, a, b = limits_from_phases(d, *ph)
    tr = trapezoid(0.0, d, v, a, b)  # Ruckig's phases for these limits are these phases
    assert (tr.acceleration_time, tr.steady_time, tr.braking_time) == pytest.approx(tuple(ph))
    jac = limits_jacobian(d, *ph)
    for j in range(3):
        h = np.zeros(3)
        h[j] = 1e-7
        fd = (np.array(limits_from_phases(d, *(ph + h)))
              - np.array(limits_from_phases(d, *(ph - h)))) / 2e-7
        np.testing.assert_allclose(jac[1:, j + 1], fd, rtol=1e-6)


def test_the_incumbent_prefers_feasible_then_the_lowest_peak():
    """IPOPT returns its last iterate; the answer is the best point seen."""
    import casadi as ca

    from anchorsim.optimize.nlp import _Incumbent, violation

    z = ca.MX.sym("z", 1)
    inc = _Incumbent(ca.Function("a", [z], [z]), np.array([-np.inf, -10, 0.5, 0.0]),
                     np.array([20.0, 10, np.inf, 1.0]), np.array([20.0, 10, 28, 1]))

    class FakeRun:
        def __init__(self, peak, slide, wheel):
            self.measures = {"peak_kN": peak, "slide_mm": slide, "min_wheel_load_kN": wheel}

    inc(np.array([0.5]), FakeRun(15.0, 12.0, 1.0))  # slide 12 > 10: infeasible
    inc(np.array([0.5]), FakeRun(19.0, 9.0, 1.0))  # feasible
    inc(np.array([0.5]), FakeRun(14.0, 9.0, 0.2))  # lower peak but a wheel unloads
    inc(np.array([2.0]), FakeRun(13.0, 9.0, 1.0))  # analytic constraint (<= 1) violated
    assert inc.best[0] == (False, 0.0, 0.0, 19.0)
    inc(np.array([0.2]), FakeRun(18.0, -9.9, 3.0))
    assert inc.best[0] == (False, 0.0, 0.0, 18.0)
    # Infeasible points: a margin is never traded for comfort. A peak 1 % over what the
    # margins allow loses to a slide twice the tolerance, though its summed violation
    # (0.01) is far smaller (1.0).
    inc2 = _Incumbent(ca.Function("a", [z], [z]), np.array([-np.inf, -10, 0.5, 0.0]),
                      np.array([20.0, 10, np.inf, 1.0]), np.array([20.0, 10, 28, 1]))
    inc2(np.array([0.5]), FakeRun(20.2, 5.0, 1.0))
    inc2(np.array([0.5]), FakeRun(15.0, 20.0, 1.0))
    assert inc2.best[0][:2] == (True, 0.0) and inc2.best[0][3] == 15.0
    # Between infeasible points, the smaller violation in each requirement's own scale:
    # 12 mm against 10 mm (scale 10 mm) is 0.2, a wheel at -5 kN (scale 28 kN) 0.2 too.
    assert violation(np.array([12.0]), np.array([-10.0]), np.array([10.0]),
                     np.array([10.0])) == pytest.approx(0.2)
    assert violation(np.array([-5.0]), np.array([0.6]), np.array([np.inf]),
                     np.array([28.0])) == pytest.approx(0.2)


def test_the_stall_rule_counts_only_gains_beyond_its_tolerances():
    """A start ends once its best point has not improved by more than the tolerances
    (0.1 % of the peak, 1e-3 of a scaled violation) for STALL_ITERATIONS iterations."""
    import casadi as ca

    from anchorsim.optimize.nlp import _Incumbent

    z = ca.MX.sym("z", 1)
    inc = _Incumbent(ca.Function("a", [z], [z]), np.array([-np.inf, -10, 0.5, 0.0]),
                         np.array([20.0, 10, np.inf, 1.0]), np.array([20.0, 10, 28, 1]))

    class FakeRun:
        def __init__(self, peak, slide):
            self.measures = {"peak_kN": peak, "slide_mm": slide, "min_wheel_load_kN": 1.0}

    steps = [((19.0, 12.0), 1),  # the first point: a gain
             ((19.0, 11.995), 1),  # 0.0005 less violation: better, not a gain
             ((19.0, 11.98), 2),  # 0.002 less than at the last gain: a gain
             ((18.0, 9.0), 3),  # feasible: a gain
             ((17.99, 9.0), 3),  # 0.06 % below the last gain's 18.0: no gain
             ((17.985, 9.0), 3),  # 0.08 %: still none
             ((17.98, 9.0), 4),  # 0.11 %: a gain
             ((17.97, 9.0), 4)]  # 0.06 % below the new mark 17.98: none
    for (peak, slide), gains in steps:
        inc(np.array([0.5]), FakeRun(peak, slide))
        assert inc.gains == gains, (peak, slide)
    assert inc.best[0][3] == 17.97  # the best point is still the best one seen
    # Better first in the ranking (the margins' violation 1e-4 lower: a new best point),
    # but far worse in a later entry than the mark: no gain, and the next gains are
    # measured from that point, not from the mark it is worse than.
    ranked = _Incumbent(ca.Function("a", [z], [z]), np.array([-np.inf]), np.array([1.0]),
                        np.array([1.0]))
    scores = iter([(True, 0.5, 1.0, 20.0), (True, 0.4999, 2.0, 20.0),
                   (True, 0.4998, 1.95, 20.0)])
    ranked.score = lambda z, run: (next(scores), np.zeros(1))
    for gains in (1, 1, 2):
        ranked(np.array([0.5]), None)
        assert ranked.gains == gains


@pytest.mark.parametrize("gaining", [False, True])
def test_the_stall_watch_stops_ipopt_after_the_stall_iterations(gaining):
    """Without a gain IPOPT stops after exactly STALL_ITERATIONS iterations (its status:
    a user's stop, reported as Stalled); with a gain at every iteration it converges."""
    import casadi as ca

    from anchorsim.optimize.nlp import STALL_ITERATIONS, _StallWatch

    class Incumbent:
        count = 0

        @property
        def gains(self):  # a new gain whenever asked, or never one
            self.count += gaining
            return self.count

    watch = _StallWatch(Incumbent(), 2, 0)
    x = ca.MX.sym("x", 2)
    f = (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2  # Rosenbrock's: ~20 iterations
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": f},
                       {"iteration_callback": watch, "ipopt.print_level": 0, "ipopt.sb": "yes",
                        "print_time": False, "error_on_fail": False})
    solver(x0=[-1.2, 1.0])
    stats = solver.stats()
    if gaining:
        assert stats["return_status"] == "Solve_Succeeded" and not watch.stalled
        assert stats["iter_count"] > STALL_ITERATIONS
    else:
        assert stats["return_status"] == "User_Requested_Stop" and watch.stalled
        assert stats["iter_count"] == STALL_ITERATIONS


def test_a_ctrl_c_in_the_stall_watch_is_not_lost():
    """CasADi swallows an exception raised in an iteration callback (IPOPT just stops):
    the watch keeps the Ctrl-C for the NLP to raise after the solve."""
    import casadi as ca

    from anchorsim.optimize.nlp import _StallWatch

    class Interrupted:
        @property
        def gains(self):
            raise KeyboardInterrupt

    watch = _StallWatch(Interrupted(), 2, 0)
    x = ca.MX.sym("x", 2)
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": (1 - x[0]) ** 2 + (x[1] - 2) ** 2},
                       {"iteration_callback": watch, "ipopt.print_level": 0, "ipopt.sb": "yes",
                        "print_time": False, "error_on_fail": False})
    solver(x0=[-1.2, 1.0])
    assert watch.interrupted and not watch.stalled
    assert solver.stats()["return_status"] == "User_Requested_Stop"


@pytest.mark.slow
def test_timing_optimum_lowers_the_peak_and_keeps_the_machine_limits(tmp_path):
    """Timing only (pre-tension fixed): the best plan found is gentler than the baseline,
    every link within its machine limits and the cycle time, and it reproduces at 0.1 ms
    (the result objects of ``optimize_and_check``, not the CLI's files)."""
    from anchorsim.optimization import optimize_and_check

    site_file = tmp_path / "site.toml"
    site_file.write_text(SMALL_TASK.replace("pretension_kN = 20", "pretension_kN = 12"))
    site = load_site(site_file)
    res = optimize_and_check(site, "timing", max_iter=8)
    opt, rec = res.optimum, res.record
    assert res.feasible, rec["diagnosis"]
    assert opt.candidate.pretension_kN == pytest.approx(12.0)
    peak = res.check.key_figures()["rope_tension_max_kN"]
    assert peak < res.baseline.key_figures()["rope_tension_max_kN"] - 0.5
    assert peak == pytest.approx(opt.measures["true_peak_kN"], rel=0.01)  # 0.1 ms vs NLP
    # Judged beyond the cycle too (the boom stops hard just before it, and the residual
    # sway after the stop raised the tension above the in-cycle peak when it was not).
    # the check runs the cycle, the settling and on until the machine rests
    assert (site.cycle_time + site.settle_time - 1e-9 <= res.check.time[-1]
            <= site.cycle_time + site.horizon.settle_max_s + 1e-9)
    for n in LINK_NAMES:
        m, lim, prof = opt.plan.links[n], site.links[n], opt.plan.profiles[n]
        assert prof.end_time <= site.cycle_time + 1e-9
        assert m.max_speed <= lim.max_speed * (1 + 1e-3)
        assert m.max_acceleration <= lim.max_acceleration * (1 + 1e-3)
        assert m.max_braking <= lim.max_braking * (1 + 1e-3)
    fig = res.plot()
    assert fig.axes and fig.axes[0].lines  # before and after


@pytest.mark.slow
def test_two_starts_side_by_side_give_the_serial_answer(tmp_path, monkeypatch, caplog):
    """``workers=2`` solves the second start in a child process at the same time as the
    first: the same best point, figures, counts and statuses as one start after the other,
    and every simulation of both reported once, counted over both. A child that cannot
    run (here: an interpreter that is not Python) costs time, not the answer."""
    from anchorsim.optimize import optimize_site

    site_file = tmp_path / "site.toml"
    site_file.write_text(SMALL_TASK)
    site = load_site(site_file)
    serial = optimize_site(site, "both", max_iter=2)
    seen = []
    parallel = optimize_site(site, "both", max_iter=2, workers=2,
                             progress=lambda n, m: seen.append(n))
    assert parallel.extra["parallel_starts"] and not serial.extra["parallel_starts"]
    np.testing.assert_allclose(parallel.z, serial.z, rtol=1e-9)
    for k, v in serial.measures.items():
        assert parallel.measures[k] == pytest.approx(v, rel=1e-9, abs=1e-9), k
    assert ((parallel.simulations, parallel.gradients, parallel.iterations, parallel.status)
            == (serial.simulations, serial.gradients, serial.iterations, serial.status))
    assert seen == list(range(1, parallel.simulations + 1))
    import logging

    from anchorsim.optimize import nlp

    monkeypatch.setattr(nlp.sys, "executable", "/bin/false")
    with caplog.at_level(logging.WARNING):
        fallback = optimize_site(site, "both", max_iter=2, workers=2)
    assert "solving it here" in caplog.text
    np.testing.assert_allclose(fallback.z, serial.z, rtol=1e-9)
    assert fallback.status == serial.status


@pytest.mark.slow
def test_an_unreachable_requirement_is_diagnosed_not_claimed(tmp_path, capsys):
    """A slide tolerance far below what the machine's elastic settling allows: exit 3, the
    diagnosis names the slide, and the best plan found is still written for inspection."""
    site_file = tmp_path / "site.toml"
    site_file.write_text(SMALL_TASK.replace("slide_tolerance_mm = 10", "slide_tolerance_mm = 0.01"))
    out = tmp_path / "opt"
    rc = main(["optimize", "--site", str(site_file), "--pretension-only", "--no-plots",
               "--max-iter", "5", "--out", str(out)])
    assert rc == EXIT_UNSAFE
    rec = json.loads((out / "optimum.json").read_text())
    assert rec["status"] == "infeasible" and not rec["feasible"]
    assert any("along the slope" in d for d in rec["diagnosis"])
    assert (out / "plan.json").exists()
    assert "no timing and pre-tension meets every requirement" in capsys.readouterr().err


def test_an_ordering_rule_violation_is_measured():
    """The review's export: column starts 2.634 s, boom ends 3.165 s, rule 'column starts
    after the end of boom' -> 0.531 s too early (the record's diagnosis says so)."""
    from anchorsim.optimize.site import Rule

    rule = Rule("column", "boom", after_end=True)
    starts = {"column": 2.634, "boom": 0.0}
    ends = {"column": 8.0, "boom": 3.165}
    assert rule.violation_s(starts, ends) == pytest.approx(0.531)
    assert Rule("column", "boom", after_end=False, delay=1.0).violation_s(starts, ends) < 0


def test_one_ctrl_c_stops_the_optimiser_within_two_seconds_and_writes_nothing(tmp_path):
    """IPOPT turns a KeyboardInterrupt in a callback into a failed solve and returns: the
    run must stop there (exit 130), not go on to the next start and write a result. The
    signal arrives mid-simulation, 0.3 s into IPOPT's first evaluation."""
    out = tmp_path / "opt"
    code = (
        "import os, signal, sys, threading, time\n"
        "from anchorsim import cli\n"
        "from anchorsim.optimize import callback\n"
        "orig = callback.SimulationCallback.eval\n"
        "def eval(self, arg):\n"
        "    if not getattr(self, 'armed', False):\n"
        "        self.armed = True\n"
        "        def kill():\n"
        "            sys.stderr.write(f'SIGINT at {time.time()}\\n'); sys.stderr.flush()\n"
        "            os.kill(os.getpid(), signal.SIGINT)\n"
        "        threading.Timer(0.3, kill).start()\n"
        "    return orig(self, arg)\n"
        "callback.SimulationCallback.eval = eval\n"
        f"rc = cli.main(['optimize', '--config', {str(EXAMPLES / 'paper-fit-12s.toml')!r}, "
        f"'--out', {str(out)!r}, '--no-plots'])\n"
        "sys.stderr.write(f'EXIT at {time.time()}\\n')\n"
        "sys.exit(rc)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 130, r.stderr[-2000:]
    t = {line.split(" at ")[0]: float(line.split(" at ")[1]) for line in r.stderr.splitlines()
         if line.startswith(("SIGINT at", "EXIT at"))}
    assert t["EXIT"] - t["SIGINT"] < 2.0
    assert "Traceback" not in r.stderr and "interrupted" in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


# --- over many cycles, and with a constant-pull winch

CYCLES_TASK = SMALL_TASK.replace("[task]\n", "[task]\ncycles = 1\npause_s = 0.5\n")


def test_the_optimisers_cycles_are_the_simulators():
    """The optimiser's horizon over a cycle there and back (the link motion computed in
    the compiled step, the way back played backwards about the cycle time) is what
    ``simulate_cycles`` gives for the exported plan: the rope tension on both legs within
    0.1 % of its range (the smoothed phases against Ruckig's), the slide within 1 um."""
    from anchorsim.model.simulation import simulate_cycles
    from anchorsim.optimize.evaluate import NLP_DT, Horizon

    site = load_site(_write(CYCLES_TASK.replace('base = "paper-fit"',
                                                'base = "paper-fit"\n[winch]\n'
                                                'winch_mode = "constant-pull"')))
    ev = Evaluator(site.params, site.links, Horizon.of_cycles(1, site.cycle_time, 0.5),
                   parked_inputs(site.baseline))
    timing = {n: (m.start_time, m.max_speed, m.max_acceleration, m.max_braking)
              for n, m in site.baseline.links.items()}
    run = ev.run(Candidate(20.0, timing))
    pieces = [p for p in simulate_cycles(site.params, export_plan(site, Candidate(20.0, timing)),
                                         1, pause_s=0.5, dt=NLP_DT)]
    assert [p.leg for p in pieces] == ["there", "back"]
    s = np.concatenate([p.result.rope_tension for p in pieces])[1:]
    assert s.size == run.Y.shape[0]
    assert np.max(np.abs(s - run.Y[:, ev.i_tension])) < 1e-3 * np.ptp(s)
    assert np.ptp(s) > 1e3  # the crane really loads the rope, both ways
    x = np.vstack([p.result.states for p in pieces])
    assert abs((x[-1, 0] - x[0, 0]) - (run.X[-1, 0] - run.X[0, 0])) < 1e-6
    assert np.ptp(run.X[:, ev.model.layout.i_payout]) > 1e-4  # and the constant-pull drum works


def _write(text: str) -> Path:
    import tempfile

    path = Path(tempfile.mkdtemp()) / "site.toml"
    path.write_text(text)
    return path


def test_gradients_over_cycles_match_finite_differences():
    site = load_site(_write(CYCLES_TASK))
    from anchorsim.optimize.nlp import site_evaluator

    ev = site_evaluator(site)
    # one cycle there and back, then the settling after the last leg (as simulate's)
    assert ev.horizon.cycles == 1
    assert ev.n == round((2 * (4.5 + 0.5) + site.settle_time) / ev.dt)
    timing = {n: (m.start_time, m.max_speed, m.max_acceleration, m.max_braking)
              for n, m in site.baseline.links.items()}
    assert_gradients_match(ev, timing, 20.0, ev.MEASURES, (("boom", 0), ("boom", 1),
                                                           ("boom", 3)))


@pytest.mark.slow
def test_a_constant_pull_set_point_optimised_over_cycles_is_exported_with_them(tmp_path):
    """A site with a constant-pull winch and [task] cycles: the optimiser searches the
    set-point over every cycle; config.toml carries the mode, the set-point and the
    cycles, and simulating it gives the optimum back. More cycles ratchet the machine
    further at a constant pull, so they ask for at least as much pull."""
    from anchorsim.model.parameters import load_parameters

    text = CYCLES_TASK.replace('base = "paper-fit"',
                               'base = "paper-fit"\n[winch]\nwinch_mode = "constant-pull"'
                               ).replace("slide_tolerance_mm = 10", "slide_tolerance_mm = 15")
    found = {}
    for n in (1, 2):
        site_file = tmp_path / f"site{n}.toml"
        site_file.write_text(text.replace("cycles = 1", f"cycles = {n}"))
        out = tmp_path / f"opt{n}"
        rc = main(["optimize", "--site", str(site_file), "--pretension-only", "--no-plots",
                   "--max-iter", "10", "--out", str(out)])
        rec = json.loads((out / "optimum.json").read_text())
        # The slide is the active constraint: re-simulated at 0.1 ms the optimum may miss
        # it by a hair (then exit 3 and says so), never by more. The judge's slide: the
        # settling when parked and the wheels' ground slip (not the c.g.'s end, which
        # also moves as the body pitches on its tyres).
        moved = rec["ground_slip_mm"] + rec["initial_slide_mm"]
        assert moved <= 15.0 * 1.02
        assert rc == 0 or (rc == EXIT_UNSAFE and all("along the slope" in d
                                                     for d in rec["diagnosis"]))
        assert rec["winch_mode"] == "constant-pull"
        assert abs(rec["reproduction"]["relative_difference"]) < 0.01
        cfg = load_site(out / "config.toml")
        assert cfg.cycles == n and cfg.pause_s == 0.5
        assert cfg.params.constant_pull
        assert cfg.params["pretension_kN"] == pytest.approx(rec["pretension_kN"])
        assert load_parameters(out / "config.toml")["winch_mode"] == "constant-pull"
        found[n] = rec["pretension_kN"]
    assert found[2] > found[1] + 0.5


def test_the_set_point_sensitivity_is_one_sided_at_the_winchs_limit():
    """At the largest set-point the constant-pull winch allows (rated pull less the
    deadband) the statics' difference steps to one side instead of failing; the rope's
    rest length falls with the pull as it does a little below (the machine elastic)."""
    site = baseline_site("paper-fit")
    params = site.params.replace(slope_percent=30.0, winch_mode="constant-pull")
    top = params["winch_rated_pull_kN"] - params["winch_deadband_kN"]
    ev = Evaluator(params.replace(pretension_kN=top), site.links, 0.5,
                   parked_inputs(site.baseline))
    _, d_rest_top, _ = ev.pretension_sensitivity(top)
    _, d_rest, _ = ev.pretension_sensitivity(top - 5.0)
    assert d_rest_top < 0 and d_rest_top == pytest.approx(d_rest, rel=0.05)
