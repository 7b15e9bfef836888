"""Joint roles as published: which joints an actuator holds, from the URDF's ``<transmission>`` (ROS 1) and
``<ros2_control>`` blocks, and the user's ``hold`` and ``free`` patterns.

A joint named in a transmission or a ros2_control block is driven: a walking, deployment or mast joint, a servoed
suspension. At rest an actuator holds it, so rover-pin holds it at its neutral angle (or the angle a ``hold``
pattern gives), like a steering joint, instead of taking it as a free rocker. Wheels keep their role (their
transmission drives them). ``free`` patterns make held joints passive again.

Wheels are driven unless something says they are not (:func:`undriven_wheels`): a ``free`` pattern that names a
wheel lets it roll free, and where the URDF's actuator blocks name some wheels, the wheels they do not name (nor
couple by ``<mimic>`` to a named one) have no actuator: a trailer's or a caster's wheel. An undriven wheel has no
drive and no brake: its torque about its axis is zero in every analysis.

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


def held_joints(description, actuated: dict, hold=(), free=(), unmatched=None, freed=None) -> dict:
    """{joint: {"reason", "angle_deg"}}: the joints held at rest. ``hold``: PATTERN[=DEG] strings or (pattern,
    deg) pairs; ``free``: patterns of held joints to make passive (or of wheels to let roll free: collect the
    patterns that match no held joint in the list ``unmatched``, and the held joints ``free`` releases in the set
    ``freed``, and give both to :func:`undriven_wheels`).

    Raises:
        OptionError: A pattern that matches no moving joint, or (``unmatched`` None) a ``free`` pattern that matches
            no held joint.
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
        if not matched and unmatched is not None:
            unmatched.append(pattern)
            continue
        if not matched:
            raise OptionError("free_joints", pattern, f"matches no held joint; the held joints are "
                              f"{_names(sorted(held)) if held else 'none'}")
        for name in matched:
            del held[name]
            if freed is not None:
                freed.add(name)
    return held


def undriven_wheels(description, wheels, actuated: dict, freed=(), unmatched=(), held=()) -> dict:
    """{wheel joint: why it rolls free}: the wheels with no drive (module docstring), front to rear as ``wheels``.

    Args:
        description: The parsed URDF (for the ``<mimic>`` elements).
        wheels: The wheel joint names.
        actuated: :func:`actuated_joints` of the URDF.
        freed: The joints ``free`` patterns released (:func:`held_joints`): a wheel among them (its transmission
            released) rolls free.
        unmatched: The ``free`` patterns that matched no held joint (:func:`held_joints`): each must match a wheel,
            which then rolls free.
        held: The held joints' names (for the message).

    Raises:
        OptionError: A ``free`` pattern that matches neither a held joint nor a wheel.
    """
    wheels = list(wheels)
    for pattern in unmatched or ():
        if not fnmatch.filter(wheels, pattern):
            raise OptionError("free_joints", pattern, f"matches no held joint and no wheel; the held joints are "
                              f"{_names(held)}, the wheels {_names(wheels)}")
    out = {}
    named = [w for w in wheels if w in actuated]
    if named:
        mimic = {j.name: j.mimic.joint for j in description.joints if getattr(j, "mimic", None) is not None}
        for w in wheels:
            linked = {w, mimic.get(w)} | {f for f, leader in mimic.items() if leader == w}
            if not linked & set(named):
                out[w] = ("no actuator: the URDF's transmissions drive " + _names(named) + " but not this wheel")
    for pattern in unmatched or ():
        for w in fnmatch.filter(wheels, pattern):
            out[w] = f"free ({pattern}): no drive and no brake"
    for w in wheels:
        if w in freed:
            out[w] = "free: its transmission released, no drive and no brake"
    return {w: out[w] for w in wheels if w in out}


def _names(names) -> str:
    names = list(names)
    return ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "") if names else "none"
