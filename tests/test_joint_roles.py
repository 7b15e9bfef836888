"""Joint roles as published: joints with a <transmission> (or <ros2_control>) are held, --hold and --free change
that, and the roles are printed with their reasons.

The test rover is written as a ROS description package writes one: a bogie per side (the right one mimics the left
with -1, the differential a URDF can express), a walking joint above every wheel and a mast, each with a
<transmission>, and wheels with transmissions of their own.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.conftest import run_cli
from tests.rocker_bogie import transmission

G = 9.81


def _link(name, mass, box=None, cylinder=None, com="0 0 0"):
    inertia = mass * 1e-2
    shape = (f'<collision><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="{cylinder[0]}" '
             f'length="{cylinder[1]}"/></geometry></collision>' if cylinder else
             f'<collision><geometry><box size="{box}"/></geometry></collision>' if box else "")
    return (f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass}"/><inertia ixx="{inertia}" '
            f'ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/></inertial>{shape}</link>')


def _joint(name, kind, parent, child, xyz, rpy="0 0 0", mimic=None, limits=True):
    limit = '<limit lower="-1.2" upper="1.2" effort="80" velocity="1"/>' if kind == "revolute" and limits else ""
    mimic = f'<mimic joint="{mimic}" multiplier="-1"/>' if mimic else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="0 1 0"/>{limit}{mimic}</joint>')


def _transmission(joint):
    return transmission(joint, "PositionJointInterface", 100)


def walking_rover(mast_joint_type="revolute", mast_rpy="0 0 0") -> str:
    parts = [_link("base_link", 28.0, box="0.6 0.4 0.15", com="0.03 0 0.02")]
    for side, y in (("left", 0.25), ("right", -0.25)):
        parts += [_link(f"{side}_bogie", 1.5, com="0 0 -0.05"),
                  _joint(f"{side}_bogie_joint", "revolute", "base_link", f"{side}_bogie", f"0 {y} -0.05",
                         mimic="left_bogie_joint" if side == "right" else None)]
        for end, x in (("front", 0.22), ("rear", -0.22)):
            leg, wheel = f"{side}_{end}_leg", f"{side}_{end}_wheel"
            parts += [_link(leg, 0.8, com="0 0 -0.08"),
                      _joint(f"{leg}_walk_joint", "revolute", f"{side}_bogie", leg, f"{x} 0 -0.06"),
                      _link(wheel, 1.2, cylinder=(0.09, 0.07)),
                      _joint(f"{wheel}_joint", "continuous", leg, wheel, "0 0 -0.16"),
                      _transmission(f"{leg}_walk_joint"), _transmission(f"{wheel}_joint")]
    parts += [_link("mast", 3.0, com="0 0 0.3"),
              _joint("mast_joint", mast_joint_type, "base_link", "mast", "0.2 0 0.08", rpy=mast_rpy),
              _transmission("mast_joint")]
    return '<?xml version="1.0"?><robot name="walker">' + "".join(parts) + "</robot>"


@pytest.fixture
def walker(tmp_path):
    path = tmp_path / "walker.urdf"
    path.write_text(walking_rover())
    return path


def _json(*argv):
    out = run_cli(*map(str, argv), "--json")
    assert out.status == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.parametrize("three_d", [False, True])
def test_joints_with_transmissions_are_held_and_say_why(walker, three_d):
    data = _json("analyze", walker, *(["--3d"] if three_d else []))
    roles = data["joint_roles"]
    held = {h["joint"]: h["reason"] for h in roles["held"]}
    assert held == {**{f"{s}_{e}_leg_walk_joint": "transmission" for s in ("left", "right") for e in ("front", "rear")},
                    "mast_joint": "transmission"}
    assert [w["joint"] for w in roles["wheels"]] and len(roles["wheels"]) == 4  # wheels keep their role
    assert [p["joint"] for p in roles["passive"]] == ["left_bogie_joint"]
    assert [c["joint"] for c in roles["coupled"]] == ["right_bogie_joint"]
    assert [w["code"] for w in data["warnings"]] == []  # the mechanism stands
    mass = 28.0 + 2 * 1.5 + 4 * (0.8 + 1.2) + 3.0
    assert sum(w["normal_N"] for w in data["wheels"]) == pytest.approx(mass * G, rel=1e-9)
    table = run_cli("analyze", walker, *(["--3d"] if three_d else []))
    assert "joints: 4 wheels, 1 passive, 1 coupled, 5 held (" in table.stdout and "mast_joint: transmission" in \
        table.stdout


def test_free_makes_a_held_joint_passive_and_the_mast_then_swings(walker):
    """A freed mast swings (no wheel below it holds it): refused by default, in one line naming it and the fix;
    with --allow-moving the first instant is reported, flagged."""
    refused = run_cli("analyze", walker, "--free", "mast_joint")
    assert refused.status == 2 and len(refused.stderr.strip().splitlines()) == 1
    assert "mast_joint" in refused.stderr and "--hold" in refused.stderr and "--allow-moving" in refused.stderr
    data = _json("analyze", walker, "--free", "mast_joint", "--allow-moving")
    assert "mast_joint" in [p["joint"] for p in data["joint_roles"]["passive"]]
    assert "passive-joint-moves" in [w["code"] for w in data["warnings"]]


def test_a_held_angle_equals_the_joint_written_fixed_at_that_angle(walker, tmp_path):
    """--hold mast_joint=30 against an independent model: the URDF with mast_joint fixed, its origin turned 30 deg
    about its +y axis (origin rotation composed with R_y(30 deg), by scipy)."""
    turned = Rotation.from_euler("xyz", [0.0, 0.0, 0.0]) * Rotation.from_rotvec([0.0, np.radians(30.0), 0.0])
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text(walking_rover("fixed", " ".join(repr(float(a)) for a in turned.as_euler("xyz"))))
    for extra in ([], ["--3d"]):
        held = _json("analyze", walker, "--hold", "mast_joint=30", "--accel", "0.3", "--slope", "6", *extra)
        reference = _json("analyze", fixed, "--accel", "0.3", "--slope", "6", *extra)
        assert [h["angle_deg"] for h in held["joint_roles"]["held"] if h["joint"] == "mast_joint"] == [30.0]
        for a, b in zip(held["wheels"], reference["wheels"]):
            assert a["normal_N"] == pytest.approx(b["normal_N"], rel=1e-9, abs=1e-9)
            assert a["tangential_N"] == pytest.approx(b["tangential_N"], rel=1e-9, abs=1e-9)
        upright = _json("analyze", walker, "--accel", "0.3", "--slope", "6", *extra)
        assert max(abs(a["normal_N"] - b["normal_N"]) for a, b in zip(held["wheels"], upright["wheels"])) > 0.5


def test_hold_takes_globs(walker):
    data = _json("analyze", walker, "--hold", "*_walk_joint=5")
    angles = {h["joint"]: (h["reason"], h["angle_deg"]) for h in data["joint_roles"]["held"]}
    assert angles["left_front_leg_walk_joint"] == ("hold", 5.0) and angles["mast_joint"] == ("transmission", 0.0)


@pytest.mark.parametrize("argv, fragment", [
    (["--hold", "nothing_*"], "--hold 'nothing_*': matches no joint"),
    (["--hold", "left_front_wheel_joint"], "is a wheel"),
    (["--free", "left_bogie_joint"], "--free 'left_bogie_joint': matches no held joint"),
    (["--hold", "mast_joint=abc"], "is not an angle"),
])
def test_bad_roles_are_one_line(walker, argv, fragment):
    out = run_cli("analyze", walker, *argv)
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert fragment in out.stderr and out.stdout == ""


def _mirrored_right_rocker(text: str) -> str:
    """The right rocker's axis written -y (as a mirrored CAD part is); its mimic, if any, then multiplies by +1."""
    import re

    text = re.sub(r'(<joint name="right_rocker_joint".*?<axis xyz=")([^"]*)(")',
                  lambda m: m.group(1) + " ".join(repr(-float(v) + 0.0) for v in m.group(2).split()) + m.group(3),
                  text, flags=re.S)
    return text.replace('<mimic joint="left_rocker_joint" multiplier="-1"/>',
                        '<mimic joint="left_rocker_joint" multiplier="1"/>')


