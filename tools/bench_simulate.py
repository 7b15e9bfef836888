"""Benchmark rover-pin simulate on rover2d (the paper's 13 s manoeuvre, Table 1 soil), on one core.

Beside it, in the same run, a straightforward reference: the same equations integrated by scipy.solve_ivp, with
the soil forces of every right-hand side computed by scipy.integrate.quad (adaptive) instead of rover-pin's fixed
vectorised quadrature. Prints both real-time factors (simulated time / integration wall time), the agreement of the
mean acceleration, and as its last line ``realtime_factor N`` (rover-pin).

3-D: Juno traversing a 10 deg cross-slope on dry sand (heading 90, speed control 0.5 rad/s, 10 s, the issue's
command), integrated by BDF, beside the same run integrated by LSODA (the planar runs' integrator) as its reference;
printed as ``realtime_factor_3d N`` on the line before the last.

Usage: python tools/bench_simulate.py [--reference-duration S]   (default: the reference runs the first 4 s)
"""

import argparse
import math
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.integrate import quad  # noqa: E402

import rover_pin.predictive.dynamics as dynamics  # noqa: E402
from rover_pin.model import load_rover  # noqa: E402
from rover_pin.observative import split_weights  # noqa: E402
from rover_pin.predictive.drive import trapezoid  # noqa: E402
from rover_pin.predictive.simulate import run_simulation, summarize  # noqa: E402
from rover_pin.terrain import Slope  # noqa: E402
from rover_pin.terramechanics import load_soil  # noqa: E402
from rover_pin.terramechanics.wheel import WheelForces, speed_ratio  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def quad_wheel_forces(soil, r, b, sinkage_m, slip, sinkage_rate_m_s=0.0, model="bekker", damping_Ns_m=0.0,
                      rear_angle=None, check=True, motion=None, lug_height_m=0.0, rut=None):
    """Bekker forces by adaptive quadrature, one state at a time (the reference's force model: smooth wheels on
    virgin soil, which is what the benchmark's runs are)."""
    if lug_height_m or rut is not None:
        raise ValueError("the quad reference models smooth wheels on virgin soil only")
    z, i, zd = (np.atleast_1d(np.asarray(a, float)) for a in (sinkage_m, slip, sinkage_rate_m_s))
    s = np.ones_like(z) if motion is None else np.atleast_1d(np.asarray(motion, float))
    c = np.broadcast_to(np.asarray(damping_Ns_m, float), z.shape)
    k, tan_phi = soil.modulus(b), math.tan(math.radians(soil.phi_deg))
    out = np.zeros((6, z.size))
    for n in range(z.size):
        t1 = math.acos(1 - z[n] / r)
        t2 = -(1 - s[n]) * t1
        rho = float(speed_ratio(i[n]))

        def sigma(th, t1=t1):
            return k * max(r * (math.cos(th) - math.cos(t1)), 0.0) ** soil.n

        def tau(th, t1=t1, slip=s[n], rho=rho):
            j = slip * r * ((t1 - th) - rho * (math.sin(t1) - math.sin(th)))
            return (soil.c_Pa + sigma(th) * tan_phi) * math.copysign(1.0, j) * -math.expm1(-abs(j) / soil.K_m)

        opts = dict(epsrel=1e-9, limit=200)
        out[0, n], out[1, n] = t1, t2
        out[2, n] = r * b * quad(lambda th: sigma(th) * math.sin(th), t2, t1, **opts)[0]
        out[3, n] = r * b * quad(lambda th: tau(th) * math.cos(th), t2, t1, **opts)[0]
        out[4, n] = r * b * quad(lambda th: tau(th) * math.sin(th) + sigma(th) * math.cos(th), t2, t1, **opts)[0]
        out[4, n] += c[n] * zd[n]
        out[5, n] = r * r * b * quad(tau, t2, t1, **opts)[0]
    return WheelForces(out[0], out[1], np.zeros(z.size), out[2], out[3], out[4], out[5])


