"""Forward kinematics of a rover's whole kinematic tree, batched over poses (numpy over the pose axis): the map's
fast path for articulated rovers (issue 39). Pinocchio stays the reference and the per-pose path; the tests check
this module against it (``forwardKinematics``, ``computeJointJacobians``, ``centerOfMass``,
``jacobianCenterOfMass``) at seeded configurations.

**Conventions** (Pinocchio's, stated once). The world frame is the model's; a joint's placement ``oMi`` is (R, p):
its frame's rotation and origin in the world. Joint j's frame is its parent's times the joint's fixed placement
``jointPlacements[j]`` times the joint's motion. Velocities are Pinocchio's: a free flyer's v is the root frame's
twist in its own frame (linear, then angular); a revolute joint's is its angle rate about its axis (in its own
frame, which the rotation leaves unchanged), a prismatic joint's its rate along its axis. A Jacobian here is
LOCAL_WORLD_ALIGNED: the world-frame linear velocity of a point attached to the joint's frame (by default its
origin) and the frame's world-frame angular velocity, per unit of each velocity coordinate: (N, 6, nv).
"""

from __future__ import annotations

import numpy as np

from .errors import InputError

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _kind(joint) -> tuple[str, np.ndarray | None]:
    """("free", None), ("revolute", axis), ("continuous", axis) (q = cos, sin) or ("prismatic", axis) of a Pinocchio
    joint model, the axis in the joint's frame.

    Raises:
        InputError: A joint type this module does not batch (the per-pose path handles every type).
    """
    name = joint.shortname()
    if name == "JointModelFreeFlyer":
        return "free", None
    for prefix, kind in (("JointModelRUB", "continuous"), ("JointModelR", "revolute"), ("JointModelP", "prismatic")):
        if name.startswith(prefix) and len(name) == len(prefix) + 1 and name[-1] in _AXES:
            return kind, _AXES[name[-1]]
    unaligned = {"JointModelRevoluteUnaligned": "revolute", "JointModelRevoluteUnboundedUnaligned": "continuous",
                 "JointModelPrismaticUnaligned": "prismatic"}
    if name in unaligned:
        return unaligned[name], None  # the axis from the joint's motion subspace (TreeKinematics)
    raise InputError(f"joint type {name} is not batched by rover_pin.tree (free flyer, revolute, continuous and "
                     "prismatic joints are)")


def _rotations(axis: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations about a unit ``axis`` by angles of cosine ``cos`` and sine ``sin`` (Rodrigues)."""
    x, y, z = axis
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    outer = np.outer(axis, axis)
    return (cos[:, None, None] * np.eye(3) + sin[:, None, None] * skew
            + (1.0 - cos)[:, None, None] * outer)


def _quaternion_rotations(quaternion: np.ndarray) -> np.ndarray:
    """(N, 3, 3) from unit quaternions (N, 4) in Pinocchio's order (x, y, z, w)."""
    x, y, z, w = (quaternion[:, k] for k in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1)], axis=-2)


