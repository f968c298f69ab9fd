"""Trace: where in its iterations each optimiser start finds its best point, with the stall
rule off (docs/model.md, Optimisation: the grounds of ``optimize.nlp.STALL_ITERATIONS``).

Runs both starts one after the other for 30 IPOPT iterations each, printing at every
iteration whether the best point gained (``_Incumbent.gains``) and its score; then, per
start, the iteration of its last gain, the iterations after it without one, and where the
stall rule would have ended the start with the same best point or not.
Run: ``.venv/bin/python benchmarks/optimizer_trace.py examples/paper-fit-12s.toml``
(about 2.5 min per site on this machine).
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import time

from anchorsim.optimize import load_site

nlp = importlib.import_module("anchorsim.optimize.nlp")  # the package's name is a function


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("site", help="a site file (TOML)")
    ap.add_argument("--max-iter", type=int, default=30)
    args = ap.parse_args()
    rule = nlp.STALL_ITERATIONS
    nlp.STALL_ITERATIONS = args.max_iter + 10**6  # off
    seen: list[tuple[int, bool, tuple]] = []
    original = nlp._StallWatch.eval

    def traced(self, arg):  # CasADi's callback signature
        before = self._gains
        out = original(self, arg)
        seen.append((len(seen), self._gains != before, self.incumbent.best[0]))
        return out

    nlp._StallWatch.eval = traced
    site = load_site(args.site)
    pb = nlp._problem(site, "both")
    starts = 2 if pb.lay.free_timing else 1
    for which in range(starts):
        seen.clear()
        t0 = time.perf_counter()
        r = nlp._solve_start(pb, which, args.max_iter)
        print(f"start {which} ({'baseline' if which == 0 else 'gentle'}): "
              f"{r.statuses[0]}, {r.iterations} iterations, {r.simulations} simulations, "
              f"{time.perf_counter() - t0:.1f} s")
        for i, gained, score in seen:
            print(f"  callback {i:2d} {'gain' if gained else '    '} best "
                  f"{tuple(round(float(v), 4) for v in score)}")
        gains = [i for i, gained, _ in seen if gained]
        last = gains[-1]
        gaps = [b - a - 1 for a, b in itertools.pairwise(gains)]
        stop = next((a + rule for a, b in zip(gains, [*gains[1:], None], strict=True)
                     if (b is None and a + rule < len(seen)) or (b is not None
                                                                 and b - a > rule)), None)
        same = stop is not None and all(i <= stop for i in gains)
        print(f"  last gain at callback {last}; {len(seen) - 1 - last} callbacks after it "
              f"without one; longest run without a gain before it: "
              f"{max(gaps, default=0)}; the stall rule ({rule}) would end this start at "
              f"callback {stop}, "
              + ("with the same best point" if same else
                 "before its last gain (a worse best point for this start)"
                 if stop is not None else "never (the iteration limit first)"))


if __name__ == "__main__":
    main()
