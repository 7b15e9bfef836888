"""The right-hand sides of many predictive runs of one planar rover in one evaluation, and their Jacobian.

Member b is its own :class:`~.dynamics.PredictiveModel` (its soil, drive and damping; the rover, terrain,
terramechanics model and kind of drive shared). Each member's equations of motion, in the world frame (x forward, z
up, pitch about +y):

    M(q) dv/dt = tau(t) - b(q, v) + sum_k L_k(q)^T phi_k + f_D,

with L_k = [J_x; J_z; J_wy] (3 x nv) the rows that map v to wheel k's centre velocity (x, z) [m/s] and to its angular
velocity about world +y [rad/s], and phi_k = (f_x, f_z [N], tau_y [N·m]) the soil's force at the centre and its torque
about +y (:func:`.dynamics.planar_soil_forces`; f = (F_t - R_c) t + F_n n and tau_y = -T_r). L_k comes from
Pinocchio's world-frame joint Jacobian J^0 of the wheel joint, whose rows give the spatial velocity (v_O, omega) of the
wheel body at the world origin O; at the centre C, v_C = v_O + omega x C, so

    J_x = J^0_vx + C_z J^0_wy - C_y J^0_wz,    J_z = J^0_vz + C_y J^0_wx - C_x J^0_wy,    J_wy = J^0_wy,

and by virtual work the same rows map phi_k to generalized forces. With couplings (``<mimic>``) or prescribed wheel
speeds (a speed drive), v = G u + g(t) and G^T M G du/dt = G^T (tau - b + sum_k L_k^T phi_k + f_D - M dg/dt). A
torque drive gives tau (on the wheel joints); a speed drive gives g(t) (:meth:`.drive.SpeedDrive.omega` on the
wheel joints, tau = 0 there: its motor torques are what holds the speeds, M a + b - sum_k L_k^T phi_k - f_D on the
wheel joints, with a = G du/dt + dg/dt) and the drawbar f_D = J_R^T (-D, 0, 0), the horizontal load D [N] pulling
the chassis root's origin R backward (J_R the rows of R's world velocity). This is the model of
:class:`.dynamics.PredictiveModel` (ABA or RNEA with the soil wrenches) computed a second way, from M (CRBA), b and
the Jacobians; ``tests/test_batch.py`` checks that both give the same accelerations.

Jacobian (for the W-method of :mod:`.batch`). The stiffness sits in the soil forces: the vertical soil mode, and the
slip at low speed. With s_k = (z, v_t, v_n, omega_y) wheel k's soil inputs (sinkage z = r - d [m], v_t = t · v_C,
v_n = n · v_C [m/s], spin [rad/s]),

    d(du/dt)/du  ~ (G^T M G)^-1 G^T sum_k L_k^T (dphi_k/ds_k)(ds_k/dv_k) L_k G,
    d(du/dt)/ddq ~ (G^T M G)^-1 G^T sum_k L_k^T (dphi_k/dz_k)(-n^T [J_x; J_z]),     d(dq/dt)/du = G,

with dphi/ds by forward differences of the soil model alone in z, v_t and omega_y, exactly in v_n (it enters only
through the damping, dF_n/dv_n = -c_z), and M, b, L held fixed (they change slowly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..contact import wheel_terrain
from ..errors import OptionError
from ..terramechanics.soil_columns import soil_columns, soil_of_states
from .dynamics import PredictiveModel, WheelSoilState, planar_soil_forces

SOIL_STEPS = (1e-7, 1e-6, float("nan"), 1e-5)
"""Forward-difference steps of the soil inputs (z [m], v_t [m/s], v_n (none: exact), omega_y [rad/s]) for W."""


@dataclass(frozen=True, eq=False)
class BatchEvaluation:
    """One evaluation of the members ``members`` (arrays over them; per wheel (members, wheels)).

    ``dy`` is dy/dt for y = [dq, u]; ``q``, ``v`` the configurations and joint velocities; ``state`` the soil state
    of every wheel (a :class:`.dynamics.WheelSoilState` of (members, wheels) arrays); ``rows`` the L_k (members,
    wheels, 3, nv); ``mass_inverse`` (G^T M G)^-1; ``soil_inputs`` the s_k (members, wheels, 4); ``com_jacobian``
    d(v_COM)/dv (members, 3, nv) in the world frame; ``motor_torques_Nm`` (members, wheels) each wheel's drive torque
    about its URDF axis [N·m], given (torque drive) or realised (speed drive), as
    :meth:`.dynamics.PredictiveModel.motor_torques`.
    """

    members: np.ndarray
    dy: np.ndarray
    q: np.ndarray
    v: np.ndarray
    state: WheelSoilState
    rows: np.ndarray
    mass_inverse: np.ndarray
    soil_inputs: np.ndarray
    com_jacobian: np.ndarray
    motor_torques_Nm: np.ndarray


class BatchModel:
    """The members' right-hand sides, evaluated together (module docstring). Build it after settling each member
    (settling sets the members' damping).

    Raises:
        OptionError: Members of different rovers, terrains or terramechanics models, a 3-D member, a drive other
            than a torque or speed drive, torque and speed drives in one batch, or soils that cannot share columns.
    """

    def __init__(self, models: list[PredictiveModel]):
        import pinocchio as pin

        first = models[0]
        self.speed = first.drive.prescribes_wheel_speeds
        for m in models:
            if m.spatial or not getattr(m.drive, "batches", False) or (
                    set(m.prescribed.tolist()) != (set(m.wheel_v.tolist()) if self.speed else set())):
                raise OptionError("models", type(m).__name__,
                                  "a batch takes planar models with a torque or speed drive")
            if m.drive.prescribes_wheel_speeds != self.speed:
                raise OptionError("models", type(m.drive).__name__, "the members of a batch share one kind of drive")
            if getattr(m, "multi_pass", False):
                raise OptionError("models", m.rover.name, "a batch runs every wheel on virgin soil (no multi-pass); "
                                  "run multi-pass models one at a time")
            if m.rover is not first.rover or m.terrain is not first.terrain or m.model != first.model:
                raise OptionError("models", m.rover.name, "every member of a batch shares one rover, terrain and model")
        self.pin, self.models, self.first = pin, models, first
        self.size = len(models)
        rover = first.rover
        self.model, self.data = rover.model, rover.new_data()
        soils = [m.soil for m in models]
        self.soil = first.soil if all(s == first.soil for s in soils) else soil_columns(soils)
        self.damping_Ns_m = np.array([m.damping_Ns_m for m in models])
        self.G, self.identity = first.G, first.identity
        nv = self.model.nv
        self.masks = np.zeros((len(rover.wheels), nv))
        for k, wheel in enumerate(rover.wheels):
            for j in self.model.supports[wheel.joint_id]:
                joint = self.model.joints[j]
                if j:
                    self.masks[k, joint.idx_v:joint.idx_v + joint.nv] = 1.0
        self.torque_table = None if self.speed else self._torque_table()
        self.wheel_columns = [self.model.joints[j].idx_v for j in first.wheel_joint_ids]  # each wheel's own velocity
        if self.speed:
            self._speed_table()

    def _torque_table(self):
        """(times, totals, weights (B, wheels)) when every member splits the same total torque T(t); else None."""
        drives = [m.drive for m in self.models]
        d0 = drives[0]
        if all(d.torques_Nm.ndim == 1 and np.array_equal(d.times_s, d0.times_s) and np.array_equal(
                d.torques_Nm, d0.torques_Nm) for d in drives):
            return d0.times_s, d0.torques_Nm, np.array([d.weights for d in drives])
        return None

    def _speed_table(self) -> None:
        """Each member's prescribed wheel speeds (:meth:`.drive.SpeedDrive.omega`: a C1 cubic ramp from start_s over
        ramp_s to the target) and drawbar, as arrays over the members."""
        drives = [m.drive for m in self.models]
        nw = len(self.first.wheel_v)
        self.ramp_start_s = np.array([d.start_s for d in drives])
        self.ramp_s = np.array([d.ramp_s for d in drives])
        self.target_rad_s = np.array([np.broadcast_to(d.omega_rad_s if d.wheel_omegas_rad_s is None else
                                                      np.asarray(d.wheel_omegas_rad_s, float), (nw,)) for d in drives])
        self.drawbar_N = np.array([d.drawbar_N for d in drives], dtype=float)
        mask = np.zeros(self.model.nv)
        for j in self.model.supports[1]:  # the chassis root joint's own columns
            if j:
                joint = self.model.joints[j]
                mask[joint.idx_v:joint.idx_v + joint.nv] = 1.0
        self.root_mask = mask

    def prescribed(self, t, members) -> tuple[np.ndarray, np.ndarray]:
        """(g, dg/dt), each (members, nv): the prescribed wheel speeds [rad/s] and their rates at times t [s]."""
        first = self.first
        g, gd = np.zeros((2, len(members), self.model.nv))
        if not self.speed:
            return g, gd
        ramp = self.ramp_s[members]
        x = (np.asarray(t, float) - self.ramp_start_s[members]) / ramp
        inside = (x > 0.0) & (x < 1.0)
        shape = np.where(x >= 1.0, 1.0, np.where(inside, 3 * x * x - 2 * x ** 3, 0.0))
        rate = np.where(inside, (6 * x - 6 * x * x) / ramp, 0.0)
        target = self.target_rad_s[members] * first.axis_signs
        g[:, first.wheel_v], gd[:, first.wheel_v] = target * shape[:, None], target * rate[:, None]
        return g, gd

    def _drawbar(self, jacobians, members) -> np.ndarray | None:
        """f_D (members, nv) = J_R^T (-D, 0, 0) [N]: the drawbar D at the chassis root's origin R, whose world x
        velocity is J^0_vx + R_z J^0_wy - R_y J^0_wz over the root joint's columns (R from J^0 as the wheel centres:
        its pitch column is (R x a, a) with a = y). None without a drawbar."""
        if not self.speed or not np.any(self.drawbar_N[members]):
            return None
        pitch = int(np.flatnonzero((self.root_mask > 0) & (np.abs(jacobians[0, 4]) > 0.5))[0])
        root_z = -jacobians[:, 0, pitch] / jacobians[:, 4, pitch]
        row_x = (jacobians[:, 0] + root_z[:, None] * jacobians[:, 4]) * self.root_mask
        return -self.drawbar_N[members][:, None] * row_x

    def drive_torques(self, t, members) -> np.ndarray:
        """(members, nv) generalized drive forces tau at the members' times t [s] (zero for speed drives)."""
        first = self.first
        tau = np.zeros((len(members), self.model.nv))
        if self.speed:
            return tau
        if self.torque_table is not None:
            times, totals, weights = self.torque_table
            tau[:, first.wheel_v] = first.drive_signs * np.interp(t, times, totals)[:, None] * weights[members]
            return tau
        for row, (b, time_s) in enumerate(zip(members, t)):
            tau[row] = self.models[b].drive_torques(float(time_s))
        return tau

    def evaluate(self, t, q_ref, y, members) -> BatchEvaluation:
        """dy/dt and the soil state of the members ``members`` at times t (members,), q = q_ref (+) dq, y = [dq, u]."""
        pin, m, d, first = self.pin, self.model, self.data, self.first
        count, nv, nw = len(members), m.nv, len(first.wheel_joint_ids)
        u = y[:, nv:]
        v = u if self.identity else u @ self.G.T
        if self.speed:
            g, gd = self.prescribed(t, members)
            v = v + g
        q = np.empty((count, m.nq))
        jacobians, mass, bias = np.empty((count, 6, nv)), np.empty((count, nv, nv)), np.empty((count, nv))
        com = np.empty((count, 3, nv))
        integrate, terms = pin.integrate, pin.computeAllTerms
        for row in range(count):  # Pinocchio per member: its configuration, J^0, M, b and d(v_COM)/dv
            q[row] = q_row = integrate(m, q_ref[row], y[row, :nv])
            terms(m, d, q_row, v[row])
            jacobians[row], mass[row], bias[row], com[row] = d.J, d.M, d.nle, d.Jcom
        mass = np.triu(mass) + np.swapaxes(np.triu(mass, 1), 1, 2)  # CRBA fills the upper triangle
        centers = self._centers(jacobians)
        rows = self._rows(jacobians, centers)
        wheel_v = np.einsum("bkin,bn->bki", rows, v)
        under = wheel_terrain(first.terrain, centers[:, :, [0, 2]].reshape(-1, 2))
        tangents = under.tangents_in_world.reshape(count, nw, 2)
        normals = under.normals_in_world.reshape(count, nw, 2)
        inputs = np.stack([first.radii - under.distances_m.reshape(count, nw),
                           np.einsum("bki,bki->bk", wheel_v[..., :2], tangents),
                           np.einsum("bki,bki->bk", wheel_v[..., :2], normals), wheel_v[..., 2]], axis=-1)
        soil = self._soil(members)
        state = planar_soil_forces(soil, first.radii, first.groups, self.damping_Ns_m[members], *np.moveaxis(
            inputs, -1, 0), first.model)
        state = WheelSoilState(*state, tangents, normals, centers[:, :, [0, 2]])
        phi = self._wrench(state)
        tau = self.drive_torques(t, members)
        external = np.einsum("bkin,bki->bn", rows, phi)  # sum_k L_k^T phi_k (+ f_D)
        drawbar = self._drawbar(jacobians, members)
        if drawbar is not None:
            external += drawbar
        generalized = tau - bias + external
        if self.identity:
            mass_inverse = np.linalg.inv(mass)
            du = np.einsum("bij,bj->bi", mass_inverse, generalized)
        else:
            mass_inverse = np.linalg.inv(np.einsum("ni,bnm,mj->bij", self.G, mass, self.G))
            if self.speed:  # G^T (... - M dg/dt)
                generalized = generalized - np.einsum("bij,bj->bi", mass, gd)
            du = np.einsum("bij,bj->bi", mass_inverse, generalized @ self.G)
        if self.speed:  # the torques that hold the prescribed speeds: M a + b - sum_k L_k^T phi_k - f_D
            a = du @ self.G.T + gd
            motor = (np.einsum("bij,bj->bi", mass, a) + bias - external)[:, first.wheel_v]
        else:
            motor = tau[:, first.wheel_v]
        return BatchEvaluation(np.asarray(members), np.concatenate([v, du], axis=1), q, v, state, rows, mass_inverse,
                               inputs, com, motor)

    def _soil(self, members):
        return soil_of_states(self.soil, np.asarray(members))

    def _centers(self, jacobians) -> np.ndarray:
        """The wheel centres (members, wheels, 3) [m] in the world frame, from each wheel joint's own column of J^0.

        A revolute joint about the unit axis a through its origin p moves the body with omega = a and, at the world
        origin O, v_O = omega x (O - p) = p x a: its column of J^0 is (p x a, a). A planar rover's wheel axes are
        +-y (a = (0, a_y, 0), a_y = +-1), so p x a = (-p_z a_y, 0, p_x a_y) gives p_x and p_z (any point of the axis
        has them; y is left 0, which the planar rows below never use, J^0_wx = J^0_wz = 0).
        """
        axis_y = jacobians[:, 4, self.wheel_columns]
        centers = np.zeros(axis_y.shape + (3,))
        centers[..., 0] = jacobians[:, 2, self.wheel_columns] / axis_y
        centers[..., 2] = -jacobians[:, 0, self.wheel_columns] / axis_y
        return centers

    def _rows(self, jacobians, centers) -> np.ndarray:
        """L_k (members, wheels, 3, nv) from J^0 (members, 6, nv) and the centres (members, wheels, 3)."""
        jk = jacobians[:, None] * self.masks[None, :, None, :]  # each wheel's own supporting columns
        cx, cy, cz = (centers[..., i, None] for i in range(3))
        jx = jk[:, :, 0] + cz * jk[:, :, 4] - cy * jk[:, :, 5]
        jz = jk[:, :, 2] + cy * jk[:, :, 3] - cx * jk[:, :, 4]
        return np.stack([jx, jz, jk[:, :, 4]], axis=2)

    @staticmethod
    def _wrench(state: WheelSoilState) -> np.ndarray:
        """phi = (f_x, f_z, tau_y) (members, wheels, 3): f = (F_t - R_c) t + F_n n, tau_y = -T_r."""
        net, t, n = state.traction_N - state.compaction_resistance_N, state.tangents_in_world, state.normals_in_world
        return np.stack([net * t[..., 0] + state.normal_N * n[..., 0], net * t[..., 1] + state.normal_N * n[..., 1],
                         -state.resisting_torque_Nm], axis=-1)

    def jacobian(self, ev: BatchEvaluation) -> np.ndarray:
        """(members, ny, ny) approximate d(dy/dt)/dy at the evaluation ``ev`` (module docstring)."""
        first = self.first
        count, nw, _ = ev.soil_inputs.shape
        nv = self.model.nv
        steps = np.array(SOIL_STEPS)
        moved = (0, 1, 3)  # z, v_t, omega_y by differences; v_n exactly (below)
        perturbed = np.repeat(ev.soil_inputs[None], len(moved), axis=0)  # (3, members, wheels, 4)
        for row, p in enumerate(moved):
            perturbed[row, :, :, p] += steps[p]
        perturbed = perturbed.reshape(len(moved) * count, nw, 4)
        tiled = np.tile(ev.members, len(moved))
        state = planar_soil_forces(self._soil(tiled), first.radii, first.groups, self.damping_Ns_m[tiled],
                                   *np.moveaxis(perturbed, -1, 0), first.model)
        frames = (np.tile(ev.state.tangents_in_world, (len(moved), 1, 1)),
                  np.tile(ev.state.normals_in_world, (len(moved), 1, 1)),
                  np.tile(ev.state.centers_in_world, (len(moved), 1, 1)))
        phi = self._wrench(WheelSoilState(*state, *frames)).reshape(len(moved), count, nw, 3)
        base = self._wrench(ev.state)
        dphi = np.empty((count, nw, 3, 4))  # (members, wheels, phi, s)
        dphi[..., list(moved)] = np.moveaxis((phi - base[None]) / steps[list(moved), None, None, None], 0, -1)
        # v_n enters only through the damping, F_n += c_z dz/dt with dz/dt = -v_n (zero where F_n is clamped at 0)
        normals = ev.state.normals_in_world
        pushing = (ev.state.normal_N > 0.0) & (ev.state.sinkage_m > 0.0)
        dfn = np.where(pushing, -self.damping_Ns_m[ev.members], 0.0)
        dphi[..., 0, 2], dphi[..., 1, 2], dphi[..., 2, 2] = dfn * normals[..., 0], dfn * normals[..., 1], 0.0
        tn = np.zeros((count, nw, 3, 3))  # ds/d(v_x, v_z, omega_y) for s = (v_t, v_n, omega_y)
        tn[:, :, 0, :2], tn[:, :, 1, :2], tn[:, :, 2, 2] = ev.state.tangents_in_world, normals, 1.0
        dphi_dw = np.einsum("bkis,bksj->bkij", dphi[..., 1:], tn)
        dz_dq = -np.einsum("bki,bkin->bkn", normals, ev.rows[:, :, :2])
        stiff_v = np.einsum("bkin,bkij,bkjm->bnm", ev.rows, dphi_dw, ev.rows)
        stiff_q = np.einsum("bkin,bki,bkm->bnm", ev.rows, dphi[..., 0], dz_dq)
        nu = ev.mass_inverse.shape[1]
        out = np.zeros((count, nv + nu, nv + nu))
        out[:, :nv, nv:] = self.G
        if self.identity:
            out[:, nv:, :nv] = ev.mass_inverse @ stiff_q
            out[:, nv:, nv:] = ev.mass_inverse @ stiff_v
        else:
            out[:, nv:, :nv] = ev.mass_inverse @ (self.G.T @ stiff_q)
            out[:, nv:, nv:] = ev.mass_inverse @ (self.G.T @ stiff_v @ self.G)
        return out
