"""Observative analysis: the terrain reactions that keep every wheel rolling without slip or penetration, on either
root joint: the paper's planar root (PX · PZ · RY, two reaction components per wheel) or a free-flyer root (three).

Two problems (paper, Section 3):

* **accel** (Eq. 18): the forward acceleration of the COM along the terrain is given [m/s^2]. The unknowns are the
  joint accelerations, the reactions and the total drive torque T, distributed over the wheels by a split.
* **torque** (Eq. 13): the total drive torque T [N·m] is given and distributed by the split. The unknowns are the
  joint accelerations and the reactions; the acceleration follows.

The KKT system solved here (:mod:`rover_pin.kkt`), with unknowns x = [a (nv); lambda (c per wheel, in the order of
the contact rows, :attr:`rover_pin.contact.ConstraintTerms.reaction_rows`); mu (couplings)]:

    M a - A^T lambda - C^T mu - S^T w T = -b + Q_ext  (dynamics; b = Coriolis + gravity; Q_ext = sum J_P^T f of the
                                                      external loads, see :mod:`rover_pin.loads`)
    A a = -drift                                      (no slip, no penetration; :func:`rover_pin.contact.contacts`)
    C a = 0                                           (mimic couplings)
    f_row a = accel - f_drift                         (accel mode: the required motion along the forward direction)

**Signs of the multipliers** (the result's fields): ``tangential_N`` [N] is the ground's force on the wheel along the
contact tangent t (the rolling direction), > 0 when the ground pushes the wheel forward; ``lateral_N`` (free-flyer
root only; None on the planar root) along l, > 0 toward the rover's left; ``normal_N`` along the normal n, > 0 when
the ground pushes the wheel out of the ground (frames in :mod:`rover_pin.contact`); ``force_in_world_N`` =
t tangential + l lateral + n normal. ``mu`` [N·m] is the coupling torque on a follower joint about its axis
(-multiplier · mu acts on the leader). ``T`` [N·m] is the total drive torque in the forward-rolling sense; each wheel
receives ``drive_torque = axis_sign * w_i * T`` about its URDF joint axis, with sum(w) = 1.

**Indeterminacy.** The system may be rank deficient (coupled wheels, left/right pairs in the plane, a rigid chassis on
four wheels in 3-D). Each reaction is flagged determinate only if it is the same in every solution; linear
combinations (per-axle totals) are flagged the same way. Among the solutions, the planar root returns the minimum-norm
one (the paper's model); the free-flyer root the one of least elastic energy for contacts of relative stiffness k_i
(equal by default), the minimum of sum_i |lambda_i|^2 / k_i over every component (:data:`RESOLUTION`). Determined
reactions do not depend on that choice. The root joint is chosen once, in :data:`ROOTS`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .contact import (ConstraintTerms, check_in_plane, check_wheels_on_terrain, contacts, joints_beyond_limits,
                      limited_joints, passive_motions, settle, settle_unilateral, touch_tolerances_m)
from .errors import (STANDING_HINT, InputError, JointLimitError, OptionError, SpecificationError, SplitError,
                     TerrainContactError, TerrainError)
from .kkt import DETERMINACY_TOLERANCE, KKT, RANK_TOLERANCE, assemble  # noqa: F401 - tolerances re-exported
from .limits import ACCEL_M_S2, TORQUE_NM, check_accel, check_heading, check_position, check_speed, check_torque
from .model import Rover, axles
from .terrain import Plane, Surface

GRAM_FROM = 32
"""Batches of more members than this take their residuals from the Gram matrices (:meth:`ObservativeProblem._residuals`),
which cost a fixed set-up and O(nw^2) per member; fewer take them from the residual vectors."""
CONSISTENCY_TOLERANCE = 1e-7
"""Largest relative KKT residual accepted; above it the specifications contradict each other [-]."""
NORMAL_TOLERANCE = 1e-9
"""A stance wheel's normal load below -this fraction of the rover's weight lifts it (unilateral contact) [-]."""
BRAKE_MOTION_FRACTION = 1e-4
"""A torque (pattern) moves the rover, or a joint of a rover on its brakes (:func:`hold_on_brakes`), when it
accelerates it by more than this fraction of what a unit torque gives a rolling rover, 1 / (r M): real motions are
of that order, and the round-off of the batched (Delassus) solve of a map reaches 2e-6 of it on a rocker-bogie
(below it, the rover cannot roll and stands on its brakes)."""
STILL_ACCEL_M_S2 = 1e-6
"""A rover that cannot roll and whose zero-torque forward acceleration is below this [m/s^2] stands (the round-off of
a map's batched solve reaches 1e-8); above it, the acceleration asked for cannot be had."""
RESOLUTION = ("equal contact stiffness: among the reactions the rigid model allows, the minimum of sum_i "
              "|lambda_i|^2 / k_i over the longitudinal, lateral and normal components of every wheel")


@dataclass(frozen=True)
class WheelReaction:
    """Reaction at one wheel's contact point (signs in the module docstring), on either root.

    Attributes:
        joint: Wheel joint name.
        radius_m: Wheel radius [m].
        tangential_N: Ground force along the contact tangent t [N], > 0 pushing the wheel forward.
        normal_N: Ground force along the terrain normal n [N], > 0 pushing the wheel out of the ground.
        friction_ratio: Required friction sqrt(tangential^2 + lateral^2) / normal [-]; inf where normal <= 0 (the
            wheel would lift) or the wheel is lifted.
        drive_torque_Nm: Drive torque about the wheel joint's URDF axis [N·m].
        tangential_determinate: Whether the tangential reaction is determined by the model.
        normal_determinate: Whether the normal reaction is determined by the model.
        contact_point_in_world_m: The contact point (x, y, z) in the world frame [m] (y = 0 on the planar root).
        force_in_world_N: The ground's force on the wheel (x, y, z) in the world frame [N].
        in_contact: Whether the wheel is in the rover's stance (a lifted wheel carries nothing).
        gap_m: The lifted wheel's gap to the terrain [m] (0 in contact).
        lateral_N: Ground force along l [N], > 0 toward the rover's left; None on the planar root.
        lateral_determinate: Whether it is determined; None on the planar root.
        contact_angle_rad: Surface angle at the contact [rad], > 0 uphill (planar root; None on the free-flyer).
        stiffness: The contact's relative stiffness of the resolution (None: the minimum-norm resolution).
        drive_torque_determinate: Whether the drive torque is determined: not that of a brake holding a rover
            that cannot roll (:func:`hold_on_brakes`), which is whatever the wheel's reaction needs.
        driven: Whether a drive acts on the wheel; an undriven one rolls free, its drive torque exactly 0.
    """

    joint: str
    radius_m: float
    tangential_N: float
    normal_N: float
    friction_ratio: float
    drive_torque_Nm: float
    tangential_determinate: bool
    normal_determinate: bool
    contact_point_in_world_m: tuple
    force_in_world_N: tuple
    in_contact: bool = True
    gap_m: float = 0.0
    lateral_N: float | None = None
    lateral_determinate: bool | None = None
    contact_angle_rad: float | None = None
    stiffness: float | None = None
    drive_torque_determinate: bool = True
    driven: bool = True

    @property
    def x_m(self) -> float:
        """Contact point x in the world frame [m]."""
        return self.contact_point_in_world_m[0]

    @property
    def longitudinal_N(self) -> float:
        """The tangential reaction [N] (the 3-D contract's name for it: along the rolling direction)."""
        return self.tangential_N

    @property
    def longitudinal_determinate(self) -> bool:
        return self.tangential_determinate


SpatialWheelReaction = WheelReaction  # the name before the two roots shared one type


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

    def __getitem__(self, key: str):
        """``axle["normal_N"]``: the record read as the dict the 3-D result gave before the roots shared one type."""
        return self.to_dict()[key]

    def to_dict(self) -> dict:
        return {"x_m": self.x_m, "joints": list(self.joints), "tangential_N": self.tangential_N,
                "normal_N": self.normal_N, "tangential_determinate": self.tangential_determinate,
                "normal_determinate": self.normal_determinate}


@dataclass(frozen=True, eq=False)
class ObservativeResult:
    """Frozen result of an observative solve, on either root; :meth:`to_dict` gives the JSON contract of
    ``rover-pin analyze --json`` (planar root) or ``analyze --3d --json`` (free-flyer root).

    Attributes:
        rover: Rover name.
        mode: "accel" (Eq. 18) or "torque" (Eq. 13).
        accel_m_s2: Forward acceleration of the COM along the terrain [m/s^2] (given or resulting).
        total_torque_Nm: Total drive torque in the forward-rolling sense [N·m] (resulting or given).
        slope_deg: Surface slope [deg] (> 0 uphill): the mean contact angle on the planar root; on the free-flyer
            root a plane's slope, or the forward direction's elevation on other surfaces.
        speed_m_s: Forward speed of the COM [m/s].
        wheels: :class:`WheelReaction` per wheel, front to rear.
        axles: :class:`AxleReaction` per axle, front to rear.
        coupling_torques_Nm: Multipliers of the mimic couplings [N·m].
        joint_accelerations: a = dv/dt (nv).
        kkt_residual: Relative residual ||K x - r|| / ||r|| of the KKT solve [-].
        rank_deficiency: Dimension of the KKT null space (0 when everything is determined).
        weights: Torque split w per wheel (sum 1), as given (a lifted wheel's share goes to the others).
        q: Configuration. v: Velocity.
        kinematics: The contact rows and geometry used (:class:`rover_pin.contact.ConstraintTerms`).
        external_forces: The external loads besides gravity and the terrain (:mod:`rover_pin.loads`).
        warnings: (code, message) pairs: what the caller should know about this result (see :meth:`to_dict`).
        heading_deg: The chassis heading (yaw from world +x about +z) [deg] (0 on the planar root).
        terrain: The surface's name.
        total_mass_kg: The rover's mass [kg].
        com_in_world_m: (3,) its COM in the world frame [m] (None on the planar root).
        gravity_in_world_m_s2: (3,) gravity in the world frame [m/s^2].
        mu: The friction coefficient the reactions were kept within (None: no friction cones).
        at_friction_limit: With ``mu``: the wheels whose reactions sit on their cone (|tangential| = mu normal).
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
    kinematics: ConstraintTerms = field(repr=False)
    external_forces: tuple = ()
    warnings: tuple = ()
    heading_deg: float = 0.0
    terrain: str = ""
    total_mass_kg: float = 0.0
    com_in_world_m: np.ndarray | None = None
    gravity_in_world_m_s2: np.ndarray | None = None
    mu: float | None = None
    at_friction_limit: tuple = ()
    joint_stops: tuple = ()
    """The joints the rest pose leans on their stops (:meth:`ObservativeProblem.stop_torques_Nm`): per stop a dict
    {"joint", "side" ("upper" | "lower"), "limit_rad", "coupled" (the joints held with it), "coupled_on_stops"
    (those of them on their own stops at the same time, as a differential's other rocker on symmetric limits: the
    stops then share the torque in any proportion that keeps each pushing), "stop_torque_Nm" (what the stop gives
    its joint about the joint's axis, signed as the joint's coordinate: <= 0 at an upper stop, >= 0 at a lower;
    all of the group's, as if it alone held it)}."""

    @property
    def contacts(self) -> ConstraintTerms:
        """The contact rows and geometry (:attr:`kinematics`)."""
        return self.kinematics

    @property
    def chassis_pitch_accel_rad_s2(self) -> float:
        """Pitch acceleration of the chassis [rad/s^2] about its own y axis, > 0 nose down (the planar root's third
        velocity; the free flyer's angular one about y, LOCAL); nonzero when the wheels cannot hold the pitch (a
        single axle, or free passive joints)."""
        return float(self.joint_accelerations[dict(ROOTS[self.kinematics.components == 3].rotations)["pitch"]])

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

    def forces_in_world_N(self) -> np.ndarray:
        """(n_wheels, 3) the ground's forces on the wheels in the world frame [N]."""
        return np.array([w.force_in_world_N for w in self.wheels])

    def geometry_mismatch_m(self) -> float:
        """The largest gap of a stance wheel [m]: how far the contacts are from touching (round-off of the settle,
        or a configuration given that does not touch)."""
        return float(max((abs(g) for g, w in zip(self.kinematics.gaps_m, self.wheels) if w.in_contact), default=0.0))

    def to_dict(self) -> dict:
        """The JSON contract of ``rover-pin analyze --json`` (without indicators), per root: ``analyze --json`` on
        the planar root, ``analyze --3d --json`` on the free-flyer root."""
        return ROOTS[self.kinematics.components == 3].contract(self)


SpatialResult = ObservativeResult  # the name before the two roots shared one type


def _planar_contract(result: ObservativeResult) -> dict:
    """``analyze --json``: the planar root's contract."""
    return {
        "rover": result.rover,
        "mode": result.mode,
        "accel_m_s2": result.accel_m_s2,
        "total_torque_Nm": result.total_torque_Nm,
        "slope_deg": result.slope_deg,
        "speed_m_s": result.speed_m_s,
        "wheels": [
            {"joint": w.joint, "x_m": w.x_m, "radius_m": w.radius_m, "tangential_N": w.tangential_N,
             "normal_N": w.normal_N, "friction_ratio": w.friction_ratio, "drive_torque_Nm": w.drive_torque_Nm,
             "drive_torque_determinate": w.drive_torque_determinate, "driven": w.driven,
             "tangential_determinate": w.tangential_determinate, "normal_determinate": w.normal_determinate,
             "contact_angle_rad": w.contact_angle_rad, "in_contact": w.in_contact, "gap_m": w.gap_m}
            for w in result.wheels
        ],
        "wheels_in_contact": sum(w.in_contact for w in result.wheels),
        "stance": [w.joint for w in result.wheels if w.in_contact],
        "axles": [a.to_dict() for a in result.axles],
        "coupling_torques_Nm": list(result.coupling_torques_Nm),
        "chassis_pitch_accel_rad_s2": result.chassis_pitch_accel_rad_s2,
        "kkt_residual": result.kkt_residual,
        "rank_deficiency": result.rank_deficiency,
        "geometry_mismatch_m": result.geometry_mismatch_m(),
        "external_forces": [f.to_dict() for f in result.external_forces],
        "joint_stops": _stops_contract(result),
        "warnings": [{"code": code, "message": message} for code, message in result.warnings],
    }


def _spatial_contract(result: ObservativeResult) -> dict:
    """``analyze --3d --json``: the free-flyer root's contract."""
    import pinocchio as pin

    chassis = pin.XYZQUATToSE3(result.q[:7])  # the free-flyer root joint's frame is the chassis frame
    wheels = []
    for w in result.wheels:
        in_chassis = chassis.actInv(np.asarray(w.contact_point_in_world_m, dtype=float))
        wheels.append({
            "joint": w.joint, "x_m": w.x_m, "radius_m": w.radius_m,
            "x_in_chassis_m": float(in_chassis[0]), "y_in_chassis_m": float(in_chassis[1]),
            "tangential_N": w.tangential_N, "normal_N": w.normal_N, "friction_ratio": w.friction_ratio,
            "drive_torque_Nm": w.drive_torque_Nm, "drive_torque_determinate": w.drive_torque_determinate,
            "driven": w.driven, "tangential_determinate": w.tangential_determinate,
            "normal_determinate": w.normal_determinate,
            "longitudinal_N": w.tangential_N,
            "lateral_N": w.lateral_N, "contact_point_in_world_m": list(w.contact_point_in_world_m),
            "force_in_world_N": list(w.force_in_world_N), "longitudinal_determinate": w.tangential_determinate,
            "lateral_determinate": w.lateral_determinate, "relative_stiffness": w.stiffness,
            "in_contact": w.in_contact, "gap_m": w.gap_m})
    x = {w["joint"]: w["x_in_chassis_m"] for w in wheels}  # world x is the same for every axle at heading 90
    axle_list = [{**a.to_dict(), "x_in_chassis_m": float(np.mean([x[j] for j in a.joints]))} for a in result.axles]
    return {"rover": result.rover, "model": "3d", "mode": result.mode, "accel_m_s2": result.accel_m_s2,
            "total_torque_Nm": result.total_torque_Nm, "slope_deg": result.slope_deg,
            "heading_deg": result.heading_deg, "speed_m_s": result.speed_m_s, "terrain": result.terrain,
            "total_mass_kg": result.total_mass_kg, "com_in_world_m": list(result.com_in_world_m),
            "gravity_in_world_m_s2": list(result.gravity_in_world_m_s2), "wheels": wheels, "axles": axle_list,
            "kkt_residual": result.kkt_residual, "rank_deficiency": result.rank_deficiency,
            "resolution": RESOLUTION if result.rank_deficiency else None,
            "geometry_mismatch_m": result.geometry_mismatch_m(),
            "wheels_in_contact": sum(w.in_contact for w in result.wheels),
            "stance": [w.joint for w in result.wheels if w.in_contact],
            "mu": result.mu, "at_friction_limit": list(result.at_friction_limit),
            "joint_stops": _stops_contract(result),
            "warnings": [{"code": c, "message": m} for c, m in result.warnings]}


def _stops_contract(result: ObservativeResult) -> list:
    """``joint_stops``: [{"joint", "side", "limit_rad", "coupled", "coupled_on_stops", "stop_torque_Nm"}] (empty:
    no joint on a stop)."""
    return [{k: stop[k] for k in ("joint", "side", "limit_rad", "coupled", "coupled_on_stops", "stop_torque_Nm")}
            for stop in result.joint_stops]


def split_weights(rover: Rover, alpha: float | None = None, split=None) -> np.ndarray:
    """Torque split as weights per wheel (front to rear), summing to 1.

    Args:
        alpha: Two-axle ratio T_rear = alpha · T_front (Eq. 26): front axle 1/(1+alpha), rear alpha/(1+alpha),
            shared equally by the wheels of an axle.
        split: Ratios per wheel (front to rear) or per axle; normalised by their sum.

    Default: equal torque on every driven wheel. An undriven wheel (:attr:`~rover_pin.model.Wheel.driven`) takes
    no share: a per-axle ratio goes to the axle's driven wheels; a rover with no driven wheel has no split (zeros).

    Raises:
        SplitError: alpha = -1, a split summing to zero, alpha on a rover without exactly two axles, or a split
            whose length matches neither the wheels nor the axles.
    """
    groups = axles(rover)
    n = len(rover.wheels)
    driven = rover.driven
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
        return driven / max(int(driven.sum()), 1)
    ratios = np.asarray([float(s) for s in split])
    if not np.all(np.isfinite(ratios)):
        raise SplitError(list(split), "ratios must be finite")
    if ratios.size == n:
        per_wheel = ratios
        rolling = [w.joint for w, r, d in zip(rover.wheels, ratios, driven) if r != 0.0 and not d]
        if rolling:
            raise SplitError(list(split), f"{', '.join(rolling)} roll free (undriven): give them 0")
    elif ratios.size == len(groups):
        per_wheel = np.zeros(n)
        for ratio, group in zip(ratios, groups):
            group = [i for i in group if driven[i]]
            if ratio != 0.0 and not group:
                raise SplitError(alpha if alpha is not None else list(split), "an axle whose wheels all roll free "
                                 "(undriven) takes no torque: give it 0" + (" (alpha 0: the rear axle rolls free)"
                                                                             if alpha is not None else ""))
            per_wheel[group] = ratio / max(len(group), 1)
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


def hold_on_brakes(x0, response, weights, stance, nv: int, tiny: float):
    """The reactions of rovers that stand on their brakes: where no drive torque moves the rover (its wheels cannot
    roll together, so the contacts lock every motion), each stance wheel's brake holds whatever torque its reaction
    needs, so the wheel torques join the unknowns the rigid model leaves open, and the resolution chooses them too.
    (Holding a split's zero torque instead would leave the terrain no longitudinal force to hold the rover with.)

    Args:
        x0: (N, n) the resolution's solution at zero torque (unknowns x = [a (nv); reactions; ...]).
        response: (N, n, nw) its change per unit forward drive torque on each wheel, by the same resolution, so that
            x0 + R tau is the resolution's choice along the null space for every tau.
        weights: (n,) the resolution's weight per unknown (sum weights x^2 is minimised; 0 for unknowns that do not
            count).
        stance: (N, nw) the wheels that touch: a lifted wheel has no brake load.
        nv: The number of joint accelerations at the head of x.
        tiny: Joint accelerations per unit torque [1/(kg m) scale] below which a torque pattern moves nothing;
            patterns that would move a joint are left out (the brakes hold the wheels, nothing moves).

    Returns:
        (x (N, n), torques (N, nw) forward brake torques [N·m], directions (N, n, nw) the changes of x the brake
        torques allow: the directions the model does not determine, besides the null space; holding (N, nw, nw)
        the change of the torques along each of them).
    """
    R = response * np.asarray(stance, float)[:, None, :]
    _, sv, vt = np.linalg.svd(R[:, :nv, :])  # torque patterns v with |R_a v| = sv: those above tiny move a joint
    moving = np.zeros(vt.shape[:2], bool)
    moving[:, :sv.shape[1]] = sv > tiny
    v_moving = np.where(moving[:, :, None], vt, 0.0)
    holding = np.eye(R.shape[2])[None] - np.transpose(v_moving, (0, 2, 1)) @ v_moving  # projector on the others
    directions = R @ holding
    root = np.sqrt(np.asarray(weights, dtype=float))
    coefficients = -np.linalg.pinv(root[None, :, None] * directions, rcond=1e-10) @ (root * x0)[:, :, None]
    torques = (holding @ coefficients)[:, :, 0]
    return x0 + (directions @ coefficients)[:, :, 0], torques, directions, holding


class BatchSolution(dict):
    """The arrays of :meth:`ObservativeProblem.solve_batch`, a dict whose "kkt_residual" is computed when it is first
    read: a single solve checks it, while a batch of a hundred thousand members (a map, a sweep) seldom reads it
    and would spend a third of its time on it."""

    def __init__(self, residuals, values: dict):
        super().__init__(values)
        self._residuals = residuals

    def __missing__(self, key):
        if key != "kkt_residual":
            raise KeyError(key)
        self[key] = value = self._residuals()
        return value


class ObservativeProblem:
    """An observative problem at one state, on either root: settle once, then solve for many accelerations, torques
    or splits.

    Args:
        rover: The rover (its root joint, planar or free-flyer, chooses the :class:`Root`).
        terrain: A :class:`~rover_pin.terrain.Surface` (default flat ground).
        speed_m_s: Forward speed of the COM along the terrain [m/s] (along the rolling motion the wheels allow).
        x_m: Chassis root abscissa [m]. y_m, yaw_deg: its ordinate [m] and heading (yaw from world +x about +z)
            [deg], free-flyer root only.
        q: A configuration to use instead of settling (the stance's wheels must touch the terrain).
        couplings: Impose the URDF's <mimic> couplings (default). Without them, coupled wheels are driven
            independently by the split; use this where coupled wheels cannot all roll without slip (a coupled
            rigid pair at different contact angles on a curved profile).
        external_forces: :class:`~rover_pin.loads.ExternalForce` loads (a drawbar, ...) besides gravity and the
            terrain; the terrain's reactions then carry them too.
        stance: With ``q``, the wheels that touch the terrain there (bool per wheel; default all), as another
            problem's ``settled_stance`` gives them.
        stiffness: Relative contact stiffness per wheel (front to rear) of the resolution of an indeterminate
            problem; default equal on the free-flyer root, the minimum-norm solution on the planar root.
    """

    def __init__(self, rover: Rover, terrain: Surface | None = None, speed_m_s: float = 0.0, x_m: float = 0.0,
                 q=None, couplings: bool = True, external_forces=(), stance=None, *, y_m: float = 0.0,
                 yaw_deg: float = 0.0, stiffness=None):
        from .loads import generalized_forces

        x_m, y_m = check_position("x_m", x_m), check_position("y_m", y_m)
        self.yaw_deg, self.speed_m_s = check_heading("yaw_deg", yaw_deg), check_speed("speed_m_s", speed_m_s)
        check_in_plane(rover, y_m, math.radians(self.yaw_deg))
        self.rover, self.terrain = rover, Plane(0.0) if terrain is None else terrain
        self.root = ROOTS[bool(rover.spatial)]
        nw = len(rover.wheels)
        self.stiffness = _stiffness(stiffness, nw, self.root.equal_stiffness)
        self.free_rover = rover  # as given: a joint on its stop is free in it (the stops' torques are its statics)
        self.joint_stops = ()
        """The stops the rest pose leans on (:func:`_rest_on_stops`); their joints are held in ``self.rover``."""
        if q is None:
            try:
                q, stance = self.root.rest(rover, self.terrain, x_m, y_m, math.radians(self.yaw_deg), self.speed_m_s)
            except JointLimitError as beyond:
                rover, q, stance, self.joint_stops = _rest_on_stops(rover, self.terrain, x_m, y_m,
                                                                    math.radians(self.yaw_deg), self.speed_m_s,
                                                                    self.root, beyond)
                self.rover = rover
        q = np.asarray(q, dtype=float)
        self.settled_stance = np.ones(nw, bool) if stance is None else np.asarray(stance, bool).copy()
        """The wheels that touch the terrain at rest (all, unless the settle had to lift some)."""
        self.couplings = coupling_rows(rover) if couplings else np.zeros((0, rover.model.nv))
        kin = contacts(rover, self.terrain, q)
        if self.speed_m_s != 0.0:
            kin = contacts(rover, self.terrain, q, self._velocity(kin))
        self.kin = kin
        nv, nc = rover.model.nv, self.couplings.shape[0]
        self.nv, self.nw, self.nc = nv, nw, nc
        self.selection = rover.drive_selection  # S with axis signs: generalized force of a forward drive torque
        self.axle_groups = axles(rover)
        tangents = getattr(kin, "tangents_in_world", None)
        self.contact_angles_rad = None if tangents is None else np.arctan2(tangents[:, 1], tangents[:, 0])
        self.slope_deg = self.root.slope_deg(kin, self.terrain)
        self.external_forces = tuple(external_forces)
        self._forces = generalized_forces(rover, kin.q, self.external_forces) - kin.nonlinear_effects
        self._inputs = self.root.inputs(kin.q, self.yaw_deg, self.speed_m_s)
        self._set_stance(self.settled_stance)

    @functools.cached_property
    def total_mass_kg(self) -> float:
        """The rover's mass [kg], summed once (the rover's property sums its links at every call)."""
        return self.rover.total_mass_kg

    def _set_stance(self, stance) -> None:
        """Build the KKT system with the wheels of ``stance`` (bool per wheel) in contact: a lifted wheel's reaction
        components are held at zero (rows lambda = 0 in place of its contact rows), so the unknowns keep their
        layout. The torque-given matrix K (Eq. 13) does not depend on the split or the torque: they enter the
        right-hand side only, through tau = S w T. One SVD per stance gives the chosen solution x = x0 + T (P S) w
        for every (w, T); in accel mode T follows from the scalar motion row."""
        kin, nv = self.kin, self.nv
        self.stance = np.asarray(stance, bool).copy()
        lifted = None  # bool per contact row: the rows of the lifted wheels
        if not self.stance.all():
            lifted = np.zeros(kin.rows.shape[0], bool)
            lifted[kin.reaction_rows[~self.stance].ravel()] = True
        K, self.r0, self.torque_rhs = assemble(kin.mass_matrix, kin.rows, self.couplings, self._forces, kin.drift,
                                               self.selection, lifted=lifted)
        self.kkt_weights = None
        if self.stiffness is not None:  # the resolution's: sum |lambda_i|^2 / k_i
            self.kkt_weights = np.zeros(K.shape[0])
            self.kkt_weights[nv + kin.reaction_rows] = 1.0 / self.stiffness[:, None]
        self.kkt = KKT(K, self.kkt_weights, inputs=self._inputs)  # the chosen solution (see rover_pin.kkt)
        self.null_space = self.kkt.null_space  # (n_unknowns, k): directions that change no equation
        # each unknown alone is determinate when it has no component along the null space (KKT.determinate of a
        # unit combination, for all of them at once)
        self._determinate = (np.linalg.norm(self.null_space, axis=1) <= DETERMINACY_TOLERANCE if self.null_space.size
                             else np.ones(K.shape[0], bool))
        self.x0 = self.kkt.solve(self.r0)  # solution with zero drive torque
        self.response = self.kkt.solve(self.torque_rhs)  # change of the solution per unit drive torque on each wheel
        self._error0 = self.kkt.error(self.x0, self.r0)  # nonzero only if the system is inconsistent
        self._error_response = self.kkt.error(self.response, self.torque_rhs)
        self.__dict__.pop("_grams", None)  # the residuals' Gram matrices (:meth:`_residuals`) of the last stance
        # Motions the wheels and couplings allow at zero forward speed: a joint with a component here is not held by
        # the contacts (a rover on one axle pitches, one on a single track of wheels rolls over, an unloaded rocker
        # swings). Its acceleration is then a real motion of the mechanism; otherwise it is the motion the terrain
        # imposes (curvature), not a tip.
        rows = kin.rows if lifted is None else np.where(lifted[:, None], 0.0, kin.rows)  # a lifted wheel holds none
        _, sv, vt = np.linalg.svd(np.vstack([rows, self.couplings, kin.forward_row[None, :]]))
        self.unheld_motions = vt[int(np.sum(sv > RANK_TOLERANCE * max(sv[0], 1e-300))):].T  # (nv, k)

    def _velocity(self, kin: ConstraintTerms) -> np.ndarray:
        """The joint velocities of the forward speed: the wheels roll, the couplings hold, the COM moves at
        ``speed_m_s`` along the forward direction."""
        lhs = np.vstack([kin.rows, self.couplings, kin.forward_row[None, :]])
        rhs = np.zeros(lhs.shape[0])
        rhs[-1] = self.speed_m_s
        v = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
        mismatch = float(np.linalg.norm(lhs @ v - rhs)) / abs(self.speed_m_s)
        if mismatch > CONSISTENCY_TOLERANCE:
            raise SpecificationError(mismatch, self._contradiction())
        return v

    def shares(self, weights) -> np.ndarray:
        """The torque split over the stance (:func:`stance_shares`)."""
        return stance_shares(weights, self.stance)

    def solve_batch(self, mode: str, values, weights) -> dict:
        """Solve N problems at once (vectorised; one SVD per state was done at construction), with the settled
        stance: no wheel lifts per member (bilateral at the touching wheels, unlike :meth:`solve`); a wheel lifted
        in that stance takes no share of the torque, the split renormalised over the others, as in :meth:`solve`.

        Args:
            mode: "accel" or "torque".
            values: (N,) accelerations [m/s^2] or total torques [N·m].
            weights: (N, n_wheels) or (n_wheels,) splits summing to 1.

        Returns:
            dict of arrays: "tangential_N" (also "longitudinal_N"), "lateral_N" (None on the planar root) and
            "normal_N" (N, nw); "total_torque_Nm" (N,; NaN where no torque changes the acceleration), "accel_m_s2"
            (N,), "joint_accelerations" (N, nv), "coupling_torques_Nm" (N, nc), "kkt_residual" (N,; computed when
            it is first read, :class:`BatchSolution`), "rank_deficiency" (int, the same for every split) and
            "unknowns" (N, n), the whole KKT solution.
        """
        if mode not in ("accel", "torque"):
            raise OptionError("mode", mode, "must be 'accel' or 'torque'")
        values = np.atleast_1d(np.asarray(values, dtype=float))
        weights = np.atleast_2d(np.asarray(weights, dtype=float))
        count = max(values.size, weights.shape[0])
        values, weights = np.broadcast_to(values, (count,)), np.broadcast_to(weights, (count, self.nw))
        check_values(mode, values)
        if not np.array_equal(self.stance, self.settled_stance):  # a solve() may have lifted a wheel
            self._set_stance(self.settled_stance)
        return self._batch(mode, values, self.shares(weights))

    def _batch(self, mode: str, values: np.ndarray, shares: np.ndarray) -> dict:
        """:meth:`solve_batch` at the current stance, for checked values and the stance's shares."""
        nv = self.nv
        row, drift = self.kin.forward_row, self.kin.forward_drift
        accel0 = row @ self.x0[:nv] + drift
        gain = shares @ (row @ self.response[:nv])  # acceleration per unit total torque
        if mode == "accel":
            tiny = self._still_gain(BRAKE_MOTION_FRACTION)  # far below a rolling rover's gain: no torque moves it
            with np.errstate(divide="ignore", invalid="ignore"):
                torque = np.where(np.abs(gain) > tiny, (values - accel0) / gain, np.nan)
            accel = values
        else:
            torque = values
            accel = accel0 + torque * gain
        scaled = torque[:, None] * shares  # T w: the drive torque on each wheel [N·m]
        x = scaled @ self.response.T
        x += self.x0
        return self._solution(x, scaled, torque, accel)

    def _solution(self, x: np.ndarray, scaled: np.ndarray, torque: np.ndarray, accel: np.ndarray) -> BatchSolution:
        """The :meth:`solve_batch` dict of solutions x (N, n) with wheel torques ``scaled`` (N, nw) [N·m]."""
        nv, nw, nc = self.nv, self.nw, self.nc
        c = self.kin.components
        block = x[:, nv:nv + c * nw]  # the reactions, as views (N, nw, c) in the rows' order
        reactions = block.reshape(-1, nw, 3) if c == 3 else block.reshape(-1, 2, nw).transpose(0, 2, 1)
        return BatchSolution(lambda: self._residuals(scaled), {
            "joint_accelerations": x[:, :nv],
            "tangential_N": reactions[:, :, 0],
            "longitudinal_N": reactions[:, :, 0],
            "lateral_N": reactions[:, :, 1] if c == 3 else None,
            "normal_N": reactions[:, :, -1],
            "coupling_torques_Nm": x[:, nv + c * nw:nv + c * nw + nc],
            "rank_deficiency": int(self.null_space.shape[1]),
            "total_torque_Nm": torque,
            "accel_m_s2": accel,
            "unknowns": x,
        })

    def _residuals(self, scaled: np.ndarray) -> np.ndarray:
        """(N,) relative residuals ||K x - r|| / ||r|| of x = x0 + P S (T w) (``scaled`` = T w), without forming
        them: K x - r and r are affine in T w (e0 + T E w, r0 + T R w), so their squared norms are quadratic forms in
        (1, T w) of the stance's Gram matrices, O(nw^2) per member instead of O(n nw)."""
        if scaled.shape[0] <= GRAM_FROM:  # a few members: the residual vectors themselves are cheaper
            error = self._error0 + scaled @ self._error_response.T
            rhs = self.r0 + scaled @ self.torque_rhs.T
            return np.linalg.norm(error, axis=1) / np.maximum(np.linalg.norm(rhs, axis=1), 1e-300)
        if not hasattr(self, "_grams"):  # [G_error | G_rhs], each (1 + nw, 1 + nw): [[a a, a B], [B^T a, B^T B]]
            k = 1 + self.nw
            self._grams = np.empty((k, 2 * k))
            for half, (a, b) in enumerate(((self._error0, self._error_response), (self.r0, self.torque_rhs))):
                gram = self._grams[:, half * k:(half + 1) * k]
                gram[0, 0] = a @ a
                gram[0, 1:] = gram[1:, 0] = a @ b
                gram[1:, 1:] = b.T @ b
        z = np.empty((scaled.shape[0], 1 + self.nw))  # (1, T w) per member
        z[:, 0] = 1.0
        z[:, 1:] = scaled
        forms, k = z @ self._grams, z.shape[1]
        error = np.maximum(np.einsum("ij,ij->i", forms[:, :k], z), 0.0)  # |K x - r|^2
        rhs = np.maximum(np.einsum("ij,ij->i", forms[:, k:], z), 1e-300)  # |r|^2
        return np.sqrt(error / rhs)

    def solve(self, accel_m_s2: float | None = None, torque_Nm: float | None = None, weights=None,
              check: bool = True, mu: float | None = None) -> ObservativeResult:
        """Solve one problem: give ``accel_m_s2`` (Eq. 18) or ``torque_Nm`` (Eq. 13); default accel 0.

        Unilateral contact (free-flyer root, :attr:`Root.lifts_pulled_wheels`): a wheel of the stance whose normal
        load comes out negative would have to be pulled down; it lifts instead (zero reaction), and the rest is
        solved again, the most negative first, until every normal load is >= 0. Where every wheel touches with
        positive loads this is the bilateral answer.

        Friction (``mu``): the reactions must also lie in every stance wheel's cone, |tangential| <= mu normal.
        Where the chosen reactions do, nothing changes; elsewhere the rigid model's undetermined components (its
        null space) are chosen as the minimum of the same norm within the cones (:meth:`_in_cones`), and where no
        choice is within them the rover slides (SlidingError).

        Raises:
            SpecificationError: The kinematic specifications contradict each other.
        """
        if accel_m_s2 is not None and torque_Nm is not None:
            raise OptionError("accel_m_s2/torque_Nm", (accel_m_s2, torque_Nm), "give one of them, not both")
        if torque_Nm is not None:
            mode, value = "torque", check_torque("torque_Nm", torque_Nm)
        else:
            mode, value = "accel", check_accel("accel_m_s2", 0.0 if accel_m_s2 is None else accel_m_s2)
        if not np.array_equal(self.stance, self.settled_stance):
            self._set_stance(self.settled_stance)
        weights = split_weights(self.rover) if weights is None else np.asarray(weights, dtype=float)
        while True:
            # a lifted wheel takes no share of the drive torque (it would only spin up): the split is that of the
            # stance's wheels
            shares = self.shares(weights)
            out, cannot_roll = self._solve_one(mode, value, shares, check)
            normals = out["normal_N"][0]
            pulled = self.stance & (normals < -NORMAL_TOLERANCE * self.total_mass_kg * 9.81)
            if not self.root.lifts_pulled_wheels or not pulled.any() or self.stance.sum() <= 3:
                return self._on_stops(self._result(mode, out, weights, shares, cannot_roll, mu))
            stance = self.stance.copy()
            stance[int(np.argmin(np.where(self.stance, normals, np.inf)))] = False
            self._set_stance(stance)

    def _solve_one(self, mode: str, value: float, shares: np.ndarray, check: bool) -> tuple[dict, bool]:
        """(:meth:`_batch` of one problem, whether no torque moves the rover): a rover that cannot roll stands on its
        brakes (accel mode, acceleration 0 only; the torque is not determined and shown as zero)."""
        if not (self.stance & self.rover.driven).any():
            return self._rolling_free(mode, value, shares, check), False
        out = self._batch(mode, np.array([value]), shares[None, :])
        cannot_roll = not np.isfinite(out["total_torque_Nm"][0])
        if cannot_roll:
            out = self._batch("torque", np.zeros(1), shares[None, :])
            if abs(value - out["accel_m_s2"][0]) > STILL_ACCEL_M_S2:
                raise SpecificationError(math.inf, "no drive torque changes the forward acceleration: "
                                         f"{self._contradiction()}; only a standing rover (acceleration 0) can be "
                                         "analysed")
            out = self._on_brakes(out)
        residual = float(out["kkt_residual"][0])
        if check and residual > CONSISTENCY_TOLERANCE:
            raise SpecificationError(residual, self._contradiction())
        return out, cannot_roll

    def _on_stops(self, result: ObservativeResult) -> ObservativeResult:
        """``result`` with its stops' torques (:attr:`ObservativeResult.joint_stops`) and a warning, or refused.

        Raises:
            StopCannotHoldError: The reactions need a stop to pull its joint (a stop only pushes).
        """
        if not self.joint_stops:
            return result
        from .errors import StopCannotHoldError

        torques = self.stop_torques_Nm(np.array([w.force_in_world_N for w in result.wheels]),
                                       np.array([w.contact_point_in_world_m for w in result.wheels]),
                                       np.array([w.drive_torque_Nm for w in result.wheels]), result)
        stops, pulled = [], {}
        for stop, torque in zip(self.joint_stops, torques):
            stops.append({**stop, "stop_torque_Nm": float(torque)})
            if not _pushes(stop, torque, self.total_mass_kg):
                pulled[stop["joint"]] = (float(torque), stop["limit_rad"], stop["side"])
        if pulled:
            raise StopCannotHoldError(pulled)
        named = ", ".join(f"{s['joint']} on its {s['side']} stop ({math.degrees(s['limit_rad']):.1f} deg, "
                          f"{s['stop_torque_Nm']:.3g} N·m)" for s in stops)
        warning = ("at-joint-stop", f"the rest pose leans on {named}: the stop holds the joint"
                   + (" with " + ", ".join(c for s in stops for c in s["coupled"]) if any(s["coupled"] for s in stops)
                      else "") + ", and the wheels that would need it to pull lift")
        return replace(result, joint_stops=tuple(stops), warnings=result.warnings + (warning,))

    def stop_torques_Nm(self, forces_in_world_N, points_in_world_m, drive_torques_Nm, result) -> np.ndarray:
        """(stops,) the torque [N·m] each stop gives its joint (about the joint's axis, in its coordinate's sense)
        for the ground's forces ``forces_in_world_N`` (nw, 3) at ``points_in_world_m`` and the wheel torques
        ``drive_torques_Nm`` (about the URDF axes): the virtual work of the rover as given, the stopped joints free,
        along each stop's coupled group, rnea(q, v, a) - external loads - sum J_P^T f - S tau (the couplings do no
        work along it)."""
        import pinocchio as pin

        full, held = self.free_rover, self.rover
        model, data = full.model, full.new_data()
        q, v, a = full.q_neutral.copy(), np.zeros(model.nv), np.zeros(model.nv)
        angles = {name: stop_angle for stop in self.joint_stops for name, stop_angle in stop["angles"].items()}
        for j in range(1, model.njoints):
            name, joint = model.names[j], model.joints[j]
            if held.model.existJointName(name):
                other = held.model.joints[held.model.getJointId(name)]
                q[joint.idx_q:joint.idx_q + joint.nq] = result.q[other.idx_q:other.idx_q + other.nq]
                v[joint.idx_v:joint.idx_v + joint.nv] = result.v[other.idx_v:other.idx_v + other.nv]
                a[joint.idx_v:joint.idx_v + joint.nv] = result.joint_accelerations[other.idx_v:other.idx_v + joint.nv]
            elif name in angles:
                q[joint.idx_q] = angles[name]
        from .loads import generalized_forces

        needed = np.array(pin.rnea(model, data, q, v, a), dtype=float) - generalized_forces(full, q,
                                                                                             self.external_forces)
        pin.computeJointJacobians(model, data, q)
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for wheel, force, point, torque in zip(full.wheels, forces_in_world_N, points_in_world_m, drive_torques_Nm):
            jac = pin.getJointJacobian(model, data, wheel.joint_id, frame)
            lever = np.asarray(point, float) - data.oMi[wheel.joint_id].translation
            force = np.asarray(force, float)
            needed -= jac[:3].T @ force + jac[3:].T @ np.cross(lever, force)
            needed[wheel.idx_v] -= torque
        out = []
        for stop in self.joint_stops:
            motion = np.zeros(model.nv)
            for name, coefficient in stop["motion"].items():
                motion[model.joints[model.getJointId(name)].idx_v] = coefficient
            out.append(float(motion @ needed) / stop["motion"][stop["joint"]])
        return np.array(out)

    def _rolling_free(self, mode: str, value: float, shares: np.ndarray, check: bool) -> BatchSolution:
        """The zero-torque solution of a stance with no driven wheel (every wheel on the ground rolls free): no drive
        and no brake acts, so gravity alone sets the motion, which must be the one asked.

        Raises:
            RollsFreeError: Gravity alone gives another forward acceleration (a slope, or an acceleration asked).
            OptionError: A drive torque asked of wheels that roll free.
        """
        from .errors import RollsFreeError

        rolling = [w.joint for w, on in zip(self.rover.wheels, self.stance) if on]
        if mode == "torque" and value != 0.0:
            raise OptionError("torque_Nm", value, f"no driven wheel touches the ground ({', '.join(rolling)} roll "
                              "free), so no drive torque acts; give 0 or drive a wheel")
        out = self._batch("torque", np.zeros(1), shares[None, :])
        asked = value if mode == "accel" else float(out["accel_m_s2"][0])
        if abs(asked - float(out["accel_m_s2"][0])) > STILL_ACCEL_M_S2:
            raise RollsFreeError(rolling, float(out["accel_m_s2"][0]), asked,
                                 "drive a wheel (a <transmission> for it, or leave it out of free_joints)")
        residual = float(out["kkt_residual"][0])
        if check and residual > CONSISTENCY_TOLERANCE:
            raise SpecificationError(residual, self._contradiction())
        return out

    def _on_brakes(self, out: BatchSolution) -> BatchSolution:
        """The zero-torque solution ``out`` of a rover that cannot roll, on its brakes (:func:`hold_on_brakes`):
        with the brake torques ("brake_torques_Nm", forward, per wheel) and the directions they leave open
        ("brake_directions" (n, k), "brake_torque_directions" (nw, k))."""
        weights = np.ones(self.response.shape[0]) if self.kkt_weights is None else self.kkt_weights
        x, torques, directions, holding = hold_on_brakes(out["unknowns"], self.response[None], weights,
                                                         self.stance[None], self.nv,
                                                         self._still_gain(BRAKE_MOTION_FRACTION))
        solved = self._solution(x, torques, torques.sum(axis=1), out["accel_m_s2"])
        solved["brake_torques_Nm"] = torques[0]
        solved["brake_directions"], solved["brake_torque_directions"] = directions[0], holding[0]
        return solved

    def _still_gain(self, fraction: float) -> float:
        """``fraction`` of the acceleration a unit torque gives a rolling rover, about 1 / (r M) [m/s^2 per N·m]."""
        return fraction / (max(w.radius_m for w in self.rover.wheels) * self.total_mass_kg)

    def joint_is_held(self, idx_v: int) -> bool:
        """Whether the contacts and couplings fix velocity ``idx_v`` once the forward speed is given."""
        return bool(np.linalg.norm(self.unheld_motions[idx_v]) <= 1e-9)

    def unheld_joints(self) -> list[str]:
        """The chassis rotations ("chassis pitch" on the planar root; "chassis roll/pitch/yaw", about its own axes,
        on the free-flyer root) and the passive joints that the contacts and couplings do not hold (the mechanism
        can move there)."""
        names = [f"chassis {axis}" for axis, k in self.root.rotations if not self.joint_is_held(k)]
        return names + [name for name in self.rover.passive_joints if not self.joint_is_held(self._idx_v(name))]

    def split_has_no_effect(self, weights: np.ndarray) -> bool:
        """Whether a split other than the equal one changes no determined quantity: it changes the accelerations and
        reactions only along the null space (the undetermined shares of coupled wheels)."""
        equal = split_weights(self.rover)  # the default: equal over the driven wheels
        if not self.nc or not equal.any() or np.max(np.abs(weights - equal)) <= 1e-12:
            return False
        rows = slice(0, self.nv + self.kin.components * self.nw)
        change = self.response[rows] @ (weights - equal)
        null = self.null_space[rows]
        if null.shape[1]:
            change = change - null @ np.linalg.lstsq(null, change, rcond=None)[0]
        return bool(np.linalg.norm(change) <= 1e-9 * max(np.linalg.norm(self.response[rows] @ equal), 1e-300))

    def _idx_v(self, joint: str) -> int:
        return self.rover.model.joints[self.rover.model.getJointId(joint)].idx_v

    def _contradiction(self) -> str:
        if self.couplings.shape[0]:
            return ("the wheels coupled by <mimic> cannot all roll without slip here (different radii, or different "
                    "contact angles on a curved profile); drop the couplings (couplings=False)")
        return ("the kinematic specifications contradict each other (the wheels cannot all roll without slip: steered "
                "wheels without a common centre of rotation)")

    def _in_cones(self, x: np.ndarray, mu: float, free: np.ndarray | None = None):
        """(x, y, the wheels at their cone's limit): ``x`` moved by ``free @ y`` along the directions the model leaves
        open (default the KKT's null space, which changes no equation: only the reactions the rigid model leaves
        open; a rover on its brakes adds the brake torques') to the minimum of sum |lambda_i|^2 / k_i with every stance
        wheel inside its friction cone, mu n - sqrt(t^2 + l^2) >= 0. Two SLSQP solves over the null-space
        coordinates y (a few): the largest smallest cone margin first (it says whether any choice is within the
        cones, and gives a start inside them), then the weighted minimum from there. The cones are convex, so the
        minimum found is the minimum.

        Raises:
            SlidingError: No choice is within every cone.
        """
        from scipy.optimize import minimize

        from .errors import SlidingError
        from .limits import FRICTION_COEFFICIENT, check_interval

        mu = check_interval("mu", mu, (1e-6, FRICTION_COEFFICIENT), "", "a soil's friction coefficient")
        nv, weight_N = self.nv, self.total_mass_kg * 9.81
        stance = np.flatnonzero(self.stance)
        rows = nv + self.kin.reaction_rows[stance]  # (s, c): tangential (, lateral), normal of each stance wheel
        null = self.kkt.null_space if free is None else free
        smooth = (1e-9 * weight_N) ** 2  # keeps the cone's gradient defined at its apex

        def margins(y):
            lam = (x + null @ y)[rows]
            return mu * lam[:, -1] - np.sqrt(np.sum(lam[:, :-1] ** 2, axis=1) + smooth)

        def margins_jac(y):
            lam = (x + null @ y)[rows]
            size = np.sqrt(np.sum(lam[:, :-1] ** 2, axis=1) + smooth)
            d = np.c_[-lam[:, :-1] / size[:, None], np.full(len(stance), mu)]  # (s, c)
            return np.einsum("sc,scy->sy", d, null[rows])

        tolerance = 1e-9 * weight_N
        k = null.shape[1]
        at_equal_stiffness = margins(np.zeros(k))
        if at_equal_stiffness.min() >= -tolerance:
            return x, np.zeros(k), self._at_limit(at_equal_stiffness, stance, weight_N)
        if k:
            scale = weight_N  # y in newtons: the problem's scale
            first = minimize(lambda z: -z[-1] / scale, np.r_[np.zeros(k), at_equal_stiffness.min()],
                             jac=lambda z: np.r_[np.zeros(k), -1.0 / scale], method="SLSQP",
                             constraints=[{"type": "ineq", "fun": lambda z: (margins(z[:-1]) - z[-1]) / scale,
                                           "jac": lambda z: np.c_[margins_jac(z[:-1]), -np.ones(len(stance))] / scale}],
                             options={"maxiter": 200, "ftol": 1e-14})
            y = first.x[:-1]
        else:
            y = np.zeros(0)
        if margins(y).min() < -tolerance:
            lam = (x + null @ y)[rows]
            need = np.linalg.norm(lam[:, :-1], axis=1) / np.maximum(lam[:, -1], 1e-300)
            beyond = margins(y) < -tolerance
            raise SlidingError(mu, {self.rover.wheels[stance[i]].joint: float(need[i])
                                    for i in np.flatnonzero(beyond)})
        weights = np.ones(x.size) if self.kkt_weights is None else self.kkt_weights  # the resolution's norm
        second = minimize(lambda v: float(np.sum(weights * (x + null @ v) ** 2)) / weight_N**2, y,
                          jac=lambda v: 2.0 * null.T @ (weights * (x + null @ v)) / weight_N**2, method="SLSQP",
                          constraints=[{"type": "ineq", "fun": lambda v: margins(v) / weight_N,
                                        "jac": lambda v: margins_jac(v) / weight_N}],
                          options={"maxiter": 200, "ftol": 1e-15})
        if second.success and margins(second.x).min() >= -tolerance:
            y = second.x
        moved = x + null @ y
        return moved, y, self._at_limit(margins(y), stance, weight_N)

    def _at_limit(self, margins, stance, weight_N) -> tuple:
        return tuple(self.rover.wheels[stance[i]].joint for i in np.flatnonzero(margins <= 1e-6 * weight_N))

    def _result(self, mode: str, out: dict, weights: np.ndarray, shares: np.ndarray, cannot_roll: bool,
                mu: float | None) -> ObservativeResult:
        nv, nw, nc, kin = self.nv, self.nw, self.nc, self.kin
        x = out["unknowns"][0]
        braked = "brake_torques_Nm" in out  # on its brakes: the torques are unknowns too (:meth:`_on_brakes`)
        free, forward_torques = self.null_space, shares * float(out["total_torque_Nm"][0])
        if braked:
            free = np.c_[self.null_space, out["brake_directions"]]
            forward_torques = out["brake_torques_Nm"]
        limited = ()
        if mu is not None:
            x, y, limited = self._in_cones(x, mu, free)
            if braked:
                forward_torques = forward_torques + out["brake_torque_directions"] @ y[self.null_space.shape[1]:]
        accel = float(out["accel_m_s2"][0]) if mu is None else float(kin.forward_row @ x[:nv] + kin.forward_drift)
        torque = float(np.sum(forward_torques)) if braked else float(out["total_torque_Nm"][0])
        rows, c = kin.reaction_rows, kin.components
        determinate, determinate_unknowns = self.kkt.determinate, self._determinate
        rank_deficiency = int(out["rank_deficiency"])
        if braked:  # what the brakes leave open is not determined either
            basis, sv, _ = np.linalg.svd(free, full_matrices=False)
            basis = basis[:, sv > RANK_TOLERANCE * max(sv[0] if sv.size else 0.0, 1e-300)]
            rank_deficiency = basis.shape[1]
            determinate_unknowns = np.linalg.norm(basis, axis=1) <= DETERMINACY_TOLERANCE

            def determinate(combination):
                return bool(np.linalg.norm(combination @ basis)
                            <= DETERMINACY_TOLERANCE * max(np.linalg.norm(combination), 1e-300))
        points, frames = kin.contact_points_in_world_m, kin.frames_in_world
        on = self.stance
        lam = np.where(on[:, None], x[nv + rows], 0.0)  # (wheels, components); a lifted wheel: exactly none
        # a lifted wheel's zero reactions are no reactions of a contact: marked not determinate
        flags = (determinate_unknowns[nv + rows] & on[:, None]).tolist()
        forces = (frames @ lam[:, :, None])[:, :, 0].tolist()  # the ground's force on each wheel, world frame
        values, points_list = lam.tolist(), points.tolist()
        torques = (np.array([w.axis_sign for w in self.rover.wheels]) * forward_torques).tolist()
        # a brake's torque is whatever its wheel's reaction needs; an undriven wheel has none (exactly 0)
        torque_flags = (~(on & braked & self.rover.driven)).tolist()
        angles = None if self.contact_angles_rad is None else self.contact_angles_rad.tolist()
        stiffness = None if self.stiffness is None else self.stiffness.tolist()
        wheels = []
        for i, wheel in enumerate(self.rover.wheels):
            tangential, normal = values[i][0], values[i][-1]
            lateral = values[i][1] if c == 3 else None
            wheels.append(WheelReaction(
                joint=wheel.joint, radius_m=wheel.radius_m, tangential_N=tangential, normal_N=normal,
                friction_ratio=math.hypot(tangential, lateral or 0.0) / normal if normal > 0 else math.inf,
                drive_torque_Nm=torques[i], tangential_determinate=flags[i][0], normal_determinate=flags[i][-1],
                drive_torque_determinate=torque_flags[i], driven=wheel.driven,
                contact_point_in_world_m=tuple(points_list[i]), force_in_world_N=tuple(forces[i]),
                in_contact=bool(on[i]), gap_m=0.0 if on[i] else float(max(kin.gaps_m[i], 0.0)), lateral_N=lateral,
                lateral_determinate=flags[i][1] if c == 3 else None,
                contact_angle_rad=None if angles is None else angles[i],
                stiffness=None if stiffness is None else stiffness[i]))
        axle_list = []
        for group in self.axle_groups:  # (sums of a few floats in Python: numpy's cost more than they do)
            tangential, normal = np.zeros(x.size), np.zeros(x.size)
            tangential[nv + rows[group, 0]] = 1.0
            normal[nv + rows[group, -1]] = 1.0
            axle_list.append(AxleReaction(
                x_m=sum(points_list[i][0] for i in group) / len(group),
                joints=tuple(self.rover.wheels[i].joint for i in group),
                tangential_N=sum(values[i][0] for i in group), normal_N=sum(values[i][-1] for i in group),
                tangential_determinate=determinate(tangential), normal_determinate=determinate(normal)))
        return ObservativeResult(
            rover=self.rover.name, mode=mode, accel_m_s2=accel, total_torque_Nm=torque, slope_deg=self.slope_deg,
            speed_m_s=self.speed_m_s, wheels=tuple(wheels), axles=tuple(axle_list),
            coupling_torques_Nm=tuple(float(v) for v in x[nv + c * nw:nv + c * nw + nc]),
            joint_accelerations=x[:nv].copy(), kkt_residual=float(out["kkt_residual"][0]),
            rank_deficiency=rank_deficiency, weights=np.array(weights, dtype=float), q=kin.q.copy(),
            v=kin.v.copy(), kinematics=kin, external_forces=self.external_forces,
            warnings=tuple(self.root.warnings(self, x, weights, cannot_roll)), heading_deg=self.yaw_deg,
            terrain=self.terrain.name, total_mass_kg=self.total_mass_kg,
            com_in_world_m=None if getattr(kin, "com_in_world_m", None) is None else kin.com_in_world_m.copy(),
            gravity_in_world_m_s2=np.array(self.rover.model.gravity.linear),
            mu=None if mu is None else float(mu), at_friction_limit=limited)

def check_stands(rover: Rover, hint: str = STANDING_HINT) -> None:
    """Refuse a rover whose mechanism can move on flat ground (a :class:`~rover_pin.errors.MechanismError` naming
    the joints the wheels do not hold, and ``hint``): its reactions would be a motion's first instant.

    Raises:
        MechanismError: The contacts and couplings leave the chassis or a passive joint free.
    """
    from .errors import MechanismError

    free = ObservativeProblem(rover).unheld_joints()
    if free:
        raise MechanismError(free, hint)


# --- the two roots: what differs between them, chosen once ------------------------------------------------------


def _rest_planar(rover: Rover, terrain: Surface, x_m: float, y_m: float, yaw_rad: float, speed_m_s: float):
    """(q, stance or None) on the planar root: every wheel on the profile (:func:`rover_pin.contact.settle`), or,
    where not every wheel can touch (a wheel over a dip finds no single ground point on the way, a joint on its
    stop), the stance the rover at rest really takes (:func:`rover_pin.contact.settle_unilateral`: a rigid rover on
    two wheels, an articulated one on as many as it has unknowns)."""
    try:
        return _within_limits(rover, settle(rover, terrain, x_m)), None
    except (TerrainContactError, TerrainError) as first:
        if speed_m_s != 0.0:
            raise
        try:
            q, gaps = settle_unilateral(rover, terrain, x_m)
        except (TerrainContactError, TerrainError):
            raise first from None
        return q, np.abs(gaps) <= touch_tolerances_m(rover)


def _rest_free_flyer(rover: Rover, terrain: Surface, x_m: float, y_m: float, yaw_rad: float, speed_m_s: float):
    """(q, stance or None) on the free-flyer root: a rigid rover's exact rest pose (:func:`rover_pin.poses.rest_pose`)
    where the surface is vectorised, else every wheel on the ground, or the stance the rover really takes."""
    from .poses import rest_pose, rigid, vectorised  # the free flyer's only: the planar analysis starts without it

    if rigid(rover) and vectorised(terrain):
        return rest_pose(rover, terrain, x_m, y_m, yaw_rad)
    q = _batched_rest(rover, terrain, x_m, y_m, yaw_rad)  # the maps' own route: a map's cell is this pose
    if q is not None:
        return _within_limits(rover, q), None
    try:
        return _within_limits(rover, settle(rover, terrain, x_m, y_m, yaw_rad)), None
    except TerrainContactError:
        try:
            q, gaps = settle_unilateral(rover, terrain, x_m, y_m, yaw_rad)
        except TerrainContactError:
            if not rover.passive_joints:
                raise
            # the energy's SLSQP can leave the level start for a flipped rover: the stances near it instead
            from .articulated import settle_stances

            q, gaps = settle_stances(rover, terrain, x_m, y_m, yaw_rad)
        return _within_limits(rover, q), np.abs(gaps) <= touch_tolerances_m(rover)


def _batched_rest(rover: Rover, terrain: Surface, x_m: float, y_m: float, yaw_rad: float):
    """An articulated rover's rest pose with every wheel down by :class:`rover_pin.articulated.ArticulatedPoses`,
    as a map finds it (Newton from the level chassis: where the gaps have several roots, the map's cell and
    ``analyze --3d`` then take the same), or None where it does not rest so there (the settle decides)."""
    from .articulated import ArticulatedPoses
    from .poses import vectorised

    if not vectorised(terrain):
        return None
    terrain.check_inside(x_m, y_m, "the chassis")
    try:
        poses = ArticulatedPoses(rover, terrain)
    except InputError:
        return None
    rest = poses.rest(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]))
    if not rest.rests[0]:
        beyond = joints_beyond_limits(rover, rest.q[0])
        if beyond and np.all(np.abs(rest.gaps_m[0]) <= touch_tolerances_m(rover)) and np.all(
                rest.loads_N[0] >= -1e-9 * poses.weight_N):
            # it rests there but for its stops (the settle would find another root): the rest goes with the error
            raise JointLimitError(beyond, rest=(rest.u[0], rest.q[0]))
        return None
    check_wheels_on_terrain(rover, terrain, poses._wheels(rest.q[:1])[2][0], rest.contact_points_m[0])
    return rest.q[0]


STOP_ROUNDS = 4
"""How many times a rest pose may put further joints on their stops (a joint held on its stop can push another
beyond its own)."""


def _rest_on_stops(rover: Rover, terrain: Surface, x_m: float, y_m: float, yaw_rad: float, speed_m_s: float, root,
                   beyond: JointLimitError):
    """(rover with the stopped joints held, q, stance, stops): the rest pose of a rover whose every-wheel rest would
    turn passive joints beyond their URDF limits. Each such joint goes to the limit it passed, with its coupled
    group (a differential's other rocker at its coupled angle), held there by its stop (:meth:`Rover.on_stops`);
    the rest is found again with the other joints free, and the wheels that cannot reach the ground lift (the
    unilateral rest). The minimum of the energy with the joint on its bound is that rest, where the stop pushes
    (:meth:`ObservativeProblem._on_stops` checks it from the reactions).

    Raises:
        JointLimitError: ``beyond`` again where the stop cannot hold it: at speed, a coupled joint beyond its own
            limit at the stop's angle, a rover edited after loading (its URDF would rebuild another), or a rest that
            still turns joints beyond their limits after :data:`STOP_ROUNDS` rounds.
    """
    from .articulated import settle_stances

    if speed_m_s != 0.0:
        raise beyond
    limits = {name: (lower, upper) for name, _, lower, upper in limited_joints(rover)}
    motions = passive_motions(rover)
    model = rover.model
    index = {model.names[j]: j for j in range(1, model.njoints)}
    angles, stops, error = {}, {}, beyond
    free = beyond.rest if beyond.rest is not None else _free_rest(rover, terrain, x_m, y_m, yaw_rad)
    if free is not None and joints_beyond_limits(rover, free[1]):
        # the joints past their stops at the rest the map finds (the settle's fallback can take another root,
        # past the other stop)
        error = JointLimitError(joints_beyond_limits(rover, free[1]))
    for _ in range(STOP_ROUNDS):
        for name, (angle, lower, upper) in error.joints.items():
            if any(name in stop["motion"] for stop in stops.values()):
                continue  # a coupled joint of a group already on a stop (a differential's other rocker)
            limit, side = (upper, "upper") if angle > upper else (lower, "lower")
            column = motions[model.joints[index[name]].idx_v]
            k = int(np.argmax(np.abs(column)))
            group = {model.names[j]: float(motions[model.joints[j].idx_v, k]) for j in range(2, model.njoints)
                     if model.joints[j].nv == 1 and motions[model.joints[j].idx_v, k] != 0.0}
            if any(model.joints[index[member]].nq != 1 for member in group):
                raise beyond  # a continuous joint coupled to the stopped one: no angle to hold it at here
            neutral = {n: float(rover.q_neutral[model.joints[index[n]].idx_q]) for n in group}
            t = (limit - neutral[name]) / group[name]
            for member, coefficient in group.items():
                angles[member] = neutral[member] + coefficient * t
                lo, hi = limits.get(member, (-np.inf, np.inf))
                if not lo - 1e-9 <= angles[member] <= hi + 1e-9:
                    raise beyond
            on_limit = [m for m in group if m != name and min(abs(angles[m] - bound) for bound in
                                                               limits.get(m, (np.inf, np.inf))) <= 1e-9]
            stops[name] = {"joint": name, "side": side, "limit_rad": float(limit),
                           "coupled": [m for m in group if m != name], "coupled_on_stops": on_limit,
                           "motion": group, "angles": {m: float(angles[m]) for m in group}}
        try:
            held = rover.on_stops(angles)
        except InputError:
            raise beyond from None
        if abs(held.total_mass_kg - rover.total_mass_kg) > 1e-9 * rover.total_mass_kg:
            raise beyond  # edited after loading: the URDF would rebuild another rover
        try:
            if held.spatial and free is not None:  # every wheel down as the map finds it, else the stances near it
                q, stance = _batched_rest(held, terrain, x_m, y_m, yaw_rad), None
                if q is None:
                    q, gaps = settle_stances(held, terrain, x_m, y_m, yaw_rad, _held_unknowns(rover, held, free[0]))
                    stance = np.abs(gaps) <= touch_tolerances_m(held)
                else:
                    q = _within_limits(held, q)
            else:
                try:
                    q, stance = root.rest(held, terrain, x_m, y_m, yaw_rad, speed_m_s)
                except TerrainContactError:
                    if held.spatial:
                        q, gaps = settle_stances(held, terrain, x_m, y_m, yaw_rad)  # the wheels the stop lifts
                    else:
                        q, gaps = settle_unilateral(held, terrain, x_m)
                    stance = np.abs(gaps) <= touch_tolerances_m(held)
        except JointLimitError as again:
            error = again
            continue
        except TerrainContactError:
            raise beyond from None
        return held, q, stance, tuple(stops[name] for name in sorted(stops))
    raise beyond


def _free_rest(rover: Rover, terrain: Surface, x_m: float, y_m: float, yaw_rad: float):
    """(u, q) of the free rover's every-wheel rest, its limits ignored (batched from the level chassis, as the map
    and ``analyze --3d`` find it: :class:`rover_pin.articulated.ArticulatedPoses`), or None where the surface is not
    vectorised or that rest does not converge."""
    from .articulated import ArticulatedPoses
    from .poses import vectorised

    if not vectorised(terrain):
        return None
    try:
        rest = ArticulatedPoses(rover, terrain).rest(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]))
    except InputError:
        return None
    if not np.all(np.abs(rest.gaps_m[0]) <= touch_tolerances_m(rover)):
        return None
    return rest.u[0], rest.q[0]


