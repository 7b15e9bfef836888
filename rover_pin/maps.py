"""Traversability maps: the 3-D observative indicators at every cell of an elevation model and every heading.

**Poses.** At each cell centre (x, y) and heading (the chassis yaw from world +x about +z, :mod:`rover_pin.terrain`)
the chassis origin is placed at (x, y) and the rover rests as ``analyze --3d`` rests it: a rigid rover by
:class:`rover_pin.poses.RigidPoses`, vectorised; an articulated one pose by pose (:class:`rover_pin.observative.
ObservativeProblem`). The reactions are those of :class:`~rover_pin.observative.ObservativeProblem` at that pose, with the
forward acceleration ``accel_m_s2`` and the rover at rest otherwise (speed 0), solved for all poses at once: the
same KKT system, the same equal-stiffness resolution, the same unilateral stance (a wheel the ground would have to
pull down lifts). A cell's numbers therefore equal ``analyze --3d --heightmap DEM --x X --y Y --heading H``'s.

**Fields** (arrays (headings, ny, nx)): ``placed`` (the rover stands there), ``reason`` (:data:`REASONS`),
``wheels_in_contact``, ``min_normal_N`` [N], ``max_drive_torque_Nm`` [N·m] (the largest wheel torque, in magnitude),
``max_friction_ratio`` [-] (the largest |tangential| / normal over the stance: what the soil must supply),
``stability_margin_m`` [m] (:func:`rover_pin.stability.support_margin`), ``tip_over_margin_deg`` [deg] (how much
the rover may tilt about its nearest support edge before its COM passes over it) and ``traversable`` (placed, the
friction ratio within ``mu`` when it is given, and both margins > 0). Where a pose is not placed every number is NaN.

**The local frame.** The poses are solved in the DEM's local frame (:meth:`rover_pin.terrain.Heightmap.
local_frame`), as ``analyze --3d`` solves them: the indicators do not change under a translation (gravity is
uniform), and in a UTM grid's own coordinates Newton would stall on round-off (three times slower, with 1e-10 m of
noise in the gaps).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import OptionError, RoverPinError

REASONS = {0: "placed", 1: "off the map", 2: "a hole", 3: "cannot stand", 4: "tips", 5: "wheels would slip",
           6: "two contacts", 7: "mechanism moves"}
"""Reason codes of a pose: 0 placed; 1 a wheel off the map; 2 a wheel within reach of a hole (no-data); 3 no three
wheels can carry it with the others above the ground; 4 it rolls over (its COM beyond the support, or a wheel that
the ground would have to pull down on three wheels); 5 the kinematic specifications contradict each other there
(wheels coupled by <mimic> that would have to slip, or wheels that cannot roll together: what ``analyze`` refuses
with a SpecificationError; ``couplings=False`` drops the couplings); 6 no rest pose, and a wheel's rim would meet
the ground at two places (the foot of a step or a cliff: :mod:`rover_pin.poses`), where the model's one contact
per wheel does not hold; 7 the wheels it rests on leave its mechanism free: no rest state, which ``analyze``
refuses with a MechanismError; and with ``traction="split"``, also a pose whose rest the rover's own split cannot
hold (the ground would have to pull wheels down, and once they lift the mechanism moves: ``analyze`` refuses it
with a SplitCannotHoldError). Under the best torques such a pose is placed, on the loads of the best torques, with
``max_friction_ratio`` inf (the split holds it at no friction)."""

FIELDS = ("placed", "reason", "wheels_in_contact", "min_normal_N", "max_drive_torque_Nm", "max_friction_ratio",
          "stability_margin_m", "tip_over_margin_deg", "traversable", "min_required_friction")
TRACTIONS = ("best", "split")
"""How a map judges friction: the best wheel torques (min_required_friction, the default: Thueer's minimum friction
requirement, about 0.2 ms a pose) or the rover's own torque split (its largest friction ratio; min_required_friction
is then not computed, NaN)."""


@dataclass(frozen=True)
class PoseIndicators:
    """The map's fields over N poses (see the module docstring); arrays (N,)."""

    placed: np.ndarray
    reason: np.ndarray
    wheels_in_contact: np.ndarray
    min_normal_N: np.ndarray
    max_drive_torque_Nm: np.ndarray
    max_friction_ratio: np.ndarray
    stability_margin_m: np.ndarray
    tip_over_margin_deg: np.ndarray
    normal_N: np.ndarray = field(repr=False)
    """(N, n_wheels) each wheel's normal load [N] (0 for a lifted wheel)."""
    min_required_friction: np.ndarray = None
    """(N,) the friction the pose needs under the best wheel torques [-] (:mod:`rover_pin.traction`); NaN unless
    the map was asked for it (``traction="best"``)."""

    def __post_init__(self):
        if self.min_required_friction is None:
            object.__setattr__(self, "min_required_friction", np.full(self.placed.shape, np.nan))

    def traversable(self, mu: float | None, traction: str) -> np.ndarray:
        """Placed, both margins > 0, and with ``mu`` the friction within it: the rover's own split's ratio
        (``traction`` "split") or the best torques' min_required_friction ("best")."""
        ok = self.placed & (self.stability_margin_m > 0) & (self.tip_over_margin_deg > 0)
        if mu is None:
            return ok
        return ok & ((self.min_required_friction if traction == "best" else self.max_friction_ratio) <= mu)


