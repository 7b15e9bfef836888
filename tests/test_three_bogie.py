"""A three-bogie rover as published (tests.rocker_bogie.three_bogie_urdf): its rear transverse bogie rolls freely in
3-D, so its wheel loads on flat ground are statically determinate, and hand statics of free-body diagrams give them.

Free bodies (vertical forces only: on flat ground at rest the tangential ones vanish; each leg, knuckle and wheel,
3 kg, hangs straight below its leg joint, so its weight lands on its own wheel's contact):

* a side bogie (2 kg at x = 0.2 m) with its two legs, about its pivot (x = 0.1 m, axis y):
  (N_front - 3g)(0.35) + (N_middle - 3g)(-0.15) - 2g (0.1) = 0;
* the rear bogie (2 kg on its axis), about its pivot (axis x, y = 0): (N_left - 3g)(0.42) - (N_right - 3g)(0.42) = 0;
* the whole rover (64 kg): sum N = m g, sum N x = sum m g x_COM, sum N y = sum m g y_COM.

Six equations for six normals, with no lateral forces. The rigid model leaves one more freedom: self-balanced
laterals at the ground, which twist the rear bogie; the equal-stiffness resolution takes them at zero, and then the
normals are those of the hand statics. Before the transverse bogie was passive (it was locked as "not a rocker
axis"), the rear pair was rigid with the body and the normals were another resolution's choice.
"""

from __future__ import annotations

import numpy as np
import pytest

from rover_pin.model import rover_from_urdf_bytes
from rover_pin.observative import ObservativeProblem
from rover_pin.terrain import Plane

G = 9.81


def test_three_bogie_loads_on_flat_ground_follow_hand_statics():
    from tests.rocker_bogie import three_bogie_urdf

    rover = rover_from_urdf_bytes(three_bogie_urdf().encode(), spatial=True)
    assert set(rover.passive_joints) == {"left_bogie_joint", "right_bogie_joint", "rear_bogie_joint"}
    assert rover.transverse_joints == ("rear_bogie_joint",)
    result = ObservativeProblem(rover, Plane(0.0)).solve()
    names = [w.joint.removesuffix("_wheel_joint") for w in result.wheels]
    assert names == ["left_front", "right_front", "left_middle", "right_middle", "left_rear", "right_rear"]
    x = {"left_front": 0.45, "right_front": 0.45, "left_middle": -0.05, "right_middle": -0.05,
         "left_rear": -0.55, "right_rear": -0.55}
    y = {n: (0.42 if n.startswith("left") else -0.42) for n in names}
    # masses and their (x, y) in the base frame: base 40 kg at (0.02, 0); side bogies 2 kg at (0.2, +-0.42); rear
    # bogie 2 kg at (-0.55, 0); each leg assembly 3 kg at its wheel
    masses = [(40.0, 0.02, 0.0), (2.0, 0.2, 0.42), (2.0, 0.2, -0.42), (2.0, -0.55, 0.0)] + \
             [(3.0, x[n], y[n]) for n in names]
    m = sum(mass for mass, _, _ in masses)
    assert m == pytest.approx(rover.total_mass_kg, rel=1e-12)
    A, b = np.zeros((6, 6)), np.zeros(6)
    index = {n: k for k, n in enumerate(names)}
    for row, side in enumerate(("left", "right")):  # side bogie about its pivot
        A[row, index[f"{side}_front"]], A[row, index[f"{side}_middle"]] = 0.35, -0.15
        b[row] = 3 * G * 0.35 - 3 * G * 0.15 + 2 * G * 0.1
    A[2, index["left_rear"]], A[2, index["right_rear"]] = 0.42, -0.42  # rear bogie about x: b = 0
    A[3, :] = 1.0
    b[3] = m * G
    A[4, :] = [x[n] for n in names]
    b[4] = G * sum(mass * mx for mass, mx, _ in masses)
    A[5, :] = [y[n] for n in names]
    b[5] = G * sum(mass * my for mass, _, my in masses)
    hand = np.linalg.solve(A, b)
    normals = np.array([w.normal_N for w in result.wheels])
    np.testing.assert_allclose(normals, hand, rtol=1e-9, atol=1e-9 * m * G)
    # the laterals the resolution chose vanish (those hand statics assume); the rigid model leaves them open: a
    # self-balanced set of laterals at the ground twists the rear bogie and rolls the body, so no normal alone is
    # determined there, and the rover's total is
    assert max(abs(w.lateral_N) for w in result.wheels) < 1e-9 * m * G
    assert not any(w.normal_determinate for w in result.wheels)