@pytest.mark.parametrize("mirrored", [False, True])
@pytest.mark.parametrize("three_d", [False, True])
def test_differential_equals_the_mimic_written_in_the_urdf(tmp_path, mirrored, three_d):
    """Two independent rockers plus --differential give exactly what the same rover with the differential written
    as a <mimic> gives, whatever the sign of the right rocker's axis."""
    from tests.rocker_bogie import rocker_bogie_urdf

    edit = _mirrored_right_rocker if mirrored else (lambda t: t)
    free, mimic = tmp_path / "free.urdf", tmp_path / "mimic.urdf"
    free.write_text(edit(rocker_bogie_urdf(differential=False)))
    mimic.write_text(edit(rocker_bogie_urdf(differential=True)))
    if mirrored:
        assert 'multiplier="1"' in mimic.read_text() and "-1.0" in free.read_text()
    extra = ["--accel", "0.25", "--slope", "7", *(["--3d", "--heading", "20"] if three_d else [])]
    loose = _json("analyze", free, "--allow-moving", *extra)
    assert "pitch-not-held" in [w["code"] for w in loose["warnings"]] or "not-held" in [
        w["code"] for w in loose["warnings"]]
    coupled = _json("analyze", free, "--differential", "left_rocker_joint,right_rocker_joint", *extra)
    reference = _json("analyze", mimic, *extra)
    assert coupled["warnings"] == reference["warnings"] == []
    for a, b in zip(coupled["wheels"], reference["wheels"]):
        assert a["joint"] == b["joint"]
        assert a["normal_N"] == pytest.approx(b["normal_N"], rel=1e-12, abs=1e-9)
        assert a["tangential_N"] == pytest.approx(b["tangential_N"], rel=1e-12, abs=1e-9)
    roles = {c["joint"]: c["reason"] for c in coupled["joint_roles"]["coupled"]}
    assert roles["right_rocker_joint"].startswith("differential: follows left_rocker_joint (x")


