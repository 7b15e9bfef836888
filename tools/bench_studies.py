"""Benchmark the full 15-point alpha study on rover2d (the paper's 13 s manoeuvre per point) on this machine.

Runs without a cache, on all local cores. The last line is ``alpha_study_s N``.
"""

import tempfile
import time
from pathlib import Path

from rover_pin.cli import run_study_command

ROOT = Path(__file__).resolve().parent.parent


def main():
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        study = run_study_command("alpha", ROOT / "urdf" / "rover2d.urdf", values="0:2:15", out=Path(folder) / "a",
                                  cache=Path(folder) / "cache")
        elapsed = time.perf_counter() - start
    failed = sum(1 for p in study["points"] if p.get("failed"))
    print(f"15-point alpha study: {elapsed:.1f} s, {failed} failed points, rank correlations "
          f"{study['rank_correlation_observative_tangential_vs_slip']}")
    print(f"alpha_study_s {elapsed:.1f}")


if __name__ == "__main__":
    main()
