"""Forward dynamics of a URDF rover on soft soil: Pinocchio (ABA, or reduced coordinates) + terramechanics.

One :class:`PredictiveModel` for both root joints: the soil forces (:func:`soil_forces`), the drive, the reduced
velocities and the equations of motion are written once; the root joint's kinematics is a strategy passed in,
:class:`PlanarRoot` here (the paper's model, described below) or :class:`~.dynamics3d.FreeFlyerRoot`.

Each wheel's soil forces act at its centre C: ``(F_t - R_c)`` along the terrain tangent t, ``F_n`` along the normal n,
and ``-T_r`` about the wheel axis (+y world), opposing the wheel's spin. Per wheel, from the terrain under it:

* sinkage z = r - d [m], with d the distance from the terrain to C along the normal (no contact when z <= 0);
* sinkage rate dz/dt = -n · v_C [m/s] (> 0 sinking);
* slip from the forward speed v = t · v_C and the rim speed r omega_y (see :func:`slip_from_speeds`), evaluated in
  each wheel's direction of travel sign(v + r omega) (the slip is reported in that direction), and the rest
  blend s (:func:`rest_blend`) that makes the model continuous down to rest;
* the compaction resistance opposes the travel: R_c (of the travelling contact) is scaled by a smooth sign of v,
  so a rover nudged backward is not pushed further back, and a resting rover does not creep (the paper's model
  assumes forward travel).

Velocities are reduced, v = G u + g(t): ``<mimic>`` couplings are columns of G, and wheels with a prescribed speed
(speed control) are rows of g(t). With G = I this is Pinocchio's ABA; otherwise
``G^T M G du/dt = G^T (tau - rnea(q, v, 0, f_ext)) - G^T M dg/dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import OptionError, SimulationError, WheelStateError
from ..model import Rover, mass_matrix
from ..terramechanics import Soil, critical_damping_Ns_m, static_sinkage, wheel_forces
from ..terramechanics.soil_columns import soil_of_states
from ..terramechanics.wheel import rest_blend, slip_from_speeds
from ..terramechanics.rest_contact import blended_bekker_forces
from ..contact import wheel_centers_in_world_m, wheel_terrain
from ..terrain import Surface

REST_SPEED_M_S = 2e-2
"""Regularisation speed v_eps of the slip and of the rest blend [m/s]."""

SWITCH_SPEED_M_S = 0.1 * REST_SPEED_M_S
"""Width delta [m/s] of the switch of a wheel's travel direction d = sign(u), u = v + r omega (:func:`travel_direction`)."""


def travel_direction(sum_speed_m_s):
    """(d, w, near) of each wheel: its travel direction d = sign(u) for u = v_t + r omega [m/s], the weight
    w = (1 + tanh(|u| / delta)) / 2 in [0.5, 1] of that direction's forces, and where the other direction's weight
    1 - w is above round-off (|u| below about 19 delta).

    Eq. 12's shear kinematics describe a wheel turning in its direction of travel, so each wheel is evaluated in its
    own direction (mirror, compute, mirror back). Where the speeds are below v_eps the two directions do not agree
    at u = 0 (the regularised slips are +i and -i, and Eq. 12 is not odd in i), so a hard switch would make the
    forces jump there: a rover creeping back on a slope while its wheels spin up crossed u = 0 that way and stopped
    the integrator ("step size less than spacing between numbers"). The forces are w F(d) + (1 - w) F(-d): smooth,
    equal from both sides at u = 0, and the unblended model's to round-off once |u| > 19 delta."""
    u = np.asarray(sum_speed_m_s, float)
    direction = np.where(u >= 0.0, 1.0, -1.0)
    weight = 0.5 * (1.0 + np.tanh(np.abs(u) / SWITCH_SPEED_M_S))
    return direction, weight, np.abs(u) < SWITCH_BAND_M_S


SWITCH_BAND_M_S = 20.0 * SWITCH_SPEED_M_S
"""Beyond |v + r omega| = 20 delta the other direction's weight (1 - tanh(20)) / 2 = 4e-18 is below round-off."""


@dataclass(frozen=True, eq=False, slots=True)  # slots: one per right-hand side, made 20 % faster
class WheelSoilState:
    """Per-wheel soil state and forces at one instant (arrays over the wheels, front to rear), on either root.

    Frames and signs as for :class:`rover_pin.predictive.simulate.Run`: F_t along the terrain tangent t, R_c > 0
    toward -t, F_n along the normal n [N]; the soil applies -T_r about the wheel axis (world +y in the plane)
    [N·m]; slip in the direction of travel; ``motion`` is the rest blend s in [0, 1]. Vectors are in the world
    frame: (x, z) on the planar root, (x, y, z) on the free flyer, whose lateral terms (None in the plane) follow:
    ``lateral_N`` along l (> 0 pushes the wheel to its left) with its ``bulldozing_N`` part, ``slip_angle_rad``
    (> 0 sliding left), the contact frames (n, 3, 3: columns t, l, n), the rim points, and the soil's wrench on
    each wheel about its centre, ``forces_in_world_N`` and ``moments_in_world_Nm`` (n, 3).
    """

    sinkage_m: np.ndarray
    sinkage_rate_m_s: np.ndarray
    slip: np.ndarray
    motion: np.ndarray
    traction_N: np.ndarray
    compaction_resistance_N: np.ndarray
    normal_N: np.ndarray
    resisting_torque_Nm: np.ndarray
    tangents_in_world: np.ndarray
    normals_in_world: np.ndarray
    centers_in_world: np.ndarray
    slide_speed_m_s: np.ndarray | None = None
    """|r omega - v_t| [m/s]: how fast each rim slides over the ground (0 in pure rolling; Thueer's rolling
    violation), where the single-run model computes it."""
    rut_depth_m: np.ndarray | None = None
    """z_s [m]: the rut surface under each wheel, below the undisturbed one (0 on virgin soil), with multi-pass
    (:mod:`.multipass`); None without."""
    slip_angle_rad: np.ndarray | None = None
    lateral_N: np.ndarray | None = None
    bulldozing_N: np.ndarray | None = None
    frames_in_world: np.ndarray | None = None
    contact_points_in_world_m: np.ndarray | None = None
    forces_in_world_N: np.ndarray | None = None
    moments_in_world_Nm: np.ndarray | None = None

    @property
    def centers_in_world_m(self) -> np.ndarray:
        """The wheel centres [m] (:attr:`centers_in_world`; the 3-D state's name for them)."""
        return self.centers_in_world


