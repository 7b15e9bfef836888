"""Loading rovers: wheel detection, ordering, couplings, the Juno derivation, and example-robot-data."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest

from rover_pin.errors import RoverPinError
from rover_pin.juno import JunoParams
from rover_pin.model import axles, load_rover
from rover_pin.observative import analyze
from tests.conftest import URDF_DIR
from tests.test_observative import external_wrench_balance


def test_rover2d_structure(rover2d):
    assert [w.joint for w in rover2d.wheels] == ["front_wheel_joint", "rear_wheel_joint"]
    assert rover2d.model.nv == 5  # x, z, pitch, two wheels: the paper's 5 DOF
    assert rover2d.total_mass_kg == pytest.approx(30.0)
    assert [w.radius_m for w in rover2d.wheels] == [0.15, 0.15]
    assert [w.width_m for w in rover2d.wheels] == [0.10, 0.10]


def test_juno_structure(juno):
    assert juno.total_mass_kg == pytest.approx(428.9, abs=1e-9)
    assert {(c.follower, c.leader) for c in juno.couplings} == {
        ("rear_left_wheel_joint", "front_left_wheel_joint"), ("rear_right_wheel_joint", "front_right_wheel_joint")}
    assert [len(g) for g in axles(juno)] == [2, 2]
    assert juno.wheels[0].x_in_chassis_m > 0 > juno.wheels[-1].x_in_chassis_m


@pytest.mark.parametrize("name, expected", [("juno.urdf", 1571.6), ("juno_b.urdf", -812.3)])
def test_juno_reproduces_the_papers_normal_force_differences(name, expected):
    result = analyze(load_rover(URDF_DIR / name), accel_m_s2=0.0)
    front, rear = result.axles
    assert front.normal_N - rear.normal_N == pytest.approx(expected, abs=0.01)
    assert front.normal_N + rear.normal_N == pytest.approx(428.9 * 9.81, rel=1e-12)


def test_juno_derivation_by_hand():
    p = JunoParams()
    # Hand statics: moving 111.4 kg by 0.91 m changes N_f - N_r by 2 m_p g s / L.
    assert p.wheelbase_m == pytest.approx(2 * 111.4 * 9.81 * 0.91 / (1571.6 + 812.3), rel=1e-12)
    assert 0.5 < p.wheelbase_m < 1.38  # fits the rover's 1.38 m length
    # The front-heavy-B reading would need a wheelbase longer than the rover.
    assert 2 * 111.4 * 9.81 * 0.91 / (1571.6 - 812.3) > 1.6


def test_generated_juno_files_are_up_to_date(tmp_path):
    import subprocess
    import sys

    subprocess.run([sys.executable, str(URDF_DIR.parent / "tools" / "gen_juno.py"), str(tmp_path)], check=True,
                   capture_output=True)
    for name in ("juno.urdf", "juno_b.urdf"):
        assert (tmp_path / name).read_text() == (URDF_DIR / name).read_text(), f"regenerate urdf/{name}"
    subprocess.run([sys.executable, str(URDF_DIR.parent / "tools" / "gen_rocker_bogie.py"), str(tmp_path)],
                   check=True, capture_output=True)
    assert (tmp_path / "rocker_bogie.urdf").read_text() == (URDF_DIR / "rocker_bogie.urdf").read_text()


def example_robot_data_urdfs():
    return sorted(str(f.locate()) for f in importlib.metadata.files("example-robot-data") if str(f).endswith(".urdf"))


def test_every_example_robot_data_urdf_loads_as_a_rover_or_is_refused_cleanly():
    files = example_robot_data_urdfs()
    assert len(files) > 30
    loaded = []
    for path in files:
        try:
            rover = load_rover(path)
            result = analyze(rover)
        except RoverPinError as e:
            message = str(e)
            assert "\n" not in message and len(message) < 600, path
            continue
        loaded.append(rover.name)
        assert np.isfinite(result.normal_N()).all()
        # Free passive joints (arms, legs) may swing, so check the full balance, not just statics.
        force_residual, moment_residual, weight = external_wrench_balance(rover, result)
        np.testing.assert_allclose(force_residual, 0.0, atol=1e-8 * weight)
        assert abs(moment_residual) < 1e-8 * weight
    assert {"tiago", "centauro", "tiago_pro"} <= set(loaded)


def test_lock_passive_makes_a_legged_wheeled_robot_static():
    path = next(p for p in example_robot_data_urdfs() if p.endswith("/centauro.urdf"))
    free = analyze(load_rover(path))
    locked_rover = load_rover(path, lock_passive=True)
    locked = analyze(locked_rover)
    assert any(abs(a) > 1e-3 for a in free.joint_accelerations[3:])
    assert locked_rover.passive_joints == ()
    assert sum(locked.normal_N()) == pytest.approx(locked_rover.total_mass_kg * 9.81, rel=1e-9)