_INDICATOR_NAMES = tuple(f.name for f in dataclasses.fields(PoseIndicators))


class RestingReactions:
    """The observative reactions of a rigid rover at rest at many poses at once (see the module docstring)."""

    def __init__(self, rover, surface, weights=None, stiffness=None):
        from .observative import coupling_rows, split_weights
        from .poses import RigidPoses

        self.rover, self.surface = rover, surface
        self.poses = RigidPoses(rover, surface)
        nw, nv = len(rover.wheels), rover.model.nv
        self.weights = split_weights(rover) if weights is None else np.asarray(weights, dtype=float)
        self.stiffness = np.ones(nw) if stiffness is None else np.asarray(stiffness, dtype=float)
        self.couplings = coupling_rows(rover)
        self.selection = np.zeros((nv, nw))
        for i, wheel in enumerate(rover.wheels):
            self.selection[wheel.idx_v, i] = wheel.axis_sign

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
        from .contact import root_configuration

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
        from .observative import NORMAL_TOLERANCE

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
        from .stability import support_margins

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
        from .traction import passive_coupling_indices, solve_batch, total_force_ratio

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
                                np.broadcast_to(self.selection, (members.size, nv, nw))], axis=2)
            reaction_cols = np.arange(3 * wheels.size).reshape(wheels.size, 3)
            mu, _, ok = solve_batch(E, h, reaction_cols, np.full(members.size, weight_N), split[members],
                                    guess[members])
            out.min_required_friction[idx[members]] = np.where(ok, mu, np.nan)

    def _geometry(self, terms, normals=None):
        """Contact points (N, nw, 3) and frames (N, nw, 3, 3), columns (t, l, n), at the poses' configurations
        (their contact normals iterated from ``normals``, the rest poses')."""
        _, _, _, _, rotation, _, centers = terms
        axes = np.einsum("nij,wj->nwi", rotation, self.poses.axes_in_chassis)
        points, normals = self.poses.contact_points(centers, axes, normals)
        lateral = axes - np.sum(axes * normals, axis=-1, keepdims=True) * normals
        lateral /= np.linalg.norm(lateral, axis=-1, keepdims=True)
        frames = np.stack([np.cross(lateral, normals), lateral, normals], axis=-1)
        return points, frames

    def _solve_stance(self, terms, geometry, stance, rows_of, accel_m_s2) -> dict:
        """The KKT solve of :class:`~rover_pin.observative.ObservativeProblem` at rest for poses ``rows_of``."""
        from .kkt import RANK_TOLERANCE, assemble, solution_maps
        from .limits import check_accel
        from .observative import CONSISTENCY_TOLERANCE, hold_on_brakes, stance_shares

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
        x0, response = _weighted_solutions(shared_mass if shared_mass is not None else mass,
                                           np.concatenate([rows, np.broadcast_to(couplings, (count, c, nv))], axis=1),
                                           -gravity, self.selection, weights, RANK_TOLERANCE, active)
        share = stance_shares(np.broadcast_to(self.weights, stance.shape), stance)
        normal_mean = frames[:, :, :, 2].mean(axis=1)
        normal_mean /= np.linalg.norm(normal_mean, axis=1, keepdims=True)
        x_axis = rotation[:, :, 0]
        forward = x_axis - np.sum(x_axis * normal_mean, axis=1, keepdims=True) * normal_mean
        forward /= np.linalg.norm(forward, axis=1, keepdims=True)
        row = np.einsum("ni,niv->nv", forward, jcom)
        target = check_accel("accel_m_s2", accel_m_s2)
        tiny = 1e-9 / (max(w.radius_m for w in self.rover.wheels) * self.rover.total_mass_kg)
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
            solution_map = solution_maps(K[doubtful], np.r_[np.zeros(nv), weights])
            x0[doubtful] = (solution_map @ r0[doubtful][:, :, None])[:, :, 0]
            response[doubtful] = solution_map @ torque_rhs[doubtful]
        wheel_torques = share * torque[:, None]  # forward [N·m]
        braked = np.flatnonzero(cannot_roll & ~doubtful)
        if braked.size:  # they stand on their brakes, as analyze's (observative.hold_on_brakes)
            solved[braked], wheel_torques[braked], _, _ = hold_on_brakes(
                x0[braked], response[braked], np.r_[np.zeros(nv), weights], stance[braked], nv, tiny * 1e3)
        reactions = solved[:, nv:nv + 3 * nw].reshape(count, nw, 3) * stance[..., None]
        axis_sign = np.array([w.axis_sign for w in self.rover.wheels], dtype=float)
        accel_com = np.einsum("nij,nj->ni", jcom, solved[:, :nv])
        contradict = doubtful | (cannot_roll & (np.abs(target - accel0) > 1e-9))
        return {"reaction_N": reactions, "normal_N": reactions[:, :, 2],
                "drive_torque_Nm": axis_sign[None] * wheel_torques, "accel_com_m_s2": accel_com,
                "com_m": com, "contradict": contradict, "contact_rows": rows_all, "joint_accel": solved[:, :nv],
                "gravity": gravity}

    def _indicators(self, out, idx, stance, solution, geometry, weight_N) -> PoseIndicators:
        from .observative import NORMAL_TOLERANCE

        reactions, normals = solution["reaction_N"], solution["normal_N"]
        contradict = solution["contradict"].astype(bool)
        pulled = (stance & (normals < -NORMAL_TOLERANCE * weight_N)).any(axis=1) | contradict
        tangential = np.hypot(reactions[:, :, 0], reactions[:, :, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(stance, np.where(normals > 0, tangential / normals, np.inf), -np.inf)
        gravity = np.asarray(self.rover.model.gravity.linear, dtype=float)
        resultant = gravity[None] - solution["accel_com_m_s2"]
        from .stability import support_margins

        margin, tip = support_margins(geometry[0], stance, solution["com_m"], resultant)
        placed = ~pulled
        rows = idx[placed]
        out.reason[idx[~placed]] = np.where(contradict[~placed], 5, 4)
        out.placed[rows] = True
        out.wheels_in_contact[rows] = stance[placed].sum(axis=1)
        out.min_normal_N[rows] = np.min(np.where(stance, normals, np.inf), axis=1)[placed]
        out.max_drive_torque_Nm[rows] = np.max(np.abs(solution["drive_torque_Nm"]), axis=1)[placed]
        out.max_friction_ratio[rows] = np.max(ratio, axis=1)[placed]
        out.stability_margin_m[rows] = margin[placed]
        out.tip_over_margin_deg[rows] = tip[placed]
        out.normal_N[rows] = normals[placed]
        return out


def _subset(rest, idx):
    from .poses import Poses

    return Poses(*(getattr(rest, f.name)[idx] for f in dataclasses.fields(Poses)))


def _empty(count: int, nw: int, reason) -> PoseIndicators:
    nan = np.full(count, np.nan)
    return PoseIndicators(placed=np.zeros(count, bool), reason=np.asarray(reason, dtype=np.int8).copy(),
                          wheels_in_contact=np.zeros(count, np.int8), min_normal_N=nan.copy(),
                          max_drive_torque_Nm=nan.copy(), max_friction_ratio=nan.copy(),
                          stability_margin_m=nan.copy(), tip_over_margin_deg=nan.copy(),
                          normal_N=np.full((count, nw), np.nan), min_required_friction=nan.copy())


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


@dataclass(frozen=True)
class Dem:
    """An elevation model: the heightmap and, for a GeoTIFF, its georeferencing (CRS as WKT, affine transform of
    the cell corners, GDAL order), to write the map's bands in the same place."""

    heightmap: object
    source: str
    sha256: str
    crs_wkt: str | None = None
    transform: tuple | None = None


def read_dem(path) -> Dem:
    """A DEM from ``.npz`` (x_m, y_m, z_m), a CSV x_m,y_m,z_m on a regular grid, or a GeoTIFF / PDS / any raster
    rasterio reads (the optional ``dem`` extra), in a projected CRS with metres. NaN and no-data cells are holes.

    Raises:
        TerrainError: A file that is missing, unreadable, not a grid, empty or all holes, or in degrees.
        InputError: A raster without rasterio installed.
    """
    import hashlib
    from pathlib import Path

    from .errors import TerrainError
    from .terrain import Heightmap

    path = Path(path)
    if not path.is_file():
        raise TerrainError(path, "DEM file not found; give an .npz (x_m, y_m, z_m), a CSV x_m,y_m,z_m or a GeoTIFF")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if path.suffix.lower() in (".npz", ".csv", ".txt"):
        return Dem(Heightmap.from_file(path), str(path), digest)
    return _read_raster(path, digest)


def _read_raster(path, digest: str) -> Dem:
    from .errors import InputError, TerrainError
    from .terrain import Heightmap

    try:
        import rasterio
    except ImportError:
        raise InputError(f"{path}: reading a raster DEM needs rasterio; install it with "
                         "pip install 'rover-pin[dem]', or give an .npz or CSV heightmap") from None
    try:
        with rasterio.open(path) as source:
            crs = source.crs
            if crs is not None and crs.is_geographic:
                raise TerrainError(path, "is in geographic coordinates (degrees); reproject it to a projected CRS "
                                   "in metres first (e.g. gdalwarp -t_srs EPSG:32633)")
            band = source.read(1, masked=True).astype(float)
            transform = source.transform
    except TerrainError:
        raise
    except Exception as e:  # noqa: BLE001 - rasterio raises many kinds of errors
        raise TerrainError(path, f"cannot be read as a raster DEM ({type(e).__name__}: {e})") from e
    z = np.ma.filled(band, np.nan)
    if transform.b != 0 or transform.d != 0:
        raise TerrainError(path, "is a rotated raster; warp it to a north-up grid first")
    ny, nx = z.shape
    x = transform.c + transform.a * (np.arange(nx) + 0.5)
    y = transform.f + transform.e * (np.arange(ny) + 0.5)
    if transform.e < 0:  # north-up rasters list rows from north to south: y increasing for the heightmap
        y, z = y[::-1], z[::-1]
    if transform.a < 0:
        x, z = x[::-1], z[:, ::-1]
    return Dem(Heightmap(x, y, z, source=str(path)), str(path), digest, crs.to_wkt() if crs is not None else None,
               tuple(transform)[:6])


def grid(dem: Dem, region=None, step_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The cell centres (x (nx,), y (ny,)) [m] of a region ((x0, x1), (y0, y1)) of the DEM (default all of it), at
    ``step_m`` (default the DEM's own spacing).

    Raises:
        OptionError: A region off the map or empty, or a step below a tenth of the DEM's spacing.
    """
    hm = dem.heightmap
    spacing = float(min(np.min(np.diff(hm.x_m)), np.min(np.diff(hm.y_m))))
    (bx0, bx1), (by0, by1) = hm.bounds_m()
    (x0, x1), (y0, y1) = region if region is not None else ((bx0, bx1), (by0, by1))
    if not (bx0 <= x0 < x1 <= bx1 and by0 <= y0 < y1 <= by1):
        raise OptionError("region", (x0, x1, y0, y1), f"must lie within the DEM, x in [{bx0:g}, {bx1:g}] m and y in "
                          f"[{by0:g}, {by1:g}] m, with X0 < X1 and Y0 < Y1")
    step = spacing if step_m is None else float(step_m)
    if not (math.isfinite(step) and step >= spacing / 10):
        raise OptionError("step_m", step_m, f"must be at least a tenth of the DEM's spacing ({spacing / 10:g} m)")
    x = np.arange(x0, x1 + 1e-9 * step, step)
    y = np.arange(y0, y1 + 1e-9 * step, step)
    return x, y


@dataclass(frozen=True)
class TraversabilityMap:
    """A map's fields (arrays (headings, ny, nx), :data:`FIELDS`) and aggregates per cell (ny, nx)."""

    x_m: np.ndarray
    y_m: np.ndarray
    heading_deg: np.ndarray
    fields: dict
    aggregates: dict
    mu: float | None
    seconds: float
    solver: str
    workers: int = 0
    """Worker processes that solved the poses (0: this process)."""
    traction: str = "best"
    """What ``traversable`` judged friction by (:data:`TRACTIONS`)."""

    @property
    def poses(self) -> int:
        return int(self.fields["placed"].size)

    @property
    def judged_friction(self) -> np.ndarray:
        """(headings, ny, nx) the friction ``traversable`` judged [-]: min_required_friction under the best
        torques, else the split's max_friction_ratio; the best heading of a cell is the one needing least."""
        return self.fields["min_required_friction" if self.traction == "best" else "max_friction_ratio"]

    def summary(self) -> dict:
        """The counts and the worst poses (the ``map --json`` contract's numbers)."""
        f = self.fields
        placed, traversable = f["placed"], f["traversable"]
        ratio = np.where(placed, f["max_friction_ratio"], -np.inf)
        worst = None
        if placed.any():
            k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            worst = {"heading_deg": float(self.heading_deg[k[0]]), "x_m": float(self.x_m[k[2]]),
                     "y_m": float(self.y_m[k[1]]), "max_friction_ratio": float(ratio[k])}
        reasons = {name: int(np.sum(f["reason"] == code)) for code, name in REASONS.items()}
        return {"cells": int(placed[0].size), "poses": self.poses, "placed": int(placed.sum()),
                "traversable": int(traversable.sum()), "reasons": reasons,
                "poses_per_s": self.poses / max(self.seconds, 1e-9), "worst": worst, "solver": self.solver,
                "workers": self.workers}


def traversability_map(rover, dem: Dem, x_m, y_m, headings_deg, accel_m_s2: float = 0.0, mu: float | None = None,
                       weights=None, stiffness=None, jobs: int = 1, progress=None, rover_source=None,
                       traction: str = "best") -> TraversabilityMap:
    """The map of a rover over ``dem`` at the cell centres x_m × y_m [m] and headings [deg] (see the module
    docstring). ``progress(done, total)`` is called as poses are solved; ``jobs`` worker processes share them
    (``rover_source``: (urdf, com_shift_m, options) to rebuild the rover in each). ``traction`` (:data:`TRACTIONS`):
    whether ``traversable`` judges friction by the rover's own split or by the best torques.

    Raises:
        OptionError: ``traction`` is not one of :data:`TRACTIONS`.
    """
    import time

    if traction not in TRACTIONS:
        raise OptionError("traction", traction, f"choose one of {', '.join(TRACTIONS)}")

    from .poses import rigid

    started = time.perf_counter()
    x_m, y_m, headings = (np.asarray(a, dtype=float) for a in (x_m, y_m, headings_deg))
    nh, ny, nx = headings.size, y_m.size, x_m.size
    H, Y, X = np.meshgrid(np.radians(headings), y_m, x_m, indexing="ij")
    x, y, yaw = X.ravel(), Y.ravel(), H.ravel()
    reason = _off_map(rover, dem.heightmap, x, y, yaw)
    fields = {name: None for name in FIELDS}
    todo = np.flatnonzero(reason == 0)
    solver = "batched (rigid rover)" if rigid(rover) else "per pose (articulated rover)"
    local = dem.heightmap.local_frame()
    ox, oy = local.origin_m[:2]
    result, workers = _solve_poses(rover, local, x[todo] - ox, y[todo] - oy, yaw[todo], accel_m_s2, weights,
                                   stiffness, jobs, progress, rover_source, rigid(rover), traction)
    full = _empty(x.size, len(rover.wheels), reason)
    for name in _INDICATOR_NAMES:
        getattr(full, name)[todo] = getattr(result, name)
    for name in FIELDS:
        value = full.traversable(mu, traction) if name == "traversable" else getattr(full, name)
        fields[name] = value.reshape(nh, ny, nx)
    placed, ratio = fields["placed"], fields["max_friction_ratio"]
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a cell where no heading places the rover: NaN
        aggregates = {"best_friction_ratio": np.where(placed.any(axis=0), np.nanmin(np.where(placed, ratio, np.nan),
                                                                                     axis=0), np.nan),
                      "worst_friction_ratio": np.where(placed.any(axis=0), np.nanmax(np.where(placed, ratio, np.nan),
                                                                                      axis=0), np.nan),
                      "traversable_fraction": fields["traversable"].mean(axis=0),
                      "best_min_required_friction": np.nanmin(np.where(placed, fields["min_required_friction"], np.nan),
                                                              axis=0)}
    return TraversabilityMap(x_m, y_m, headings, fields, aggregates, mu, time.perf_counter() - started, solver,
                             workers, traction)


def _off_map(rover, heightmap, x, y, yaw) -> np.ndarray:
    """Reason 1 where a wheel's rim could reach beyond the DEM (its centre within a radius of the edge, level)."""
    (x0, x1), (y0, y1) = heightmap.bounds_m()
    out = np.zeros(x.size, np.int8)
    for wheel in rover.wheels:
        cx, cy = wheel.x_in_chassis_m, wheel.y_in_chassis_m
        wx = x + np.cos(yaw) * cx - np.sin(yaw) * cy
        wy = y + np.sin(yaw) * cx + np.cos(yaw) * cy
        reach = wheel.radius_m + 0.1 * abs(wheel.z_in_chassis_m)  # the tilt moves a centre by about z sin(tilt)
        inside = (wx - reach >= x0) & (wx + reach <= x1) & (wy - reach >= y0) & (wy + reach <= y1)
        out[~inside] = 1
    return out


def _solve_poses(rover, heightmap, x, y, yaw, accel, weights, stiffness, jobs, progress, rover_source, is_rigid,
                 traction):
    """(the indicators of the poses, the worker processes used: 0 when solved in this process)."""
    chunk = 4096 if is_rigid else 64
    if jobs > 1:  # at least one piece per worker
        chunk = max(1, min(chunk, math.ceil(x.size / jobs)))
    pieces = [slice(k, min(k + chunk, x.size)) for k in range(0, x.size, chunk)]
    if not pieces:
        return _empty(0, len(rover.wheels), np.zeros(0)), 0
    if jobs > 1 and len(pieces) > 1 and rover_source is not None:
        results = _on_workers(jobs, rover_source, heightmap, accel, weights, stiffness, is_rigid,
                              [(x[p], y[p], yaw[p]) for p in pieces], progress, x.size, traction)
        return _concatenate(results, len(rover.wheels)), min(jobs, len(pieces))
    solver = _Solver(rover, heightmap, accel, weights, stiffness, is_rigid, traction)
    results, done = [], 0
    for p in pieces:
        results.append(solver(x[p], y[p], yaw[p]))
        done += p.stop - p.start
        if progress:
            progress(done, x.size)
    return _concatenate(results, len(rover.wheels)), 0


class _Solver:
    """Solves a chunk of poses: batched for a rigid rover, pose by pose otherwise."""

    def __init__(self, rover, heightmap, accel, weights, stiffness, is_rigid, traction):
        self.rover, self.heightmap, self.accel, self.traction = rover, heightmap, accel, traction
        self.weights, self.stiffness, self.is_rigid = weights, stiffness, is_rigid
        self.batch = RestingReactions(rover, heightmap, weights, stiffness) if is_rigid else None

    def __call__(self, x, y, yaw) -> PoseIndicators:
        if self.is_rigid:
            return self.batch.solve(x, y, yaw, self.accel, self.traction)
        return self._one_by_one(x, y, yaw)

    def _one_by_one(self, x, y, yaw) -> PoseIndicators:
        from .errors import SpecificationError, TerrainContactError, TerrainError
        from .indicators import indicators_3d
        from .observative import ObservativeProblem

        out = _empty(x.size, len(self.rover.wheels), np.zeros(x.size))
        for k in range(x.size):
            try:
                problem = ObservativeProblem(self.rover, self.heightmap, x_m=x[k], y_m=y[k],
                                             yaw_deg=math.degrees(yaw[k]), stiffness=self.stiffness)
                result = problem.solve(accel_m_s2=self.accel, weights=self.weights)
            except TerrainError as e:
                out.reason[k] = 2 if "holes" in str(e) else 1
                continue
            except TerrainContactError as e:
                out.reason[k] = 4 if "rolls over" in str(e) else 3
                continue
            except SpecificationError:
                out.reason[k] = 5
                continue
            normals = np.array([w.normal_N for w in result.wheels])
            # the split lifted wheels of the rest pose and its mechanism then moves: no state of the split's to
            # tabulate (analyze refuses it: SplitCannotHoldError)
            split_cannot_hold = bool(problem.unheld_joints())
            best = None
            if self.traction == "best":  # the rest pose stands under the best torques, whatever the split lifts
                from .traction import min_required_friction

                try:
                    best = min_required_friction(problem, result)
                except RoverPinError:  # a mechanism its stance leaves free: no rest, not placed
                    out.reason[k] = 7
                    continue
            elif split_cannot_hold:
                out.reason[k] = 7
                continue
            elif any(w.in_contact and w.normal_N < 0 for w in result.wheels):
                out.reason[k] = 4
                continue
            ind = indicators_3d(result, self.rover)
            out.placed[k] = True
            out.wheels_in_contact[k] = sum(w.in_contact for w in result.wheels)
            out.min_normal_N[k] = ind["min_normal_N"]
            out.max_drive_torque_Nm[k] = max(abs(w.drive_torque_Nm) for w in result.wheels)
            out.max_friction_ratio[k] = ind["max_friction_ratio"]
            out.stability_margin_m[k] = np.nan if ind["stability_margin_m"] is None else ind["stability_margin_m"]
            out.tip_over_margin_deg[k] = np.nan if ind.get("tip_over_margin_deg") is None else ind["tip_over_margin_deg"]
            out.normal_N[k] = normals
            if best is not None:
                out.min_required_friction[k] = best.min_required_friction
                out.stability_margin_m[k], out.tip_over_margin_deg[k] = _rest_margins(problem, best)
                if split_cannot_hold:  # the split holds it at no friction; the loads are the best torques'
                    best_normals = np.where(problem.settled_stance, best.forces_in_contact_N[:, -1], 0.0)
                    out.max_friction_ratio[k] = np.inf
                    out.normal_N[k] = best_normals
                    out.min_normal_N[k] = float(np.min(best_normals[problem.settled_stance]))
                    out.max_drive_torque_Nm[k] = float(np.max(np.abs(best.drive_torques_Nm)))
                    out.wheels_in_contact[k] = int(problem.settled_stance.sum())
        return out


def _rest_margins(problem, best) -> tuple[float, float]:
    """(stability margin [m], tip-over margin [deg]) of the rest pose's stance under the best torques' motion
    (:func:`rover_pin.stability.support_margins`), not of the wheels the split lifted from it."""
    from .stability import support_margins

    kin = problem.kin
    stance = problem.settled_stance
    accel_com = kin.com_jacobian @ best.joint_accelerations + kin.com_drift
    gravity = np.asarray(problem.rover.model.gravity.linear, dtype=float)
    margin, tip = support_margins(kin.contact_points_in_world_m[None], stance[None], kin.com_in_world_m[None],
                                  (gravity - accel_com)[None])
    return float(margin[0]), float(tip[0])


def _concatenate(results, nw) -> PoseIndicators:
    return PoseIndicators(**{n: np.concatenate([getattr(r, n) for r in results]) for n in _INDICATOR_NAMES})


_WORKER = None


def _worker_start(parent_pid, rover_source, dem_arrays, accel, weights, stiffness, is_rigid, traction):
    global _WORKER
    from .commands.model import load_rover
    from .processes import die_with_parent, pool_worker_signals
    from .terrain import Heightmap

    die_with_parent(parent_pid)
    pool_worker_signals()
    urdf, shift, options = rover_source
    rover = load_rover(urdf, shift, **options)
    _WORKER = _Solver(rover, Heightmap(*dem_arrays), accel, weights, stiffness, is_rigid, traction)


def _worker_run(x, y, yaw):
    return _WORKER(x, y, yaw)


def _on_workers(jobs, rover_source, hm, accel, weights, stiffness, is_rigid, chunks, progress, total, traction):
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from .processes import deferred_signals
    from .studies.execution import ended_on_interrupt

    context = multiprocessing.get_context("spawn")  # no fork of a process that holds Pinocchio data
    results, done = [None] * len(chunks), 0
    with ProcessPoolExecutor(max_workers=min(jobs, len(chunks)), mp_context=context, initializer=_worker_start,
                             initargs=(os.getpid(), rover_source, (hm.x_m, hm.y_m, hm.z_m, hm.source, hm.origin_m),
                                       accel, weights, stiffness, is_rigid, traction)) as pool, ended_on_interrupt(pool):
        with deferred_signals():  # every worker registered with the pool before an interrupt is taken
            futures = {pool.submit(_worker_run, *chunk): n for n, chunk in enumerate(chunks)}
        for future in as_completed(futures):
            n = futures[future]
            results[n] = future.result()
            done += chunks[n][0].size
            if progress:
                progress(done, total)
    return results
