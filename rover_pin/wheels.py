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
"""Tolerance on |axis_in_chassis · y| - 1 for a joint to count as being about ±y [-]."""
MESH_CENTRE_TOLERANCE = 0.02
"""A wheel mesh counts as centred on its axis when its bounding-box centre is within this fraction of its radius."""


def _positive_size(link: str, radius: float, width: float, what: str) -> None:
    if not (math.isfinite(radius) and radius > 0.0):
        raise InvalidInertiaError(link, "radius", radius, f"give the wheel '{link}' a positive {what} radius [m]")
    if not (math.isfinite(width) and width > 0.0):
        raise InvalidInertiaError(link, "width", width, f"give the wheel '{link}' a positive {what} width [m]")


def _wheel_shape(link, axis_local, urdf_dir, package_dirs):
    """(radius [m], width [m], source) of a wheel link's collision shape about its joint axis, or None.

    Cylinders must lie along the axis and every shape must be centred on it; a mesh counts when its file resolves.
    """
    from .meshes import resolve_mesh, wheel_size_from_mesh

    for collision in link.collisions:
        geometry, origin = collision.geometry, collision.origin
        center = origin[:3, 3]
        off_axis = float(np.linalg.norm(center - np.dot(center, axis_local) * axis_local))
        if geometry.kind == "cylinder":
            if abs(abs(np.dot(origin[:3, 2], axis_local)) - 1.0) > 1e-6:
                continue
            radius, width, source = geometry.radius_m, geometry.length_m, "cylinder"
        elif geometry.kind == "sphere":
            radius, width, source = geometry.radius_m, 2.0 * geometry.radius_m, "sphere"
        elif geometry.kind == "mesh":
            path = resolve_mesh(geometry.filename, urdf_dir, package_dirs)
            if path is None:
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
    return None


def _axis_in_chassis(data_pin, jid: int, joint) -> np.ndarray:
    return data_pin.oMi[jid].rotation @ joint.axis


def classify_joints(model, description: Description, overrides: dict, lock_passive: bool, urdf_dir, package_dirs,
                    held=()):
    """Wheels (dicts), passive joint names, locked joint ids and the names of the joints about ±y. Joints about ±y
    that are not wheels are passive, unless ``lock_passive`` or they are ``held`` (by an actuator): then locked."""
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
        is_about_y = joint.type in ("revolute", "continuous") and abs(abs(axis[1]) - 1.0) < AXIS_TOLERANCE
        if name in overrides and not is_about_y:
            raise OptionError("wheels", name, f"joint '{name}' is a {joint.type} joint about "
                              f"{np.round(axis, 3).tolist()} in the chassis frame; a wheel turns about ±y (check "
                              "the forward axis)")
        if not is_about_y:
            locked.append(jid)
            continue
        about_y.add(name)
        shape = _wheel_shape(description.link(joint.child), joint.axis, urdf_dir, package_dirs)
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
        wheels.append(dict(joint=name, link=joint.child, axis_sign=int(np.sign(axis[1])), radius_m=shape[0],
                           width_m=shape[1], size_source=shape[2], center=data_pin.oMi[jid].translation.copy(),
                           axis_local=joint.axis))
    return wheels, passive, locked, about_y


def no_wheels(source, description: Description) -> NoWheelsError:
    candidates = [j.name for j in description.joints if j.type == "continuous"]
    return NoWheelsError(source, [j.name for j in description.joints], candidates)
