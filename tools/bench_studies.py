"""Benchmark the full 15-point alpha study on rover2d (the paper's 13 s manoeuvre per point) on this machine.

Runs without a cache, on all local cores (the points advance together, :mod:`rover_pin.predictive.batch`). Beside it,
in the same run, the straightforward reference: the same 15 points one by one in this process, each through
run_simulation (solve_ivp's LSODA) and the observative solve. The last line is ``alpha_study_s N``.
"""

import tempfile
import time
from pathlib import Path

import numpy as np

from rover_pin.cli import run_study_command
from rover_pin.studies import paper
from rover_pin.studies.engine import run_point
from rover_pin.terramechanics import load_soil

ROOT = Path(__file__).resolve().parent.parent


def main():
    urdf = ROOT / "urdf" / "rover2d.urdf"
    tasks = paper.alpha_tasks(urdf.read_text(), load_soil("paper-table1"), paper.value_range("0:2:15"))
    start = time.perf_counter()
    reference = [run_point(task) for task in tasks]
    reference_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        study = run_study_command("alpha", urdf, values="0:2:15", out=Path(folder) / "a", cache=Path(folder) / "cache")
        elapsed = time.perf_counter() - start
    failed = sum(1 for p in study["points"] if p.get("failed"))
    difference = max(abs(p["accel_m_s2"] - r["accel_m_s2"]) for p, r in zip(study["points"], reference)
                     if not p.get("failed") and not r.get("failed"))
    print(f"reference (one by one, one process, LSODA): {reference_s:.1f} s")
    print(f"15-point alpha study: {elapsed:.1f} s ({reference_s / elapsed:.1f}x the reference), {failed} failed "
          f"points, rank correlations {study['rank_correlation_observative_tangential_vs_slip']}; largest mean "
          f"acceleration difference to the reference {difference:.1e} m/s^2 (of {np.mean([r['accel_m_s2'] for r in reference]):.3f})")
    print(f"alpha_study_s {elapsed:.1f}")


if __name__ == "__main__":
    main()