def _held_unknowns(rover: Rover, held: Rover, u):
    """The held rover's rest unknowns (:class:`rover_pin.contact.RestPose`) from the free rover's ``u``: the stopped
    joints left out (a start near the rest on the stops)."""
    if u is None:
        return None
    free = list(rover.passive_joints)
    return np.r_[u[:3], [u[3 + free.index(name)] for name in held.passive_joints]]


def _pushes(stop: dict, torque_Nm: float, mass_kg: float) -> bool:
    """Whether a stop's torque pushes its joint back within its limits (<= 0 at an upper stop), to 1e-9 m g · 1 m."""
    tolerance = 1e-9 * mass_kg * 9.81
    return torque_Nm <= tolerance if stop["side"] == "upper" else torque_Nm >= -tolerance


def _within_limits(rover: Rover, q):
    """``q``, refused (JointLimitError) where it turns a passive joint beyond its URDF limits."""
    beyond = joints_beyond_limits(rover, q)
    if beyond:
        raise JointLimitError(beyond)
    return q


def _planar_slope_deg(kin, terrain: Surface) -> float:
    """The mean contact angle: the reference tangent's [deg]."""
    return float(np.degrees(np.arctan2(kin.reference_tangent_in_world[1], kin.reference_tangent_in_world[0])))


