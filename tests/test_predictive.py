"""Predictive simulation: balances in the constant-acceleration window, static start, slopes, speed control,
failure, wheel spin balance, run files and the simulate CLI contract."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from rover_pin.observative import split_weights
from rover_pin.predictive.drive import SpeedDrive, trapezoid
from rover_pin.predictive.dynamics import PredictiveModel
from rover_pin.predictive.runfile import RunFileError, load_run, save_run
from rover_pin.predictive.simulate import run_simulation, summarize
from rover_pin.terrain import Slope
from rover_pin.terramechanics import load_soil
from tests.conftest import URDF_DIR

G = 9.81


@pytest.fixture(scope="module")
def paper_run(rover2d):
    model = PredictiveModel(rover2d, Slope(0.0), load_soil("paper-table1"), trapezoid(split_weights(rover2d)))
    run = run_simulation(model, 13.0)
    return model, run, summarize(run, model)


def test_balances_in_the_constant_acceleration_window(paper_run, rover2d):
    _, run, summary = paper_run
    assert not run.partial
    t0, t1 = summary["window_s"]
    assert 2.0 <= t0 <= 2.6 and t1 == pytest.approx(12.0)
    mass, accel = rover2d.total_mass_kg, summary["accel_mean_m_s2"]
    assert accel > 0.05
    tangential = sum(w["tangential_mean_N"] for w in summary["wheels"])
    normal = sum(w["normal_mean_N"] for w in summary["wheels"])
    assert tangential == pytest.approx(mass * accel, rel=0.01)
    assert normal == pytest.approx(mass * G, rel=0.01)
    for w in summary["wheels"]:
        assert 0 < w["slip_mean"] < 0.5 and 0 < w["sinkage_mean_m"] < 0.15


def test_wheel_spin_balance_drive_torque_against_soil_torque(paper_run, rover2d):
    # I_w d(omega)/dt = T_drive - T_r for each wheel (about +y), checked on the run's own series.
    _, run, summary = paper_run
    t0, t1 = summary["window_s"]
    inside = (run.t >= t0) & (run.t <= t1)
    for k, wheel in enumerate(rover2d.wheels):
        inertia = rover2d.model.inertias[wheel.joint_id].inertia[1, 1]
        omega = run.v[:, wheel.idx_v] * wheel.axis_sign
        omega_dot = np.gradient(omega, run.t)
        residual = run.drive_torque_Nm[:, k] - run.resisting_torque_Nm[:, k] - inertia * omega_dot
        assert np.abs(residual[inside]).mean() < 0.01 * run.drive_torque_Nm[inside, k].mean()


def test_observative_reactions_at_the_mean_acceleration(paper_run, rover2d):
    _, _, summary = paper_run
    from rover_pin.observative import analyze

    expected = analyze(rover2d, accel_m_s2=summary["accel_mean_m_s2"], alpha=1.0)
    for got, want in zip(summary["observative"], expected.wheels):
        assert got["tangential_N"] == pytest.approx(want.tangential_N, rel=1e-9)
    assert sum(o["tangential_N"] for o in summary["observative"]) == pytest.approx(
        sum(w["tangential_mean_N"] for w in summary["wheels"]), rel=0.01)  # both carry M a


def test_static_equilibrium_start_has_no_transient(paper_run):
    _, run, _ = paper_run
    before = run.t <= 1.0  # the torque starts at 1 s
    # Within the integrator's absolute tolerance (1e-5) of rest: no drop, no creep.
    assert np.abs(run.q[before] - run.q[0]).max() < 1e-6
    assert np.abs(run.v[before]).max() < 1e-5
    assert np.abs(run.sinkage_m[before] - run.sinkage_m[0]).max() < 1e-6


def test_uphill_is_slower_than_downhill(rover2d):
    results = {}
    for slope in (-2.0, 0.0, 2.0):
        model = PredictiveModel(rover2d, Slope(slope), load_soil("paper-table1"), trapezoid(split_weights(rover2d)))
        run = run_simulation(model, 7.0)
        summary = summarize(run, model, window_s=(3.0, 7.0), observative=False)
        results[slope] = summary
        along = sum(w["tangential_mean_N"] for w in summary["wheels"])
        # Along the slope: sum of net tangential forces - M g sin(theta) = M a.
        mass = rover2d.total_mass_kg
        assert along - mass * G * np.sin(np.radians(slope)) == pytest.approx(mass * summary["accel_mean_m_s2"],
                                                                             abs=0.01 * mass * G * 0.05)
    assert results[2.0]["accel_mean_m_s2"] < results[0.0]["accel_mean_m_s2"] < results[-2.0]["accel_mean_m_s2"]
    assert results[2.0]["wheels"][0]["slip_mean"] > results[-2.0]["wheels"][0]["slip_mean"]


def test_speed_controlled_run_carries_the_drawbar_load(juno):
    drive = SpeedDrive(0.5, drawbar_N=200.0)
    model = PredictiveModel(juno, Slope(0.0), load_soil("lunar-nominal"), drive)
    run = run_simulation(model, 8.0)
    summary = summarize(run, model)
    assert not run.partial
    inside = run.t >= summary["window_s"][0]
    for wheel in juno.wheels:
        assert run.v[inside, wheel.idx_v] * wheel.axis_sign == pytest.approx(0.5, abs=1e-9)
    assert abs(summary["accel_mean_m_s2"]) < 1e-3
    assert sum(w["tangential_mean_N"] for w in summary["wheels"]) == pytest.approx(200.0, rel=0.01)
    assert sum(w["normal_mean_N"] for w in summary["wheels"]) == pytest.approx(juno.total_mass_kg * G, rel=0.01)
    # the motor torques that hold the speed carry the soil's resisting torques
    assert run.drive_torque_Nm[inside].mean(axis=0) == pytest.approx(run.resisting_torque_Nm[inside].mean(axis=0),
                                                                       rel=0.02)


def test_run_file_round_trip_and_refusals(paper_run, tmp_path):
    model, run, summary = paper_run
    path = tmp_path / "run.npz"
    save_run(run, path, summary)
    back = load_run(path)
    np.testing.assert_array_equal(back.q, run.q)
    np.testing.assert_array_equal(back.normal_N, run.normal_N)
    assert back.urdf_sha256 == run.urdf_sha256 and back.urdf_text == run.urdf_text
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(path.read_bytes()[:500])
    with pytest.raises(RunFileError, match="corrupt"):
        load_run(corrupt)
    import io
    import json as _json

    with np.load(path) as data:
        contents = {k: data[k] for k in data.files}
    meta = _json.loads(str(contents["meta"]))
    meta["format_version"] = 0
    contents["meta"] = np.array(_json.dumps(meta))
    buffer = io.BytesIO()
    np.savez(buffer, **contents)
    old = tmp_path / "old.npz"
    old.write_bytes(buffer.getvalue())
    with pytest.raises(RunFileError, match="format version 0"):
        load_run(old)


SUMMARY_KEYS = {"rover", "soil", "total_mass_kg", "sim_duration_s", "integration_wall_s", "window_s",
                "accel_mean_m_s2", "wheels", "observative"}


def test_simulate_cli_contract(cli, tmp_path):
    out = tmp_path / "run.npz"
    result = cli("simulate", URDF_DIR / "rover2d.urdf", "--soil", "paper-table1", "--duration", "5", "--out", out,
                 "--csv", "--json", "--window", "3:5")
    assert result.status == 0, result.stderr
    data = json.loads(result.stdout)
    assert SUMMARY_KEYS <= set(data)
    assert data["window_s"] == [3.0, 5.0] and data["soil"] == "paper-table1"
    for wheel in data["wheels"]:
        assert {"joint", "tangential_mean_N", "normal_mean_N", "slip_mean", "sinkage_mean_m"} <= set(wheel)
    for wheel in data["observative"]:
        assert {"joint", "tangential_N", "normal_N"} <= set(wheel)
    assert out.exists() and (tmp_path / "run.csv").exists()
    assert load_run(out).t[-1] == pytest.approx(5.0)


def test_failed_run_exits_3_with_a_partial_file(cli, tmp_path):
    soil = tmp_path / "mud.toml"
    soil.write_text("[soil]\nn = 1.0\nc_Pa = 100\nphi_deg = 20\nkc_N_m_n1 = 100\nkphi_N_m_n2 = 4e4\nK_m = 0.02\n")
    out = tmp_path / "fail.npz"
    result = cli("simulate", URDF_DIR / "juno.urdf", "--soil", soil, "--out", out)
    assert result.status == 3
    message = result.stderr.strip().splitlines()
    assert len(message) == 1 and "t = 0.000 s" in message[0] and "front_left_wheel_joint" in message[0]
    assert load_run(out).partial


def test_run_failing_while_driving(rover2d, tmp_path):
    # Strong enough to hold the rover at rest (symmetric contact) but not once moving (front contact only).
    from rover_pin.terramechanics import Soil

    soil = Soil("soft", 1.0, 200.0, 25.0, 0.0, 6e4, 0.02)
    model = PredictiveModel(rover2d, Slope(0.0), soil, trapezoid(split_weights(rover2d), peak_Nm=30.0))
    run = run_simulation(model, 6.0)
    assert run.partial and "sank" in run.failure
    assert 1.0 < run.t[-1] < 6.0  # it failed while driving, and what came before was kept


@pytest.mark.parametrize("args, fragment", [
    (["--soil", "nope"], "known soils"),
    (["--duration", "-1"], "must be > 0"),
    (["--out", "/nonexistent/dir/run.npz"], "does not exist"),
])
def test_simulate_bad_input(cli, tmp_path, args, fragment):
    argv = {"--soil": "paper-table1", "--out": str(tmp_path / "run.npz")}
    argv.update(dict(zip(args[::2], args[1::2])))
    flat = [x for kv in argv.items() for x in kv]
    result = cli("simulate", URDF_DIR / "rover2d.urdf", *flat)
    assert result.status == 2 and fragment in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not os.listdir(tmp_path)


def test_simulate_bad_files(cli, tmp_path):
    profiles = {"back.csv": "t_s,T_Nm\n0,0\n2,1\n1,2\n", "nan.csv": "0,0\n1,nan\n2,1\n"}
    for name, text in profiles.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "soil.toml").write_text("[soil\n")
    (tmp_path / "bad.urdf").write_text("<robot name='x'><link name='a'/></robot>")
    cases = [(["--torque-profile", tmp_path / "back.csv"], "strictly increasing"),
             (["--torque-profile", tmp_path / "nan.csv"], "NaN"),
             (["--soil", tmp_path / "soil.toml"], "malformed TOML")]
    before = sorted(os.listdir(tmp_path))
    for extra, fragment in cases:
        argv = ["simulate", URDF_DIR / "rover2d.urdf", "--soil", "paper-table1", "--out", tmp_path / "r.npz"]
        if extra[0] == "--soil":
            argv[3] = extra[1]
        else:
            argv += extra
        result = cli(*argv)
        assert result.status == 2 and fragment in result.stderr, result.stderr
    result = cli("simulate", tmp_path / "bad.urdf", "--soil", "paper-table1", "--out", tmp_path / "r.npz")
    assert result.status == 2 and "no wheels" in result.stderr
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("columns", [False, True])
def test_wong_reece_contact_near_rest_is_the_blended_and_travelling_contacts(columns):
    """Near rest (Wong-Reece) one call of the full model on the blended states and then on the travelling ones gives
    F_t, F_n, T_r of wheel_forces at the blend and R_c of wheel_forces at motion 1, state by state (driving and
    skid, one soil or soil columns)."""
    from rover_pin.predictive.dynamics import _contact_forces
    from rover_pin.terramechanics import LIBRARY, wheel_forces
    from rover_pin.terramechanics.soil_columns import soil_columns

    rng = np.random.default_rng(23)
    n = 40
    z, i = rng.uniform(0.002, 0.08, n), rng.uniform(-0.8, 0.8, n)
    zd, c, s = rng.normal(0.0, 0.02, n), rng.uniform(0.0, 600.0, n), rng.uniform(0.0, 1.0, n)
    soil = (soil_columns([LIBRARY["dry-sand"], LIBRARY["lete-sand"]], rng.integers(0, 2, n)) if columns
            else LIBRARY["lete-sand"])
    ft, rc, fn, tr = _contact_forces(soil, 0.1, 0.08, z, i, zd, c, s, "wong-reece")
    blended = wheel_forces(soil, 0.1, 0.08, z, i, zd, model="wong-reece", damping_Ns_m=c, check=False, motion=s)
    travelling = wheel_forces(soil, 0.1, 0.08, z, i, model="wong-reece", check=False, motion=np.ones(n))
    for value, ref in ((ft, blended.traction_N), (rc, travelling.compaction_resistance_N), (fn, blended.normal_N),
                       (tr, blended.resisting_torque_Nm)):
        np.testing.assert_allclose(value, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
