"""Batched predictive runs: the W-method's orders, the batched equations against ABA, the soil Jacobian against finite
differences, and batched runs against single LSODA runs (including a member that fails)."""

from __future__ import annotations

import numpy as np
import pytest

from rover_pin.observative import split_weights
from rover_pin.predictive.batch import simulate_batch
from rover_pin.predictive.batch_dynamics import BatchModel
from rover_pin.predictive.drive import trapezoid
from rover_pin.predictive.dynamics import PredictiveModel
from rover_pin.predictive.rosenbrock import ROS34PW2, w_step
from rover_pin.predictive.simulate import run_simulation, summarize
from rover_pin.studies.montecarlo import DEFAULT_RANGES
from rover_pin.terrain import Slope
from rover_pin.terramechanics import load_soil

MU = 5.0


def _van_der_pol(t, y):
    """A stiff-ish nonlinear, non-autonomous test problem: y1' = y2, y2' = mu ((1 - y1^2) y2 - y1) + sin t."""
    return np.stack([y[:, 1], MU * ((1 - y[:, 0] ** 2) * y[:, 1] - y[:, 0]) + np.sin(t)], axis=1)


def _van_der_pol_jacobian(y, wrong):
    jac = np.zeros((y.shape[0], 2, 2))
    jac[:, 0, 1] = 1.0
    jac[:, 1, 0] = MU * (-2 * y[:, 0] * y[:, 1] - 1)
    jac[:, 1, 1] = MU * (1 - y[:, 0] ** 2)
    return jac * (1.0 + wrong)


def _fixed_steps(steps, wrong):
    h, y, t, largest_estimate = 1.0 / steps, np.array([[2.0, 0.0]]), 0.0, 0.0
    for _ in range(steps):
        time = np.array([t])
        y, error = w_step(_van_der_pol, time, y, _van_der_pol(time, y), _van_der_pol_jacobian(y, wrong),
                          np.array([h]))
        largest_estimate = max(largest_estimate, float(np.abs(error).max()))
        t += h
    return y[0], largest_estimate


@pytest.mark.parametrize("wrong", [0.0, 0.3])
def test_ros34pw2_is_third_order_with_any_w(wrong):
    """Global error ~ h^3 with the exact Jacobian and with one 30 % off (a W-method); the error estimate ~ h^3 too
    (the local error of the embedded second-order solution)."""
    reference, _ = _fixed_steps(20000, 0.0)
    errors, estimates = [], []
    for steps in (50, 100, 200, 400):
        y, estimate = _fixed_steps(steps, wrong)
        errors.append(np.abs(y - reference).max())
        estimates.append(estimate)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    estimate_orders = np.log2(np.array(estimates[:-1]) / np.array(estimates[1:]))
    assert np.all(np.abs(orders - 3.0) < 0.15), orders
    assert np.all(np.abs(estimate_orders - (ROS34PW2.embedded_order + 1)) < 0.35), estimate_orders


def test_stiffly_accurate_tableau():
    """b_i = a_4i + gamma_4i and b_4 = gamma (the last stage is the solution), and the weights sum to 1."""
    t = ROS34PW2
    np.testing.assert_allclose(t.b, t.a[-1] + t.g[-1] + np.eye(4)[-1] * t.gamma, rtol=0, atol=1e-15)
    np.testing.assert_allclose([t.b.sum(), t.bhat.sum()], 1.0, rtol=0, atol=1e-14)


def _soils(count, seed):
    rng = np.random.default_rng(seed)
    base = load_soil("paper-table1")
    return [base.with_values(**{k: float(rng.uniform(*v)) for k, v in DEFAULT_RANGES.items()}) for _ in range(count)]


@pytest.fixture(scope="module")
def settled(rover2d):
    """Four seeded soils on a 5 deg slope, settled, with their batch."""
    terrain = Slope(5.0)
    drive = trapezoid(split_weights(rover2d))
    models = [PredictiveModel(rover2d, terrain, soil, drive) for soil in _soils(4, 7)]
    q_ref = np.array([m.settle(0.0) for m in models])
    return models, q_ref, BatchModel(models)


