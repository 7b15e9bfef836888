"""Batched observative reactions of a rigid rover at rest at many poses (:class:`RestingReactions`): the map's fast
path, the same KKT system and resolution as :class:`rover_pin.observative.ObservativeProblem`."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from .fields import PoseIndicators, _empty


class RestingReactions:
    """The observative reactions of a rigid rover at rest at many poses at once (see the module docstring)."""

    exact_kkt = False
    """Solve each pose's KKT system on the null space of its constraint rows (:func:`_null_space_solutions`, one
    SVD of the rows) instead of through the Delassus matrix (whose condition number is the square of the rows'):
    where the contacts nearly allow a motion (six wheels on bumps nearly share a centre of rotation: a singular
    value of 1e-5 of the rows), the Delassus route cannot tell whether they do."""

    def __init__(self, rover, surface, weights=None, stiffness=None, poses=None):
        from ..observative import coupling_rows, split_weights
        from ..poses import RigidPoses

        self.rover, self.surface = rover, surface
        self.poses = RigidPoses(rover, surface) if poses is None else poses
        nw = len(rover.wheels)
        self.weights = split_weights(rover) if weights is None else np.asarray(weights, dtype=float)
        self.stiffness = np.ones(nw) if stiffness is None else np.asarray(stiffness, dtype=float)
        self.couplings = coupling_rows(rover)
        self.selection = rover.drive_selection  # (nv, nw): an undriven wheel's column is zero

    def _pinocchio_terms(self, q):
        """Per pose, from Pinocchio at each configuration q (N, nq): M (N, nv, nv), gravity's generalized force
        g (N, nv), Jcom (N, 3, nv), COM (N, 3), chassis rotation (N, 3, 3), wheel joint Jacobians (N, nw, 6, nv)
        (LOCAL_WORLD_ALIGNED), wheel centres (N, nw, 3). The reference of :meth:`_rigid_terms`, and the route of a
        rover whose root is not a free flyer at the origin."""
        import pinocchio as pin

        rover, model = self.rover, self.rover.model
        data = rover.new_data()
        count, nv, nw = len(q), model.nv, len(rover.wheels)
        mass, gravity = np.empty((count, nv, nv)), np.empty((count, nv))
        jcom, com, rotation = np.empty((count, 3, nv)), np.empty((count, 3)), np.empty((count, 3, 3))
        jac, centers = np.empty((count, nw, 6, nv)), np.empty((count, nw, 3))
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for k in range(count):
            mass[k] = pin.crba(model, data, q[k])  # its upper triangle (crba leaves the lower one unset)
            gravity[k] = pin.computeGeneralizedGravity(model, data, q[k])
            jcom[k] = pin.jacobianCenterOfMass(model, data, q[k])
            com[k] = data.com[0]
            pin.computeJointJacobians(model, data, q[k])
            rotation[k] = data.oMi[rover.chassis_joint_id].rotation
            for i, wheel in enumerate(rover.wheels):
                jac[k, i] = pin.getJointJacobian(model, data, wheel.joint_id, frame)
                centers[k, i] = data.oMi[wheel.joint_id].translation
        upper = np.triu(np.ones((nv, nv), bool))
        mass = np.where(upper, mass, np.transpose(mass, (0, 2, 1)))
        return mass, gravity, jcom, com, rotation, jac, centers

    @functools.cached_property
    def _reference(self):
        """The terms of :meth:`_pinocchio_terms` with the root at the world origin, unrotated (so the world frame is
        the root's), or None where the root is not a free flyer placed at its parent's origin."""
        model = self.rover.model
        if model.joints[1].shortname() != "JointModelFreeFlyer" or not model.jointPlacements[1].isIdentity():
            return None
        from ..contact import root_configuration

        terms = self._pinocchio_terms(root_configuration(self.rover, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[None])
        frozen = tuple(t[0] for t in terms)
        for t in frozen:
            t.setflags(write=False)
        return frozen

    def _rigid_terms(self, x, y, z, roll, pitch, yaw):
        """The terms of :meth:`_pinocchio_terms` at root poses (x, y, z) [m], R = Rz(yaw) Ry(pitch) Rx(roll) (M
        (nv, nv), shared by all of them), from
        the reference pose's, without a Pinocchio call per pose: with the root a free flyer, whose velocity
        Pinocchio expresses in the root frame, and every other joint at its neutral position, nothing in the root
        frame depends on the root pose. So M = M0; a point p0 of the rover (COM, wheel centre) is o + R p0; the
        COM Jacobian, whose rows are world directions, is R Jcom0; a LOCAL_WORLD_ALIGNED joint Jacobian is
        diag(R, R) J0; gravity's generalized force is g = dV/dq = -m Jcom^T g_world, V = -m g_world · COM; the
        chassis rotation is R Rc0. None where :attr:`_reference` is (another root)."""
        if self._reference is None:
            return None
        mass0, _, jcom0, com0, rotation0, jac0, centers0 = self._reference
        count = x.size
        rotation = self.poses.rotations(roll, pitch, yaw)
        origin = np.stack([x, y, z], axis=-1)
        jcom = rotation @ jcom0
        g_world = np.asarray(self.rover.model.gravity.linear, dtype=float)
        gravity = -self.rover.total_mass_kg * np.einsum("nkv,k->nv", jcom, g_world)
        jac = np.empty((count,) + jac0.shape)
        jac[:, :, :3] = np.einsum("nij,wjv->nwiv", rotation, jac0[:, :3])
        jac[:, :, 3:] = np.einsum("nij,wjv->nwiv", rotation, jac0[:, 3:])
        centers = origin[:, None, :] + np.einsum("nij,wj->nwi", rotation, centers0)
        return (mass0, gravity, jcom, origin + rotation @ com0, rotation @ rotation0, jac, centers)

    def solve(self, x, y, yaw, accel_m_s2: float = 0.0, traction: str = "best") -> PoseIndicators:
        """The indicators at chassis origins (x, y) [m] and headings yaw [rad] (arrays (N,)); with ``traction``
        "best", also each placed pose's min_required_friction (:mod:`rover_pin.traction`)."""
        from ..observative import NORMAL_TOLERANCE

        x, y, yaw = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw))
        count, nw = x.size, len(self.rover.wheels)
        rest = self.poses.rest(x, y, yaw)
        reason = np.where(rest.stands, 0, np.where(rest.tips, 4, np.where(rest.two_contacts, 6, 3)))
        if getattr(self.surface, "holes", None) is not None and self.surface.holes.any():
            standing = np.flatnonzero(rest.stands)
            points = rest.contact_points_m[standing]
            on_holes = self.surface.near_holes(points[..., 0], points[..., 1]).any(axis=1)
            reason[standing[on_holes]] = 2  # as analyze refuses them
        out = _empty(count, nw, reason)
        idx = np.flatnonzero(reason == 0)
        if not idx.size:
            return out
        terms = self._rigid_terms(x[idx], y[idx], rest.z_m[idx], rest.roll_rad[idx], rest.pitch_rad[idx], yaw[idx])
        if terms is None:
            terms = self._pinocchio_terms(self.poses.configurations(x[idx], y[idx], yaw[idx], _subset(rest, idx)))
        stance = rest.stance[idx].copy()
        geometry = self._geometry(terms, rest.contact_normals[idx])
        weight_N = self.rover.total_mass_kg * 9.81
        pending = np.arange(idx.size)
        solution = {}
        while pending.size:
            solved = self._solve_stance(terms, geometry, stance, pending, accel_m_s2)
            normals = solved["normal_N"]
            pulled = stance[pending] & (normals < -NORMAL_TOLERANCE * weight_N)
            lift = pulled.any(axis=1) & (stance[pending].sum(axis=1) > 3)
            for key, value in solved.items():
                solution.setdefault(key, np.full((idx.size,) + value.shape[1:], np.nan))[pending[~lift]] = value[~lift]
            worst = np.argmin(np.where(stance[pending], normals, np.inf), axis=1)
            stance[pending[lift], worst[lift]] = False
            pending = pending[lift]
        out = self._indicators(out, idx, stance, solution, geometry, weight_N)
        if traction == "best":
            self._best_torques(out, idx, rest.stance[idx], solution, terms, geometry, weight_N)
            self._rest_stance_margins(out, idx, rest.stance[idx], solution, geometry)
        return out

    def _rest_stance_margins(self, out, idx, stance, solution, geometry) -> None:
        """Under the best torques, the margins of the rest pose's stance (the wheels the split lifted support the
        rover too), as the articulated path gives them (:func:`_rest_margins`); the COM's acceleration is the
        split's solve's, which a rigid rover's contacts fix whatever the torques."""
        from ..stability import support_margins

        local = np.flatnonzero(out.placed[idx])
        if not local.size:
            return
        gravity = np.asarray(self.rover.model.gravity.linear, dtype=float)
        margin, tip = support_margins(geometry[0][local], stance[local], solution["com_m"][local],
                                      gravity[None] - solution["accel_com_m_s2"][local])
        out.stability_margin_m[idx[local]] = margin
        out.tip_over_margin_deg[idx[local]] = tip

    def _best_torques(self, out, idx, stance, solution, terms, geometry, weight_N) -> None:
        """min_required_friction of the placed poses, on the rest pose's stance (as ``analyze --3d``): the poses of
        one stance pattern go to :func:`rover_pin.traction.solve_batch` together."""
        from ..traction import passive_coupling_indices, solve_batch, total_force_ratio

        placed = out.placed[idx]
        nw, nv = stance.shape[1], solution["joint_accel"].shape[1]
        kept = passive_coupling_indices(self.rover) if self.couplings.shape[0] else []
        couplings = self.couplings[kept] if kept else np.zeros((0, nv))
        mass = terms[0] if terms[0].ndim == 2 else None
        split = np.where(placed, out.max_friction_ratio[idx], np.inf)
        frames = geometry[1]  # (N, nw, 3, 3), columns (t, l, n)
        world = np.einsum("nwij,nwj->nwi", frames, np.nan_to_num(solution["reaction_N"]))
        guess = total_force_ratio(world, frames[:, :, :, 2], stance)  # the split's total force: mu* on a plane
        for pattern in np.unique(stance[placed], axis=0):
            members = np.flatnonzero(placed & np.all(stance == pattern, axis=1))
            wheels = np.flatnonzero(pattern)
            rows = solution["contact_rows"][members].reshape(members.size, nw, 3, nv)[:, wheels].reshape(
                members.size, 3 * wheels.size, nv)
            m = np.broadcast_to(mass, (members.size, nv, nv)) if mass is not None else terms[0][members]
            h = np.einsum("pij,pj->pi", m, solution["joint_accel"][members]) + solution["gravity"][members]
            E = np.concatenate([np.transpose(rows, (0, 2, 1)),  # A^T, C_p^T, S: the dynamics M a - Q, Q = -g
                                np.broadcast_to(couplings.T, (members.size, nv, couplings.shape[0])),
                                np.broadcast_to(self.selection[:, self.rover.driven],
                                                (members.size, nv, int(self.rover.driven.sum())))], axis=2)
            reaction_cols = np.arange(3 * wheels.size).reshape(wheels.size, 3)
            mu, _, ok = solve_batch(E, h, reaction_cols, np.full(members.size, weight_N), split[members],
                                    guess[members], maximiser=False)  # mu* only: no forces at the optimum
            out.min_required_friction[idx[members]] = np.where(ok, mu, np.nan)

    def _geometry(self, terms, normals=None, axes=None):
        """Contact points (N, nw, 3) and frames (N, nw, 3, 3), columns (t, l, n), at the poses' configurations
        (their contact normals iterated from ``normals``, the rest poses'); the wheel axes (N, nw, 3) are the
        chassis's unless given (an articulated rover's turn with its joints)."""
        _, _, _, _, rotation, _, centers = terms
        if axes is None:
            axes = np.einsum("nij,wj->nwi", rotation, self.poses.axes_in_chassis)
        points, normals = self.poses.contact_points(centers, axes, normals)
        lateral = axes - np.sum(axes * normals, axis=-1, keepdims=True) * normals
        lateral /= np.linalg.norm(lateral, axis=-1, keepdims=True)
        frames = np.stack([np.cross(lateral, normals), lateral, normals], axis=-1)
        return points, frames

    def _solve_stance(self, terms, geometry, stance, rows_of, accel_m_s2) -> dict:
        """The KKT solve of :class:`~rover_pin.observative.ObservativeProblem` at rest for poses ``rows_of``."""
        from ..kkt import RANK_TOLERANCE, assemble, solve_stack
        from ..limits import check_accel
        from ..observative import (BRAKE_MOTION_FRACTION, CONSISTENCY_TOLERANCE, STILL_ACCEL_M_S2, hold_on_brakes,
                                   stance_shares)

        shared_mass = terms[0] if terms[0].ndim == 2 else None  # a rigid rover's M, the same at every pose
        gravity, jcom, com, rotation, jac, centers = (t[rows_of] for t in terms[1:])
        mass = (terms[0][rows_of] if shared_mass is None else
                np.broadcast_to(shared_mass, (len(rows_of),) + shared_mass.shape))
        points, frames = (g[rows_of] for g in geometry)
        stance = stance[rows_of]
        count, nw, nv = len(rows_of), stance.shape[1], mass.shape[1]
        lever = points - centers
        ang = jac[:, :, 3:, :]
        cross = np.stack([lever[..., 1, None] * ang[..., 2, :] - lever[..., 2, None] * ang[..., 1, :],
                          lever[..., 2, None] * ang[..., 0, :] - lever[..., 0, None] * ang[..., 2, :],
                          lever[..., 0, None] * ang[..., 1, :] - lever[..., 1, None] * ang[..., 0, :]], axis=2)
        rows = np.einsum("nwji,nwjv->nwiv", frames, jac[:, :, :3, :] - cross)  # (t, l, n) · J_P per wheel
        lifted = np.repeat(~stance, 3, axis=1)
        rows = rows.reshape(count, 3 * nw, nv)
        rows_all = rows  # every wheel's rows, for the best torques (:meth:`_best_torques`)
        couplings = self.couplings
        c = couplings.shape[0]
        K, r0, torque_rhs = assemble(mass, rows, couplings, -gravity, np.zeros((count, 3 * nw)), self.selection,
                                     lifted=lifted)  # at rest: Q = -g(q) (no external load), no drift
        rows = np.where(lifted[..., None], 0.0, rows)
        weights = np.r_[np.repeat(1.0 / self.stiffness, 3), np.zeros(c)]
        active = np.concatenate([~lifted, np.ones((count, c), bool)], axis=1)
        extra = {}
        if self.exact_kkt:  # on the rows' null space, their own SVD (the Delassus matrix squares their condition)
            x0, response, extra["free_motions"], near, near_terms = _null_space_solutions(
                mass, np.concatenate([rows, np.broadcast_to(couplings, (count, c, nv))], axis=1), -gravity,
                self.selection, weights, RANK_TOLERANCE)
            if near.any():  # K's own SVD may count a motion the rows nearly allow as free: solved as K is
                rhs = np.concatenate([r0[near][:, :, None], torque_rhs[near]], axis=2)
                weights_k = np.r_[np.zeros(nv), weights]
                near_x, near_solved = _near_solutions(rhs, weights_k, near_terms, RANK_TOLERANCE)
                near_solved &= ~lifted[near].any(axis=1)
                near_x[~near_solved] = solve_stack(K[near][~near_solved], rhs[~near_solved], weights_k)
                x0[near], response[near] = near_x[:, :, 0], near_x[:, :, 1:]
        else:
            x0, response = _weighted_solutions(shared_mass if shared_mass is not None else mass,
                                               np.concatenate([rows, np.broadcast_to(couplings, (count, c, nv))],
                                                              axis=1),
                                               -gravity, self.selection, weights, RANK_TOLERANCE, active)
        share = stance_shares(np.broadcast_to(self.weights, stance.shape), stance)
        normal_mean = frames[:, :, :, 2].mean(axis=1)
        normal_mean /= np.linalg.norm(normal_mean, axis=1, keepdims=True)
        x_axis = rotation[:, :, 0]
        forward = x_axis - np.sum(x_axis * normal_mean, axis=1, keepdims=True) * normal_mean
        forward /= np.linalg.norm(forward, axis=1, keepdims=True)
        row = np.einsum("ni,niv->nv", forward, jcom)
        target = check_accel("accel_m_s2", accel_m_s2)
        tiny = BRAKE_MOTION_FRACTION / (max(w.radius_m for w in self.rover.wheels) * self.rover.total_mass_kg)
        for attempt in range(2):
            per_torque = np.einsum("nik,nk->ni", response, share)
            accel0 = np.sum(row * x0[:, :nv], axis=1)
            gain = np.sum(row * per_torque[:, :nv], axis=1)
            cannot_roll = np.abs(gain) <= tiny
            torque = np.where(cannot_roll, 0.0, (target - accel0) / np.where(cannot_roll, 1.0, gain))
            solved = x0 + torque[:, None] * per_torque
            rhs = r0 + torque[:, None] * np.einsum("nik,nk->ni", torque_rhs, share)
            error = (K @ solved[:, :, None])[:, :, 0] - rhs
            residual = np.linalg.norm(error, axis=1) / np.maximum(np.linalg.norm(rhs, axis=1), 1e-300)
            doubtful = residual > CONSISTENCY_TOLERANCE
            if attempt or not doubtful.any():
                break
            # ill-conditioned poses (the Delassus matrix squares the condition number): the SVD of K itself, as
            # rover_pin.kkt solves it, decides whether the specifications contradict each other
            solved = solve_stack(K[doubtful], np.concatenate([r0[doubtful][:, :, None], torque_rhs[doubtful]],
                                                             axis=2), np.r_[np.zeros(nv), weights])
            x0[doubtful], response[doubtful] = solved[:, :, 0], solved[:, :, 1:]
        wheel_torques = share * torque[:, None]  # forward [N·m]
        braked = np.flatnonzero(cannot_roll & ~doubtful)
        if braked.size:  # they stand on their brakes, as analyze's (observative.hold_on_brakes)
            solved[braked], wheel_torques[braked], _, _ = hold_on_brakes(
                x0[braked], response[braked], np.r_[np.zeros(nv), weights], stance[braked], nv,
                tiny)
        reactions = solved[:, nv:nv + 3 * nw].reshape(count, nw, 3) * stance[..., None]
        axis_sign = np.array([w.axis_sign for w in self.rover.wheels], dtype=float)
        accel_com = np.einsum("nij,nj->ni", jcom, solved[:, :nv])
        moves = np.abs(target - accel0) > STILL_ACCEL_M_S2
        rolls_free = ~np.any(stance & self.rover.driven, axis=1) & moves  # no drive touches: gravity moves it
        contradict = (doubtful | (cannot_roll & moves)) & ~rolls_free
        return {"reaction_N": reactions, "normal_N": reactions[:, :, 2],
                "drive_torque_Nm": axis_sign[None] * wheel_torques, "accel_com_m_s2": accel_com,
                "com_m": com, "contradict": contradict, "rolls_free": rolls_free, "contact_rows": rows_all,
                "joint_accel": solved[:, :nv],
                "gravity": gravity, "forward_row": row, **extra}

    def _indicators(self, out, idx, stance, solution, geometry, weight_N) -> PoseIndicators:
        from ..observative import NORMAL_TOLERANCE

        reactions, normals = solution["reaction_N"], solution["normal_N"]
        contradict = solution["contradict"].astype(bool)
        rolls_free = solution["rolls_free"].astype(bool)
        pulled = (stance & (normals < -NORMAL_TOLERANCE * weight_N)).any(axis=1) | contradict | rolls_free
        tangential = np.hypot(reactions[:, :, 0], reactions[:, :, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(stance, np.where(normals > 0, tangential / normals, np.inf), -np.inf)
        gravity = np.asarray(self.rover.model.gravity.linear, dtype=float)
        resultant = gravity[None] - solution["accel_com_m_s2"]
        from ..stability import support_margins

        margin, tip = support_margins(geometry[0], stance, solution["com_m"], resultant)
        placed = ~pulled
        rows = idx[placed]
        out.reason[idx[~placed]] = np.where(rolls_free[~placed], 9, np.where(contradict[~placed], 5, 4))
        out.placed[rows] = True
        out.wheels_in_contact[rows] = stance[placed].sum(axis=1)
        out.min_normal_N[rows] = np.min(np.where(stance, normals, np.inf), axis=1)[placed]
        out.max_drive_torque_Nm[rows] = np.max(np.abs(solution["drive_torque_Nm"]), axis=1)[placed]
        out.max_friction_ratio[rows] = np.max(ratio, axis=1)[placed]
        out.stability_margin_m[rows] = margin[placed]
        out.tip_over_margin_deg[rows] = tip[placed]
        out.normal_N[rows] = normals[placed]
        return out



PENDING = -1
"""The reason of a pose :class:`ArticulatedReactions` leaves to the per-pose path."""


class ArticulatedReactions(RestingReactions):
    """The observative reactions of an articulated rover at rest with every wheel down, at many poses at once: the
    rest poses batched (:class:`rover_pin.articulated.ArticulatedPoses`), Pinocchio's terms per pose, and the same
    KKT solve, resolution, brakes, best torques and margins as a rigid rover's. A pose the batch does not settle
    (no rest with every wheel down, a wheel near the DEM's edge or its holes), where a wheel would be pulled down,
    where the kinematic specifications contradict each other, or where the wheels leave a joint free, gets the
    reason :data:`PENDING`: the per-pose path (``analyze --3d``'s) decides it."""

    exact_kkt = True

    def __init__(self, rover, surface, weights=None, stiffness=None):
        from ..articulated import ArticulatedPoses

        super().__init__(rover, surface, weights, stiffness, poses=ArticulatedPoses(rover, surface))
        model = rover.model
        self._held = [3, 4, 5] + [model.joints[model.getJointId(n)].idx_v for n in rover.passive_joints]

    def _articulated_terms(self, q):
        """The terms of :meth:`_pinocchio_terms` at configurations q (N, nq): the mass matrix M from Pinocchio
        (``crba``, per pose: it changes with the configuration), the rest from the batched tree
        (:class:`rover_pin.tree.TreeKinematics`, checked against Pinocchio in tests/test_tree.py). Gravity's
        generalized force is g(q) = -m J_com^T g_world: the gradient of the potential -m g_world . com(q) along the
        velocity coordinates (a twelfth of the per-pose Pinocchio calls' time; the same terms to 1e-15 relative)."""
        import pinocchio as pin

        model, tree = self.rover.model, self.poses.tree
        data = self.rover.new_data()
        count, nv = len(q), model.nv
        mass = np.empty((count, nv, nv))
        for k in range(count):
            mass[k] = pin.crba(model, data, q[k])  # its upper triangle (crba leaves the lower one unset)
        upper = np.triu(np.ones((nv, nv), bool))
        mass = np.where(upper, mass, np.transpose(mass, (0, 2, 1)))
        R, p = tree.forward(q)
        jcom = tree.com_jacobian(R, p)
        gravity = -self.rover.total_mass_kg * np.einsum("nkv,k->nv", jcom, np.asarray(model.gravity.linear, float))
        wheels = [w.joint_id for w in self.rover.wheels]
        jac = np.stack([tree.jacobian(R, p, j) for j in wheels], axis=1)
        return mass, gravity, jcom, tree.com(R, p), R[:, self.rover.chassis_joint_id], jac, p[:, wheels]

    def solve(self, x, y, yaw, accel_m_s2: float = 0.0, traction: str = "best") -> PoseIndicators:
        from ..kkt import RANK_TOLERANCE
        from ..observative import NORMAL_TOLERANCE

        x, y, yaw = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw))
        count, nw = x.size, len(self.rover.wheels)
        rest = self.poses.rest(x, y, yaw)
        (x0, x1), (y0, y1) = self.surface.bounds_m()
        _, _, centers, axes = self.poses._wheels(rest.q)

        def inside(points):
            with np.errstate(invalid="ignore"):
                return ((points[..., 0] >= x0) & (points[..., 0] <= x1) & (points[..., 1] >= y0)
                        & (points[..., 1] <= y1))

        # what analyze --3d checks of the same rest pose (observative._batched_rest), in its order: the chassis on
        # the map (reason 1, whatever the rest), then wheel by wheel its centre on the map (1) and its contact
        # point clear of the holes (2); the first wheel that fails decides
        chassis_on = inside(np.stack([x, y], axis=-1))
        centre_on = inside(centers)
        solid = np.ones((count, nw), bool)
        if getattr(self.surface, "holes", None) is not None and self.surface.holes.any():
            points = np.nan_to_num(rest.contact_points_m)
            solid = ~self.surface.near_holes(points[..., 0], points[..., 1])
        failing = ~(centre_on & solid)
        first = np.argmax(failing, axis=1)
        wheel_reason = np.where(centre_on[np.arange(count), first], 2, 1)
        decided = np.where(~chassis_on, 1, np.where(rest.rests & failing.any(axis=1), wheel_reason, 0))
        # a contact point off the map under a centre on it: the per-pose path (its settle) decides
        ok = rest.rests & chassis_on & (decided == 0) & np.all(inside(rest.contact_points_m), axis=1)
        out = _empty(count, nw, np.where(ok, 0, np.where(decided > 0, decided, PENDING)))
        idx = np.flatnonzero(ok)
        if not idx.size:
            return out
        terms = self._articulated_terms(rest.q[idx])
        stance = np.ones((idx.size, nw), bool)
        geometry = self._geometry(terms, rest.contact_normals[idx], axes[idx])
        weight_N = self.rover.total_mass_kg * 9.81
        solution = self._solve_stance(terms, geometry, stance, np.arange(idx.size), accel_m_s2)
        bad = ((solution["normal_N"] < -NORMAL_TOLERANCE * weight_N).any(axis=1)
               | solution["contradict"].astype(bool) | solution["rolls_free"])  # the per-pose path says why
        # the wheels, couplings and the forward motion leave a joint free: the mechanism moves (the per-pose path
        # names it), as ObservativeProblem.unheld_joints finds it
        bad |= np.any(np.abs(_unheld_motions(solution["free_motions"], solution["forward_row"],
                                             RANK_TOLERANCE)[:, self._held, :]) > 1e-9, axis=(1, 2))
        out.reason[idx[bad]] = PENDING
        keep = np.flatnonzero(~bad)
        if not keep.size:
            return out
        sub = tuple(t[keep] for t in terms)  # every term, geometry and solution array is per pose here
        geometry = tuple(g[keep] for g in geometry)
        solution = {k: v[keep] for k, v in solution.items()}
        chosen = idx[keep]
        out = self._indicators(out, chosen, stance[keep], solution, geometry, weight_N)
        if traction == "best":
            self._best_torques(out, chosen, stance[keep], solution, sub, geometry, weight_N)
            self._rest_stance_margins(out, chosen, stance[keep], solution, geometry)
        return out