def _spatial_slope_deg(kin, terrain: Surface) -> float:
    """A plane's slope, else the forward direction's elevation [deg]."""
    slope = getattr(terrain, "slope_deg", None)
    return float(np.degrees(np.arcsin(np.clip(kin.forward_in_world[2], -1, 1)))) if slope is None else slope


def _planar_inputs(q, yaw_deg: float, speed_m_s: float) -> str:
    return f"x_m = {float(q[0]):g}, speed_m_s = {speed_m_s:g}"  # the chassis root's x, as settled


def _spatial_inputs(q, yaw_deg: float, speed_m_s: float) -> str:
    return f"x_m = {float(q[0]):g}, y_m = {float(q[1]):g}, yaw_deg = {yaw_deg:g}, speed_m_s = {speed_m_s:g}"


@dataclass(frozen=True)
class Root:
    """What the observative analysis does differently on one root joint; everything else is shared.

    Attributes:
        name: "planar" or "free-flyer".
        rest: (rover, terrain, x, y, yaw, speed) -> (q, stance or None): the settled pose.
        equal_stiffness: Whether the resolution of an indeterminate problem is the equal-stiffness one by default
            (free-flyer, :data:`RESOLUTION`); else the minimum-norm solution (the paper's planar model).
        lifts_pulled_wheels: Whether :meth:`ObservativeProblem.solve` lifts a wheel the terrain would have to pull
            down (unilateral contact); the planar root reports the pull (negative normal, friction ratio inf).
        rotations: (name, velocity index) of the chassis rotations, for :meth:`ObservativeProblem.unheld_joints`.
        slope_deg: (kinematics, terrain) -> the result's slope [deg].
        inputs: (q, yaw_deg, speed) -> the inputs named in a KKT failure's message.
        contract: result -> its JSON contract.
        warnings: (problem, x, cannot_roll) -> (code, message) pairs.
    """

    name: str
    rest: Callable
    equal_stiffness: bool
    lifts_pulled_wheels: bool
    rotations: tuple
    slope_deg: Callable
    inputs: Callable
    contract: Callable
    warnings: Callable