def test_couple_adds_a_mimic(tmp_path):
    from tests.rocker_bogie import rocker_bogie_urdf

    free, mimic = tmp_path / "free.urdf", tmp_path / "mimic.urdf"
    free.write_text(rocker_bogie_urdf(differential=False))
    mimic.write_text(rocker_bogie_urdf(differential=True))
    coupled = _json("analyze", free, "--couple", "right_rocker_joint=left_rocker_joint,-1", "--accel", "0.2")
    reference = _json("analyze", mimic, "--accel", "0.2")
    assert [w["normal_N"] for w in coupled["wheels"]] == pytest.approx([w["normal_N"] for w in reference["wheels"]],
                                                                       rel=1e-12)


@pytest.mark.parametrize("argv, fragment", [
    (["--differential", "left_rocker_joint,left_front_wheel_joint"], "is a wheel"),
    (["--differential", "left_rocker_joint,left_rocker_joint"], "names one joint twice"),
    (["--differential", "left_rocker_joint"], "is not LEFT,RIGHT"),
    (["--couple", "right_rocker_joint=left_rocker_joint", "--couple", "left_rocker_joint=right_rocker_joint"],
     "loop"),
    (["--couple", "right_rocker_joint=nowhere"], "no joint of that name"),
    (["--hold", "left_rocker_joint", "--differential", "left_rocker_joint,right_rocker_joint"], "held"),
])
def test_bad_couplings_are_one_line(tmp_path, argv, fragment):
    from tests.rocker_bogie import rocker_bogie_urdf

    free = tmp_path / "free.urdf"
    free.write_text(rocker_bogie_urdf(differential=False))
    out = run_cli("analyze", free, *argv)
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert fragment in out.stderr and out.stdout == ""
