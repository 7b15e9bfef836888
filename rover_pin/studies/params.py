"""Parameter edits of a rover, applied to its URDF with yourdfpy (never hand-edited copies).

Each function takes URDF text and returns new URDF text; rover-pin then loads it as usual, so every edit goes through
the same validation as a user's file.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model import rover_from_urdf_bytes
from ..urdf_build import read_robot as _robot
from ..urdf_build import with_chassis_com_shift  # noqa: F401  (the studies' edits, here beside the others)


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