def _random_states(models, seed):
    rng = np.random.default_rng(seed)
    nv = models[0].nv
    y = np.concatenate([rng.normal(0, 3e-3, (len(models), nv)), rng.normal(0, 0.3, (len(models), nv))], axis=1)
    y[:, nv + 3:] = rng.normal(0.0, 4.0, (len(models), nv - 3))  # wheel spins: slip and skid
    return y, rng.uniform(0.0, 13.0, len(models))


def test_batched_equations_equal_aba(settled):
    """M^-1 (tau - b + sum L^T phi) from CRBA and the Jacobians equals ABA with the soil wrenches, per member."""
    models, q_ref, batch = settled
    for seed in range(3):
        y, t = _random_states(models, seed)
        ev = batch.evaluate(t, q_ref, y, np.arange(len(models)))
        for b, model in enumerate(models):
            expected = model.rhs(t[b], y[b], q_ref[b])
            np.testing.assert_allclose(ev.dy[b], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize("rover_name", ["juno", "rocker_bogie", "rover2d-minus-y"])
def test_batched_equations_equal_aba_on_other_rovers(rover_name):
    """As above on four wheels, on six with passive rocker and bogie joints, and on a wheel whose URDF axis is -y
    (the wheel centres come from the wheels' own Jacobian columns, which needs the axis sign)."""
    from tests.conftest import URDF_DIR

    from rover_pin.model import load_rover, rover_from_urdf_bytes

    if rover_name == "rover2d-minus-y":
        text = (URDF_DIR / "rover2d.urdf").read_text()
        assert text.count('<axis xyz="0.0 1.0 0.0"/>') == 2
        minus_y = text.replace('<axis xyz="0.0 1.0 0.0"/>', '<axis xyz="0.0 -1.0 0.0"/>', 1)
        rover = rover_from_urdf_bytes(minus_y.encode())
        assert sorted(w.axis_sign for w in rover.wheels) == [-1, 1]
    else:
        rover = load_rover(URDF_DIR / f"{rover_name}.urdf")
    terrain = Slope(5.0)
    models = [PredictiveModel(rover, terrain, soil, trapezoid(split_weights(rover))) for soil in _soils(2, 3)]
    q_ref = np.array([m.settle(0.0) for m in models])
    batch = BatchModel(models)
    rng = np.random.default_rng(5)
    nv, nu = models[0].nv, len(models[0].independent)
    for _ in range(3):
        y = np.concatenate([rng.normal(0, 3e-3, (2, nv)), rng.normal(0, 0.3, (2, nu))], axis=1)
        t = rng.uniform(0.0, 13.0, 2)
        ev = batch.evaluate(t, q_ref, y, np.arange(2))
        for b, model in enumerate(models):
            expected = model.rhs(t[b], y[b], q_ref[b])
            np.testing.assert_allclose(ev.dy[b], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_soil_jacobian_against_finite_differences(settled):
    """The velocity block of W (soil part, chain rule) against forward differences of the whole right-hand side:
    within 2 % in norm (M, b and the Jacobians' own change are left out of W)."""
    models, q_ref, batch = settled
    y, t = _random_states(models, 11)
    ev = batch.evaluate(t, q_ref, y, np.arange(len(models)))
    w = batch.jacobian(ev)
    nv = models[0].nv
    for b, model in enumerate(models):
        base = model.rhs(t[b], y[b], q_ref[b])
        fd = np.empty((2 * nv, 2 * nv))
        for c in range(2 * nv):
            step = np.zeros(2 * nv)
            step[c] = 1e-7
            fd[:, c] = (model.rhs(t[b], y[b] + step, q_ref[b]) - base) / 1e-7
        velocity_block = np.s_[nv:, nv:]
        relative = np.linalg.norm(w[b][velocity_block] - fd[velocity_block]) / np.linalg.norm(fd[velocity_block])
        assert relative < 0.02, relative
        np.testing.assert_array_equal(w[b][:nv, nv:], np.eye(nv))


@pytest.fixture(scope="module")
def batch_and_single(rover2d):
    """Three seeded soils and one member whose 150 N·m drive tips the rover over, batched and one by one."""
    terrain, weights = Slope(0.0), split_weights(rover2d)
    soils = _soils(3, 3) + [load_soil("paper-table1")]
    drives = [trapezoid(weights)] * 3 + [trapezoid(weights, 150.0)]
    runs = simulate_batch(rover2d, terrain, soils, drives, 13.0, rate_hz=25.0)
    singles = []
    for soil, drive in zip(soils, drives):
        model = PredictiveModel(rover2d, terrain, soil, drive)
        singles.append((run_simulation(model, 13.0, rate_hz=25.0), model))
    return runs, singles


def test_batched_runs_agree_with_single_runs(batch_and_single):
    """Mean acceleration, slips and sinkages over the constant-acceleration window agree with LSODA's to the runs'
    tolerances (rtol 1e-3, atol 1e-5)."""
    runs, singles = batch_and_single
    for run, (single, model) in zip(runs[:3], singles[:3]):
        assert not run.partial and not single.partial
        ours, theirs = summarize(run, model, observative=False), summarize(single, model, observative=False)
        assert ours["accel_mean_m_s2"] == pytest.approx(theirs["accel_mean_m_s2"], rel=1e-3, abs=1e-5)
        for a, b in zip(ours["wheels"], theirs["wheels"]):
            assert a["slip_mean"] == pytest.approx(b["slip_mean"], rel=1e-3, abs=1e-4)
            assert a["sinkage_mean_m"] == pytest.approx(b["sinkage_mean_m"], rel=1e-3, abs=1e-5)
        np.testing.assert_allclose(run.t, single.t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.forward_speed_m_s, single.forward_speed_m_s, rtol=0, atol=2e-3)


def test_a_failing_member_leaves_the_batch_with_its_reason(batch_and_single):
    """The tipping member fails as the single run does (within a step of its time), keeps its samples up to the
    failure, and the others run to the end."""
    runs, singles = batch_and_single
    failed, (single, _) = runs[3], singles[3]
    assert failed.partial and single.partial
    assert "tipped over" in failed.failure and "tipped over" in single.failure
    assert failed.t[-1] == pytest.approx(single.t[-1], abs=0.02)
    assert np.degrees(abs(failed.q[-1, 2])) == pytest.approx(60.0, abs=5.0)
    assert all(r.t[-1] == pytest.approx(13.0) for r in runs[:3])
    assert failed.extras["batch"]["members"] == 4
    assert all(r.rhs_calls > 4 * r.extras["batch"]["steps"] for r in runs)  # three stages and the new state per step


def _speed_members(rover, terrain):
    """Three soils under speed drives (0.5 and 0.8 rad/s, one with a 30 N drawbar), settled, with their batch."""
    from rover_pin.predictive.drive import SpeedDrive

    drives = [SpeedDrive(0.5), SpeedDrive(0.8, drawbar_N=30.0), SpeedDrive(0.5, drawbar_N=30.0)]
    return [PredictiveModel(rover, terrain, soil, drive) for soil, drive in zip(_soils(3, 13), drives)]


@pytest.mark.parametrize("rover_name", ["rover2d", "rocker_bogie"])
def test_batched_equations_with_speed_drives_equal_rnea(rover_name):
    """Prescribed wheel speeds and a drawbar: the batch's G^T M G du/dt = G^T (-b + L^T phi + f_D - M dg/dt) equals
    the single model's (RNEA with the soil and drawbar wrenches), and its motor torques equal motor_torques, at
    random states during the speed ramp and after it."""
    from tests.conftest import URDF_DIR

    from rover_pin.model import load_rover

    rover = load_rover(URDF_DIR / f"{rover_name}.urdf")
    models = _speed_members(rover, Slope(5.0))
    q_ref = np.array([m.settle(0.0) for m in models])
    batch = BatchModel(models)
    rng = np.random.default_rng(17)
    nv, nu = models[0].nv, len(models[0].independent)
    for t in (np.array([0.5, 1.4, 1.7]), np.array([2.5, 6.0, 1.2])):  # before, on and after the ramp (1 s to 2 s)
        y = np.concatenate([rng.normal(0, 3e-3, (3, nv)), rng.normal(0, 0.3, (3, nu))], axis=1)
        ev = batch.evaluate(t, q_ref, y, np.arange(3))
        for b, model in enumerate(models):
            expected = model.rhs(t[b], y[b], q_ref[b])
            np.testing.assert_allclose(ev.dy[b], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
            q = model.configuration(q_ref[b], y[b, :nv])
            a, state, v = model.acceleration(t[b], q, y[b, nv:])
            torques = model.motor_torques(t[b], q, v, a, state)
            np.testing.assert_allclose(ev.motor_torques_Nm[b], torques, rtol=1e-9, atol=1e-9 * np.abs(torques).max())


def test_batched_speed_drive_runs_agree_with_single_runs(rover2d):
    """Speed drives (one with a drawbar) batched and one by one: mean slips, sinkages and motor torques over the
    window, and the forward speed, to the runs' tolerances."""
    terrain = Slope(0.0)
    models = _speed_members(rover2d, terrain)
    runs = simulate_batch(rover2d, terrain, [m.soil for m in models], [m.drive for m in models], 8.0, rate_hz=25.0)
    for run, model in zip(runs, models):
        single = run_simulation(PredictiveModel(rover2d, terrain, model.soil, model.drive), 8.0, rate_hz=25.0)
        assert not run.partial and not single.partial
        ours, theirs = summarize(run, model, observative=False), summarize(single, model, observative=False)
        for a, b in zip(ours["wheels"], theirs["wheels"]):
            assert a["slip_mean"] == pytest.approx(b["slip_mean"], rel=1e-3, abs=1e-4)
            assert a["sinkage_mean_m"] == pytest.approx(b["sinkage_mean_m"], rel=1e-3, abs=1e-5)
        late = run.t > 3.0
        np.testing.assert_allclose(run.drive_torque_Nm[late], single.drive_torque_Nm[late], rtol=2e-3,
                                   atol=2e-3 * np.abs(single.drive_torque_Nm).max())
        np.testing.assert_allclose(run.forward_speed_m_s, single.forward_speed_m_s, rtol=0, atol=2e-3)


def test_single_speed_drive_runs_take_the_soil_jacobian(rover2d, monkeypatch):
    """LSODA with the batch model's soil Jacobian under a speed drive with a drawbar: the same run as with its own
    finite differences (slips, motor torques, speed to the tolerances), in fewer right-hand sides."""
    from rover_pin.predictive import simulate
    from rover_pin.predictive.drive import SpeedDrive

    def run():
        model = PredictiveModel(rover2d, Slope(5.0), load_soil("paper-table1"), SpeedDrive(0.5, drawbar_N=10.0))
        result = run_simulation(model, 8.0)
        return result, summarize(result, model, observative=False)

    ours, ours_summary = run()
    monkeypatch.setattr(simulate, "soil_jacobian", lambda model: None)
    theirs, theirs_summary = run()
    assert ours.rhs_calls < 0.8 * theirs.rhs_calls
    assert ours_summary["speed_mean_m_s"] == pytest.approx(theirs_summary["speed_mean_m_s"], rel=1e-4)
    for a, b in zip(ours_summary["wheels"], theirs_summary["wheels"]):
        assert a["slip_mean"] == pytest.approx(b["slip_mean"], rel=1e-3, abs=1e-5)
    late = ours.t > 3.0
    np.testing.assert_allclose(ours.drive_torque_Nm[late], theirs.drive_torque_Nm[late], rtol=1e-3)


def test_batched_settling_finds_the_single_runs_rest(rover2d):
    """Newton over all members at once reaches the configuration the single run's least squares finds, on a slope,
    and an unloadable soil fails in both with the single run's reason."""
    from rover_pin.errors import SimulationError
    from rover_pin.predictive.batch import settle_batch

    terrain = Slope(8.0)
    drive = trapezoid(split_weights(rover2d))
    soils = _soils(5, 21) + [load_soil("paper-table1").with_values(kphi_N_m_n2=3e4, kc_N_m_n1=100.0)]
    failures = {}
    batched = settle_batch([PredictiveModel(rover2d, terrain, s, drive) for s in soils], 0.0, failures)
    for soil, q in zip(soils[:5], batched[:5]):
        np.testing.assert_allclose(q, PredictiveModel(rover2d, terrain, soil, drive).settle(0.0), rtol=0, atol=1e-12)
    with pytest.raises(SimulationError) as single:
        PredictiveModel(rover2d, terrain, soils[5], drive).settle(0.0)
    assert batched[5] is None and failures == {5: str(single.value)}
