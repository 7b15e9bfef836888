"""External loads on a rover: a force on a link at a point (a drawbar, a towed load, a payload's push).

Frames and signs: ``point_in_link_m`` is in the link's URDF frame [m]; ``force_in_world_N`` is in the world frame
[N] and keeps its direction as the rover moves (a drawbar pulls horizontally, whatever the pitch). The planar models
use its x and z components; its y component does no work in the sagittal plane and is ignored there.

Its generalized force is ``J_P^T f``, with J_P the Jacobian of the point's world velocity:
``J_P = J_lin - [p - o]_x J_ang`` from the parent joint's world-aligned Jacobian (origin o at the joint), because a
point at p on a body turning at omega moves at v_o + omega x (p - o).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import OptionError


@dataclass(frozen=True)
class ExternalForce:
    """A constant world-frame force on a link at a point.

    Attributes:
        link: URDF link name.
        point_in_link_m: Point of application in the link frame (3,) [m].
        force_in_world_N: The force (3,) [N], world frame.
    """

    link: str
    point_in_link_m: tuple
    force_in_world_N: tuple

    def to_dict(self) -> dict:
        return {"link": self.link, "point_in_link_m": list(self.point_in_link_m),
                "force_in_world_N": list(self.force_in_world_N)}


def _frame_id(rover, link: str) -> int:
    import pinocchio as pin

    if not rover.model.existFrame(link, pin.FrameType.BODY):
        links = [f.name for f in rover.model.frames if f.type == pin.FrameType.BODY]
        raise OptionError("external_forces", link, f"no link of that name; links are {', '.join(links[:10])}")
    return rover.model.getFrameId(link, pin.FrameType.BODY)


def point_in_world_m(rover, data, force: ExternalForce) -> np.ndarray:
    """The point of application in the world frame [m]; ``data`` has forward kinematics at the configuration."""
    import pinocchio as pin

    frame_id = _frame_id(rover, force.link)
    pin.updateFramePlacement(rover.model, data, frame_id)
    return data.oMf[frame_id].act(np.asarray(force.point_in_link_m, dtype=float))


def generalized_forces(rover, q, forces) -> np.ndarray:
    """Sum of J_P^T f over the forces at configuration q (nv) [N, N·m]."""
    import pinocchio as pin

    model, data = rover.model, rover.new_data()
    total = np.zeros(model.nv)
    if not forces:
        return total
    pin.computeJointJacobians(model, data, q)
    for force in forces:
        f = np.asarray(force.force_in_world_N, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise OptionError("external_forces", force.force_in_world_N, "a force needs 3 finite components [N]")
        joint = model.frames[_frame_id(rover, force.link)].parentJoint
        p = point_in_world_m(rover, data, force)
        jac = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        lever = p - data.oMi[joint].translation
        linear = jac[:3] - np.cross(lever, jac[3:].T).T  # J_lin - [lever]_x J_ang
        total += linear.T @ f
    return total


def drawbar_force(rover, pull_N: float, height_above_ground_m: float | None = None, q=None,
                  terrain=None) -> ExternalForce:
    """A horizontal drawbar pulling the chassis back (toward world -x) with ``pull_N`` [N].

    By default it acts at the chassis frame's origin, as in the predictive simulation. With
    ``height_above_ground_m`` [m] it acts at that height above the terrain, vertically below or above the chassis
    origin at configuration ``q`` on ``terrain`` (a :class:`~rover_pin.terrain.Surface`).
    """
    import pinocchio as pin

    from .limits import check_force

    force = (-check_force("drawbar_N", pull_N), 0.0, 0.0)
    if height_above_ground_m is None:
        return ExternalForce(rover.chassis_link, (0.0, 0.0, 0.0), force)
    if q is None or terrain is None:
        raise OptionError("drawbar_height_m", height_above_ground_m, "needs the configuration and the terrain")
    if not (np.isfinite(height_above_ground_m) and height_above_ground_m >= 0.0):
        raise OptionError("drawbar_height_m", height_above_ground_m, "must be a height >= 0 above the ground [m]")
    data = rover.new_data()
    pin.forwardKinematics(rover.model, data, q)
    chassis = data.oMi[rover.chassis_joint_id]
    x, y = float(chassis.translation[0]), float(chassis.translation[1])
    point = np.array([x, y, float(terrain.height(x, y)) + float(height_above_ground_m)])
    return ExternalForce(rover.chassis_link, tuple(float(c) for c in chassis.actInv(point)), force)


