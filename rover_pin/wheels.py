"""Which joints of a URDF are wheels, which are passive, and which are locked for the planar analysis.

See :mod:`rover_pin.model` for the definitions (a wheel turns about ±y in the chassis frame and has a cylinder,
sphere or mesh collision shape, or is named by an override). Sizes are in [m].
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInertiaError, NoWheelsError, OptionError
from .urdf import Description

AXIS_TOLERANCE = 1e-6
"""Tolerance on |axis_in_chassis · z| - 1 for a joint to count as being about ±z (steering) [-]."""
WHEEL_AXIS_TOLERANCE_DEG = 5.0
"""A joint counts as being about ±y (a wheel, rocker or bogie) when its axis is within this angle of the chassis's
lateral axis [deg]: CAD puts wheels at a camber or toe of a few tenths of a degree, and suspension arms with slightly
tilted axes (issue 37). The physics uses the true axis; the joint roles report each wheel's camber and toe."""
_COS_WHEEL_AXIS = math.cos(math.radians(WHEEL_AXIS_TOLERANCE_DEG))


def camber_and_toe_deg(axis_left_in_chassis, side: float) -> tuple[float, float]:
    """(camber, toe) [deg] of a wheel whose unit axis, oriented to the rover's left, is ``axis_left_in_chassis``
    (chassis frame, REP 103), on the rover's ``side`` (+1 left, -1 right: the sign of the centre's y).

    Camber is the wheel plane's tilt about the chassis x axis, > 0 with the wheel's top leaning outward (away from
    the chassis centreline); toe its turn about the chassis z axis, > 0 toe-in (the wheel's front toward the
    centreline). A wheel of axis (0, 1, 0) has neither."""
    a_x, a_y, a_z = (float(c) for c in axis_left_in_chassis)
    camber = math.degrees(math.atan2(-side * a_z, a_y))
    toe = math.degrees(math.atan2(side * a_x, a_y))
    return camber, toe
MESH_CENTRE_TOLERANCE = 0.02
"""A wheel mesh counts as centred on its axis when its bounding-box centre is within this fraction of its radius."""


def _positive_size(link: str, radius: float, width: float, what: str) -> None:
    if not (math.isfinite(radius) and radius > 0.0):
        raise InvalidInertiaError(link, "radius", radius, f"give the wheel '{link}' a positive {what} radius [m]")
    if not (math.isfinite(width) and width > 0.0):
        raise InvalidInertiaError(link, "width", width, f"give the wheel '{link}' a positive {what} width [m]")


def _wheel_shape(link, axis_local, urdf_dir, package_dirs, wheel_like: bool = False, source_path=None):
    """(radius [m], width [m], source) of a wheel link's collision shape about its joint axis, or None.

    Cylinders must lie along the axis and every shape must be centred on it; a mesh counts when its file resolves.
    A ``wheel_like`` joint (continuous, or a leaf link) whose only shapes are meshes that are not there is a
    :class:`~rover_pin.errors.MeshNotFoundError`: the user must hear that the file is missing, not that the rover
    has no wheels or cannot stand.
    """
    from .meshes import mesh_candidates, resolve_mesh, wheel_size_from_mesh

    missing = None
    for collision in link.collisions:
        geometry, origin = collision.geometry, collision.origin
        center = origin[:3, 3]
        off_axis = float(np.linalg.norm(center - np.dot(center, axis_local) * axis_local))
        if geometry.kind == "cylinder":
            if abs(np.dot(origin[:3, 2], axis_local)) < _COS_WHEEL_AXIS:  # a cylinder across the axis
                continue
            radius, width, source = geometry.radius_m, geometry.length_m, "cylinder"
        elif geometry.kind == "sphere":
            radius, width, source = geometry.radius_m, 2.0 * geometry.radius_m, "sphere"
        elif geometry.kind == "mesh":
            path = resolve_mesh(geometry.filename, urdf_dir, package_dirs)
            if path is None:
                missing = missing or geometry.filename
                continue
            radius, width, off_axis = wheel_size_from_mesh(path, geometry.scale, origin, axis_local, link.name)
            if off_axis > MESH_CENTRE_TOLERANCE * radius:
                continue
            _positive_size(link.name, radius, width, "mesh")
            return radius, width, "mesh"
        else:
            continue
        _positive_size(link.name, radius, width, "collision")
        if off_axis > 1e-6 + 1e-6 * radius:
            continue
        return radius, width, source
    if missing is not None and wheel_like:
        from .errors import MeshNotFoundError

        searched = dict.fromkeys(str(c.parent) for c in mesh_candidates(missing, urdf_dir, package_dirs))
        raise MeshNotFoundError(source_path or "the URDF", missing, link.name, list(searched))
    return None


