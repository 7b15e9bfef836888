"""3-D predictive dynamics: the planar limit, global force and moment balances against Pinocchio's centroidal
momentum, mirror symmetry, cross-slope drift, skid-steer turning in place, and the simulate --3d contract."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rover_pin.observative import split_weights
from rover_pin.predictive.drive import SpeedDrive, skid_steer, trapezoid
from rover_pin.predictive.dynamics import PredictiveModel
from rover_pin.predictive.dynamics3d import PredictiveModel3D
from rover_pin.predictive.runfile import load_run, save_run
from rover_pin.predictive.simulate import run_simulation, summarize
from rover_pin.terrain import Slope
from rover_pin.terrain import Plane
from rover_pin.terramechanics import load_soil
from tests.conftest import URDF_DIR

SOIL = load_soil("dry-sand")


@pytest.fixture(scope="module")
def juno3d():
    from rover_pin.model import load_rover

    return load_rover(URDF_DIR / "juno.urdf", spatial=True)


def traverse(rover, slope_deg, heading_deg, duration_s=6.0, drive=None):
    model = PredictiveModel3D(rover, Plane(slope_deg), SOIL, drive or SpeedDrive(0.5), yaw_deg=heading_deg)
    run = run_simulation(model, duration_s)
    assert not run.partial, run.failure
    return model, run, summarize(run, model)


@pytest.fixture(scope="module")
def cross_slopes(juno3d):
    return {heading: traverse(juno3d, 10.0, heading) for heading in (90.0, -90.0)}


def test_straight_on_flat_soil_reproduces_the_planar_run(juno, juno3d):
    # A left/right symmetric rover driving straight: the 3-D run is the planar one, with no drift and no yaw.
    drive = trapezoid(split_weights(juno), peak_Nm=400.0)
    planar_model = PredictiveModel(juno, Slope(0.0), SOIL, drive)
    planar = summarize(run_simulation(planar_model, 13.0), planar_model)
    spatial_model = PredictiveModel3D(juno3d, Plane(0.0), SOIL, drive)
    spatial_run = run_simulation(spatial_model, 13.0)
    spatial = summarize(spatial_run, spatial_model)
    assert planar["accel_mean_m_s2"] > 0.02  # the comparison is about a real acceleration
    assert spatial["accel_mean_m_s2"] == pytest.approx(planar["accel_mean_m_s2"], rel=5e-3)
    for mine, theirs in zip(spatial["wheels"], planar["wheels"]):
        assert mine["joint"] == theirs["joint"]
        for key in ("slip_mean", "sinkage_mean_m", "normal_mean_N"):
            assert mine[key] == pytest.approx(theirs[key], rel=5e-3), key
        assert abs(mine["lateral_mean_N"]) < 1e-6 * theirs["normal_mean_N"]
    assert abs(spatial["lateral_drift_m"]) < 1e-5 and abs(spatial["yaw_change_deg"]) < 1e-4  # integrator noise
    assert np.max(np.abs(spatial_run.com_in_world_m[:, 1])) < 1e-6


def _balance_residuals(model, run, k):
    """(force, moment) residuals [N], [N·m] of Newton-Euler for the whole rover at sample k."""
    import pinocchio as pin

    m, d = model.rover.model, model.rover.new_data()
    q, v, t = run.q[k], run.v[k], run.t[k]
    u = v[model.independent]
    a, state, _ = model.acceleration(t, q, u)
    pin.computeCentroidalMomentumTimeVariation(m, d, q, v, a)
    rate = d.dhg  # the rate of the momentum about the COM (world axes)
    com = d.com[0]
    mass = model.rover.total_mass_kg
    weight = mass * np.array(m.gravity.linear)
    force = state.forces_in_world_N.sum(axis=0) + weight
    lever = state.centers_in_world_m - com
    moment = (np.cross(lever, state.forces_in_world_N) + state.moments_in_world_Nm).sum(axis=0)
    return force - rate.linear, moment - rate.angular, np.abs(weight).max()


def test_force_and_moment_balances_against_the_centroidal_momentum(cross_slopes):
    model, run, summary = cross_slopes[90.0]
    t0, t1 = summary["window_s"]
    samples = np.flatnonzero((run.t >= t0) & (run.t <= t1))[::25]
    for k in samples:
        force, moment, scale = _balance_residuals(model, run, k)
        assert np.max(np.abs(force)) < 1e-8 * scale
        assert np.max(np.abs(moment)) < 1e-8 * scale
    # Over the window: the mean net external force equals m dv_com/dt from the recorded COM path (within 1 %).
    inside = (run.t >= t0) & (run.t <= t1)
    times, com = run.t[inside], run.com_in_world_m[inside]
    velocity = np.gradient(com, times, axis=0)
    mean_force = np.zeros(3)
    for k in np.flatnonzero(inside):
        _, state, _ = model.acceleration(run.t[k], run.q[k], run.v[k][model.independent])
        mean_force += state.forces_in_world_N.sum(axis=0)
    mean_force /= inside.sum()
    mass = model.rover.total_mass_kg
    net = mean_force + mass * np.array(model.rover.model.gravity.linear)
    expected = mass * (velocity[-1] - velocity[0]) / (times[-1] - times[0])
    scale = np.abs(mean_force).max()
    assert np.max(np.abs(net - expected)) < 0.01 * scale
    # the soil holds the rover on the slope: the lateral sum carries the weight's component along the slope
    assert summary["predictive_lateral_sum_N"] == pytest.approx(-mass * 9.81 * np.sin(np.radians(10.0)), rel=0.01)


def test_mirrored_traverses_drift_alike(cross_slopes):
    _, left_run, left = cross_slopes[90.0]   # left side downhill
    _, right_run, right = cross_slopes[-90.0]  # right side downhill
    assert left["lateral_drift_m"] > 0.0  # downhill is the rover's left
    assert right["lateral_drift_m"] == pytest.approx(-left["lateral_drift_m"], rel=1e-5)
    assert right["yaw_change_deg"] == pytest.approx(-left["yaw_change_deg"], rel=1e-4, abs=1e-6)
    mirror = [1, 0, 3, 2]  # front-left <-> front-right, rear-left <-> rear-right
    for k, wheel in enumerate(left["wheels"]):
        other = right["wheels"][mirror[k]]
        assert other["normal_mean_N"] == pytest.approx(wheel["normal_mean_N"], rel=1e-5)
        assert other["slip_mean"] == pytest.approx(wheel["slip_mean"], rel=1e-5)
        assert other["lateral_mean_N"] == pytest.approx(-wheel["lateral_mean_N"], rel=1e-5)
        assert other["slip_angle_mean_deg"] == pytest.approx(-wheel["slip_angle_mean_deg"], rel=1e-5)


def test_a_steeper_cross_slope_drifts_further_downhill(juno3d, cross_slopes):
    _, _, ten = cross_slopes[90.0]
    _, _, five = traverse(juno3d, 5.0, 90.0)
    assert 0.0 < five["lateral_drift_m"] < ten["lateral_drift_m"]
    assert 0.0 < five["drift_per_m"] < ten["drift_per_m"]
    # the downhill wheels carry more of the load
    assert ten["wheels"][0]["normal_mean_N"] > ten["wheels"][1]["normal_mean_N"]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_skid_steer_turns_in_place_with_the_commanded_sign(juno3d, sign):
    sides = [1.0 if w.y_in_chassis_m > 0 else -1.0 for w in juno3d.wheels]
    drive = skid_steer(sides, -0.4 * sign, 0.4 * sign)
    model, run, summary = traverse(juno3d, 0.0, 0.0, duration_s=5.0, drive=drive)
    assert sign * summary["yaw_rate_mean_deg_s"] > 1.0
    assert sign * summary["yaw_change_deg"] > 5.0
    moved = np.linalg.norm(run.com_in_world_m - run.com_in_world_m[0], axis=1).max()
    assert moved < min(w.radius_m for w in juno3d.wheels)
    assert not [w for w in summary["warnings"] if w["code"] == "stalled"]  # turning in place is not stalling


def test_a_yaw_rate_command_is_the_no_slip_side_speeds():
    drive = skid_steer([1, -1, 1, -1], omega_rad_s=1.0, yaw_rate_rad_s=0.2, track_m=1.0, radius_m=0.25)
    # omega_left/right = omega -/+ yaw_rate * track / (2 r) = 1 -/+ 0.4
    np.testing.assert_allclose(drive.wheel_omegas_rad_s, [0.6, 1.4, 0.6, 1.4], rtol=1e-14)


def test_run_file_round_trip_keeps_the_3d_series(cross_slopes, tmp_path):
    _, run, summary = cross_slopes[90.0]
    path = tmp_path / "run.npz"
    save_run(run, path, summary)
    back = load_run(path)
    assert back.spatial
    for name in ("lateral_N", "slip_angle_deg", "com_in_world_m", "q"):
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name))


def test_simulate_3d_cli_contract(cli, tmp_path):
    out = tmp_path / "t.npz"
    result = cli("simulate", str(URDF_DIR / "juno.urdf"), "--3d", "--soil", "dry-sand", "--slope", "10",
                 "--heading", "90", "--wheel-speed", "0.5", "--duration", "5", "--out", str(out), "--json")
    assert result.status == 0, result.stderr
    summary = json.loads(result.stdout)
    for key in ("lateral_drift_m", "yaw_change_deg", "wheels", "observative", "accel_mean_m_s2", "window_s"):
        assert key in summary
    assert summary["lateral_drift_m"] > 0.0
    for wheel in summary["wheels"]:
        assert {"lateral_mean_N", "slip_angle_mean_deg", "normal_mean_N", "slip_mean", "sinkage_mean_m"} <= set(wheel)
    assert {"lateral_N", "normal_N", "tangential_N"} <= set(summary["observative"][0])
    assert load_run(out).spatial
    bad = cli("simulate", "juno", "--soil", "dry-sand", "--heading", "90", "--out", str(tmp_path / "x.npz"))
    assert bad.status == 2 and "--heading" in bad.stderr and "--3d" in bad.stderr
    assert not (tmp_path / "x.npz").exists()


def test_traverse_study_drift_grows_with_the_cross_slope(cli, tmp_path):
    out = tmp_path / "traverse"
    result = cli("study", "traverse", str(URDF_DIR / "juno.urdf"), "--cross-slopes", "0:12:3", "--duration", "5",
                 "--out", str(out), "--json")
    assert result.status == 0, result.stderr
    study = json.loads(result.stdout)
    points = study["points"]
    assert [p["cross_slope_deg"] for p in points] == [0.0, 6.0, 12.0] and not any(p["failed"] for p in points)
    drift = [p["drift_per_m"] for p in points]
    assert abs(drift[0]) < 1e-5 and 0.0 < drift[1] < drift[2]
    share = [p["downhill_load_share"] for p in points]
    assert share[0] == pytest.approx(0.5, abs=1e-6) and share[0] < share[1] < share[2]
    # the observative lateral friction ratio is tan(slope) on a plane (the lateral reactions carry m g sin)
    for p in points:
        assert p["lateral_friction_ratio"] == pytest.approx(np.tan(np.radians(p["cross_slope_deg"])), abs=2e-3)
    assert study["rank_correlations"]["downhill_load_share"] == pytest.approx(1.0)
    assert "one-parameter sweep" in study["rank_correlation_notes"]["downhill_load_share"]
    assert (out / "traverse.png").stat().st_size > 10_000 and (out / "traverse.csv").read_text().count("\n") == 4
