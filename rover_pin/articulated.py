"""Rest poses of an articulated 3-D rover (rockers, bogies, a differential, transverse bogies) with every wheel on
the ground, at many poses at once (issue 39): the batched counterpart of :func:`rover_pin.contact.settle` on the
free-flyer root.

**Unknowns** per pose, as :class:`rover_pin.contact.RestPose` has them: u = (chassis height z [m], roll, pitch [rad],
each passive joint's angle from neutral [rad]), with the chassis origin's (x, y) and yaw given; the chassis rotation
is R = Rz(yaw) Ry(pitch) Rx(roll) and a passive joint moves its coupled followers with it
(:func:`rover_pin.contact.passive_motions`). The wheel centres and axes come from the whole tree's batched forward
kinematics (:class:`rover_pin.tree.TreeKinematics`), the rims' contact points from :class:`rover_pin.poses.
RimContacts`, and each gap's Jacobian d gap_i / du = n_i · J_P,i · dv/du from the batched point Jacobians.

**Newton** puts every wheel on the ground (minimum-norm steps, halved until the residual falls, as
:meth:`rover_pin.poses.RigidPoses.put_on_ground`), or, given a stance per pose, the stance's wheels, the others free
to lift. The pose is a rest pose where it converged (every stance gap within the touch tolerance, the other wheels
clear) and is the energy minimum there: its KKT multipliers, the normal loads lambda of
J_u^T lambda = M g grad_u z_COM, are all >= 0 (:attr:`ArticulatedRest.rests`). :func:`settle_stances` rests a
rover on its stops so. The other poses (a wheel the ground would have to pull down, a joint at its limit, a wheel
over a dip) are left to the per-pose path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contact import beyond_limits
from .errors import InputError
from .poses import HALVINGS, NEWTON_RIM_ITERATIONS, NEWTON_RIM_TOLERANCE, RimContacts, _newton_steps

NEWTON_ITERATIONS = 30
"""Newton's iterations at most (four to eight put the six wheels of a rocker-bogie on gentle bumps)."""


@dataclass(frozen=True)
class ArticulatedRest:
    """Rest poses with every wheel down, or each on its stance (arrays over N poses).

    Attributes:
        q: (N, nq) Pinocchio configurations.
        u: (N, 3 + k) the unknowns (module docstring).
        gaps_m: (N, nw) each wheel's gap [m] there (within the touch tolerance where converged).
        contact_points_m: (N, nw, 3) the rims' contact points [m]; contact_normals: (N, nw, 3) the ground's normals.
        loads_N: (N, nw) the energy minimum's multipliers (normal loads of a frictionless rest) [N].
        rests: (N,) converged with every load >= 0 and no joint past its limits: a rest pose with every wheel (of
            its stance) down, the others clear.
    """

    q: np.ndarray
    u: np.ndarray
    gaps_m: np.ndarray
    contact_points_m: np.ndarray
    contact_normals: np.ndarray
    loads_N: np.ndarray
    rests: np.ndarray