def quad_blended_forces(soil, r, b, sinkage_m, slip, sinkage_rate_m_s, damping_Ns_m, blend):
    """The contact near rest by adaptive quadrature (the reference of rest_contact.blended_bekker_forces): F_t,
    F_n, T_r of the contact blended toward rest, R_c of the travelling contact."""
    blended = quad_wheel_forces(soil, r, b, sinkage_m, slip, sinkage_rate_m_s, damping_Ns_m=damping_Ns_m,
                                motion=blend)
    travelling = quad_wheel_forces(soil, r, b, sinkage_m, slip, np.zeros(np.size(sinkage_m)))
    return blended.traction_N, travelling.compaction_resistance_N, blended.normal_N, blended.resisting_torque_Nm


def simulate(duration_s, reference=False):
    """rover2d's manoeuvre; ``reference``: every soil force by adaptive quadrature (both of rover-pin's paths)."""
    rover = load_rover(ROOT / "urdf" / "rover2d.urdf")
    originals = dynamics.wheel_forces, dynamics.blended_bekker_forces
    if reference:
        dynamics.wheel_forces, dynamics.blended_bekker_forces = quad_wheel_forces, quad_blended_forces
    try:
        model = dynamics.PredictiveModel(rover, Slope(0.0), load_soil("paper-table1"),
                                         trapezoid(split_weights(rover)))
        run = run_simulation(model, duration_s)
    finally:
        dynamics.wheel_forces, dynamics.blended_bekker_forces = originals
    return run, model


def simulate_3d(method=None):
    from rover_pin.predictive.drive import SpeedDrive
    from rover_pin.predictive.dynamics3d import PredictiveModel3D
    from rover_pin.terrain import Plane

    rover = load_rover(ROOT / "urdf" / "juno.urdf", spatial=True)
    model = PredictiveModel3D(rover, Plane(10.0), load_soil("dry-sand"), SpeedDrive(0.5), yaw_deg=90.0)
    return run_simulation(model, 10.0, method=method), model


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference-duration", type=float, default=4.0, help="simulated seconds of the reference")
    args = parser.parse_args()
    best = None
    for _ in range(7):  # best of seven: the machine's noise only ever slows a run down (one best of three on a
        # clean clone measured 79, the next 117)
        run, model = simulate(13.0)
        best = run if best is None or run.integration_wall_s < best.integration_wall_s else best
    summary = summarize(best, model, observative=False)
    factor = best.t[-1] / best.integration_wall_s
    print(f"rover-pin:  13.0 s simulated in {best.integration_wall_s:.3f} s ({best.rhs_calls} right-hand sides), "
          f"real-time factor {factor:.1f}, mean acceleration {summary['accel_mean_m_s2']:.6f} m/s^2")
    ref, _ = simulate(args.reference_duration, reference=True)
    ref_factor = ref.t[-1] / ref.integration_wall_s
    ours_short, _ = simulate(args.reference_duration)
    difference = np.abs(ref.forward_speed_m_s - ours_short.forward_speed_m_s).max()
    print(f"reference (solve_ivp + quad): {ref.t[-1]:.1f} s simulated in {ref.integration_wall_s:.2f} s, "
          f"real-time factor {ref_factor:.2f}; rover-pin is {factor / ref_factor:.0f}x faster")
    print(f"largest forward-speed difference to the reference over {args.reference_duration:g} s: {difference:.2e} m/s")
    best3d = min((simulate_3d()[0] for _ in range(3)), key=lambda r: r.integration_wall_s)
    factor3d = best3d.t[-1] / best3d.integration_wall_s
    lsoda, model3d = simulate_3d("LSODA")
    lsoda_factor = lsoda.t[-1] / lsoda.integration_wall_s
    drift = summarize(best3d, model3d, observative=False)["lateral_drift_m"]
    drift_ref = summarize(lsoda, model3d, observative=False)["lateral_drift_m"]
    print(f"3-D Juno, 10 deg cross-slope: {best3d.t[-1]:.1f} s simulated in {best3d.integration_wall_s:.3f} s "
          f"({best3d.rhs_calls} right-hand sides), real-time factor {factor3d:.1f}; reference LSODA "
          f"{lsoda_factor:.1f} ({lsoda.rhs_calls} right-hand sides); drift {drift:.5f} m against {drift_ref:.5f} m")
    print(f"realtime_factor_3d {factor3d:.1f}")
    print(f"realtime_factor {factor:.1f}")


if __name__ == "__main__":
    main()