def _unheld_motions(free_motions, forward_row, rank_tolerance):
    """(N, nv, nv): an orthonormal basis (columns, zero beyond its count) of the motions that the contact rows and
    couplings allow (``free_motions``, :func:`_null_space_solutions`) and the forward motion row (N, nv) does not
    fix either: the motions the rover's stance leaves free (ObservativeProblem.unheld_joints)."""
    w = np.einsum("nv,nvd->nd", forward_row, free_motions)  # the forward row on each allowed motion
    allowed = np.linalg.norm(free_motions, axis=1) > 0.5  # (N, d): the basis's columns
    scale = np.maximum(np.linalg.norm(forward_row, axis=1), 1e-300)
    held = np.linalg.norm(w, axis=1) > rank_tolerance * scale  # the forward row fixes one allowed motion
    unit = w / np.where(held, np.linalg.norm(w, axis=1), 1.0)[:, None]
    projector = np.eye(w.shape[1])[None] - np.where(held[:, None, None], unit[:, :, None] * unit[:, None, :], 0.0)
    projector = projector * allowed[:, None, :] * allowed[:, :, None]
    # the allowed motions the forward row does not fix: their span is the projector's range (an orthonormal basis
    # from its eigenvectors of eigenvalue 1)
    values, vectors = np.linalg.eigh(projector)
    basis = np.where(values[:, None, :] > 0.5, vectors, 0.0)
    return free_motions @ basis


