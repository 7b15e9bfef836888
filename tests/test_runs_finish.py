"""3-D runs that finish: the rocker-bogie uphill case that stopped the integrator, the travel-direction switch
it crossed, and a grid of slopes, headings and speeds on every shipped 3-D rover.

The cause (rover_pin.predictive.dynamics.travel_direction): each wheel is evaluated in its own travel direction
d = sign(v + r omega). Below the regularisation speed the two directions' slips are +i and -i at v + r omega = 0,
and Eq. 12 is not odd in i, so the forces jumped there. A rover creeping back on a slope while its wheels spun up
crossed that point.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from rover_pin.predictive.drive import SpeedDrive
from rover_pin.predictive.dynamics import REST_SPEED_M_S, SWITCH_SPEED_M_S, planar_soil_forces, travel_direction
from rover_pin.predictive.dynamics3d import PredictiveModel3D
from rover_pin.predictive.simulate import run_simulation, summarize
from rover_pin.terrain import Plane
from rover_pin.terramechanics import load_soil
from tests.conftest import URDF_DIR

SOIL = load_soil("dry-sand")
PHYSICS = re.compile(r"sank|tipped|stalled")


@pytest.fixture(scope="module")
def rovers3d():
    from rover_pin.model import load_rover

    return {name: load_rover(URDF_DIR / f"{name}.urdf", spatial=True) for name in ("juno", "juno_b", "rocker_bogie")}


def test_the_rocker_bogie_uphill_run_finishes(rovers3d):
    """rover-pin simulate rocker_bogie --3d --soil dry-sand --slope 10 --wheel-speed 1.0 --duration 5 exited 3 at
    t = 1.134 s."""
    model = PredictiveModel3D(rovers3d["rocker_bogie"], Plane(10.0), SOIL, SpeedDrive(1.0))
    run = run_simulation(model, 5.0)
    assert not run.partial, run.failure
    summary = summarize(run, model)
    assert summary["speed_mean_m_s"] > 0  # it climbs
    # after the spin-up, every wheel drives: positive slip, and the soil pushes the rover up the slope
    late = run.t > 3.0
    assert np.all(run.slip[late] > 0)
    assert np.all(run.drawbar_pull_N[late].sum(axis=1) > 0)


def _forces(v, rim):
    """The soil forces of one wheel of r = 0.1 m, b = 0.1 m at 1 cm of sinkage, forward speed v and rim speed rim."""
    groups = {(0.1, 0.1, 0.0): np.array([0])}  # (r, b, lug height) [m]
    state = planar_soil_forces(SOIL, np.array([0.1]), groups, np.array([50.0]), np.array([0.01]), np.array([v]),
                               np.array([0.0]), np.array([rim / 0.1]), "bekker")
    return np.array([state[k][0] for k in (4, 5, 6, 7)])  # F_t, R_c, F_n, T_r


def test_the_forces_are_continuous_across_the_travel_direction_switch():
    """At speeds below v_eps the two directions disagree at v + r omega = 0; the blended forces do not jump."""
    rim = 0.3 * REST_SPEED_M_S
    at = -rim  # v + r omega = 0: the wheel creeps back as fast as its rim turns forward
    jumps = [np.abs(_forces(at + e, rim) - _forces(at - e, rim)).max() for e in (1e-6, 1e-8, 1e-10)]
    assert jumps[-1] < 1e-6 and jumps[0] < 1e-2 and jumps[2] < jumps[0]
    # the hard-switched directions differ there (the kernel written with the rest blend, each direction's slip): the
    # blend is what removes a jump this large
    from rover_pin.terramechanics import wheel_forces
    from rover_pin.terramechanics.wheel import rest_blend, slip_from_speeds

    v = at
    s = rest_blend(v, rim, REST_SPEED_M_S)
    ahead = wheel_forces(SOIL, 0.1, 0.1, 0.01, slip_from_speeds(v, rim, REST_SPEED_M_S), motion=s).traction_N
    back = -wheel_forces(SOIL, 0.1, 0.1, 0.01, slip_from_speeds(-v, -rim, REST_SPEED_M_S), motion=s).traction_N
    assert abs(float(ahead) - float(back)) > 1e4 * jumps[-1]
    direction, weight, near = travel_direction(np.array([1e-12, -1e-12]))
    assert list(direction) == [1.0, -1.0] and np.allclose(weight, 0.5) and near.all()
    # far from the switch (|v + r omega| > 19 delta) the other direction does not enter
    _, weight, near = travel_direction(np.array([20 * SWITCH_SPEED_M_S, -20 * SWITCH_SPEED_M_S]))
    assert not near.any() and np.all(weight == 1.0)


GRID = [(10.0, 0.0, 1.0), (15.0, 90.0, 0.5), (20.0, 45.0, 2.0), (25.0, 180.0, 1.0)]
"""(slope [deg], heading [deg], wheel speed [rad/s]): uphill, cross-slope, diagonal, downhill."""


@pytest.mark.parametrize("name", ["juno", "juno_b", "rocker_bogie"])
def test_a_grid_of_3d_runs_finishes_or_names_the_physics(rovers3d, name):
    for slope, heading, speed in GRID:
        model = PredictiveModel3D(rovers3d[name], Plane(slope), SOIL, SpeedDrive(speed), yaw_deg=heading)
        run = run_simulation(model, 2.0)
        where = f"{name} on {slope} deg, heading {heading} deg, {speed} rad/s"
        if run.partial:
            assert PHYSICS.search(run.failure), f"{where}: {run.failure}"
            continue
        summary = summarize(run, model)
        assert np.isfinite(summary["speed_mean_m_s"]), where
        codes = {w["code"] for w in summary["warnings"]}
        if summary["speed_mean_m_s"] < 0.01:  # a rover that does not move says so
            assert "stalled" in codes, where


def test_thueers_slip_distance_is_the_rims_slide_over_the_ground(tmp_path):
    """On flat ground a driving wheel's rim slides at r omega - v_t = i r omega (the slip's own definition, where
    r omega > v_eps); omega is the chassis pitch rate plus the wheel joint's rate, from the run's velocities. The
    slip distance is its integral over the run, and the rolling violation the wheels' mean over the duration."""
    from rover_pin.model import load_rover
    from rover_pin.predictive.dynamics import PredictiveModel
    from rover_pin.predictive.runfile import load_run, save_run
    from rover_pin.terrain import Slope
    from scipy.integrate import trapezoid

    rover = load_rover(URDF_DIR / "rover2d.urdf")
    model = PredictiveModel(rover, Slope(0.0), load_soil("paper-table1"), SpeedDrive(2.0))
    run = run_simulation(model, 4.0)
    assert not run.partial, run.failure
    late = run.t > 2.5
    for k, wheel in enumerate(rover.wheels):
        spin = run.v[:, 2] + wheel.axis_sign * run.v[:, wheel.idx_v]  # about world +y: pitch rate + joint rate
        expected = run.slip[late, k] * wheel.radius_m * spin[late]
        np.testing.assert_allclose(run.slide_speed_m_s[late, k], expected, rtol=1e-7, atol=1e-9)
    summary = summarize(run, model)
    distances = [float(trapezoid(run.slide_speed_m_s[:, k], run.t)) for k in range(len(rover.wheels))]
    assert [w["slip_distance_m"] for w in summary["wheels"]] == pytest.approx(distances, rel=1e-12)
    assert summary["rolling_violation_mean_m_s"] == pytest.approx(np.mean(distances) / (run.t[-1] - run.t[0]),
                                                                  rel=1e-12)
    assert all(d > 0 for d in distances)
    save_run(run, tmp_path / "run.npz", summary)
    np.testing.assert_array_equal(load_run(tmp_path / "run.npz").slide_speed_m_s, run.slide_speed_m_s)