class ArticulatedPoses(RimContacts):
    """A 3-D rover with passive joints on a surface: its rest poses with every wheel down, batched.

    Raises:
        InputError: A root that is not a free flyer at the model's origin, or a joint type the tree does not batch.
    """

    def __init__(self, rover, surface):
        import pinocchio as pin

        from .contact import passive_motions, touch_tolerances_m
        from .tree import TreeKinematics

        model = rover.model
        if model.joints[1].shortname() != "JointModelFreeFlyer" or not model.jointPlacements[1].isIdentity():
            raise InputError("batched rest poses need a free-flyer root at the model's origin (a 3-D rover)")
        self.rover, self.surface, self.model = rover, surface, model
        self.tree = TreeKinematics(model)
        self.motions = passive_motions(rover)  # (nv, k)
        self.moved = np.flatnonzero(np.any(self.motions != 0.0, axis=1))  # the velocities a passive unknown moves
        self._q_of_v = []  # (idx_q, nq) of each moved velocity
        for index in self.moved:
            joint = next(j for j in range(1, model.njoints) if model.joints[j].idx_v == index)
            if model.joints[joint].nq not in (1, 2) or model.joints[joint].nv != 1:
                raise InputError(f"joint {model.names[joint]}: batched rest poses move 1-dof joints only")
            self._q_of_v.append((int(model.joints[joint].idx_q), int(model.joints[joint].nq)))
        self.neutral = np.array(pin.neutral(model))
        self.radii_m = np.array([w.radius_m for w in rover.wheels])
        self.tolerance_m = touch_tolerances_m(rover)
        self.wheel_ids = [w.joint_id for w in rover.wheels]
        data = model.createData()
        pin.computeJointJacobians(model, data, self.neutral)
        # each wheel's spin axis in its own joint frame (its motion subspace's angular part)
        self.wheel_axes_local = np.array([pin.getJointJacobian(model, data, w.joint_id, pin.ReferenceFrame.LOCAL)
                                          [3:, model.joints[w.joint_id].idx_v] for w in rover.wheels])
        self.weight_N = rover.total_mass_kg * float(np.linalg.norm(model.gravity.linear))

    @property
    def unknowns(self) -> int:
        return 3 + self.motions.shape[1]

    def configurations(self, x, y, yaw, u) -> np.ndarray:
        """(N, nq): the chassis at (x, y, u_z) with rotation Rz(yaw) Ry(pitch) Rx(roll), the passive joints (and
        their followers) at their angles from neutral."""
        count = x.size
        q = np.tile(self.neutral, (count, 1))
        q[:, 0], q[:, 1], q[:, 2] = x, y, u[:, 0]
        half = 0.5 * np.stack([u[:, 1], u[:, 2], yaw], axis=-1)
        (cr, cp, cy), (sr, sp, sy) = np.cos(half).T, np.sin(half).T
        q[:, 3] = sr * cp * cy - cr * sp * sy  # x, y, z, w of the quaternion of Rz(yaw) Ry(pitch) Rx(roll)
        q[:, 4] = cr * sp * cy + sr * cp * sy
        q[:, 5] = cr * cp * sy - sr * sp * cy
        q[:, 6] = cr * cp * cy + sr * sp * sy
        angles = u[:, 3:] @ self.motions[self.moved].T  # (N, moved)
        for k, (iq, nq) in enumerate(self._q_of_v):
            if nq == 1:
                q[:, iq] = self.neutral[iq] + angles[:, k]
            else:  # a continuous joint: (cos, sin) of its angle from neutral (1, 0)
                q[:, iq], q[:, iq + 1] = np.cos(angles[:, k]), np.sin(angles[:, k])
        return q

    def velocity_of_unknowns(self, u, yaw) -> np.ndarray:
        """(N, nv, 3 + k) dv/du (:meth:`rover_pin.contact.RestPose.velocity_of_unknowns`, batched): a height rate
        moves the root along world z, (R^T e_z, 0) in its frame; roll and pitch rates turn it by the rpy Jacobian
        in its own frame, (1, 0, 0) and (0, cos roll, -sin roll); a passive rate moves its joint and followers."""
        from .poses import RigidPoses

        count, nv = u.shape[0], self.model.nv
        out = np.zeros((count, nv, self.unknowns))
        R = RigidPoses.rotations(u[:, 1], u[:, 2], yaw)
        out[:, :3, 0] = R[:, 2, :]  # R^T e_z
        out[:, 3, 1] = 1.0
        out[:, 4, 2], out[:, 5, 2] = np.cos(u[:, 1]), -np.sin(u[:, 1])
        out[:, :, 3:] = self.motions
        return out

    def start(self, x, y) -> np.ndarray:
        """(N, 3 + k): level, neutral joints, at the height where the lowest rim meets the ground under the origin
        (:meth:`rover_pin.contact.RestPose.start`)."""
        count = x.size
        R, p = self.tree.forward(self.neutral[None])
        lowest = float(np.max(self.radii_m - p[0, self.wheel_ids, 2]))
        u = np.zeros((count, self.unknowns))
        u[:, 0] = self.surface.heights(x, y) + lowest
        return u

    def _wheels(self, q):
        R, p = self.tree.forward(q)
        centers = p[:, self.wheel_ids]
        axes = np.einsum("nwij,wj->nwi", R[:, self.wheel_ids], self.wheel_axes_local)
        return R, p, centers, axes

    def gaps(self, x, y, yaw, u, normals=None, tolerance: float = 1e-13, iterations: int = 30,
             unsettled_nan: bool = False):
        """(gaps (N, nw) [m], contact points (N, nw, 3), normals (N, nw, 3), q, R, p) at u."""
        q = self.configurations(x, y, yaw, u)
        R, p, centers, axes = self._wheels(q)
        points, normals, gaps = self._rim(centers, axes, normals, iterations, None, tolerance, unsettled_nan)
        return gaps, points, normals, q, R, p

    def jacobian(self, R, p, points, normals, dv_du) -> np.ndarray:
        """(N, nw, 3 + k) d gaps / du: n_i · J_P,i dv/du, the rim point moving with its wheel (it is the rim's lowest
        point along the normal: its sliding along the rim changes the gap at second order only)."""
        along_normal = np.empty(points.shape[:2] + (dv_du.shape[1],))  # (N, nw, nv): n_i · J_P,i
        for i, joint in enumerate(self.wheel_ids):
            linear = self.tree.jacobian(R, p, joint, points[:, i])[:, :3]  # (N, 3, nv)
            along_normal[:, i] = np.einsum("nc,ncv->nv", normals[:, i], linear)
        return along_normal @ dv_du  # for every wheel at once (a three-operand einsum per wheel: 16 times longer)

    def rest(self, x, y, yaw, u=None, normals=None, stance=None) -> ArticulatedRest:
        """Every wheel put on the ground at chassis origins (x, y) [m] and yaws [rad] (arrays of N), from ``u``
        (default :meth:`start`) and the contact normals of a nearby pose (default those below the wheels); or, with
        ``stance`` (N, nw) bool, the wheels of each pose's stance, the others free to lift (``rests`` then also asks
        them to be clear of the ground)."""
        x, y, yaw = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw))
        u = self.start(x, y) if u is None else np.array(u, dtype=float)
        mask = np.ones((x.size, len(self.wheel_ids)), bool) if stance is None else np.asarray(stance, bool)
        gaps, points, normals, q, R, p = self.gaps(x, y, yaw, u, normals, NEWTON_RIM_TOLERANCE,
                                                   NEWTON_RIM_ITERATIONS)
        residual = np.where(mask, gaps, 0.0)
        active = np.isfinite(gaps).all(axis=1)
        for _ in range(NEWTON_ITERATIONS):
            active &= np.max(np.abs(residual), axis=1) >= 1e-13
            if not active.any():
                break
            idx = np.flatnonzero(active)
            jac = self.jacobian(R[idx], p[idx], points[idx], normals[idx], self.velocity_of_unknowns(u[idx], yaw[idx]))
            step = _newton_steps(np.where(mask[idx, :, None], jac, 0.0), residual[idx])
            norm = np.linalg.norm(residual[idx], axis=1)
            improved = np.zeros(idx.size, bool)
            for _halving in range(HALVINGS):
                pending = np.flatnonzero(~improved)
                rows = idx[pending]
                trial_u = u[rows] + step[pending]
                trial = self.gaps(x[rows], y[rows], yaw[rows], trial_u, normals[rows], NEWTON_RIM_TOLERANCE,
                                  NEWTON_RIM_ITERATIONS)
                trial_residual = np.where(mask[rows], trial[0], 0.0)
                better = np.linalg.norm(trial_residual, axis=1) < norm[pending]
                chosen = rows[better]
                u[chosen] = trial_u[better]
                residual[chosen], points[chosen], normals[chosen] = (trial_residual[better], trial[1][better],
                                                                     trial[2][better])
                q[chosen], R[chosen], p[chosen] = trial[3][better], trial[4][better], trial[5][better]
                improved[pending[better]] = True
                if improved.all():
                    break
                step[pending[~better]] *= 0.5
            active[idx[~improved]] = False
        gaps, points, normals, q, R, p = self.gaps(x, y, yaw, u, normals, NEWTON_RIM_TOLERANCE, unsettled_nan=True)
        converged = np.all(np.where(mask, np.abs(gaps) <= self.tolerance_m, gaps >= -self.tolerance_m), axis=1)
        loads = np.full(gaps.shape, np.nan)
        ok = np.flatnonzero(converged)
        if ok.size:
            dv_du = self.velocity_of_unknowns(u[ok], yaw[ok])
            jac = self.jacobian(R[ok], p[ok], points[ok], normals[ok], dv_du)  # (n, nw, nu)
            jac = np.where(mask[ok, :, None], jac, 0.0)  # a lifted wheel carries nothing
            gradient = np.einsum("nv,nvu->nu", self.tree.com_jacobian(R[ok], p[ok])[:, 2], dv_du) * self.weight_N
            loads[ok] = np.einsum("nwu,nu->nw", np.linalg.pinv(np.transpose(jac, (0, 2, 1))), gradient)
        rests = converged & np.all(np.nan_to_num(loads, nan=-1.0) >= -1e-9 * self.weight_N, axis=1)
        rests &= ~beyond_limits(self.rover, q)  # a joint past its stop: the per-pose path refuses it
        return ArticulatedRest(q, u, gaps, points, normals, loads, rests)


