"""Thueer's minimum friction requirement (rover_pin.traction), checked against derivations, not against itself.

* **Any rover on a plane.** Newton gives the total contact force F = m (a_COM - g). Forces parallel to F at every
  wheel balance any mechanism that stands under the effective gravity g - a, so the bound |F_t| / F_n of the total is
  reached: on a plane of slope s, heading phi from uphill *in the plane*, forward acceleration a,
  mu* = sqrt(g^2 sin^2 s + a^2 + 2 a g sin s cos phi) / (g cos s). rover-pin's heading H is the yaw about the world
  z axis, so phi is the angle of the plane's tangent whose horizontal projection points at H:
  cos phi = cos H / sqrt(cos^2 H + sin^2 H cos^2 s) (at rest phi does not matter).
* mu* never exceeds the rover's own split's largest friction ratio (the split's reactions are one choice).
* On rough ground, a brute-force search over the reactions the dynamics allow finds no choice that needs less; the
  optimum's forces obey Newton's law and lie within their cones.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_pin.model import load_rover, rover_from_urdf_bytes
from rover_pin.observative import ObservativeProblem
from rover_pin.terrain import Plane
from rover_pin.traction import _equations, min_required_friction
from tests.conftest import URDF_DIR

G = 9.81
RNG_SEED = 20261224


def plane_identity(slope_deg: float, heading_deg: float, accel_m_s2: float) -> float:
    """mu* on a plane (module docstring); ``heading_deg`` is the yaw about world z, 0 straight uphill."""
    s, h = math.radians(slope_deg), math.radians(heading_deg)
    cos_phi = math.cos(h) / math.sqrt(math.cos(h) ** 2 + math.sin(h) ** 2 * math.cos(s) ** 2)
    return math.sqrt(G**2 * math.sin(s) ** 2 + accel_m_s2**2 + 2 * accel_m_s2 * G * math.sin(s) * cos_phi) / (
        G * math.cos(s))


def random_rigid_rover_urdf(seed: int) -> str:
    """A rigid four-wheeler written as CAD exports it: wheel joints with their axes along z under an rpy, the
    chassis COM off centre in x, y and z, unequal front and rear wheels."""
    rng = np.random.default_rng(seed)
    front, rear = rng.uniform(0.3, 0.6), -rng.uniform(0.3, 0.6)
    half_track = rng.uniform(0.25, 0.45)
    radii = {"front": rng.uniform(0.08, 0.15), "rear": rng.uniform(0.08, 0.15)}
    com = (rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08), rng.uniform(0.05, 0.2))
    mass = rng.uniform(20.0, 60.0)
    links = [f'<link name="chassis"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/><mass value="{mass}"/>'
             '<inertia ixx="1.1" ixy="0" ixz="0" iyy="1.9" iyz="0" izz="2.6"/></inertial></link>']
    joints = []
    for name, x, y in (("fl", front, half_track), ("fr", front, -half_track), ("rl", rear, half_track),
                       ("rr", rear, -half_track)):
        r = radii["front" if name[0] == "f" else "rear"]
        m = 1.5
        axle = 0.5 * m * r**2
        side = m * (3 * r**2 + 0.1**2) / 12
        links.append(f'<link name="{name}_wheel"><inertial><mass value="{m}"/><inertia ixx="{side}" ixy="0" ixz="0" '
                     f'iyy="{side}" iyz="0" izz="{axle}"/></inertial><collision><geometry><cylinder radius="{r}" '
                     'length="0.1"/></geometry></collision></link>')
        joints.append(f'<joint name="{name}_wheel_joint" type="continuous"><origin xyz="{x} {y} {r - 0.2}" '
                      'rpy="-1.5707963267948966 0 0"/><parent link="chassis"/>'
                      f'<child link="{name}_wheel"/><axis xyz="0 0 1"/></joint>')
    return '<?xml version="1.0"?>\n<robot name="random_rigid">\n' + "\n".join(links + joints) + "\n</robot>\n"


def _rover(name: str, spatial: bool):
    if name == "random":
        return rover_from_urdf_bytes(random_rigid_rover_urdf(RNG_SEED).encode(), spatial=spatial)
    return load_rover(URDF_DIR / f"{name}.urdf", spatial=spatial)


ROVERS = ("juno", "rocker_bogie", "random")


@pytest.mark.parametrize("name", ROVERS)
@pytest.mark.parametrize("slope_deg,heading_deg,accel", [(12.0, 30.0, 0.0), (7.0, 115.0, 0.0), (20.0, 270.0, 0.0),
                                                         (12.0, 0.0, 0.3), (9.0, 180.0, -0.25), (0.0, 0.0, 0.4),
                                                         (12.0, 30.0, 0.3), (15.0, 250.0, -0.4)])
def test_the_plane_identity_in_3d(name, slope_deg, heading_deg, accel):
    problem = ObservativeProblem(_rover(name, True), Plane(slope_deg), yaw_deg=heading_deg)
    result = problem.solve(accel_m_s2=accel)
    best = min_required_friction(problem, result)
    assert best.min_required_friction == pytest.approx(plane_identity(slope_deg, heading_deg, accel), rel=1e-6,
                                                       abs=1e-9)
    split = max(w.friction_ratio for w in result.wheels)
    assert best.min_required_friction <= split * (1 + 1e-9)


@pytest.mark.parametrize("name", ROVERS)
@pytest.mark.parametrize("slope_deg,accel", [(0.0, 0.3), (10.0, 0.0), (15.0, 0.2), (-8.0, -0.3)])
def test_the_plane_identity_in_the_plane(name, slope_deg, accel):
    problem = ObservativeProblem(_rover(name, False), Plane(slope_deg))
    result = problem.solve(accel_m_s2=accel)
    assert min_required_friction(problem, result).min_required_friction == pytest.approx(
        plane_identity(abs(slope_deg), 0.0 if slope_deg >= 0 else 180.0, accel), rel=1e-6, abs=1e-9)


def test_the_plane_identity_on_a_heightmap_tilted_about_an_oblique_axis(cli, tmp_path):
    """A plane z = p x + q y as a heightmap (slope atan(hypot(p, q)), fall line along -(p, q)), the rover at rest
    at a heading H from the world x axis: its heading from uphill is H - atan2(q, p)."""
    p, q = 0.12, -0.07
    xs, ys = np.linspace(-4.0, 4.0, 33), np.linspace(-4.0, 4.0, 33)
    X, Y = np.meshgrid(xs, ys)
    dem = tmp_path / "plane.npz"
    np.savez(dem, x_m=xs, y_m=ys, z_m=p * X + q * Y)
    slope = math.degrees(math.atan(math.hypot(p, q)))
    for name in ("juno", "rocker_bogie"):
        for heading in (20.0, 140.0):
            out = cli("analyze", name, "--3d", "--heightmap", dem, "--heading", str(heading), "--json")
            assert out.status == 0, out.stderr
            found = json.loads(out.stdout)["min_required_friction"]
            assert found == pytest.approx(plane_identity(slope, 0.0, 0.0), rel=1e-6)  # at rest: any heading


@settings(max_examples=25, deadline=None, derandomize=True)
@given(slope=st.floats(-25.0, 25.0), heading=st.floats(0.0, 360.0), accel=st.floats(-0.5, 0.5),
       name=st.sampled_from(ROVERS))
def test_the_best_torques_never_need_more_than_the_split(slope, heading, accel, name):
    rover = _rover(name, True)
    problem = ObservativeProblem(rover, Plane(slope), yaw_deg=heading)
    result = problem.solve(accel_m_s2=accel)
    best = min_required_friction(problem, result)
    split = max(w.friction_ratio for w in result.wheels if w.in_contact)
    assert best.min_required_friction <= split * (1 + 1e-9) + 1e-12


@pytest.fixture(scope="module")
def rough():
    from tests.golden_cases import write_terrain_files

    return write_terrain_files


@pytest.mark.parametrize("name,x,y,heading", [("juno", 0.2, 0.1, 20.0), ("juno", -0.6, 0.4, 200.0),
                                              ("rocker_bogie", 0.3, -0.2, 75.0)])
def test_on_rough_ground_no_choice_needs_less_and_the_optimum_obeys_newton(tmp_path, name, x, y, heading):
    from rover_pin.terrain import Heightmap
    from tests.golden_cases import write_terrain_files

    files = write_terrain_files(tmp_path)
    data = np.load(files["HEIGHTMAP"])
    surface = Heightmap(data["x_m"], data["y_m"], data["z_m"], "bumpy")
    rover = _rover(name, True)
    # Juno's <mimic> pairs cannot all roll without slip on bumps (different contact angles): driven apart there
    problem = ObservativeProblem(rover, surface, x_m=x, y_m=y, yaw_deg=heading, couplings=name != "juno")
    result = problem.solve(accel_m_s2=0.1)
    best = min_required_friction(problem, result)
    mu = best.min_required_friction
    # the optimum's forces: Newton for the whole rover (the COM's acceleration from Pinocchio's Jacobian) ...
    import pinocchio as pin

    data_pin = rover.new_data()
    a = np.asarray(result.joint_accelerations)
    pin.centerOfMass(rover.model, data_pin, result.q, result.v, a)
    total = best.forces_in_world_N[problem.stance].sum(axis=0)
    weight = problem.total_mass_kg * G
    np.testing.assert_allclose(total, problem.total_mass_kg * (data_pin.acom[0] - rover.model.gravity.linear),
                               atol=1e-7 * weight)
    # ... and within their cones
    ratios = [r for r in best.friction_ratios if r is not None]
    assert max(ratios) <= mu * (1 + 1e-6) + 1e-12
    # brute force: random choices in the affine set the dynamics leave, none needs less than mu
    E, h, reaction_cols, _, _ = _equations(problem, result)
    u0 = np.linalg.lstsq(E, h, rcond=None)[0]
    _, sv, vt = np.linalg.svd(E)
    null = vt[int(np.sum(sv > 1e-10 * sv[0])):].T
    rng = np.random.default_rng(RNG_SEED)
    u_best = np.r_[best.forces_in_contact_N[problem.stance].ravel()]
    lam_best = u_best.reshape(-1, reaction_cols.shape[1])
    z_best = np.linalg.lstsq(null[reaction_cols.ravel()], (lam_best - u0[reaction_cols]).ravel(), rcond=None)[0]
    for spread in (1e-3, 1e-2, 1e-1, 1.0):
        z = z_best + spread * weight * rng.standard_normal((4000, null.shape[1]))
        lam = u0[reaction_cols][None] + np.einsum("sck,nk->nsc", null[reaction_cols], z)
        normal = lam[..., -1]
        need = np.where(normal > 0, np.linalg.norm(lam[..., :-1], axis=-1) / np.where(normal > 0, normal, 1), np.inf)
        assert need.max(axis=1).min() >= mu * (1 - 1e-6)


def test_analyze_json_gives_the_best_torques_and_the_table_says_them(cli):
    out = cli("analyze", "juno", "--3d", "--slope", "12", "--heading", "30", "--json")
    payload = json.loads(out.stdout)
    assert payload["min_required_friction"] == pytest.approx(math.tan(math.radians(12.0)), rel=1e-6)
    assert set(payload["binding_wheels"]) <= {w["joint"] for w in payload["wheels"]} and payload["binding_wheels"]
    for w in payload["wheels"]:
        assert {"optimal_drive_torque_Nm", "optimal_friction_ratio", "optimal_force_in_world_N", "friction_ratio",
                "drive_torque_Nm"} <= set(w)
    # the holding torques carry the slope: summed over the wheels (Juno's axes are all +y), each torque / radius
    # is the ground's push along the rolling direction (at rest, no wheel spins up), which holds the weight's
    # component down the rolling direction, m g sin s cos phi (phi: the heading in the plane)
    along = sum(w["optimal_drive_torque_Nm"] / w["radius_m"] for w in payload["wheels"])
    s, h = math.radians(12.0), math.radians(30.0)
    cos_phi = math.cos(h) / math.sqrt(math.cos(h) ** 2 + math.sin(h) ** 2 * math.cos(s) ** 2)
    downhill = payload["total_mass_kg"] * G * math.sin(s) * cos_phi
    assert along == pytest.approx(downhill, rel=1e-6)
    assert payload["indicators"]["max_friction_ratio"] >= payload["min_required_friction"]
    table = cli("analyze", "juno", "--3d", "--slope", "12", "--heading", "30")
    line = next(line for line in table.stdout.splitlines() if line.startswith("min required friction"))
    assert re.search(r"0\.213 under the best wheel torques", line)
    planar = json.loads(cli("analyze", "rocker_bogie", "--slope", "10", "--accel", "0.2", "--json").stdout)
    assert planar["min_required_friction"] == pytest.approx(plane_identity(10.0, 0.0, 0.2), rel=1e-6)


def test_the_margins_slope_from_the_duals_is_the_margins_derivative():
    """ds/dmu from Clarabel's duals (the envelope theorem) against a central difference of s itself."""
    from rover_pin.traction import _margins

    rover = _rover("random", True)
    problem = ObservativeProblem(rover, Plane(14.0), yaw_deg=63.0)
    result = problem.solve(accel_m_s2=0.2)
    E, h, reaction_cols, _, _ = _equations(problem, result)
    weight = problem.total_mass_kg * G
    u0 = np.linalg.pinv(E) @ h
    _, sv, vt = np.linalg.svd(E)
    null = vt[int(np.sum(sv > 1e-10 * sv[0])):].T
    lam0, lamN = (u0[reaction_cols] / weight)[None], null[reaction_cols][None]
    for mu in (0.3, 0.5):
        _, _, slope = _margins(lam0, lamN, np.array([mu]))
        step = 1e-5
        up, down = _margins(lam0, lamN, np.array([mu + step]))[0], _margins(lam0, lamN, np.array([mu - step]))[0]
        assert slope[0] == pytest.approx((up[0] - down[0]) / (2 * step), rel=1e-4)


