"""``rover-pin analyze``: the JSON contract, the table, and every bad input (exit 2, one line, nothing written)."""

from __future__ import annotations

import json
import os

import pytest

from rover_pin.urdf_build import RoverSpec, TwoWheelParams, WheelSpec, build_urdf
from tests.conftest import URDF_DIR

WHEEL_KEYS = {"joint", "x_m", "radius_m", "tangential_N", "normal_N", "friction_ratio", "drive_torque_Nm",
              "tangential_determinate", "normal_determinate"}
AXLE_KEYS = {"x_m", "joints", "tangential_N", "normal_N", "tangential_determinate", "normal_determinate"}
TOP_KEYS = {"rover", "mode", "accel_m_s2", "slope_deg", "wheels", "axles", "indicators", "kkt_residual"}


def test_json_contract_accel_mode(cli):
    out = cli("analyze", URDF_DIR / "rover2d.urdf", "--accel", "0.4", "--alpha", "2", "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert TOP_KEYS <= set(data)
    assert data["mode"] == "accel" and data["accel_m_s2"] == 0.4 and data["slope_deg"] == 0.0
    assert [w["joint"] for w in data["wheels"]] == ["front_wheel_joint", "rear_wheel_joint"]
    for wheel in data["wheels"]:
        assert WHEEL_KEYS <= set(wheel)
    for axle in data["axles"]:
        assert AXLE_KEYS <= set(axle)
    front, rear = data["wheels"]
    # alpha = 2: T_rear = 2 T_front; forward acceleration needs forward tangential reactions.
    assert rear["drive_torque_Nm"] == pytest.approx(2 * front["drive_torque_Nm"], rel=1e-12)
    assert front["tangential_N"] > 0 and rear["tangential_N"] > 0
    assert front["normal_N"] > 0 and rear["normal_N"] > 0
    assert front["friction_ratio"] == pytest.approx(front["tangential_N"] / front["normal_N"], rel=1e-12)
    assert {"max_friction_ratio", "normal_load_spread_N", "com_shift_equal_loads_m"} <= set(data["indicators"])
    assert data["kkt_residual"] < 1e-10


def test_json_torque_mode_on_a_slope(cli):
    out = cli("analyze", URDF_DIR / "rover2d.urdf", "--torque", "11", "--slope", "5", "--json")
    data = json.loads(out.stdout)
    assert data["mode"] == "torque" and data["slope_deg"] == pytest.approx(5.0, abs=1e-9)
    mass = 30.0
    # 11 N·m on r = 0.15 m gives 73 N forward, against 30 kg · g · sin 5° = 25.6 N of gravity along the slope.
    assert 0.5 < data["accel_m_s2"] < 73.4 / mass
    assert sum(w["tangential_N"] for w in data["wheels"]) == pytest.approx(
        mass * (data["accel_m_s2"] + 9.81 * 0.0871557427476582), rel=1e-9)


def test_com_shift_indicator_equalises_loads(cli, tmp_path):
    data = json.loads(cli("analyze", URDF_DIR / "juno.urdf", "--json").stdout)
    shift = data["indicators"]["total_com_shift_equal_loads_m"]
    # Static, flat: equal loads need the total COM at the wheelbase midpoint; juno A's is 0.156 m ahead of it.
    assert shift == pytest.approx(-0.1559, abs=2e-4)
    assert data["indicators"]["front_rear_normal_difference_N"] == pytest.approx(1571.6, abs=0.01)


def test_table_is_readable(cli):
    out = cli("analyze", URDF_DIR / "juno.urdf")
    assert out.status == 0
    lines = out.stdout.splitlines()
    assert any(line.startswith("front_left_wheel_joint") for line in lines)
    assert "max friction ratio" in out.stdout and "normal load spread" in out.stdout
    assert "minimum-norm" in out.stdout  # the determinacy note for the coupled rover


def test_profile_option(cli, tmp_path):
    profile = tmp_path / "bump.csv"
    rows = ["x_m,z_m"] + [f"{x / 10:.2f},{0.03 * (x / 10) ** 2 / 4:.6f}" for x in range(-30, 31)]
    profile.write_text("\n".join(rows) + "\n")
    data = json.loads(cli("analyze", URDF_DIR / "rover2d.urdf", "--terrain-profile", profile, "--json").stdout)
    angles = [w["contact_angle_rad"] for w in data["wheels"]]
    assert angles[0] > 0 > angles[1]  # in a valley: front contact faces uphill, rear downhill


# ---- bad input -------------------------------------------------------------------------------------------------


def _wheel_rover(**overrides) -> str:
    return TwoWheelParams(**overrides).urdf()


BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]>
<robot name="&lol3;"><link name="a"/></robot>"""
XXE = """<?xml version="1.0"?>
<!DOCTYPE r [<!ENTITY xxe SYSTEM "file:///etc/passwd">]><robot name="&xxe;"><link name="a"/></robot>"""


def _bad_files(tmp_path):
    cases = {
        "not_xml.urdf": "this is not XML",
        "not_urdf.urdf": "<?xml version='1.0'?><sdf version='1.6'><model name='m'/></sdf>",
        "no_wheels.urdf": "<robot name='r'><link name='base'><inertial><mass value='1'/><inertia ixx='1' ixy='0' "
                          "ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link></robot>",
        "zero_mass_wheel.urdf": _wheel_rover(m_1=0.0),
        "negative_mass.urdf": _wheel_rover(m_b=-5.0),
        "negative_inertia.urdf": _wheel_rover(I_b=-1.0),
        "zero_wheel_inertia.urdf": _wheel_rover(I_2=0.0),
        "zero_radius.urdf": _wheel_rover(r=0.0),
        "bomb.urdf": BOMB,
        "xxe.urdf": XXE,
    }
    paths = {}
    for name, text in cases.items():
        paths[name] = tmp_path / name
        paths[name].write_text(text)
    return paths


BAD_FILE_MESSAGES = {
    "not_xml.urdf": "not well-formed XML",
    "not_urdf.urdf": "not a URDF",
    "no_wheels.urdf": "no wheels",
    "zero_mass_wheel.urdf": "mass",
    "negative_mass.urdf": "mass",
    "negative_inertia.urdf": "inertia",
    "zero_wheel_inertia.urdf": "inertia",
    "zero_radius.urdf": "radius",
    "bomb.urdf": "DTD or entity",
    "xxe.urdf": "DTD or entity",
}


def _assert_clean_refusal(out, fragment, folder_before, folder):
    assert out.status == 2, (out.status, out.stdout, out.stderr)
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "Traceback" not in out.stderr
    assert fragment in lines[0], lines[0]
    assert sorted(os.listdir(folder)) == folder_before, "nothing may be written"


@pytest.mark.parametrize("name", sorted(BAD_FILE_MESSAGES))
def test_bad_urdf_files(cli, tmp_path, name):
    paths = _bad_files(tmp_path)
    before = sorted(os.listdir(tmp_path))
    out = cli("analyze", paths[name])
    _assert_clean_refusal(out, BAD_FILE_MESSAGES[name], before, tmp_path)


def test_missing_file(cli, tmp_path):
    out = cli("analyze", tmp_path / "nope.urdf")
    _assert_clean_refusal(out, "file not found", [], tmp_path)


@pytest.mark.parametrize("args, fragment", [
    (["--alpha", "-1"], "sum to zero"),
    (["--split", "1,-1"], "sum to zero"),
    (["--split", "1,2,3"], "give 2 ratios"),
    (["--accel", "nan"], "not a finite number"),
    (["--torque", "inf"], "not a finite number"),
    (["--slope", "nan"], "not a finite number"),
    (["--speed=-inf"], "not a finite number"),
    (["--alpha", "nan"], "not a finite number"),
    (["--split", "1,nan"], "not a finite number"),
    (["--slope", "95"], "within (-89, 89)"),
    (["--accel", "1", "--torque", "2"], "not allowed with"),
    (["--terrain-profile", "missing.csv"], "not found"),
])
def test_bad_options(cli, tmp_path, args, fragment):
    before = sorted(os.listdir(tmp_path))
    out = cli("analyze", URDF_DIR / "rover2d.urdf", *args)
    _assert_clean_refusal(out, fragment, before, tmp_path)


def test_bad_profiles(cli, tmp_path):
    cases = {"nonmonotone.csv": "0,0\n1,0\n0.5,0\n2,0\n3,0\n", "nan.csv": "0,0\n1,nan\n2,0\n3,0\n4,0\n",
             "short.csv": "0,0\n1,0\n", "text.csv": "x,z\n0,0\n1,zero\n"}
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
    before = sorted(os.listdir(tmp_path))
    for name in cases:
        out = cli("analyze", URDF_DIR / "rover2d.urdf", "--terrain-profile", tmp_path / name)
        _assert_clean_refusal(out, name, before, tmp_path)


def test_bad_input_end_to_end_has_no_traceback(cli_subprocess, tmp_path):
    (tmp_path / "bomb.urdf").write_text(BOMB)
    for argv in (["analyze", tmp_path / "bomb.urdf"], ["analyze", URDF_DIR / "rover2d.urdf", "--accel", "nan"]):
        out = cli_subprocess(*argv)
        assert out.status == 2 and "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_com_shift_moves_the_loads_as_hand_statics_say(cli):
    # rover2d: moving the chassis COM by d moves the rover's COM by m_c d / M; the front load is then
    # M g (x_COM - x_rear) / (x_front - x_rear) (moment balance about the rear contact, flat ground, at rest)
    from rover_pin.model import load_rover

    rover = load_rover(URDF_DIR / "rover2d.urdf")
    chassis_mass = rover.model.inertias[rover.chassis_joint_id].mass
    front, rear = rover.wheels
    for shift in (-0.12, 0.05, 0.2):
        data = json.loads(cli("analyze", URDF_DIR / "rover2d.urdf", "--com-shift", shift, "--json").stdout)
        x_com = float(rover.com_in_chassis_m()[0]) + chassis_mass * shift / rover.total_mass_kg
        weight = rover.total_mass_kg * 9.81
        expected = weight * (x_com - rear.x_in_chassis_m) / (front.x_in_chassis_m - rear.x_in_chassis_m)
        assert data["wheels"][0]["normal_N"] == pytest.approx(expected, rel=1e-9)
        assert data["wheels"][1]["normal_N"] == pytest.approx(weight - expected, rel=1e-9)
    spatial = json.loads(cli("analyze", "juno", "--3d", "--com-shift", "0.1", "--json").stdout)
    planar = json.loads(cli("analyze", "juno", "--com-shift", "0.1", "--json").stdout)
    assert sum(w["normal_N"] for w in spatial["wheels"][:2]) == pytest.approx(
        sum(w["normal_N"] for w in planar["wheels"][:2]), rel=1e-6)  # the front axle's load, 3-D and planar


@pytest.mark.parametrize("rover, extra", [("juno", []), ("juno_b", ["--accel", "0.2"]),
                                          ("rover2d", ["--slope", "10", "--accel", "0.3"])])
def test_the_printed_com_shift_applied_with_com_shift_equalises_the_loads(cli, rover, extra):
    """The loop closed: the indicator and --com-shift move the same body (Juno's chassis link carries a fixed
    payload, which made the indicator print -0.181 m where --com-shift needed -0.260 m)."""
    data = json.loads(cli("analyze", rover, *extra, "--json").stdout)
    shift = data["indicators"]["com_shift_equal_loads_m"]
    before = [a["normal_N"] for a in data["axles"]]
    assert abs(before[0] - before[1]) > 10.0  # unequal to start with
    shifted = json.loads(cli("analyze", rover, *extra, "--com-shift", repr(shift), "--json").stdout)
    after = [a["normal_N"] for a in shifted["axles"]]
    assert after[0] == pytest.approx(after[1], rel=1e-9)
    # the rover's COM moves by the link's mass share of that shift
    assert data["indicators"]["total_com_shift_equal_loads_m"] * data["total_mass_kg"] == pytest.approx(
        shift * _root_link_mass_kg(rover), rel=1e-9)


def _root_link_mass_kg(rover: str) -> float:
    from lxml import etree

    from rover_pin.shipped import resolve_urdf

    tree = etree.parse(str(resolve_urdf(rover))).getroot()
    children = {j.find("child").get("link") for j in tree.iter("joint")}
    root = next(link for link in tree.iter("link") if link.get("name") not in children)
    return float(root.find("inertial/mass").get("value"))


def test_a_wheel_mounted_higher_lifts_and_the_rover_stands_on_the_others(cli, tmp_path):
    """A rigid planar three-wheeler whose middle wheel is mounted 15 cm higher (it used to be refused as 'cannot
    all touch'): unilateral contact puts it on its front and rear wheels, the middle one lifted 15 cm with no load.
    Symmetric masses (chassis centred, wheels at +-0.5 m and 0): by hand, each support carries half the weight."""
    lifted = build_urdf(RoverSpec("lifted", 20.0, (1.2, 0.3, 0.1), [
        WheelSpec("front_wheel_joint", (0.5, 0.0, -0.1), 0.15, 0.1, 2.0),
        WheelSpec("middle_wheel_joint", (0.0, 0.0, 0.05), 0.15, 0.1, 2.0),
        WheelSpec("rear_wheel_joint", (-0.5, 0.0, -0.1), 0.15, 0.1, 2.0)]))
    path = tmp_path / "lifted.urdf"
    path.write_text(lifted)
    out = cli("analyze", path, "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    wheels = {w["joint"]: w for w in data["wheels"]}
    assert data["stance"] == ["front_wheel_joint", "rear_wheel_joint"]
    assert wheels["middle_wheel_joint"]["normal_N"] == 0.0
    assert wheels["middle_wheel_joint"]["gap_m"] == pytest.approx(0.15, rel=1e-9)
    weight = (20.0 + 3 * 2.0) * 9.81
    assert wheels["front_wheel_joint"]["normal_N"] == pytest.approx(weight / 2, rel=1e-9)
    assert wheels["rear_wheel_joint"]["normal_N"] == pytest.approx(weight / 2, rel=1e-9)
    assert data["indicators"]["lifted_wheels"] == ["middle_wheel_joint"]
