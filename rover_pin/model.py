"""Rover models: URDF -> Pinocchio with a planar root joint; wheels, couplings, passive joints.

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
      joint axis, centred on it) or sphere collision shape; the shape gives the radius and width (a sphere's width
      is its diameter). A positive joint velocity about +y rolls the wheel forward.
    * Every other revolute or continuous joint about ±y is **passive** (a rocker or a bogie: no actuation).
      Joints about other axes, and prismatic joints, are **locked** at zero for the planar analysis.
    * URDF ``<mimic>`` couples joints: q_follower = multiplier · q_leader + offset (Juno's wheels on each side).
    * Wheels are ordered **front to rear**: the front wheel has the largest x in the chassis frame; ties are broken
      by y (left first), then by name.
"""

from __future__ import annotations

import hashlib
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InvalidInertiaError, NoWheelsError, URDFError

AXIS_TOLERANCE = 1e-6
"""Tolerance on |axis_world · y| - 1 for a joint to count as being about ±y [-]."""

ROOT_JOINT_NAME = "root_planar"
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
        width_m: Width [m].
        axis_sign: +1 if the URDF joint axis is +y in the chassis frame, -1 if -y. A forward-rolling wheel turns
            at ``axis_sign * omega_y`` about its URDF axis.
        x_in_chassis_m: Wheel-centre x in the chassis frame [m].
        y_in_chassis_m: Wheel-centre y in the chassis frame [m].
        z_in_chassis_m: Wheel-centre z in the chassis frame [m].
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


@dataclass(frozen=True)
class Coupling:
    """A velocity coupling from URDF ``<mimic>``: v_follower = multiplier · v_leader."""

    follower: str
    leader: str
    multiplier: float
    idx_v_follower: int
    idx_v_leader: int


@dataclass
class Rover:
    """A rover ready for planar analysis. Treat as read-only; use :meth:`copy` before editing ``model``.

    Attributes:
        name: Robot name from the URDF.
        path: Source file ('' when built from a string).
        digest: SHA-256 of the URDF bytes (hex).
        model: Pinocchio model with the planar root joint.
        wheels: Wheels, front to rear.
        couplings: Mimic couplings.
        passive_joints: Names of passive (unactuated) joints about ±y.
        locked_joints: Names of joints locked at zero for the planar analysis.
        urdf_text: The URDF text.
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

    def __post_init__(self):
        import pinocchio as pin

        self.data = self.model.createData()
        self.q_neutral = pin.neutral(self.model)

    @property
    def total_mass_kg(self) -> float:
        """Total mass of the rover [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    @property
    def chassis_joint_id(self) -> int:
        """Pinocchio index of the planar root joint, which carries the chassis body."""
        return 1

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
                     self.passive_joints, self.locked_joints, self.urdf_text)


def read_urdf_bytes(path) -> bytes:
    """Read a URDF file, refusing what is missing, oversized, or not a file."""
    path = Path(path)
    if not path.exists():
        raise URDFError(path, "file not found; give the path to a URDF file, e.g. urdf/juno.urdf")
    if not path.is_file():
        raise URDFError(path, "is not a file; give the path to a URDF file")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise URDFError(path, f"cannot be read: {e.strerror}") from e
    if len(data) > MAX_URDF_BYTES:
        raise URDFError(path, f"is {len(data)} bytes; URDFs over {MAX_URDF_BYTES} bytes are refused")
    return data


def parse_safe_xml(data: bytes, source):
    """Parse XML with DTDs, entities and network access refused; return the root element of a <robot>.

    URDF never needs a DTD, so any ``<!DOCTYPE`` or ``<!ENTITY`` is refused before parsing: this stops
    entity-expansion bombs and external entities that read local files.
    """
    from lxml import etree

    head = data.lstrip()[:8].lower()
    if b"<!doctype" in data.lower() or b"<!entity" in data.lower():
        raise URDFError(source, "contains a DTD or entity declaration, which URDF does not use; remove the "
                        "<!DOCTYPE>/<!ENTITY> lines")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                             remove_blank_text=True, remove_comments=True, remove_pis=True)
    try:
        root = etree.parse(io.BytesIO(data), parser).getroot()
    except etree.XMLSyntaxError as e:
        what = "is empty" if not head else f"is not well-formed XML ({e.msg})"
        raise URDFError(source, f"{what}; give a URDF file") from e
    if root.tag != "robot":
        raise URDFError(source, f"is XML but not a URDF (root element <{root.tag}>, expected <robot>)")
    return root


