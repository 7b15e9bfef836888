"""Run files for everyone: named CSV columns, MATLAB export, `plot` and `summary` of a saved run.

Independent checks: each joint's angle column differentiated in time is its rate column (so the cos/sin unwrap and
the naming are right); the 3-D attitude columns against Pinocchio's own rotation-to-RPY; the recomputed window means
against numpy means of the stored series.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import ROOT


@pytest.fixture(scope="module")
def juno_run(tmp_path_factory):
    from tests.conftest import run_cli

    folder = tmp_path_factory.mktemp("juno")
    out = folder / "run.npz"
    result = run_cli("simulate", ROOT / "urdf" / "juno.urdf", "--soil", "dry-sand", "--peak", "400", "--duration",
                     "5", "--out", out, "--csv", "--mat", "--json")
    assert result.status == 0, result.stderr
    return out, json.loads(result.stdout)


def test_csv_has_named_columns_with_units(juno_run):
    out, _ = juno_run
    table = np.genfromtxt(out.with_suffix(".csv"), delimiter=",", names=True)
    names = table.dtype.names
    for name in ("t_s", "x_m", "z_m", "pitch_rad", "forward_speed_m_s", "front_left_wheel_joint_rad",
                 "front_left_wheel_joint_rad_s", "rear_right_wheel_joint_slip", "rear_right_wheel_joint_sinkage_m",
                 "front_left_wheel_joint_Ft_N", "front_left_wheel_joint_Rc_N", "front_left_wheel_joint_Fn_N",
                 "front_left_wheel_joint_Tr_Nm", "front_left_wheel_joint_drive_torque_Nm"):
        assert name in names
    assert not any(n.startswith("q") and n[1:].isdigit() for n in names)
    np.testing.assert_allclose(table["front_left_wheel_joint_DP_N"],
                               table["front_left_wheel_joint_Ft_N"] - table["front_left_wheel_joint_Rc_N"],
                               atol=1e-6)
    # the unwrapped angle's time derivative is the joint rate (central differences, 50 Hz samples)
    t, angle, rate = table["t_s"], table["front_left_wheel_joint_rad"], table["front_left_wheel_joint_rad_s"]
    assert angle[-1] > 2 * np.pi  # turned more than once: the unwrap is exercised
    np.testing.assert_allclose(np.gradient(angle, t)[2:-2], rate[2:-2], atol=2e-2 * np.abs(rate).max())
    np.testing.assert_allclose(np.gradient(table["x_m"], t)[2:-2], table["x_rate_m_s"][2:-2],
                               atol=2e-2 * np.abs(table["x_rate_m_s"]).max())


def test_mat_file_holds_the_same_columns(juno_run):
    from scipy.io import loadmat

    out, summary = juno_run
    mat = loadmat(out.with_suffix(".mat"))
    columns = [str(c[0]) for c in mat["columns"].ravel()]
    csv = np.genfromtxt(out.with_suffix(".csv"), delimiter=",", names=True)
    assert columns == list(csv.dtype.names)
    np.testing.assert_allclose(mat["data"][:, columns.index("pitch_rad")], csv["pitch_rad"], rtol=1e-8, atol=1e-12)
    series = mat["series"][0, 0]
    np.testing.assert_allclose(series["front_left_wheel_joint_slip"].ravel(), csv["front_left_wheel_joint_slip"],
                               rtol=1e-8, atol=1e-12)
    meta = json.loads(str(mat["meta_json"][0]))
    assert meta["summary"]["accel_mean_m_s2"] == pytest.approx(summary["accel_mean_m_s2"], rel=1e-12)


def test_summary_of_a_saved_run(cli, juno_run):
    out, summary = juno_run
    stored = json.loads(cli("summary", out, "--json").stdout)
    assert stored["accel_mean_m_s2"] == summary["accel_mean_m_s2"] and stored["observative"]
    again = cli("summary", out, "--window", "3:4.5", "--json")
    assert again.status == 0, again.stderr
    window = json.loads(again.stdout)
    assert window["window_s"] == [3.0, 4.5] and window["observative"] == [] and "observative_note" in window
    from rover_pin.predictive.runfile import load_run

    run = load_run(out)
    inside = (run.t >= 3.0 - 1e-9) & (run.t <= 4.5 + 1e-9)
    np.testing.assert_allclose(window["accel_mean_m_s2"],
                               np.polyfit(run.t[inside], run.forward_speed_m_s[inside], 1)[0], rtol=1e-12)
    for k, wheel in enumerate(window["wheels"]):
        assert wheel["slip_mean"] == pytest.approx(run.slip[inside, k].mean(), rel=1e-12)
        assert wheel["normal_mean_N"] == pytest.approx(run.normal_N[inside, k].mean(), rel=1e-12)
    text = cli("summary", out, "--window", "3:4.5").stdout
    assert "window 3.00-4.50 s" in text and "not recomputed" in text


def test_plot_draws_one_line_per_axle(cli, juno_run, tmp_path):
    from rover_pin.predictive.runfile import load_run
    from rover_pin.viz.run_figure import plot_run

    out, _ = juno_run
    labels = plot_run(load_run(out), tmp_path / "run.svg")
    assert labels == ["front (×2)", "rear (×2)"]  # the planar Juno's left and right wheels coincide
    for suffix in ("png", "pdf"):
        result = cli("plot", out, "--out", tmp_path / f"run.{suffix}")
        assert result.status == 0 and "front (×2)" in result.stdout
        assert (tmp_path / f"run.{suffix}").stat().st_size > 10_000
    png = (tmp_path / "run.png").read_bytes()
    import struct

    width, height = struct.unpack(">II", png[16:24])
    assert width >= 1500  # 200 dpi on a 9.5 in wide figure
    bad = cli("plot", out, "--out", tmp_path / "run.jpg")
    assert bad.status == 2 and "--out" in bad.stderr and "Traceback" not in bad.stderr


def test_wheel_groups_merge_only_coinciding_curves():
    from rover_pin.viz.style import axle_label, wheel_groups

    base = np.linspace(0, 1, 50)[:, None]
    same = np.hstack([base, base, 2 * base, 2 * base + 1e-3])
    assert wheel_groups(["a", "b", "c", "d"], same) == [[0, 1], [2], [3]]
    assert axle_label(["middle_left_wheel_joint", "middle_right_wheel_joint"]) == "middle (×2)"
    assert axle_label(["front_wheel_joint"]) == "front"


def test_bad_run_files_are_refused_in_one_line(cli, tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    for command in ("plot", "summary"):
        result = cli(command, junk)
        assert result.status == 2 and "Traceback" not in result.stderr and len(result.stderr.splitlines()) == 1


def test_spatial_attitude_columns_match_pinocchio(tmp_path, cli):
    import pinocchio as pin

    from rover_pin.predictive.runfile import load_run
    from rover_pin.predictive.runtable import run_columns

    out = tmp_path / "run3d.npz"
    result = cli("simulate", ROOT / "urdf" / "juno.urdf", "--3d", "--soil", "dry-sand", "--slope", "10",
                 "--heading", "60", "--wheel-speed", "1", "--duration", "2.5", "--out", out)
    assert result.status == 0, result.stderr
    run = load_run(out)
    names, table = run_columns(run)
    for k in range(0, len(run.t), 25):
        rpy = pin.rpy.matrixToRpy(pin.Quaternion(run.q[k, 3:7]).toRotationMatrix())
        got = table[k, [names.index("roll_rad"), names.index("pitch_rad"), names.index("yaw_rad")]]
        np.testing.assert_allclose(got, rpy, atol=1e-9)
    assert {"com_x_m", "front_left_wheel_joint_Fy_N", "front_left_wheel_joint_slip_angle_deg"} <= set(names)


def test_the_run_file_knows_the_3d_series_the_model_records():
    """The run file names the 3-D series without importing the 3-D model: they must be the ones it records, or a
    3-D run would lose a series on the way to disk."""
    from rover_pin.predictive.dynamics3d import FreeFlyerRoot
    from rover_pin.predictive.runfile import SPATIAL_SERIES

    assert SPATIAL_SERIES == FreeFlyerRoot.run_series
