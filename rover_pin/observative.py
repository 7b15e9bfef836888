"""Observative analysis: the terrain reactions that keep every wheel rolling without slip or penetration.

Two problems (paper, Section 3):

* **accel** (Eq. 18): the forward acceleration of the COM along the terrain is given [m/s^2]. The unknowns are the
  joint accelerations, the reactions and the total drive torque T, distributed over the wheels by a split.
* **torque** (Eq. 13): the total drive torque T [N·m] is given and distributed by the split. The unknowns are the
  joint accelerations and the reactions; the acceleration follows.

The KKT system solved here, with unknowns x = [a (nv); lambda_t; lambda_n; mu (couplings); T (accel mode only)]:

    M a - A^T lambda - C^T mu - S^T w T = -b + Q_ext  (dynamics; b = Coriolis + gravity; Q_ext = sum J_P^T f of the
                                                      external loads, see :mod:`rover_pin.loads`)
    A a = -drift                                      (no slip, no penetration)
    C a = 0                                           (mimic couplings)
    B a = accel - drift_B                             (accel mode: the required motion)

**Signs of the multipliers** (the result's fields): ``lambda_t`` [N] is the ground's force on the wheel along the
contact tangent t, > 0 when the ground pushes the wheel forward along the terrain; ``lambda_n`` [N] is along the
normal n, > 0 when the ground pushes the wheel away from the terrain; ``mu`` [N·m] is the coupling torque on a
follower joint about its axis (-multiplier · mu acts on the leader). ``T`` [N·m] is the total drive torque in the
forward-rolling sense; each wheel receives ``drive_torque = axis_sign * w_i * T`` about its URDF joint axis, with
sum(w) = 1.

The system is solved by SVD. When it is rank deficient (coupled wheels, left/right pairs in the plane, three or more
axles on one rigid chassis), the minimum-norm solution is returned and each reaction is flagged determinate only if
it is the same in every solution; linear combinations (per-axle totals) are flagged the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .contact import ContactKinematics, contact_kinematics, settle, settle_unilateral, touch_tolerances_m
from .errors import OptionError, SpecificationError, SplitError, TerrainContactError, TerrainError
from .model import Rover, axles
from .terrain import Plane, Surface

from .limits import ACCEL_M_S2, TORQUE_NM, check_accel, check_position, check_speed, check_torque
from .kkt import DETERMINACY_TOLERANCE, KKT, RANK_TOLERANCE, assemble  # noqa: F401 - tolerances re-exported
CONSISTENCY_TOLERANCE = 1e-7
"""Largest relative KKT residual accepted; above it the specifications contradict each other [-]."""


@dataclass(frozen=True)
class WheelReaction:
    """Reaction at one wheel's contact point (see the module docstring for the signs).

    Attributes:
        joint: Wheel joint name.
        x_m: Contact point x in the world frame [m].
        radius_m: Wheel radius [m].
        tangential_N: Ground force along the terrain tangent [N], > 0 pushing the wheel forward.
        normal_N: Ground force along the terrain normal [N], > 0 pushing the wheel out of the ground.
        friction_ratio: Required friction |tangential| / normal [-]; inf if normal <= 0 (the wheel would lift).
        drive_torque_Nm: Drive torque about the wheel joint's URDF axis [N·m].
        tangential_determinate: Whether the tangential reaction is determined by the model.
        normal_determinate: Whether the normal reaction is determined by the model.
        contact_angle_rad: Surface angle at the contact [rad], > 0 uphill.
        in_contact: Whether the wheel is in the rover's stance (a lifted wheel carries nothing).
        gap_m: The lifted wheel's gap to the terrain [m] (0 in contact).
    """

    joint: str
    x_m: float
    radius_m: float
    tangential_N: float
    normal_N: float
    friction_ratio: float
    drive_torque_Nm: float
    tangential_determinate: bool
    normal_determinate: bool
    contact_angle_rad: float
    in_contact: bool = True
    gap_m: float = 0.0


@dataclass(frozen=True)
class AxleReaction:
    """Per-axle totals of wheels that share an axle position (what the planar model determines).

    Attributes:
        x_m: Mean contact x of the axle's wheels in the world frame [m].
        joints: Its wheel joints.
        tangential_N: Sum of tangential reactions [N].
        normal_N: Sum of normal reactions [N].
        tangential_determinate: Whether the sum is determined.
        normal_determinate: Whether the sum is determined.
    """

    x_m: float
    joints: tuple
    tangential_N: float
    normal_N: float
    tangential_determinate: bool
    normal_determinate: bool


@dataclass(frozen=True, eq=False)
class ObservativeResult:
    """Frozen result of an observative solve.

    Attributes:
        rover: Rover name.
        mode: "accel" (Eq. 18) or "torque" (Eq. 13).
        accel_m_s2: Forward acceleration of the COM along the terrain [m/s^2] (given or resulting).
        total_torque_Nm: Total drive torque in the forward-rolling sense [N·m] (resulting or given).
        slope_deg: Surface slope [deg] (> 0 uphill), or the mean contact angle on a profile.
        speed_m_s: Forward speed of the COM [m/s].
        wheels: Reactions per wheel, front to rear.
        axles: Totals per axle, front to rear.
        coupling_torques_Nm: Multipliers of the mimic couplings [N·m].
        joint_accelerations: a = dv/dt (nv).
        kkt_residual: Relative residual ||K x - r|| / ||r|| of the KKT solve [-].
        rank_deficiency: Dimension of the KKT null space (0 when everything is determined).
        weights: Torque split w per wheel (sum 1).
        q: Configuration.
        v: Velocity.
        kinematics: The contact kinematics used.
        external_forces: The external loads besides gravity and the terrain (:mod:`rover_pin.loads`).
        warnings: (code, message) pairs: what the caller should know about this result (see :meth:`to_dict`).
    """

    rover: str
    mode: str
    accel_m_s2: float
    total_torque_Nm: float
    slope_deg: float
    speed_m_s: float
    wheels: tuple
    axles: tuple
    coupling_torques_Nm: tuple
    joint_accelerations: np.ndarray
    kkt_residual: float
    rank_deficiency: int
    weights: np.ndarray
    q: np.ndarray
    v: np.ndarray
    kinematics: ContactKinematics = field(repr=False)
    external_forces: tuple = ()
    warnings: tuple = ()

    @property
    def chassis_pitch_accel_rad_s2(self) -> float:
        """Pitch acceleration of the chassis [rad/s^2], > 0 nose down; nonzero when the wheels cannot hold the pitch
        (a single axle, or free passive joints)."""
        return float(self.joint_accelerations[2])

    def passive_joint_accelerations(self, rover: Rover) -> dict:
        """Accelerations of the passive joints [rad/s^2]: nonzero where the mechanism is not in equilibrium."""
        return {name: float(self.joint_accelerations[rover.model.joints[rover.model.getJointId(name)].idx_v])
                for name in rover.passive_joints}

    def tangential_N(self) -> np.ndarray:
        """Tangential reactions per wheel [N]."""
        return np.array([w.tangential_N for w in self.wheels])

    def normal_N(self) -> np.ndarray:
        """Normal reactions per wheel [N]."""
        return np.array([w.normal_N for w in self.wheels])

    def to_dict(self) -> dict:
        """The JSON contract of ``rover-pin analyze --json`` (without indicators)."""
        return {
            "rover": self.rover,
            "mode": self.mode,
            "accel_m_s2": self.accel_m_s2,
            "total_torque_Nm": self.total_torque_Nm,
            "slope_deg": self.slope_deg,
            "speed_m_s": self.speed_m_s,
            "wheels": [
                {"joint": w.joint, "x_m": w.x_m, "radius_m": w.radius_m, "tangential_N": w.tangential_N,
                 "normal_N": w.normal_N, "friction_ratio": w.friction_ratio, "drive_torque_Nm": w.drive_torque_Nm,
                 "tangential_determinate": w.tangential_determinate, "normal_determinate": w.normal_determinate,
                 "contact_angle_rad": w.contact_angle_rad, "in_contact": w.in_contact, "gap_m": w.gap_m}
                for w in self.wheels
            ],
            "wheels_in_contact": sum(w.in_contact for w in self.wheels),
            "stance": [w.joint for w in self.wheels if w.in_contact],
            "axles": [
                {"x_m": a.x_m, "joints": list(a.joints), "tangential_N": a.tangential_N, "normal_N": a.normal_N,
                 "tangential_determinate": a.tangential_determinate, "normal_determinate": a.normal_determinate}
                for a in self.axles
            ],
            "coupling_torques_Nm": list(self.coupling_torques_Nm),
            "chassis_pitch_accel_rad_s2": self.chassis_pitch_accel_rad_s2,
            "kkt_residual": self.kkt_residual,
            "rank_deficiency": self.rank_deficiency,
            "geometry_mismatch_m": float(max((abs(g) for g, w in zip(self.kinematics.gaps_m, self.wheels)
                                              if w.in_contact), default=0.0)),
            "external_forces": [f.to_dict() for f in self.external_forces],
            "warnings": [{"code": code, "message": message} for code, message in self.warnings],
        }


def split_weights(rover: Rover, alpha: float | None = None, split=None) -> np.ndarray:
    """Torque split as weights per wheel (front to rear), summing to 1.

    Args:
        alpha: Two-axle ratio T_rear = alpha · T_front (Eq. 26): front axle 1/(1+alpha), rear alpha/(1+alpha),
            shared equally by the wheels of an axle.
        split: Ratios per wheel (front to rear) or per axle; normalised by their sum.

    Default: equal torque on every wheel.

    Raises:
        SplitError: alpha = -1, a split summing to zero, alpha on a rover without exactly two axles, or a split
            whose length matches neither the wheels nor the axles.
    """
    groups = axles(rover)
    n = len(rover.wheels)
    if alpha is not None and split is not None:
        raise SplitError(split, "give either alpha or a split, not both")
    if alpha is not None:
        alpha = float(alpha)
        if not math.isfinite(alpha):
            raise SplitError(alpha, "alpha must be finite")
        if len(groups) != 2:
            raise SplitError(alpha, f"alpha needs exactly two axles but the rover has {len(groups)}; use a split "
                             "with one ratio per wheel")
        split = [1.0, alpha]
    if split is None:
        return np.full(n, 1.0 / n)
    ratios = np.asarray([float(s) for s in split])
    if not np.all(np.isfinite(ratios)):
        raise SplitError(list(split), "ratios must be finite")
    if ratios.size == n:
        per_wheel = ratios
    elif ratios.size == len(groups):
        per_wheel = np.zeros(n)
        for ratio, group in zip(ratios, groups):
            per_wheel[group] = ratio / len(group)
    else:
        raise SplitError(list(split), f"give {n} ratios (one per wheel, front to rear) or {len(groups)} "
                         "(one per axle)")
    total = per_wheel.sum()
    if abs(total) < 1e-12 * max(1.0, np.abs(per_wheel).max()):
        raise SplitError(list(split), "the ratios sum to zero (alpha = -1), so no total torque can be split; "
                         "choose another ratio")
    return per_wheel / total


def stance_shares(weights, stance) -> np.ndarray:
    """The torque split (..., n_wheels) over a stance (bool per wheel): a lifted wheel takes no share of the drive
    torque (it would only spin up), the others' shares renormalised to the same total (the split as given where
    the stance has no share at all, or every wheel touches). Planar and 3-D."""
    weights = np.asarray(weights, dtype=float)
    stance = np.asarray(stance, bool)
    if stance.all():
        return weights
    loaded = weights * stance
    total = loaded.sum(axis=-1, keepdims=True)
    return np.where(np.abs(total) < 1e-12, weights, loaded / np.where(np.abs(total) < 1e-12, 1.0, total))


def coupling_rows(rover: Rover) -> np.ndarray:
    """Rows C of the mimic couplings, C v = v_follower - multiplier · v_leader = 0; (n_couplings, nv)."""
    rows = np.zeros((len(rover.couplings), rover.model.nv))
    for k, c in enumerate(rover.couplings):
        rows[k, c.idx_v_follower] += 1.0
        rows[k, c.idx_v_leader] -= c.multiplier
    return rows


def check_values(mode: str, values) -> None:
    """Refuse accelerations or torques that are not finite or outside their physical range (:mod:`.limits`)."""
    values = np.asarray(values, dtype=float)
    limit = ACCEL_M_S2 if mode == "accel" else TORQUE_NM
    bad = values[~(np.abs(values) <= limit)]
    if bad.size:
        check = check_accel if mode == "accel" else check_torque
        check("accel_m_s2" if mode == "accel" else "torque_Nm", bad.ravel()[0])


class ObservativeProblem:
    """An observative problem at one state: settle once, then solve for many accelerations, torques or splits.

    Args:
        rover: The rover.
        terrain: The terrain (default flat).
        speed_m_s: Forward speed of the COM along the terrain [m/s].
        x_m: Abscissa of the chassis root [m].
        q: A configuration to use instead of settling (the wheels must touch the terrain).
        couplings: Impose the URDF's <mimic> couplings (default). Without them, coupled wheels are driven
            independently by the split; use this where coupled wheels cannot all roll without slip (a coupled
            rigid pair at different contact angles on a curved profile).
        external_forces: :class:`~rover_pin.loads.ExternalForce` loads (a drawbar, ...) besides gravity and the
            terrain; the terrain's reactions then carry them too.
    """

    def __init__(self, rover: Rover, terrain: Surface | None = None, speed_m_s: float = 0.0, x_m: float = 0.0,
                 q=None, couplings: bool = True, external_forces=(), stance=None):
        self.rover = rover
        self.terrain = Plane(0.0) if terrain is None else terrain
        self.speed_m_s = check_speed("speed_m_s", speed_m_s)
        if q is None:
            try:
                q = settle(rover, self.terrain, check_position("x_m", x_m))
            except (TerrainContactError, TerrainError) as first:  # not every wheel can touch (a wheel over a dip
                # finds no single ground point on the way): the stance a rigid rover really takes
                if rover.passive_joints or self.speed_m_s != 0.0:
                    raise
                try:
                    q, gaps = settle_unilateral(rover, self.terrain, x_m)
                    stance = np.abs(gaps) <= touch_tolerances_m(rover)
                except (TerrainContactError, TerrainError):
                    raise first from None
        q = np.asarray(q, dtype=float)
        self.stance = np.ones(len(rover.wheels), bool) if stance is None else np.asarray(stance, bool).copy()
        """The wheels that touch the terrain (all, unless the settle had to lift some: unilateral contact)."""
        kin = contact_kinematics(rover, self.terrain, q)
        self.couplings = coupling_rows(rover) if couplings else np.zeros((0, rover.model.nv))
        if self.speed_m_s != 0.0:
            lhs = np.vstack([kin.rows, self.couplings, kin.forward_row[None, :]])
            rhs = np.zeros(lhs.shape[0])
            rhs[-1] = self.speed_m_s
            v = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
            mismatch = float(np.linalg.norm(lhs @ v - rhs)) / abs(self.speed_m_s)
            if mismatch > CONSISTENCY_TOLERANCE:
                raise SpecificationError(mismatch, self._contradiction())
            kin = contact_kinematics(rover, self.terrain, q, v)
        self.kin = kin
        nv, nw, nc = rover.model.nv, len(rover.wheels), self.couplings.shape[0]
        self.nv, self.nw, self.nc = nv, nw, nc
        self.selection = np.zeros((nv, nw))  # S^T with axis signs: generalized force of a forward drive torque
        for i, wheel in enumerate(rover.wheels):
            self.selection[wheel.idx_v, i] = wheel.axis_sign
        self.axle_groups = axles(rover)
        angles = np.arctan2(kin.tangents_in_world[:, 1], kin.tangents_in_world[:, 0])
        self.contact_angles_rad = angles
        self.slope_deg = float(np.degrees(np.arctan2(kin.reference_tangent_in_world[1],
                                                     kin.reference_tangent_in_world[0])))
        # The torque-given KKT matrix K (Eq. 13) does not depend on the split or the torque: they enter the
        # right-hand side only, through tau = S w T. One SVD per state gives the minimum-norm solution
        # x = x0 + T (P S) w for every (w, T); in accel mode T follows from the scalar motion row B a = accel - drift_B.
        from .loads import generalized_forces

        self.external_forces = tuple(external_forces)
        lifted = None if self.stance.all() else np.r_[~self.stance, ~self.stance]  # rows: tangential, normal
        K, r0, torque_rhs = assemble(kin.mass_matrix, kin.rows, self.couplings,
                                     generalized_forces(rover, kin.q, self.external_forces) - kin.nonlinear_effects,
                                     kin.drift, self.selection, lifted=lifted)
        inputs = f"x_m = {float(kin.q[0]):g}, speed_m_s = {self.speed_m_s:g}"  # the chassis root's x, as settled
        self.kkt = KKT(K, inputs=inputs)  # the minimum-norm solution (see rover_pin.kkt)
        self.null_space = self.kkt.null_space  # (n_unknowns, k): directions that change no equation
        self.x0 = self.kkt.solve(r0)  # solution with zero drive torque
        self.response = self.kkt.solve(torque_rhs)  # change of the solution per unit drive torque on each wheel
        self._error0 = self.kkt.error(self.x0, r0)  # nonzero only if the system is inconsistent
        self._error_response = self.kkt.error(self.response, torque_rhs)
        self._r0, self._torque_rhs = r0, torque_rhs
        # Motions the wheels and couplings allow at zero forward speed: a joint with a component here is not held by
        # the contacts (a rover on one axle pitches, an unloaded rocker swings). Its acceleration is then a real
        # motion of the mechanism; otherwise it is the motion the terrain imposes (curvature), not a tip.
        rows = kin.rows if lifted is None else np.where(lifted[:, None], 0.0, kin.rows)  # a lifted wheel holds nothing
        held = np.vstack([rows, self.couplings, kin.forward_row[None, :]])
        _, sv_held, vt_held = np.linalg.svd(held)
        rank = int(np.sum(sv_held > RANK_TOLERANCE * max(sv_held[0], 1e-300)))
        self.unheld_motions = vt_held[rank:].T  # (nv, k)

    def shares(self, weights) -> np.ndarray:
        """The torque split over the stance (:func:`stance_shares`)."""
        return stance_shares(weights, self.stance)

    def solve_batch(self, mode: str, values, weights) -> dict:
        """Solve N problems at once (vectorised; one SVD per state was done at construction).

        Args:
            mode: "accel" or "torque".
            values: (N,) accelerations [m/s^2] or total torques [N·m].
            weights: (N, n_wheels) or (n_wheels,) splits summing to 1.

        Returns:
            dict of arrays: "tangential_N" (N, nw), "normal_N" (N, nw), "total_torque_Nm" (N,), "accel_m_s2" (N,),
            "joint_accelerations" (N, nv), "coupling_torques_Nm" (N, nc), "kkt_residual" (N,) and
            "rank_deficiency" (int, the same for every split).
        """
        if mode not in ("accel", "torque"):
            raise OptionError("mode", mode, "must be 'accel' or 'torque'")
        values = np.atleast_1d(np.asarray(values, dtype=float))
        weights = np.atleast_2d(np.asarray(weights, dtype=float))
        count = max(values.size, weights.shape[0])
        values = np.broadcast_to(values, (count,))
        weights = np.broadcast_to(weights, (count, self.nw))
        check_values(mode, values)
        nv, nw, nc = self.nv, self.nw, self.nc
        weights = self.shares(weights)
        per_torque = weights @ self.response.T  # (N, n): solution change per unit total torque
        row, drift_b = self.kin.forward_row, self.kin.forward_drift
        accel0 = row @ self.x0[:nv] + drift_b
        if mode == "accel":
            gain = per_torque[:, :nv] @ row  # acceleration per unit total torque
            # A rolling rover accelerates by about 1 / (r M) [m/s^2] per N·m; far below that, no torque can move it.
            tiny = 1e-9 / (max(w.radius_m for w in self.rover.wheels) * self.rover.total_mass_kg)
            with np.errstate(divide="ignore", invalid="ignore"):
                torque = np.where(np.abs(gain) > tiny, (values - accel0) / gain, np.nan)
            accel = values
        else:
            torque = values
            accel = accel0 + torque * (per_torque[:, :nv] @ row)
        x = self.x0 + torque[:, None] * per_torque
        error = self._error0 + torque[:, None] * (weights @ self._error_response.T)
        scale = np.linalg.norm(self._r0 + torque[:, None] * (weights @ self._torque_rhs.T), axis=1)
        return {
            "joint_accelerations": x[:, :nv],
            "tangential_N": x[:, nv:nv + nw],
            "normal_N": x[:, nv + nw:nv + 2 * nw],
            "coupling_torques_Nm": x[:, nv + 2 * nw:nv + 2 * nw + nc],
            "kkt_residual": np.linalg.norm(error, axis=1) / np.maximum(scale, 1e-300),
            "rank_deficiency": int(self.null_space.shape[1]),
            "total_torque_Nm": torque,
            "accel_m_s2": accel,
        }

    def solve(self, accel_m_s2: float | None = None, torque_Nm: float | None = None, weights=None,
              check: bool = True) -> ObservativeResult:
        """Solve one problem: give ``accel_m_s2`` (Eq. 18) or ``torque_Nm`` (Eq. 13); default accel 0.

        Raises:
            SpecificationError: The kinematic specifications contradict each other.
        """
        if accel_m_s2 is not None and torque_Nm is not None:
            raise OptionError("accel_m_s2/torque_Nm", (accel_m_s2, torque_Nm), "give one of them, not both")
        if torque_Nm is not None:
            mode, value = "torque", check_torque("torque_Nm", torque_Nm)
        else:
            mode, value = "accel", check_accel("accel_m_s2", 0.0 if accel_m_s2 is None else accel_m_s2)
        weights = split_weights(self.rover) if weights is None else np.asarray(weights, dtype=float)
        out = self.solve_batch(mode, [value], weights[None, :])
        if not np.isfinite(out["total_torque_Nm"][0]):
            raise SpecificationError(float("inf"), "no drive torque changes the acceleration: "
                                     + self._contradiction())
        residual = float(out["kkt_residual"][0])
        if check and residual > CONSISTENCY_TOLERANCE:
            raise SpecificationError(residual, self._contradiction())
        return self._result(mode, out, weights)

    def joint_is_held(self, idx_v: int) -> bool:
        """Whether the contacts and couplings fix velocity ``idx_v`` once the forward speed is given."""
        return bool(np.linalg.norm(self.unheld_motions[idx_v]) <= 1e-9)

    def unheld_joints(self) -> list[str]:
        """"chassis pitch" and the passive joints that the contacts and couplings do not hold (the mechanism can
        move there), as :meth:`.spatial.SpatialProblem.unheld_joints` in 3-D."""
        names = ["chassis pitch"] if not self.joint_is_held(2) else []
        return names + [name for name in self.rover.passive_joints if not self.joint_is_held(self._idx_v(name))]

    def _warnings(self, out: dict, weights: np.ndarray):
        """(code, message) pairs: a chassis pitch or passive joints the wheels do not hold, a split with no effect."""
        # The rank test of the contacts and couplings (as in 3-D), not the acceleration: a mechanism that can move
        # is reported on flat ground too, where symmetry may leave its first-instant acceleration at zero.
        accel = out["joint_accelerations"][0]
        free = self.unheld_joints()
        if "chassis pitch" in free:
            yield ("pitch-not-held", f"the wheels do not hold the chassis pitch (pitch acceleration {accel[2]:.3g} "
                   "rad/s^2, > 0 nose down): fewer than two axles or a free passive joint; the rover would tip, and "
                   "the reactions are those of that motion's first instant, not of a standing rover")
        moving = [name for name in free if name != "chassis pitch"]
        if moving:
            names = ", ".join(moving[:6]) + (f" and {len(moving) - 6} more" if len(moving) > 6 else "")
            yield ("passive-joint-moves", f"the wheels do not hold the passive joints {names}: the mechanism can "
                   "move (rockers without a differential: differential=(LEFT, RIGHT)); lock them "
                   "(lock_passive=True) if they are not rockers or bogies")
        equal = np.full(self.nw, 1.0 / self.nw)
        if self.nc and np.max(np.abs(weights - equal)) > 1e-12:
            # The split has no effect when it changes the accelerations and reactions only along the null space
            # (the undetermined shares of the coupled wheels), i.e. no determined quantity.
            rows = slice(0, self.nv + 2 * self.nw)
            change = self.response[rows] @ (weights - equal)
            null = self.null_space[rows]
            if null.shape[1]:
                change = change - null @ np.linalg.lstsq(null, change, rcond=None)[0]
            if np.linalg.norm(change) <= 1e-9 * max(np.linalg.norm(self.response[rows] @ equal), 1e-300):
                pairs = ", ".join(f"{c.follower} mimics {c.leader}" for c in self.rover.couplings)
                yield ("split-no-effect", f"the torque split changes no reaction: the wheels are coupled by <mimic> "
                       f"({pairs}), so a torque on one drives the others; only the total per coupled group counts")

    def _idx_v(self, joint: str) -> int:
        return self.rover.model.joints[self.rover.model.getJointId(joint)].idx_v

    def _contradiction(self) -> str:
        if self.couplings.shape[0]:
            return ("the wheels coupled by <mimic> cannot all roll without slip here (different radii, or different "
                    "contact angles on a curved profile); drop the couplings (couplings=False)")
        return "the kinematic specifications contradict each other (the wheels cannot all roll without slip)"

    def _result(self, mode: str, out: dict, weights: np.ndarray) -> ObservativeResult:
        nv, nw = self.nv, self.nw
        n_unknowns = self.null_space.shape[0]
        determinate = self.kkt.determinate

        def unit(index: int) -> np.ndarray:
            e = np.zeros(n_unknowns)
            e[index] = 1.0
            return e

        tangential = out["tangential_N"][0]
        normal = out["normal_N"][0]
        total = float(out["total_torque_Nm"][0])
        kin = self.kin
        shares = self.shares(weights)
        wheels = []
        for i, wheel in enumerate(self.rover.wheels):
            on = bool(self.stance[i])
            ratio = abs(tangential[i]) / normal[i] if normal[i] > 0 else math.inf
            wheels.append(WheelReaction(
                joint=wheel.joint, x_m=float(kin.contact_points_in_world[i, 0]), radius_m=wheel.radius_m,
                tangential_N=float(tangential[i]) if on else 0.0, normal_N=float(normal[i]) if on else 0.0,
                friction_ratio=float(ratio) if on else math.inf,
                drive_torque_Nm=float(wheel.axis_sign * shares[i] * total),
                tangential_determinate=on and determinate(unit(nv + i)),
                normal_determinate=on and determinate(unit(nv + nw + i)),
                contact_angle_rad=float(self.contact_angles_rad[i]), in_contact=on,
                gap_m=0.0 if on else float(max(kin.gaps_m[i], 0.0))))
        axle_list = []
        for group in self.axle_groups:
            comb_t, comb_n = np.zeros(n_unknowns), np.zeros(n_unknowns)
            comb_t[[nv + i for i in group]] = 1.0
            comb_n[[nv + nw + i for i in group]] = 1.0
            axle_list.append(AxleReaction(
                x_m=float(np.mean(kin.contact_points_in_world[group, 0])),
                joints=tuple(self.rover.wheels[i].joint for i in group),
                tangential_N=float(tangential[group].sum()), normal_N=float(normal[group].sum()),
                tangential_determinate=determinate(comb_t), normal_determinate=determinate(comb_n)))
        return ObservativeResult(
            rover=self.rover.name, mode=mode, accel_m_s2=float(out["accel_m_s2"][0]), total_torque_Nm=total,
            slope_deg=self.slope_deg, speed_m_s=self.speed_m_s, wheels=tuple(wheels), axles=tuple(axle_list),
            coupling_torques_Nm=tuple(float(c) for c in out["coupling_torques_Nm"][0]),
            joint_accelerations=out["joint_accelerations"][0].copy(), kkt_residual=float(out["kkt_residual"][0]),
            rank_deficiency=int(out["rank_deficiency"]), weights=np.array(weights, dtype=float),
            q=kin.q.copy(), v=kin.v.copy(), kinematics=kin, external_forces=self.external_forces,
            warnings=tuple(self._warnings(out, weights)))


def analyze(rover: Rover, terrain: Surface | None = None, *, accel_m_s2: float | None = None,
            torque_Nm: float | None = None, alpha: float | None = None, split=None, speed_m_s: float = 0.0,
            x_m: float = 0.0, couplings: bool = True) -> ObservativeResult:
    """Observative reactions of a rover on a terrain (flat by default).

    Give ``accel_m_s2`` (required motion, Eq. 18; the default with 0) or ``torque_Nm`` (total drive torque,
    Eq. 13). The split is ``alpha`` (T_rear = alpha · T_front) or ``split`` (ratios per wheel or per axle);
    the default is equal torque on every wheel.
    """
    problem = ObservativeProblem(rover, terrain, speed_m_s=speed_m_s, x_m=x_m, couplings=couplings)
    weights = split_weights(rover, alpha=alpha, split=split)
    return problem.solve(accel_m_s2=accel_m_s2, torque_Nm=torque_Nm, weights=weights)
