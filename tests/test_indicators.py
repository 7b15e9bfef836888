"""Indicators: the optimal split against the closed form, sensitivities against hand derivatives, more axles."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rover_pin.closed_form import optimal_alpha_two_wheel
from rover_pin.indicators import indicators, optimal_split, sensitivities
from rover_pin.model import rover_from_urdf_bytes
from rover_pin.observative import ObservativeProblem, split_weights
from rover_pin.terrain import Slope
from rover_pin.urdf_build import TwoWheelParams
from tests.conftest import URDF_DIR
from tests.test_observative import three_axle_rover


@pytest.mark.parametrize("seed", range(4))
def test_optimal_alpha_matches_the_closed_form(seed):
    rng = np.random.default_rng(seed)
    p = TwoWheelParams(m_b=rng.uniform(10, 60), b_1=rng.uniform(0.2, 0.6), b_2=rng.uniform(0.2, 0.6),
                       h=rng.uniform(0.0, 0.3), I_1=rng.uniform(0.01, 0.1), I_2=rng.uniform(0.01, 0.1))
    slope, accel = rng.uniform(-10, 10), rng.uniform(0.1, 1.0)
    rover = rover_from_urdf_bytes(p.urdf().encode())
    best = optimal_split(ObservativeProblem(rover, Slope(slope)), accel)
    assert best["alpha"] == pytest.approx(optimal_alpha_two_wheel(p, accel, slope), rel=1e-8)


def test_sensitivity_of_the_load_spread_to_acceleration_by_hand(rover2d):
    # N_rear - N_front = 2 [a (H + sum I / r) + ...] / L  =>  d(spread)/da = 2 (H + sum I / r) / L.
    p = TwoWheelParams()
    first_moment = p.m_b * (p.h + p.r) + (p.m_1 + p.m_2) * p.r
    expected = 2 * (first_moment + (p.I_1 + p.I_2) / p.r) / (p.b_1 + p.b_2)
    problem = ObservativeProblem(rover2d)
    result = problem.solve(accel_m_s2=0.5, weights=split_weights(rover2d))
    out = sensitivities(problem, result)
    assert out["d_normal_load_spread_d_accel_kg"] == pytest.approx(expected, rel=1e-6)
    # Moving the COM forward by dx moves m_b g dx / L of load to the front on each side of the spread: 2 m_b g / L.
    assert out["d_normal_load_spread_d_com_shift_N_m"] == pytest.approx(-2 * p.m_b * 9.81 / 0.6, rel=1e-6)


def test_numeric_split_for_three_axles_equalises_the_friction_ratios():
    rover = rover_from_urdf_bytes(three_axle_rover())
    problem = ObservativeProblem(rover)
    best = optimal_split(problem, 0.8)
    equal = problem.solve(accel_m_s2=0.8)
    assert best["max_friction_ratio"] <= max(w.friction_ratio for w in equal.wheels) + 1e-12
    assert sum(best["axle_shares"]) == pytest.approx(1.0)


def test_analyze_indicators_json(cli):
    data = json.loads(cli("analyze", URDF_DIR / "rover2d.urdf", "--accel", "0.5", "--indicators", "--json").stdout)
    ind = data["indicators"]
    assert {"optimal_split", "sensitivities", "tangential_indicator_N", "max_friction_ratio"} <= set(ind)
    assert ind["optimal_split"]["method"].startswith("closed form")
    assert indicators  # the API entry point exists