def _planar_warnings(problem: ObservativeProblem, x: np.ndarray, weights: np.ndarray, cannot_roll: bool):
    """A chassis pitch or passive joints the wheels do not hold, a split with no effect, a rover that cannot roll."""
    # The rank test of the contacts and couplings (as in 3-D), not the acceleration: a mechanism that can move is
    # reported on flat ground too, where symmetry may leave its first-instant acceleration at zero.
    free = problem.unheld_joints()
    if "chassis pitch" in free:
        yield ("pitch-not-held", f"the wheels do not hold the chassis pitch (pitch acceleration {x[2]:.3g} "
               "rad/s^2, > 0 nose down): fewer than two axles or a free passive joint; the rover would tip, and "
               "the reactions are those of that motion's first instant, not of a standing rover")
    moving = [name for name in free if name != "chassis pitch"]
    if moving:
        names = ", ".join(moving[:6]) + (f" and {len(moving) - 6} more" if len(moving) > 6 else "")
        yield ("passive-joint-moves", f"the wheels do not hold the passive joints {names}: the mechanism can "
               "move (rockers without a differential: differential=(LEFT, RIGHT)); lock them "
               "(lock_passive=True) if they are not rockers or bogies")
    if problem.split_has_no_effect(weights):
        pairs = ", ".join(f"{c.follower} mimics {c.leader}" for c in problem.rover.couplings)
        yield ("split-no-effect", f"the torque split changes no reaction: the wheels are coupled by <mimic> "
               f"({pairs}), so a torque on one drives the others; only the total per coupled group counts")
    if cannot_roll:
        yield _CANNOT_ROLL


