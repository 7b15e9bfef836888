"""The paper's Fig. 7 at equal slip: static loads by hand statics, each wheel's DP at its load, the sum's shape.

Independent references: the two-wheel rover's static loads from moment balance about the rear contact
(W_front = M g (x_COM - x_rear) / (x_front - x_rear)), and each wheel's DP from the sinkage at which the soil carries
that load, found here by a plain scalar root find on the normal force.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import brentq

from rover_pin.model import rover_from_urdf_bytes
from rover_pin.shipped import shipped_urdf
from rover_pin.studies.equal_slip import equal_slip_study
from rover_pin.studies.params import with_chassis_com_shift
from rover_pin.terramechanics import LIBRARY, wheel_forces

G = 9.81


@pytest.fixture(scope="module")
def study():
    text = shipped_urdf("rover2d").read_text()
    return text, equal_slip_study(text, LIBRARY["paper-table1"], [-0.08, -0.04, 0.0, 0.04, 0.08],
                                  [0.05, 0.4], "rover2d")


def test_loads_are_the_hand_statics_and_dp_carries_each_load(study):
    text, result = study
    soil = LIBRARY["paper-table1"]
    for point in result["points"]:
        rover = rover_from_urdf_bytes(with_chassis_com_shift(text, point["com_x_m"]).encode())
        front, rear = rover.wheels
        x_com = float(rover.com_in_chassis_m()[0])
        weight = rover.total_mass_kg * G
        w_front = weight * (x_com - rear.x_in_chassis_m) / (front.x_in_chassis_m - rear.x_in_chassis_m)
        loads = [w["predictive_normal_N"] for w in point["wheels"]]
        np.testing.assert_allclose(loads, [w_front, weight - w_front], rtol=1e-6)
        for wheel, entry in zip(rover.wheels, point["wheels"]):
            assert entry["slip"] == point["slip"]  # the common slip
            r, b = wheel.radius_m, wheel.width_m

            def excess(z, r=r, b=b, slip=point["slip"], load=entry["predictive_normal_N"]):
                return float(wheel_forces(soil, r, b, z, slip).normal_N) - load

            z = brentq(excess, 1e-9, 0.99 * r, xtol=1e-13)
            dp = float(wheel_forces(soil, r, b, z, point["slip"]).drawbar_pull_N)
            assert entry["predictive_tangential_N"] == pytest.approx(dp, rel=1e-6, abs=1e-6)
        assert point["drawbar_pull_sum_N"] == pytest.approx(sum(w["predictive_tangential_N"] for w in point["wheels"]),
                                                            rel=1e-12)
        assert point["accel_m_s2"] == pytest.approx(point["drawbar_pull_sum_N"] / rover.total_mass_kg, rel=1e-12)


def test_the_sum_is_symmetric_and_its_shape_depends_on_the_slip(study):
    # rover2d is symmetric about its COM: a shift of +d swaps the loads of -d, so the sums agree. On the Table 1
    # soil the sum is convex in the load split at low slip (least at equal loads) and peaks there at high slip.
    _, result = study
    sums = {(p["com_x_m"], p["slip"]): p["drawbar_pull_sum_N"] for p in result["points"]}
    for slip in (0.05, 0.4):
        for d in (0.04, 0.08):
            assert sums[(d, slip)] == pytest.approx(sums[(-d, slip)], rel=1e-6)
    assert sums[(0.0, 0.05)] < sums[(0.04, 0.05)] < sums[(0.08, 0.05)]
    assert sums[(0.0, 0.4)] > sums[(0.04, 0.4)] > sums[(0.08, 0.4)]
    assert result["peak_per_slip"]["0.4"]["com_x_m"] == 0.0
    assert result["peak_per_slip"]["0.4"]["tied_com_x_m"] == [0.0]
    assert result["peak_per_slip"]["0.05"]["at_range_edge"]
    # at low slip the two ends tie by that symmetry: the study names both, not whichever rounding favours
    assert result["peak_per_slip"]["0.05"]["tied_com_x_m"] == [-0.08, 0.08]


def test_study_com_equal_slip_cli(cli, tmp_path):
    out = tmp_path / "com"
    result = cli("study", "com", "rover2d", "--condition", "equal-slip", "--slips", "0.1,0.3", "--values",
                 "-0.05:0.05:3", "--out", out, "--json")
    assert result.status == 0, result.stderr
    study = json.loads(result.stdout)
    assert study["condition"] == "equal-slip" and len(study["points"]) == 6
    assert {"joint", "predictive_tangential_N", "predictive_normal_N", "slip", "observative_normal_N"} <= set(
        study["points"][0]["wheels"][0])
    assert abs(study["com_shift_equal_loads_m"]) < 1e-6
    for suffix in ("png", "svg", "pdf", "csv", "json"):
        assert (out / f"com.{suffix}").stat().st_size > 0
    table = cli("study", "com", "rover2d", "--condition", "equal-slip", "--values", "-0.05:0.05:3", "--out", out)
    assert "sum DP at i = 0.05 [N]" in table.stdout and "equal normal loads at" in table.stdout
    assert "i = 0.05: the sum peaks equally at -0.0500 and +0.0500 m" in table.stdout
    bad = cli("study", "com", "rover2d", "--condition", "equal-slip", "--slips", "0,0.2", "--out", out)
    assert bad.status == 2 and "--slips" in bad.stderr
