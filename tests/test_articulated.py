"""Articulated rovers batched (rover_pin.articulated, rover_pin.maps.reactions.ArticulatedReactions) against the
per-pose path that analyze --3d takes: the same rest poses (every wheel down) and the same map fields, on gentle and
rough bumps, for the shipped rocker-bogie (a differential and two bogies) and a three-bogie rover written as such
rovers are published (held deploy and steering joints, a transverse rear bogie)."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from rover_pin.model import rover_from_urdf_bytes
from tests.statics import assert_whole_rover_at_rest
from tests.test_traction import _gentle_bumps, _rough_bumps, _rover

SEED = 20261224


def _three_bogie():
    from tests.rocker_bogie import three_bogie_urdf

    return rover_from_urdf_bytes(three_bogie_urdf().encode(), spatial=True)


ROVERS = {"rocker_bogie": lambda: _rover("rocker_bogie", True), "three_bogie": _three_bogie}
TERRAINS = {"gentle": _gentle_bumps, "rough": _rough_bumps}


def _poses(surface, count, seed=SEED):
    rng = np.random.default_rng(seed)
    origin = surface.origin_m
    return (rng.uniform(2.0, 10.0, count) - origin[0], rng.uniform(2.0, 7.0, count) - origin[1],
            rng.uniform(0.0, 2 * math.pi, count))


@pytest.mark.parametrize("name", list(ROVERS))
def test_batched_rest_poses_are_the_per_pose_settle(name):
    """Every wheel down, batched, against rover_pin.contact.settle pose by pose: the configurations agree to 1e-9,
    and the energy minimum's loads (the multipliers of J_u^T lambda = M g grad z_COM) are positive and carry the
    weight along the ground normals."""
    from rover_pin.articulated import ArticulatedPoses
    from rover_pin.contact import settle

    rover, surface = ROVERS[name](), _rough_bumps()
    x, y, yaw = _poses(surface, 12)
    rest = ArticulatedPoses(rover, surface).rest(x, y, yaw)
    assert rest.rests.all()
    weight = rover.total_mass_kg * 9.81
    for k in range(x.size):
        q = settle(rover, surface, x[k], y[k], yaw[k])
        assert np.linalg.norm(pin.difference(rover.model, q, rest.q[k])) < 1e-9
        vertical = rest.loads_N[k] @ rest.contact_normals[k][:, 2]
        assert vertical == pytest.approx(weight, rel=1e-9)  # frictionless: the normals alone hold it up
    assert np.min(rest.loads_N) > 0.05 * weight


@pytest.mark.parametrize("name", list(ROVERS))
@pytest.mark.parametrize("terrain", list(TERRAINS))
@pytest.mark.parametrize("traction", ["best", "split"])
def test_batched_map_fields_are_the_per_pose_ones(name, terrain, traction, monkeypatch):
    """Every field of a map's poses, batched and pose by pose (analyze --3d's route), to 1e-7 relative."""
    import rover_pin.maps.solver as solver
    from rover_pin.maps.fields import _INDICATOR_NAMES

    rover, surface = ROVERS[name](), TERRAINS[terrain]()
    x, y, yaw = _poses(surface, 30, SEED + 1)
    batched = solver._Solver(rover, surface, 0.0, None, None, False, traction)
    assert batched.articulated is not None
    a = batched(x, y, yaw)
    monkeypatch.setattr(solver, "BATCH_ARTICULATED", False)
    b = solver._Solver(rover, surface, 0.0, None, None, False, traction)(x, y, yaw)
    assert a.placed.sum() > 0.9 * x.size
    for field in _INDICATOR_NAMES:
        va, vb = np.asarray(getattr(a, field), float), np.asarray(getattr(b, field), float)
        np.testing.assert_array_equal(np.isfinite(va), np.isfinite(vb), err_msg=field)
        finite = np.isfinite(vb)
        np.testing.assert_allclose(va[finite], vb[finite], rtol=1e-7, atol=1e-9 * rover.total_mass_kg * 9.81,
                                   err_msg=field)


@pytest.mark.parametrize("name", ["rocker_bogie", "three_bogie", "steered_held"])
def test_a_map_equals_analyze_at_random_cells(cli, tmp_path, name):
    """The command line: the batched map's cells against analyze --3d (to 1e-6), and its rate is reported, for the
    shipped rocker-bogie, the three-bogie rover as published (passive bogies, held steering and deploy joints with
    transmissions) and a four-wheeler with held steering joints (rigid once they are held: the rigid batch)."""
    import json

    from tests.rocker_bogie import steered_four_wheeler_urdf, three_bogie_urdf

    surface = _rough_bumps()
    origin = surface.origin_m
    dem = tmp_path / "bumps.npz"
    np.savez(dem, x_m=surface.x_m + origin[0], y_m=surface.y_m + origin[1], z_m=surface.z_m + origin[2])
    urdf = name
    if name != "rocker_bogie":
        urdf = tmp_path / f"{name}.urdf"
        urdf.write_text(three_bogie_urdf() if name == "three_bogie" else steered_four_wheeler_urdf(rear_steer=True))
    out = cli("map", urdf, "--heightmap", dem, "--region", "3:7,3:6", "--step", "0.5", "--headings", "4",
              "--out", tmp_path / "m.npz", "--json", "--quiet", "--no-cache")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    assert payload["solver"].startswith("batched") and payload["placed"] >= 0.9 * payload["poses"]
    assert ("articulated" in payload["solver"]) == (name != "steered_held")
    fields = np.load(tmp_path / "m.npz")
    rng = np.random.default_rng(SEED)
    placed = np.argwhere(fields["placed"])
    for h, j, i in placed[rng.choice(len(placed), 3, replace=False)]:
        cell = cli("analyze", urdf, "--3d", "--heightmap", dem, "--x", repr(float(fields["x_m"][i])),
                   "--y", repr(float(fields["y_m"][j])), "--heading", repr(float(fields["heading_deg"][h])), "--json")
        assert cell.status == 0, cell.stderr
        got = json.loads(cell.stdout)
        assert fields["max_friction_ratio"][h, j, i] == pytest.approx(got["indicators"]["max_friction_ratio"],
                                                                       rel=1e-6)
        assert fields["min_required_friction"][h, j, i] == pytest.approx(got["min_required_friction"], rel=1e-6)
        assert fields["min_normal_N"][h, j, i] == pytest.approx(
            min(w["normal_N"] for w in got["wheels"] if w["in_contact"]), rel=1e-6)  # over the wheels down


def _left_step():
    """A 0.9 m step under the left wheels only, ahead of the chassis (smooth edges: one contact per wheel)."""
    from rover_pin.terrain import Heightmap

    x, y = np.arange(-3.0, 3.0, 0.02), np.arange(-2.0, 2.0, 0.02)
    X, Y = np.meshgrid(x, y)
    z = 0.9 / (1 + np.exp(-(X - 0.45) / 0.1)) / (1 + np.exp(-(Y - 0.15) / 0.06))
    return Heightmap(x, y, z, "left step")


def _tight_rockers(tmp_path):
    from tests.conftest import URDF_DIR

    text = (URDF_DIR / "rocker_bogie.urdf").read_text().replace('lower="-0.6" upper="0.6"', 'lower="-0.2" upper="0.2"')
    urdf = tmp_path / "tight_rockers.urdf"
    urdf.write_text(text)
    surface = _left_step()
    dem = tmp_path / "step.npz"
    np.savez(dem, x_m=surface.x_m, y_m=surface.y_m, z_m=surface.z_m)
    return urdf, surface, dem


def _free_configuration(free, held_model, q_held, angles):
    """The configuration of the rover as published (its rockers free) from the held model's, the stopped joints at
    their stops' angles."""
    q = free.q_neutral.copy()
    for j in range(1, free.model.njoints):
        name, joint = free.model.names[j], free.model.joints[j]
        if held_model.existJointName(name):
            other = held_model.joints[held_model.getJointId(name)]
            q[joint.idx_q:joint.idx_q + joint.nq] = q_held[other.idx_q:other.idx_q + other.nq]
        elif name in angles:
            q[joint.idx_q] = angles[name]
    return q


