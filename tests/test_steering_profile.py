"""Steering that varies in time: the steering joints kept in the model as prescribed joints.

Independent references: the same rover with its steering held (a constant profile must reproduce it), Newton-Euler
for the whole rover against Pinocchio's centroidal momentum while the wheels steer, mirror symmetry of a left and a
right turn, and the kinematic yaw rate kappa v of an Ackermann turn as the no-slip bound that soft soil falls short
of (understeer).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_pin.errors import OptionError
from rover_pin.model import rover_from_urdf_bytes
from rover_pin.predictive.drive import SpeedDrive, SteeringProfile, steering_profile_csv
from rover_pin.predictive.dynamics3d import PredictiveModel3D
from rover_pin.predictive.simulate import run_simulation, summarize
from rover_pin.predictive.summary import heading_deg
from rover_pin.terrain import Plane
from rover_pin.terramechanics import load_soil
from rover_pin.turning import steering_for_curvature
from tests.rocker_bogie import steered_four_wheeler_urdf
from tests.test_predictive3d import _balance_residuals

SOIL = load_soil("dry-sand")
URDF = steered_four_wheeler_urdf().encode()
KAPPA_PER_M = 0.5


@pytest.fixture(scope="module")
def rovers():
    plain = rover_from_urdf_bytes(URDF, spatial=True)
    return plain, rover_from_urdf_bytes(URDF, spatial=True, hold_steering=False)


def _ramp(angles: dict, sign: float = 1.0) -> SteeringProfile:
    """Straight until 2 s, then steer over 1 s to ``angles`` [rad] (mirrored left/right for sign -1)."""
    if sign < 0:
        angles = {"fl_steer_joint": -angles["fr_steer_joint"], "fr_steer_joint": -angles["fl_steer_joint"]}
    return SteeringProfile(np.array([0.0, 2.0, 3.0]), {k: np.array([0.0, 0.0, a]) for k, a in angles.items()})


@pytest.fixture(scope="module")
def turns(rovers):
    plain, free = rovers
    angles = steering_for_curvature(plain, KAPPA_PER_M)
    out = {}
    for sign in (1.0, -1.0):
        model = PredictiveModel3D(free, Plane(0.0), SOIL, SpeedDrive(2.0), steering=_ramp(angles, sign))
        run = run_simulation(model, 9.0)
        assert not run.partial, run.failure
        out[sign] = (model, run, summarize(run, model))
    return angles, out


def test_a_constant_profile_is_the_held_steering(rovers):
    plain, free = rovers
    angles = {"fl_steer_joint": 0.3, "fr_steer_joint": 0.2}
    held = plain.with_steering(angles)
    constant = SteeringProfile(np.array([0.0, 1.0]), {k: np.full(2, a) for k, a in angles.items()})
    runs = [run_simulation(PredictiveModel3D(r, Plane(0.0), SOIL, SpeedDrive(2.0), steering=s), 4.0)
            for r, s in ((held, None), (free, constant))]
    np.testing.assert_allclose(runs[1].com_in_world_m[-1], runs[0].com_in_world_m[-1], atol=1e-4)
    np.testing.assert_allclose(runs[1].q[-1, 3:7], runs[0].q[-1, 3:7], atol=1e-4)
    assert abs(heading_deg(runs[0])[-1] - heading_deg(runs[0])[0]) > 3.0  # it did turn


def test_the_steering_joints_follow_the_profile(turns):
    _, out = turns
    model, run, _ = out[1.0]
    m = model.rover.model
    for name in model.steering.joints:
        joint = m.joints[m.getJointId(name)]
        wanted = np.array([model.steering.angles_at(t)[name] for t in run.t])
        np.testing.assert_allclose(run.q[:, joint.idx_q], wanted, atol=1e-5)


def test_balances_hold_while_the_wheels_steer(turns):
    _, out = turns
    model, run, _ = out[1.0]
    for k in np.flatnonzero((run.t > 2.05) & (run.t < 2.95))[::10]:  # inside the steering ramp
        force, moment, scale = _balance_residuals(model, run, k)
        assert np.max(np.abs(force)) < 1e-8 * scale and np.max(np.abs(moment)) < 1e-8 * scale


def test_left_and_right_turns_mirror(turns):
    _, out = turns
    (_, _, left), (_, _, right) = out[1.0], out[-1.0]
    assert left["yaw_change_deg"] > 10.0
    assert right["yaw_change_deg"] == pytest.approx(-left["yaw_change_deg"], rel=1e-4)
    assert right["lateral_drift_m"] == pytest.approx(-left["lateral_drift_m"], rel=1e-4)
    mirror = [1, 0, 3, 2]
    for k, wheel in enumerate(left["wheels"]):
        other = right["wheels"][mirror[k]]
        assert other["normal_mean_N"] == pytest.approx(wheel["normal_mean_N"], rel=1e-4)
        assert other["slip_angle_mean_deg"] == pytest.approx(-wheel["slip_angle_mean_deg"], rel=1e-3, abs=1e-6)


def test_the_soil_turns_the_rover_less_than_the_rolling_kinematics(turns):
    # No-slip Ackermann: yaw rate = kappa v. On soft soil the wheels slip sideways (understeer): less, not zero.
    _, out = turns
    _, run, _ = out[1.0]
    late = run.t > 6.0
    yaw = np.unwrap(np.radians(heading_deg(run)))[late]
    rate = np.polyfit(run.t[late], yaw, 1)[0]
    speed = np.linalg.norm(np.gradient(run.com_in_world_m, run.t, axis=0)[late], axis=1).mean()
    assert 0.5 < rate / (KAPPA_PER_M * speed) < 1.0


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-0.6, 0.6), min_size=3, max_size=6), st.floats(0.0, 1.0))
def test_profile_rate_is_the_derivative_of_its_angle(angles, fraction):
    times = np.arange(len(angles), dtype=float)
    profile = SteeringProfile(times, {"j": np.array(angles)})
    t = fraction * times[-1]
    h = 1e-6
    if min(abs(t - k) for k in times) < 2 * h:
        return  # the rate is continuous at a knot, but the second difference is not
    angle, rate, _ = profile.state(t)
    forward, backward = profile.state(t + h)[0], profile.state(t - h)[0]
    np.testing.assert_allclose(rate, (forward - backward) / (2 * h), atol=1e-6)
    assert min(angles) - 1e-12 <= angle[0] <= max(angles) + 1e-12  # shape-preserving: no overshoot


def test_profile_holds_outside_its_knots():
    profile = SteeringProfile(np.array([1.0, 2.0]), {"j": np.array([0.1, 0.3])})
    for t, wanted in ((0.0, 0.1), (5.0, 0.3)):
        angle, rate, accel = profile.state(t)
        assert angle[0] == pytest.approx(wanted, abs=1e-15) and rate[0] == 0.0 and accel[0] == 0.0


@pytest.mark.parametrize(("text", "reason"), [
    ("t_s,fl_steer_joint\n0,0\n1,5\n", "header"),
    ("0,0\n1,5\n", "header"),
    ("t_s,fl_steer_joint_deg\n0,0\n", "at least 2 rows"),
    ("t_s,fl_steer_joint_deg\n1,0\n0,5\n", "strictly increasing"),
])
def test_bad_steering_profiles_are_refused(tmp_path, text, reason):
    path = tmp_path / "steer.csv"
    path.write_text(text)
    with pytest.raises(OptionError, match=reason):
        steering_profile_csv(path)


def test_a_profile_needs_steering_joints_in_the_model(rovers):
    plain, free = rovers
    profile = SteeringProfile(np.array([0.0, 1.0]), {"fl_steer_joint": np.zeros(2)})
    with pytest.raises(OptionError, match="hold_steering=False"):
        PredictiveModel3D(plain, Plane(0.0), SOIL, SpeedDrive(1.0), steering=profile)
    wrong = SteeringProfile(np.array([0.0, 1.0]), {"fl_wheel_joint": np.zeros(2)})
    with pytest.raises(OptionError, match="not a steering joint"):
        PredictiveModel3D(free, Plane(0.0), SOIL, SpeedDrive(1.0), steering=wrong)


def test_simulate_steer_profile_cli(cli, tmp_path):
    urdf, steer = tmp_path / "steered.urdf", tmp_path / "steer.csv"
    urdf.write_bytes(URDF)
    steer.write_text("# a left turn\nt_s,fl_steer_joint_deg,fr_steer_joint_deg\n0,0,0\n1,0,0\n2,20,15\n")
    out = tmp_path / "s.npz"
    result = cli("simulate", str(urdf), "--3d", "--soil", "dry-sand", "--wheel-speed", "2", "--steer-profile",
                 str(steer), "--duration", "5", "--out", str(out), "--json")
    assert result.status == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["yaw_change_deg"] > 5.0  # a left turn
    assert summary["steering_profile"]["angles_deg"]["fl_steer_joint"] == pytest.approx([0, 0, 20])
    html = tmp_path / "s.html"
    shown = cli("playback", str(out), "--html", str(html))
    assert shown.status == 0 and html.stat().st_size > 10_000
    assert "http://" not in shown.stdout and shown.stdout.startswith("wrote ")  # it only writes a file
    bad = cli("simulate", str(urdf), "--3d", "--soil", "dry-sand", "--wheel-speed", "2", "--steer-profile",
              str(steer), "--steer", "fl_steer_joint=3", "--out", str(tmp_path / "x.npz"))
    assert bad.status == 2 and "--steer-profile" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.npz").exists()
    assert math.isfinite(summary["lateral_drift_m"])
