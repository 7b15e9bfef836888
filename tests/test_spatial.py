"""3-D observative analysis, checked against derivations that do not use the code under test: global force and
moment balance, the plane distribution of equal-stiffness loads, tip limits by hand statics, a hand rank count on a
rocker-bogie, the planar model as the limit, drift terms by finite differences, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_pin.model import load_rover, rover_from_urdf_bytes
from rover_pin.observative import analyze
from rover_pin.observative import SpatialProblem, analyze3d
from rover_pin.terrain import Profile
from rover_pin.terrain import Extruded, Heightmap, Plane
from rover_pin.urdf_build import RoverSpec, WheelSpec, build_urdf
from tests.conftest import run_cli
from tests.rocker_bogie import rocker_bogie_urdf, wheel_stl

G = 9.81


def four_wheeler(com=(0.0, 0.0, 0.1), half_track=0.35, front=0.4, rear=-0.4, radius=0.12, spatial=True):
    """A rigid, uncoupled four-wheel rover: wheels 2 kg, chassis 30 kg with its COM at ``com`` (chassis frame)."""
    wheels = [WheelSpec(f"{name}_wheel_joint", (x, y, -0.05), radius, 0.1, 2.0)
              for name, x, y in (("fl", front, half_track), ("fr", front, -half_track), ("rl", rear, half_track),
                                 ("rr", rear, -half_track))]
    urdf = build_urdf(RoverSpec("four", 30.0, (0.9, 0.6, 0.2), wheels, chassis_com_m=com))
    return rover_from_urdf_bytes(urdf.encode(), spatial=spatial)


def wrench_residuals(result, rover):
    """Static balance by hand: sum F_i + m g = 0 and sum (P_i - c) x F_i = 0 about the COM c (no motion)."""
    forces = result.forces_in_world_N()
    points = np.array([w.contact_point_in_world_m for w in result.wheels])
    weight = rover.total_mass_kg * result.gravity_in_world_m_s2
    force = forces.sum(axis=0) + weight
    moment = np.cross(points - result.com_in_world_m, forces).sum(axis=0)
    scale = rover.total_mass_kg * G
    return np.linalg.norm(force) / scale, np.linalg.norm(moment) / (scale * 1.0)


def bumpy_map(seed: int) -> Heightmap:
    rng = np.random.default_rng(seed)
    x, y = np.linspace(-3, 3, 41), np.linspace(-3, 3, 43)
    a, b, c = rng.uniform(-0.05, 0.05, 3)
    z = a * np.sin(1.1 * x)[None, :] + b * np.cos(0.9 * y)[:, None] + c * np.outer(y, x) * 0.1
    return Heightmap(x, y, z, source=f"bumps{seed}")


# --- balance ----------------------------------------------------------------------------------------------------


@settings(max_examples=12, deadline=None, derandomize=True)
@given(slope=st.floats(-25, 25), heading=st.floats(0, 360))
def test_static_balance_on_planes_at_random_headings(slope, heading):
    rover = four_wheeler(com=(0.05, -0.03, 0.12))
    result = analyze3d(rover, Plane(slope), yaw_deg=heading)
    force, moment = wrench_residuals(result, rover)
    assert force < 1e-9 and moment < 1e-9


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_static_balance_of_a_rocker_bogie_on_heightmaps(tmp_path, seed):
    (tmp_path / "rb.urdf").write_text(rocker_bogie_urdf())
    rover = load_rover(tmp_path / "rb.urdf", spatial=True)
    result = analyze3d(rover, bumpy_map(seed), x_m=0.3, y_m=-0.2, yaw_deg=20.0 * seed)
    force, moment = wrench_residuals(result, rover)
    assert force < 1e-9 and moment < 1e-9
    assert np.max(np.abs(result.contacts.gaps_m)) < 1e-9  # every wheel on the ground


# --- equal stiffness ---------------------------------------------------------------------------------------------


def test_rigid_four_wheeler_loads_form_a_plane_distribution():
    """Minimising sum N_i^2 under the three normal equilibrium equations (vertical force, roll and pitch moments
    about a point of the ground plane, where the in-plane forces have no moment) gives, by Lagrange,
    N_i = A + B x_i + C y_i. Four points, three parameters: the fit must be exact."""
    rover = four_wheeler(com=(0.11, 0.07, 0.1), front=0.45, rear=-0.35, half_track=0.3)
    for slope, heading in ((0.0, 0.0), (12.0, 35.0), (-8.0, 200.0)):
        result = analyze3d(rover, Plane(slope), yaw_deg=heading)
        assert not any(w.normal_determinate for w in result.wheels)  # statically indeterminate
        points = np.array([w.contact_point_in_world_m for w in result.wheels])
        frame = result.contacts.frames_in_world[0]
        local = (points - points.mean(axis=0)) @ frame[:, :2]  # coordinates in the ground plane
        design = np.column_stack([np.ones(4), local])
        coeffs, *_ = np.linalg.lstsq(design, result.normal_N(), rcond=None)
        assert design @ coeffs == pytest.approx(result.normal_N(), rel=1e-9, abs=1e-9)
        assert sum(result.normal_N()) == pytest.approx(rover.total_mass_kg * G * math.cos(math.radians(slope)),
                                                       rel=1e-9)


def test_stiffness_weights_the_undetermined_share_only():
    """A rigid four-wheeler's normals are undetermined along one twist (+, -, -, +): stiffening one diagonal makes
    it carry more, while the axle totals (set by the pitch balance) stay."""
    rover = four_wheeler(com=(0.05, 0.0, 0.1))
    equal = analyze3d(rover, Plane(5.0), yaw_deg=60.0)
    stiff = analyze3d(rover, Plane(5.0), yaw_deg=60.0, stiffness=[4, 1, 1, 4])
    diagonal = [0, 3]
    assert stiff.normal_N()[diagonal].sum() > equal.normal_N()[diagonal].sum() + 1.0
    for a, b in zip(stiff.axles, equal.axles):
        assert a["normal_determinate"] and a["normal_N"] == pytest.approx(b["normal_N"], rel=1e-9)
    force, moment = wrench_residuals(stiff, rover)
    assert force < 1e-9 and moment < 1e-9


# --- tip limits by hand statics ------------------------------------------------------------------------------------


def test_envelope_matches_hand_statics_for_a_symmetric_rover():
    """Across the slope both uphill wheels unload together at tan s = (track / 2) / h; facing uphill the front
    pair unloads at tan s = b_rear / h, with h the COM height above the ground and b_rear the COM's distance to the
    rear (downhill) axle, both in the rover's frame."""
    from rover_pin.stability import envelope

    # Across: a rover symmetric front/rear and left/right (COM centred), so that both uphill wheels unload together.
    rover = four_wheeler(com=(0.0, 0.0, 0.15), front=0.4, rear=-0.4, half_track=0.35, radius=0.12)
    h = float(SpatialProblem(rover).kin.com_in_world_m[2])  # the ground is z = 0 on flat ground
    slopes = {s["heading_deg"]: s for s in envelope(rover, [90.0, 270.0])["headings"]}
    assert math.tan(math.radians(slopes[90.0]["max_slope_deg"])) == pytest.approx(0.35 / h, rel=1e-9)
    assert math.tan(math.radians(slopes[270.0]["max_slope_deg"])) == pytest.approx(0.35 / h, rel=1e-9)
    # Facing uphill or downhill: the COM 0.06 m forward, so b_rear = 0.46 m and b_front = 0.34 m (plus the wheels).
    rover = four_wheeler(com=(0.06, 0.0, 0.15), front=0.4, rear=-0.4, half_track=0.35, radius=0.12)
    problem = SpatialProblem(rover)
    h, com_x = float(problem.kin.com_in_world_m[2]), float(problem.kin.com_in_world_m[0])
    rear_x, front_x = (float(problem.kin.contact_points_in_world_m[k, 0]) for k in (2, 0))
    slopes = {s["heading_deg"]: s for s in envelope(rover, [0.0, 180.0])["headings"]}
    assert math.tan(math.radians(slopes[0.0]["max_slope_deg"])) == pytest.approx((com_x - rear_x) / h, rel=1e-9)
    assert math.tan(math.radians(slopes[180.0]["max_slope_deg"])) == pytest.approx((front_x - com_x) / h, rel=1e-9)
    assert slopes[0.0]["limiting_wheel"].startswith("f") and slopes[180.0]["limiting_wheel"].startswith("r")
    # and the analysis at that slope puts the lifting wheels at zero load
    at_limit = analyze3d(rover, Plane(slopes[0.0]["max_slope_deg"]), yaw_deg=0.0)
    assert at_limit.normal_N()[:2] == pytest.approx([0.0, 0.0], abs=1e-7)