def _subset(rest, idx):
    from ..poses import Poses

    return Poses(*(getattr(rest, f.name)[idx] for f in dataclasses.fields(Poses)))



def _weighted_solutions(mass, rows, force, selection, weights, rank_tolerance, active=None):
    """(x0 (N, n), response (N, n, nw)) with x = (a, nu): the solutions of M a - B^T nu = force + S tau, B a = 0
    (the KKT system of :mod:`rover_pin.kkt` at rest) for tau = 0 and per unit wheel torque, with nu the minimum of
    sum weights nu^2 among those the equations allow (the equal-stiffness resolution: unique where the weighted
    null space has full rank, so equal to :class:`rover_pin.kkt.KKT`'s). Through the Delassus matrix
    G = B M^-1 B^T (eigen-decomposed; eigenvalues below ``rank_tolerance`` of the largest count as zero): nu_p =
    G^+ b, then nu = nu_p + Z y with Z G's null space and y = -(W^1/2 Z)^+ W^1/2 nu_p.

    ``mass`` is (N, nv, nv), or (nv, nv) shared by every pose (a rigid rover's). ``active`` (N, rows) marks the
    rows that may carry a reaction (default all): the others are zero rows (a lifted wheel's), whose nu is 0. The
    poses are solved in groups of one active pattern, on their active rows only, so G is smaller (the same nu: with
    W diagonal, zero rows only add their own coordinates to the null space, and the weighted minimum keeps them
    at 0)."""
    count, n_rows = rows.shape[0], rows.shape[1]
    inverse = np.linalg.inv(mass)
    rhs = np.concatenate([np.broadcast_to(force[:, :, None], force.shape + (1,)),
                          np.broadcast_to(selection, (count,) + selection.shape)], axis=2)
    free = inverse @ rhs  # (N, nv, 1 + nw): M^-1 (force, S e_k)
    nu = np.zeros((count, n_rows, rhs.shape[2]))
    active = np.ones((count, n_rows), bool) if active is None else np.asarray(active, bool)
    if n_rows <= 62:  # a pattern's code: its rows as the bits of an integer (np.unique over rows is 50x slower)
        _, first, group = np.unique(active @ (1 << np.arange(n_rows, dtype=np.int64)), return_index=True,
                                        return_inverse=True)
        patterns = active[first]
    else:
        patterns, group = np.unique(active, axis=0, return_inverse=True)
    for g, pattern in enumerate(patterns):
        members = np.flatnonzero(group.ravel() == g)
        on = np.flatnonzero(pattern)
        if not on.size:
            continue
        b_rows = rows[members][:, on]
        shared = inverse if inverse.ndim == 2 else inverse[members]
        nu[np.ix_(members, on)] = _resolved(b_rows, shared, free[members], weights[on], rank_tolerance)
    bt = np.transpose(rows, (0, 2, 1))
    a = free + inverse @ (bt @ nu)
    x = np.concatenate([a, nu], axis=1)
    return x[:, :, 0], x[:, :, 1:]


