"""3-D forward dynamics on soft soil: the free-flyer rover (Pinocchio's ABA, or reduced coordinates), each wheel's
soil wrench from the longitudinal, lateral and normal terramechanics, on a plane or a heightmap.

Per wheel, from the rim contact of :func:`rover_pin.contact.rim_contacts` (contact frame t forward, l left, n out
of the ground; P the rim's lowest point, C the wheel centre, a the wheel axis toward the rover's left):

* sinkage z = -gap(P) [m] (the rim's depth below the surface); sinkage rate dz/dt = -n · v_C [m/s];
* speeds v_t = t · v_C, v_l = l · v_C and the rim speed r omega = r (omega · (u x t)) [m/s]; the slip and the rest
  blend as in the planar model (:mod:`.dynamics`), the slip angle beta = atan2(v_l, |v_t|) and the lateral slip
  ratio of :mod:`rover_pin.terramechanics.lateral`;
* the soil's wrench about C, in the world frame: force (F_t - R_c) t + F_y l + F_n n, moment
  -T_r a + M_t t + d s M_n n, with d = sign(v_t + r omega) the travel direction (the aligning moment turns with it)
  and s the rest blend (at rest the contact has no front, and d switches there).
  It is applied to the wheel's joint (its origin is C), which is the same as applying the force at the contact
  frame with the moment about P.

The configuration lives on the free-flyer's Lie group: the integrator state is y = [dq, u] with
q = q_ref (+) dq (pin.integrate) and d(dq)/dt = J(dq)^-1 v, J = pin.dIntegrate(q_ref, dq) (the right Jacobian of the
exponential map on the free flyer, identity elsewhere); q_ref is moved to q at every chunk of the run.
"""

from __future__ import annotations

import math

import numpy as np

from ..contact import cross_rows, rim_contacts, wheel_axes_in_chassis
from ..errors import MechanismError, OptionError
from ..terramechanics.lateral import lateral_slip_ratio, slip_angle_rad
from .dynamics import REST_SPEED_M_S, PredictiveModel, WheelSoilState, soil_forces


WheelSoilState3D = WheelSoilState  # the name before both roots shared one soil state