@pytest.mark.parametrize("heading", [35.0, 80.0, 135.0, 250.0])
def test_envelope_agrees_with_direct_solves_at_any_heading(heading):
    """Independent of the envelope's algebra: solve the rover standing on the plane at the envelope's slope; the
    limiting wheel's normal load is zero there and every wheel is loaded just below it."""
    from rover_pin.stability import envelope

    rover = load_rover("juno", spatial=True)
    limit = envelope(rover, [heading])["headings"][0]
    at = analyze3d(rover, Plane(limit["max_slope_deg"]), yaw_deg=heading)
    wheel = [w.joint for w in at.wheels].index(limit["limiting_wheel"])
    assert at.normal_N()[wheel] == pytest.approx(0.0, abs=1e-6)
    assert min(analyze3d(rover, Plane(limit["max_slope_deg"] - 0.5), yaw_deg=heading).normal_N()) > 1.0


def test_friction_limit_by_hand():
    """A rover with its COM centred, facing uphill, held by equal torques: each wheel pushes m g sin s / 4 up the
    slope. The front pair carries N_f = m g (b cos s - h sin s) / (2 L) (moments about the rear contact line, wheel
    base L = 2 b), so the front needs |F| / N = mu first: (L / 2) tan s = mu (b - h tan s), i.e.
    tan s = mu b / (L / 2 + mu h)."""
    from rover_pin.stability import envelope

    rover = four_wheeler(com=(0.0, 0.0, 0.15))
    h = float(SpatialProblem(rover).kin.com_in_world_m[2])
    mu, b, wheelbase = 0.3, 0.4, 0.8
    out = envelope(rover, [0.0], mu=mu)["headings"][0]
    assert out["limit"] == "friction" and out["limiting_wheel"].startswith("f")
    assert math.tan(math.radians(out["max_slope_deg"])) == pytest.approx(mu * b / (wheelbase / 2 + mu * h), rel=1e-9)


# --- a rocker-bogie with its differential ---------------------------------------------------------------------------


def test_rocker_bogie_determinacy_by_hand_rank_count(tmp_path):
    """Moments about a point of the ground plane: the normal loads (6) enter the vertical force, roll and pitch of
    the whole rover, the two bogie pivots and the differential (6 equations): determined. The longitudinal ones
    follow from each wheel's drive torque: determined. The lateral ones (6) only enter the lateral force and the yaw
    moment (2 equations): a 4-dimensional indeterminacy."""
    (tmp_path / "rb.urdf").write_text(rocker_bogie_urdf())
    rover = load_rover(tmp_path / "rb.urdf", spatial=True)
    result = SpatialProblem(rover, Plane(6.0), yaw_deg=30.0).solve(torque_Nm=3.0)
    assert result.rank_deficiency == 4
    assert all(w.normal_determinate and w.longitudinal_determinate for w in result.wheels)
    assert not any(w.lateral_determinate for w in result.wheels)


# --- the planar model as a limit ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name, accel, slope", [("juno", 0.3, 0.0), ("juno", -0.2, 7.0), ("rover2d", 0.25, 4.0)])
def test_planar_limit(name, accel, slope):
    """On a plane with heading 0 and a left/right symmetric rover, what the planar model determines is the same."""
    from rover_pin.terrain import Slope

    planar = analyze(load_rover(name), Slope(slope), accel_m_s2=accel)
    spatial = analyze3d(load_rover(name, spatial=True), Plane(slope), accel_m_s2=accel)
    assert spatial.total_torque_Nm == pytest.approx(planar.total_torque_Nm, rel=1e-9)
    for p_axle, s_axle in zip(planar.axles, spatial.axles):
        if p_axle.normal_determinate:
            assert s_axle["normal_N"] == pytest.approx(p_axle.normal_N, rel=1e-9)
        if p_axle.tangential_determinate:
            assert s_axle["tangential_N"] == pytest.approx(p_axle.tangential_N, rel=1e-9, abs=1e-9)
    for p_wheel, s_wheel in zip(planar.wheels, spatial.wheels):
        if p_wheel.normal_determinate:
            assert s_wheel.normal_N == pytest.approx(p_wheel.normal_N, rel=1e-9)
        if p_wheel.tangential_determinate:
            assert s_wheel.longitudinal_N == pytest.approx(p_wheel.tangential_N, rel=1e-9, abs=1e-9)


