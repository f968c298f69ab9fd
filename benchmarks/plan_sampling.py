"""Benchmark: sampling the paper plan (4 links) on a 0.1 ms grid over 10 s.

Prints the vectorised sampler's time and its ratio against Ruckig's own ``at_time``
called in a Python loop (the reference, measured in the same run on a 1/20 subset and
scaled). Run: ``.venv/bin/python benchmarks/plan_sampling.py``.
"""

import time
from collections.abc import Callable

import numpy as np

from anchorsim.trajectories import LINK_NAMES, load_plan
from anchorsim.trajectories.profile import _ruckig_trajectory


def main() -> None:
    plan = load_plan("paper")
    t = np.arange(100_001) * 1e-4  # 0.1 ms over 10 s
    plan.sample(t[:10])  # profiles computed once, outside the timing
    best = min(_timed(lambda: plan.sample(t)) for _ in range(5))

    sub = t[::20]
    trajs = {n: _ruckig_trajectory(plan.links[n])[1] for n in LINK_NAMES}

    def loop() -> None:
        for n in LINK_NAMES:
            start, tr = plan.links[n].start_time, trajs[n]
            for ti in sub:
                tr.at_time(max(ti - start, 0.0))

    ref = _timed(loop) * len(t) / len(sub)
    print(f"vectorised sample, {len(t)} x 4 links: {best * 1e3:.1f} ms (target < 100 ms)")
    print(f"Ruckig at_time in a Python loop (scaled): {ref * 1e3:.0f} ms")
    print(f"speed-up: {ref / best:.0f}x")


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