class FreeFlyerRoot:
    """The free-flyer root joint of a :class:`~.dynamics.PredictiveModel` (the 3-D model; see the module docstring):
    a rover loaded with ``spatial=True`` on a :class:`~rover_pin.terrain.Surface`, each wheel's rim contact and its
    soil wrench in three dimensions, the configuration on the free flyer's Lie group, and the rest pose from the 3-D
    observative loads. Bound to its model by :meth:`bind` (``host``).

    Args:
        rover: The rover (``spatial=True``).
        bulldozing: Include the side-wall bulldozing force in the lateral force.
        yaw_deg: Initial heading of the chassis x axis from world +x about +z [deg] (on a slope, 90 traverses with
            the left side downhill; see :mod:`rover_pin.terrain`).
        steering: A :class:`~rover_pin.predictive.drive.SteeringProfile` for a rover loaded with
            ``hold_steering=False``: its steering joints are prescribed joints of the model (rows of g(t), like
            speed-driven wheels), so their rates and accelerations enter the dynamics exactly. None holds the
            steering where the rover was loaded.
    """

    spatial = True
    run_series = ("lateral_N", "slip_angle_deg", "com_in_world_m")
    tilt_label = "tilt"
    chunk_s = 5.0
    integrator = "BDF"  # the lateral soil mode keeps a 3-D run stiff throughout (run_simulation)

    def __init__(self, rover, bulldozing: bool = True, yaw_deg: float = 0.0, steering=None):
        if not rover.spatial:
            raise OptionError("spatial", False, "the 3-D simulation needs a rover loaded with spatial=True")
        from ..limits import check_heading

        yaw_deg = check_heading("yaw_deg", yaw_deg)
        if steering is not None:
            _steering_velocity_indices(rover, steering)  # refuse what the rover cannot take before completing
        steering = _complete_steering(rover, steering)
        self.steering = steering
        self.scheduled_v = _steering_velocity_indices(rover, steering)
        """The steering joints' velocity indices: rows of g(t) that :meth:`prescribe` fills."""
        m = rover.model
        self._steering_q = [] if steering is None else [  # (idx_q, nq) per profile joint, looked up once
            (m.joints[m.getJointId(name)].idx_q, m.joints[m.getJointId(name)].nq) for name in steering.joints]
        self.bulldozing, self.yaw_deg = bool(bulldozing), float(yaw_deg)
        self._start_heading = None  # set by settle with multi-pass
        self.axes_local = wheel_axes_in_chassis(rover)
        self.joint_ids = [w.joint_id for w in rover.wheels]
        self.names = [w.joint for w in rover.wheels]

    def bind(self, host) -> None:
        """Serve ``host``, a :class:`~.dynamics.PredictiveModel` of this root's rover."""
        self.host = host

    def prescribe(self, t: float, g: np.ndarray, gd: np.ndarray) -> None:
        """Write the steering profile's joint rates at t into g(t) and dg/dt (in place)."""
        if self.steering is not None:
            _, rate, accel = self.steering.state(t)
            g[self.scheduled_v], gd[self.scheduled_v] = rate, accel

    def position_rate(self, q_ref, dq, v) -> np.ndarray:
        """d(dq)/dt for q = q_ref (+) dq: J(dq)^-1 v on the free flyer (module docstring), v elsewhere."""
        host = self.host
        rate = v.copy()
        jac = host.pin.dIntegrate(host.rover.model, q_ref, dq, host.pin.ArgumentPosition.ARG1)
        rate[:6] = np.linalg.solve(jac[:6, :6], v[:6])
        return rate

    def extra_samples(self, q, state) -> dict:
        """The lateral force [N] and slip angle [deg] per wheel and the COM [m] (world) at one sample."""
        host = self.host
        return {"lateral_N": state.lateral_N, "slip_angle_deg": np.degrees(state.slip_angle_rad),
                "com_in_world_m": host.pin.centerOfMass(host.rover.model, host.data, q).copy()}

    def empty_extra_series(self) -> dict:
        host = self.host
        n = len(host.rover.wheels)
        return {key: np.zeros((0, 3 if key == "com_in_world_m" else n)) for key in self.run_series}

    def _rim(self, d):
        host = self.host
        rotations = np.array([d.oMi[j].rotation for j in self.joint_ids])
        centers = np.array([d.oMi[j].translation for j in self.joint_ids])
        axes = np.einsum("nij,nj->ni", rotations, self.axes_local)
        return rotations, centers, axes, rim_contacts(host.surface, centers, axes, host.radii, self.names)

    def soil_state(self, q, v) -> WheelSoilState:
        """Soil forces on every wheel at (q, v) (runs forward kinematics on this model's Data)."""
        host = self.host
        pin, m, d = host.pin, host.rover.model, host.data
        pin.forwardKinematics(m, d, q, v)
        rotations, centers, axes, rim = self._rim(d)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        motions = [pin.getVelocity(m, d, j, lwa) for j in self.joint_ids]
        vel = np.array([mo.linear for mo in motions])
        omega = np.array([mo.angular for mo in motions])
        frames = rim.frames_in_world
        t_dir, l_dir, n_dir = frames[:, :, 0], frames[:, :, 1], frames[:, :, 2]
        v_t, v_l, v_n = (vel * t_dir).sum(1), (vel * l_dir).sum(1), (vel * n_dir).sum(1)
        rim_speed = host.radii * (omega * cross_rows(rim.directions_in_world, t_dir)).sum(1)
        sinkage = -rim.gaps_m
        lam = lateral_slip_ratio(v_t, v_l, rim_speed, REST_SPEED_M_S)
        heading = self.start_heading
        rut, in_rut = host.ruts_at(sinkage, v_t, rim_speed, lambda start: (centers - start)[:, :2] @ heading)
        out = soil_forces(host.soil, host.radii, host.groups, host.damping_Ns_m, sinkage, v_t, v_n, rim_speed,
                          host.model, rut=rut, in_rut=in_rut, lateral_slip=lam, bulldozing=self.bulldozing)
        ft, rc, fn, tr, blend = out["ft"], out["rc"], out["fn"], out["tr"], out["blend"]
        forces = ((ft - rc)[:, None] * t_dir + out["fy"][:, None] * l_dir + fn[:, None] * n_dir)
        # The aligning moment comes from the lateral shear growing from the front of the rolling contact to its rear,
        # so it turns with the travel direction d; at rest there is no front: blend it to zero there (as the
        # rolling terms are), which also keeps it continuous where d switches.
        moments = (-tr[:, None] * axes + out["mt"][:, None] * t_dir + (blend * out["mn"])[:, None] * n_dir)
        return WheelSoilState(out["sinkage"], out["rate"], out["slip"], blend, ft, rc, fn, tr, t_dir, n_dir, centers,
                              np.hypot(rim_speed - v_t, v_l), host.rut_surface(rut),
                              slip_angle_rad=slip_angle_rad(v_t, v_l), lateral_N=out["fy"], bulldozing_N=out["fb"],
                              frames_in_world=frames, contact_points_in_world_m=rim.points_in_world_m,
                              forces_in_world_N=forces, moments_in_world_Nm=moments)

    @property
    def start_heading(self) -> np.ndarray:
        """The unit horizontal direction of the travel at the start (world x, y): the chassis x axis when the run
        settled (multi-pass measures the followers' travel along it)."""
        heading = self._start_heading
        if heading is None:
            yaw = math.radians(self.yaw_deg)
            heading = np.array([math.cos(yaw), math.sin(yaw)])
        return heading

    def external_forces(self, state: WheelSoilState):
        """The soil wrenches in each wheel joint's local frame (about its origin C), plus the drawbar."""
        host = self.host
        pin, d = host.pin, host.data
        for k, jid in enumerate(self.joint_ids):
            rotation_t = d.oMi[jid].rotation.T
            host.fext[jid] = pin.Force(rotation_t @ state.forces_in_world_N[k],
                                       rotation_t @ state.moments_in_world_Nm[k])
        if host.drive.drawbar_N:
            rotation = d.oMi[1].rotation
            back = -self.horizontal_heading(rotation)
            host.fext[1] = pin.Force(rotation.T @ (host.drive.drawbar_N * back), np.zeros(3))
        return host.fext

    @staticmethod
    def horizontal_heading(rotation) -> np.ndarray:
        x_axis = rotation[:, 0]
        flat = np.array([x_axis[0], x_axis[1], 0.0])
        return flat / max(np.linalg.norm(flat), 1e-12)

    # -- quantities the run and its summary read -----------------------------------------------------------------
    def configuration(self, q_ref, dq, t: float | None = None):
        """q = q_ref (+) dq, with the steering joints at the profile's angles at ``t`` [s] when given: their rates are
        prescribed, so their angles are known exactly and integrating them would only add the integrator's error."""
        host = self.host
        q = host.pin.integrate(host.rover.model, q_ref, dq)
        if self.steering is not None and t is not None:
            self._set_steering(q, t)
        return q

    def _set_steering(self, q, t: float) -> None:
        """Write the profile's steering angles at t into q (in place; a continuous joint holds (cos, sin))."""
        for (idx_q, nq), angle in zip(self._steering_q, self.steering.angles(t)):
            q[idx_q:idx_q + nq] = (math.cos(angle), math.sin(angle)) if nq == 2 else angle

    def surface_normal(self, q) -> np.ndarray:
        host = self.host
        return host.surface.normal(float(q[0]), float(q[1]))

    def forward_direction(self, q) -> np.ndarray:
        """The chassis x axis in the terrain plane under the chassis origin (unit, world frame)."""
        host = self.host
        rotation = host.pin.Quaternion(np.asarray(q[3:7], float)).toRotationMatrix()
        n = self.surface_normal(q)
        x_axis = rotation[:, 0]
        forward = x_axis - (x_axis @ n) * n
        return forward / np.linalg.norm(forward)

    def forward_speed(self, q, v) -> float:
        """COM velocity along :meth:`forward_direction` [m/s]."""
        host = self.host
        host.pin.centerOfMass(host.rover.model, host.data, q, v)
        return float(self.forward_direction(q) @ host.data.vcom[0])

    def tilt_rad(self, q) -> float:
        """Angle between the chassis z axis and the terrain normal under the chassis [rad]."""
        host = self.host
        rotation = host.pin.Quaternion(np.asarray(q[3:7], float)).toRotationMatrix()
        return float(np.arccos(np.clip(rotation[:, 2] @ self.surface_normal(q), -1.0, 1.0)))

    def sinkage_m(self, q) -> np.ndarray:
        """Each wheel's sinkage at q [m] (its own Data: it runs between right-hand sides)."""
        host = self.host
        d = host.event_data
        host.pin.forwardKinematics(host.rover.model, d, q)
        return -self._rim(d)[3].gaps_m

    # -- equilibrium start ---------------------------------------------------------------------------------------
    def observative_rover(self, q):
        """The rover the observative analysis takes at q: this one, or with its steering held at q's angles."""
        host = self.host
        if self.steering is None:
            return host.rover
        m = host.rover.model
        angles = {}
        for name in host.rover.steering_joints:
            joint = m.joints[m.getJointId(name)]
            angles[name] = (float(math.atan2(q[joint.idx_q + 1], q[joint.idx_q])) if joint.nq == 2
                            else float(q[joint.idx_q]))
        return host.rover.with_steering(angles)

    def settle(self, x_m: float = 0.0, y_m: float = 0.0) -> np.ndarray:
        """At rest in the static sinkage (see :meth:`_settle`); with a steering profile, the rover with its steering
        held at the profile's starting angles settles, and its configuration carries over joint by joint. With
        multi-pass it records where the wheels start (:mod:`.multipass`)."""
        host = self.host
        host.start_centers_m = None  # at rest every wheel stands on virgin soil
        q = self._settle_steered(x_m, y_m)
        if host.multi_pass:
            host.start_centers_m = host.wheel_centers_m(q)
            host.pin.forwardKinematics(host.rover.model, host.event_data, q)
            self._start_heading = self.horizontal_heading(host.event_data.oMi[1].rotation)[:2]
        return q

    def _settle_steered(self, x_m: float, y_m: float) -> np.ndarray:
        host = self.host
        if self.steering is None:
            return self._settle(x_m, y_m)
        held = host.rover.with_steering(self.steering.angles_at(0.0))
        twin = PredictiveModel3D(held, host.surface, host.soil, host.drive, model=host.model,
                                 damping_ratio=host.damping_ratio, bulldozing=self.bulldozing, yaw_deg=self.yaw_deg,
                                 lugs={joint: host.lugs[joint] for joint in host.lugs})
        q_held = twin.root._settle(x_m, y_m)
        host.damping_Ns_m[:] = twin.damping_Ns_m[[twin.root.names.index(name) for name in self.names]]
        q = self._steered_neutral(0.0)
        m, mh = host.rover.model, held.model
        for jid in range(1, mh.njoints):
            joint, mine = mh.joints[jid], m.joints[m.getJointId(mh.names[jid])]
            q[mine.idx_q:mine.idx_q + mine.nq] = q_held[joint.idx_q:joint.idx_q + joint.nq]
        return q

    def _steered_neutral(self, t: float) -> np.ndarray:
        """The neutral configuration with the steering joints at the profile's angles at t."""
        host = self.host
        q = host.pin.neutral(host.rover.model)
        self._set_steering(q, t)
        return q

    def _settle(self, x_m: float = 0.0, y_m: float = 0.0) -> np.ndarray:
        """The configuration at rest in its static sinkage on the soil, at (x, y) [m] with the model's heading.

        The 3-D observative static loads give each wheel's static sinkage and damping c_z; a least-squares
        refinement then zeroes the chassis's acceleration along the normal, its roll and pitch accelerations, and
        the passive joints' accelerations with the full soil model. The motion along the terrain is left free:
        unbraked wheels roll on a slope, and at rest the lateral shear is zero, so the rover starts to creep
        sideways on a cross-slope until the lateral shear holds it (a few mm/s at most; see the README).
        """
        host = self.host
        from ..observative import ObservativeProblem

        pin, m = host.pin, host.rover.model
        problem = ObservativeProblem(host.rover, host.surface, x_m=x_m, y_m=y_m, yaw_deg=self.yaw_deg,
                                 couplings=bool(host.rover.couplings))
        free_motion = problem.unheld_joints()
        if free_motion:
            raise MechanismError(free_motion, "a rover on one track of wheels rolls over and a free passive joint "
                                 "moves; couple the rockers with a differential (differential=(LEFT, RIGHT)) or lock the passive joints "
                                 "(lock_passive=True)")
        loads = problem.solve(accel_m_s2=0.0, check=False).normal_N()
        sinkages = host.static_sinkages(loads)
        q_rigid = problem.kin.q
        normal = self.surface_normal(q_rigid)
        passive = [m.joints[m.getJointId(name)].idx_v for name in host.rover.passive_joints]
        rotation = pin.Quaternion(q_rigid[3:7]).toRotationMatrix()
        normal_local = rotation.T @ normal
        zero_u = np.zeros(len(host.independent))

        def configuration(x):
            dq = np.zeros(m.nv)
            dq[:3] = -normal_local * (sinkages.mean() + x[0])
            dq[3:5] = x[1:3]
            dq[passive] = x[3:]
            return pin.integrate(m, q_rigid, dq)

        def residual(x):
            a, _, _ = host.acceleration(0.0, configuration(x), zero_u)
            return np.concatenate([[normal_local @ a[:3], a[3], a[4]], a[passive]])

        return host.refine_at_rest(configuration, residual, 3 + len(passive))