def _check_inertials(robot, source):
    """Refuse negative or non-finite masses and inertias that are not positive semi-definite.

    A link with zero mass and zero inertia is a massless frame (sensors, footprints), which URDFs use widely; it is
    accepted here. The chassis and the wheels must have positive mass and inertia (checked later), and any massless
    moving part is caught by the mass-matrix check.
    """
    for link in robot.links:
        inertial = link.inertial
        if inertial is None:
            continue
        mass = inertial.mass if inertial.mass is not None else 0.0
        if not math.isfinite(mass) or mass < 0.0:
            raise InvalidInertiaError(link.name, "mass", mass, f"give link '{link.name}' a positive <mass> [kg]")
        inertia = np.asarray(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)), dtype=float)
        if not np.all(np.isfinite(inertia)):
            raise InvalidInertiaError(link.name, "inertia", inertia.tolist())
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


def _root_link(robot):
    children = {j.child for j in robot.joints}
    roots = [link for link in robot.links if link.name not in children]
    return roots[0] if roots else robot.links[0]


def _wheel_shape(link, axis_local):
    """Radius and width [m] of a wheel link's collision shape aligned with its joint axis, or None."""
    for collision in link.collisions:
        geometry = collision.geometry
        origin = np.eye(4) if collision.origin is None else np.asarray(collision.origin)
        center = origin[:3, 3]
        off_axis = center - np.dot(center, axis_local) * axis_local
        if geometry.cylinder is not None:
            radius, length = float(geometry.cylinder.radius), float(geometry.cylinder.length)
            cyl_axis = origin[:3, 2]
            if abs(abs(np.dot(cyl_axis, axis_local)) - 1.0) > 1e-6:
                continue
        elif geometry.sphere is not None:
            radius = float(geometry.sphere.radius)
            length = 2.0 * radius
        else:
            continue
        if not (math.isfinite(radius) and radius > 0.0):
            raise InvalidInertiaError(link.name, "radius", radius, f"give the wheel '{link.name}' a positive "
                                      "collision radius [m]")
        if not (math.isfinite(length) and length > 0.0):
            raise InvalidInertiaError(link.name, "width", length, f"give the wheel '{link.name}' a positive "
                                      "collision cylinder length [m]")
        if np.linalg.norm(off_axis) > 1e-6 + 1e-6 * radius:
            continue
        return radius, length
    return None


def load_rover(path, lock_passive: bool = False) -> Rover:
    """Load a URDF file as a planar rover. See :func:`rover_from_urdf_bytes`."""
    data = read_urdf_bytes(path)
    return rover_from_urdf_bytes(data, source=str(path), lock_passive=lock_passive)