def test_extruded_profile_reproduces_the_planar_profile_analysis(rover2d):
    x = np.linspace(-2.0, 6.0, 401)
    profile = Profile(x, 0.1 * np.sin(1.3 * x))
    planar = analyze(rover2d, profile, accel_m_s2=0.2, speed_m_s=0.5, x_m=2.0)
    spatial = analyze3d(load_rover("rover2d", spatial=True), Extruded(profile), accel_m_s2=0.2, speed_m_s=0.5, x_m=2.0)
    assert spatial.normal_N() == pytest.approx(planar.normal_N(), rel=1e-8)
    assert [w.longitudinal_N for w in spatial.wheels] == pytest.approx(list(planar.tangential_N()), rel=1e-8)
    assert spatial.total_torque_Nm == pytest.approx(planar.total_torque_Nm, rel=1e-8)


def test_mirror_wheels_tie_and_the_indicators_name_both():
    """Juno is left-right symmetric, so on an extruded profile at heading 0 each left wheel carries what its right
    twin does and no lateral force. The indicators must list both twins and name the first, whatever rounding
    left; and the lateral reactions are zero to rounding of the loads."""
    from rover_pin.indicators import indicators_3d

    x = np.linspace(-3.0, 4.0, 351)
    rover = load_rover("juno", spatial=True)
    result = analyze3d(rover, Extruded(Profile(x, 0.08 * np.sin(1.1 * x))), x_m=0.4)
    loads = {w.joint: w.normal_N for w in result.wheels}
    for left in ("front_left_wheel_joint", "rear_left_wheel_joint"):
        assert loads[left] == pytest.approx(loads[left.replace("left", "right")], rel=1e-12)
    assert max(abs(w.lateral_N) for w in result.wheels) < 1e-10 * max(loads.values())
    ind = indicators_3d(result, rover)
    assert ind["max_friction_ratio_joints"] == ["rear_left_wheel_joint", "rear_right_wheel_joint"]
    assert ind["max_friction_ratio_joint"] == "rear_left_wheel_joint"
    assert len(ind["min_normal_joints"]) == 2 and ind["min_normal_joint"] == ind["min_normal_joints"][0]


@pytest.mark.parametrize("name", ["juno", "rocker_bogie"])
def test_one_settle_for_both_roots_agrees_on_an_extruded_profile(name):
    """``settle`` chooses the root joint: the planar rover's (x, z, pitch) from the exact 1-D closest point and the
    spatial rover's free-flyer pose from the rim contact points must be the same pose on a profile extruded along y
    (every passive joint too); the planar root refuses a y or a heading."""
    import pinocchio as pin

    from rover_pin.contact import settle
    from rover_pin.errors import OptionError

    x = np.linspace(-3.0, 4.0, 351)
    profile = Profile(x, 0.06 * np.sin(1.4 * x) + 0.02 * x)
    planar, spatial = load_rover(name), load_rover(name, spatial=True)
    q_planar = settle(planar, profile, 0.3)
    q_spatial = settle(spatial, Extruded(profile), 0.3)
    rpy = pin.rpy.matrixToRpy(pin.Quaternion(q_spatial[3:7]).toRotationMatrix())
    assert q_spatial[[0, 2]] == pytest.approx(q_planar[[0, 1]], abs=1e-12)
    assert q_spatial[1] == pytest.approx(0.0, abs=1e-12) and rpy[[0, 2]] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert rpy[1] == pytest.approx(q_planar[2], abs=1e-12)
    for joint in planar.passive_joints:
        i, j = planar.model.getJointId(joint), spatial.model.getJointId(joint)
        assert q_spatial[spatial.model.joints[j].idx_q] == pytest.approx(q_planar[planar.model.joints[i].idx_q],
                                                                         abs=1e-11)
    with pytest.raises(OptionError, match="y_m"):
        settle(planar, profile, 0.3, y_m=0.1)
    with pytest.raises(OptionError, match="yaw_rad"):
        settle(planar, profile, 0.3, yaw_rad=0.2)


# --- drift terms by finite differences ---------------------------------------------------------------------------


@pytest.mark.parametrize("surface", [Plane(9.0), bumpy_map(5)], ids=["plane", "heightmap"])
def test_drift_terms_by_finite_differences(tmp_path, surface):
    """For each wheel, with v keeping its contact point at rest (its three rows zero) and any a, the central
    difference of d/dt (rows v) along q(t), v(t) = v + a t converges at second order to rows a + drift. (On uneven
    ground no motion keeps all six wheels from slipping at once, so each wheel is checked on its own.)"""
    import pinocchio as pin

    from rover_pin.contact import contacts

    (tmp_path / "rb.urdf").write_text(rocker_bogie_urdf())
    rover = load_rover(tmp_path / "rb.urdf", spatial=True)
    q = SpatialProblem(rover, surface, x_m=0.2, y_m=0.1, yaw_deg=25.0).kin.q
    rng = np.random.default_rng(0)
    base = contacts(rover, surface, q)
    for i in range(len(rover.wheels)):
        rows = base.rows[3 * i:3 * i + 3]
        null = np.linalg.svd(rows)[2][3:].T
        v = null @ rng.normal(size=null.shape[1])
        v *= 1.0 / np.linalg.norm(v)
        a = rng.normal(size=rover.model.nv)
        exact = contacts(rover, surface, q, v)
        predicted = exact.rows[3 * i:3 * i + 3] @ a + exact.drift[3 * i:3 * i + 3]

        def g(t, v=v, a=a, i=i):
            vt = v + a * t
            kin = contacts(rover, surface, pin.integrate(rover.model, q, v * t + 0.5 * a * t * t), vt)
            return kin.rows[3 * i:3 * i + 3] @ vt

        errors = [np.max(np.abs((g(h) - g(-h)) / (2 * h) - predicted)) for h in (1e-3, 5e-4)]
        assert errors[-1] < 1e-4 * max(1.0, np.max(np.abs(predicted))), rover.wheels[i].joint
        assert errors[1] < errors[0] / 3.0  # second order: halving h divides the error by about 4