def PredictiveModel3D(rover, surface, soil, drive, model: str = "bekker", damping_ratio: float = 1.0,  # noqa: N802
                      bulldozing: bool = True, yaw_deg: float = 0.0, steering=None, lugs=None,
                      multi_pass: bool = False) -> PredictiveModel:
    """The 3-D predictive model: a :class:`~.dynamics.PredictiveModel` on the :class:`FreeFlyerRoot` of a rover
    loaded with ``spatial=True`` (arguments as the two; the name is the class this was before the root became a
    strategy passed in)."""
    return PredictiveModel(rover, surface, soil, drive, model=model, damping_ratio=damping_ratio, lugs=lugs,
                           multi_pass=multi_pass, root=FreeFlyerRoot(rover, bulldozing, yaw_deg, steering))


def _complete_steering(rover, steering):
    """The profile over all of the rover's steering joints (those it does not list held at zero), a constant one at
    the rover's ``steer_rad`` for a rover with its steering in the model and no profile, or None."""
    from .drive import SteeringProfile

    if steering is None:
        if rover.steering_held or not rover.steering_joints:
            return None
        return SteeringProfile(np.array([0.0, 1.0]), {k: np.full(2, rover.steer_rad.get(k, 0.0))
                                                       for k in rover.steering_joints})
    times = np.asarray(steering.times_s, float)
    missing = {name: np.zeros(times.size) for name in rover.steering_joints if name not in steering.angles_rad}
    return SteeringProfile(times, {**steering.angles_rad, **missing}) if missing else steering


def _steering_velocity_indices(rover, steering) -> list:
    """The velocity indices of the steering joints a profile drives; refuse a profile the rover cannot take."""
    if steering is None:
        return []
    if rover.steering_held:
        raise OptionError("steering", steering.joints, "a steering profile needs the rover loaded with "
                          "hold_steering=False (its steering joints in the model)")
    unknown = [name for name in steering.joints if name not in rover.steering_joints]
    if unknown:
        raise OptionError("steering", unknown[0], f"not a steering joint; steering joints are "
                          f"{', '.join(rover.steering_joints) or 'none'}")
    m = rover.model
    return [m.joints[m.getJointId(name)].idx_v for name in steering.joints]