def rover_from_urdf_bytes(data: bytes, source: str = "<string>", lock_passive: bool = False) -> Rover:
    """Build a :class:`Rover` from URDF bytes.

    Args:
        lock_passive: Lock the passive joints about ±y too (rockers, bogies, arms) at their zero position, making
            the chassis rigid; by default they are free.

    Raises:
        URDFError: Not XML, unsafe XML, or not a URDF Pinocchio and yourdfpy accept.
        NoWheelsError: No wheel found.
        InvalidInertiaError: A non-positive mass, inertia or radius, or a singular mass matrix.
    """
    import pinocchio as pin
    import yourdfpy

    root = parse_safe_xml(data, source)
    try:
        robot = yourdfpy.URDF._parse_robot(root)
    except Exception as e:  # noqa: BLE001 - yourdfpy raises a variety of errors on malformed URDFs
        raise URDFError(source, f"is not a valid URDF ({type(e).__name__}: {e})") from e
    if not robot.links:
        raise URDFError(source, "has no <link>; a URDF needs at least one link")
    _check_inertials(robot, source)
    for joint in robot.joints:
        if joint.type in ("floating", "planar"):
            raise URDFError(source, f"joint '{joint.name}' is {joint.type}; rover-pin adds the planar root "
                            "joint itself, so remove it and let the chassis be the root link")
    text = data.decode("utf-8", errors="replace")
    root_joint = pin.JointModelComposite(pin.JointModelPX())
    root_joint.addJoint(pin.JointModelPZ())
    root_joint.addJoint(pin.JointModelRY())
    try:
        model = pin.buildModelFromXML(text, root_joint, ROOT_JOINT_NAME)
    except Exception as e:  # noqa: BLE001 - Pinocchio raises ValueError/RuntimeError on bad URDFs
        raise URDFError(source, f"Pinocchio cannot build a model from it ({e})") from e

    data_pin = model.createData()
    q0 = pin.neutral(model)
    pin.forwardKinematics(model, data_pin, q0)
    joints_by_name = {j.name: j for j in robot.joints}
    links_by_name = {link.name: link for link in robot.links}

    wheels, passive, locked, about_y = [], [], [], set()
    for jid in range(2, model.njoints):
        name = model.names[jid]
        urdf_joint = joints_by_name.get(name)
        if urdf_joint is None:
            continue
        axis_local = np.asarray(urdf_joint.axis if urdf_joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        norm = np.linalg.norm(axis_local)
        axis_local = axis_local / norm if norm > 0 else np.array([1.0, 0.0, 0.0])
        axis_world = data_pin.oMi[jid].rotation @ axis_local
        is_about_y = urdf_joint.type in ("revolute", "continuous") and abs(abs(axis_world[1]) - 1.0) < AXIS_TOLERANCE
        if not is_about_y:
            locked.append(jid)
            continue
        about_y.add(name)
        shape = _wheel_shape(links_by_name[urdf_joint.child], axis_local)
        if shape is None:
            if lock_passive and urdf_joint.mimic is None:
                locked.append(jid)
            else:
                passive.append(name)
            continue
        center = data_pin.oMi[jid].translation
        wheels.append(dict(joint=name, link=urdf_joint.child, axis_sign=int(np.sign(axis_world[1])),
                           radius_m=shape[0], width_m=shape[1], center=center.copy()))
    if not wheels:
        raise NoWheelsError(source, [j.name for j in robot.joints])
    _check_body(model, 1, _root_link(robot).name, "chassis")
    for w in wheels:
        urdf_joint = joints_by_name[w["joint"]]
        axis = np.asarray(urdf_joint.axis if urdf_joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        _check_body(model, model.getJointId(w["joint"]), w["link"], "wheel", axis / np.linalg.norm(axis))

    if locked:
        locked_names = tuple(model.names[j] for j in locked)
        try:
            model = pin.buildReducedModel(model, locked, q0)
        except Exception as e:  # noqa: BLE001
            raise URDFError(source, f"cannot lock the non-planar joints {locked_names} ({e})") from e
    else:
        locked_names = ()

    wheel_objs = []
    for w in sorted(wheels, key=lambda w: (-round(w["center"][0], 9), -round(w["center"][1], 9), w["joint"])):
        jid = model.getJointId(w["joint"])
        wheel_objs.append(Wheel(joint=w["joint"], link=w["link"], joint_id=jid, idx_v=model.joints[jid].idx_v,
                                radius_m=w["radius_m"], width_m=w["width_m"], axis_sign=w["axis_sign"],
                                x_in_chassis_m=float(w["center"][0]), y_in_chassis_m=float(w["center"][1]),
                                z_in_chassis_m=float(w["center"][2])))

    couplings = []
    for name in sorted(about_y):
        urdf_joint = joints_by_name[name]
        if urdf_joint.mimic is None:
            continue
        leader = urdf_joint.mimic.joint
        if leader not in about_y:
            raise URDFError(source, f"joint '{name}' mimics '{leader}', which is not a joint about ±y")
        multiplier = 1.0 if urdf_joint.mimic.multiplier is None else float(urdf_joint.mimic.multiplier)
        couplings.append(Coupling(name, leader, multiplier, model.joints[model.getJointId(name)].idx_v,
                                  model.joints[model.getJointId(leader)].idx_v))
    coupled = {c.follower for c in couplings}
    passive = tuple(p for p in passive if p not in coupled)

    rover = Rover(name=robot.name, path=source, digest=hashlib.sha256(data).hexdigest(), model=model,
                  wheels=tuple(wheel_objs), couplings=tuple(couplings), passive_joints=passive,
                  locked_joints=locked_names, urdf_text=text)
    check_mass_matrix(rover)
    return rover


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


def mass_matrix(rover: Rover, q) -> np.ndarray:
    """Joint-space mass matrix M(q) [kg, kg·m, kg·m^2] from Pinocchio's CRBA, symmetrised."""
    import pinocchio as pin

    upper = pin.crba(rover.model, rover.data, q)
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