class PredictiveModel:
    """The rover, terrain, soil and drive, with the right-hand side of the equations of motion.

    Args:
        rover: The rover.
        terrain: The terrain.
        soil: The soil.
        drive: A :class:`TorqueDrive` or :class:`SpeedDrive`.
        model: Terramechanics model, "bekker" or "wong-reece".
        damping_ratio: Damping ratio of each wheel's vertical soil mode at rest; c_z = 2 zeta sqrt(k_z W / g)
            with k_z = dF_n/dz of the resting (symmetric) contact at the static sinkage (default 1, near-critical).
        lugs: Grousers, {wheel joint: (lug height [m], lug count)}, or (height, count) for every wheel; None (the
            default) is every wheel smooth. The soil shears at r + lambda h (:mod:`rover_pin.terramechanics.wheel`).
        multi_pass: Run the wheels that follow others in the same track in their ruts (:mod:`.multipass`); False
            (the default, the paper's model) runs every wheel on virgin soil.
        root: The root joint's kinematics, a strategy passed in: :class:`PlanarRoot` (the default: the paper's
            planar root) or :class:`~.dynamics3d.FreeFlyerRoot` (:func:`~.dynamics3d.PredictiveModel3D` builds
            it). It says how each wheel meets the terrain and where its soil wrench acts, how the configuration
            moves, and how the rover settles; the soil forces (:func:`soil_forces`), the drive, the reduced
            velocities and the equations of motion are this class's, the same on both roots.
    """

    def __init__(self, rover: Rover, terrain: Surface, soil: Soil, drive, model: str = "bekker",
                 damping_ratio: float = 1.0, lugs=None, multi_pass: bool = False, root=None):
        import pinocchio as pin

        self.pin = pin
        self.rover, self.terrain, self.soil, self.drive, self.model = rover, terrain, soil, drive, model
        from ..limits import DAMPING_RATIO, check_interval

        self.damping_ratio = check_interval("damping_ratio", damping_ratio, (0.0, DAMPING_RATIO), "",
                                            "a damping ratio (1 is critical)")
        m = rover.model
        self.data = rover.new_data()  # this model's own Pinocchio Data
        self.event_data = rover.new_data()  # the integrator's events run between right-hand sides: their own Data
        self.nv = m.nv
        self.radii = np.array([w.radius_m for w in rover.wheels])
        self.widths = np.array([w.width_m for w in rover.wheels])
        for wheel in rover.wheels:
            if not wheel.width_m > 0:  # NaN when a wheel override gave no width and no shape gives one
                raise OptionError("wheels", wheel.joint, "the soil model needs each wheel's width; give it with the "
                                  "radius, wheels={JOINT: (RADIUS_M, WIDTH_M)}")
        self.axis_signs = np.array([w.axis_sign for w in rover.wheels], dtype=float)
        self.drive_signs = self.axis_signs * rover.driven  # an undriven wheel takes no drive torque: it rolls free
        if drive.prescribes_wheel_speeds and not rover.driven.all():
            raise OptionError("omega_rad_s", getattr(drive, "omega_rad_s", None), "a speed drive prescribes every "
                              f"wheel's speed, but {', '.join(rover.undriven_wheels)} roll free (undriven); drive "
                              "the rover by torque instead")
        torques = np.asarray(getattr(drive, "torques_Nm", 0.0), dtype=float)
        if torques.ndim == 2 and torques.shape[1] == len(rover.wheels) and np.any(torques[:, ~rover.driven] != 0.0):
            raise OptionError("torque_profile", "per-wheel torques", f"it gives torque to "
                              f"{', '.join(rover.undriven_wheels)}, which roll free (undriven); give them 0")
        self.wheel_v = np.array([w.idx_v for w in rover.wheels])
        self.wheel_joint_ids = [w.joint_id for w in rover.wheels]
        self.lugs = wheel_lugs(rover, lugs)
        self.lug_heights_m = np.array([self.lugs[w.joint][0] for w in rover.wheels])
        groups = {}  # the wheels that share a size and lugs, keyed (r, b, h) [m]
        for k, w in enumerate(rover.wheels):
            groups.setdefault((w.radius_m, w.width_m, float(self.lug_heights_m[k])), []).append(k)
        self.groups = {key: np.array(members) for key, members in groups.items()}
        from .multipass import leaders, rover_tracks

        self.multi_pass = bool(multi_pass)
        self.tracks = rover_tracks(rover) if self.multi_pass else []
        self.leaders = leaders(self.tracks, len(rover.wheels))
        self.start_centers_m = None
        """The wheel centres where the run starts (world frame) [m], set by :meth:`settle` with multi-pass: a
        follower enters its leader's rut once past the leader's start (:mod:`.multipass`)."""
        # Reduced velocities v = G u + g(t).
        self.root = PlanarRoot() if root is None else root
        prescribed = ((list(self.wheel_v) if drive.prescribes_wheel_speeds else [])
                      + [int(k) for k in self.root.scheduled_v])
        followers = {c.idx_v_follower: c for c in rover.couplings}
        independent = [k for k in range(m.nv) if k not in prescribed and k not in followers]
        G = np.zeros((m.nv, len(independent)))
        for col, k in enumerate(independent):
            G[k, col] = 1.0
        for f, c in followers.items():
            if f in prescribed:
                continue
            leader_col = independent.index(c.idx_v_leader) if c.idx_v_leader in independent else None
            if leader_col is not None:
                G[f, leader_col] = c.multiplier
        self.G = G
        self.independent = np.array(independent, dtype=int)
        self.prescribed = np.array(prescribed, dtype=int)
        self.identity = len(independent) == m.nv
        self.damping_Ns_m = np.zeros(len(rover.wheels))
        self.fext = pin.StdVec_Force()
        for _ in range(m.njoints):
            self.fext.append(pin.Force.Zero())
        self.rhs_calls = 0
        self.root.bind(self)
        # The root's kinematics of every right-hand side, bound here (one Python call fewer each):
        self.soil_state = self.root.soil_state
        """soil_state(q, v): the soil forces on every wheel at (q, v) (:class:`WheelSoilState`; runs forward
        kinematics on this model's Data)."""
        self._external_forces = self.root.external_forces
        """The soil wrenches (and the drawbar) as Pinocchio's external forces."""
        self.configuration = self.root.configuration
        """configuration(q_ref, dq, t=None): q = q_ref (+) dq (``t`` [s]: for joints a schedule sets exactly)."""

    # -- kinematics and soil forces ------------------------------------------------------------------------------
    def prescribed_velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """g(t) and dg/dt: the prescribed wheel joint velocities (speed drive), zero elsewhere."""
        g, gd = np.zeros(self.nv), np.zeros(self.nv)
        rates = self.drive.wheel_velocities(t)
        if rates is not None:
            omega, rate = rates
            g[self.wheel_v] = omega * self.axis_signs
            gd[self.wheel_v] = rate * self.axis_signs
        if len(self.root.scheduled_v):
            self.root.prescribe(t, g, gd)
        return g, gd

    @property
    def surface(self) -> Surface:
        """The terrain (one :class:`~rover_pin.terrain.Surface` on both roots)."""
        return self.terrain

    @property
    def steering(self):
        """The steering profile the root prescribes (:class:`~.drive.SteeringProfile`), or None."""
        return self.root.steering

    spatial = property(lambda self: self.root.spatial, doc="Whether the root is the free flyer (the 3-D model).")
    run_series = property(lambda self: self.root.run_series,
                          doc="The run's series beyond the planar ones (the 3-D root's lateral forces, slip angles "
                              "and COM path).")
    tilt_label = property(lambda self: self.root.tilt_label, doc="What :meth:`tilt_rad` measures, in a tip-over "
                                                                  "message.")
    chunk_s = property(lambda self: self.root.chunk_s, doc="The longest chunk a run integrates before it re-anchors "
                                                            "its configuration [s].")
    integrator = property(lambda self: self.root.integrator, doc="scipy's integrator for this model's runs "
                                                                  "(:func:`.simulate.run_simulation`).")

    def extra_samples(self, q, state) -> dict:
        """{series: value} of :attr:`run_series` at one sample."""
        return self.root.extra_samples(q, state)

    def empty_extra_series(self) -> dict:
        """:attr:`run_series` with no samples."""
        return self.root.empty_extra_series()

    def forward_speed(self, q, v) -> float:
        """The COM's speed along the rover's forward direction [m/s] (the root's)."""
        return self.root.forward_speed(q, v)

    def tilt_rad(self, q) -> float:
        """The chassis's tilt [rad] (a tip-over check; the root's)."""
        return self.root.tilt_rad(q)

    def sinkage_m(self, q) -> np.ndarray:
        """Each wheel's sinkage at q [m] (its own Data: it runs between right-hand sides)."""
        return self.root.sinkage_m(q)

    def settle(self, x_m: float = 0.0, y_m: float = 0.0) -> np.ndarray:
        """Configuration at rest in static equilibrium on the soil (no drop), and (in place) the wheels' damping c_z,
        with the chassis origin at (x, y) [m] (the root's :meth:`PlanarRoot.settle`; y only on the free flyer)."""
        return self.root.settle(x_m, y_m)

    def rhs(self, t, y, q_ref):
        """dy/dt for y = [dq (nv), u (n_independent)], with q = q_ref (+) dq and v = G u + g(t): d(dq)/dt from v by
        the root (:meth:`PlanarRoot.position_rate`)."""
        self.rhs_calls += 1
        nv = self.nv
        q = self.configuration(q_ref, y[:nv], t)
        a, _, v = self.acceleration(t, q, y[nv:])
        return np.concatenate([self.root.position_rate(q_ref, y[:nv], v), a[self.independent]])

    def wheel_centers_m(self, q) -> np.ndarray:
        """(wheels, 3) the wheel centres in the world frame at q [m] (its own Data)."""
        d = self.event_data
        self.pin.forwardKinematics(self.rover.model, d, q)
        return np.array([d.oMi[j].translation for j in self.wheel_joint_ids])

    def ruts_at(self, sinkage_m, forward_speed_m_s, rim_speed_m_s, past):
        """(the rut under every wheel or None, the wheels in one) at this instant (:mod:`.multipass`).
        ``past(start)`` [m]: how far each wheel centre is beyond the points ``start`` (wheels, 3) along the
        travel."""
        if not self.multi_pass or self.start_centers_m is None or not (self.leaders >= 0).any():
            return None, None
        from .multipass import onset_weight, wheel_ruts

        ahead = self.leaders >= 0
        weight = np.where(ahead, onset_weight(past(self.start_centers_m[np.maximum(self.leaders, 0)]), self.radii),
                          0.0)
        if not weight.any():
            return None, None
        slip = slip_from_speeds(forward_speed_m_s, rim_speed_m_s, REST_SPEED_M_S)
        return wheel_ruts(self.soil, self.model, self.tracks, self.radii, self.widths, self.lug_heights_m,
                          np.minimum(sinkage_m, self.radii * (1.0 - 1e-6)), slip, weight)

    def rut_surface(self, rut):
        """Each wheel's rut surface depth [m] for the state (0 on virgin soil), or None without multi-pass."""
        if not self.multi_pass:
            return None
        if rut is None:
            return np.zeros(len(self.radii))
        from .multipass import rut_surface_depth_m

        return rut_surface_depth_m(self.soil, rut)

    def drive_torques(self, t: float) -> np.ndarray:
        """Generalized drive forces tau (nv) at t for a torque drive (zero for a speed drive)."""
        tau = np.zeros(self.nv)
        tau[self.wheel_v] = self.drive_signs * self.drive.wheel_torques_Nm(t)
        return tau

    # -- equations of motion -------------------------------------------------------------------------------------
    def velocity(self, t, u):
        if self.identity and not len(self.prescribed):  # v = u: no coupling, nothing prescribed
            return np.asarray(u, dtype=float)
        g, _ = self.prescribed_velocity(t)
        return self.G @ u + g

    def acceleration(self, t, q, u):
        """(a, soil state) with a = dv/dt for the state (q, u)."""
        pin, m, d = self.pin, self.rover.model, self.data
        v = self.velocity(t, u)
        state = self.soil_state(q, v)
        fext = self._external_forces(state)
        tau = self.drive_torques(t)
        if self.identity:
            a = pin.aba(m, d, q, v, tau, fext).copy()
            return a, state, v
        _, gd = self.prescribed_velocity(t)
        generalized = tau - pin.rnea(m, d, q, v, np.zeros(self.nv), fext)  # tau - b + J^T f
        mass = mass_matrix(self.rover, q, d)
        reduced = self.G.T @ mass @ self.G
        rhs = self.G.T @ (generalized - mass @ gd)
        a = self.G @ np.linalg.solve(reduced, rhs) + gd
        return a, state, v

    def motor_torques(self, t, q, v, a, state: WheelSoilState) -> np.ndarray:
        """Drive torque per wheel about its URDF axis [N·m]: given (torque drive) or realised (speed drive).

        ``state`` is the soil state at (q, v), as :meth:`acceleration` returned it.
        """
        if not self.drive.prescribes_wheel_speeds:
            return self.drive_signs * self.drive.wheel_torques_Nm(t)
        pin, m, d = self.pin, self.rover.model, self.data
        fext = self._external_forces(state)
        needed = pin.rnea(m, d, q, v, a, fext)
        # Coupled followers share their leader's joint: report each wheel's own joint torque.
        return needed[self.wheel_v]

    # -- equilibrium start ---------------------------------------------------------------------------------------
    def refine_at_rest(self, configuration, residual, unknowns: int) -> np.ndarray:
        """Least squares on the resting accelerations ``residual(x)``; the configuration, or SimulationError."""
        from scipy.optimize import least_squares

        sol = least_squares(residual, np.zeros(unknowns), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
        q = configuration(sol.x)
        _, state, _ = self.acceleration(0.0, q, np.zeros(len(self.independent)))
        remaining = float(np.max(np.abs(residual(sol.x))))
        if remaining > 1e-6 or np.any(state.sinkage_m <= 0):
            raise SimulationError(f"no static equilibrium on this soil at rest (residual acceleration "
                                  f"{remaining:.2e})", 0.0)
        return q

    def static_sinkages(self, loads) -> np.ndarray:
        """Each wheel's static sinkage [m] under its load [N], and (in place) its damping c_z.

        At rest the contact is symmetric: half the load on the front half of the contact, so k_z doubles and
        c_z = 2 c_crit(W / 2) = 2 zeta sqrt(k_z W / g).
        """
        sinkages = np.zeros(len(loads))
        for k, (load, wheel) in enumerate(zip(loads, self.rover.wheels)):
            if load <= 0:
                raise SimulationError(f"wheel carries no load at rest ({load:.1f} N)", 0.0, wheel.joint)
            try:
                sinkages[k] = static_sinkage(self.soil, wheel.radius_m, wheel.width_m, load / 2.0, 0.0, self.model,
                                             float(self.lug_heights_m[k]))
                self.damping_Ns_m[k] = 2.0 * critical_damping_Ns_m(self.soil, wheel.radius_m, wheel.width_m,
                                                                   load / 2.0, self.model, self.damping_ratio,
                                                                   sinkage_m=sinkages[k],
                                                                   lug_height_m=float(self.lug_heights_m[k]))
            except WheelStateError as e:
                raise SimulationError(f"soil '{self.soil.name}' cannot carry the static load of {load:.0f} N: the "
                                      f"wheel would sink to its radius ({wheel.radius_m} m)", 0.0, wheel.joint) from e
        return sinkages



class PlanarRoot:
    """The planar root joint (PX · PZ · RY: the paper's model, the fast path) of a :class:`PredictiveModel`.

    Each wheel meets the terrain's x-z section at its centre's closest point (:func:`rover_pin.contact.wheel_terrain`):
    sinkage r - d, the tangent t and normal n there; the soil wrench is (F_t - R_c) t + F_n n at the centre and -T_r
    about world +y. The configuration is a vector space (d(dq)/dt = v). The rover settles from the planar observative
    loads (:meth:`rest_start`). Bound to its model by :meth:`bind` (``host``).
    """

    spatial = False
    run_series: tuple = ()
    """The run's series beyond the planar ones (none)."""
    tilt_label = "pitch"
    """What :meth:`tilt_rad` measures, in a tip-over message."""
    chunk_s = 15.0
    """The longest chunk a run integrates before it re-anchors its configuration [s]."""
    integrator = "LSODA"
    """scipy's integrator for this root's runs (:func:`.simulate.run_simulation`)."""
    scheduled_v: tuple = ()
    """Velocity indices of joints a schedule prescribes (rows of g(t) that :meth:`prescribe` fills): none."""
    steering = None

    def bind(self, host: PredictiveModel) -> None:
        """Serve ``host`` (its rover must be planar)."""
        if host.rover.spatial:
            raise OptionError("root", "planar", "a rover loaded with spatial=True takes the free-flyer root "
                              "(PredictiveModel3D)")
        self.host = host

    def prescribe(self, t: float, g: np.ndarray, gd: np.ndarray) -> None:
        """Write the scheduled joints' rates into g(t) and dg/dt (none on the planar root)."""

    def position_rate(self, q_ref, dq, v) -> np.ndarray:
        """d(dq)/dt for q = q_ref (+) dq: v (the planar root's configuration is a vector space)."""
        return v

    def extra_samples(self, q, state) -> dict:
        """{series: value} of :attr:`run_series` at one sample (none in the plane)."""
        return {}

    def empty_extra_series(self) -> dict:
        """:attr:`run_series` with no samples."""
        return {}

    def soil_state(self, q, v) -> WheelSoilState:
        """Soil forces on every wheel at (q, v); call after nothing else (runs forward kinematics)."""
        host = self.host
        pin, m, d = host.pin, host.rover.model, host.data
        pin.forwardKinematics(m, d, q, v)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        under = wheel_terrain(host.terrain, wheel_centers_in_world_m(host.rover, d))
        centers, tangents, normals = under.centers_in_world_m, under.tangents_in_world, under.normals_in_world
        motions = [pin.getVelocity(m, d, j, lwa) for j in host.wheel_joint_ids]
        vel = np.array([(mo.linear[0], mo.linear[2], mo.angular[1]) for mo in motions])  # (n, [v_x, v_z, omega_y])
        v_t = vel[:, 0] * tangents[:, 0] + vel[:, 1] * tangents[:, 1]
        v_n = vel[:, 0] * normals[:, 0] + vel[:, 1] * normals[:, 1]
        rim = host.radii * vel[:, 2]
        rut, in_rut = host.ruts_at(host.radii - under.distances_m, v_t, rim,
                                   lambda start: centers[:, 0] - start[:, 0])  # along +x, the travel in the plane
        out = soil_forces(host.soil, host.radii, host.groups, host.damping_Ns_m, host.radii - under.distances_m, v_t,
                          v_n, rim, host.model, rut=rut, in_rut=in_rut)
        return WheelSoilState(out["sinkage"], out["rate"], out["slip"], out["blend"], out["ft"], out["rc"], out["fn"],
                              out["tr"], tangents, normals, centers, np.abs(rim - v_t), host.rut_surface(rut))

    def external_forces(self, state: WheelSoilState):
        """Soil wrenches at the wheel centres, in each wheel joint's local frame, plus the drawbar on the chassis."""
        host = self.host
        pin, d = host.pin, host.data
        net = state.traction_N - state.compaction_resistance_N
        force_xz = net[:, None] * state.tangents_in_world + state.normal_N[:, None] * state.normals_in_world
        rotations = np.array([d.oMi[j].rotation for j in host.wheel_joint_ids])  # (n, 3, 3), local = R^T world
        # rows of R are the world axes in the local frame: world x, z forces and the torque about world y
        linear = force_xz[:, 0, None] * rotations[:, 0] + force_xz[:, 1, None] * rotations[:, 2]
        angular = -state.resisting_torque_Nm[:, None] * rotations[:, 1]
        for k, j in enumerate(host.wheel_joint_ids):
            host.fext[j] = pin.Force(linear[k], angular[k])
        if host.drive.drawbar_N:
            rotation = d.oMi[1].rotation
            host.fext[1] = pin.Force(rotation.T @ np.array([-host.drive.drawbar_N, 0.0, 0.0]), np.zeros(3))
        return host.fext

    def terrain_tangent(self, q) -> np.ndarray:
        """Unit tangent (x, z) of the terrain under the chassis root: the rover's forward direction."""
        host = self.host
        foot, _ = host.terrain.closest_point(np.array([q[0], q[1]]))
        return host.terrain.frame_at(foot)[0]

    def forward_speed(self, q, v) -> float:
        """COM velocity along the terrain tangent under the chassis [m/s]."""
        host = self.host
        host.pin.centerOfMass(host.rover.model, host.data, q, v)
        return float(self.terrain_tangent(q) @ host.data.vcom[0][[0, 2]])

    def tilt_rad(self, q) -> float:
        """|pitch| of the chassis [rad] (a tip-over check)."""
        return abs(float(q[2]))

    def sinkage_m(self, q) -> np.ndarray:
        """Each wheel's sinkage at q [m] (its own Data: it runs between right-hand sides)."""
        host = self.host
        d = host.event_data
        host.pin.forwardKinematics(host.rover.model, d, q)
        return host.radii - wheel_terrain(host.terrain, wheel_centers_in_world_m(host.rover, d)).distances_m

    def configuration(self, q_ref, dq, t: float | None = None):
        """q = q_ref (+) dq (``t`` [s]: the time, for joints a schedule sets exactly; unused here)."""
        host = self.host
        return host.pin.integrate(host.rover.model, q_ref, dq)

    def check_held(self, q) -> None:
        """Refuse a mechanism whose chassis pitch or passive joints the wheels do not hold (no rest state exists)."""
        host = self.host
        from ..errors import MechanismError
        from ..observative import ObservativeProblem

        free = ObservativeProblem(host.rover, host.terrain, q=q).unheld_joints()
        if free:
            raise MechanismError(free, "passive joints (rockers, bogies) let the chassis turn without moving a "
                                 "wheel. Couple the rockers with a differential (differential=(LEFT, RIGHT), or on the right rocker joint, "
                                 "<mimic joint=\"LEFT_ROCKER\" multiplier=\"-1\"/>) or lock the passive joints "
                                 "(lock_passive=True)")

    def settle(self, x_m: float = 0.0, y_m: float = 0.0) -> np.ndarray:
        """Configuration at rest in static equilibrium on the soil (no drop), and the wheels' damping c_z; ``y_m``
        must be 0 (the plane has no y; the 3-D model takes one).

        The observative static loads give each wheel's static sinkage at rest; a least-squares refinement then
        zeroes the root's and passive joints' accelerations with the full soil model (:meth:`rest_start`).
        """
        host = self.host
        if y_m:
            raise OptionError("y_m", y_m, "a planar model has no y; use the 3-D model for a position across")
        pin, m = host.pin, host.rover.model
        q0, moves, balances = self.rest_start(x_m)
        zero_u = np.zeros(len(host.independent))

        def configuration(x):
            return pin.integrate(m, q0, moves @ x)

        def residual(x):
            return balances @ host.acceleration(0.0, configuration(x), zero_u)[0]

        host.start_centers_m = None  # at rest every wheel stands on virgin soil
        q = host.refine_at_rest(configuration, residual, moves.shape[1])
        if host.multi_pass:
            host.start_centers_m = host.wheel_centers_m(q)
        return q

    def rigid_rest(self, x_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The rover resting on rigid ground at x_m [m] (checked to be held by its wheels), and the wheels' static
        loads [N] (observative, at rest): what :meth:`rest_start` needs that does not depend on the soil."""
        host = self.host
        from ..contact import settle as settle_rigid
        from ..observative import analyze

        q_rigid = settle_rigid(host.rover, host.terrain, x_m)
        self.check_held(q_rigid)
        return q_rigid, analyze(host.rover, host.terrain, accel_m_s2=0.0, x_m=x_m).normal_N()

    def rest_start(self, x_m: float = 0.0, rigid=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The start of the refinement at rest, and (in place) the wheels' damping c_z.

        Returns (q0, moves, balances): q0 is the rigid configuration lowered by the mean static sinkage along the
        terrain normal n; the configurations tried are q0 (+) moves x, x = (depth along -n [m], pitch [rad], passive
        joints [rad]); the refinement zeroes balances a (nv accelerations to: n · (a_x, a_z), the pitch and the
        passive joints). Along the terrain, unbraked wheels at rest would roll on a slope, which is physics, not a
        settling error. ``rigid``: :meth:`rigid_rest` at x_m, when the caller has it (a batch over soils).
        """
        host = self.host
        pin, m = host.pin, host.rover.model
        q_rigid, loads = rigid or self.rigid_rest(x_m)
        sinkages = host.static_sinkages(loads)
        passive = [m.joints[m.getJointId(n)].idx_v for n in host.rover.passive_joints]
        normal = host.terrain.frame_at(x_m)[1]
        moves = np.zeros((m.nv, 2 + len(passive)))
        moves[0, 0], moves[1, 0], moves[2, 1] = -normal[0], -normal[1], 1.0
        balances = np.zeros((2 + len(passive), m.nv))
        balances[0, 0], balances[0, 1], balances[1, 2] = normal[0], normal[1], 1.0
        for k, v in enumerate(passive):
            moves[v, 2 + k] = balances[2 + k, v] = 1.0
        return pin.integrate(m, q_rigid, moves[:, 0] * sinkages.mean()), moves, balances


def wheel_lugs(rover, lugs) -> dict:
    """{wheel joint: (lug height [m], lug count or None)} of every wheel from a model's ``lugs`` argument (the
    class docstring): None, one (height, count) for every wheel, or a {joint: (height, count)} mapping (a joint
    None there is every other wheel's).

    Raises:
        OptionError: A joint that is no wheel, or a height that is negative or not below the wheel's radius.
    """
    from ..terramechanics.wheel import check_lugs

    out = {w.joint: (0.0, None) for w in rover.wheels}
    if lugs is None:
        return out
    if isinstance(lugs, tuple):
        lugs = {None: lugs}
    names = [w.joint for w in rover.wheels]
    for joint in lugs:
        if joint is not None and joint not in names:
            raise OptionError("lugs", joint, f"is not a wheel joint; the wheels are {', '.join(names)}")
    for w in rover.wheels:
        height, count = lugs.get(w.joint, lugs.get(None, (0.0, None)))
        try:
            check_lugs(float(height), w.radius_m)
        except WheelStateError as e:
            raise OptionError("lugs", f"{w.joint}={height}", str(e).split(": ", 1)[-1]) from None
        out[w.joint] = (float(height), count)
    return out


def planar_soil_forces(soil, radii_m, groups, damping_Ns_m, sinkage_m, forward_speed_m_s, normal_speed_m_s,
                       spin_rad_s, model: str, rut=None, in_rut=None):
    """The soil forces on every wheel of B planar rovers (arrays (B, wheels); of one rover, (wheels,)), signs as
    :class:`WheelSoilState`: :func:`soil_forces` with the rim speed r omega_y and no lateral terms.

    Args:
        spin_rad_s: (B, wheels) omega_y [rad/s] about world +y (> 0 rolling forward); the rest as
            :func:`soil_forces`.

    Returns:
        (sinkage [m], sinkage rate [m/s], slip, rest blend s, F_t, R_c, F_n [N], T_r [N·m]), each (B, wheels).
    """
    out = soil_forces(soil, radii_m, groups, damping_Ns_m, sinkage_m, forward_speed_m_s, normal_speed_m_s,
                      radii_m * spin_rad_s, model, rut=rut, in_rut=in_rut)
    return out["sinkage"], out["rate"], out["slip"], out["blend"], out["ft"], out["rc"], out["fn"], out["tr"]


FORCE_KEYS = ("ft", "rc", "fn", "tr")
"""F_t, R_c, F_n [N], T_r [N·m]: what every contact gives (:func:`soil_forces`)."""
LATERAL_KEYS = ("fy", "fb", "mt", "mn")
"""F_y, its bulldozing part [N], the overturning and aligning moments M_t, M_n [N·m]: with the lateral terms."""
MIRRORED_KEYS = ("ft", "tr", "mn")
"""The forces odd in the travel direction: computed for a wheel travelling forward, mirrored back."""


def soil_forces(soil, radii_m, groups, damping_Ns_m, sinkage_m, forward_speed_m_s, normal_speed_m_s,
                rim_speed_m_s, model: str, rut=None, in_rut=None, lateral_slip=None, bulldozing: bool = True) -> dict:
    """The soil forces on every wheel of B rovers (arrays (B, wheels); of one rover, (wheels,)), on either root: each
    wheel in its own travel direction, blended across the switch (:func:`travel_direction`), toward rest by the rest
    blend, compaction resistance opposing the travel.

    Args:
        soil: One :class:`~rover_pin.terramechanics.Soil`, or soil columns with one soil per rover (row; not with
            the lateral terms).
        radii_m: (wheels,) r [m]; ``groups`` maps (r, b, h) [m] (h the lug height) to the wheel columns that share
            them.
        damping_Ns_m: (B, wheels) c_z [N·s/m].
        sinkage_m: (B, wheels) the rim's depth below the surface [m] (<= 0: no contact); a trial state sunk below the
            axle is clamped to just above it, so that the forces stay finite.
        forward_speed_m_s: (B, wheels) t · v_C [m/s]; ``normal_speed_m_s`` n · v_C [m/s] (> 0 rising).
        rim_speed_m_s: (B, wheels) r omega [m/s], the rim's speed along -t at the contact (> 0 rolling forward).
        model: "bekker" or "wong-reece".
        rut: One rover's multi-pass memory (:mod:`.multipass`): a :class:`~rover_pin.terramechanics.Rut` over its
            wheels, applied to the wheels ``in_rut`` (wheels,); None: every wheel on virgin soil.
        lateral_slip: (wheels,) the lateral slip ratio (:func:`rover_pin.terramechanics.lateral.lateral_slip_ratio`)
            of a 3-D contact; None: no lateral terms (the planar root).
        bulldozing: With the lateral terms, include the side wall's bulldozing force.

    Returns:
        {"sinkage" [m], "rate" [m/s], "slip", "blend", and :data:`FORCE_KEYS` (+ :data:`LATERAL_KEYS` with the
        lateral terms)}: (B, wheels) arrays.
    """
    v_t, sinkage = forward_speed_m_s, sinkage_m
    rate = -normal_speed_m_s
    rim = rim_speed_m_s
    lam = lateral_slip
    keys = FORCE_KEYS if lam is None else FORCE_KEYS + LATERAL_KEYS
    # each wheel in its own travel direction, blended across the switch (travel_direction)
    u = v_t + rim
    direction = np.where(u >= 0.0, 1.0, -1.0)
    near = np.abs(u) < SWITCH_BAND_M_S
    blend = rest_blend(v_t, rim, REST_SPEED_M_S)
    contact = sinkage > 0
    moving = (blend == 1.0).all(axis=-1)  # far from rest the blend is exactly 1: the paper's model as it is
    one = sinkage.ndim == 1
    sinkage = np.minimum(sinkage, radii_m * (1.0 - 1e-6))
    whole = rut is None and one and len(groups) == 1 and not soil.per_state and contact.all()
    contact_terms = (model, lam, bulldozing)  # of _grouped_forces and _rut_forces

    def forces(d):
        """(slip, the forces with every wheel travelling in direction d, the odd ones mirrored back)."""
        slip = slip_from_speeds(d * v_t, d * rim, REST_SPEED_M_S)
        if whole:  # one rover, one wheel size, every wheel in contact (a single run's hot path): the whole arrays
            ((r, b, h),) = groups
            out = dict(zip(keys, _contact_forces(soil, r, b, sinkage, slip, rate, damping_Ns_m,
                                                 None if moving else blend, model, h, None, lam, bulldozing)))
        else:  # with multi-pass: the wheels on virgin soil here, the followers in their ruts below
            out = _grouped_forces(soil, groups, contact if rut is None else contact & ~in_rut, moving, sinkage, slip,
                                  rate, damping_Ns_m, blend, keys, contact_terms)
        if rut is not None:
            _rut_forces(soil, groups, contact & in_rut, moving, sinkage, slip, rate, damping_Ns_m, blend, rut, out,
                        contact_terms)
        out["ft"], out["tr"] = out["ft"] * d, out["tr"] * d  # MIRRORED_KEYS
        if lam is not None:
            out["mn"] = out["mn"] * d
        return slip, out

    if not near.any():  # every wheel well away from its switch: one direction, as the paper's model
        slip, out = forces(direction)
        return _after(v_t, sinkage, rate, slip, blend, out)
    _, weight, _ = travel_direction(u)
    if whole and lam is None:  # both directions in one call (with the lateral terms, the driving and the skidding
        # states would be split again inside wheel_forces: two calls are cheaper there)
        slip = slip_from_speeds(direction * v_t, direction * rim, REST_SPEED_M_S)
        other = slip_from_speeds(-direction * v_t, -direction * rim, REST_SPEED_M_S)
        ((r, b, h),) = groups
        n = sinkage.size
        two = np.concatenate
        f = _contact_forces(soil, r, b, two([sinkage, sinkage]), two([slip, other]), two([rate, rate]),
                            two([damping_Ns_m, damping_Ns_m]), None if moving else two([blend, blend]), model=model,
                            lug_height_m=h, lateral_slip=None if lam is None else two([lam, lam]),
                            bulldozing=bulldozing)
        signs = two([direction, -direction])
        out = {}
        for key, part in zip(keys, f):
            part = part * signs if key in MIRRORED_KEYS else part
            out[key] = np.where(near, weight * part[:n] + (1.0 - weight) * part[n:], part[:n])
    else:
        slip, out = forces(direction)
        _, other = forces(-direction)
        out = {k: np.where(near, weight * out[k] + (1.0 - weight) * other[k], out[k]) for k in keys}
    return _after(v_t, sinkage, rate, slip, blend, out)


def _after(v_t, sinkage, rate, slip, blend, out: dict) -> dict:
    """The soil forces as applied: no pull into the ground, and R_c opposing the travel (below)."""
    out["fn"] = np.maximum(out["fn"], 0.0)  # the soil pulls no wheel down (damping while rising out of the rut)
    # Eqs. 7-12 assume forward travel. Compaction resistance opposes the travel, whichever way: R_c of the
    # travelling contact scaled by a smooth sign of the forward speed, v / sqrt(v^2 + (v_eps / 10)^2) (the
    # paper's R_c to 1e-4 above v_eps, zero at rest, smooth). Near rest R_c then grows linearly with speed and
    # F_t (through the blend) quadratically: rolling resistance wins. (Blending R_c with the contact instead
    # would let the zero-slip shear of Eq. 12 propel a resting rover.)
    out["rc"] = out["rc"] * (v_t / np.sqrt(v_t * v_t + (0.1 * REST_SPEED_M_S) ** 2))
    out["sinkage"], out["rate"], out["slip"], out["blend"] = sinkage, rate, slip, blend
    return out


def _grouped_forces(soil, groups, contact, moving, sinkage, slip, rate, damping, blend, keys, contact_terms) -> dict:
    """The forces (``keys``) of :func:`soil_forces`, one call per wheel size and kind of contact (the paper's, or
    blended toward rest), for the wheels in contact; zero elsewhere. ``contact_terms``: (model, lateral slip per
    wheel or None, bulldozing)."""
    out = dict(zip(keys, np.zeros((len(keys),) + sinkage.shape)))  # one allocation for all the forces
    model, lam, bulldozing = contact_terms
    one = sinkage.ndim == 1
    for (r, b, h), columns in groups.items():
        for plain in (bool(moving),) if one else (True, False):
            if one:  # one rover: its wheels in contact
                at = columns if contact[columns].all() else columns[contact[columns]]
                here = soil.take(np.zeros(at.size, dtype=int)) if soil.per_state else soil
            else:
                rows, cols = np.nonzero(contact[:, columns] & (moving if plain else ~moving)[:, None])
                at, here = (rows, columns[cols]), soil_of_states(soil, rows)
            if not _selected(at):
                continue
            values = _contact_forces(here, r, b, sinkage[at], slip[at], rate[at], damping[at],
                                     None if plain else blend[at], model, h, None, None if lam is None else lam[at],
                                     bulldozing)
            for key, value in zip(keys, values):
                out[key][at] = value
    return out


def _rut_forces(soil, groups, selected, moving, sinkage, slip, rate, damping, blend, rut, out, contact_terms) -> None:
    """Write into ``out`` (:func:`soil_forces`'s forces) the forces of one rover's ``selected`` wheels in their ruts
    (:func:`_contact_forces` with the rut), one call per wheel size and lugs."""
    model, lam, bulldozing = contact_terms
    for (r, b, h), columns in groups.items():
        at = columns[selected[columns]]
        if not at.size:
            continue
        values = _contact_forces(soil, r, b, sinkage[at], slip[at], rate[at], damping[at],
                                 None if moving else blend[at], model, h, rut.take(at), None if lam is None else lam[at],
                                 bulldozing)
        for key, value in zip(out, values):
            out[key][at] = value


def _selected(at) -> int:
    """How many states an index (an index array, or a (rows, columns) pair) selects."""
    return at.size if isinstance(at, np.ndarray) else at[0].size


def _contact_forces(soil, r, b, z, i, zd, c, blend, model, lug_height_m: float = 0.0, rut=None, lateral_slip=None,
                    bulldozing: bool = True):
    """(F_t, R_c, F_n, T_r) of wheels in contact, and with ``lateral_slip`` (F_y, F_b, M_t, M_n) after them: the
    paper's model, or (``blend`` given) the contact blended toward rest, with R_c of the travelling contact (Bekker
    without lugs, ruts or lateral terms: :mod:`~rover_pin.terramechanics.rest_contact` in one pass; otherwise one
    call of the full model on both, the blended states then the travelling ones). ``rut``: the wheels' ruts
    (multi-pass), None on virgin soil."""
    if blend is None and lateral_slip is None:  # the planar root's hot path
        f = wheel_forces(soil, r, b, z, i, zd, model=model, damping_Ns_m=c, check=False, lug_height_m=lug_height_m,
                         rut=rut)
        return f.traction_N, f.compaction_resistance_N, f.normal_N, f.resisting_torque_Nm
    lateral = {} if lateral_slip is None else {"lateral_slip": lateral_slip, "bulldozing": bulldozing}
    if blend is None:
        f = wheel_forces(soil, r, b, z, i, zd, model=model, damping_Ns_m=c, check=False, lug_height_m=lug_height_m,
                         rut=rut, **lateral)
        return _named(f, lateral_slip is not None)
    if model == "bekker" and not lug_height_m and rut is None and lateral_slip is None:  # one pass (rest_contact)
        return blended_bekker_forces(soil, r, b, z, i, zd, c, blend)
    n = z.size
    twice = np.tile(np.arange(n), 2) if soil.per_state or rut is not None else None  # the states, twice
    if lateral:
        lateral["lateral_slip"] = np.tile(lateral_slip, 2)
    f = wheel_forces(soil.take(twice) if soil.per_state else soil, r, b, np.tile(z, 2), np.tile(i, 2), np.tile(zd, 2),
                     model=model, damping_Ns_m=np.tile(c, 2), check=False, motion=np.concatenate([blend, np.ones(n)]),
                     lug_height_m=lug_height_m, rut=None if rut is None else rut.take(twice), **lateral)
    blended, travelling = _named(f, lateral_slip is not None), slice(n, None)
    return tuple(v[travelling] if key == "rc" else v[:n] for key, v in zip(FORCE_KEYS + LATERAL_KEYS, blended))


def _named(f, lateral: bool) -> tuple:
    """(F_t, R_c, F_n, T_r (, F_y, F_b, M_t, M_n)) of a WheelForces: :data:`FORCE_KEYS` (+ :data:`LATERAL_KEYS`)."""
    out = (f.traction_N, f.compaction_resistance_N, f.normal_N, f.resisting_torque_Nm)
    if lateral:
        out += (f.lateral_N, f.bulldozing_N, f.overturning_moment_Nm, f.aligning_moment_Nm)
    return out


def summary_window(times, forward_speed, plateau_s, window_s=None) -> tuple[float, float]:
    """The constant-acceleration window [t0, t1] [s]: given, or inside the drive's plateau.

    Inside the plateau, the window starts once the acceleration (finite differences of the forward COM speed) has
    settled within 5 % of its value over the plateau's second half, and ends at the plateau's end.
    """
    if window_s is not None:
        return float(window_s[0]), float(window_s[1])
    t_end = float(times[-1])
    if plateau_s is None:
        return 0.5 * t_end, t_end
    lo, hi = plateau_s[0], min(plateau_s[1], t_end)
    accel = np.gradient(forward_speed, times)
    late = (times >= lo + 0.5 * (hi - lo)) & (times <= hi)
    if late.sum() < 3:
        return lo, hi
    target = float(np.median(accel[late]))
    tolerance = 0.05 * max(abs(target), 1e-3)
    inside = (times >= lo) & (times <= hi)
    off = inside & (np.abs(accel - target) > tolerance)
    start = float(times[off].max()) if off.any() and times[off].max() < hi - 0.1 * (hi - lo) else lo
    if math.isinf(hi):
        hi = t_end
    return max(start, lo), hi
