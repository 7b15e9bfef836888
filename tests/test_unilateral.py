"""Unilateral contact in 3-D: a rigid rover on uneven ground rests on the wheels of the stance it really takes, the
others lifted with zero load, and its normals are >= 0 (checked against hand statics and wrench balance).

The test rover is a rigid four-wheeler written as a CAD exporter writes it: wheel joint frames turned so that the
axle is their z, inertias with products, the COM off-centre.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import run_cli

G = 9.81
CHASSIS_KG, WHEEL_KG = 31.7, 1.84
WHEELS = {"fl": (0.3127, 0.2891), "fr": (0.3127, -0.2891), "rl": (-0.3045, 0.2891), "rr": (-0.3045, -0.2891)}


def rigid_four_wheeler(com=(0.06, -0.05, 0.06)) -> str:
    wheel = ('<link name="wheel_{n}"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{m}"/>'
             '<inertia ixx="0.00761" ixy="0" ixz="0" iyy="0.00761" iyz="0" izz="0.01288"/></inertial>'
             '<collision><geometry><cylinder radius="0.1185" length="0.0952"/></geometry></collision></link>'
             '<joint name="wheel_{n}_joint" type="continuous"><parent link="base_link"/><child link="wheel_{n}"/>'
             '<origin xyz="{x} {y} -0.0812" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/></joint>')
    wheels = "".join(wheel.format(n=n, m=WHEEL_KG, x=x, y=y) for n, (x, y) in WHEELS.items())
    return ('<?xml version="1.0"?><robot name="skid4"><link name="base_link"><inertial>'
            f'<origin xyz="{com[0]} {com[1]} {com[2]}" rpy="0 0 0"/><mass value="{CHASSIS_KG}"/>'
            '<inertia ixx="0.7012" ixy="-0.0031" ixz="0.0108" iyy="1.3390" iyz="0.0007" izz="1.8826"/></inertial>'
            '<collision><geometry><box size="0.72 0.48 0.16"/></geometry></collision></link>' + wheels + "</robot>")


def _heightmap(path, z_of):
    x = np.linspace(-1.0, 1.0, 201)
    y = np.linspace(-1.0, 1.0, 201)
    xx, yy = np.meshgrid(x, y)
    np.savez(path, x_m=x, y_m=y, z_m=z_of(xx, yy))
    return path


def _analyze(urdf, heightmap, *extra):
    out = run_cli("analyze", urdf, "--3d", "--heightmap", heightmap, "--json", *extra)
    assert out.status == 0, out.stderr
    return json.loads(out.stdout)


def test_a_wheel_on_a_plateau_gives_a_three_wheel_stance_with_hand_statics(tmp_path):
    urdf = tmp_path / "skid4.urdf"
    urdf.write_text(rigid_four_wheeler())
    rise = 0.02  # the front-left quadrant is 2 cm higher, with smooth edges far from every wheel
    plateau = _heightmap(tmp_path / "plateau.npz", lambda x, y: rise * 0.25 * (1 + np.tanh(x / 0.03))
                         * (1 + np.tanh(y / 0.03)))
    data = _analyze(urdf, plateau)
    by = {w["joint"]: w for w in data["wheels"]}
    # FL on the plateau, its diagonal partner RR, and FR: the COM (y < 0 of the FL-RR diagonal) is on its side
    assert set(data["stance"]) == {"wheel_fl_joint", "wheel_rr_joint", "wheel_fr_joint"}
    assert data["wheels_in_contact"] == 3
    lifted = by["wheel_rl_joint"]
    assert not lifted["in_contact"] and lifted["gap_m"] > 1e-3
    assert lifted["normal_N"] == lifted["tangential_N"] == lifted["lateral_N"] == 0.0
    # three-point statics by hand: vertical normals (flat ground under each wheel) carry M g, with no moment
    # about the COM's vertical line. The equal-stiffness resolution also puts equal and opposite lateral forces
    # on the two front wheels (the rigid model leaves them open); at contact points 2 cm apart in height they
    # shift the normals by about |lateral| 0.02 m / 0.6 m, so the hand statics hold to that, and the exact
    # wrench balance (with every component) is checked below.
    mass = CHASSIS_KG + 4 * WHEEL_KG
    com = np.array(data["com_in_world_m"])
    names = ["wheel_fl_joint", "wheel_fr_joint", "wheel_rr_joint"]
    points = np.array([by[n]["contact_point_in_world_m"] for n in names])
    statics = np.vstack([np.ones(3), points[:, 0] - com[0], points[:, 1] - com[1]])
    expected = np.linalg.solve(statics, [mass * G, 0.0, 0.0])
    shift = max(abs(by[n]["lateral_N"]) for n in names) * rise / 0.5
    assert [by[n]["normal_N"] for n in names] == pytest.approx(expected, abs=shift + 1e-9 * mass * G)
    assert all(by[n]["normal_N"] > 0 for n in names)
    forces = np.array([w["force_in_world_N"] for w in data["wheels"]])
    contact = np.array([w["contact_point_in_world_m"] for w in data["wheels"]])
    weight = np.array([0.0, 0.0, -mass * G])
    assert np.abs(forces.sum(axis=0) + weight).max() <= 1e-9 * mass * G
    assert np.abs(np.cross(contact, forces).sum(axis=0) + np.cross(com, weight)).max() <= 1e-9 * mass * G
    assert lifted["drive_torque_Nm"] == 0.0  # a lifted wheel needs no torque
    # the indicators are the stance's: the lifted wheel supports nothing and needs no friction
    ind = data["indicators"]
    assert ind["lifted_wheels"] == ["wheel_rl_joint"]
    assert ind["max_friction_ratio"] == pytest.approx(max(by[n]["friction_ratio"] for n in names), rel=1e-12)
    assert ind["min_normal_N"] == pytest.approx(min(by[n]["normal_N"] for n in names), rel=1e-12)
    # the support polygon is the stance's triangle: at rest, the horizontal distance from the COM to its nearest
    # edge, by hand in the xy plane
    flat = points[:, :2]
    edges = [(flat[i], flat[j]) for i, j in ((0, 1), (1, 2), (2, 0))]
    def cross(u, v):
        return u[0] * v[1] - u[1] * v[0]

    distances = [abs(cross(b - a, com[:2] - a)) / np.linalg.norm(b - a) for a, b in edges]
    assert ind["stability_margin_m"] == pytest.approx(min(distances), rel=1e-9)
    assert "wheel_rl_joint" not in ind["stability_margin_edge"]


def test_every_wheel_on_flat_ground_is_todays_answer(tmp_path):
    """No regression: where every wheel touches with positive loads, the stance is all four."""
    urdf = tmp_path / "skid4.urdf"
    urdf.write_text(rigid_four_wheeler())
    data = json.loads(run_cli("analyze", urdf, "--3d", "--slope", "5", "--json").stdout)
    assert data["wheels_in_contact"] == 4 and all(w["in_contact"] and w["gap_m"] == 0.0 for w in data["wheels"])


@pytest.mark.parametrize("seed", range(4))
def test_random_rough_ground_balances_with_non_negative_normals(tmp_path, seed):
    rng = np.random.default_rng(1000 + seed)
    urdf = tmp_path / "skid4.urdf"
    urdf.write_text(rigid_four_wheeler(com=(rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06), 0.06)))
    waves = [(rng.uniform(-0.03, 0.03), rng.uniform(1.0, 4.0), rng.uniform(1.0, 4.0), rng.uniform(0, 2 * np.pi))
             for _ in range(3)]
    ground = _heightmap(tmp_path / "rough.npz", lambda x, y: sum(a * np.sin(kx * x + ky * y + p)
                                                                 for a, kx, ky, p in waves))
    data = _analyze(urdf, ground, "--heading", str(rng.uniform(0, 360)))
    mass = CHASSIS_KG + 4 * WHEEL_KG
    forces = np.array([w["force_in_world_N"] for w in data["wheels"]])
    points = np.array([w["contact_point_in_world_m"] for w in data["wheels"]])
    com = np.array(data["com_in_world_m"])
    weight = np.array([0.0, 0.0, -mass * G])
    assert all(w["normal_N"] >= 0.0 for w in data["wheels"])
    for w in data["wheels"]:
        if not w["in_contact"]:
            assert w["gap_m"] > 0.0 and w["force_in_world_N"] == [0.0, 0.0, 0.0]
    # the wrench of the ground's forces balances the weight at the COM (at rest)
    assert np.abs(forces.sum(axis=0) + weight).max() <= 1e-9 * mass * G
    moment = np.cross(points, forces).sum(axis=0) + np.cross(com, weight)
    assert np.abs(moment).max() <= 1e-9 * mass * G
    # the COM lies over the stance's support polygon (horizontal projection)
    stance = points[[w["in_contact"] for w in data["wheels"]], :2]
    assert len(stance) >= 3 and data["indicators"]["stability_margin_m"] > 0.0
    from scipy.spatial import Delaunay

    assert Delaunay(stance).find_simplex(com[:2]) >= 0


def test_view_shows_the_lifted_wheel_and_its_gap(tmp_path):
    """Juno with a 12 cm mound under its front-right wheel rests on three wheels; view --3d draws the lifted one's
    gap (a bar of the analysis's gap_m, along the ground's normal) and not a gap for the wheels that touch."""
    import json

    import numpy as np

    from tests.conftest import run_cli

    x = np.arange(-3.0, 3.0001, 0.05)
    X, Y = np.meshgrid(x, x)
    terrain = tmp_path / "mound.npz"
    np.savez(terrain, x_m=x, y_m=x, z_m=0.12 * np.exp(-((X - 0.40) ** 2 + (Y + 0.70) ** 2) / (2 * 0.3**2)))
    analysis = run_cli("analyze", "juno", "--3d", "--heightmap", terrain, "--json")
    assert analysis.status == 0, analysis.stderr
    wheels = json.loads(analysis.stdout)["wheels"]
    lifted = [w for w in wheels if not w["in_contact"]]
    assert len(lifted) == 1 and lifted[0]["gap_m"] > 0.05
    scene = run_cli("view", "juno", "--3d", "--heightmap", terrain, "--commands", tmp_path / "scene.json")
    assert scene.status == 0, scene.stderr
    commands = json.loads((tmp_path / "scene.json").read_text())["commands"]
    gaps = {c["path"].rsplit("/", 1)[-1]: c for c in commands if "/gaps/" in c.get("path", "")}
    assert set(gaps) == {lifted[0]["joint"]}
    transforms = [c for c in commands if c.get("path", "").endswith("/gaps/" + lifted[0]["joint"])
                  and c.get("type") == "set_transform"]
    assert transforms
    matrix = np.array(transforms[-1]["matrix"]).reshape(4, 4).T  # Meshcat sends column-major
    assert np.linalg.norm(matrix[:3, 2]) == pytest.approx(lifted[0]["gap_m"], rel=1e-9)


def test_batched_solves_at_a_three_wheel_stance_equal_single_solves():
    """solve_batch at a stance with a lifted wheel gives the lifted wheel no share of the torque, as solve() does
    (it used to pass the given split on, 1.5 N off on Juno on a mound); seeded random splits and accelerations."""
    import numpy as np

    from rover_pin.model import load_rover
    from rover_pin.observative import SpatialProblem
    from rover_pin.terrain import Heightmap

    x = np.arange(-3.0, 3.0001, 0.05)
    X, Y = np.meshgrid(x, x)
    mound = Heightmap(x, x, 0.12 * np.exp(-((X - 0.40) ** 2 + (Y + 0.70) ** 2) / (2 * 0.3**2)))
    problem = SpatialProblem(load_rover("juno", spatial=True), mound)
    assert problem.settled_stance.sum() == 3
    rng = np.random.default_rng(20261218)
    accels, shares = rng.uniform(-0.3, 0.3, 12), rng.dirichlet(np.ones(4), 12)
    batch = problem.solve_batch("accel", accels, shares)
    for k in range(12):
        single = problem.solve(accel_m_s2=float(accels[k]), weights=shares[k])
        if not np.array_equal([w.in_contact for w in single.wheels], problem.settled_stance):
            continue  # solve() lifted another wheel there: the batch keeps the settled stance by contract
        np.testing.assert_allclose(batch["normal_N"][k], single.normal_N(), rtol=0, atol=1e-9)
        assert batch["total_torque_Nm"][k] == pytest.approx(single.total_torque_Nm, rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("slope, heading", [(15.0, 90.0), (20.0, 60.0), (12.0, 200.0)])
def test_friction_cones_hold_the_reactions_or_the_rover_slides(slope, heading):
    """Friction cones (mu): at rest on a plane, sum |t_i| >= |sum t_i| = W sin s and sum n_i = W cos s, so some wheel
    needs at least tan s: below it the rover slides, at every heading. Above the equal-stiffness ratios nothing
    changes. In between, every wheel is within its cone with one at the limit, the ground's wrench still balances
    the weight (hand statics), and no move along the rigid model's null space that stays within the cones lowers
    the stiffness-weighted norm (the cones are convex: the minimum found is the minimum)."""
    import math

    import numpy as np

    from rover_pin.errors import SlidingError
    from rover_pin.model import load_rover
    from rover_pin.observative import SpatialProblem
    from rover_pin.terrain import Plane
    from tests.test_spatial import wrench_residuals

    rover = load_rover("juno", spatial=True)
    problem = SpatialProblem(rover, Plane(slope), yaw_deg=heading)
    free = problem.solve()
    ratios = np.array([w.friction_ratio for w in free.wheels])
    tan_s = math.tan(math.radians(slope))
    with pytest.raises(SlidingError, match="slides"):
        problem.solve(mu=0.99 * tan_s)
    same = problem.solve(mu=1.01 * ratios.max())
    np.testing.assert_allclose(same.normal_N(), free.normal_N(), rtol=0, atol=1e-9)
    assert same.at_friction_limit == ()
    mu = 0.5 * (ratios.max() + max(tan_s, np.sort(ratios)[-2]))
    held = problem.solve(mu=mu)  # between the two largest ratios (or tan s): the null space makes room
    limited = np.array([w.friction_ratio for w in held.wheels])
    assert np.all(limited <= mu * (1 + 1e-9)) and len(held.at_friction_limit) >= 1
    force, moment = wrench_residuals(held, rover)
    assert force < 1e-9 and moment < 1e-9
    nv, weights, null = problem.nv, problem.kkt_weights, problem.kkt.null_space
    x = np.r_[np.zeros(nv), np.ravel([[w.longitudinal_N, w.lateral_N, w.normal_N] for w in held.wheels])]
    x = np.r_[x, np.zeros(weights.size - x.size)]
    rng = np.random.default_rng(20261218)
    best = float(np.sum(weights * x**2))
    for _ in range(200):
        trial = x + null @ rng.normal(size=null.shape[1]) * rng.uniform(1e-3, 10.0)
        lam = trial[nv:nv + 3 * len(held.wheels)].reshape(-1, 3)
        inside = np.all(np.hypot(lam[:, 0], lam[:, 1]) <= mu * lam[:, 2])
        if inside:
            assert float(np.sum(weights * trial**2)) >= best * (1 - 1e-9)


def test_mu_is_3d_only_and_a_slide_is_one_line():
    from tests.conftest import run_cli

    planar = run_cli("analyze", "juno", "--mu", "0.3")
    assert planar.status == 2 and "--mu" in planar.stderr and "--3d" in planar.stderr
    slides = run_cli("analyze", "juno", "--3d", "--slope", "15", "--heading", "90", "--mu", "0.25")
    assert slides.status == 2 and len(slides.stderr.strip().splitlines()) == 1 and "slides" in slides.stderr
    held = run_cli("analyze", "juno", "--3d", "--slope", "15", "--heading", "90", "--mu", "0.3", "--json")
    import json

    data = json.loads(held.stdout)
    assert data["mu"] == 0.3 and data["at_friction_limit"]
    assert max(w["friction_ratio"] for w in data["wheels"] if w["in_contact"]) <= 0.3 * (1 + 1e-9)


def test_a_rigid_planar_rover_over_a_dip_rests_on_two_axles_by_hand_statics(tmp_path):
    """Planar unilateral contact: a rigid CAD six-wheeler whose middle axle hangs over a 3 mm dip (sigma 8 cm: its
    radius of curvature, 2 m, is above the wheel's, and at the outer axles it is flat to 1e-4 rad) rests on its front
    and rear axles, the middle one lifted with zero load and no drive torque. Two supports are statically
    determinate: N_front + N_rear = m g and the moments about the rear contact, N_front (x_f - x_r) =
    m g (x_com - x_r), with the COM from Pinocchio at the rest pose."""
    import json

    import numpy as np
    import pinocchio as pin

    from rover_pin.model import load_rover
    from tests.conftest import run_cli
    from tests.test_urdf_reading import _cad_six_wheeler

    urdf = tmp_path / "six.urdf"
    urdf.write_text(_cad_six_wheeler(1e-8))
    x = np.arange(-3.0, 3.0001, 0.01)
    profile = tmp_path / "dip.csv"
    profile.write_text("x_m,z_m\n" + "\n".join(f"{a:.17g},{-0.003 * np.exp(-(a - 0.0041) ** 2 / (2 * 0.08**2)):.17g}"
                                               for a in x) + "\n")
    out = run_cli("analyze", urdf, "--terrain-profile", profile, "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    by_joint = {w["joint"]: w for w in data["wheels"]}
    assert data["wheels_in_contact"] == 4 and set(data["stance"]) == {"wheel_l0_joint", "wheel_r0_joint",
                                                                       "wheel_l2_joint", "wheel_r2_joint"}
    for name in ("wheel_l1_joint", "wheel_r1_joint"):
        assert not by_joint[name]["in_contact"] and by_joint[name]["normal_N"] == 0.0
        assert by_joint[name]["drive_torque_Nm"] == 0.0 and 0.0015 < by_joint[name]["gap_m"] < 0.0035
    rover = load_rover(urdf)
    mass = rover.total_mass_kg
    from rover_pin.observative import ObservativeProblem
    from rover_pin.terrain import Profile

    problem = ObservativeProblem(rover, Profile.from_csv(profile))
    q = problem.kin.q
    com_x = float(pin.centerOfMass(rover.model, rover.new_data(), q)[0])
    front = by_joint["wheel_l0_joint"]["normal_N"] + by_joint["wheel_r0_joint"]["normal_N"]
    rear = by_joint["wheel_l2_joint"]["normal_N"] + by_joint["wheel_r2_joint"]["normal_N"]
    x_f, x_r = by_joint["wheel_l0_joint"]["x_m"], by_joint["wheel_l2_joint"]["x_m"]
    assert front + rear == pytest.approx(mass * 9.81, rel=1e-7)  # the ground there tilts by 8e-5 rad: 1 / cos
    assert front * (x_f - x_r) == pytest.approx(mass * 9.81 * (com_x - x_r), rel=1e-4)
    # the one view builder draws the planar stance too: the lifted wheels' gaps, as analyze reports them, and only
    # theirs
    scene = run_cli("view", urdf, "--terrain-profile", profile, "--commands", tmp_path / "scene.json")
    assert scene.status == 0, scene.stderr
    commands = json.loads((tmp_path / "scene.json").read_text())["commands"]
    bars = {c["path"].rsplit("/", 1)[-1]: np.array(c["matrix"]).reshape(4, 4).T for c in commands
            if "/gaps/" in c.get("path", "") and c.get("type") == "set_transform"}
    assert set(bars) == {"wheel_l1_joint", "wheel_r1_joint"}
    for name, matrix in bars.items():
        assert np.linalg.norm(matrix[:3, 2]) == pytest.approx(by_joint[name]["gap_m"], rel=1e-9)
