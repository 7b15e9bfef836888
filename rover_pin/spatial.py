"""3-D observative analysis: the reactions that keep every wheel rolling without longitudinal or lateral slip and
without penetration, on a plane or a heightmap, for a rover with a free-flyer root.

The KKT system is the planar one (:mod:`rover_pin.observative`) with three rows per wheel (:mod:`rover_pin.contact`):
unknowns x = [a (nv); lambda (3 per wheel: longitudinal, lateral, normal); mu (couplings)], and
``M a - A^T lambda - C^T mu = -b + Q_ext + S w T``, ``A a = -drift``, ``C a = 0``, plus, in accel mode, the COM
acceleration along the rover's forward direction in the terrain plane.

**Signs.** ``longitudinal_N`` > 0 pushes the wheel forward along its rolling direction t, ``lateral_N`` > 0 pushes it
toward the rover's left along l, ``normal_N`` > 0 pushes it out of the ground along n (frames in
:mod:`rover_pin.contact`); ``force_in_world_N`` = t long + l lat + n normal is the ground's force on the wheel.

**Indeterminacy.** A rigid chassis on four wheels is statically indeterminate. Among all reactions the rigid model
allows, rover-pin returns the one of least elastic energy for contacts of relative stiffness k_i (equal by default):
the minimum of sum_i |lambda_i|^2 / k_i over the three components of every wheel (:class:`rover_pin.kkt.KKT`). Each
component the rigid model does not determine is flagged; determined ones do not depend on the stiffness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .contact import Contacts3D, contacts, settle, settle_unilateral, touch_tolerances_m
from .errors import OptionError, SpecificationError, TerrainContactError
from .kkt import KKT, assemble
from .limits import check_accel, check_heading, check_position, check_speed, check_torque
from .model import Rover, axles
from .observative import CONSISTENCY_TOLERANCE, check_values, coupling_rows, split_weights, stance_shares
from .poses import RigidPoses, rigid, vectorised
from .terrain import Plane, Surface

NORMAL_TOLERANCE = 1e-9
"""A stance wheel's normal load below -this fraction of the rover's weight lifts it (unilateral contact) [-]."""

RESOLUTION = ("equal contact stiffness: among the reactions the rigid model allows, the minimum of sum_i "
              "|lambda_i|^2 / k_i over the longitudinal, lateral and normal components of every wheel")


@dataclass(frozen=True)
class SpatialWheelReaction:
    """One wheel's reaction in 3-D (signs in the module docstring); [N], [m]."""

    joint: str
    radius_m: float
    longitudinal_N: float
    lateral_N: float
    normal_N: float
    contact_point_in_world_m: tuple
    force_in_world_N: tuple
    longitudinal_determinate: bool
    lateral_determinate: bool
    normal_determinate: bool
    drive_torque_Nm: float
    stiffness: float
    in_contact: bool = True
    """Whether the wheel is in the rover's stance (touching and loaded); a lifted wheel carries nothing."""
    gap_m: float = 0.0
    """Its rim's height above the terrain [m] (0 when in contact)."""

    @property
    def friction_ratio(self) -> float:
        """sqrt(longitudinal^2 + lateral^2) / normal [-]; inf where the wheel would lift (normal <= 0)."""
        return math.hypot(self.longitudinal_N, self.lateral_N) / self.normal_N if self.normal_N > 0 else math.inf


