"""Benchmark ``rover-pin map``: Juno over a synthetic 256 x 256 DEM at 5 m spacing, 8 headings (524 288 poses).

In the same run, as references, it times the per-pose routes through the Python API on a sample of cells: the
``analyze --3d`` route (``ObservativeProblem`` and the 3-D indicators, one pose at a time, its settle as the map's) and
the route before the batched settle (Gauss-Newton, then SLSQP where not every wheel touches; both now with the
exact gap Jacobian).
A line ``map_best_torques_poses_per_s N`` times ``--traction best`` (the minimum friction requirement per pose) on
a corner of the DEM, beside the split on the same poses. The last line is ``map_poses_per_s N``.

    python tools/bench_map.py [--size 256] [--headings 8] [--jobs 2]
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402


def synthetic_dem(size: int, spacing_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rolling ground with swells, a ridge and bowl-shaped craters (seeded)."""
    x = np.arange(size) * spacing_m
    y = np.arange(size) * spacing_m
    X, Y = np.meshgrid(x, y)
    z = 6.0 * np.sin(X / 210.0) + 4.0 * np.cos(Y / 170.0) + 0.8 * np.sin((X + 2 * Y) / 37.0)
    rng = np.random.default_rng(7)
    for cx, cy, r in zip(rng.uniform(0, x[-1], 40), rng.uniform(0, y[-1], 40), rng.uniform(8, 40, 40)):
        d2 = ((X - cx) ** 2 + (Y - cy) ** 2) / r**2
        z -= 0.25 * r * np.exp(-d2) * (1 - d2)  # a bowl with a raised rim
    return x, y, z


def main() -> None:
    from rover_pin.commands.model import load_rover
    from rover_pin.contact import settle, settle_unilateral
    from rover_pin.errors import RoverPinError, TerrainContactError
    from rover_pin.indicators import indicators_3d
    from rover_pin.maps import grid, read_dem, traversability_map
    from rover_pin.observative import ObservativeProblem

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--headings", type=int, default=8)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="processes that solve tiles: jobs - 1 workers and this one (default: the cores)")
    parser.add_argument("--sample", type=int, default=40, help="cells timed through the per-pose routes")
    args = parser.parse_args()
    rover = load_rover("juno", spatial=True)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "dem.npz"
        x, y, z = synthetic_dem(args.size, 5.0)
        np.savez(path, x_m=x, y_m=y, z_m=z)
        dem = read_dem(path)
        hm = dem.heightmap
        rng = np.random.default_rng(0)
        cells = [(float(rng.uniform(x[2], x[-3])), float(rng.uniform(y[2], y[-3])), float(rng.uniform(0, 360)))
                 for _ in range(args.sample)]
        start = time.perf_counter()
        for cx, cy, heading in cells:
            try:
                result = ObservativeProblem(rover, hm, x_m=cx, y_m=cy, yaw_deg=heading).solve()
                indicators_3d(result, rover)
            except RoverPinError:
                pass
        per_pose = args.sample / (time.perf_counter() - start)
        print(f"{'analyze --3d route, one pose at a time':<58s} {per_pose:>12,.2f} poses/s")
        start = time.perf_counter()
        for cx, cy, heading in cells[: max(args.sample // 4, 5)]:
            try:
                try:
                    q = settle(rover, hm, cx, cy, math.radians(heading))
                    stance = None
                except TerrainContactError:
                    q, gaps = settle_unilateral(rover, hm, cx, cy, math.radians(heading))
                    stance = np.abs(gaps) <= 1e-6 * np.array([w.radius_m for w in rover.wheels])
                ObservativeProblem(rover, hm, x_m=cx, y_m=cy, yaw_deg=heading, q=q, stance=stance).solve()
            except RoverPinError:
                pass
        before = max(args.sample // 4, 5) / (time.perf_counter() - start)
        print(f"{'the route before the batched settle (Gauss-Newton, SLSQP)':<58s} {before:>12,.2f} poses/s")
        gx, gy = grid(dem)
        headings = 360.0 * np.arange(args.headings) / args.headings
        source = ("juno", None, {"spatial": True})
        # the best torques (issue 38) on a 64 x 64 corner of the same DEM, and the split on the same corner
        corner_x, corner_y = gx[: min(64, gx.size)], gy[: min(64, gy.size)]
        rates = {}
        for traction in ("split", "best"):
            start = time.perf_counter()
            corner = traversability_map(rover, dem, corner_x, corner_y, headings, jobs=args.jobs, rover_source=source,
                                        traction=traction)
            rates[traction] = corner.poses / (time.perf_counter() - start)
        print(f"{'map with --traction best, ' + str(corner.poses) + ' poses':<58s} {rates['best']:>12,.0f} poses/s "
              f"(the split on the same poses: {rates['split']:,.0f})")
        print(f"map_best_torques_poses_per_s {rates['best']:.0f}")
        # the shipped rocker-bogie (issue 39): batched, on the same 64 x 64 corner at every heading (32 768 poses: a
        # worker's start, about 1 s, is then a tenth of the time, not a third as on 32 x 32), against the per-pose
        # route (analyze --3d's) on a sample of the same poses, in this run
        import rover_pin.maps.solver as solver

        bogie = load_rover("rocker_bogie", spatial=True)
        bogie_source = ("rocker_bogie", None, {"spatial": True})
        start = time.perf_counter()
        articulated = traversability_map(bogie, dem, corner_x, corner_y, headings, jobs=args.jobs,
                                         rover_source=bogie_source)
        articulated_rate = articulated.poses / (time.perf_counter() - start)
        local = hm.local_frame()
        sample = [(cx - local.origin_m[0], cy - local.origin_m[1], math.radians(h)) for cx, cy, h in cells[:10]]
        solver.BATCH_ARTICULATED = False
        one = solver._Solver(bogie, local, 0.0, None, None, False, "best")
        start = time.perf_counter()
        one(*(np.array(v) for v in zip(*sample)))
        per_pose_rate = len(sample) / (time.perf_counter() - start)
        solver.BATCH_ARTICULATED = True
        print(f"{'rocker-bogie map, ' + str(articulated.poses) + ' poses on ' + str(args.jobs) + ' process(es)':<58s} "
              f"{articulated_rate:>12,.0f} poses/s (the per-pose route in this run: {per_pose_rate:,.1f})")
        print(f"map_articulated_poses_per_s {articulated_rate:.0f}")
        start = time.perf_counter()
        result = traversability_map(rover, dem, gx, gy, headings, jobs=args.jobs, rover_source=source)
        seconds = time.perf_counter() - start
        summary = result.summary()
        print(f"{'map: ' + str(result.poses) + ' poses on ' + str(args.jobs) + ' process(es)':<58s} "
              f"{result.poses / seconds:>12,.0f} poses/s ({seconds:.1f} s; placed {summary['placed']}, "
              f"traversable {summary['traversable']})")
        print(f"map_poses_per_s {result.poses / seconds:.0f}")


if __name__ == "__main__":
    main()