def _spatial_warnings(problem: ObservativeProblem, x: np.ndarray, weights: np.ndarray, cannot_roll: bool):
    """Rotations or passive joints the wheels do not hold, a rover that cannot roll, a wheel pulled down."""
    free = problem.unheld_joints()
    if free:
        yield ("not-held", f"the wheels do not hold {', '.join(free)}: the rover would roll over or its "
               "mechanism would move (one track of wheels, or a free passive joint); the reactions are those of "
               "that motion's first instant, not of a standing rover")
    if cannot_roll:
        yield _CANNOT_ROLL
    normal = x[problem.nv + problem.kin.reaction_rows[:, -1]]
    lifted = [w.joint for w, on, n in zip(problem.rover.wheels, problem.stance, normal) if on and n < 0.0]
    if lifted:
        yield ("wheel-lift", f"the terrain would have to pull {', '.join(lifted)} down (normal load <= 0): the "
               "wheel lifts and the rigid-contact answer does not hold")


_CANNOT_ROLL = ("cannot-roll", "the wheels cannot roll together (no common centre of rotation), so the rover stands "
                "on its brakes: each brake holds whatever torque its wheel's reaction needs, so the torques are not "
                "determined (the resolution's choice is shown, flagged), and the torque split plays no part")

ROOTS = {
    False: Root("planar", _rest_planar, equal_stiffness=False, lifts_pulled_wheels=False,
                rotations=(("pitch", 2),), slope_deg=_planar_slope_deg, inputs=_planar_inputs,
                contract=_planar_contract, warnings=_planar_warnings),
    True: Root("free-flyer", _rest_free_flyer, equal_stiffness=True, lifts_pulled_wheels=True,
               rotations=(("roll", 3), ("pitch", 4), ("yaw", 5)), slope_deg=_spatial_slope_deg,
               inputs=_spatial_inputs, contract=_spatial_contract, warnings=_spatial_warnings),
}
"""The two roots by ``rover.spatial``: the one place the observative analysis chooses between them."""




