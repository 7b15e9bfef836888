"""Benchmark the observative KKT path on rover2d through the Python API, on one core, beside the closed form.

Prints the rate of each path; then the 3-D analysis on the shipped six-wheel rocker-bogie (``evaluations_3d_per_s
N``, batched, beside one solve() call each); the last line is the planar batch API's rate: ``evaluations_per_s N``.
An evaluation is one observative solve (reactions, drive torque and determinacy for one acceleration and split).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from rover_pin.closed_form import two_wheel_reactions  # noqa: E402
from rover_pin.model import load_rover  # noqa: E402
from rover_pin.observative import ObservativeProblem, analyze, split_weights  # noqa: E402
from rover_pin.urdf_build import TwoWheelParams  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def rate(label, count, seconds):
    print(f"{label:<58s} {count / seconds:>12,.0f} /s")
    return count / seconds


def main():
    rover = load_rover(ROOT / "urdf" / "rover2d.urdf")
    rng = np.random.default_rng(0)
    n_single, n_batch = 2000, 100_000
    accels = rng.uniform(-1, 1, n_batch)
    alphas = rng.uniform(0, 3, n_batch)

    start = time.perf_counter()
    for k in range(50):
        analyze(rover, accel_m_s2=accels[k], alpha=alphas[k])
    rate("analyze() incl. settling, one call each", 50, time.perf_counter() - start)

    problem = ObservativeProblem(rover)
    weights = np.array([split_weights(rover, alpha=a) for a in alphas[:n_single]])
    start = time.perf_counter()
    for k in range(n_single):
        problem.solve(accel_m_s2=accels[k], weights=weights[k])
    rate("ObservativeProblem.solve(), one call each", n_single, time.perf_counter() - start)

    all_weights = np.stack([1 / (1 + alphas), alphas / (1 + alphas)], axis=1)
    start = time.perf_counter()
    out = problem.solve_batch("accel", accels, all_weights)
    batch = rate(f"ObservativeProblem.solve_batch(), {n_batch} at once", n_batch, time.perf_counter() - start)

    params = TwoWheelParams()
    start = time.perf_counter()
    closed = two_wheel_reactions(params, accels, alphas)
    rate(f"closed_form.two_wheel_reactions(), {n_batch} at once", n_batch, time.perf_counter() - start)
    error = np.max(np.abs(out["tangential_N"] - np.stack(closed["tangential_N"], axis=1)))
    print(f"max |KKT - closed form| tangential over the batch: {error:.2e} N")
    batch_3d = bench_3d(rng)
    stance_3d = bench_stance(rng)
    print(f"evaluations_3d_per_s {batch_3d:.0f}")
    print(f"evaluations_3d_three_wheel_stance_per_s {stance_3d:.0f}")
    print(f"evaluations_per_s {batch:.0f}")


def bench_3d(rng) -> float:
    """The 3-D analysis on the shipped six-wheel rocker-bogie: states (settle, SVD) and batched solves."""
    from rover_pin.observative import ObservativeProblem
    from rover_pin.terrain import Plane

    rover = load_rover("rocker_bogie", spatial=True)
    start = time.perf_counter()
    problems = [ObservativeProblem(rover, Plane(rng.uniform(-15, 15)), yaw_deg=rng.uniform(0, 360)) for _ in range(20)]
    rate("3-D ObservativeProblem() per state (settle, terms, SVD), 6 wheels", 20, time.perf_counter() - start)
    problem = problems[0]
    start = time.perf_counter()
    for accel in rng.uniform(-1, 1, 500):
        problem.solve(accel_m_s2=float(accel))
    rate("3-D ObservativeProblem.solve(), one call each", 500, time.perf_counter() - start)
    n = 100_000
    accels, shares = rng.uniform(-1, 1, n), rng.dirichlet(np.ones(6), n)
    start = time.perf_counter()
    out = problem.solve_batch("accel", accels, shares)
    batch = rate(f"3-D ObservativeProblem.solve_batch(), {n} at once, 6 wheels", n, time.perf_counter() - start)
    check = problem.solve(accel_m_s2=float(accels[7]), weights=shares[7])
    print(f"batch against single 3-D solve: {np.max(np.abs(out['normal_N'][7] - check.normal_N())):.2e} N")
    return batch


def bench_stance(rng) -> float:
    """Unilateral contact: Juno on a 12 cm mound under its front-left wheel rests on three wheels (the fourth
    lifted). The settle per new pose (ObservativeProblem(): the exact rigid rest pose, terms, SVD), the batched rest
    poses of the maps (RigidPoses.rest over 4 096 poses), and batched solves at that stance."""
    from rover_pin.poses import RigidPoses
    from rover_pin.observative import ObservativeProblem
    from rover_pin.terrain import Heightmap

    x = np.arange(-3.0, 3.0001, 0.05)
    X, Y = np.meshgrid(x, x)
    mound = Heightmap(x, x, 0.12 * np.exp(-((X - 0.40) ** 2 + (Y - 0.70) ** 2) / (2 * 0.3**2)), source="mound")
    rover = load_rover("juno", spatial=True)
    offsets = rng.uniform(-0.05, 0.05, (20, 2))
    start = time.perf_counter()
    problems = [ObservativeProblem(rover, mound, x_m=float(dx), y_m=float(dy)) for dx, dy in offsets]
    rate("3-D settle per new pose on a mound (rigid rest pose, terms, SVD)", 20, time.perf_counter() - start)
    poses = RigidPoses(rover, mound)
    px, py = rng.uniform(-0.5, 0.5, (2, 4096))
    start = time.perf_counter()
    found = poses.rest(px, py, rng.uniform(-0.3, 0.3, 4096))
    rate(f"3-D batched rest poses on the mound, 4096 at once ({found.stands.mean():.0%} stand)", 4096,
         time.perf_counter() - start)
    problem = problems[0]
    stance = [w.joint for w, on in zip(rover.wheels, problem.settled_stance) if on]
    n = 100_000
    accels, shares = rng.uniform(-0.5, 0.5, n), rng.dirichlet(np.ones(4), n)
    start = time.perf_counter()
    out = problem.solve_batch("accel", accels, shares)
    batch = rate(f"3-D solve_batch() on {len(stance)} wheels (one lifted), {n} at once", n,
                 time.perf_counter() - start)
    check = problem.solve(accel_m_s2=float(accels[7]), weights=shares[7])
    print(f"batch against single 3-D solve at that stance: {np.max(np.abs(out['normal_N'][7] - check.normal_N())):.2e} N")
    return batch


if __name__ == "__main__":
    main()
