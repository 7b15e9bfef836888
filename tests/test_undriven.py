"""Undriven wheels (issue 38): a wheel with no drive rolls free, its torque about its axis exactly zero, with no
brake; a rover with no driven wheel on the ground cannot be asked to climb.

The test rover is written as published: a four-wheeler whose ``<ros2_control>`` block drives the front wheels only
(the rear ones are a trailer's: no actuator), with front steering joints held straight. Chassis 30 kg with its
COM 0.12 m above its origin, knuckles 0.5 kg at the front wheel centres, wheels 2 kg, r = 0.12 m, centres 0.05 m
below the chassis origin at x = ±0.45 m, y = ±0.35 m.

Hand statics on a plane of slope s, heading straight uphill (0) or downhill (180), at rest. The rear wheels roll
free, so their longitudinal forces are zero (a free wheel at rest takes no torque: r F_t = 0); the front wheels
carry the whole m g sin s along the slope, and by symmetry need no lateral force. The front normal load follows
from the moments about the rear contact line (the contact forces act in the plane, so only the normals and
gravity have moments there): with the COM x_c ahead of the rear contacts and h above the plane, wheelbase L,

    N_front = m g (x_c cos s -/+ h sin s) / L     (- uphill: the front wheels lead; + downhill)

and the front wheels' shares of F_t can follow their normals, so mu* = m g sin s / N_front exactly. Driven
everywhere, the same rover needs tan s (the plane identity), which is less.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rover_pin.errors import OptionError, RollsFreeError, SplitError
from rover_pin.model import rover_from_urdf_bytes
from rover_pin.observative import ObservativeProblem, split_weights
from rover_pin.terrain import Plane
from rover_pin.traction import min_required_friction
from tests.rocker_bogie import ros2_control, steered_four_wheeler_urdf
from tests.statics import assert_whole_rover_at_rest

G_M_S2 = 9.81
MASS_KG = 30.0 + 4 * 2.0 + 2 * 0.5
X_COM_M = (2 * 2.5 * 0.45 - 2 * 2.0 * 0.45) / MASS_KG  # ahead of the chassis origin
H_COM_M = (30.0 * 0.12 - 9.0 * 0.05) / MASS_KG + 0.05 + 0.12  # above the plane (wheel centres 0.05 below, r 0.12)
HALF_BASE_M = 0.45


def _front_drive_urdf() -> str:
    block = ros2_control(("fl_wheel_joint", "fr_wheel_joint"))
    return steered_four_wheeler_urdf().replace("</robot>", block + "</robot>")


def _closed_form(slope_deg: float, uphill: bool) -> float:
    s = math.radians(slope_deg)
    lever = (HALF_BASE_M + X_COM_M) * math.cos(s) - (1.0 if uphill else -1.0) * H_COM_M * math.sin(s)
    return 2 * HALF_BASE_M * math.sin(s) / lever


@pytest.fixture(scope="module")
def urdf_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("undriven") / "front_drive.urdf"
    path.write_text(_front_drive_urdf())
    return path


def test_the_urdfs_actuators_say_which_wheels_are_driven_and_the_roles_say_why():
    rover = rover_from_urdf_bytes(_front_drive_urdf().encode(), spatial=True)
    assert [w.driven for w in rover.wheels] == [True, True, False, False]
    assert sorted(rover.undriven_wheels) == ["rl_wheel_joint", "rr_wheel_joint"]
    roles = {w["joint"]: w for w in rover.joint_roles["wheels"]}
    assert roles["rl_wheel_joint"]["driven"] is False and "no actuator" in roles["rl_wheel_joint"]["reason"]
    np.testing.assert_array_equal(rover.drive_selection[:, 2:], 0.0)
    np.testing.assert_allclose(split_weights(rover), [0.5, 0.5, 0.0, 0.0], rtol=0, atol=1e-15)
    freed = rover_from_urdf_bytes(_front_drive_urdf().encode(), spatial=True, free_joints=["fl_*wheel*"])
    assert [w.driven for w in freed.wheels] == [False, True, False, False]
    plain = rover_from_urdf_bytes(steered_four_wheeler_urdf().encode(), spatial=True)  # no actuator block: driven
    assert all(w.driven for w in plain.wheels) and not plain.undriven_wheels


def test_a_wheel_that_mimics_a_driven_wheel_is_driven_through_its_coupling():
    """Juno's rear wheels mimic the front ones (a chain): a block that drives the front wheels drives them too."""
    from tests.conftest import URDF_DIR

    text = (URDF_DIR / "juno.urdf").read_text()
    block = ros2_control(("front_left_wheel_joint", "front_right_wheel_joint"))
    rover = rover_from_urdf_bytes(text.replace("</robot>", block + "</robot>").encode())
    assert all(w.driven for w in rover.wheels)


