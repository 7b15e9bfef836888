"""Rover models: URDF -> Pinocchio with a planar (or, for the 3-D analysis, free-flyer) root joint; wheels,
couplings, passive and steering joints.

Conventions (stated once for the whole package; the README repeats them):
    * URDFs follow ROS REP 103: x forward, y left, z up. SI units throughout: [m], [kg], [N], [N·m], [rad].
    * **World frame**: x forward (the rover's initial heading), y left, z up; gravity is -z (Pinocchio's default
      9.81 m/s^2).
    * **Chassis frame**: the URDF root link's frame.
    * **Wheel frame**: the wheel joint's frame (= the wheel link's frame); its origin is the wheel centre.
    * **Contact frame**: origin at the contact point, axes t (forward along the terrain), y, n (out of the ground);
      see :mod:`rover_pin.terrain`.
    * The analysis is **planar**, in the sagittal x-z plane. The root joint is a Pinocchio composite
      PX·PZ·RY: q_root = (x [m], z [m], pitch [rad]) of the chassis frame in the world frame. A positive pitch is a
      rotation about +y, i.e. nose **down** (REP 103).
    * A **wheel** is a continuous or revolute joint about ±y whose child link carries a cylinder (axis along the
      joint axis, centred on it), sphere or mesh collision shape; the shape gives the radius and width (a sphere's
      width is its diameter; a mesh's radius is its largest distance from the axis and its width its extent along
      it). ``wheels={joint: (radius, width)}`` marks wheels explicitly. A positive joint velocity about +y rolls
      the wheel forward. Joint frames may be rotated (CAD exports write wheel axes as ``0 0 1`` under an ``rpy``):
      only the axis in the chassis frame counts.
    * A rover whose forward axis is not the chassis +x (``forward="+y"`` ...) is turned about z when loaded, so that
      the analysis frame is REP 103's; :attr:`Rover.forward_axis` records it.
    * Every other revolute or continuous joint about ±y is **passive** (a rocker or a bogie: no actuation).
      Joints about other axes, and prismatic joints, are **locked** at zero for the planar analysis.
    * URDF ``<mimic>`` couples joints: q_follower = multiplier · q_leader + offset (Juno's wheels on each side).
    * Wheels are ordered **front to rear**: the front wheel has the largest x in the chassis frame; ties are broken
      by y (left first), then by name.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InvalidInertiaError, OptionError, URDFError
from .roles import actuated_joints, held_joints, undriven_wheels
from .urdf import FORWARD_AXES, Description, parse_safe_xml, parse_urdf  # noqa: F401 - parse_safe_xml re-exported
from .wheels import AXIS_TOLERANCE, classify_joints, no_wheels  # noqa: F401 - AXIS_TOLERANCE re-exported


ROOT_JOINT_NAME = "root_planar"
SPATIAL_ROOT_JOINT_NAME = "root_free_flyer"
MAX_URDF_BYTES = 20_000_000


@dataclass(frozen=True)
class Wheel:
    """One wheel of a rover.

    Attributes:
        joint: Wheel joint name (as in the URDF).
        link: Wheel link name.
        joint_id: Pinocchio joint index.
        idx_v: Index of the joint's velocity in v.
        radius_m: Rolling radius [m].
        width_m: Width [m] (NaN when neither a shape nor an override gives it).
        axis_sign: +1 if the URDF joint axis is +y in the chassis frame, -1 if -y. A forward-rolling wheel turns
            at ``axis_sign * omega_y`` about its URDF axis.
        x_in_chassis_m: Wheel-centre x in the chassis frame [m].
        y_in_chassis_m: Wheel-centre y in the chassis frame [m].
        z_in_chassis_m: Wheel-centre z in the chassis frame [m].
        size_source: Where the radius and width came from: "cylinder", "sphere", "mesh" or "given".
        camber_deg: The wheel plane's tilt about the chassis x axis [deg], > 0 top outward
            (:func:`rover_pin.wheels.camber_and_toe_deg`); 0 for an axis along ±y.
        toe_deg: Its turn about the chassis z axis [deg], > 0 toe-in.
        driven: Whether a drive (and its brake) acts on the wheel; an undriven wheel rolls free: its torque about
            its axis is zero in every analysis (:func:`rover_pin.roles.undriven_wheels` says which are).
    """

    joint: str
    link: str
    joint_id: int
    idx_v: int
    radius_m: float
    width_m: float
    axis_sign: int
    x_in_chassis_m: float
    y_in_chassis_m: float
    z_in_chassis_m: float
    size_source: str = "cylinder"
    camber_deg: float = 0.0
    toe_deg: float = 0.0
    driven: bool = True


@dataclass(frozen=True)
class Coupling:
    """A velocity coupling from URDF ``<mimic>``: v_follower = multiplier · v_leader."""

    follower: str
    leader: str
    multiplier: float
    idx_v_follower: int
    idx_v_leader: int
    reason: str = "mimic"
    """Where it comes from: "mimic" (the URDF), "differential" or "couple" (the loader's options)."""


@dataclass
class Rover:
    """A rover ready for the planar (or, ``spatial``, the 3-D) analysis. Treat as read-only; use :meth:`copy` before
    editing ``model``.

    There is no shared scratch ``Data``: each algorithm makes its own with :meth:`new_data`, so that no caller can
    read kinematics that another computed at another configuration.

    Attributes:
        name: Robot name from the URDF.
        path: Source file ('' when built from a string).
        digest: SHA-256 of the URDF bytes (hex).
        model: Pinocchio model with the planar root joint.
        wheels: Wheels, front to rear.
        couplings: Mimic couplings.
        passive_joints: Names of passive (unactuated) joints about ±y.
        locked_joints: Names of joints locked at zero for the planar analysis.
        urdf_text: The URDF text (as given, before any turn of the forward axis).
        forward_axis: The chassis axis that points forward in the URDF ("+x" for REP 103 rovers).
        package_dirs: Mesh package folders {name: folder} used to load the rover.
        chassis_link: The URDF root link (its frame is the chassis frame).
        description: The parsed URDF as analysed (after any turn of the forward axis).
        spatial: True for the 3-D model (free-flyer root: q_root = (x, y, z [m], quaternion x, y, z, w), v_root =
            (linear, angular) in the chassis frame, Pinocchio's convention).
        steering_joints: Steering joints, each held at ``steer_rad`` [rad] (so not in ``model``), or, when
            ``steering_held`` is False, joints of ``model`` whose angles a simulation prescribes in time.
        steering_axis_signs: {steering joint: +1 if its URDF axis is chassis +z, -1 if -z}: a positive angle
            turns the wheel left (counter-clockwise seen from above) where the sign is +1.
    """

    name: str
    path: str
    digest: str
    model: object
    wheels: tuple
    couplings: tuple
    passive_joints: tuple
    locked_joints: tuple
    urdf_text: str = field(repr=False)
    forward_axis: str = "+x"
    package_dirs: dict = field(default_factory=dict, repr=False)
    chassis_link: str = ""
    description: Description | None = field(default=None, repr=False)
    spatial: bool = False
    steering_joints: tuple = ()
    steer_rad: dict = field(default_factory=dict)
    steering_axis_signs: dict = field(default_factory=dict)
    steering_held: bool = True
    load_options: dict = field(default_factory=dict, repr=False)
    """The loader's options (lock_passive, wheels, forward, package_dirs, urdf_dir, hold_joints, free_joints):
    :meth:`with_steering` rebuilds the rover from them."""
    held_joints: dict = field(default_factory=dict)
    """{joint: {"reason": "transmission" | "ros2_control" | "hold", "angle_deg"}}: joints an actuator holds at rest
    (locked in ``model`` at that angle; :mod:`rover_pin.roles`)."""
    released_joints: dict = field(default_factory=dict)
    """{joint: the reason the URDF held it ("transmission" ...)}: joints the caller's ``differential`` or ``couple``
    made passive again, against the URDF's actuator (the joint roles say so)."""
    undriven_wheels: dict = field(default_factory=dict)
    """{wheel joint: why it rolls free}: the wheels with no drive and no brake (:attr:`Wheel.driven` False;
    :func:`rover_pin.roles.undriven_wheels`)."""

    def __post_init__(self):
        import pinocchio as pin

        self.q_neutral = pin.neutral(self.model)

    def new_data(self):
        """A fresh Pinocchio ``Data`` of the model, owned by the caller."""
        return self.model.createData()

    @property
    def total_mass_kg(self) -> float:
        """Total mass of the rover [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    @property
    def chassis_joint_id(self) -> int:
        """Pinocchio index of the planar root joint, which carries the chassis body."""
        return 1

    def com_in_chassis_m(self, q=None) -> np.ndarray:
        """Centre of mass of the whole rover [m] in the chassis frame (x, y, z), from Pinocchio's centerOfMass at
        configuration q (default neutral) with the root joint reset to its neutral pose (origin, no rotation)."""
        import pinocchio as pin

        q0 = np.array(self.q_neutral if q is None else q, dtype=float)
        root = self.model.joints[1].nq
        q0[:root] = self.q_neutral[:root]  # a free flyer's neutral quaternion is (0, 0, 0, 1), not zeros
        return np.array(pin.centerOfMass(self.model, self.new_data(), q0), dtype=float)

    def wheel(self, joint: str) -> Wheel:
        """The wheel of a joint name."""
        for wheel in self.wheels:
            if wheel.joint == joint:
                return wheel
        raise KeyError(f"no wheel joint '{joint}'; wheels are {[w.joint for w in self.wheels]}")

    def copy(self) -> "Rover":
        """A copy with its own Pinocchio model, for parameter edits."""
        import pinocchio as pin

        return Rover(self.name, self.path, self.digest, pin.Model(self.model), self.wheels, self.couplings,
                     self.passive_joints, self.locked_joints, self.urdf_text, self.forward_axis, self.package_dirs,
                     self.chassis_link, self.description, self.spatial, self.steering_joints, dict(self.steer_rad),
                     dict(self.steering_axis_signs), self.steering_held, dict(self.load_options),
                     dict(self.held_joints), dict(self.released_joints), dict(self.undriven_wheels))

    def on_stops(self, angles_rad: dict) -> "Rover":
        """The same rover with the joints ``angles_rad`` {joint: angle [rad]} held there by their stops (a rest pose
        against a URDF limit, :func:`rover_pin.observative._rest_on_stops`): rebuilt from the URDF as loaded, those
        joints held (role "held", reason "stop") and the user's couplings that name them dropped (the stop holds
        the whole coupled group, each joint at its coupled angle).

        Raises:
            InputError: The loader cannot hold the joints (the caller refuses the pose then).
        """
        options = dict(self.load_options)
        stopped = set(angles_rad)
        options["hold_joints"] = list(options.get("hold_joints") or []) + [
            (name, math.degrees(float(angle))) for name, angle in angles_rad.items()]
        if options.get("differential") and stopped & set(options["differential"]):
            options["differential"] = None
        options["couple"] = [c for c in (options.get("couple") or []) if not stopped & {c[0], c[1]}]
        rover = rover_from_urdf_bytes(self.urdf_text.encode("utf-8"), source=self.path, spatial=self.spatial,
                                      steer=dict(self.steer_rad) or None, hold_steering=self.steering_held,
                                      **options)
        for name in stopped:
            if name in rover.held_joints:
                rover.held_joints[name]["reason"] = "stop"
        return rover

    @property
    def driven(self) -> np.ndarray:
        """(nw,) bool: the wheels a drive acts on, front to rear (read-only)."""
        out = np.array([w.driven for w in self.wheels], bool)
        out.setflags(write=False)
        return out

    @property
    def drive_selection(self) -> np.ndarray:
        """S (nv, nw): the generalized force of a unit forward drive torque [N·m] on each wheel (its axis sign at the
        wheel's velocity); an undriven wheel's column is zero (read-only)."""
        out = np.zeros((self.model.nv, len(self.wheels)))
        for i, wheel in enumerate(self.wheels):
            if wheel.driven:
                out[wheel.idx_v, i] = wheel.axis_sign
        out.setflags(write=False)
        return out

    @property
    def joint_roles(self) -> dict:
        """Each moving joint's role and why: {"wheels", "steering", "held", "passive", "coupled", "locked"}, lists
        of {"joint", "reason"} (a held joint with its "angle_deg"); see :mod:`rover_pin.roles`."""
        held = set(self.held_joints) | set(self.steering_joints)
        transverse = set(self.transverse_joints)
        return {
            "wheels": [{"joint": w.joint, "reason": f"about ±y with a {w.size_source} wheel" + _alignment(w)
                        + ("" if w.driven else f"; undriven, {self.undriven_wheels.get(w.joint, 'rolls free')}"),
                        "camber_deg": w.camber_deg, "toe_deg": w.toe_deg, "driven": w.driven} for w in self.wheels],
            "steering": [{"joint": j, "reason": "about ±z with a wheel below"} for j in self.steering_joints],
            "held": [{"joint": j, "reason": h["reason"], "angle_deg": h["angle_deg"]}
                     for j, h in self.held_joints.items()],
            "passive": [{"joint": j, "reason": ("about ±y, no actuator: a rocker or bogie" if j not in transverse
                                                else "about ±x, no actuator: a transverse bogie (3-D only)")
                         + self._released(j)}
                        for j in self.passive_joints],
            "coupled": [{"joint": c.follower, "reason": f"{c.reason}: follows {c.leader} (x{c.multiplier:g})"
                         + self._released(c.follower)} for c in self.couplings],
            "locked": [{"joint": j, "reason": "locked (lock_passive=True)" if self.load_options.get("lock_passive")
                        else "not about ±y: held for the planar model" if not self.spatial else "not a rocker axis"}
                       for j in self.locked_joints if j not in held],
        }

    @property
    def transverse_joints(self) -> tuple:
        """The passive joints about ±x (transverse bogies, 3-D only), the others being about ±y."""
        import pinocchio as pin

        data = self.model.createData()
        pin.computeJointJacobians(self.model, data, pin.neutral(self.model))
        chassis = data.oMi[self.chassis_joint_id].rotation if self.chassis_joint_id else np.eye(3)
        out = []
        for name in self.passive_joints:
            jid = self.model.getJointId(name)
            jacobian = pin.getJointJacobian(self.model, data, jid, pin.ReferenceFrame.WORLD)
            motion = jacobian[3:, self.model.joints[jid].idx_v]
            if abs((chassis.T @ motion)[0]) > abs((chassis.T @ motion)[1]):
                out.append(name)
        return tuple(out)

    def _released(self, joint: str) -> str:
        reason = self.released_joints.get(joint)
        return "" if reason is None else f"; its URDF's {reason} would hold it, overridden by the coupling given"

    def with_steering(self, steer_rad=None, held: bool = True) -> "Rover":
        """The same 3-D rover with its steering joints held at ``steer_rad`` {joint: angle [rad]} (default 0), or
        (``held=False``) kept as joints of the model, for steering that varies in time."""
        return rover_from_urdf_bytes(self.urdf_text.encode("utf-8"), source=self.path, spatial=self.spatial,
                                     steer=steer_rad, hold_steering=held, **self.load_options)


def read_urdf_bytes(path) -> bytes:
    """Read a URDF file (or a shipped rover by name), refusing what is missing, oversized, or not a file."""
    from .shipped import SHIPPED_ROVERS, resolve_urdf

    path = resolve_urdf(path)
    if not path.exists():
        names = ", ".join(SHIPPED_ROVERS)
        raise URDFError(path, f"file not found; give the path to a URDF file or a shipped rover ({names})")
    if not path.is_file():
        raise URDFError(path, "is not a file; give the path to a URDF file")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise URDFError(path, f"cannot be read: {e.strerror}") from e
    if len(data) > MAX_URDF_BYTES:
        raise URDFError(path, f"is {len(data)} bytes; URDFs over {MAX_URDF_BYTES} bytes are refused")
    return data


def _check_inertials(description: Description) -> None:
    """Refuse negative or non-finite masses and inertias that are not positive semi-definite.

    A link with zero mass and zero inertia is a massless frame (sensors, footprints), which URDFs use widely; it is
    accepted here. The chassis and the wheels must have positive mass and inertia (checked later), and any massless
    moving part is caught by the mass-matrix check.
    """
    for link in description.links:
        inertial = link.inertial
        if inertial is None:
            continue
        if inertial.mass_kg < 0.0:
            raise InvalidInertiaError(link.name, "mass", inertial.mass_kg,
                                      f"give link '{link.name}' a positive <mass> [kg]")
        inertia = inertial.inertia_kg_m2
        eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
        if eig[0] < -(1e-3 * abs(eig[-1]) + 1e-6):  # tolerate round-off in published URDFs
            raise InvalidInertiaError(link.name, "inertia with principal moment", float(eig[0]),
                                      f"give link '{link.name}' a positive-definite <inertia> [kg·m^2]")


def _check_body(model, joint_id: int, name: str, role: str, axis_local=None):
    """The chassis and each wheel need a positive mass and inertia (after Pinocchio merges fixed children)."""
    body = model.inertias[joint_id]
    if not body.mass > 0.0:
        raise InvalidInertiaError(name, "mass", float(body.mass), f"the {role} '{name}' needs a link with a "
                                  "positive <mass> [kg]")
    about_origin = body.matrix()[3:, 3:]  # rotational inertia about the joint origin, joint axes [kg·m^2]
    if axis_local is None:
        moment, label = float(about_origin[1, 1]), "pitch inertia"
    else:
        moment, label = float(axis_local @ about_origin @ axis_local), "inertia about its axis"
    if not moment > 0.0:
        raise InvalidInertiaError(name, label, moment, f"give the {role} '{name}' a positive <inertia> [kg·m^2]")


def load_rover(path, lock_passive: bool = False, wheels=None, forward: str = "+x", package_dirs=None,
               spatial: bool = False, steer=None, hold_steering: bool = True, hold_joints=None,
               free_joints=None, differential=None, couple=None) -> Rover:
    """Load a URDF file, or a shipped rover by name, as a planar (or ``spatial``, 3-D) rover. See
    :func:`rover_from_urdf_bytes`."""
    from .shipped import resolve_urdf

    resolved = resolve_urdf(path)
    data = read_urdf_bytes(resolved)
    return rover_from_urdf_bytes(data, source=str(path), lock_passive=lock_passive, wheels=wheels, forward=forward,
                                 package_dirs=package_dirs, urdf_dir=resolved.resolve().parent, spatial=spatial,
                                 steer=steer, hold_steering=hold_steering, hold_joints=hold_joints,
                                 free_joints=free_joints, differential=differential, couple=couple)


def _forward_text(data: bytes, source, forward: str) -> tuple[Description, str]:
    """The parsed description and the text Pinocchio gets: turned about z so that ``forward`` becomes +x."""
    from lxml import etree

    from .urdf import rotate_chassis_text

    if forward not in FORWARD_AXES:
        raise OptionError("forward", forward, f"choose one of {', '.join(FORWARD_AXES)}")
    description = parse_urdf(data, source)
    if forward == "+x":
        return description, data.decode("utf-8", errors="replace")
    tree = parse_safe_xml(data, source)
    rotate_chassis_text(tree, description.root_link, FORWARD_AXES[forward])
    turned = etree.tostring(tree)
    return parse_urdf(turned, source), turned.decode("utf-8")


def _pinocchio_model(text: str, source, spatial: bool = False):
    """Pinocchio's model with the planar (or, ``spatial``, the free-flyer) root joint; the C++ parser's own stderr is
    folded into the error."""
    import pinocchio as pin

    from .io import CapturedStderr

    if spatial:
        root_joint = pin.JointModelFreeFlyer()
    else:
        root_joint = pin.JointModelComposite(pin.JointModelPX())
        root_joint.addJoint(pin.JointModelPZ())
        root_joint.addJoint(pin.JointModelRY())
    captured = CapturedStderr()
    try:
        with captured:
            return pin.buildModelFromXML(text, root_joint, SPATIAL_ROOT_JOINT_NAME if spatial else ROOT_JOINT_NAME)
    except Exception as e:  # noqa: BLE001 - Pinocchio raises ValueError/RuntimeError on bad URDFs
        message = str(e).strip().splitlines()
        detail = captured.first_line() or (message[0] if message else type(e).__name__)
        raise URDFError(source, f"Pinocchio cannot build a model from it ({detail})") from e


def rover_from_urdf_bytes(data: bytes, source: str = "<string>", lock_passive: bool = False, wheels=None,
                          forward: str = "+x", package_dirs=None, urdf_dir=None, spatial: bool = False,
                          steer=None, hold_steering: bool = True, hold_joints=None, free_joints=None,
                          differential=None, couple=None) -> Rover:
    """Build a :class:`Rover` from URDF bytes.

    Args:
        lock_passive: Lock the passive joints about ±y too (rockers, bogies, arms) at their zero position, making
            the chassis rigid; by default they are free.
        wheels: {joint: (radius_m, width_m or None)}: joints to take as wheels with these sizes [m], whatever
            their shapes.
        forward: The chassis axis that points forward in the URDF: "+x" (REP 103), "-x", "+y" or "-y".
        package_dirs: {package: folder} for ``package://`` mesh names (``ROS_PACKAGE_PATH`` is searched too).
        urdf_dir: Folder of the URDF, for relative mesh names.
        spatial: Build the 3-D model: a free-flyer root (all six chassis DOF) instead of the planar PX·PZ·RY.
        steer: 3-D only: {steering joint: angle [rad]} at which steering joints are held (default 0). A steering
            joint is a revolute joint about ±z of the chassis frame with a wheel below it.
        hold_steering: 3-D only: hold the steering joints (default). False keeps them as joints of the model (at
            zero in its neutral configuration; ``steer`` is then only recorded), for steering that varies in time.
        hold_joints: Joints to hold at rest, as an actuator does: ``PATTERN[=DEG]`` strings (globs on joint names;
            the angle defaults to the neutral 0). Joints named in a ``<transmission>`` or ``<ros2_control>`` block
            are held anyway (:mod:`rover_pin.roles`).
        free_joints: Patterns of held joints to make passive again, or of wheels to let roll free (undriven: no
            drive, no brake; :func:`rover_pin.roles.undriven_wheels`).
        differential: (LEFT, RIGHT): couple two passive joints so that their rotations about the chassis's lateral
            axis are equal and opposite (a differential bar or tilt plate, which a URDF cannot express); the
            multiplier's sign comes from the joints' axes in the chassis frame.
        couple: [(JOINT, LEADER, MULTIPLIER)]: q_JOINT = MULTIPLIER · q_LEADER, as a ``<mimic>`` would.

    Raises:
        URDFError: Not XML, unsafe XML, or not a valid URDF.
        NoWheelsError: No wheel found.
        InvalidInertiaError: A non-positive mass, inertia or radius, or a singular mass matrix.
        OptionError: An unknown forward axis, or a wheel override on a joint that is not a wheel.
    """
    import pinocchio as pin

    description, text = _forward_text(data, source, forward)
    _check_inertials(description)
    for joint in description.joints:
        if joint.type in ("floating", "planar"):
            raise URDFError(source, f"joint '{joint.name}' is {joint.type}; rover-pin adds the root joint "
                            "(planar or free flyer) itself, so remove it and let the chassis be the root link")
    overrides = dict(wheels or {})
    unknown = sorted(set(overrides) - {j.name for j in description.joints})
    if unknown:
        raise OptionError("wheels", unknown[0], f"no joint of that name; joints are "
                          f"{', '.join(j.name for j in description.joints[:10])}")
    package_dirs = dict(package_dirs or {})
    actuated = actuated_joints(data, source)
    free_for_wheels: list = []  # free patterns that match no held joint: they must name wheels
    freed: set = set()  # the held joints free patterns released (a wheel among them rolls free)
    held = held_joints(description, actuated, hold_joints, free_joints, unmatched=free_for_wheels, freed=freed)
    released = _released_by_couplings(held, differential, couple)
    model = _pinocchio_model(text, source, spatial)
    found, passive, locked, about_y = classify_joints(model, description, overrides, lock_passive,
                                                      None if urdf_dir is None else Path(urdf_dir), package_dirs,
                                                      held=set(held), source=source, spatial=spatial)
    if not found:
        raise no_wheels(source, description)
    for w in found:  # a wheel keeps its role: its transmission drives it
        if held.pop(w["joint"], {}).get("reason") == "hold":
            raise OptionError("hold_joints", w["joint"], "is a wheel; hold the joints between the chassis and the "
                              "wheels (a wheel is held by its drive torque)")
    _check_body(model, 1, description.root_link, "chassis")
    for w in found:
        _check_body(model, model.getJointId(w["joint"]), w["link"], "wheel", w["axis_local"])
    locked_names = tuple(model.names[j] for j in locked)
    steering = steering_joints(model, description, locked, {w["joint"] for w in found})
    for name in steering:  # a steering joint keeps its role too (steer sets its angle)
        if held.pop(name, {}).get("reason") == "hold":
            raise OptionError("hold_joints", name, "is a steering joint; give its angle with steer={JOINT: RAD}")
    q_lock = _steered_reference(model, steering, steer, spatial)
    _hold_angles(model, q_lock, held)
    if not hold_steering:
        if not spatial:
            raise OptionError("hold_steering", False, "steering that varies in time needs the 3-D model "
                              "(spatial=True)")
        locked = [j for j in locked if model.names[j] not in steering]
        locked_names = tuple(model.names[j] for j in locked)
    if locked:
        try:
            model = pin.buildReducedModel(model, locked, q_lock)
        except Exception as e:  # noqa: BLE001
            raise URDFError(source, f"cannot lock the non-planar joints {locked_names} ({e})") from e
    _wheel_centres(model, found)  # where the wheels are with the steering held
    undriven = undriven_wheels(description, [w["joint"] for w in found], actuated, freed, free_for_wheels,
                               sorted(held))
    for w in found:
        w["driven"] = w["joint"] not in undriven
    wheel_objs = tuple(_wheel(model, w) for w in sorted(
        found, key=lambda w: (-round(w["center"][0], 9), -round(w["center"][1], 9), w["joint"])))
    couplings = _couplings(model, description, about_y, source)
    couplings += _user_couplings(model, description, passive, couplings, differential, couple,
                                 {w["joint"] for w in found}, held)
    coupled = {c.follower for c in couplings}
    rover = Rover(name=description.name, path=source, digest=hashlib.sha256(data).hexdigest(), model=model,
                  wheels=wheel_objs, couplings=couplings, passive_joints=tuple(p for p in passive if p not in coupled),
                  locked_joints=locked_names, urdf_text=data.decode("utf-8", errors="replace"), forward_axis=forward,
                  package_dirs=package_dirs, chassis_link=description.root_link, description=description,
                  spatial=spatial, steering_joints=tuple(steering), steering_axis_signs=steering,
                  steer_rad={name: float((steer or {}).get(name, 0.0)) for name in steering},
                  steering_held=hold_steering,
                  load_options=dict(lock_passive=lock_passive, wheels=overrides or None, forward=forward,
                                    package_dirs=package_dirs, urdf_dir=urdf_dir, hold_joints=hold_joints,
                                    free_joints=free_joints, differential=differential, couple=couple),
                  held_joints=held, released_joints=released, undriven_wheels=undriven)
    check_mass_matrix(rover)
    return rover


def _released_by_couplings(held: dict, differential, couple) -> dict:
    """What the user says wins over what is inferred (issue 37): a joint that ``differential`` or ``couple`` names
    and that only its URDF holds (a <transmission> or <ros2_control> block: a simulator's position controller, common
    in ROS packages) becomes passive, to be coupled. Removes those joints from ``held``; returns {joint: the reason
    it was held}. A joint held by ``hold_joints`` stays held (two explicit options that contradict each other)."""
    named = list(differential or ()) + [name for joint, leader, _ in (couple or ()) for name in (joint, leader)]
    released = {}
    for name in dict.fromkeys(named):
        if name in held and held[name]["reason"] != "hold":
            released[name] = held.pop(name)["reason"]
    return released


def steering_joints(model, description: Description, locked, wheel_joints: set) -> dict:
    """{joint: sign of its axis along chassis z} of the locked revolute joints about ±z of the chassis frame (at
    neutral) with a wheel below them."""
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    children = {}
    for joint in description.joints:
        children.setdefault(joint.parent, []).append(joint)

    def subtree(joint) -> set:
        return {joint.name}.union(*(subtree(j) for j in children.get(joint.child, [])))

    below = {joint.name: subtree(joint) for joint in description.joints}
    out = {}
    for jid in locked:
        name = model.names[jid]
        joint = next((j for j in description.joints if j.name == name), None)
        if joint is None or joint.type not in ("revolute", "continuous"):
            continue
        axis = data.oMi[jid].rotation @ joint.axis
        if abs(abs(axis[2]) - 1.0) < AXIS_TOLERANCE and below[name] & wheel_joints:
            out[name] = int(np.sign(axis[2]))
    return out


def _steered_reference(model, steering, steer, spatial: bool) -> np.ndarray:
    """The configuration the locked joints are held at: zero, but the steering joints at their angles [rad]."""
    import pinocchio as pin

    q = pin.neutral(model)
    steer = dict(steer or {})
    if steer and not spatial:
        raise OptionError("steer", sorted(steer)[0], "steering angles need the 3-D model (spatial=True)")
    for name, angle in steer.items():
        if name not in steering:
            raise OptionError("steer", name, f"not a steering joint; steering joints are "
                              f"{', '.join(steering) or 'none (no revolute joint about z carries a wheel)'}")
        if not np.isfinite(angle):
            raise OptionError("steer", f"{name}={angle}", "a steering angle must be finite")
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:  # a continuous joint: (cos, sin)
            q[joint.idx_q:joint.idx_q + 2] = (np.cos(angle), np.sin(angle))
        else:
            lower, upper = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
            if lower < upper and np.isfinite(lower) and np.isfinite(upper) and not lower - 1e-9 <= angle <= upper + 1e-9:
                raise OptionError("steer", f"{name}={math.degrees(angle):.6g}", f"outside the joint's limits in the "
                                  f"URDF, {math.degrees(lower):.6g} to {math.degrees(upper):.6g} deg")
            q[joint.idx_q] = angle
    return q


def _hold_angles(model, q, held: dict) -> None:
    """Put the held joints' angles [deg -> rad, or m for a prismatic joint] into the lock configuration q."""
    for name, entry in held.items():
        if not model.existJointName(name):
            continue
        joint = model.joints[model.getJointId(name)]
        angle = math.radians(entry["angle_deg"])
        if joint.nq == 2:  # a continuous joint: (cos, sin)
            q[joint.idx_q:joint.idx_q + 2] = (math.cos(angle), math.sin(angle))
        else:
            q[joint.idx_q] = angle


def _wheel_centres(model, found: list) -> None:
    """Wheel centres in the chassis frame at the (reduced) model's neutral configuration, in place."""
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    for w in found:
        w["center"] = data.oMi[model.getJointId(w["joint"])].translation.copy()


def _alignment(wheel: Wheel) -> str:
    """", camber 0.11 deg, toe -0.02 deg" for a wheel whose axis is off ±y (within 1e-6 deg: nothing)."""
    if abs(wheel.camber_deg) < 1e-6 and abs(wheel.toe_deg) < 1e-6:
        return ""
    return f", camber {wheel.camber_deg + 0.0:.3g} deg, toe {wheel.toe_deg + 0.0:.3g} deg"


def _wheel(model, w: dict) -> Wheel:
    jid = model.getJointId(w["joint"])
    return Wheel(joint=w["joint"], link=w["link"], joint_id=jid, idx_v=model.joints[jid].idx_v,
                 radius_m=w["radius_m"], width_m=w["width_m"], axis_sign=w["axis_sign"],
                 x_in_chassis_m=float(w["center"][0]), y_in_chassis_m=float(w["center"][1]),
                 z_in_chassis_m=float(w["center"][2]), size_source=w["size_source"],
                 camber_deg=float(w.get("camber_deg", 0.0)), toe_deg=float(w.get("toe_deg", 0.0)),
                 driven=bool(w.get("driven", True)))


def _couplings(model, description: Description, about_y: set, source) -> tuple:
    couplings = []
    for name in sorted(about_y):
        joint = description.joint(name)
        if joint.mimic is None or not model.existJointName(name):
            continue  # no coupling, or a locked joint (lock_passive locks a differential's rockers with it)
        leader = joint.mimic.joint
        if not model.existJointName(leader):
            continue
        if leader not in about_y:
            raise URDFError(source, f"joint '{name}' mimics '{leader}', which is not a joint about ±y")
        couplings.append(Coupling(name, leader, float(joint.mimic.multiplier),
                                  model.joints[model.getJointId(name)].idx_v,
                                  model.joints[model.getJointId(leader)].idx_v))
    return tuple(couplings)


def _user_couplings(model, description: Description, passive: list, existing: tuple, differential,
                    couple, wheels=(), held=()) -> tuple:
    """The couplings a caller adds (``differential`` and ``couple`` of :func:`rover_from_urdf_bytes`).

    A differential makes the two joints' rotations about the chassis's lateral axis (y) equal and opposite:
    s_R q_R = -s_L q_L, with s the sign of each joint's axis along chassis y, so q_R = -s_L s_R q_L."""
    import pinocchio as pin

    pairs = []
    if differential:
        if len(differential) != 2:
            raise OptionError("differential", differential, "give two joints, LEFT,RIGHT")
        left, right = differential
        if left == right:
            raise OptionError("differential", f"{left},{right}", "names one joint twice; give LEFT,RIGHT")
        pairs.append((right, left, None, "differential"))
    for joint, leader, multiplier in couple or ():
        pairs.append((joint, leader, float(multiplier), "couple"))
    if not pairs:
        return ()
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    followers = {c.follower: c.leader for c in existing}
    out = []
    for follower, leader, multiplier, option in pairs:
        for name in (follower, leader):
            if name not in passive:
                raise OptionError(option, name, _not_passive(model, description, name, wheels, held))
        if follower in followers:
            raise OptionError(option, follower, f"already follows {followers[follower]}")
        if multiplier is None:
            signs = [float(np.sign((data.oMi[model.getJointId(n)].rotation @ description.joint(n).axis)[1]))
                     for n in (leader, follower)]
            multiplier = -signs[0] * signs[1]
        if not (math.isfinite(multiplier) and multiplier != 0.0):
            raise OptionError(option, multiplier, "the multiplier must be finite and not zero")
        followers[follower] = leader
        out.append(Coupling(follower, leader, multiplier, model.joints[model.getJointId(follower)].idx_v,
                            model.joints[model.getJointId(leader)].idx_v, option))
    for start in followers:  # a loop of couplings (a follows b, b follows a) fixes nothing and solves nothing
        seen, name = {start}, followers[start]
        while name in followers:
            if name in seen:
                raise OptionError("couple", start, f"the couplings form a loop through {name}")
            seen.add(name)
            name = followers[name]
    return tuple(out)


def _not_passive(model, description: Description, name: str, wheels, held) -> str:
    if name not in {j.name for j in description.joints}:
        return "no joint of that name"
    if name in wheels:
        return "is a wheel; couple the passive joints between the chassis and the wheels (rockers, bogies)"
    if name in held:
        return "is held by an actuator (its transmission, or hold_joints); free it (free_joints) to couple it"
    return ("is not a passive joint about the chassis's lateral axis (a steering or locked joint): only rockers "
            "and bogies can be coupled")


def check_mass_matrix(rover: Rover) -> None:
    """Refuse a rover whose mass matrix is singular (a joint that moves no mass or no rotary inertia)."""

    matrix = mass_matrix(rover, rover.q_neutral)
    eig = np.linalg.eigvalsh(matrix)
    if eig[0] <= 1e-12 * max(eig[-1], 1e-300):
        diag = np.diag(matrix)
        idx = int(np.argmin(diag))
        joint_name = next(rover.model.names[j] for j in range(1, rover.model.njoints)
                          if rover.model.joints[j].idx_v <= idx < rover.model.joints[j].idx_v + rover.model.joints[j].nv)
        raise InvalidInertiaError(joint_name, "mass-matrix eigenvalue", float(eig[0]),
                                  f"joint '{joint_name}' moves no mass or inertia; give its child link an <inertial>")


def mass_matrix(rover: Rover, q, data=None) -> np.ndarray:
    """Joint-space mass matrix M(q) [kg, kg·m, kg·m^2] from Pinocchio's CRBA, symmetrised."""
    import pinocchio as pin

    upper = pin.crba(rover.model, rover.new_data() if data is None else data, q)
    return np.triu(upper) + np.triu(upper, 1).T


def axles(rover: Rover, tolerance_m: float = 1e-6) -> list[list[int]]:
    """Groups of wheel indices (front to rear) that share an axle position: same x and z in the chassis frame."""
    groups: list[list[int]] = []
    for i, wheel in enumerate(rover.wheels):
        for group in groups:
            ref = rover.wheels[group[0]]
            if (abs(ref.x_in_chassis_m - wheel.x_in_chassis_m) < tolerance_m
                    and abs(ref.z_in_chassis_m - wheel.z_in_chassis_m) < tolerance_m
                    and abs(ref.radius_m - wheel.radius_m) < tolerance_m):
                group.append(i)
                break
        else:
            groups.append([i])
    return groups
