"""Articulated rovers batched (rover_pin.articulated, rover_pin.maps.reactions.ArticulatedReactions) against the
per-pose path that analyze --3d takes: the same rest poses (every wheel down) and the same map fields, on gentle and
rough bumps, for the shipped rocker-bogie (a differential and two bogies) and a three-bogie rover written as such
rovers are published (held deploy and steering joints, a transverse rear bogie)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from rover_pin.model import rover_from_urdf_bytes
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


def test_a_map_of_the_rocker_bogie_equals_analyze_at_random_cells(cli, tmp_path):
    """The command line: the batched map's cells against analyze --3d (to 1e-6), and its rate is reported."""
    import json

    surface = _rough_bumps()
    origin = surface.origin_m
    dem = tmp_path / "bumps.npz"
    np.savez(dem, x_m=surface.x_m + origin[0], y_m=surface.y_m + origin[1], z_m=surface.z_m + origin[2])
    out = cli("map", "rocker_bogie", "--heightmap", dem, "--region", "3:7,3:6", "--step", "0.5", "--headings", "4",
              "--out", tmp_path / "m.npz", "--json", "--quiet", "--no-cache")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    assert payload["solver"].startswith("batched") and payload["placed"] == payload["poses"]
    fields = np.load(tmp_path / "m.npz")
    rng = np.random.default_rng(SEED)
    for _ in range(3):
        h, j, i = (int(rng.integers(n)) for n in fields["placed"].shape)
        cell = cli("analyze", "rocker_bogie", "--3d", "--heightmap", dem, "--x", repr(float(fields["x_m"][i])),
                   "--y", repr(float(fields["y_m"][j])), "--heading", repr(float(fields["heading_deg"][h])), "--json")
        assert cell.status == 0, cell.stderr
        got = json.loads(cell.stdout)
        assert fields["max_friction_ratio"][h, j, i] == pytest.approx(got["indicators"]["max_friction_ratio"],
                                                                       rel=1e-6)
        assert fields["min_required_friction"][h, j, i] == pytest.approx(got["min_required_friction"], rel=1e-6)
        assert fields["min_normal_N"][h, j, i] == pytest.approx(min(w["normal_N"] for w in got["wheels"]),
                                                                 rel=1e-6)


def _left_step():
    """A 0.9 m step under the left wheels only, ahead of the chassis (smooth edges: one contact per wheel)."""
    from rover_pin.terrain import Heightmap

    x, y = np.arange(-3.0, 3.0, 0.02), np.arange(-2.0, 2.0, 0.02)
    X, Y = np.meshgrid(x, y)
    z = 0.9 / (1 + np.exp(-(X - 0.45) / 0.1)) / (1 + np.exp(-(Y - 0.15) / 0.06))
    return Heightmap(x, y, z, "left step")


def test_a_rest_pose_past_a_joint_stop_is_refused_and_mapped_as_such(cli, tmp_path):
    """The shipped rocker-bogie with rocker stops at +-0.2 rad (11.5 deg) instead of +-0.6: every wheel down on a
    0.9 m step under the left side would turn the rockers to 27 deg: analyze refuses it in one line naming the
    joints, and a map (batched, or pose by pose where the batch leaves it) gives the reason "joint at its limit".
    Behind the step, where the rockers stay within them, the pose is placed; with the shipped stops it is placed
    on the step too (the rockers at 27 deg, within 34.4)."""
    import rover_pin.maps.solver as solver
    from rover_pin.maps.fields import REASONS
    from tests.conftest import URDF_DIR

    text = (URDF_DIR / "rocker_bogie.urdf").read_text().replace('lower="-0.6" upper="0.6"', 'lower="-0.2" upper="0.2"')
    urdf = tmp_path / "tight_rockers.urdf"
    urdf.write_text(text)
    surface = _left_step()
    dem = tmp_path / "step.npz"
    np.savez(dem, x_m=surface.x_m, y_m=surface.y_m, z_m=surface.z_m)
    out = cli("analyze", urdf, "--3d", "--heightmap", dem, "--x", "0.1", "--y", "0")
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "left_rocker_joint at" in out.stderr and "(limits -11.5 to 11.5 deg)" in out.stderr
    assert cli("analyze", "rocker_bogie", "--3d", "--heightmap", dem, "--x", "0.1", "--y", "0").status == 0
    from rover_pin.model import load_rover

    rover = load_rover(urdf, spatial=True)
    local = surface.local_frame()
    origin = local.origin_m
    x, y, yaw = np.array([0.1, -0.3]) - origin[0], np.array([0.0, 0.0]) - origin[1], np.zeros(2)
    batched = solver._Solver(rover, local, 0.0, None, None, False, "best")(x, y, yaw)
    assert [REASONS[int(r)] for r in batched.reason] == ["joint at its limit", "placed"]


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
