"""Reading URDFs: one clean line for every fault (the C++ parser's own stderr folded in), the analyze path free of
heavy imports, and CAD-style rovers (mesh wheels, rotated joint frames, other forward axes) read like REP 103 ones."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rover_pin.model import load_rover
from rover_pin.observative import analyze
from rover_pin.terrain import Slope
from tests.conftest import ROOT, run_cli, run_cli_subprocess
from tests.rocker_bogie import RADIUS_M, WIDTH_M, rocker_bogie_urdf, wheel_stl

JUNO = (ROOT / "urdf" / "juno.urdf").read_text()


@pytest.mark.parametrize("edit, fragment", [
    (lambda t: t.replace('<link name="chassis">', '<link name="chassis"></link><link name="chassis">', 1),
     "link 'chassis' is not unique"),
    (lambda t: t.replace('<child link="front_left_wheel"/>', '<child link="nowhere"/>', 1), "'nowhere' is not a <link>"),
    (lambda t: t.replace('joint="front_left_wheel_joint"', 'joint="ghost_joint"', 1), "mimics 'ghost_joint'"),
    (lambda t: t.replace('<axis xyz="0.0 1.0 0.0"/>', '<axis xyz="0 one 0"/>', 1), "is not 3 finite numbers"),
    (lambda t: t.replace('<axis xyz="0.0 1.0 0.0"/>', '<axis xyz="0 0 0"/>', 1), "zero axis"),
    (lambda t: t.replace('type="continuous"', 'type="wobbly"', 1), "type 'wobbly'"),
])
def test_malformed_urdfs_give_one_line_and_no_parser_noise(tmp_path, edit, fragment):
    assert edit(JUNO) != JUNO, "the edit must change the file"
    (tmp_path / "bad.urdf").write_text(edit(JUNO))
    out = run_cli_subprocess("analyze", tmp_path / "bad.urdf")
    assert out.status == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], out.stderr
    assert "urdfdom" not in out.stderr and "Traceback" not in out.stderr


def test_what_only_the_cpp_parser_sees_is_folded_into_the_line(tmp_path):
    """A revolute joint without <limit> passes the lxml checks; urdfdom refuses it on stderr, which is captured."""
    (tmp_path / "nolimit.urdf").write_text(rocker_bogie_urdf().replace(
        '<limit lower="-0.6" upper="0.6" effort="0" velocity="1"/>', "", 1))
    out = run_cli_subprocess("analyze", tmp_path / "nolimit.urdf")
    assert out.status == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not specify limits" in lines[0] and lines[0].startswith("rover-pin analyze")


def test_analyze_imports_no_yourdfpy_trimesh_or_scipy_optimize():
    code = ("import sys; from rover_pin.cli import main; main(['analyze', 'juno', '--json']); "
            "print(sorted(m for m in ('yourdfpy', 'trimesh', 'scipy.optimize') if m in sys.modules))")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT.parent)  # away from the checkout, so the installed package is imported
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_settle_needs_no_scipy_and_puts_every_wheel_on_the_ground(juno):
    from rover_pin.contact import settle, wheel_gaps_m

    for slope in (0.0, 12.0, -20.0):
        q = settle(juno, Slope(slope), x_m=0.3)
        assert np.max(np.abs(wheel_gaps_m(juno, Slope(slope), q))) < 1e-12


# --- CAD-style rovers -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rover_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rb")
    wheel_stl(folder / "wheel.stl")
    (folder / "rep.urdf").write_text(rocker_bogie_urdf())
    (folder / "cad.urdf").write_text(rocker_bogie_urdf(cad=True))
    (folder / "cad_y.urdf").write_text(rocker_bogie_urdf(cad=True, forward="+y"))
    (folder / "pkg").mkdir()
    (folder / "pkg" / "meshes").mkdir()
    wheel_stl(folder / "pkg" / "meshes" / "wheel.stl")
    (folder / "cad_pkg.urdf").write_text(rocker_bogie_urdf(cad=True, mesh_name="package://rb_description/meshes/"
                                                                               "wheel.stl"))
    return folder


def _by_joint(result):
    """Per wheel joint: tangential and normal reaction [N] and contact x [m]."""
    return {w.joint: (w.tangential_N, w.normal_N, w.x_m) for w in result.wheels}


@pytest.mark.parametrize("terrain, accel", [(Slope(0.0), 0.3), (Slope(8.0), -0.2)])
def test_cad_style_rocker_bogie_analyses_like_its_rep103_twin(rover_files, terrain, accel):
    rep = load_rover(rover_files / "rep.urdf")
    assert [w.size_source for w in rep.wheels] == ["cylinder"] * 6
    reference = analyze(rep, terrain, accel_m_s2=accel)
    assert reference.rank_deficiency > 0  # left/right pairs share a contact line in the plane
    for name, forward in (("cad.urdf", "+x"), ("cad_y.urdf", "+y")):
        cad = load_rover(rover_files / name, forward=forward)
        assert [w.size_source for w in cad.wheels] == ["mesh"] * 6
        assert [w.joint for w in cad.wheels] == [w.joint for w in rep.wheels]  # the same front-to-rear order
        # binary STL stores float32: the mesh gives the size to about 5e-8
        assert [w.radius_m for w in cad.wheels] == pytest.approx([RADIUS_M] * 6, rel=1e-7)
        assert [w.width_m for w in cad.wheels] == pytest.approx([WIDTH_M] * 6, rel=1e-7)
        assert [w.axis_sign for w in cad.wheels] == [1, -1, 1, -1, 1, -1]  # the right side's axes are 0 0 -1
        result = analyze(cad, terrain, accel_m_s2=accel)
        assert result.total_torque_Nm == pytest.approx(reference.total_torque_Nm, rel=1e-6)
        for joint, values in _by_joint(reference).items():
            # a wrong frame, axis sign or size would differ at O(1); float32 meshes leave about 1e-7
            assert _by_joint(result)[joint] == pytest.approx(values, rel=1e-6, abs=1e-6), (name, joint)


def test_forward_axis_is_stated_and_needed(rover_files, cli):
    out = cli("analyze", rover_files / "cad_y.urdf", "--forward", "+y", "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["forward_axis"] == "+y" and any("turned about z" in note for note in data["notes"])
    wrong = cli("analyze", rover_files / "cad_y.urdf")
    assert wrong.status == 2
    assert "left_front_wheel_joint" in wrong.stderr and "--wheel JOINT=RADIUS[,WIDTH]" in wrong.stderr
    assert "--forward" in wrong.stderr


def test_package_meshes_through_package_dir_and_ros_package_path(rover_files, cli, monkeypatch):
    reference = analyze(load_rover(rover_files / "rep.urdf"), accel_m_s2=0.3)
    assert cli("analyze", rover_files / "cad_pkg.urdf").status == 2  # the mesh does not resolve: no wheels
    out = cli("analyze", rover_files / "cad_pkg.urdf", "--package-dir", f"rb_description={rover_files / 'pkg'}",
              "--accel", "0.3", "--json")
    assert out.status == 0, out.stderr
    normals = [w["normal_N"] for w in json.loads(out.stdout)["wheels"]]
    assert normals == pytest.approx(list(reference.normal_N()), rel=1e-6)
    (rover_files / "ros" / "rb_description").mkdir(parents=True)
    (rover_files / "ros" / "rb_description" / "meshes").symlink_to(rover_files / "pkg" / "meshes")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(rover_files / "ros"))
    assert load_rover(rover_files / "cad_pkg.urdf").wheels[0].size_source == "mesh"


def test_wheel_overrides_mark_wheels_without_usable_shapes(rover_files, cli):
    reference = analyze(load_rover(rover_files / "rep.urdf"), accel_m_s2=0.3)
    joints = [w.joint for w in reference.wheels]
    argv = ["analyze", rover_files / "cad_pkg.urdf", "--accel", "0.3", "--json"]
    for joint in joints:
        argv += ["--wheel", f"{joint}={RADIUS_M},{WIDTH_M}"]
    out = cli(*argv)
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert [w["size_source"] for w in data["wheels"]] == ["given"] * 6
    assert [w["normal_N"] for w in data["wheels"]] == pytest.approx(list(reference.normal_N()), rel=1e-9)
    bad = cli("analyze", rover_files / "rep.urdf", "--wheel", "left_rocker_jont=0.1")
    assert bad.status == 2 and "--wheel" in bad.stderr and "left_rocker_jont" in bad.stderr


def test_a_rocker_bogie_with_differential_holds_its_chassis(rover_files):
    result = analyze(load_rover(rover_files / "rep.urdf"), Slope(5.0), accel_m_s2=0.2)
    assert result.warnings == ()
    free = analyze(load_rover(rover_files / "rep.urdf", lock_passive=True), Slope(5.0), accel_m_s2=0.2)
    assert sum(free.normal_N()) == pytest.approx(sum(result.normal_N()), rel=1e-9)


def test_run_cli_helper_is_used(rover_files):  # keep run_cli imported for the in-process checks above
    assert run_cli("rovers").status == 0


def test_a_wheel_override_without_width_is_refused_by_the_soil_model(tmp_path, cli):
    import re

    text = re.sub(r"<collision[ >].*?</collision>", "", (ROOT / "urdf" / "rover2d.urdf").read_text(), flags=re.S)
    (tmp_path / "bare.urdf").write_text(text)
    wheels = ["--wheel", "front_wheel_joint=0.15", "--wheel", "rear_wheel_joint=0.15"]
    assert cli("analyze", tmp_path / "bare.urdf", *wheels).status == 0  # the observative model needs no width
    out = cli("simulate", tmp_path / "bare.urdf", *wheels, "--soil", "paper-table1", "--out", tmp_path / "r.npz")
    assert out.status == 2 and not (tmp_path / "r.npz").exists()
    assert "--wheel JOINT=RADIUS,WIDTH" in out.stderr and "width" in out.stderr


def _turned_urdf(text: str, yaw_rad: float) -> bytes:
    """The same rover described with every link frame turned by ``yaw_rad`` about z (coordinates p -> R p), as a
    model that drives along -y publishes it: joint origins T -> R T R^T and axes a -> R a (the joint frames turn
    with the links); shapes' and inertials' origins V -> R V (they stay where they are, with their own axes, so a
    tensor with ixx != iyy keeps its physical orientation)."""
    from lxml import etree

    from rover_pin.urdf import rpy_of, transform

    rotation = transform(rpy=(0.0, 0.0, yaw_rad))
    tree = etree.fromstring(text.encode())
    for element in tree.iter("visual", "collision", "inertial", "joint"):
        origin = element.find("origin")
        if origin is None:
            origin = etree.SubElement(element, "origin")
        frame = transform(rpy=[float(v) for v in origin.get("rpy", "0 0 0").split()])
        frame[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        turned = rotation @ frame @ rotation.T if element.tag == "joint" else rotation @ frame
        origin.set("xyz", " ".join(repr(float(v)) for v in turned[:3, 3]))
        origin.set("rpy", " ".join(repr(float(v)) for v in rpy_of(turned[:3, :3])))
    for axis in tree.iter("axis"):
        axis.set("xyz", " ".join(repr(float(v)) for v in rotation[:3, :3] @ [float(v) for v in axis.get("xyz").split()]))
    return etree.tostring(tree)


def test_a_minus_y_forward_rover_with_x_axis_wheels_analyses_like_its_rep103_twin(tmp_path, juno):
    path = tmp_path / "juno_minus_y.urdf"
    path.write_bytes(_turned_urdf((ROOT / "urdf" / "juno.urdf").read_text(), -np.pi / 2))
    assert b'<axis xyz="1.0 ' in path.read_bytes()  # the wheels turn about URDF x
    out = run_cli("analyze", path, "--forward", "-y", "--accel", "0.2", "--slope", "8", "--json")  # no '=' needed
    assert out.status == 0, out.stderr
    turned = json.loads(out.stdout)
    assert turned["forward_axis"] == "-y"
    reference = analyze(juno, Slope(8.0), accel_m_s2=0.2)
    assert [w["joint"] for w in turned["wheels"]] == [w.joint for w in reference.wheels]
    assert [w["normal_N"] for w in turned["wheels"]] == pytest.approx(list(reference.normal_N()), rel=1e-9, abs=1e-9)
    assert [w["tangential_N"] for w in turned["wheels"]] == pytest.approx(list(reference.tangential_N()), rel=1e-9, abs=1e-9)


def _cad_six_wheeler(miss_m: float) -> str:
    """A rigid six-wheeler as a CAD exporter writes it: wheel joint frames turned so that the axle is their z
    (rpy -pi/2 about x, axis 0 0 1), inertias with products, and the middle-left wheel ``miss_m`` above the plane
    of the others."""
    wheel = ('<link name="{n}"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.84"/>'
             '<inertia ixx="0.00761" ixy="0" ixz="0" iyy="0.00761" iyz="0" izz="0.01288"/></inertial>'
             '<collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.1185" length="0.0952"/>'
             '</geometry></collision></link>'
             '<joint name="{n}_joint" type="continuous"><parent link="base_link"/><child link="{n}"/>'
             '<origin xyz="{x} {y} {z!r}" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/></joint>')
    wheels = "".join(wheel.format(n=f"wheel_{side}{k}", x=x, y=y, z=-0.0812 + (miss_m if (k, side) == (1, "l") else 0))
                     for k, x in enumerate((0.3127, 0.0041, -0.3045)) for side, y in (("l", 0.2891), ("r", -0.2891)))
    return ('<?xml version="1.0"?><robot name="cad_six"><link name="base_link"><inertial>'
            '<origin xyz="0.0213 -0.0004 0.0617" rpy="0 0 0"/><mass value="31.7"/>'
            '<inertia ixx="0.7012" ixy="-0.0031" ixz="0.0108" iyy="1.3390" iyz="0.0007" izz="1.8826"/></inertial>'
            '<collision><geometry><box size="0.72 0.48 0.16"/></geometry></collision></link>' + wheels + "</robot>")


@pytest.mark.parametrize("three_d", [False, True])
def test_wheels_that_miss_a_plane_by_nanometres_analyse_and_say_so(tmp_path, three_d):
    path = tmp_path / "cad_six.urdf"
    path.write_text(_cad_six_wheeler(1e-8))  # 10 nm: a CAD export's round-off
    out = run_cli("analyze", path, *(["--3d"] if three_d else []), "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    mass = 31.7 + 6 * 1.84
    assert sum(w["normal_N"] for w in data["wheels"]) == pytest.approx(mass * 9.81, rel=1e-9)
    assert 1e-10 < data["geometry_mismatch_m"] < 1e-8  # what is left of the 10 nm, reported
    path.write_text(_cad_six_wheeler(1e-3))  # 1 mm: a rigid rover that cannot stand on all six
    lifted = json.loads(run_cli("analyze", path, *(["--3d"] if three_d else []), "--json").stdout)
    # it rests on the other five, in the plane (unilateral contact of a rigid planar rover) as in 3-D
    by_joint = {w["joint"]: w for w in lifted["wheels"]}
    assert lifted["wheels_in_contact"] == 5 and "wheel_l1_joint" not in lifted["stance"]
    assert not by_joint["wheel_l1_joint"]["in_contact"] and by_joint["wheel_l1_joint"]["normal_N"] == 0.0
    assert by_joint["wheel_l1_joint"]["gap_m"] == pytest.approx(1e-3, rel=1e-6)
    assert sum(w["normal_N"] for w in lifted["wheels"]) == pytest.approx(mass * 9.81, rel=1e-9)