@pytest.mark.parametrize("spatial", [False, True])
@pytest.mark.parametrize("slope_deg", [3.0, 10.0, 14.0])
@pytest.mark.parametrize("uphill", [True, False])
def test_a_front_drive_rover_on_a_plane_needs_the_hand_statics_friction(spatial, slope_deg, uphill):
    rover = rover_from_urdf_bytes(_front_drive_urdf().encode(), spatial=spatial)
    if spatial:
        problem = ObservativeProblem(rover, Plane(slope_deg), yaw_deg=0.0 if uphill else 180.0)
    else:  # the plane's heading 180 is the downhill slope
        problem = ObservativeProblem(rover, Plane(slope_deg if uphill else -slope_deg))
    result = problem.solve(accel_m_s2=0.0)
    best = min_required_friction(problem, result)
    expected = _closed_form(slope_deg, uphill)
    assert best.min_required_friction == pytest.approx(expected, rel=1e-7)
    assert best.min_required_friction > math.tan(math.radians(slope_deg)) * 1.05  # more than if all were driven
    weight_N = MASS_KG * G_M_S2
    # the split's: the rear wheels roll free, exactly no torque and no longitudinal force
    assert [w.drive_torque_Nm for w in result.wheels[2:]] == [0.0, 0.0]
    assert [w.driven for w in result.wheels] == [True, True, False, False]
    for w in result.wheels[2:]:
        assert abs(w.tangential_N) <= 1e-9 * weight_N
    np.testing.assert_array_equal(best.drive_torques_Nm[2:], 0.0)
    np.testing.assert_allclose(best.forces_in_contact_N[2:, 0], 0.0, atol=1e-7 * weight_N)
    # the front pair holds the whole slope force: r (tau_fl + tau_fr) = r^2 ... = m g sin s r
    sign = 1.0 if uphill else -1.0
    assert float(np.sum(best.drive_torques_Nm[:2])) == pytest.approx(
        sign * weight_N * math.sin(math.radians(slope_deg)) * 0.12, rel=1e-7)