def _axis_in_chassis(data_pin, jid: int, joint) -> np.ndarray:
    return data_pin.oMi[jid].rotation @ joint.axis


def classify_joints(model, description: Description, overrides: dict, lock_passive: bool, urdf_dir, package_dirs,
                    held=(), source=None, spatial: bool = False):
    """Wheels (dicts), passive joint names, locked joint ids and the names of the joints about ±y (within
    :data:`WHEEL_AXIS_TOLERANCE_DEG`). Joints about ±y that are not wheels are passive, unless ``lock_passive`` or
    they are ``held`` (by an actuator): then locked. In 3-D (``spatial``) a revolute joint about ±x with no wheel
    and no actuator is passive too: a transverse bogie (a three-bogie rover's rear pair) rolls freely."""
    import pinocchio as pin

    data_pin = model.createData()
    pin.forwardKinematics(model, data_pin, pin.neutral(model))
    joints = {j.name: j for j in description.joints}
    wheels, passive, locked, about_y = [], [], [], set()
    for jid in range(2, model.njoints):
        name = model.names[jid]
        joint = joints.get(name)
        if joint is None:
            continue
        axis = _axis_in_chassis(data_pin, jid, joint)
        is_about_y = joint.type in ("revolute", "continuous") and abs(axis[1]) >= _COS_WHEEL_AXIS
        if name in overrides and not is_about_y:
            raise OptionError("wheels", name, f"joint '{name}' is a {joint.type} joint about "
                              f"{np.round(axis, 3).tolist()} in the chassis frame; a wheel turns about ±y (check "
                              "the forward axis)")
        if not is_about_y:
            transverse = (spatial and joint.type in ("revolute", "continuous") and abs(axis[0]) >= _COS_WHEEL_AXIS
                          and not lock_passive and name not in held)
            if transverse and _wheel_shape(description.link(joint.child), joint.axis, urdf_dir, package_dirs,
                                           wheel_like=False, source_path=source) is None:
                passive.append(name)
            else:
                locked.append(jid)
            continue
        about_y.add(name)
        leaf = not any(j.parent == joint.child for j in description.joints)
        shape = _wheel_shape(description.link(joint.child), joint.axis, urdf_dir, package_dirs,
                             wheel_like=name not in overrides and (joint.type == "continuous" or leaf),
                             source_path=source)
        if name in overrides:
            radius, width = overrides[name]
            width = width if width is not None else (shape[1] if shape else float("nan"))
            if not (math.isfinite(radius) and radius > 0):
                raise OptionError("wheels", f"{name}={radius}", "a wheel radius must be > 0 [m]")
            shape = (float(radius), float(width), "given")
        if shape is None:
            if lock_passive or name in held:
                locked.append(jid)
            else:
                passive.append(name)
            continue
        center = data_pin.oMi[jid].translation.copy()
        camber, toe = camber_and_toe_deg(np.sign(axis[1]) * axis, 1.0 if center[1] >= 0.0 else -1.0)
        wheels.append(dict(joint=name, link=joint.child, axis_sign=int(np.sign(axis[1])), radius_m=shape[0],
                           width_m=shape[1], size_source=shape[2], center=center, axis_local=joint.axis,
                           camber_deg=camber, toe_deg=toe))
    return wheels, passive, locked, about_y


def no_wheels(source, description: Description) -> NoWheelsError:
    candidates = [j.name for j in description.joints if j.type == "continuous"]
    return NoWheelsError(source, [j.name for j in description.joints], candidates)