@pytest.mark.parametrize("surface", [Plane(9.0), bumpy_map(3), Extruded(Profile.from_function(
    lambda x: 0.06 * np.sin(2.0 * x), -3.0, 3.0))], ids=["plane", "heightmap", "extruded"])
def test_the_settle_jacobian_is_the_central_difference_of_the_gaps(tmp_path, surface):
    """The rest pose's Gauss-Newton and SLSQP use the exact gap Jacobian (the rim point's rate chained with the
    surface's distance gradient and the free-flyer's rpy rates). Away from contact (gaps of centimetres, random
    roll, pitch and rocker angles of a CAD export along +y: rotated frames, mesh wheels), it must equal the central
    difference of the gaps, whose error is O(h^2) ~ 1e-10 here; so must the COM height's gradient."""
    from rover_pin.contact import RestPose

    wheel_stl(tmp_path / "wheel.stl")
    (tmp_path / "cad.urdf").write_text(rocker_bogie_urdf(cad=True, forward="+y"))
    rover = load_rover(tmp_path / "cad.urdf", spatial=True, forward="+y")
    rng = np.random.default_rng(11)
    for _ in range(3):
        pose = RestPose(rover, surface, *rng.uniform(-0.5, 0.5, 2), rng.uniform(-math.pi, math.pi))
        u = pose.start() + rng.normal(0.0, 0.05, pose.start().size)
        gaps, jacobian = pose.gaps_and_jacobian(u)
        assert gaps == pytest.approx(pose.gaps(u), abs=1e-15)
        h = 1e-5
        steps = np.eye(u.size) * h
        central = np.column_stack([(pose.gaps(u + e) - pose.gaps(u - e)) / (2 * h) for e in steps])
        np.testing.assert_allclose(jacobian, central, rtol=0, atol=1e-8)
        height = [pose.com_height_and_gradient(u + e)[0] - pose.com_height_and_gradient(u - e)[0] for e in steps]
        np.testing.assert_allclose(pose.com_height_and_gradient(u)[1], np.array(height) / (2 * h), rtol=0, atol=1e-8)


# --- the command line and bad input --------------------------------------------------------------------------------