class TreeKinematics:
    """A Pinocchio model's tree, for batched kinematics (module docstring).

    Raises:
        InputError: A joint type it does not batch.
    """

    def __init__(self, model):
        self.model = model
        self.nq, self.nv, self.njoints = model.nq, model.nv, model.njoints
        self.parents = [int(model.parents[j]) for j in range(model.njoints)]
        self.kinds, self.axes = [None], [None]
        self.placement_rotations = [np.eye(3)]
        self.placement_translations = [np.zeros(3)]
        self.idx_q, self.idx_v, self.joint_nv = [0], [0], [0]
        import pinocchio as pin

        data = model.createData()
        pin.computeJointJacobians(model, data, pin.neutral(model))
        for j in range(1, model.njoints):
            kind, axis = _kind(model.joints[j])
            if axis is None and kind != "free":  # an unaligned joint: its motion subspace, in its own frame
                motion = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL)[:, model.joints[j].idx_v]
                axis = np.array(motion[:3] if kind == "prismatic" else motion[3:])
            self.kinds.append(kind)
            self.axes.append(axis)
            self.placement_rotations.append(np.array(model.jointPlacements[j].rotation))
            self.placement_translations.append(np.array(model.jointPlacements[j].translation))
            self.idx_q.append(int(model.joints[j].idx_q))
            self.idx_v.append(int(model.joints[j].idx_v))
            self.joint_nv.append(int(model.joints[j].nv))
        self.masses = np.array([float(model.inertias[j].mass) for j in range(model.njoints)])
        self.levers = np.array([np.array(model.inertias[j].lever) for j in range(model.njoints)])
        self.total_mass = float(self.masses[1:].sum())
        self.supports = [self._support(j) for j in range(model.njoints)]
        subtrees = [[] for _ in range(model.njoints)]
        for k in range(1, model.njoints):
            for j in self.supports[k]:
                subtrees[j].append(k)
        self.subtrees = subtrees

    def _support(self, j: int) -> list[int]:
        """Joint j and its ancestors but the universe, root first."""
        chain = []
        while j > 0:
            chain.append(j)
            j = self.parents[j]
        return chain[::-1]

    def forward(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R (N, njoints, 3, 3), p (N, njoints, 3)): every joint frame's placement in the world at
        configurations q (N, nq); index 0 is the world's."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        count = q.shape[0]
        R = np.empty((count, self.njoints, 3, 3))
        p = np.empty((count, self.njoints, 3))
        R[:, 0], p[:, 0] = np.eye(3), 0.0
        for j in range(1, self.njoints):
            parent, kind, axis, iq = self.parents[j], self.kinds[j], self.axes[j], self.idx_q[j]
            # the fixed placement after the parent: R_parent R0, p_parent + R_parent p0
            R_fixed = R[:, parent] @ self.placement_rotations[j]
            p_fixed = p[:, parent] + R[:, parent] @ self.placement_translations[j]
            if kind == "free":
                R[:, j] = R_fixed @ _quaternion_rotations(q[:, iq + 3:iq + 7])
                p[:, j] = p_fixed + np.einsum("nij,nj->ni", R_fixed, q[:, iq:iq + 3])
            elif kind == "revolute":
                R[:, j] = R_fixed @ _rotations(axis, np.cos(q[:, iq]), np.sin(q[:, iq]))
                p[:, j] = p_fixed
            elif kind == "continuous":
                R[:, j] = R_fixed @ _rotations(axis, q[:, iq], q[:, iq + 1])
                p[:, j] = p_fixed
            else:  # prismatic
                R[:, j] = R_fixed
                p[:, j] = p_fixed + q[:, iq, None] * (R_fixed @ axis)
        return R, p

    def _columns(self, R, p, j: int, point: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
        """(velocity indices, linear (N, 3, k), angular (N, 3, k)) of joint j's velocity coordinates on a point
        (N, 3) moved by it."""
        kind, iv = self.kinds[j], self.idx_v[j]
        lever = point - p[:, j]
        if kind == "free":
            linear = np.concatenate([R[:, j], cross3(np.transpose(R[:, j], (0, 2, 1)), lever[:, None, :])
                                     .transpose(0, 2, 1)], axis=2)
            angular = np.concatenate([np.zeros_like(R[:, j]), R[:, j]], axis=2)
            return list(range(iv, iv + 6)), linear, angular
        direction = R[:, j] @ self.axes[j]  # the axis in the world
        if kind == "prismatic":
            return [iv], direction[:, :, None], np.zeros_like(direction)[:, :, None]
        return [iv], cross3(direction, lever)[:, :, None], direction[:, :, None]

    def jacobian(self, R, p, joint: int, point=None) -> np.ndarray:
        """(N, 6, nv): the LOCAL_WORLD_ALIGNED Jacobian of ``joint``'s frame (module docstring) at ``point`` (N, 3)
        (default the joint's origin), from :meth:`forward`'s placements."""
        point = p[:, joint] if point is None else np.asarray(point, dtype=float)
        out = np.zeros((point.shape[0], 6, self.nv))
        for j in self.supports[joint]:
            columns, linear, angular = self._columns(R, p, j, point)
            out[:, :3, columns] = linear
            out[:, 3:, columns] = angular
        return out

    def com(self, R, p) -> np.ndarray:
        """(N, 3) the centre of mass in the world [m]."""
        centres = p[:, 1:] + np.einsum("njab,jb->nja", R[:, 1:], self.levers[1:])
        return np.einsum("j,nja->na", self.masses[1:], centres) / self.total_mass

    def com_jacobian(self, R, p) -> np.ndarray:
        """(N, 3, nv) d COM / d v: each joint's velocity moves its subtree's COM (its mass share)."""
        count = R.shape[0]
        centres = p + np.einsum("njab,jb->nja", R, self.levers)
        out = np.zeros((count, 3, self.nv))
        for j in range(1, self.njoints):
            members = self.subtrees[j]
            mass = float(self.masses[members].sum())
            if mass == 0.0:
                continue
            centre = np.einsum("j,nja->na", self.masses[members], centres[:, members]) / mass
            columns, linear, _ = self._columns(R, p, j, centre)
            out[:, :, columns] += (mass / self.total_mass) * linear
        return out


def cross3(a, b) -> np.ndarray:
    """a x b over the last axis (3), broadcast: np.cross's own axis handling costs more than the products for the
    small batches of a Newton step."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out
