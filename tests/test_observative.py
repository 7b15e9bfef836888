"""Observative KKT solves: physics checks independent of the closed forms.

* global force and moment balance (centroidal momentum rate from Pinocchio's separate algorithm);
* the drift terms by finite differences of the constraints along the solved motion;
* independence from wheel speed on flat ground;
* the Eq. 18 <-> Eq. 13 round trip;
* Pinocchio's own contact-dynamics KKT (forwardDynamics) as a second solver;
* determinacy flags on coupled and redundant rovers.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rover_pin.contact import contact_kinematics, wheel_gaps_m
from rover_pin.model import rover_from_urdf_bytes
from rover_pin.observative import ObservativeProblem, analyze, split_weights
from rover_pin.terrain import Profile, Slope
from rover_pin.urdf_build import RoverSpec, TwoWheelParams, WheelSpec, build_urdf


def bumpy_profile():
    x = np.linspace(-3.0, 3.0, 601)
    return Profile(x, 0.04 * np.sin(2 * np.pi * x / 1.7) + 0.02 * np.cos(2 * np.pi * x / 0.9), source="bumps")


def external_wrench_balance(rover, result):
    """Residuals of sum F_ext = M a_com and sum M_ext,y about the origin = dL_O,y/dt."""
    model, data = rover.model, rover.new_data()
    q, v, a = result.q, result.v, result.joint_accelerations
    kin = result.kinematics
    forces = kin.tangents_in_world * result.tangential_N()[:, None] + kin.normals_in_world * result.normal_N()[:, None]
    mass = rover.total_mass_kg
    gravity = np.array([model.gravity.linear[0], model.gravity.linear[2]]) * mass
    dhg = pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    com = data.com[0][[0, 2]]
    com_acc = dhg.linear[[0, 2]] / mass
    force_residual = forces.sum(axis=0) + gravity - mass * com_acc

    def moment_y(point, force):  # (r x F)_y = r_z F_x - r_x F_z
        return point[1] * force[0] - point[0] * force[1]

    external = sum(moment_y(p, f) for p, f in zip(kin.contact_points_in_world, forces)) + moment_y(com, gravity)
    rate = moment_y(com, mass * com_acc) + dhg.angular[1]
    return force_residual, external - rate, mass * 9.81


@pytest.mark.parametrize("terrain", [Slope(0.0), Slope(14.0), Slope(-9.0), bumpy_profile()],
                         ids=["flat", "uphill", "downhill", "profile"])
@pytest.mark.parametrize("rover_name", ["rover2d", "juno"])
def test_global_force_and_moment_balance(terrain, rover_name, request):
    rover = request.getfixturevalue(rover_name)
    # Coupled wheels cannot all roll on a curved profile (tested below); drive them independently there.
    problem = ObservativeProblem(rover, terrain, speed_m_s=1.3, x_m=0.4, couplings=isinstance(terrain, Slope))
    result = problem.solve(accel_m_s2=0.35, weights=split_weights(rover, split=[1.0, 2.5]))
    force_residual, moment_residual, weight = external_wrench_balance(rover, result)
    np.testing.assert_allclose(force_residual, 0.0, atol=1e-9 * weight)
    assert abs(moment_residual) < 1e-9 * weight


@pytest.mark.parametrize("terrain", [Slope(10.0), bumpy_profile()], ids=["slope", "profile"])
def test_constraints_hold_along_the_solved_motion_finite_differences(rover2d, terrain):
    problem = ObservativeProblem(rover2d, terrain, speed_m_s=1.5, x_m=0.2)
    result = problem.solve(accel_m_s2=0.4)
    q, v, a = result.q, result.v, result.joint_accelerations
    np.testing.assert_allclose(result.kinematics.rows @ v, 0.0, atol=1e-12)
    errors = []
    for dt in (1e-2, 5e-3):
        q_dt = pin.integrate(rover2d.model, q, v * dt + 0.5 * a * dt**2)
        v_dt = v + a * dt
        kin_dt = contact_kinematics(rover2d, terrain, q_dt, v_dt)
        gaps = wheel_gaps_m(rover2d, terrain, q_dt)
        errors.append((np.abs(gaps).max(), np.abs(kin_dt.rows @ v_dt).max()))
    # Position errors are O(dt^3) (ratio 8 when dt halves) and velocity errors O(dt^2) (ratio 4) only if the drift
    # terms are right; without the curvature term they fall to O(dt^2) and O(dt) (ratios 4 and 2).
    assert errors[0][0] < 1e-5 and errors[1][0] < max(errors[0][0] / 6, 1e-13)
    assert errors[0][1] < 2e-3 and errors[1][1] < max(errors[0][1] / 3, 1e-13)


def test_reactions_do_not_depend_on_wheel_speed_on_flat_ground(rover2d, juno):
    for rover in (rover2d, juno):
        slow = analyze(rover, accel_m_s2=0.3, speed_m_s=0.0)
        fast = analyze(rover, accel_m_s2=0.3, speed_m_s=8.0)
        assert np.abs(fast.v).max() > 1.0
        np.testing.assert_allclose(fast.tangential_N(), slow.tangential_N(), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(fast.normal_N(), slow.normal_N(), rtol=1e-12, atol=1e-9)


def test_speed_matters_on_a_curved_profile(rover2d):
    profile = bumpy_profile()
    slow = analyze(rover2d, profile, accel_m_s2=0.0, speed_m_s=0.0, x_m=0.3)
    fast = analyze(rover2d, profile, accel_m_s2=0.0, speed_m_s=2.0, x_m=0.3)
    assert np.abs(fast.normal_N() - slow.normal_N()).max() > 1.0  # curvature (centripetal) loads


@pytest.mark.parametrize("terrain", [Slope(0.0), Slope(8.0), bumpy_profile()], ids=["flat", "slope", "profile"])
def test_round_trip_accel_to_torque(rover2d, juno, terrain):
    for rover, split in ((rover2d, [1.0, 0.6]), (juno, [1.0, 1.0, 2.0, 2.0])):
        problem = ObservativeProblem(rover, terrain, speed_m_s=0.7, x_m=0.1, couplings=isinstance(terrain, Slope))
        weights = split_weights(rover, split=split)
        forward = problem.solve(accel_m_s2=0.45, weights=weights)
        back = problem.solve(torque_Nm=forward.total_torque_Nm, weights=weights)
        assert back.accel_m_s2 == pytest.approx(0.45, rel=1e-10)
        for a, b in zip(forward.axles, back.axles):
            assert a.normal_N == pytest.approx(b.normal_N, rel=1e-9)
        for a, b in zip(forward.wheels, back.wheels):
            assert a.drive_torque_Nm == pytest.approx(b.drive_torque_Nm, rel=1e-10)
            if a.tangential_determinate:
                assert a.tangential_N == pytest.approx(b.tangential_N, rel=1e-9, abs=1e-9)
        assert sum(w.tangential_N for w in forward.wheels) == pytest.approx(sum(w.tangential_N for w in back.wheels),
                                                                              rel=1e-9)


def test_torque_mode_matches_pinocchio_contact_dynamics(rover2d):
    terrain = Slope(6.0)
    problem = ObservativeProblem(rover2d, terrain, speed_m_s=0.9)
    ours = problem.solve(torque_Nm=11.0, weights=split_weights(rover2d, alpha=0.5))
    kin = problem.kin
    tau = problem.selection @ ours.weights * 11.0
    data = rover2d.model.createData()
    ddq = pin.forwardDynamics(rover2d.model, data, kin.q, kin.v, tau, kin.rows, kin.drift, 0.0)
    np.testing.assert_allclose(ddq, ours.joint_accelerations, rtol=1e-10, atol=1e-12)
    lam = np.asarray(data.lambda_c)
    n = len(rover2d.wheels)
    # Pinocchio's lambda_c sign is such that M ddq + b = tau + J^T lambda_c or tau - J^T lambda_c; accept either
    # sign once, but then every component must agree.
    sign = np.sign(lam[0] * ours.tangential_N()[0]) or 1.0
    np.testing.assert_allclose(sign * lam[:n], ours.tangential_N(), rtol=1e-9)
    np.testing.assert_allclose(sign * lam[n:], ours.normal_N(), rtol=1e-9)


def test_batch_equals_single_solves(rover2d):
    problem = ObservativeProblem(rover2d, Slope(3.0))
    alphas = np.linspace(0.0, 3.0, 7)
    accels = np.linspace(-0.5, 1.0, 7)
    weights = np.array([split_weights(rover2d, alpha=a) for a in alphas])
    batch = problem.solve_batch("accel", accels, weights)
    for k in range(len(alphas)):
        single = problem.solve(accel_m_s2=accels[k], weights=weights[k])
        np.testing.assert_allclose(batch["tangential_N"][k], single.tangential_N(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch["normal_N"][k], single.normal_N(), rtol=1e-12)


def test_reversed_wheel_axis_flips_only_the_drive_torque_sign():
    text = TwoWheelParams().urdf()
    head, tail = text.split('name="rear_wheel_joint"', 1)
    flipped = head + 'name="rear_wheel_joint"' + tail.replace('<axis xyz="0.0 1.0 0.0"/>', '<axis xyz="0.0 -1.0 0.0"/>', 1)
    assert flipped != text
    normal, reversed_ = (rover_from_urdf_bytes(t.encode()) for t in (text, flipped))
    assert reversed_.wheel("rear_wheel_joint").axis_sign == -1
    a, b = analyze(normal, accel_m_s2=0.6, alpha=2.0), analyze(reversed_, accel_m_s2=0.6, alpha=2.0)
    np.testing.assert_allclose(a.tangential_N(), b.tangential_N(), rtol=1e-12)
    np.testing.assert_allclose(a.normal_N(), b.normal_N(), rtol=1e-12)
    assert b.wheels[1].drive_torque_Nm == pytest.approx(-a.wheels[1].drive_torque_Nm, rel=1e-12)
    assert a.wheels[1].drive_torque_Nm > 0


def test_determinacy_of_a_coupled_four_wheel_rover(juno):
    result = analyze(juno, accel_m_s2=0.3)
    assert result.rank_deficiency > 0
    for w in result.wheels:
        assert not w.normal_determinate  # left/right share the plane
        assert not w.tangential_determinate  # coupled front/rear on each side
    for axle in result.axles:
        assert axle.normal_determinate
        assert not axle.tangential_determinate
    assert result.kkt_residual < 1e-10
    total = sum(w.tangential_N for w in result.wheels)
    assert total == pytest.approx(juno.total_mass_kg * 0.3, rel=1e-9)
    # Minimum-norm solution: left and right of an axle share the load equally.
    assert result.wheels[0].normal_N == pytest.approx(result.wheels[1].normal_N, rel=1e-9)


def three_axle_rover(mimic: bool = False) -> bytes:
    wheels = [WheelSpec("front_wheel_joint", (0.5, 0.0, -0.1), 0.15, 0.1, 2.0),
              WheelSpec("middle_wheel_joint", (0.0, 0.0, -0.1), 0.15, 0.1, 2.0),
              WheelSpec("rear_wheel_joint", (-0.5, 0.0, -0.1), 0.15, 0.1, 2.0)]
    return build_urdf(RoverSpec("three_axles", 30.0, (1.2, 0.4, 0.1), wheels)).encode()


def test_determinacy_of_three_wheels_on_one_rigid_chassis():
    rover = rover_from_urdf_bytes(three_axle_rover())
    result = analyze(rover, accel_m_s2=0.5)
    assert result.rank_deficiency == 1
    assert all(w.tangential_determinate for w in result.wheels)  # each set by its own drive torque and spin
    assert not any(w.normal_determinate for w in result.wheels)  # statically indeterminate support
    assert sum(w.normal_N for w in result.wheels) == pytest.approx(rover.total_mass_kg * 9.81, rel=1e-10)
    torque = 0.15 * rover.total_mass_kg * 0.5 + 3 * 0.5 * 2.0 * 0.15**2 * 0.5 / 0.15
    assert result.total_torque_Nm == pytest.approx(torque, rel=1e-10)


def test_coupled_wheels_of_different_radii_contradict_rolling():
    from rover_pin.errors import SpecificationError

    wheels = [WheelSpec("front_wheel_joint", (0.4, 0.0, -0.05), 0.20, 0.1, 2.0),
              WheelSpec("rear_wheel_joint", (-0.4, 0.0, 0.0), 0.15, 0.1, 2.0, mimic="front_wheel_joint")]
    rover = rover_from_urdf_bytes(build_urdf(RoverSpec("bad_coupling", 30.0, (1.0, 0.4, 0.1), wheels)).encode())
    with pytest.raises(SpecificationError, match="cannot all roll without slip"):
        analyze(rover, accel_m_s2=0.2, speed_m_s=1.0)
    with pytest.raises(SpecificationError, match="cannot all roll without slip"):
        analyze(rover, accel_m_s2=0.2, speed_m_s=0.0)
    assert analyze(rover, accel_m_s2=0.2, couplings=False).kkt_residual < 1e-10


def test_coupled_wheels_on_a_curved_profile_must_slip(juno):
    from rover_pin.errors import SpecificationError

    with pytest.raises(SpecificationError, match="couplings=False") as caught:  # the library speaks API terms
        analyze(juno, bumpy_profile(), accel_m_s2=0.2, speed_m_s=0.5, x_m=0.4)
    assert "--" not in str(caught.value)
    free = analyze(juno, bumpy_profile(), accel_m_s2=0.2, speed_m_s=0.5, x_m=0.4, couplings=False)
    assert free.kkt_residual < 1e-10


@pytest.mark.parametrize("members", [5, 400], ids=["vectors", "gram"])
def test_batch_residuals_are_those_of_the_kkt_system_formed_directly(juno, members):
    """The batch's relative residuals, ||K x - r|| / ||r|| (from the residual vectors for a few members, from Gram
    quadratic forms for many, and computed only when read), against K x - r formed in the test from each member's
    solution and right-hand side. Juno's coupled wheels make its contact and coupling rows dependent; drift terms
    that do not match them (as a coupled pair on a curved profile would ask) make the system inconsistent, so the
    residuals are of order 1e-3, not round-off."""
    import dataclasses

    problem = ObservativeProblem(juno, Slope(4.0))
    rng = np.random.default_rng(7)
    problem.kin = dataclasses.replace(problem.kin, drift=problem.kin.drift + rng.normal(0.0, 0.05, problem.kin.drift.size))
    problem._forces = problem._forces.copy()
    problem._forces[[w.idx_v for w in juno.wheels]] += rng.normal(0.0, 20.0, 4)  # brake torques [N·m]: the drive's
    # right-hand side then overlaps the rest of it, so the cross terms of the Gram matrices count
    problem._set_stance(problem.settled_stance)
    torques, weights = rng.uniform(-60.0, 60.0, members), rng.dirichlet(np.ones(4), members)
    out = problem.solve_batch("torque", torques, weights)
    assert "kkt_residual" not in out  # not computed until read
    rhs = problem.r0 + (torques[:, None] * weights) @ problem.torque_rhs.T
    direct = np.linalg.norm(out["unknowns"] @ problem.kkt.K.T - rhs, axis=1) / np.linalg.norm(rhs, axis=1)
    assert direct.min() > 1e-6  # the contradiction is there
    np.testing.assert_allclose(out["kkt_residual"], direct, rtol=1e-9, atol=0)
