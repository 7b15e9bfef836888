"""Coverage of the fit's 95 % intervals on synthetic testbed data (50 seeded trials by default).

Each trial makes 18 points (3 loads x 6 slips) with the model itself from known parameters, adds Gaussian noise of
5 % of each quantity's spread, fits c, phi, K, n, kphi from lunar-nominal, and counts how often each interval holds
the known value. Last line: ``coverage_95 FRACTION`` over all parameters and trials (about 0.95 expected), with the
straightforward reference beside it: the fraction expected of exact 95 % intervals, 0.95.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    from rover_pin.terramechanics import load_soil
    from rover_pin.terramechanics.fit import fit_soil
    from tests.test_fit import FREE, TRUTH, synthetic

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=50)
    args = parser.parse_args(argv)
    hits = {name: 0 for name in FREE}
    unidentified = 0
    start = time.perf_counter()
    for seed in range(args.trials):
        result = fit_soil(synthetic(seed), load_soil("lunar-nominal"), free=FREE, starts=3, seed=seed)
        for p in result.parameters:
            if not p.identifiable:
                unidentified += 1
                continue
            hits[p.name] += p.ci95_low <= getattr(TRUTH, p.field) <= p.ci95_high
    wall = time.perf_counter() - start
    for name, count in hits.items():
        print(f"{name:5s} interval holds the truth in {count}/{args.trials} trials")
    print(f"{unidentified} parameter fits flagged not identifiable; {wall:.1f} s for {args.trials} fits")
    total = sum(hits.values()) / (args.trials * len(FREE))
    print(f"coverage_95 {total:.3f} (exact 95 % intervals: 0.950)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