def test_a_batch_of_poses_gives_each_pose_its_own_answer():
    from rover_pin.traction import solve_batch

    rover = _rover("juno", True)
    rng = np.random.default_rng(RNG_SEED)
    cases = [(rng.uniform(0.0, 20.0), rng.uniform(0.0, 360.0)) for _ in range(12)]
    blocks = []
    for slope, heading in cases:
        problem = ObservativeProblem(rover, Plane(slope), yaw_deg=heading)
        E, h, reaction_cols, _, _ = _equations(problem, problem.solve())
        blocks.append((E, h))
    weight = np.full(len(cases), rover.total_mass_kg * G)
    mu, _, ok = solve_batch(np.array([b[0] for b in blocks]), np.array([b[1] for b in blocks]), reaction_cols,
                            weight, np.full(len(cases), np.inf))
    assert ok.all()
    np.testing.assert_allclose(mu, [math.tan(math.radians(s)) for s, _ in cases], rtol=1e-6)


def _affine_set_in_weights(problem, result):
    """(lam0 (1, s, c), lamN (1, s, c, k)): the stance's reactions lambda = lam0 + lamN z the dynamics leave, in
    weights, from numpy's own least squares and SVD (not rover-pin's)."""
    E, h, reaction_cols, _, _ = _equations(problem, result)
    weight = problem.total_mass_kg * G
    u0 = np.linalg.lstsq(E, h, rcond=None)[0]
    _, sv, vt = np.linalg.svd(E)
    null = vt[int(np.sum(sv > 1e-10 * sv[0])):].T
    return (u0[reaction_cols] / weight)[None], null[reaction_cols][None]