NEAR_FACTOR = 2.0
"""The margin [-] on K's estimated singular value (:func:`_null_space_solutions`' ``near``): on 12 800 rocker-bogie
poses of rough and gentle bumps, every pose whose K's SVD drops a near motion was marked near, and the unmarked pose
closest to K's threshold lay 3.2 times above it."""


DROP_RATIO = 1e-6
"""Where K's estimated singular value for a motion the rows nearly allow lies below this fraction [-] of K's rank
threshold (with :data:`NEAR_FACTOR`'s margin, against a lower bound of K's largest singular value), K's SVD surely
drops it: :func:`_null_space_solutions` then solves the pose on the rows' null space with that singular value of B
set to zero (the motion free), instead of by K's SVD. The two differ by about 2e-5 sqrt(ratio) of each solution's
largest entry (the O(sigma) tilt of K's singular vector), so below 2e-7 here: measured on 5 900 rocker-bogie poses
of the bench DEM, gentle and rough bumps (on the bench DEM, 92 % of the poses are such, and were solved by K's SVD
before)."""


def _null_space_solutions(mass, rows, force, selection, weights, rank_tolerance):
    """(x0 (N, n), response (N, n, nw), free motions (N, nv, nv), near (N,), near_terms): :func:`_weighted_solutions`'
    solutions, x = (a, nu), on the null space of the rows B (N, m, nv) from their own SVD, B = U S V^T, whose rank
    is judged on B's singular values (``rank_tolerance`` of the largest), not on their squares as the Delassus
    matrix has them. ``mass`` M (N, nv, nv) or (nv, nv) [kg, kg m, kg m^2 by joint], ``force`` Q (N, nv) the
    generalised force at rest [N, N m] (-g(q)), ``selection`` S (nv, nw) per unit wheel torque, ``weights`` (m,) of
    the resolution (1 / stiffness per contact row, 0 per coupling). In x0, a are the joint accelerations [m/s^2,
    rad/s^2] and nu the contact rows' multipliers [N] (each wheel's (t, l, n) frame) then the couplings' [N m];
    ``response`` is x per unit wheel torque [per N m].

    At rest (no drift) the system M a - B^T nu = force + S tau, B a = 0 always has solutions: a = V_0 a_0 on the
    rows' null space V_0 (the motions they allow), with V_0^T M V_0 a_0 = V_0^T (force + S tau) (M is positive
    definite there), and nu solves B^T nu = M a - force - S tau, which lies in B's row space: the minimum-norm nu is
    U_r S_r^-1 V_r^T (M a - force - S tau), then the weighted minimum along B^T's null space U_0 (the internal
    forces), as :class:`rover_pin.kkt.KKT` resolves it. The same solutions as K's own SVD where the two judge the
    rank alike (the tests compare them), at a fifth of its cost (B is 19 x 16 for a rocker-bogie, K 35 x 35).

    The free motions are V_0's columns, zero beyond each pose's count (nv - rank): the motions the rows allow.
    The solutions of the near poses (below) are left at zero: their caller solves them by :func:`_near_solutions`
    (from ``near_terms``: the rows' SVD, the mass matrix, the count of near motions, the bounds of K's largest
    singular value) or by K's SVD.

    ``near`` (N,) marks the poses whose solutions must come from K's own SVD instead: where the rows nearly allow a
    motion (a singular value sigma of B, right vector v), K has a singular value sigma^2 / (v^T M v) (to about 1 %:
    its 2 x 2 block in (v, B's left vector) has determinant sigma^2 / max(diag M) and a larger singular value about
    v^T M v / max(diag M)), which K's SVD drops below :data:`rover_pin.kkt.RANK_TOLERANCE` of its largest,
    counting the motion as free, while B's keeps it: the two solutions then differ at 1e-6. A pose is near where,
    within a factor 2 and the bounds sigma_max(B) <= sigma_max(K) <= ||M||_F / max(diag M) + (1 + 1 / max(diag M))
    sigma_max(B), K might drop such a value: for the rocker-bogie, 17 % of the poses on rough bumps, 53 % on gentle
    ones and 94 % on the bench DEM, nearly planar at the rover's scale (tools/bench_map.py)."""
    count, m, nv = rows.shape
    left, sv, vt = np.linalg.svd(rows)  # left (N, m, m), vt (N, nv, nv)
    rank = np.sum(sv > rank_tolerance * np.maximum(sv[:, :1], 1e-300), axis=1)
    rhs = np.concatenate([np.broadcast_to(force[:, :, None], force.shape + (1,)),
                          np.broadcast_to(selection, (count,) + selection.shape)], axis=2)  # (N, nv, 1 + nw)
    shared = mass.ndim == 2
    x = np.zeros((count, nv + m, rhs.shape[2]))
    free = np.zeros((count, nv, nv))
    root = np.sqrt(np.asarray(weights, dtype=float))
    # K's singular values for the motions B nearly allows, against K's rank tolerance (the docstring)
    diag_max = np.max(np.diagonal(mass, axis1=-2, axis2=-1), axis=-1) * np.ones(count)
    mass_norm = np.linalg.norm(mass, axis=(-2, -1)) * np.ones(count)
    k_high = mass_norm / diag_max + (1.0 + 1.0 / diag_max) * sv[:, 0]
    kept = np.arange(sv.shape[1])[None, :] < rank[:, None]
    inertia = np.einsum("nkv,vw,nkw->nk" if mass.ndim == 2 else "nkv,nvw,nkw->nk", vt[:, :sv.shape[1]], mass,
                        vt[:, :sv.shape[1]])  # v^T M v per right singular vector
    k_small = np.where(kept, sv ** 2 / inertia, np.inf)
    k_low = np.maximum(sv[:, 0], 1.0)  # sigma_max(K) >= sigma_max(B) and >= M's scaled largest diagonal entry, 1
    dropped = kept & (NEAR_FACTOR * k_small < DROP_RATIO * rank_tolerance * k_low[:, None])
    near = np.any(kept & ~dropped & (k_small < NEAR_FACTOR * rank_tolerance * k_high[:, None]), axis=1)
    solved_rank = rank - dropped.sum(axis=1)  # K's SVD drops these values: their motions free, as a zero of B
    near |= np.any(dropped != (kept & (np.arange(sv.shape[1])[None, :] >= solved_rank[:, None])), axis=1)
    for r in np.unique(rank):
        if r < nv:
            same = rank == r
            free[same, :, : nv - r] = np.transpose(vt[same, r:, :], (0, 2, 1))
    for r in np.unique(solved_rank):
        members = np.flatnonzero((solved_rank == r) & ~near)
        if not members.size:
            continue
        v = np.transpose(vt[members], (0, 2, 1))  # (g, nv, nv): columns V_r then V_0
        m_g = mass if shared else mass[members]
        a = np.zeros((members.size, nv, rhs.shape[2]))
        if r < nv:
            v0 = v[:, :, r:]
            v0t = np.transpose(v0, (0, 2, 1))
            a = v0 @ np.linalg.solve(v0t @ m_g @ v0, v0t @ rhs[members])
        g = m_g @ a - rhs[members]  # = B^T nu
        nu = left[members][:, :, :r] @ ((np.transpose(v[:, :, :r], (0, 2, 1)) @ g) / sv[members][:, :r, None])
        if r < m:  # the weighted minimum along the internal forces U_0
            null = left[members][:, :, r:]
            nu -= null @ _least_squares(root[None, :, None] * null, root[None, :, None] * nu)
        x[members, :nv], x[members, nv:] = a, nu
    candidates = np.sum(kept & (k_small < NEAR_FACTOR * rank_tolerance * k_high[:, None]), axis=1)
    near_terms = {"left": left[near], "sv": sv[near], "vt": vt[near], "rank": rank[near],
                  "mass": mass if shared else mass[near], "candidates": candidates[near], "k_low": k_low[near],
                  "k_high": k_high[near]}
    return x[:, :, 0], x[:, :, 1:], free, near, near_terms