@dataclass(frozen=True, eq=False)
class SpatialResult:
    """A frozen 3-D observative result; :meth:`to_dict` gives the ``analyze --3d --json`` contract."""

    rover: str
    mode: str
    accel_m_s2: float
    total_torque_Nm: float
    slope_deg: float
    heading_deg: float
    speed_m_s: float
    terrain: str
    wheels: tuple
    axles: tuple
    total_mass_kg: float
    com_in_world_m: np.ndarray
    gravity_in_world_m_s2: np.ndarray
    kkt_residual: float
    rank_deficiency: int
    joint_accelerations: np.ndarray
    q: np.ndarray
    contacts: Contacts3D = field(repr=False)
    warnings: tuple = ()
    mu: float | None = None
    """The friction coefficient the reactions were kept within (None: no friction cones)."""
    at_friction_limit: tuple = ()
    """With ``mu``: the wheels whose reactions sit on their cone (|tangential| = mu normal)."""

    def normal_N(self) -> np.ndarray:
        return np.array([w.normal_N for w in self.wheels])

    def forces_in_world_N(self) -> np.ndarray:
        return np.array([w.force_in_world_N for w in self.wheels])

    def to_dict(self) -> dict:
        import pinocchio as pin

        chassis = pin.XYZQUATToSE3(self.q[:7])  # the free-flyer root joint's frame is the chassis frame
        wheels = []
        for w in self.wheels:
            in_chassis = chassis.actInv(np.asarray(w.contact_point_in_world_m, dtype=float))
            wheels.append({
                "joint": w.joint, "x_m": w.contact_point_in_world_m[0], "radius_m": w.radius_m,
                "x_in_chassis_m": float(in_chassis[0]), "y_in_chassis_m": float(in_chassis[1]),
                "tangential_N": w.longitudinal_N, "normal_N": w.normal_N, "friction_ratio": w.friction_ratio,
                "drive_torque_Nm": w.drive_torque_Nm, "tangential_determinate": w.longitudinal_determinate,
                "normal_determinate": w.normal_determinate, "longitudinal_N": w.longitudinal_N,
                "lateral_N": w.lateral_N, "contact_point_in_world_m": list(w.contact_point_in_world_m),
                "force_in_world_N": list(w.force_in_world_N), "longitudinal_determinate": w.longitudinal_determinate,
                "lateral_determinate": w.lateral_determinate, "relative_stiffness": w.stiffness,
                "in_contact": w.in_contact, "gap_m": w.gap_m})
        return {"rover": self.rover, "model": "3d", "mode": self.mode, "accel_m_s2": self.accel_m_s2,
                "total_torque_Nm": self.total_torque_Nm, "slope_deg": self.slope_deg, "heading_deg": self.heading_deg,
                "speed_m_s": self.speed_m_s, "terrain": self.terrain, "total_mass_kg": self.total_mass_kg,
                "com_in_world_m": list(self.com_in_world_m), "gravity_in_world_m_s2": list(self.gravity_in_world_m_s2),
                "wheels": wheels, "axles": _axles_in_chassis(self.axles, wheels), "kkt_residual": self.kkt_residual,
                "rank_deficiency": self.rank_deficiency, "resolution": RESOLUTION if self.rank_deficiency else None,
                "geometry_mismatch_m": float(max((abs(g) for g, w in zip(self.contacts.gaps_m, self.wheels)
                                                  if w.in_contact), default=0.0)),
                "wheels_in_contact": sum(w.in_contact for w in self.wheels),
                "stance": [w.joint for w in self.wheels if w.in_contact],
                "mu": self.mu, "at_friction_limit": list(self.at_friction_limit),
                "warnings": [{"code": c, "message": m} for c, m in self.warnings]}


def _axles_in_chassis(axles, wheels) -> list[dict]:
    """The axle records with ``x_in_chassis_m`` [m]: the mean chassis-frame x of their wheels' contact points (the
    records' ``x_m`` is world x, which at heading 90 is the same for every axle)."""
    x = {w["joint"]: w["x_in_chassis_m"] for w in wheels}
    return [{**a, "x_in_chassis_m": float(np.mean([x[j] for j in a["joints"]]))} for a in axles]


def rest_pose(rover: Rover, surface: Surface, x_m: float, y_m: float, yaw_rad: float):
    """(q, touching per wheel) of a rigid rover at rest (:class:`rover_pin.poses.RigidPoses`, the pose the maps
    use too), with the chassis and its wheels checked to be on the surface where it is known.

    Raises:
        TerrainError: The chassis or a wheel is off the terrain, or on a heightmap's holes.
        TerrainContactError: No three wheels carry the rover with the others above the ground.
    """
    poses = RigidPoses(rover, surface)
    surface.check_inside(x_m, y_m, "the chassis")
    level = poses.wheels_in_world(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]), poses.start([x_m], [y_m]))
    for wheel, center in zip(rover.wheels, level[0][0]):
        surface.check_inside(center[0], center[1], f"wheel {wheel.joint}")
    found = poses.rest([x_m], [y_m], [yaw_rad])
    if not found.stands[0]:
        level = poses.gaps(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]), poses.start([x_m], [y_m]))[0][0]
        why = ("the rover rolls over here: its centre of mass is over no triangle of three wheels on the ground (too "
               "steep across or along); move the rover" if found.tips[0] else
               "a wheel's rim would meet the ground at two places here (the foot of a step or a cliff, curved more "
               "sharply than the wheel), where one contact per wheel does not hold; move the rover"
               if found.two_contacts[0] else
               "no pose puts three wheels on the ground with the others above it (a terrain the rover cannot stand "
               "on here); move the rover or check the URDF")
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, level)}, why)
    q = poses.configurations([x_m], [y_m], [yaw_rad], found)[0]
    centers, _ = poses.wheels_in_world(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]),
                                       np.array([[found.z_m[0], found.roll_rad[0], found.pitch_rad[0]]]))
    for wheel, center, point in zip(rover.wheels, centers[0], found.contact_points_m[0]):
        surface.check_inside(center[0], center[1], f"wheel {wheel.joint}")
        surface.check_solid(point[0], point[1], f"wheel {wheel.joint}")
    return q, found.stance[0].copy()