def test_a_rest_pose_against_a_joint_stop_lifts_a_wheel_and_the_stop_pushes(cli, tmp_path):
    """The shipped rocker-bogie with rocker stops at +-0.2 rad (11.5 deg) instead of +-0.6, on a 0.9 m step under
    its left wheels: every wheel down would turn the left rocker to -27 deg. The rocker rests on its lower stop (the
    differential puts the right one on its upper stop), the right front wheel lifts, and the stop pushes.

    Checks independent of the model's held joints, on the rover as published (rockers free): Newton and Euler for
    the whole rover (the ground's forces sum to -m g and have no moment about the COM, to 1e-9 m g); and the
    virtual work along each passive motion by finite differences of the potential energy and of the contact points
    (each carried by its wheel's body): zero along the bogies, and along the rockers' differential exactly the
    stop's torque, which is >= 0 at a lower stop (it pushes)."""
    import pinocchio as pin

    from rover_pin.contact import passive_motions
    from rover_pin.model import load_rover

    urdf, surface, dem = _tight_rockers(tmp_path)
    out = cli("analyze", urdf, "--3d", "--heightmap", dem, "--x", "0.1", "--y", "0", "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    (stop,) = payload["joint_stops"]
    assert (stop["joint"], stop["side"], stop["limit_rad"]) == ("left_rocker_joint", "lower", -0.2)
    assert stop["coupled_on_stops"] == ["right_rocker_joint"] and stop["stop_torque_Nm"] > 0.0
    assert "at-joint-stop" in [w["code"] for w in payload["warnings"]]
    lifted = [w["joint"] for w in payload["wheels"] if not w["in_contact"]]
    assert lifted == ["right_front_wheel_joint"]
    weight = assert_whole_rover_at_rest(payload)
    mass, gravity = payload["total_mass_kg"], np.array(payload["gravity_in_world_m_s2"])
    forces = np.array([w["force_in_world_N"] for w in payload["wheels"]])
    points = np.array([w["contact_point_in_world_m"] for w in payload["wheels"]])
    # the rest pose's configuration, rebuilt on the rover as published
    from rover_pin.observative import ObservativeProblem
    from rover_pin.terrain import Heightmap

    free = load_rover(urdf, spatial=True)
    problem = ObservativeProblem(free, Heightmap(surface.x_m, surface.y_m, surface.z_m), x_m=0.1, y_m=0.0)
    angles = {"left_rocker_joint": -0.2, "right_rocker_joint": 0.2}
    q = _free_configuration(free, problem.rover.model, problem.kin.q, angles)
    model, data = free.model, free.new_data()
    pin.forwardKinematics(model, data, q)
    placements = [data.oMi[w.joint_id].copy() for w in free.wheels]
    local_points = [placement.actInv(point) for placement, point in zip(placements, points)]
    motions = passive_motions(free)
    step = 1e-6

    def work(column, t):  # gravity's and the ground's forces' work along a passive motion, to first order
        moved = pin.integrate(model, q, t * motions[:, column])
        com = pin.centerOfMass(model, data, moved)  # also runs the forward kinematics
        return mass * float(gravity @ com) + sum(float(f @ data.oMi[w.joint_id].act(p))
                                                  for w, f, p in zip(free.wheels, forces, local_points))

    for column, name in enumerate(free.passive_joints):
        generalized = (work(column, step) - work(column, -step)) / (2 * step)  # [N·m] along the motion
        if name == "left_rocker_joint":  # the stop balances it: its torque on the left rocker (coefficient 1)
            assert -generalized == pytest.approx(stop["stop_torque_Nm"], rel=1e-5)
        else:  # a bogie: balanced by the ground alone
            assert abs(generalized) <= 1e-6 * weight * 1.0, (name, generalized)


def test_a_map_places_a_rover_on_its_joint_stop_as_analyze_does(cli, tmp_path):
    """The same step in a map: the batch leaves the pose to the per-pose path, which rests it on the stop as analyze
    does (its cell's min_required_friction equals analyze's); behind the step both are placed all-wheels-down."""
    import rover_pin.maps.solver as solver
    from rover_pin.maps.fields import REASONS
    from rover_pin.model import load_rover

    urdf, surface, dem = _tight_rockers(tmp_path)
    rover = load_rover(urdf, spatial=True)
    local = surface.local_frame()
    origin = local.origin_m
    x, y, yaw = np.array([0.1, -0.3]) - origin[0], np.array([0.0, 0.0]) - origin[1], np.zeros(2)
    cells = solver._Solver(rover, local, 0.0, None, None, False, "best")(x, y, yaw)
    assert [REASONS[int(r)] for r in cells.reason] == ["placed", "placed"]
    assert cells.wheels_in_contact.tolist() == [5, 6]
    single = json.loads(cli("analyze", urdf, "--3d", "--heightmap", dem, "--x", "0.1", "--y", "0", "--json").stdout)
    assert cells.min_required_friction[0] == pytest.approx(single["min_required_friction"], rel=1e-6)


def test_a_stop_that_would_have_to_pull_is_refused(tmp_path):
    """A stop only pushes: reactions that need it to pull are refused in one line (StopCannotHoldError, a
    JointLimitError: map reason "joint at its limit"), checked here on the sign rule itself."""
    from rover_pin.errors import JointLimitError, StopCannotHoldError
    from rover_pin.observative import _pushes

    upper, lower = {"side": "upper"}, {"side": "lower"}
    assert _pushes(upper, -5.0, 30.0) and not _pushes(upper, 5.0, 30.0)
    assert _pushes(lower, 5.0, 30.0) and not _pushes(lower, -5.0, 30.0)
    error = StopCannotHoldError({"left_rocker_joint": (17.1, 0.2, "upper")})
    assert isinstance(error, JointLimitError) and error.exit_status == 2
    assert "would have to give +17.1 N·m" in str(error) and "\n" not in str(error)


def test_an_articulated_rover_is_never_placed_on_a_dems_holes(cli, tmp_path):
    """A no-data patch under the rocker-bogie's front left wheel: analyze refuses the pose (the wheel's height would
    be the holes'), and a map, batched, gives the reason "a hole"; a pose clear of it is placed."""
    import rover_pin.maps.solver as solver
    from rover_pin.maps.fields import REASONS

    surface = _gentle_bumps()
    origin = surface.origin_m
    x, y = surface.x_m + origin[0], surface.y_m + origin[1]
    z = surface.z_m + origin[2]
    X, Y = np.meshgrid(x, y)
    z = np.where((X >= 5.9) & (X <= 6.1) & (Y >= 4.2) & (Y <= 4.4), np.nan, z)
    dem = tmp_path / "holes.npz"
    np.savez(dem, x_m=x, y_m=y, z_m=z)
    out = cli("analyze", "rocker_bogie", "--3d", "--heightmap", dem, "--x", "5.6", "--y", "4.0", "--heading", "0")
    assert out.status == 2 and "holes" in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
    from rover_pin.terrain import Heightmap

    local = Heightmap(x, y, z).local_frame()
    o = local.origin_m
    cells = solver._Solver(_rover("rocker_bogie", True), local, 0.0, None, None, False, "best")(
        np.array([5.6, 3.0]) - o[0], np.array([4.0, 6.0]) - o[1], np.zeros(2))
    assert [REASONS[int(r)] for r in cells.reason] == ["a hole", "placed"]


def test_a_planar_rocker_bogie_on_its_bogie_stops_lifts_its_middle_wheels(tmp_path):
    """In the plane, the shipped rocker-bogie with its bogies made revolute with +-0.15 rad stops, on a 0.2 m step
    ahead: every wheel down would turn the bogies past their upper stops; they rest on them, the middle wheels
    lift, and the front and rear wheels carry the rover. Hand statics of the free bodies: the whole rover's forces
    sum to -m g; the bogie (its two wheels with it) balances about its pivot with the stop's torque, which pushes
    (<= 0 at an upper stop)."""
    import pinocchio as pin

    from rover_pin.model import load_rover
    from rover_pin.observative import ObservativeProblem
    from rover_pin.terrain import Profile
    from tests.conftest import URDF_DIR

    text = (URDF_DIR / "rocker_bogie.urdf").read_text()
    for side in ("left", "right"):
        text = text.replace(f'<joint name="{side}_bogie_joint" type="continuous">',
                            f'<joint name="{side}_bogie_joint" type="revolute">')
        head, tail = text.split(f'<joint name="{side}_bogie_joint"', 1)
        element, rest = tail.split("</joint>", 1)
        text = (head + f'<joint name="{side}_bogie_joint"' + element
                + '<limit lower="-0.15" upper="0.15" effort="0" velocity="1"/></joint>' + rest)
    urdf = tmp_path / "tight_bogies.urdf"
    urdf.write_text(text)
    rover = load_rover(urdf)
    x = np.arange(-3.0, 3.0, 0.01)
    profile = Profile(x, 0.2 / (1 + np.exp(-(x - 0.45) / 0.1)))
    problem = ObservativeProblem(rover, profile, x_m=0.1)
    result = problem.solve()
    stops = {s["joint"]: s for s in result.joint_stops}
    assert sorted(stops) == ["left_bogie_joint", "right_bogie_joint"]
    assert all(s["side"] == "upper" and s["stop_torque_Nm"] < 0.0 for s in stops.values())
    in_contact = [w.joint for w in result.wheels if w.in_contact]
    assert "left_middle_wheel_joint" not in in_contact and "right_middle_wheel_joint" not in in_contact
    mass = rover.total_mass_kg
    gravity = np.asarray(rover.model.gravity.linear)
    forces = np.array([w.force_in_world_N for w in result.wheels])
    points = np.array([w.contact_point_in_world_m for w in result.wheels])
    np.testing.assert_allclose(forces.sum(axis=0), -mass * gravity, rtol=0, atol=1e-9 * mass * 9.81)
    # the left bogie's free body on the rover as published: its subtree's gravity and the ground's forces on its
    # wheels, moments about the pivot (about +y, the joint's axis), plus the stop's torque, sum to zero
    q = _free_configuration(rover, problem.rover.model, result.q, {n: s["angles"][n] for s in stops.values()
                                                                   for n in s["angles"]})
    model, data = rover.model, rover.new_data()
    pin.forwardKinematics(model, data, q)
    pivot = model.getJointId("left_bogie_joint")
    subtree = [j for j in range(1, model.njoints) if pivot in model.supports[j].tolist()]
    origin = data.oMi[pivot].translation
    moment = 0.0
    for j in subtree:
        centre = data.oMi[j].act(model.inertias[j].lever)
        moment += np.cross(centre - origin, model.inertias[j].mass * gravity)[1]
    for i, wheel in enumerate(rover.wheels):
        if wheel.joint_id in subtree:
            moment += np.cross(points[i] - origin, forces[i])[1]
    axis_sign = float(data.oMi[pivot].rotation[:, 1] @ np.array([0.0, 1.0, 0.0]))  # the joint's axis along +y
    assert stops["left_bogie_joint"]["stop_torque_Nm"] == pytest.approx(-moment * axis_sign, rel=1e-7)


def test_the_batched_stances_equal_the_pose_by_pose_ones_on_pinocchio(tmp_path):
    """The rocker-bogie held on its rocker stops on the 0.9 m step: every stance of five wheels solved at once on
    the batched tree kinematics (articulated.settle_stances) and one at a time on Pinocchio's
    (contact.settle_stances_pose_by_pose), from the same start, give the same rest pose and gaps."""
    from rover_pin.articulated import settle_stances
    from rover_pin.contact import settle_stances_pose_by_pose
    from rover_pin.model import load_rover
    from rover_pin.observative import _free_rest, _held_unknowns

    urdf, surface, _ = _tight_rockers(tmp_path)
    rover = load_rover(urdf, spatial=True)
    held = rover.on_stops({"left_rocker_joint": -0.2, "right_rocker_joint": 0.2})
    start = _held_unknowns(rover, held, _free_rest(rover, surface, 0.1, 0.0, 0.0)[0])
    q_batch, gaps_batch = settle_stances(held, surface, 0.1, 0.0, 0.0, start)
    q_one, gaps_one = settle_stances_pose_by_pose(held, surface, 0.1, 0.0, 0.0, start)
    np.testing.assert_allclose(q_batch, q_one, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gaps_batch, gaps_one, rtol=0, atol=1e-9)
    assert int(np.sum(gaps_batch > 1e-6)) == 1  # one wheel lifted


def _planted_systems(near_exponents=(-8.0, -4.0)):
    """Seeded random KKT systems shaped as the rocker-bogie's (16 joint velocities, 19 rows: 6 wheels x 3 and a
    differential), half with a planted near motion (20 of them at 10^near_exponents of the rows' largest singular
    value, 4 far below): (mass, rows, force, selection, weights, planted, sigma, right, count, nv, m)."""
    rng = np.random.default_rng(SEED)
    count, nv, m, nw = 48, 16, 19, 6
    root = rng.normal(size=(count, nv, nv))
    mass = root @ np.transpose(root, (0, 2, 1)) + nv * np.eye(nv)  # SPD, like a mass matrix [kg, kg m^2]
    left = np.linalg.qr(rng.normal(size=(count, m, m)))[0]
    right = np.linalg.qr(rng.normal(size=(count, nv, nv)))[0]
    sigma = np.sort(rng.uniform(0.5, 3.0, (count, nv)))[:, ::-1].copy()
    # half planted, most of them (20) from 1e-8 to 1e-4 of the largest, four far below (K surely drops them)
    planted = np.r_[np.zeros(count // 2), 10.0 ** rng.uniform(*near_exponents, 20), 10.0 ** rng.uniform(-9.5, -8, 4)]
    sigma[:, -1] = np.where(planted > 0, planted * sigma[:, 0], sigma[:, -1])
    rows = left[:, :, :nv] @ (sigma[:, :, None] * np.transpose(right, (0, 2, 1)))
    force = rng.normal(size=(count, nv)) * 50.0
    selection = np.zeros((nv, nw))
    selection[10:, :] = np.eye(nw)
    weights = np.r_[np.ones(m - 1), 0.0]  # equal stiffness on the contact rows, none on the coupling
    return mass, rows, force, selection, weights, planted, sigma, right, count, nv, m


def test_the_null_space_kkt_solve_is_ks_own_svd_and_sends_near_motions_to_it():
    """maps.reactions._null_space_solutions against rover_pin.kkt's SVD of the whole KKT matrix K, on seeded random
    systems shaped as the rocker-bogie's (16 joint velocities, 19 rows: 6 wheels x 3 and a differential): where the
    pose is not marked near, the two solutions agree to 1e-14 of K's condition number (at least 1e-10); where a
    motion is nearly allowed (a planted singular value sigma of the rows), K's singular value is sigma^2 / (v^T M v)
    to 5 %, and whenever K's SVD would count that motion as free, the pose is marked near (K's own SVD solves it),
    or, where K's value lies far below its threshold, it is solved with that motion free, within sigma of K's."""
    from rover_pin.kkt import RANK_TOLERANCE, assemble, solution_maps
    from rover_pin.maps.reactions import _null_space_solutions

    mass, rows, force, selection, weights, planted, sigma, right, count, nv, m = _planted_systems()
    x0, response, free, near, _ = _null_space_solutions(mass, rows, force, selection, weights, RANK_TOLERANCE)
    K, r0, torque_rhs = assemble(mass, rows, np.zeros((0, nv)), force, np.zeros((count, m)), selection)
    solution_map = solution_maps(K, np.r_[np.zeros(nv), weights])
    reference, reference_response = (solution_map @ r0[:, :, None])[:, :, 0], solution_map @ torque_rhs
    k_values = np.linalg.svd(K, compute_uv=False)
    k_drops_motion = np.sum(k_values > RANK_TOLERANCE * k_values[:, :1], axis=1) < nv + nv
    # every pose whose K's SVD frees the near motion goes to K's SVD, or, where K's value lies far below K's
    # threshold (DROP_RATIO), is solved with that motion free: then within the planted sigma (relative to the rows'
    # largest) of K's solution, K's singular vector being tilted by O(sigma)
    freed = np.flatnonzero(k_drops_motion & ~near)
    assert freed.size >= 3
    for k in freed:
        assert np.abs(x0[k] - reference[k]).max() <= planted[k] * np.abs(reference[k]).max(), k
        assert np.abs(response[k] - reference_response[k]).max() <= planted[k] * np.abs(
            reference_response[k]).max(), k
    clear = ~near & ~k_drops_motion
    assert clear[: count // 2].all() and clear.sum() >= count // 2
    # K's SVD solves to about 1e-15 of its condition number (its smallest kept singular value: a near motion's
    # sigma^2 / (v^T M v)): the tolerance follows it, per pose
    condition = k_values[:, 0] / k_values[:, nv + nv - 1]
    tolerance = np.maximum(1e-10, 1e-14 * condition)
    for k in np.flatnonzero(clear):
        assert np.abs(x0[k] - reference[k]).max() <= tolerance[k] * np.abs(reference[k]).max(), k
        assert np.abs(response[k] - reference_response[k]).max() <= tolerance[k] * np.abs(
            reference_response[k]).max(), k
    # K's small singular value against its estimate, for the planted motions
    v = right[:, :, -1]
    estimate = planted[count // 2:] ** 2 * sigma[count // 2:, 0] ** 2 / np.einsum(
        "ni,nij,nj->n", v[count // 2:], mass[count // 2:], v[count // 2:])
    scaled = k_values[count // 2:, nv + nv - 1]  # K's 32nd value: the near motion's (then the 3 internal forces)
    resolved = scaled > 1e3 * np.finfo(float).eps * k_values[count // 2:, 0]  # above K's SVD's round-off
    assert resolved.sum() >= 6
    np.testing.assert_allclose(estimate[resolved], scaled[resolved], rtol=0.05)
    assert np.all(np.abs(free[:, :, 0]).sum(axis=1) == 0)  # no motion is exactly free here


def test_the_near_poses_are_solved_as_ks_own_svd_solves_them():
    """maps.reactions._near_solutions (K's smallest singular triplets by subspace iteration, no SVD of K) and
    kkt.solve_stack (K's SVD, P never formed) against kkt.solution_maps' P times the right-hand sides, on the near
    poses of the seeded systems: those whose near motion K's SVD keeps and those whose motion it drops, to 1e-14 of
    K's condition number (at least 1e-10). A wrong call (a dropped value taken as kept, or the reverse) would move
    the solution by O(1) of its largest entry."""
    from rover_pin.kkt import RANK_TOLERANCE, assemble, solution_maps, solve_stack
    from rover_pin.maps.reactions import _near_solutions, _null_space_solutions

    # near motions from 1e-5 to 1e-3.5 of the rows' largest value: K's value for them on both sides of its threshold
    mass, rows, force, selection, weights, _, _, _, count, nv, m = _planted_systems((-5.0, -3.5))
    *_, near, terms = _null_space_solutions(mass, rows, force, selection, weights, RANK_TOLERANCE)
    K, r0, torque_rhs = assemble(mass, rows, np.zeros((0, nv)), force, np.zeros((count, m)), selection)
    rhs = np.concatenate([r0[:, :, None], torque_rhs], axis=2)[near]
    weights_k = np.r_[np.zeros(nv), weights]
    reference = solution_maps(K[near], weights_k) @ rhs
    k_values = np.linalg.svd(K[near], compute_uv=False)
    kept = k_values > RANK_TOLERANCE * k_values[:, :1]
    condition = k_values[:, 0] / np.min(np.where(kept, k_values, np.inf), axis=1)
    tolerance = np.maximum(1e-10, 1e-14 * condition)[:, None, None] * np.abs(reference).max(axis=(1, 2),
                                                                                           keepdims=True)
    assert np.all(np.abs(solve_stack(K[near], rhs, weights_k) - reference) <= tolerance)
    x, solved = _near_solutions(rhs, weights_k, terms, RANK_TOLERANCE)
    k_drops_motion = kept.sum(axis=1) < nv + nv
    assert (solved & k_drops_motion).sum() >= 2 and (solved & ~k_drops_motion).sum() >= 2, (solved, k_drops_motion)
    assert np.all(np.abs(x - reference)[solved] <= tolerance[solved])
