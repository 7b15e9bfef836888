"""Parameter edits of a rover, applied to its URDF with yourdfpy (never hand-edited copies).

Each function takes URDF text and returns new URDF text; rover-pin then loads it as usual, so every edit goes through
the same validation as a user's file.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model import rover_from_urdf_bytes
from ..urdf import parse_urdf


def _robot(urdf_text: str):
    """yourdfpy's model of a URDF, through its public loader, after rover-pin's own validation."""
    import io

    import yourdfpy

    parse_urdf(urdf_text.encode("utf-8"), "study URDF")  # refuse unsafe or invalid XML before yourdfpy sees it
    return yourdfpy.URDF.load(io.BytesIO(urdf_text.encode("utf-8")), build_scene_graph=False, load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False).robot


def _write(robot) -> str:
    from ..urdf_build import write_urdf

    return write_urdf(robot)


def with_wheel_radius(urdf_text: str, radius_m: float) -> str:
    """Every wheel gets radius ``radius_m`` [m]: collision and visual cylinders (or spheres) and, with its mass
    held, its inertia scaled by (r' / r)^2 (same mass distribution, larger wheel)."""
    if not radius_m > 0:
        raise InputError(f"wheel radius {radius_m} m: must be > 0")
    rover = rover_from_urdf_bytes(urdf_text.encode("utf-8"))
    robot = _robot(urdf_text)
    links = {link.name: link for link in robot.links}
    for wheel in rover.wheels:
        link = links[wheel.link]
        scale = (radius_m / wheel.radius_m) ** 2
        for shape in [*link.collisions, *link.visuals]:
            if shape.geometry.cylinder is not None:
                shape.geometry.cylinder.radius = float(radius_m)
            elif shape.geometry.sphere is not None:
                shape.geometry.sphere.radius = float(radius_m)
        if link.inertial is not None and link.inertial.inertia is not None:
            link.inertial.inertia = np.asarray(link.inertial.inertia) * scale
    return _write(robot)


def with_chassis_com_shift(urdf_text: str, shift_m: float) -> str:
    """Move the chassis (root link) COM by ``shift_m`` [m] along the chassis x axis (> 0 forward)."""
    from ..limits import COM_SHIFT_M, check_range

    shift_m = check_range("com_shift_m", shift_m, COM_SHIFT_M, "m", "a COM shift on a rover")
    robot = _robot(urdf_text)
    children = {j.child for j in robot.joints}
    root = next(link for link in robot.links if link.name not in children)
    if root.inertial is None:
        raise InputError(f"the chassis link '{root.name}' has no <inertial> to move")
    origin = np.eye(4) if root.inertial.origin is None else np.array(root.inertial.origin, dtype=float)
    origin[0, 3] += float(shift_m)
    root.inertial.origin = origin
    return _write(robot)


def with_payload_x(urdf_text: str, payload_link: str, x_m: float) -> str:
    """Put a payload (a link on a fixed joint to the chassis) at x = ``x_m`` [m] in the chassis frame."""
    robot = _robot(urdf_text)
    for joint in robot.joints:
        if joint.child == payload_link and joint.type == "fixed":
            origin = np.eye(4) if joint.origin is None else np.array(joint.origin, dtype=float)
            origin[0, 3] = float(x_m)
            joint.origin = origin
            return _write(robot)
    raise InputError(f"no payload link '{payload_link}' on a fixed joint")