NEAR_ITERATIONS = 2
"""Subspace-iteration steps of :func:`_near_solutions` [-]: each multiplies the error of the small singular vectors
by about the ratio of the largest small singular value to the next one (below 1e-3 on the bench DEM's poses)."""
NEAR_RESIDUAL = 1e-13
"""The largest residual ||K r - s l||, ||K^T l - s r|| of a singular triplet :func:`_near_solutions` accepts, as a
fraction [-] of the lower bound of K's largest singular value: LAPACK's SVD reaches about 1e-15 of it."""


def _near_solutions(rhs, weights, terms, rank_tolerance):
    """(x (g, n, k), solved (g,)): :func:`rover_pin.kkt.solve_stack`'s solutions x = P rhs of the near poses
    (:func:`_null_space_solutions`), found without K's SVD or inverse: poses where ``solved`` is False are left to it.

    K (g, n, n) is :func:`rover_pin.kkt.assemble`'s matrix [s M, -s B^T; B, 0] (n = nv + m, s = 1 / max(diag M),
    no lifted row), ``rhs`` its right-hand sides, ``weights`` (n,) the resolution's. ``terms`` holds, per pose, the
    rows' SVD B = U S V^T (``left`` U, ``sv``, ``vt``, ``rank``), ``mass`` M, ``candidates`` (the motions the rows
    nearly allow: their K singular value estimated below twice its threshold) and ``k_low``, ``k_high`` (bounds of
    K's largest singular value). Where B has full column rank (the others are left unsolved), K = Q [K_r, 0; 0, 0]
    Q^T with Q = diag(V, U) orthogonal and K_r = [s M~, -s S; S, 0] (2 nv x 2 nv, M~ = V^T M V): K's nonzero
    singular values are K_r's, the zero ones those of the internal forces (0, U_0), and K_r^-1 = [0, S^-1;
    -S^-1 / s, S^-1 M~ S^-1] in closed form.

    K's SVD drops the singular values below ``rank_tolerance`` of its largest: the internal forces' and, among the
    candidates, those that lie below the threshold. The smallest of K_r's are found by subspace iteration on K_r^-1,
    right and left (K_r^-T), then Rayleigh-Ritz: the SVD of L^T K_r R (d x d, d = candidates + 2). K_r has a
    singular value within rho / sqrt(2) of each Ritz value s (rho: the larger of the residuals ||K_r r - s l||,
    ||K_r^T l - s r||). The smallest d - 2 Ritz values are the candidates': one is dropped where s lies below the
    threshold for K's largest value at its lower bound and its residual below :data:`NEAR_RESIDUAL` (its vectors
    then exact to that), kept where s - rho / sqrt(2) lies above the threshold at K's upper bound; the other two
    must lie above that too. A pose where any of this fails is left unsolved. With N_R, N_L the dropped right and
    left vectors, the truncated pseudo-inverse is y = (K_r + c N_L N_R^T)^-1 (I - N_L N_L^T) Q^T rhs (K_r's kept
    singular triplets unchanged, the dropped ones moved to c = k_low: exact up to the dropped values over c, below
    1e-10), x = Q y, then the weighted minimum along the dropped right vectors and the internal forces, as
    :func:`rover_pin.kkt.solve_stack` takes it along K's null space."""
    count, n, _ = rhs.shape
    left, sv, vt, mass = terms["left"], terms["sv"], terms["vt"], terms["mass"]
    nv = vt.shape[1]
    m = n - nv
    solved = np.zeros(count, bool)
    x = np.zeros(rhs.shape)
    full = terms["rank"] == nv  # B of full column rank: every singular value above its threshold, none zero
    start = np.random.default_rng(0).normal(size=(2 * nv, 2 * nv))  # a fixed start: the same answer at every run
    root = np.sqrt(np.asarray(weights, dtype=float))
    candidates, k_low, k_high = terms["candidates"], terms["k_low"], terms["k_high"]
    for d in np.unique(candidates + 2):
        members = np.flatnonzero((candidates + 2 == d) & full)
        if not members.size or d > nv:
            continue
        v = np.transpose(vt[members], (0, 2, 1))  # (g, nv, nv)
        u = left[members]  # (g, m, m): U_r then U_0
        sigma = sv[members][:, :, None]  # (g, nv, 1)
        m_g = mass if mass.ndim == 2 else mass[members]
        scale = 1.0 / np.max(np.diagonal(m_g, axis1=-2, axis2=-1), axis=-1) * np.ones(members.size)
        reduced_mass = np.transpose(v, (0, 2, 1)) @ m_g @ v  # M~ (g, nv, nv)
        k_r = np.zeros((members.size, 2 * nv, 2 * nv))
        k_r[:, :nv, :nv] = scale[:, None, None] * reduced_mass
        k_r[:, :nv, nv:] = -scale[:, None, None] * (np.eye(nv) * sigma)
        k_r[:, nv:, :nv] = np.eye(nv) * sigma

        def solve_r(y, sigma=sigma, scale=scale, reduced_mass=reduced_mass):  # K_r^-1 y
            p, q = y[:, :nv], y[:, nv:] / sigma
            return np.concatenate([q, (reduced_mass @ q - p / scale[:, None, None]) / sigma], axis=1)

        def solve_rt(y, sigma=sigma, scale=scale, reduced_mass=reduced_mass):  # K_r^-T y
            p, q = y[:, :nv], y[:, nv:] / sigma
            return np.concatenate([-q / scale[:, None, None], (p + reduced_mass @ q) / sigma], axis=1)

        def iterate(apply, vectors):
            for _ in range(NEAR_ITERATIONS):
                vectors = np.linalg.qr(apply(vectors))[0]
            return vectors

        begin = np.broadcast_to(start[:, :d], (members.size, 2 * nv, d))
        right, left_r = iterate(solve_r, begin), iterate(solve_rt, begin)
        a, small, bt = np.linalg.svd(np.transpose(left_r, (0, 2, 1)) @ k_r @ right)
        left_r, right = left_r @ a, right @ np.transpose(bt, (0, 2, 1))  # the Ritz triplets, largest first
        residual = np.maximum(
            np.linalg.norm(k_r @ right - left_r * small[:, None, :], axis=1),
            np.linalg.norm(np.transpose(k_r, (0, 2, 1)) @ left_r - right * small[:, None, :], axis=1))
        low, high = rank_tolerance * k_low[members, None], rank_tolerance * k_high[members, None]
        dropped = small < low
        tail = np.arange(d)[None, :] >= 2  # the candidates' triplets (the smallest d - 2); the first two: the rest
        bound = residual / np.sqrt(2.0)  # a singular value of K_r lies within it of each Ritz value
        ok = np.all(np.where(tail, np.where(dropped, residual <= NEAR_RESIDUAL * k_low[members, None],
                                            small - bound > high), small > high), axis=1)
        if not ok.any():
            continue
        columns = np.flatnonzero(dropped[ok].any(axis=0))  # the Ritz columns some pose drops
        members, drop = members[ok], dropped[ok][:, columns]
        v, u, k_r = v[ok], u[ok], k_r[ok]
        right_drop = right[ok][:, :, columns] * drop[:, None, :]
        left_drop = left_r[ok][:, :, columns] * drop[:, None, :]
        r = rhs[members]
        r_r = np.concatenate([np.transpose(v, (0, 2, 1)) @ r[:, :nv], np.transpose(u[:, :, :nv], (0, 2, 1)) @
                              r[:, nv:]], axis=1)  # Q^T rhs, its internal forces' part dropped
        projected = r_r - left_drop @ (np.transpose(left_drop, (0, 2, 1)) @ r_r)
        k_r += k_low[members, None, None] * (left_drop @ np.transpose(right_drop, (0, 2, 1)))  # the dropped moved
        y = np.linalg.solve(k_r, projected)
        xs = np.concatenate([v @ y[:, :nv], u[:, :, :nv] @ y[:, nv:]], axis=1)
        null = np.zeros((members.size, n, m - nv + columns.size))  # the internal forces, the dropped motions
        null[:, nv:, :m - nv] = u[:, :, nv:]
        null[:, :nv, m - nv:] = v @ right_drop[:, :nv]
        null[:, nv:, m - nv:] = u[:, :, :nv] @ right_drop[:, nv:]
        xs -= null @ _least_squares(root[None, :, None] * null, root[None, :, None] * xs)
        x[members], solved[members] = xs, True
    return x, solved