def _no_certificate(lam0, lamN, upper):
    """traction._certified_minimum certifying nothing: every pose to the cone programs."""
    return np.zeros(len(lam0), bool), np.full(len(lam0), np.nan), np.zeros(lam0.shape[:1] + lamN.shape[-1:])


def test_the_certified_optimum_is_the_cone_programs_and_no_nearby_choice_needs_less(monkeypatch):
    """On rough bumps every rocker-bogie pose is certified (every wheel binds at the optimum, every multiplier is
    positive). Its mu* equals the cone programs' (Clarabel, with the certificate turned off) to their precision,
    2e-9. At the certified optimum every wheel's ratio is mu* to 1e-12. No seeded choice in the affine set near it
    needs less."""
    import rover_pin.traction as traction

    surface = _rough_bumps()
    origin = surface.origin_m
    rover = _rover("rocker_bogie", True)
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(6):
        x, y, heading = rng.uniform(2.5, 9.5), rng.uniform(2.5, 6.5), rng.uniform(0.0, 360.0)
        problem = ObservativeProblem(rover, surface, x_m=x - origin[0], y_m=y - origin[1], yaw_deg=heading)
        result = problem.solve()
        lam0, lamN = _affine_set_in_weights(problem, result)
        certified, mu, z = traction._certified_minimum(lam0, lamN, np.array([np.inf]))
        assert certified[0]
        lam = lam0[0] + lamN[0] @ z[0]
        ratios = np.linalg.norm(lam[:, :-1], axis=1) / lam[:, -1]
        np.testing.assert_allclose(ratios, mu[0], rtol=0, atol=1e-12)
        with monkeypatch.context() as m:
            m.setattr(traction, "_certified_minimum", _no_certificate)
            cones, _ = traction._minimum_friction(lam0, lamN, np.array([np.inf]))
        assert mu[0] == pytest.approx(cones[0], rel=0, abs=2e-9)
        for spread in (1e-6, 1e-4, 1e-2):
            trial = z[0] + spread * rng.standard_normal((2000, z.shape[1]))
            lam = lam0[0][None] + np.einsum("sck,nk->nsc", lamN[0], trial)
            normal = lam[..., -1]
            need = np.where(normal > 0, np.linalg.norm(lam[..., :-1], axis=-1) / np.where(normal > 0, normal, 1),
                            np.inf)
            assert need.max(axis=1).min() >= mu[0] - 1e-12