def _stiffness(stiffness, n: int, equal_by_default: bool) -> np.ndarray | None:
    """The relative contact stiffnesses (n,) of the resolution, or None for the minimum-norm one."""
    if stiffness is None:
        return np.ones(n) if equal_by_default else None
    values = np.asarray([float(k) for k in stiffness])
    if values.size != n or not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise OptionError("stiffness", list(stiffness), f"give {n} relative stiffnesses > 0, one per wheel "
                          "(front to rear)")
    return values


def analyze(rover: Rover, terrain: Surface | None = None, *, accel_m_s2: float | None = None,
            torque_Nm: float | None = None, alpha: float | None = None, split=None, **problem) -> ObservativeResult:
    """Observative reactions of a rover on a terrain (flat by default), on its root joint.

    Give ``accel_m_s2`` (required motion, Eq. 18; the default with 0) or ``torque_Nm`` (total drive torque,
    Eq. 13). The split is ``alpha`` (T_rear = alpha · T_front) or ``split`` (ratios per wheel or per axle);
    the default is equal torque on every wheel. ``problem``: the arguments of :class:`ObservativeProblem` (speed_m_s,
    x_m, y_m, yaw_deg, couplings, stiffness, ...).
    """
    solver = ObservativeProblem(rover, terrain, **problem)
    weights = split_weights(rover, alpha=alpha, split=split)
    return solver.solve(accel_m_s2=accel_m_s2, torque_Nm=torque_Nm, weights=weights)


SpatialProblem = ObservativeProblem  # the names before the two roots shared one problem
analyze3d = analyze
