"""Steady turning of steered rovers: kinematically consistent steering angles, and the reactions in the turn.

**Steering.** In a steady turn of path curvature K [1/m] (> 0 turning left) every wheel rolls about one
instantaneous centre of rotation (ICR) at (x_c, 1/K) in the chassis frame. A wheel at (x_i, y_i) rolls along
(cos d, sin d), perpendicular to its radius (x_i - x_c, y_i - 1/K), so tan d_i = (x_i - x_c) / (1/K - y_i). The
unsteered wheels fix x_c: they must share one axle line (x_c is its x); with none, x_c is the chassis origin's x.
Unsteered wheels on several axles cannot all roll about one centre (a skid-steer rover): refused, with the reason.
The wheel centres at zero steering are used (a steering axis through the wheel centre, the usual layout).

**Reactions.** At forward speed V the chassis turns at yaw rate V K; the drift terms of the rolling constraints
(:mod:`rover_pin.contact`) then carry the centripetal accelerations, so the lateral reactions sum to the
centripetal force M V^2 K (toward the centre) and the normal loads shift to the outer wheels. The result is compared
with the same rover at rest: ``load_transfer_N`` = normal in the turn - normal at rest.
"""

from __future__ import annotations

import math

from .errors import OptionError, SpecificationError


def steering_for_curvature(rover, curvature_per_m: float) -> dict:
    """{steering joint: angle [rad]} that puts every wheel on one ICR (``rover`` loaded with zero steering)."""
    if not math.isfinite(curvature_per_m) or curvature_per_m == 0.0:
        raise OptionError("curvature_per_m", curvature_per_m, "a turn needs a finite, nonzero curvature [1/m]")
    if not rover.steering_joints:
        raise OptionError("curvature_per_m", curvature_per_m, f"{rover.name} has no steering joints; a steady turn "
                          "needs steered wheels (a skid-steer rover cannot turn without slipping)")
    description = rover.description
    children = {}
    for joint in description.joints:
        children.setdefault(joint.parent, []).append(joint)

    def wheels_below(name):
        joint = description.joint(name)
        found = [name] if any(w.joint == name for w in rover.wheels) else []
        return found + [w for child in children.get(joint.child, []) for w in wheels_below(child.name)]

    steered = {name: wheels_below(name) for name in rover.steering_joints}
    steered_wheels = {w for names in steered.values() for w in names}
    fixed = [w for w in rover.wheels if w.joint not in steered_wheels]
    axle_x = sorted({round(w.x_in_chassis_m, 9) for w in fixed})
    if len(axle_x) > 1:
        raise SpecificationError(math.inf, f"the unsteered wheels sit on {len(axle_x)} axles (x = "
                                 f"{', '.join(f'{x:.3f}' for x in axle_x)} m), so they cannot all roll about one "
                                 "centre: a skid-steer rover turns only by slipping, which the rolling model excludes")
    x_c, radius = (axle_x[0] if axle_x else 0.0), 1.0 / curvature_per_m
    angles = {}
    for name, wheels in steered.items():
        wheel = rover.wheel(wheels[0])
        delta = math.atan2(wheel.x_in_chassis_m - x_c, radius - wheel.y_in_chassis_m)
        delta = (delta + math.pi / 2) % math.pi - math.pi / 2  # the rolling direction, forward or backward
        angles[name] = float(delta * rover.steering_axis_signs[name])  # a joint about -z turns the other way
    return angles


def steady_turn(rover_path, curvature_per_m: float, speed_m_s: float, terrain=None, load_options=None,
                **problem) -> dict:
    """The reactions of a steady turn, beside the rover at rest with the same steering (the JSON contract)."""
    from .model import load_rover
    from .observative import ObservativeProblem

    options = dict(load_options or {})
    plain = load_rover(rover_path, spatial=True, **options)
    angles = steering_for_curvature(plain, curvature_per_m)
    rover = load_rover(rover_path, spatial=True, steer=angles, **options)
    if not (math.isfinite(speed_m_s) and speed_m_s != 0.0):
        raise OptionError("speed_m_s", speed_m_s, "a turn needs a nonzero forward speed [m/s]")
    moving = ObservativeProblem(rover, terrain, speed_m_s=speed_m_s, **problem).solve(accel_m_s2=0.0)
    resting = ObservativeProblem(rover, terrain, **problem).solve(accel_m_s2=0.0)
    out = moving.to_dict()
    out["turn"] = {"curvature_per_m": curvature_per_m, "radius_m": 1.0 / curvature_per_m, "speed_m_s": speed_m_s,
                   "yaw_rate_rad_s": speed_m_s * curvature_per_m,
                   "centripetal_accel_m_s2": speed_m_s**2 * curvature_per_m,
                   "steering_deg": {k: math.degrees(v) for k, v in angles.items()}}
    for entry, turning, rest in zip(out["wheels"], moving.wheels, resting.wheels):
        entry["load_transfer_N"] = turning.normal_N - rest.normal_N
        entry["lateral_at_rest_N"] = rest.lateral_N
    return out