def test_random_cone_problems_are_certified_only_where_the_certificate_holds(monkeypatch):
    """300 seeded random problems (four wheels, five internal forces): about half have an optimum where some wheel
    is inside its cone, so Newton's all-binding point there has a negative multiplier and is not the optimum (it
    needs up to 0.2 more friction). Only the others are certified, and every mu* equals the cone programs' (the
    certificate turned off) to their precision, 2e-9."""
    import rover_pin.traction as traction

    rng = np.random.default_rng(RNG_SEED)
    count, s, c, k = 300, 4, 3, 5
    lam0 = np.concatenate([rng.normal(0.0, 0.05, (count, s, 2)), rng.uniform(0.1, 0.4, (count, s, 1))], axis=2)
    lamN = rng.normal(0.0, 0.1, (count, s, c, k))
    unknown = np.full(count, np.inf)
    certified, mu_certified, _ = traction._certified_minimum(lam0, lamN, unknown)
    assert 0.3 < certified.mean() < 0.8
    mu, _ = traction._minimum_friction(lam0, lamN, unknown)
    monkeypatch.setattr(traction, "_certified_minimum", _no_certificate)
    cones, _ = traction._minimum_friction(lam0, lamN, unknown)
    np.testing.assert_allclose(mu, cones, rtol=0, atol=2e-9)
    np.testing.assert_allclose(mu_certified[certified], cones[certified], rtol=0, atol=2e-9)


