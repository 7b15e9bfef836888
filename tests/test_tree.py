"""Batched kinematics of the whole tree (rover_pin.tree) against Pinocchio's, at seeded configurations of every
shipped rover and of test rovers written as others publish them: forwardKinematics, computeJointJacobians
(LOCAL_WORLD_ALIGNED), centerOfMass and jacobianCenterOfMass, to 1e-12 (m, rad, m per unit velocity)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rover_pin.model import load_rover, rover_from_urdf_bytes
from rover_pin.tree import TreeKinematics
from tests.conftest import URDF_DIR

SEED = 20261224


def _rovers():
    from tests.rocker_bogie import oblique_joints_urdf, rocker_bogie_urdf, steered_four_wheeler_urdf, three_bogie_urdf

    free = ["left_front_steer_joint", "right_rear_deploy_joint"]
    return {
        "juno": lambda: load_rover(URDF_DIR / "juno.urdf", spatial=True),
        "juno_b": lambda: load_rover(URDF_DIR / "juno_b.urdf", spatial=True),
        "rocker_bogie": lambda: load_rover(URDF_DIR / "rocker_bogie.urdf", spatial=True),
        "rocker_bogie_cad_y": lambda: rover_from_urdf_bytes(
            rocker_bogie_urdf(forward="+y", differential=False).encode(), spatial=True, forward="+y"),
        "steered_held": lambda: rover_from_urdf_bytes(steered_four_wheeler_urdf().encode(), spatial=True,
                                                      steer={"fl_steer_joint": 0.2, "fr_steer_joint": 0.15}),
        "three_bogie": lambda: rover_from_urdf_bytes(three_bogie_urdf().encode(), spatial=True),
        "three_bogie_freed": lambda: rover_from_urdf_bytes(three_bogie_urdf().encode(), spatial=True,
                                                           free_joints=free),
        # every joint movable, as Pinocchio reads the file (a rover would hold the mast and the arm)
        "oblique_joints_model": lambda: _Model(pin.buildModelFromXML(oblique_joints_urdf(), pin.JointModelFreeFlyer())),
    }


class _Model:
    """A bare Pinocchio model, with the continuous joints standing in for wheels."""

    def __init__(self, model):
        self.model = model
        self.wheels = [type("W", (), {"joint_id": j})() for j in range(1, model.njoints)]

    def new_data(self):
        return self.model.createData()


def _configurations(model, rng, count: int) -> np.ndarray:
    qs = np.tile(pin.neutral(model), (count, 1))
    for j in range(1, model.njoints):
        joint = model.joints[j]
        iq = joint.idx_q
        if joint.shortname() == "JointModelFreeFlyer":
            qs[:, iq:iq + 3] = rng.uniform(-50.0, 50.0, (count, 3))
            quaternion = rng.normal(size=(count, 4))
            qs[:, iq + 3:iq + 7] = quaternion / np.linalg.norm(quaternion, axis=1, keepdims=True)
        elif joint.nq == 2:
            angle = rng.uniform(-np.pi, np.pi, count)
            qs[:, iq], qs[:, iq + 1] = np.cos(angle), np.sin(angle)
        else:
            qs[:, iq] = rng.uniform(-1.2, 1.2, count)
    return qs


@pytest.mark.parametrize("name", list(_rovers()))
def test_batched_kinematics_equal_pinocchio(name):
    rover = _rovers()[name]()
    model, data = rover.model, rover.new_data()
    kinds = {model.joints[j].shortname() for j in range(1, model.njoints)}
    if name == "oblique_joints_model":
        assert {"JointModelPrismaticUnaligned", "JointModelRevoluteUnaligned"} <= kinds
    tree = TreeKinematics(model)
    qs = _configurations(model, np.random.default_rng(SEED), 9)
    R, p = tree.forward(qs)
    com, com_jacobian = tree.com(R, p), tree.com_jacobian(R, p)
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for n, q in enumerate(qs):
        pin.computeJointJacobians(model, data, q)  # forward kinematics too
        for j in range(1, model.njoints):
            np.testing.assert_allclose(R[n, j], data.oMi[j].rotation, rtol=0, atol=1e-12)
            np.testing.assert_allclose(p[n, j], data.oMi[j].translation, rtol=0, atol=1e-12 * 50)
        for wheel in rover.wheels:
            np.testing.assert_allclose(tree.jacobian(R[n:n + 1], p[n:n + 1], wheel.joint_id)[0],
                                       pin.getJointJacobian(model, data, wheel.joint_id, frame), rtol=0, atol=1e-12)
            point = data.oMi[wheel.joint_id].translation + np.array([0.03, -0.02, -0.1])  # a point on the wheel
            shifted = pin.getJointJacobian(model, data, wheel.joint_id, frame).copy()
            shifted[:3] -= pin.skew(point - data.oMi[wheel.joint_id].translation) @ shifted[3:]
            np.testing.assert_allclose(tree.jacobian(R[n:n + 1], p[n:n + 1], wheel.joint_id, point[None])[0],
                                       shifted, rtol=0, atol=1e-12)
        np.testing.assert_allclose(com[n], pin.centerOfMass(model, data, q), rtol=0, atol=1e-12 * 50)
        np.testing.assert_allclose(com_jacobian[n], pin.jacobianCenterOfMass(model, data, q), rtol=0, atol=1e-12)


def test_a_joint_type_not_batched_is_named():
    from rover_pin.errors import InputError

    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(InputError, match="JointModelSpherical is not batched"):
        TreeKinematics(model)


@pytest.mark.parametrize("name", ["rocker_bogie", "rocker_bogie_cad_y", "three_bogie"])
def test_the_articulated_maps_terms_are_pinocchios(name):
    """The terms an articulated map solves with (maps.reactions.ArticulatedReactions._articulated_terms: Pinocchio's
    mass matrix, the rest from the batched tree, gravity's generalized force as -m J_com^T g) against Pinocchio's
    own calls per pose (crba, computeGeneralizedGravity, jacobianCenterOfMass, computeJointJacobians), to 1e-12 of
    each term's scale (m g for gravity)."""
    from rover_pin.maps.reactions import ArticulatedReactions
    from rover_pin.terrain import Plane

    rover = _rovers()[name]()
    qs = _configurations(rover.model, np.random.default_rng(SEED), 7)
    reactions = ArticulatedReactions(rover, Plane(0.0))
    reference = reactions._pinocchio_terms(qs)  # the rigid path's, Pinocchio's calls only
    terms = reactions._articulated_terms(qs)
    names = ("mass", "gravity", "com_jacobian", "com", "chassis_rotation", "wheel_jacobians", "wheel_centres")
    for label, got, want in zip(names, terms, reference, strict=True):
        scale = rover.total_mass_kg * 9.81 if label == "gravity" else max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale, err_msg=label)