class SpatialProblem:
    """A 3-D observative problem at one state: settle once, then solve for accelerations, torques or splits.

    Args:
        rover: A rover loaded with ``spatial=True``.
        terrain: A :class:`~rover_pin.terrain.Surface` (default flat ground).
        x_m, y_m: Chassis origin [m]; yaw_deg: its heading (yaw from world +x about +z) [deg].
        speed_m_s: Forward speed [m/s] along the rolling motion the wheels allow.
        stiffness: Relative contact stiffness per wheel (front to rear), default equal.
        couplings: Impose the URDF's <mimic> couplings.
        external_forces: :class:`~rover_pin.loads.ExternalForce` loads.
        q: A configuration to use instead of settling.
        stance: With ``q``, the wheels that touch the terrain there (bool per wheel; default all), as another
            problem's ``settled_stance`` gives them.
    """

    def __init__(self, rover: Rover, terrain: Surface | None = None, x_m: float = 0.0, y_m: float = 0.0,
                 yaw_deg: float = 0.0, speed_m_s: float = 0.0, stiffness=None, couplings: bool = True,
                 external_forces=(), q=None, stance=None):
        from .loads import generalized_forces

        if not rover.spatial:
            raise OptionError("spatial", False, "the 3-D analysis needs a rover loaded with spatial=True")
        x_m, y_m = check_position("x_m", x_m), check_position("y_m", y_m)
        yaw_deg, speed_m_s = check_heading("yaw_deg", yaw_deg), check_speed("speed_m_s", speed_m_s)
        self.rover, self.terrain = rover, Plane(0.0) if terrain is None else terrain
        self.yaw_deg, self.speed_m_s = float(yaw_deg), float(speed_m_s)
        self._inputs = f"x_m = {x_m:g}, y_m = {y_m:g}, yaw_deg = {yaw_deg:g}, speed_m_s = {speed_m_s:g}"
        self.stiffness = self._stiffness(stiffness)
        touching = None
        if q is None and rigid(rover) and vectorised(self.terrain):
            q, touching = rest_pose(rover, self.terrain, x_m, y_m, math.radians(yaw_deg))
        elif q is None:
            try:
                q = settle(rover, self.terrain, x_m, y_m, math.radians(yaw_deg))
            except TerrainContactError:  # not every wheel can touch: the stance the rover really takes
                q, gaps = settle_unilateral(rover, self.terrain, x_m, y_m, math.radians(yaw_deg))
                touching = np.abs(gaps) <= touch_tolerances_m(rover)
        else:
            q = np.asarray(q, float)
            touching = None if stance is None else np.asarray(stance, bool)
        self.couplings = coupling_rows(rover) if couplings else np.zeros((0, rover.model.nv))
        kin = contacts(rover, self.terrain, q)
        self.settled_stance = np.ones(len(rover.wheels), bool) if touching is None else touching
        """The wheels that touch the terrain at rest (all, unless the settle had to lift some)."""
        self.forward = self._forward(kin)
        if self.speed_m_s:
            kin = contacts(rover, self.terrain, q, self._velocity(kin))
        self.kin = kin
        nv, nw, nc = rover.model.nv, len(rover.wheels), self.couplings.shape[0]
        self.nv, self.nw, self.nc = nv, nw, nc
        self.external_forces = tuple(external_forces)
        self._selection = np.zeros((nv, nw))  # generalized force of a forward drive torque on each wheel
        for i, wheel in enumerate(rover.wheels):
            self._selection[wheel.idx_v, i] = wheel.axis_sign
        self._forces = generalized_forces(rover, q, self.external_forces) - kin.nonlinear_effects
        self.axle_groups = axles(rover)
        self._set_stance(self.settled_stance)

    def _set_stance(self, stance) -> None:
        """Build the KKT system with the wheels of ``stance`` (bool per wheel) in contact: a lifted wheel's three
        reaction components are held at zero (rows lambda = 0 in place of its contact rows), so the unknowns keep
        their layout."""
        kin, nv, nw = self.kin, self.nv, self.nw
        self.stance = np.asarray(stance, bool).copy()
        lifted = np.repeat(~self.stance, 3)
        K, self.r0, self.torque_rhs = assemble(kin.mass_matrix, kin.rows, self.couplings, self._forces, kin.drift,
                                               self._selection, lifted=lifted)
        rows = np.where(lifted[:, None], 0.0, kin.rows)  # the stance's rows (a lifted wheel holds nothing)
        n = K.shape[0]
        weights = np.zeros(n)
        weights[nv:nv + 3 * nw] = np.repeat(1.0 / self.stiffness, 3)
        self.kkt_weights = weights  # the resolution's: sum |lambda_i|^2 / k_i
        self.kkt = KKT(K, weights, inputs=self._inputs)
        self.x0 = self.kkt.solve(self.r0)
        self.response = self.kkt.solve(self.torque_rhs)
        # Motions the contacts and couplings allow at zero forward speed (see ObservativeProblem): the chassis's
        # rotation or a passive joint with a component here is not held (a rover on one track of wheels rolls over).
        held = np.vstack([rows, self.couplings, self.forward @ kin.com_jacobian])
        _, sv, vt = np.linalg.svd(held)
        self.unheld_motions = vt[int(np.sum(sv > 1e-10 * max(sv[0], 1e-300))):].T

    def unheld_joints(self) -> list[str]:
        """The chassis rotations ("chassis roll/pitch/yaw", about its own axes) and passive joints not held."""
        names = [f"chassis {axis}" for axis, k in (("roll", 3), ("pitch", 4), ("yaw", 5))
                 if np.linalg.norm(self.unheld_motions[k]) > 1e-9]
        model = self.rover.model
        return names + [name for name in self.rover.passive_joints
                        if np.linalg.norm(self.unheld_motions[model.joints[model.getJointId(name)].idx_v]) > 1e-9]

    def _forward_bias(self) -> float:
        """The velocity part of d/dt (f · v_com) [m/s^2]: the heading f turns with the chassis's yaw about the
        ground normal n (df/dt = (omega · n) n x f), so a steady turn, whose COM speed along f is constant, has
        f · a_com = -((omega · n) n x f) · v_com. Pitching over bumps does not turn the heading: as in the planar
        analysis, the acceleration there is along the terrain."""
        kin = self.kin
        normal = kin.frames_in_world[:, :, 2].mean(axis=0)
        normal /= np.linalg.norm(normal)
        yaw_rate = float(kin.chassis_angular_velocity_in_world @ normal)
        turning = yaw_rate * np.cross(normal, self.forward) @ kin.com_velocity_in_world_m_s
        return float(self.forward @ kin.com_drift + turning)

    def _stiffness(self, stiffness) -> np.ndarray:
        n = len(self.rover.wheels)
        if stiffness is None:
            return np.ones(n)
        values = np.asarray([float(k) for k in stiffness])
        if values.size != n or not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise OptionError("stiffness", list(stiffness), f"give {n} relative stiffnesses > 0, one per wheel "
                              "(front to rear)")
        return values

    def _forward(self, kin: Contacts3D) -> np.ndarray:
        """The rover's forward direction: the chassis x axis in the mean contact plane (unit, world frame)."""
        normal = kin.frames_in_world[:, :, 2].mean(axis=0)
        normal /= np.linalg.norm(normal)
        x_axis = kin.chassis_rotation[:, 0]
        forward = x_axis - (x_axis @ normal) * normal
        return forward / np.linalg.norm(forward)

    def _velocity(self, kin: Contacts3D) -> np.ndarray:
        rows = np.vstack([kin.rows, self.couplings, self.forward @ kin.com_jacobian])
        rhs = np.zeros(rows.shape[0])
        rhs[-1] = self.speed_m_s
        v = np.linalg.lstsq(rows, rhs, rcond=None)[0]
        mismatch = float(np.linalg.norm(rows @ v - rhs)) / abs(self.speed_m_s)
        if mismatch > CONSISTENCY_TOLERANCE:
            raise SpecificationError(mismatch, "the wheels cannot all roll without slip at this speed (steered wheels "
                                     "without a common centre of rotation, or coupled wheels of different radii)")
        return v

    def solve_batch(self, mode: str, values, weights) -> dict:
        """N solves at once (vectorised; the one SVD of this state was done at construction).

        Args:
            mode: "accel" (values are forward accelerations [m/s^2]) or "torque" (total torques [N·m]).
            values: (N,). weights: (N, n_wheels) or (n_wheels,) splits summing to 1.

        Returns:
            dict of arrays: "longitudinal_N", "lateral_N", "normal_N" (N, nw), "total_torque_Nm" and "accel_m_s2"
            (N,), "joint_accelerations" (N, nv). All with the settled stance: no wheel lifts per member (bilateral
            at the touching wheels, unlike :meth:`solve`); a wheel lifted in that stance takes no share of the
            torque, the split renormalised over the others, as in :meth:`solve`.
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
        nv, nw = self.nv, self.nw
        weights = stance_shares(weights, self.stance)  # a lifted wheel takes no share of the torque, as in solve()
        per_torque = weights @ self.response.T  # (N, n)
        row, bias = self.forward @ self.kin.com_jacobian, self._forward_bias()
        accel0 = float(row @ self.x0[:nv]) + bias
        gain = per_torque[:, :nv] @ row
        with np.errstate(divide="ignore", invalid="ignore"):
            torque = values if mode == "torque" else np.where(np.abs(gain) > 0, (values - accel0) / gain, np.nan)
        x = self.x0 + torque[:, None] * per_torque
        reactions = x[:, nv:nv + 3 * nw].reshape(count, nw, 3)
        return {"longitudinal_N": reactions[:, :, 0], "lateral_N": reactions[:, :, 1], "normal_N": reactions[:, :, 2],
                "total_torque_Nm": torque, "accel_m_s2": accel0 + torque * gain, "joint_accelerations": x[:, :nv]}

    def solve(self, accel_m_s2: float | None = None, torque_Nm: float | None = None, weights=None,
              check: bool = True, mu: float | None = None) -> SpatialResult:
        """Solve for the forward COM acceleration ``accel_m_s2`` [m/s^2] (default 0) or the total torque.

        Unilateral contact: a wheel of the stance whose normal load comes out negative would have to be pulled
        down; it lifts instead (zero reaction), and the rest is solved again, the most negative first, until every
        normal load is >= 0. Where every wheel touches with positive loads this is the bilateral answer.

        Friction (``mu``): the reactions must also lie in every stance wheel's cone, sqrt(long^2 + lat^2) <= mu
        normal. Where the equal-stiffness reactions do, nothing changes; elsewhere the rigid model's undetermined
        components (its null space) are chosen as the minimum of the same stiffness-weighted norm within the cones
        (:meth:`_in_cones`), and where no choice is within them the rover slides (SlidingError)."""
        if accel_m_s2 is not None and torque_Nm is not None:
            raise OptionError("accel_m_s2/torque_Nm", (accel_m_s2, torque_Nm), "give one of them, not both")
        if not np.array_equal(self.stance, self.settled_stance):
            self._set_stance(self.settled_stance)
        weights = split_weights(self.rover) if weights is None else np.asarray(weights, dtype=float)
        while True:
            # a lifted wheel takes no share of the drive torque (it would only spin up): the split is that of the
            # stance's wheels
            share = stance_shares(weights, self.stance)
            result = self._solve_stance(accel_m_s2, torque_Nm, share, check)
            normals = np.array([w.normal_N for w in result.wheels])
            pulled = self.stance & (normals < -NORMAL_TOLERANCE * self.rover.total_mass_kg * 9.81)
            if not pulled.any() or self.stance.sum() <= 3:
                return result if mu is None else self._solve_stance(accel_m_s2, torque_Nm, share, check, mu)
            stance = self.stance.copy()
            stance[int(np.argmin(np.where(self.stance, normals, np.inf)))] = False
            self._set_stance(stance)

    def _solve_stance(self, accel_m_s2, torque_Nm, weights, check: bool, mu: float | None = None) -> SpatialResult:
        per_torque = self.response @ weights
        row, bias = self.forward @ self.kin.com_jacobian, self._forward_bias()
        accel0 = float(row @ self.x0[:self.nv]) + bias
        gain = float(row @ per_torque[:self.nv])
        cannot_roll = False  # accel mode only: no torque moves the rover, which stands (torque not determined)
        if torque_Nm is not None:
            mode, torque = "torque", check_torque("torque_Nm", torque_Nm)
        else:
            mode, target = "accel", check_accel("accel_m_s2", 0.0 if accel_m_s2 is None else accel_m_s2)
            tiny = 1e-9 / (max(w.radius_m for w in self.rover.wheels) * self.rover.total_mass_kg)
            cannot_roll = abs(gain) <= tiny
            if cannot_roll and abs(target - accel0) > 1e-9:
                raise SpecificationError(math.inf, "no drive torque changes the forward acceleration: the wheels "
                                         "cannot roll (steered wheels without a common centre of rotation); only "
                                         "a standing rover (acceleration 0) can be analysed")
            torque = 0.0 if cannot_roll else (target - accel0) / gain
        x = self.x0 + torque * per_torque
        rhs = self.r0 + torque * (self.torque_rhs @ weights)
        residual = float(np.linalg.norm(self.kkt.error(x, rhs)) / max(np.linalg.norm(rhs), 1e-300))
        if check and residual > CONSISTENCY_TOLERANCE:
            raise SpecificationError(residual, "the kinematic specifications contradict each other (the wheels "
                                     "cannot all roll without slip here); drop the couplings (couplings=False)")
        limited = ()
        if mu is not None:
            x, limited = self._in_cones(x, mu)
        accel = float(row @ x[:self.nv]) + bias
        result = self._result(mode, x, torque, weights, accel, residual, cannot_roll)
        return result if mu is None else replace(result, mu=float(mu), at_friction_limit=limited)

    def _in_cones(self, x: np.ndarray, mu: float):
        """(x, the wheels at their cone's limit): ``x`` moved along the KKT's null space (which changes no equation:
        only the reactions the rigid model leaves open) to the minimum of sum |lambda_i|^2 / k_i with every stance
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
        nv, weight_N = self.nv, self.rover.total_mass_kg * 9.81
        stance = np.flatnonzero(self.stance)
        rows = nv + 3 * stance[:, None] + np.arange(3)  # (s, 3): long, lat, normal of each stance wheel
        null = self.kkt.null_space
        smooth = (1e-9 * weight_N) ** 2  # keeps the cone's gradient defined at its apex

        def margins(y):
            lam = (x + null @ y)[rows]
            return mu * lam[:, 2] - np.sqrt(lam[:, 0] ** 2 + lam[:, 1] ** 2 + smooth)

        def margins_jac(y):
            lam = (x + null @ y)[rows]
            size = np.sqrt(lam[:, 0] ** 2 + lam[:, 1] ** 2 + smooth)
            d = np.stack([-lam[:, 0] / size, -lam[:, 1] / size, np.full(len(stance), mu)], axis=1)  # (s, 3)
            return np.einsum("sc,scy->sy", d, null[rows])

        tolerance = 1e-9 * weight_N
        k = null.shape[1]
        at_equal_stiffness = margins(np.zeros(k))
        if at_equal_stiffness.min() >= -tolerance:
            return x, self._at_limit(at_equal_stiffness, stance, weight_N)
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
            need = np.hypot(lam[:, 0], lam[:, 1]) / np.maximum(lam[:, 2], 1e-300)
            beyond = margins(y) < -tolerance
            raise SlidingError(mu, {self.rover.wheels[stance[i]].joint: float(need[i])
                                    for i in np.flatnonzero(beyond)})
        weights = self.kkt_weights
        second = minimize(lambda v: float(np.sum(weights * (x + null @ v) ** 2)) / weight_N**2, y,
                          jac=lambda v: 2.0 * null.T @ (weights * (x + null @ v)) / weight_N**2, method="SLSQP",
                          constraints=[{"type": "ineq", "fun": lambda v: margins(v) / weight_N,
                                        "jac": lambda v: margins_jac(v) / weight_N}],
                          options={"maxiter": 200, "ftol": 1e-15})
        if second.success and margins(second.x).min() >= -tolerance:
            y = second.x
        moved = x + null @ y
        return moved, self._at_limit(margins(y), stance, weight_N)

    def _at_limit(self, margins, stance, weight_N) -> tuple:
        return tuple(self.rover.wheels[stance[i]].joint for i in np.flatnonzero(margins <= 1e-6 * weight_N))

    def _result(self, mode, x, torque, weights, accel, residual, cannot_roll: bool = False) -> SpatialResult:
        nv = self.nv
        kin = self.kin
        unit = np.eye(x.size)
        wheels = []
        for i, wheel in enumerate(self.rover.wheels):
            lam = x[nv + 3 * i:nv + 3 * i + 3] if self.stance[i] else np.zeros(3)  # a lifted wheel: exactly none
            # a lifted wheel's zero reactions are no reactions of a contact: marked not determinate
            flags = [bool(self.stance[i]) and self.kkt.determinate(unit[nv + 3 * i + k]) for k in range(3)]
            wheels.append(SpatialWheelReaction(
                joint=wheel.joint, radius_m=wheel.radius_m, longitudinal_N=float(lam[0]), lateral_N=float(lam[1]),
                normal_N=float(lam[2]), contact_point_in_world_m=tuple(kin.contact_points_in_world_m[i].tolist()),
                force_in_world_N=tuple((kin.frames_in_world[i] @ lam).tolist()), longitudinal_determinate=flags[0],
                lateral_determinate=flags[1], normal_determinate=flags[2],
                drive_torque_Nm=float(wheel.axis_sign * weights[i] * torque), stiffness=float(self.stiffness[i]),
                in_contact=bool(self.stance[i]), gap_m=0.0 if self.stance[i] else float(max(kin.gaps_m[i], 0.0))))
        axle_list = []
        for group in self.axle_groups:
            longitudinal, normal = np.zeros(x.size), np.zeros(x.size)
            longitudinal[[nv + 3 * i for i in group]] = 1.0
            normal[[nv + 3 * i + 2 for i in group]] = 1.0
            axle_list.append({"x_m": float(np.mean(kin.contact_points_in_world_m[group, 0])),
                              "joints": [self.rover.wheels[i].joint for i in group],
                              "tangential_N": float(longitudinal @ x), "normal_N": float(normal @ x),
                              "tangential_determinate": self.kkt.determinate(longitudinal),
                              "normal_determinate": self.kkt.determinate(normal)})
        slope = getattr(self.terrain, "slope_deg", float(np.degrees(np.arcsin(np.clip(self.forward[2], -1, 1)))))
        return SpatialResult(
            rover=self.rover.name, mode=mode, accel_m_s2=accel, total_torque_Nm=float(torque), slope_deg=slope,
            heading_deg=self.yaw_deg, speed_m_s=self.speed_m_s, terrain=self.terrain.name, wheels=tuple(wheels),
            axles=tuple(axle_list), total_mass_kg=self.rover.total_mass_kg, com_in_world_m=kin.com_in_world_m.copy(),
            gravity_in_world_m_s2=np.array(self.rover.model.gravity.linear), kkt_residual=residual,
            rank_deficiency=self.kkt.rank_deficiency, joint_accelerations=x[:nv].copy(), q=kin.q.copy(),
            contacts=kin, warnings=tuple(self._warnings(wheels, cannot_roll)))

    def _warnings(self, wheels, cannot_roll: bool):
        free = self.unheld_joints()
        if free:
            yield ("not-held", f"the wheels do not hold {', '.join(free)}: the rover would roll over or its "
                   "mechanism would move (one track of wheels, or a free passive joint); the reactions are those of "
                   "that motion's first instant, not of a standing rover")
        if cannot_roll:
            yield ("cannot-roll", "the wheels cannot roll together (no common centre of rotation), so the rover "
                   "stands on its brakes: the drive torque is not determined and is shown as zero")
        lifted = [w.joint for w in wheels if w.in_contact and w.normal_N < 0.0]
        if lifted:
            yield ("wheel-lift", f"the terrain would have to pull {', '.join(lifted)} down (normal load <= 0): the "
                   "wheel lifts and the rigid-contact answer does not hold")


def analyze3d(rover: Rover, terrain: Surface | None = None, *, accel_m_s2=None, torque_Nm=None, alpha=None,
              split=None, **problem) -> SpatialResult:
    """3-D observative reactions (see :class:`SpatialProblem` for the problem's arguments)."""
    solver = SpatialProblem(rover, terrain, **problem)
    return solver.solve(accel_m_s2=accel_m_s2, torque_Nm=torque_Nm, weights=split_weights(rover, alpha, split))