def _gentle_bumps(tmp_path=None):
    """Gently bumpy ground: a 1.7 deg mean fall, two crossed 2 cm swells and a 7 cm mound (no slope over 10 deg)."""
    from rover_pin.terrain import Heightmap

    x, y = np.arange(0.0, 12.0, 0.1), np.arange(0.0, 9.0, 0.1)
    X, Y = np.meshgrid(x, y)
    z = (0.03 * X + 0.02 * np.sin(2 * np.pi * X / 2.3) * np.cos(2 * np.pi * Y / 2.1)
         + 0.02 * np.sin(2 * np.pi * (X + Y) / 1.9) + 0.07 * np.exp(-((X - 6.5) ** 2 + (Y - 4.5) ** 2) / 0.8))
    return Heightmap(x, y, z, "gentle bumps").local_frame()


def test_the_rocker_bogie_at_rest_on_gentle_bumps_stands_on_six_wheels_and_needs_little_friction():
    """At seeded poses: the rest pose has all six wheels down; the best torques need under 0.35; their forces carry
    the weight (Newton at rest: the vertical forces sum to m g), and each bogie's moment balances, by virtual work:
    the contact forces' generalized force at the bogie joint, sum_i J_P,i^T f_i, equals gravity's there."""
    import pinocchio as pin

    surface = _gentle_bumps()
    origin = surface.origin_m
    rover = _rover("rocker_bogie", True)
    weight = rover.total_mass_kg * G
    rng = np.random.default_rng(RNG_SEED)
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for _ in range(12):
        x, y, heading = rng.uniform(2.0, 10.0), rng.uniform(2.0, 7.0), rng.uniform(0.0, 360.0)
        problem = ObservativeProblem(rover, surface, x_m=x - origin[0], y_m=y - origin[1], yaw_deg=heading)
        best = min_required_friction(problem, problem.solve())
        assert problem.settled_stance.all()
        assert best.min_required_friction < 0.35
        assert best.forces_in_world_N[:, 2].sum() == pytest.approx(weight, rel=1e-9)
        data = rover.new_data()
        q = problem.kin.q
        pin.computeJointJacobians(rover.model, data, q)
        generalized = np.zeros(rover.model.nv)
        for i, wheel in enumerate(rover.wheels):
            jac = pin.getJointJacobian(rover.model, data, wheel.joint_id, frame)
            lever = problem.kin.contact_points_in_world_m[i] - data.oMi[wheel.joint_id].translation
            skew = np.array([[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]], [-lever[1], lever[0], 0]])
            generalized += (jac[:3] - skew @ jac[3:]).T @ best.forces_in_world_N[i]
        gravity = pin.computeGeneralizedGravity(rover.model, data, q)
        for name in ("left_bogie_joint", "right_bogie_joint"):
            k = rover.model.joints[rover.model.getJointId(name)].idx_v
            assert generalized[k] == pytest.approx(gravity[k], abs=1e-9 * weight * 1.0)


# --- maps ------------------------------------------------------------------------------------------------------------