def settle_stances(rover, surface, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0,
                   start=None) -> tuple[np.ndarray, np.ndarray]:
    """(q, gaps [m] per wheel): a 3-D rover's rest pose on as many wheels as it has unknowns (chassis height, roll,
    pitch and the passive joints), the others lifted, where its wheels cannot all touch (a joint held on its stop):
    every such stance put on the ground by Newton on its gaps from ``start`` (:class:`rover_pin.contact.RestPose`'s
    unknowns; default the level start), kept where the lifted wheels are clear of the ground, no joint is beyond its
    limits and the energy minimum's loads are >= 0 (its KKT conditions); the lowest COM wins. All the stances are
    solved at once by :meth:`ArticulatedPoses.rest` (a stance per row) on a vectorised surface, else one by one
    (:func:`rover_pin.contact.settle_stances_pose_by_pose`). Unlike the energy's SLSQP
    (:func:`rover_pin.contact.settle_unilateral`), the poses tried stay near the start (a whole rover's energy is
    lowest upside down).

    Raises:
        TerrainContactError: No stance carries the rover here.
        TerrainError: The rest puts a wheel off the map or on its holes.
    """
    from itertools import combinations

    from .contact import check_wheels_on_terrain, settle_stances_pose_by_pose
    from .errors import TerrainContactError
    from .poses import vectorised

    if not vectorised(surface):
        return settle_stances_pose_by_pose(rover, surface, x_m, y_m, yaw_rad, start)
    try:
        poses = ArticulatedPoses(rover, surface)
    except InputError:
        return settle_stances_pose_by_pose(rover, surface, x_m, y_m, yaw_rad, start)
    surface.check_inside(x_m, y_m, "the chassis")
    nw = len(rover.wheels)
    stances = list(combinations(range(nw), min(poses.unknowns, nw)))
    mask = np.zeros((len(stances), nw), bool)
    for row, stance in enumerate(stances):
        mask[row, list(stance)] = True
    x, y, yaw = (np.full(len(stances), value) for value in (x_m, y_m, yaw_rad))
    u = np.tile(poses.start(x[:1], y[:1])[0] if start is None else np.asarray(start, dtype=float), (len(stances), 1))
    rest = poses.rest(x, y, yaw, u=u, stance=mask)
    if not rest.rests.any():
        raise TerrainContactError({}, "no stance of the rover's wheels carries it here with the others above the "
                                  "ground; move the rover")
    R, p = poses.tree.forward(rest.q)
    heights = np.where(rest.rests, poses.tree.com(R, p)[:, 2], np.inf)
    best = int(np.argmin(heights))
    check_wheels_on_terrain(rover, surface, p[best, poses.wheel_ids], rest.contact_points_m[best])
    return rest.q[best], rest.gaps_m[best]
