"""Benchmark the vectorised wheel forces on one core, beside scipy.integrate.quad.

Wheel states are drawn over 0 < z < 0.9 r on the paper's soil (Table 1). Prints each path's rate (grousers and
multi-pass ruts too) and the largest relative difference to quad; the last line is the default model's rate (Bekker,
driving slips 0..1, the states a simulation evaluates), then the rate of grousered wheels in ruts (the multi-pass
path) and quad's, all measured in this run: ``wheel_states_per_s N multi_pass_grousers_states_per_s M
quad_states_per_s Q``.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.integrate import quad  # noqa: E402

from rover_pin.terramechanics import LIBRARY, Rut, stress_distribution, wheel_forces  # noqa: E402


def quad_state(soil, r, b, z, i, model="bekker"):
    theta1 = math.acos(1 - z / r)

    def stresses(th):
        sg, ta = stress_distribution(soil, r, b, z, i, np.array([th]), model)
        return sg[0], ta[0]

    rc = quad(lambda th: stresses(th)[0] * math.sin(th), 0, theta1, epsrel=1e-12, limit=500)[0]
    ft = quad(lambda th: stresses(th)[1] * math.cos(th), 0, theta1, epsrel=1e-12, limit=500)[0]
    fn = quad(lambda th: sum(v * w for v, w in zip(stresses(th), (math.cos(th), math.sin(th)))), 0, theta1,
              epsrel=1e-12, limit=500)[0]
    tr = quad(lambda th: stresses(th)[1], 0, theta1, epsrel=1e-12, limit=500)[0]
    return np.array([rc, ft, fn, r * tr]) * r * b


def timed(label, function, count, repeat=7):
    """Rate [states/s] of the best of ``repeat`` runs: the machine's noise only ever slows a run down (on this VM a
    run now and then takes 1.5 times as long)."""
    best = min(_time(function) for _ in range(repeat))
    print(f"{label:<55s} {count / best:>12,.0f} states/s")
    return count / best


def _time(function):
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def main():
    soil = LIBRARY["paper-table1"]
    r, b, n = 0.15, 0.10, 100_000
    rng = np.random.default_rng(0)
    z = r * rng.uniform(0.001, 0.9, n)
    slip = rng.uniform(0.0, 1.0, n)
    mixed = rng.uniform(-1.0, 1.0, n)

    bekker = timed("rover-pin bekker, driving slip, 100k states at once", lambda: wheel_forces(soil, r, b, z, slip), n)
    timed("rover-pin bekker, slip -1..1 (skid too), 100k", lambda: wheel_forces(soil, r, b, z, mixed), n)
    timed("rover-pin wong-reece, driving slip, 100k", lambda: wheel_forces(soil, r, b, z, slip, model="wong-reece"), n)
    timed("rover-pin bekker with grousers (h = 1 cm), 100k", lambda: wheel_forces(soil, r, b, z, slip,
                                                                            lug_height_m=0.01), n)
    depth = z * rng.uniform(0.5, 0.9, n)  # ruts of leading wheels, at their virgin peak stress
    rut = Rut(depth, soil.modulus(b) * depth**soil.n, rng.uniform(0.0, 0.02, n))
    multi_pass = timed("rover-pin bekker in a rut (multi-pass) with grousers, 100k",
                       lambda: wheel_forces(soil, r, b, z, slip, lug_height_m=0.01, rut=rut), n)

    m = 40
    start = time.perf_counter()
    refs = [quad_state(soil, r, b, z[k], slip[k]) for k in range(m)]
    quad_rate = m / (time.perf_counter() - start)
    print(f"{'scipy.integrate.quad (4 integrals per state)':<55s} {quad_rate:>12,.0f} states/s")
    f = wheel_forces(soil, r, b, z[:m], slip[:m])
    ours = np.stack([f.compaction_resistance_N, f.traction_N, f.normal_N, f.resisting_torque_Nm], axis=1)
    error = np.max(np.abs(ours - np.array(refs)) / np.abs(np.array(refs)))
    print(f"largest relative difference to quad over {m} states: {error:.1e}; speed-up {bekker / quad_rate:,.0f}x")
    print(f"wheel_states_per_s {bekker:.0f} multi_pass_grousers_states_per_s {multi_pass:.0f} "
          f"quad_states_per_s {quad_rate:.0f}")


if __name__ == "__main__":
    main()