def test_a_map_with_the_best_torques_gives_the_plane_identity_and_judges_by_it(cli, tmp_path):
    p, q = 0.12, -0.07
    xs, ys = np.arange(0.0, 8.0, 0.25), np.arange(0.0, 6.0, 0.25)
    X, Y = np.meshgrid(xs, ys)
    dem = tmp_path / "plane.npz"
    np.savez(dem, x_m=xs, y_m=ys, z_m=p * X + q * Y)
    out = cli("map", "juno", "--heightmap", dem, "--headings", "4", "--traction", "best", "--mu", "0.1",
              "--out", tmp_path / "map.npz", "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    assert payload["traction"] == "best" and "min_required_friction" in payload["fields"]
    fields = np.load(tmp_path / "map.npz")
    placed = fields["placed"]
    assert placed.sum() > 100
    np.testing.assert_allclose(fields["min_required_friction"][placed], math.hypot(p, q), rtol=1e-6)
    assert not fields["traversable"].any()  # 0.139 > 0.1 everywhere
    default = json.loads(cli("map", "juno", "--heightmap", dem, "--headings", "4", "--json").stdout)
    assert default["traction"] == "best"  # the default: the question a map must answer first
    split = cli("map", "juno", "--heightmap", dem, "--headings", "4", "--mu", "0.1", "--traction", "split",
                "--out", tmp_path / "s.npz", "--json")
    assert json.loads(split.stdout)["traction"] == "split"
    assert np.isnan(np.load(tmp_path / "s.npz")["min_required_friction"]).all()  # not computed: flagged NaN


@pytest.mark.parametrize("rover,region,step", [("juno", "-1.5:1.5,-0.8:0.8", "0.5"),
                                               ("rocker_bogie", "-1:1,-0.5:0.5", "1.0")])
def test_map_cells_with_the_best_torques_equal_analyze_3d(cli, tmp_path, rover, region, step):
    from tests.golden_cases import write_terrain_files

    files = write_terrain_files(tmp_path)
    out = cli("map", rover, "--heightmap", files["HEIGHTMAP"], "--region", region, "--step", step, "--heading-list",
              "0,135", "--traction", "best", "--out", tmp_path / "map.npz", "--json")
    assert out.status == 0, out.stderr
    fields = np.load(tmp_path / "map.npz")
    placed = np.argwhere(fields["placed"])
    assert len(placed)
    rng = np.random.default_rng(RNG_SEED)
    for k, j, i in placed[rng.choice(len(placed), size=min(3, len(placed)), replace=False)]:
        single = cli("analyze", rover, "--3d", "--heightmap", files["HEIGHTMAP"], "--x", repr(float(fields["x_m"][i])),
                     "--y", repr(float(fields["y_m"][j])), "--heading", repr(float(fields["heading_deg"][k])), "--json")
        assert single.status == 0, single.stderr
        assert fields["min_required_friction"][k, j, i] == pytest.approx(
            json.loads(single.stdout)["min_required_friction"], rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("rover", ["rigid", "rocker_bogie"])
def test_a_map_of_gentle_bumps_is_traversable_at_mu_06_with_the_best_torques(cli, tmp_path, rover):
    """The site of the rest-pose test (no slope over 10 deg) at mu = 0.6: under the best torques over 90 % of the
    poses a rover can be placed at (the wheels on the DEM) are traversable, for a rigid four-wheeler and the
    rocker-bogie; the rover's own equal split (kept as --traction split) never calls more of them traversable: the
    best torques need no more friction than any split."""
    surface = _gentle_bumps()
    dem = tmp_path / "bumps.npz"
    origin = surface.origin_m
    np.savez(dem, x_m=surface.x_m + origin[0], y_m=surface.y_m + origin[1], z_m=surface.z_m + origin[2])
    urdf = tmp_path / "rigid.urdf"
    urdf.write_text(random_rigid_rover_urdf(RNG_SEED))
    name = urdf if rover == "rigid" else "rocker_bogie"
    step = "0.5" if rover == "rigid" else "1.5"
    found = {}
    for traction in ("best", "split"):
        out = cli("map", name, "--heightmap", dem, "--step", step, "--headings", "4", "--mu", "0.6", "--traction",
                  traction, "--json", "--quiet")
        assert out.status == 0, out.stderr
        payload = json.loads(out.stdout)
        on_the_dem = payload["poses"] - payload["reasons"]["off the map"]
        found[traction] = payload["traversable"] / on_the_dem
    assert found["best"] > 0.9
    assert found["split"] <= found["best"]


def test_a_map_names_a_mechanism_that_cannot_rest_as_moving():
    """Two free rockers (no differential): under the best torques no pose has a rest state; the map says so with
    its own reason, "mechanism moves", never a number."""
    from rover_pin.maps import REASONS, _Solver
    from tests.rocker_bogie import rocker_bogie_urdf

    rover = rover_from_urdf_bytes(rocker_bogie_urdf(differential=False).encode(), spatial=True)
    out = _Solver(rover, Plane(3.0), 0.0, None, None, False, "best")(np.array([0.0, 0.5]), np.array([0.0, 0.0]),
                                                                      np.array([0.0, 1.0]))
    assert not out.placed.any() and [REASONS[int(r)] for r in out.reason] == ["mechanism moves"] * 2
    assert np.isnan(out.min_required_friction).all() and np.isnan(out.max_friction_ratio).all()


def _generalized_contact_force(rover, q, points, forces):
    """sum_i J_P,i^T f_i at q [N or N·m per coordinate]: each contact point's Jacobian from Pinocchio's joint
    Jacobian of its wheel (LOCAL_WORLD_ALIGNED, shifted from the joint origin to the point)."""
    import pinocchio as pin

    data = rover.new_data()
    pin.computeJointJacobians(rover.model, data, q)
    generalized = np.zeros(rover.model.nv)
    for i, wheel in enumerate(rover.wheels):
        jac = pin.getJointJacobian(rover.model, data, wheel.joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        lever = np.asarray(points[i]) - data.oMi[wheel.joint_id].translation
        skew = np.array([[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]], [-lever[1], lever[0], 0]])
        generalized += (jac[:3] - skew @ jac[3:]).T @ np.asarray(forces[i])
    return generalized, pin.computeGeneralizedGravity(rover.model, data, q)


def test_the_rocker_bogie_on_gentle_bumps_stands_under_its_own_split_in_full_static_equilibrium():
    """Under the equal split (analyze's default) at seeded poses: six wheels down, no moving mechanism, and every
    coordinate in balance by virtual work, sum_i J_P,i^T f_i + S tau = g(q) over all 16 (the chassis, the rockers and
    bogies, each wheel's spin with its torque), to 1e-9 m g · 1 m. Most of these poses cannot roll (six wheels on
    bumps have no common centre of rotation): the rover stands on its brakes, whose torques are flagged not
    determined. (Holding the split's zero torque there instead left the ground no longitudinal force, and the
    normals came out at -200 to -1500 N on a 326 N rover.)"""
    surface = _gentle_bumps()
    origin = surface.origin_m
    rover = _rover("rocker_bogie", True)
    weight = rover.total_mass_kg * G
    rng = np.random.default_rng(RNG_SEED + 1)
    braked = 0
    for _ in range(10):
        x, y, heading = rng.uniform(2.0, 10.0), rng.uniform(2.0, 7.0), rng.uniform(0.0, 360.0)
        problem = ObservativeProblem(rover, surface, x_m=x - origin[0], y_m=y - origin[1], yaw_deg=heading)
        result = problem.solve()
        codes = [code for code, _ in result.warnings]
        assert all(w.in_contact for w in result.wheels) and not problem.unheld_joints(), (x, y, heading, codes)
        forces = result.forces_in_world_N()
        assert forces[:, 2].sum() == pytest.approx(weight, rel=1e-9)
        assert min(w.normal_N for w in result.wheels) > 0.05 * weight
        generalized, gravity = _generalized_contact_force(rover, result.q, problem.kin.contact_points_in_world_m,
                                                          forces)
        for wheel, reaction in zip(rover.wheels, result.wheels):
            generalized[wheel.idx_v] += reaction.drive_torque_Nm
        np.testing.assert_allclose(generalized, gravity, rtol=0, atol=1e-9 * weight * 1.0)
        if "cannot-roll" in codes:
            braked += 1
            assert not any(w.drive_torque_determinate for w in result.wheels)
    assert braked >= 5  # the case this guards


def test_a_rover_that_cannot_roll_holds_a_slope_on_its_brakes(tmp_path, cli):
    """A rigid four-wheeler with toed-in front wheels (no common centre of rotation: it cannot roll) on a 10 deg
    slope, heading uphill. Hand statics: Newton (the forces sum to -m g) and Euler (no moment about the COM), and
    each wheel's spin balance, brake torque = r x longitudinal force (r = 0.12 m). The slope is held by the
    longitudinal forces, about m g sin s / 4 each, not by the toed-in wheels' laterals (1.47 of friction under the
    zero torque the split gave before); on a plane the best torques need tan s."""
    from tests.rocker_bogie import steered_four_wheeler_urdf

    urdf = tmp_path / "steered.urdf"
    urdf.write_text(steered_four_wheeler_urdf())
    out = cli("analyze", urdf, "--3d", "--slope", "10", "--steer", "fl_steer_joint=15,fr_steer_joint=-15", "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    assert "cannot-roll" in [w["code"] for w in payload["warnings"]]
    mass, gravity = payload["total_mass_kg"], np.array(payload["gravity_in_world_m_s2"])
    forces = np.array([w["force_in_world_N"] for w in payload["wheels"]])
    points = np.array([w["contact_point_in_world_m"] for w in payload["wheels"]])
    com = np.array(payload["com_in_world_m"])
    weight = mass * np.linalg.norm(gravity)
    np.testing.assert_allclose(forces.sum(axis=0), -mass * gravity, rtol=0, atol=1e-9 * weight)
    np.testing.assert_allclose(np.cross(points - com, forces).sum(axis=0), 0.0, rtol=0, atol=1e-9 * weight * 1.0)
    for wheel in payload["wheels"]:
        assert abs(wheel["drive_torque_Nm"]) == pytest.approx(0.12 * abs(wheel["longitudinal_N"]), rel=1e-9)
        assert wheel["drive_torque_determinate"] is False
        assert wheel["longitudinal_N"] == pytest.approx(weight * math.sin(math.radians(10.0)) / 4, rel=0.1)
    assert payload["indicators"]["max_friction_ratio"] < 0.25
    assert payload["min_required_friction"] == pytest.approx(math.tan(math.radians(10.0)), rel=1e-6)


SPLIT_CANNOT_HOLD = ("5.35", "3.0", "180")
"""A pose on a ridge across a 27 deg slope (:func:`_ridge`), heading downhill, where the rover can roll (the ground
is the same along y) and the equal split would need the ground to pull the rear wheels down; the best torques hold
all six (found by a map of the ridge under --traction split). On bumps six wheels cannot roll together, and the
rover holds every pose there on its brakes."""


def _ridge():
    """A 0.2 m ridge across a 27 deg slope, extruded along y."""
    from rover_pin.terrain import Heightmap

    x, y = np.arange(0.0, 12.0, 0.05), np.arange(0.0, 6.0, 0.1)
    X, _ = np.meshgrid(x, y)
    return Heightmap(x, y, 0.5 * X + 0.2 * np.exp(-((X - 6.0) / 0.2) ** 2), "ridge").local_frame()


def _rough_bumps():
    """The gentle bumps three times higher, on a 7 deg mean fall."""
    from rover_pin.terrain import Heightmap

    x, y = np.arange(0.0, 12.0, 0.1), np.arange(0.0, 9.0, 0.1)
    X, Y = np.meshgrid(x, y)
    z = (0.12 * X + 0.06 * np.sin(2 * np.pi * X / 2.3) * np.cos(2 * np.pi * Y / 2.1)
         + 0.06 * np.sin(2 * np.pi * (X + Y) / 1.9) + 0.15 * np.exp(-((X - 6.5) ** 2 + (Y - 4.5) ** 2) / 0.8))
    return Heightmap(x, y, z, "rough bumps").local_frame()


def _bumps_npz(tmp_path):
    surface = _ridge()
    origin = surface.origin_m
    dem = tmp_path / "bumps.npz"
    np.savez(dem, x_m=surface.x_m + origin[0], y_m=surface.y_m + origin[1], z_m=surface.z_m + origin[2])
    return dem


def test_analyze_refuses_a_pose_the_split_cannot_hold_and_names_what_holds_it(cli, tmp_path):
    """Where the rover's own split would need the ground to pull wheels down, and they lift and its mechanism
    moves, analyze refuses the pose in one line: the lifted wheels, the joints that would move and the friction
    the best torques need; --allow-moving gives the split's first instant, with both warnings."""
    dem = _bumps_npz(tmp_path)
    x, y, heading = SPLIT_CANNOT_HOLD
    args = ("analyze", "rocker_bogie", "--3d", "--heightmap", dem, "--x", x, "--y", y, "--heading", heading)
    refused = cli(*args)
    assert refused.status == 2 and refused.stdout == ""
    line = refused.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "left_rear_wheel_joint" in line and "left_bogie_joint" in line and "--allow-moving" in line
    assert len(refused.stderr.strip().splitlines()) == 1
    mu = float(re.search(r"friction of ([0-9.]+)", line).group(1))
    out = cli(*args, "--allow-moving", "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    codes = [w["code"] for w in payload["warnings"]]
    assert "not-held" in codes and "split-cannot-hold" in codes
    assert payload["min_required_friction"] == pytest.approx(mu, rel=1e-2) and mu < 0.6  # tan 27 deg = 0.5
    assert all(w["optimal_friction_ratio"] is not None for w in payload["wheels"])  # six wheels push


def test_a_map_calls_a_pose_the_split_cannot_hold_mechanism_moves_and_the_best_torques_place_it():
    """The same pose in a map: under --traction split its reason is "mechanism moves" (never the split's first
    instant); under the best torques it is placed, on six wheels, with the split's friction ratio inf (the split
    holds it at no friction)."""
    from rover_pin.maps import REASONS, _Solver

    surface = _ridge()
    origin = surface.origin_m
    rover = _rover("rocker_bogie", True)
    x, y, heading = (float(v) for v in SPLIT_CANNOT_HOLD)
    pose = (np.array([x - origin[0]]), np.array([y - origin[1]]), np.array([math.radians(heading)]))
    split = _Solver(rover, surface, 0.0, None, None, False, "split")(*pose)
    assert [REASONS[int(r)] for r in split.reason] == ["mechanism moves"] and not split.placed.any()
    best = _Solver(rover, surface, 0.0, None, None, False, "best")(*pose)
    assert best.placed.all() and best.wheels_in_contact[0] == 6 and np.isinf(best.max_friction_ratio[0])
    assert 0.5 < best.min_required_friction[0] < 0.6 and best.min_normal_N[0] > 0  # tan 27 deg = 0.5
    assert best.normal_N[0].sum() == pytest.approx(rover.total_mass_kg * G * math.cos(math.atan(0.5)), rel=0.05)

def test_a_rest_pose_keeps_the_differential_in_position():
    """The rest pose moves the differential's follower rocker with its leader (q_right = -q_left, the <mimic>
    multiplier), not only its velocity. (Before, the settle moved the leader alone: the right rocker stayed at 0 while
    the left turned 0.024 rad on the gentle bumps, and the chassis pitch took the difference.) In the plane both
    sides stand on one profile, so a differential holds both rockers at 0 there."""
    rover = _rover("rocker_bogie", True)
    model = rover.model
    left, right = (model.joints[model.getJointId(n)].idx_q for n in ("left_rocker_joint", "right_rocker_joint"))
    surface = _gentle_bumps()
    origin = surface.origin_m
    rng = np.random.default_rng(RNG_SEED + 2)
    turned = 0.0
    for _ in range(4):
        problem = ObservativeProblem(rover, surface, x_m=rng.uniform(2, 10) - origin[0],
                                     y_m=rng.uniform(2, 7) - origin[1], yaw_deg=rng.uniform(0, 360))
        q = problem.kin.q
        assert q[right] == pytest.approx(-q[left], abs=1e-12)
        turned = max(turned, abs(q[left]))
    assert turned > 1e-3  # the rockers did turn


def test_holding_torques_at_round_off_are_said_as_zero(cli):
    """On flat ground no torque holds Juno: the optimum's torques are round-off (1e-13 N·m), and the table says 0,
    not 3.77e-13; on a slope they carry it and are printed."""
    flat = cli("analyze", "juno").stdout
    line = next(s for s in flat.splitlines() if "their holding torques" in s)
    assert all(part.rsplit(" ", 1)[1] == "0" for part in line.split(": ", 1)[1].split(", ")), line
    sloped = cli("analyze", "juno", "--slope", "5").stdout
    line = next(s for s in sloped.splitlines() if "their holding torques" in s)
    assert all(float(part.rsplit(" ", 1)[1]) > 10.0 for part in line.split(": ", 1)[1].split(", ")), line