def _resolved(rows, inverse, free, weights, rank_tolerance):
    """nu (N, m, k) of :func:`_weighted_solutions` for rows B (N, m, nv) and M^-1 (N, nv, nv) or (nv, nv)."""
    bt = np.transpose(rows, (0, 2, 1))
    delassus = rows @ inverse @ bt
    delassus = 0.5 * (delassus + np.transpose(delassus, (0, 2, 1)))
    b = -(rows @ free)
    values, vectors = np.linalg.eigh(delassus)
    keep = values > rank_tolerance * np.maximum(values[:, -1:], 1e-300)
    scaled = np.where(keep, 1.0 / np.where(keep, values, 1.0), 0.0)
    nu = vectors @ (scaled[:, :, None] * (np.transpose(vectors, (0, 2, 1)) @ b))
    root = np.sqrt(weights)
    deficiencies = (~keep).sum(axis=1)
    for deficiency in np.unique(deficiencies):
        if deficiency == 0:
            continue
        members = np.flatnonzero(deficiencies == deficiency)
        null = vectors[members][:, :, :deficiency]  # eigh sorts ascending: the null space first
        nu[members] -= null @ _least_squares(root[None, :, None] * null, root[None, :, None] * nu[members])
    return nu


def _least_squares(a, b):
    """(N, d, k): the minimum-norm least-squares solutions of a y = b (a (N, m, d), b (N, m, k)), as
    ``pinv(a, rcond=1e-10) @ b``. Through the normal equations where a is well conditioned (1 / ||H^-1||_F >
    1e-8 ||H||_F, H = a^T a: its singular values then lie within 1e-4 of each other, so pinv keeps them all and
    the two agree), pinv (an SVD, four times the cost) elsewhere."""
    at = np.transpose(a, (0, 2, 1))
    h = at @ a
    out = np.empty((a.shape[0], a.shape[2], b.shape[2]))
    try:
        with np.errstate(all="ignore"):
            inverse = np.linalg.inv(h)
            regular = np.isfinite(inverse).all(axis=(1, 2)) & (
                1.0 / np.linalg.norm(inverse, axis=(1, 2)) > 1e-8 * np.linalg.norm(h, axis=(1, 2)))
    except np.linalg.LinAlgError:  # an exactly singular H in the batch
        regular = np.zeros(a.shape[0], bool)
    if regular.any():
        out[regular] = inverse[regular] @ (at[regular] @ b[regular])
    if not regular.all():
        out[~regular] = np.linalg.pinv(a[~regular], rcond=1e-10) @ b[~regular]
    return out


# --- the map over a DEM -------------------------------------------------------------------------------------------