def test_cross_slope_loads_the_downhill_pair_more(cli):
    out = cli("analyze", "juno", "--3d", "--slope", "10", "--heading", "90", "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["model"] == "3d" and data["heading_deg"] == 90.0
    wheels = {w["joint"]: w for w in data["wheels"]}
    for axle in ("front", "rear"):
        left, right = wheels[f"{axle}_left_wheel_joint"], wheels[f"{axle}_right_wheel_joint"]
        assert left["normal_N"] > right["normal_N"] + 100.0  # heading 90: the left side is downhill
        assert left["lateral_N"] < 0 and right["lateral_N"] < 0  # the ground pushes the rover uphill (to its right)
    total = np.sum([w["force_in_world_N"] for w in data["wheels"]], axis=0)
    assert total == pytest.approx([0.0, 0.0, data["total_mass_kg"] * G], abs=1e-8)
    for key in ("com_in_world_m", "gravity_in_world_m_s2", "resolution"):
        assert key in data
    assert "stability_margin_edge" in data["indicators"]
    table = cli("analyze", "juno", "--3d", "--slope", "10", "--heading", "90")
    assert "equal contact stiffness" in table.stdout


def test_stability_command(cli, tmp_path):
    out = cli("stability", "juno", "--headings", "0:180:5", "--mu", "0.6", "--plot", tmp_path / "env.svg", "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["rover"] == "juno_a" and data["mu"] == 0.6 and len(data["headings"]) == 5
    for h in data["headings"]:
        assert set(h) >= {"heading_deg", "max_slope_deg", "limit", "limiting_wheel"}
        assert h["limit"] in ("wheel-lift", "friction") and 0.0 <= h["max_slope_deg"] <= 90.0
    assert (tmp_path / "env.svg").read_text().startswith("<?xml")


@pytest.mark.parametrize("args, fragment", [
    (["--3d", "--heightmap", "irregular.csv"], "regular grid"),
    (["--3d", "--heightmap", "holes.npz"], "holes"),
    (["--3d", "--heightmap", "ok.npz", "--x", "40"], "off the terrain"),
    (["--3d", "--steer", "front_left_wheel_joint=10"], "not a steering joint"),
    (["--3d", "--indicators"], "planar-only"),
    (["--3d", "--drawbar-height", "0.3"], "needs --drawbar"),
    (["--heading", "30"], "needs --3d"),
    (["--3d", "--stiffness", "1,2"], "--stiffness"),
])
def test_3d_bad_input(tmp_path, args, fragment):
    x, y = np.linspace(-2, 2, 9), np.linspace(-2, 2, 9)
    np.savez(tmp_path / "ok.npz", x_m=x, y_m=y, z_m=np.zeros((9, 9)))
    holes = np.zeros((9, 9))
    holes[4, 4] = np.nan
    np.savez(tmp_path / "holes.npz", x_m=x, y_m=y, z_m=holes)
    (tmp_path / "irregular.csv").write_text("x_m,y_m,z_m\n" + "\n".join(f"{a},{b},0" for a in x for b in y[:-1])
                                            + "\n9,9,0\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    out = run_cli("analyze", "juno", *[tmp_path / a if a.endswith((".csv", ".npz")) else a for a in args])
    assert out.status == 2, out.stdout
    assert len(out.stderr.strip().splitlines()) == 1 and fragment in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_rigid_four_wheeler_rests_on_three_wheels_of_a_saddle(tmp_path):
    """On z = 0.4 x y no plane meets all four wheels: the rover rests on three, tilted so that its COM is over their
    triangle, and the fourth hangs above the ground. Checked by statics: the ground's forces add up to M g (world
    z) with no horizontal part, every normal load is >= 0, and the lifted wheel carries nothing."""
    x, y = np.linspace(-3, 3, 31), np.linspace(-3, 3, 31)
    np.savez(tmp_path / "twist.npz", x_m=x, y_m=y, z_m=0.4 * np.outer(y, x))
    rover = four_wheeler()
    result = SpatialProblem(rover, Heightmap.from_file(tmp_path / "twist.npz")).solve()
    lifted = [w for w in result.wheels if not w.in_contact]
    assert len(lifted) == 1 and lifted[0].gap_m > 0.01 and lifted[0].normal_N == 0.0
    assert min(w.normal_N for w in result.wheels) >= 0.0
    total = np.array([w.force_in_world_N for w in result.wheels]).sum(axis=0)
    assert total == pytest.approx([0.0, 0.0, rover.total_mass_kg * 9.81], abs=1e-6)


def test_a_rigid_rover_that_would_roll_over_is_refused(tmp_path):
    """Across a 76 deg slope (z = 4 y) the COM is beyond the downhill wheels: no three wheels can hold it."""
    from rover_pin.errors import TerrainContactError

    x, y = np.linspace(-3, 3, 31), np.linspace(-3, 3, 31)
    np.savez(tmp_path / "steep.npz", x_m=x, y_m=y, z_m=4.0 * np.outer(y, np.ones_like(x)))
    with pytest.raises(TerrainContactError, match="rolls over"):
        SpatialProblem(four_wheeler(), Heightmap.from_file(tmp_path / "steep.npz"))


# --- steady turning ------------------------------------------------------------------------------------------------


@pytest.fixture()
def steered(tmp_path):
    from tests.rocker_bogie import steered_four_wheeler_urdf

    path = tmp_path / "steered.urdf"
    path.write_text(steered_four_wheeler_urdf())
    return path


def test_turn_steering_puts_every_wheel_on_one_centre(steered):
    """Each steered wheel's rolling direction (cos d, sin d) is perpendicular to the line from the ICR at
    (x_rear_axle, 1/K) to the wheel: d = atan((x_i - x_c) / (1/K - y_i)), here with x_c = -0.45 m."""
    from rover_pin.turning import steering_for_curvature

    rover = load_rover(steered, spatial=True)
    angles = steering_for_curvature(rover, 0.4)
    for name, y in (("fl_steer_joint", 0.35), ("fr_steer_joint", -0.35)):
        assert angles[name] == pytest.approx(math.atan2(0.45 + 0.45, 1 / 0.4 - y), rel=1e-12)
    # and the steered rover can roll: the speed solve finds the turning motion
    turned = load_rover(steered, spatial=True, steer=angles)
    problem = SpatialProblem(turned, speed_m_s=0.8)
    assert np.max(np.abs(problem.kin.rows @ problem.kin.v)) < 1e-12


@pytest.mark.parametrize("curvature, speed", [(0.5, 1.0), (-0.3, 1.5)])
def test_steady_turn_balances_the_centripetal_force(steered, curvature, speed):
    """Sum of ground forces + M g = M a_com, with a_com = -omega^2 (c - ICR) (horizontal, toward the centre) and
    omega = V / (1/K - y_com) (V the COM speed along the chassis x axis); the moments about the COM equal the rate
    of the centroidal angular momentum, from Pinocchio's centroidal dynamics (an algorithm independent of the KKT)."""
    import pinocchio as pin

    from rover_pin.turning import steady_turn

    out = steady_turn(steered, curvature, speed)
    rover = load_rover(steered, spatial=True, steer={k: math.radians(v) for k, v in
                                                     out["turn"]["steering_deg"].items()})
    problem = SpatialProblem(rover, speed_m_s=speed)
    result = problem.solve(accel_m_s2=0.0)
    com = result.com_in_world_m
    omega = speed / (1.0 / curvature - com[1])
    icr = np.array([-0.45, 1.0 / curvature, com[2]])
    a_com = -omega**2 * (com - icr)
    forces = result.forces_in_world_N()
    mass = rover.total_mass_kg
    assert forces.sum(axis=0) + mass * result.gravity_in_world_m_s2 == pytest.approx(mass * a_com, abs=1e-9)
    data = rover.new_data()
    dh = pin.computeCentroidalMomentumTimeVariation(rover.model, data, result.q, problem.kin.v,
                                                    result.joint_accelerations)
    points = np.array([w.contact_point_in_world_m for w in result.wheels])
    moment = np.cross(points - data.com[0], forces).sum(axis=0)
    assert moment == pytest.approx(np.array(dh.angular), abs=1e-9)
    # the outer wheels take the load; left and right trade about 2 M a h / track (the wheels' gyroscopic moment
    # adds a little)
    normals = {w["joint"]: w["load_transfer_N"] for w in out["wheels"]}
    outer, inner = (("fr", "rr"), ("fl", "rl")) if curvature > 0 else (("fl", "rl"), ("fr", "rr"))
    gain = sum(normals[f"{k}_wheel_joint"] for k in outer) - sum(normals[f"{k}_wheel_joint"] for k in inner)
    lateral_accel = abs(a_com[1])
    assert gain == pytest.approx(2 * mass * lateral_accel * com[2] / 0.7, rel=0.15)


def test_turning_refuses_skid_steer_and_conflicting_options(steered):
    out = run_cli("analyze", "juno", "--3d", "--curvature", "0.5", "--speed", "1")
    assert out.status == 2 and "no steering joints" in out.stderr and "--curvature" in out.stderr
    from tests.rocker_bogie import steered_four_wheeler_urdf

    # steered front wheels, but a second unsteered axle: rear wheels at two x (add a middle axle by hand)
    text = steered_four_wheeler_urdf().replace("</robot>", (
        '<link name="mid_wheel"><inertial><mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.0144" '
        'iyz="0" izz="0.01"/></inertial><collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder '
        'radius="0.12" length="0.1"/></geometry></collision></link><joint name="mid_wheel_joint" type="continuous">'
        '<origin xyz="0 0.35 -0.05"/><parent link="chassis"/><child link="mid_wheel"/><axis xyz="0 1 0"/></joint>'
        "</robot>"))
    steered.write_text(text)
    out = run_cli("analyze", steered, "--3d", "--curvature", "0.5", "--speed", "1")
    assert out.status == 2 and "skid-steer" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    out = run_cli("analyze", steered, "--3d", "--curvature", "0.5", "--speed", "1", "--steer", "fl_steer_joint=3")
    assert out.status == 2 and "--steer" in out.stderr


def test_a_single_track_rover_is_flagged_not_given_an_envelope(cli, tmp_path):
    """rover2d's two wheels sit on one line: nothing holds its roll in 3-D, so on a cross-slope it rolls over."""
    result = analyze3d(load_rover("rover2d", spatial=True), Plane(5.0), yaw_deg=90.0)
    assert [code for code, _ in result.warnings] == ["not-held"] and "chassis roll" in result.warnings[0][1]
    assert analyze3d(load_rover("juno", spatial=True), Plane(5.0), yaw_deg=90.0).warnings == ()
    out = cli("stability", "rover2d", "--plot", tmp_path / "x.png")
    assert out.status == 2 and "chassis roll" in out.stderr and not (tmp_path / "x.png").exists()
    bad = cli("stability", "juno", "--headings", "0:a:3", "--plot", tmp_path / "x.png")
    assert bad.status == 2 and "--headings '0:a:3'" in bad.stderr


def test_com_in_chassis_is_the_same_for_the_planar_and_3d_models():
    """The root is reset to its neutral pose (a free flyer's is the identity quaternion, not zeros)."""
    planar, spatial = load_rover("juno"), load_rover("juno", spatial=True)
    assert spatial.com_in_chassis_m() == pytest.approx(planar.com_in_chassis_m(), abs=1e-12)
    assert np.all(np.isfinite(spatial.com_in_chassis_m()))


def test_a_steering_axis_written_minus_z_turns_the_other_way(steered):
    """The same rover with its steering joints' axes written 0 0 -1: the joint angles change sign, the wheels point
    the same way, so the turn is the same."""
    from rover_pin.turning import steady_turn, steering_for_curvature

    flipped = steered.with_name("flipped.urdf")
    flipped.write_text(steered.read_text().replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 -1"/>'))
    plain = steering_for_curvature(load_rover(steered, spatial=True), 0.4)
    minus = steering_for_curvature(load_rover(flipped, spatial=True), 0.4)
    assert minus == pytest.approx({k: -v for k, v in plain.items()}, rel=1e-12)
    a, b = steady_turn(steered, 0.4, 1.0), steady_turn(flipped, 0.4, 1.0)
    assert [w["normal_N"] for w in b["wheels"]] == pytest.approx([w["normal_N"] for w in a["wheels"]], rel=1e-9)


def test_the_stability_margin_says_what_it_measures_and_gives_both_planes(cli):
    """Cross-slope s (heading 90: the left side downhill): with the COM at height h above the ground, b across from
    the downhill wheels' line and b_up from the uphill one, the horizontal margins to those edges are
    b cos s - h sin s and b_up cos s + h sin s, the in-plane ones b and b_up; the front and rear edges run down the
    fall line, so both projections keep their distance |dy|. Hand geometry from the contact points."""
    for slope in (12.0, 40.0):  # at 40 deg the downhill edge is nearest horizontally, the front edge in the plane
        data = json.loads(cli("analyze", "juno", "--3d", "--slope", str(slope), "--heading", "90", "--json").stdout)
        ind = data["indicators"]
        points = np.array([w["contact_point_in_world_m"] for w in data["wheels"]])
        com = np.array(data["com_in_world_m"])
        s = np.radians(slope)
        normal = np.array([-np.sin(s), 0.0, np.cos(s)])  # the plane rises along world x
        up = np.array([np.cos(s), 0.0, np.sin(s)])  # up the fall line, in the plane
        order = np.argsort(points[:, 0])
        b = float(up @ (com - points[order[0]]))  # from the downhill wheels' line
        b_up = float(up @ (points[order[-1]] - com))
        h = float(normal @ (com - points[order[0]]))
        front, rear = points[:, 1].max() - com[1], com[1] - points[:, 1].min()  # heading 90: chassis x is world y
        assert ind["stability_margin_in_ground_plane_m"] == pytest.approx(min(b, b_up, front, rear), rel=1e-6)
        assert ind["stability_margin_m"] == pytest.approx(
            min(b * np.cos(s) - h * np.sin(s), b_up * np.cos(s) + h * np.sin(s), front, rear), rel=1e-6)
        assert "horizontal" in ind["stability_margin_measured"]


@pytest.mark.parametrize("heading_deg", [0.0, 30.0])
def test_3d_drawbar_height_moves_load_as_hand_statics_says(heading_deg):
    """A drawbar pulling back with F at height h above flat ground, on a rover at rest: the moment balance about
    the rear contact line (pitch axis, the drawbar along world -x) gives N_front = (m g d_com - h F_x') / L, so
    raising the point by dh moves dh F' / L of normal load from the front axle to the rear one, where F' is the
    drawbar's component along the rover's axis, F cos(heading), and L the wheelbase between the contact points.
    The total normal load stays m g, and the tangential reactions sum to the pull."""
    pull_N, heading = 200.0, math.radians(heading_deg)

    def axles(height):
        out = run_cli("analyze", "juno", "--3d", "--heading", str(heading_deg), "--drawbar", str(pull_N),
                      "--drawbar-height", str(height), "--json")
        assert out.status == 0, out.stderr
        data = json.loads(out.stdout)
        wheels = sorted(data["wheels"], key=lambda w: -w["x_in_chassis_m"])
        front, rear = wheels[:2], wheels[2:]
        return data, sum(w["normal_N"] for w in front), np.mean([w["x_in_chassis_m"] for w in front]), \
            np.mean([w["x_in_chassis_m"] for w in rear])

    low, front_low, x_front, x_rear = axles(0.0)
    high, front_high, _, _ = axles(0.25)
    weight_N = low["total_mass_kg"] * 9.81
    for data in (low, high):
        assert sum(w["normal_N"] for w in data["wheels"]) == pytest.approx(weight_N, rel=1e-3)
        forces = np.array([w["force_in_world_N"] for w in data["wheels"]]).sum(axis=0)
        assert forces[0] == pytest.approx(pull_N, rel=1e-9)  # the ground holds the pull back
    wheelbase_m = x_front - x_rear
    expected_N = -0.25 * pull_N * math.cos(heading) / wheelbase_m
    assert front_high - front_low == pytest.approx(expected_N, rel=2e-3)
    assert high["external_forces"][0]["force_in_world_N"] == [-pull_N, 0.0, 0.0]


def test_tip_over_is_hand_statics_and_comes_after_the_first_wheel_lift():
    """A rigid four-wheeler whose chassis COM is 0.1 m forward and 0.08 m left of centre (so the rover's is
    30 / 38 of that: four 2 kg wheels, symmetric), at height h above the ground (hand: chassis 30 kg at 0.15 m above
    its origin, wheels at -0.05 m, the origin r + 0.05 m up), half track b = 0.35 m, axles at +-0.4 m. Across the
    slope with its left side downhill (heading 90) it tips over the left edge at atan((b - e) / h), the right side
    downhill (270) at atan((b + e) / h); uphill (0) over the rear edge at atan((0.4 + x) / h). Under equal stiffness
    (loads linear in position) the lighter diagonal's uphill wheel lifts first, well before. Independently, the
    unilateral analysis stands 0.1 deg below the tip-over slope with a tip-over margin of 0.1 deg and non-negative
    loads, and rolls over 0.1 deg beyond it."""
    from rover_pin.errors import TerrainContactError
    from rover_pin.indicators import indicators_3d
    from rover_pin.stability import envelope

    e, b, r = 0.08, 0.35, 0.12
    rover = four_wheeler(com=(0.1, e, 0.15), front=0.4, rear=-0.4, half_track=b, radius=r)
    origin_height = r + 0.05
    h = origin_height + (30.0 * 0.15 + 4 * 2.0 * -0.05) / 38.0
    e_com, x_com = 30.0 * e / 38.0, 30.0 * 0.1 / 38.0  # the wheels are symmetric: the chassis's offsets, weighted
    result = envelope(rover, [0.0, 90.0, 270.0])
    rows = {row["heading_deg"]: row for row in result["headings"]}
    expected = {90.0: math.atan((b - e_com) / h), 270.0: math.atan((b + e_com) / h),
                0.0: math.atan((0.4 + x_com) / h)}
    for heading, angle in expected.items():
        assert rows[heading]["tip_over_slope_deg"] == pytest.approx(math.degrees(angle), abs=1e-9)
        assert rows[heading]["wheel_lift_slope_deg"] <= rows[heading]["tip_over_slope_deg"] + 1e-9
    assert rows[90.0]["tip_over_edge"] in ("fl_wheel_joint-rl_wheel_joint", "rl_wheel_joint-fl_wheel_joint")
    assert rows[90.0]["wheel_lift_slope_deg"] < rows[90.0]["tip_over_slope_deg"] - 1.0  # off centre: lifts first
    assert rows[90.0]["max_slope_deg"] == rows[90.0]["wheel_lift_slope_deg"]  # no mu: today's number, kept
    tip = rows[90.0]["tip_over_slope_deg"]
    below = analyze3d(rover, Plane(tip - 0.1), yaw_deg=90.0)
    assert indicators_3d(below, rover)["tip_over_margin_deg"] == pytest.approx(0.1, abs=1e-6)
    assert min(below.normal_N()) >= -1e-9 and sum(w.in_contact for w in below.wheels) == 3
    with pytest.raises(TerrainContactError, match="rolls over"):
        analyze3d(rover, Plane(tip + 0.1), yaw_deg=90.0)


def test_soil_compliance_presses_a_rigid_rover_in_compatibly():
    """--soil: the four normal loads of a rigid four-wheeler on flat ground are not fixed by statics (one twist
    mode); with each wheel's secant pressure-sinkage stiffness they must be those of a rigid body pressed into the
    soil: its wheel sinkages lie on a plane, z_FL - z_FR - z_RL + z_RR = 0 for the rectangle of wheels (compatibility,
    derived here, not by the code). The loads still balance the weight (sum N = m g), differ from the equal-stiffness
    ones (Bekker's sinkage is not linear in the load), and each sinkage carries its load on the soil."""
    from rover_pin.commands.analyze import analyze
    from rover_pin.commands.specs import COMMANDS
    from rover_pin.terramechanics import load_soil, wheel_forces

    rover = four_wheeler(com=(0.12, 0.08, 0.15))
    request = COMMANDS["analyze"].request(urdf="four", three_d=True, soil="dry-sand")
    soil = analyze(request, load=lambda _request, **_options: rover)
    equal = analyze(COMMANDS["analyze"].request(urdf="four", three_d=True), load=lambda _request, **_options: rover)
    z = {w["joint"][:2]: w["static_sinkage_m"] for w in soil["wheels"]}
    normals = {w["joint"][:2]: w["normal_N"] for w in soil["wheels"]}
    assert abs(z["fl"] - z["fr"] - z["rl"] + z["rr"]) <= 1e-8 * max(z.values())
    assert sum(normals.values()) == pytest.approx(rover.total_mass_kg * G, rel=1e-9)
    moved = max(abs(a["normal_N"] - b["normal_N"]) for a, b in zip(soil["wheels"], equal["wheels"]))
    assert moved > 0.5  # N: the twist mode moved
    sand = load_soil("dry-sand")
    for wheel, entry in zip(rover.wheels, soil["wheels"]):
        carried = float(wheel_forces(sand, wheel.radius_m, wheel.width_m, entry["static_sinkage_m"], 0.0).normal_N)
        assert carried == pytest.approx(entry["normal_N"], rel=1e-9)
    assert soil["resolution"].startswith("soil compliance") and soil["soil_compliance"]["iterations"] < 60


def test_soil_is_3d_only_and_not_with_stiffness(cli):
    planar = cli("analyze", "juno", "--soil", "dry-sand")
    assert planar.status == 2 and "--soil" in planar.stderr and "--3d" in planar.stderr
    both = cli("analyze", "juno", "--3d", "--soil", "dry-sand", "--stiffness", "1,1,2,2")
    assert both.status == 2 and "--stiffness" in both.stderr and len(both.stderr.strip().splitlines()) == 1
    table = cli("analyze", "juno", "--3d", "--slope", "10", "--soil", "dry-sand")
    assert table.status == 0, table.stderr


def test_3d_axles_give_their_chassis_x_at_any_heading():
    """The axles' x_m is world x, which at heading 90 is the same for every axle; x_in_chassis_m is the mean
    chassis x of their wheels' contact points: on a cross-slope, directly below the wheel centres (the slope runs
    along the chassis y), so the URDF's axle positions."""
    from rover_pin.model import load_rover
    from rover_pin.shipped import shipped_urdf

    rover = load_rover(shipped_urdf("rocker_bogie"), spatial=True)
    centres = {w.joint: w.x_in_chassis_m for w in rover.wheels}
    out = run_cli("analyze", "rocker_bogie", "--3d", "--slope", "10", "--heading", "90", "--json")
    assert out.status == 0, out.stderr
    axles = json.loads(out.stdout)["axles"]
    assert [len(a["joints"]) for a in axles] == [2, 2, 2]
    assert np.ptp([a["x_m"] for a in axles]) < 1e-9  # world x: one value at heading 90
    for axle in axles:
        assert axle["x_in_chassis_m"] == pytest.approx(np.mean([centres[j] for j in axle["joints"]]), abs=1e-9)
    assert axles[0]["x_in_chassis_m"] > axles[1]["x_in_chassis_m"] > axles[2]["x_in_chassis_m"]  # front to rear


@pytest.mark.parametrize("spatial", [False, True], ids=["planar-root", "free-flyer-root"])
def test_either_roots_ground_forces_give_the_com_the_acceleration_pinocchio_finds(spatial):
    """One ObservativeProblem and one WheelReaction for both roots. Newton, independently of the KKT rows: the
    wheels' ``force_in_world_N`` summed, plus the weight, equals the rate of the linear momentum that Pinocchio's
    centroidal algorithm computes from the solved (q, v, a), moving on a bumpy profile with a split; the planar
    root's forces have no y component and no lateral reaction (None, not 0)."""
    import pinocchio as pin

    rover = load_rover("juno", spatial=spatial)
    x = np.linspace(-3.0, 3.0, 601)
    profile = Profile(x, 0.04 * np.sin(2 * np.pi * x / 1.7) + 0.02 * np.cos(2 * np.pi * x / 0.9))
    from rover_pin.observative import ObservativeProblem

    problem = ObservativeProblem(rover, profile, speed_m_s=0.8, x_m=0.3, couplings=False)
    result = problem.solve(accel_m_s2=0.3, weights=[0.1, 0.2, 0.3, 0.4])
    rate = pin.computeCentroidalMomentumTimeVariation(rover.model, rover.new_data(), result.q, result.v,
                                                      result.joint_accelerations).linear
    weight_N = rover.total_mass_kg * G
    total = result.forces_in_world_N().sum(axis=0) + rover.total_mass_kg * np.array(rover.model.gravity.linear)
    np.testing.assert_allclose(total, rate, rtol=0, atol=1e-9 * weight_N)
    assert abs(float(np.asarray(rate) @ [1, 0, 0])) > 0.1 * rover.total_mass_kg * 0.3  # it does accelerate
    assert all((w.lateral_N is None) is not spatial for w in result.wheels)
    if not spatial:
        assert np.all(result.forces_in_world_N()[:, 1] == 0.0)


def test_friction_cones_on_the_planar_root_by_the_coupled_totals():
    """The cones, |t| <= mu n, are the free-flyer's, shared. Juno's <mimic> couplings leave each wheel's tangential
    share open and fix only the total: T = sum t_i, N = sum n_i. So by hand the least friction that holds the rover is
    mu* = |T| / N: any mu above it is met by choosing the shares (totals and normal loads unchanged), any below it
    slides."""
    from rover_pin.errors import SlidingError
    from rover_pin.observative import ObservativeProblem

    problem = ObservativeProblem(load_rover("juno"), Plane(12.0))
    free = problem.solve(accel_m_s2=0.4)
    assert not any(w.tangential_determinate for w in free.wheels)
    least = abs(free.tangential_N().sum()) / free.normal_N().sum()
    assert max(w.friction_ratio for w in free.wheels) > 1.05 * least  # the minimum norm is outside the cone
    held = problem.solve(accel_m_s2=0.4, mu=1.01 * least)
    assert max(w.friction_ratio for w in held.wheels) <= 1.01 * least * (1 + 1e-6)
    assert held.tangential_N().sum() == pytest.approx(free.tangential_N().sum(), rel=1e-9)
    np.testing.assert_allclose(held.normal_N(), free.normal_N(), rtol=1e-9)
    assert held.total_torque_Nm == pytest.approx(free.total_torque_Nm, rel=1e-9)
    with pytest.raises(SlidingError):
        problem.solve(accel_m_s2=0.4, mu=0.99 * least)


def test_the_chassis_pitch_acceleration_is_about_the_chassis_y_axis_on_both_roots():
    """A rover on one axle line (every wheel at x = 0) with its COM 10 cm ahead tips nose down: at the first instant
    its chassis pitch acceleration is > 0 (the glossary's sign), and the free flyer's, read about the chassis y
    axis, is the planar root's (the same body, pivoting about the same line), not the vertical acceleration that
    sits at the planar root's index on the free flyer."""
    from rover_pin.contact import root_configuration
    from rover_pin.observative import ObservativeProblem

    planar = ObservativeProblem(four_wheeler(com=(0.1, 0.0, 0.1), front=0.0, rear=0.0, spatial=False))
    rover = four_wheeler(com=(0.1, 0.0, 0.1), front=0.0, rear=0.0)
    q = planar.kin.q  # (x, z, pitch) of the planar root, then the joints
    spatial = ObservativeProblem(rover, q=root_configuration(rover, q[0], 0.0, q[1], 0.0, q[2], 0.0)).solve()
    expected = planar.solve().chassis_pitch_accel_rad_s2
    assert expected > 1.0
    assert spatial.chassis_pitch_accel_rad_s2 == pytest.approx(expected, rel=1e-9)
    assert abs(spatial.joint_accelerations[2]) < 1e-9 * expected  # the free flyer's vertical one is another thing
