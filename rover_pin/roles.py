"""Joint roles as published: which joints an actuator holds, from the URDF's ``<transmission>`` (ROS 1) and
``<ros2_control>`` blocks, and the user's ``hold`` and ``free`` patterns.

A joint named in a transmission or a ros2_control block is driven: a walking, deployment or mast joint, a servoed
suspension. At rest an actuator holds it, so rover-pin holds it at its neutral angle (or the angle a ``hold``
pattern gives), like a steering joint, instead of taking it as a free rocker. Wheels keep their role (their
transmission drives them). ``free`` patterns make held joints passive again.

Roles (:attr:`rover_pin.model.Rover.joint_roles`): "wheels", "steering", "held", "passive" and "coupled", each
entry ``{"joint", "reason"}``; a held one has its ``angle_deg`` too.
"""

from __future__ import annotations

import fnmatch
import math

from .errors import OptionError

MOVING_TYPES = ("revolute", "continuous", "prismatic")


def actuated_joints(data: bytes, source) -> dict:
    """{joint name: "transmission" | "ros2_control"}: the joints the URDF's actuator blocks name."""
    from .urdf import parse_safe_xml

    root = parse_safe_xml(data, source)
    out = {}
    for block, reason in (("transmission", "transmission"), ("ros2_control", "ros2_control")):
        for element in root.iter(block):
            for joint in element.iter("joint"):
                name = joint.get("name")
                if name:
                    out.setdefault(name, reason)
    return out


def parse_hold(text: str) -> tuple[str, float | None]:
    """``PATTERN[=DEG]`` -> (pattern, angle [deg] or None)."""
    pattern, sep, angle = text.partition("=")
    if not pattern:
        raise OptionError("hold_joints", text, "give PATTERN or PATTERN=DEG, e.g. 'mast_*' or 'deploy_joint=15'")
    if not sep:
        return pattern, None
    try:
        value = float(angle)
    except ValueError:
        raise OptionError("hold_joints", text, f"{angle!r} is not an angle [deg]") from None
    if not math.isfinite(value) or abs(value) > 360.0:
        raise OptionError("hold_joints", text, "the angle must be finite and within ±360 deg")
    return pattern, value


def held_joints(description, actuated: dict, hold=(), free=()) -> dict:
    """{joint: {"reason", "angle_deg"}}: the joints held at rest. ``hold``: PATTERN[=DEG] strings or (pattern,
    deg) pairs; ``free``: patterns of held joints to make passive.

    Raises:
        OptionError: A pattern that matches no moving joint, or a ``free`` pattern that matches no held joint.
    """
    moving = [j.name for j in description.joints if j.type in MOVING_TYPES]
    held = {name: {"reason": reason, "angle_deg": 0.0} for name, reason in actuated.items() if name in moving}
    for item in hold or ():
        pattern, angle = parse_hold(item) if isinstance(item, str) else item
        matched = fnmatch.filter(moving, pattern)
        if not matched:
            raise OptionError("hold_joints", pattern, f"matches no joint; the moving joints are "
                              f"{_names(moving)}")
        for name in matched:
            held[name] = {"reason": "hold", "angle_deg": 0.0 if angle is None else float(angle)}
    for pattern in free or ():
        matched = [name for name in fnmatch.filter(moving, pattern) if name in held]
        if not matched:
            raise OptionError("free_joints", pattern, f"matches no held joint; the held joints are "
                              f"{_names(sorted(held)) if held else 'none'}")
        for name in matched:
            del held[name]
    return held


def _names(names) -> str:
    names = list(names)
    return ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "") if names else "none"
