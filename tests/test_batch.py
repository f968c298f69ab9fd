"""Many runs in one process: the sampled plan inputs the points share (between threads
too) and the rows they give."""

import numpy as np
import pytest

import anchorsim.batch as batch
import anchorsim.model.simulation as model_simulation
from anchorsim.model.horizon import Horizon
from anchorsim.model.inputs import SampledInputs, plan_inputs, plan_key
from anchorsim.model.parameters import load_parameters
from anchorsim.trajectories import load_plan


def _faster(plan, link="boom"):
    """``plan`` with one link's top speed a rounding error higher."""
    import dataclasses

    links = dict(plan.links)
    m = links[link]
    links[link] = dataclasses.replace(m, max_speed=np.nextafter(m.max_speed, np.inf))
    return dataclasses.replace(plan, links=links)


def test_sampled_inputs_are_the_plans_own_sampled_once_and_read_only():
    plan = load_plan("paper")
    t = np.linspace(0.0, plan.total_duration + 1.0, 4001)
    memo = SampledInputs()
    first = memo.of(plan)(t)
    assert np.array_equal(first, plan_inputs(plan)(t))  # bit for bit
    again = memo.of(load_plan("paper"))(t.copy())  # an equal plan, equal times
    assert again is first and (memo.hits, memo.misses) == (1, 1)
    with pytest.raises(ValueError):
        again[0, 0] = 1.0  # shared between runs: nobody may change it
    # Not the same times, or not the same plan (one limit a rounding error apart): sampled.
    memo.of(plan)(t + 1e-12)
    other = _faster(plan)
    assert plan_key(other) != plan_key(plan)
    assert np.array_equal(memo.of(other)(t), plan_inputs(other)(t))
    assert memo.misses == 3


def test_sampled_inputs_keep_at_most_their_bound():
    plan = load_plan("paper")
    grids = [np.linspace(0.0, 8.0, 1000) + k for k in range(5)]
    one = plan_inputs(plan)(grids[0]).nbytes
    memo = SampledInputs(keep_bytes=2 * one)
    for t in grids:
        memo.of(plan)(t)
    assert memo._bytes <= 2 * one and len(memo._kept) == 2
    memo.of(plan)(grids[0])  # the oldest went: sampled again
    assert memo.misses == 6


def test_points_sharing_the_samples_give_the_rows_of_runs_that_do_not(monkeypatch):
    params, plan = load_parameters("paper-fit"), load_plan("paper")
    horizon = Horizon(leg_s=1.2, settle_s=0.3, settle_max_s=0.6)
    shared = [batch.run_point(params, plan, {"slope_percent": s}, 5e-4, horizon)
              for s in (60.0, 80.0, 60.0)]
    real = model_simulation.simulate_over

    def unshared(*args, **kw):
        kw["sampled"] = None
        return real(*args, **kw)

    monkeypatch.setattr(model_simulation, "simulate_over", unshared)
    own = [batch.run_point(params, plan, {"slope_percent": s}, 5e-4, horizon)
           for s in (60.0, 80.0)]
    for a, b in zip(shared, own, strict=False):
        assert a["computed"] and b["computed"]
        assert {k: v for k, v in a.items() if k != "elapsed_s"} == {
            k: v for k, v in b.items() if k != "elapsed_s"}
    assert {k: v for k, v in shared[0].items() if k != "elapsed_s"} == {
        k: v for k, v in shared[2].items() if k != "elapsed_s"}
    assert batch._SAMPLED.hits > 0


def test_sampled_inputs_shared_by_threads_stay_consistent(race):
    # A Dask worker with several threads runs several points on one process's memo.
    plan = load_plan("paper")
    grids = [np.linspace(0.0, 8.0, 50) + k * 1e-3 for k in range(6)]
    expected = [plan_inputs(plan)(t) for t in grids]
    memo = SampledInputs(keep_bytes=3 * expected[0].nbytes)
    errors, wrong = [], []

    def work(seed):
        rng, u = np.random.default_rng(seed), memo.of(plan)
        for _ in range(1500):
            i = int(rng.integers(len(grids)))
            try:
                if not np.array_equal(u(grids[i]), expected[i]):
                    wrong.append(i)
            except Exception as exc:  # any is a failure
                errors.append(repr(exc))

    race(work, threads=4, switch_s=1e-5)  # threads switch inside the memo's steps
    assert not errors and not wrong
    assert memo._bytes == sum(a.nbytes for a in memo._kept.values()) <= 3 * expected[0].nbytes
    assert len(memo._kept) == 3 and memo.hits + memo.misses == 6000