def test_analyze_json_and_table_say_which_wheels_roll_free(cli, urdf_file):
    out = cli("analyze", urdf_file, "--3d", "--slope", "10", "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    assert [w["driven"] for w in payload["wheels"]] == [True, True, False, False]
    assert payload["min_required_friction"] == pytest.approx(_closed_form(10.0, True), rel=1e-7)
    assert [w["optimal_drive_torque_Nm"] for w in payload["wheels"]][2:] == [0.0, 0.0]
    table = cli("analyze", urdf_file, "--3d", "--slope", "10")
    assert "2 undriven (rolling free: rl_wheel_joint, rr_wheel_joint)" in table.stdout


def test_a_split_that_drives_a_free_wheel_is_refused(cli, urdf_file):
    out = cli("analyze", urdf_file, "--split", "1,1,1,1")
    assert out.status == 2 and out.stderr.count("\n") <= 1 and "roll free (undriven): give them 0" in out.stderr
    assert cli("analyze", urdf_file, "--split", "1,0").status == 0  # per axle: the front axle's driven wheels
    rover = rover_from_urdf_bytes(_front_drive_urdf().encode())
    with pytest.raises(SplitError):
        split_weights(rover, split=[0, 1])  # an axle of free wheels takes no torque


@pytest.mark.parametrize("three_d", [False, True])
def test_an_undriven_rover_asked_to_climb_is_refused_in_one_line(cli, urdf_file, three_d):
    """Every wheel freed: on a slope nothing holds the rover (exit 2, the acceleration gravity gives named); on
    flat ground it stands with no torque; a torque asked of it is refused too."""
    extra = ("--3d",) if three_d else ()
    out = cli("analyze", urdf_file, "--free", "*wheel*", "--slope", "8", *extra)
    assert out.status == 2 and out.stdout == "" and out.stderr.count("\n") <= 1, out.stderr
    assert "no driven wheel touches the ground" in out.stderr and "roll free" in out.stderr
    assert "Traceback" not in out.stderr
    # gravity alone: the rover's forward acceleration, about -g sin s less the wheels' spin-up share
    rolled = float(out.stderr.split("accelerate forward at ")[1].split(" m/s^2")[0])
    assert -G_M_S2 * math.sin(math.radians(8.0)) < rolled < -0.9 * G_M_S2 * math.sin(math.radians(8.0))
    flat = cli("analyze", urdf_file, "--free", "*wheel*", "--json", *extra)
    assert flat.status == 0, flat.stderr
    payload = json.loads(flat.stdout)
    assert all(w["drive_torque_Nm"] == 0.0 and not w["driven"] for w in payload["wheels"])
    assert payload["min_required_friction"] == pytest.approx(0.0, abs=1e-9)
    torque = cli("analyze", urdf_file, "--free", "*wheel*", "--torque", "5", *extra)
    assert torque.status == 2 and "no drive torque acts" in torque.stderr


def test_the_api_raises_in_api_terms():
    rover = rover_from_urdf_bytes(_front_drive_urdf().encode(), spatial=True, free_joints=["*wheel*"])
    with pytest.raises(RollsFreeError) as caught:
        ObservativeProblem(rover, Plane(8.0)).solve(accel_m_s2=0.0)
    assert "--" not in str(caught.value) and "free_joints" in str(caught.value)
    with pytest.raises(OptionError):
        rover_from_urdf_bytes(_front_drive_urdf().encode(), free_joints=["nothing_*"])


def test_a_map_gives_the_hand_statics_and_calls_a_free_rolling_rover_so(cli, urdf_file, tmp_path):
    p = math.tan(math.radians(10.0))
    xs, ys = np.arange(0.0, 6.0, 0.25), np.arange(0.0, 4.0, 0.25)
    dem = tmp_path / "plane.npz"
    np.savez(dem, x_m=xs, y_m=ys, z_m=p * np.meshgrid(xs, ys)[0])  # uphill along +x
    out = cli("map", urdf_file, "--heightmap", dem, "--heading-list", "0,180,90", "--out", tmp_path / "m.npz",
              "--json")
    assert out.status == 0, out.stderr
    fields = np.load(tmp_path / "m.npz")
    placed, mu = fields["placed"], fields["min_required_friction"]
    assert placed.sum(axis=(1, 2)).min() > 100
    # mu* is determined to about 2e-9 (traction.RATIO_RTOL: Clarabel's blocks end almost solved)
    np.testing.assert_allclose(mu[0][placed[0]], _closed_form(10.0, True), rtol=0, atol=5e-9)
    np.testing.assert_allclose(mu[1][placed[1]], _closed_form(10.0, False), rtol=0, atol=5e-9)
    # across the slope the free wheels' lateral friction helps: the plane identity, tan s
    np.testing.assert_allclose(mu[2][placed[2]], math.tan(math.radians(10.0)), rtol=0, atol=5e-9)
    free = cli("map", urdf_file, "--free", "*wheel*", "--heightmap", dem, "--heading-list", "0",
               "--out", tmp_path / "f.npz", "--json")
    assert free.status == 0, free.stderr
    payload = json.loads(free.stdout)
    assert payload["reasons"]["placed"] == 0 and payload["reasons"]["rolls free"] > 100
    assert not np.load(tmp_path / "f.npz")["placed"].any()


def test_a_speed_drive_is_refused_for_a_rover_with_free_wheels(cli, urdf_file, tmp_path):
    out = cli("simulate", urdf_file, "--soil", "dry-sand", "--wheel-speed", "1", "--out", tmp_path / "s.npz")
    assert out.status == 2 and "roll free (undriven)" in out.stderr and "--wheel-speed" in out.stderr
    assert not (tmp_path / "s.npz").exists()


def test_a_front_drive_rover_that_cannot_roll_holds_on_its_front_brakes_only(cli, urdf_file):
    """The toed-in front-drive rover (no common centre of rotation) on 10 deg, heading uphill: the front brakes hold
    it, the free rear wheels take no longitudinal force and no torque (determinate), and the forces obey Newton and
    Euler (sum -m g, no moment about the COM); each front brake's torque is r times its longitudinal force."""
    out = cli("analyze", urdf_file, "--3d", "--slope", "10", "--steer", "fl_steer_joint=15,fr_steer_joint=-15",
              "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    assert "cannot-roll" in [w["code"] for w in payload["warnings"]]
    weight = assert_whole_rover_at_rest(payload)
    front, rear = payload["wheels"][:2], payload["wheels"][2:]
    for wheel in rear:
        assert wheel["drive_torque_Nm"] == 0.0 and wheel["drive_torque_determinate"] is True
        assert abs(wheel["longitudinal_N"]) <= 1e-9 * weight
    for wheel in front:
        assert wheel["drive_torque_determinate"] is False  # a brake holds what its reaction needs
        assert abs(wheel["drive_torque_Nm"]) == pytest.approx(0.12 * abs(wheel["longitudinal_N"]), rel=1e-9)
    assert payload["min_required_friction"] >= math.tan(math.radians(10.0))
