"""``analyze``: the observative reactions and indicators of a rover, planar (the paper's model) or 3-D.

:func:`analyze` returns the JSON contract; :func:`run` also hands back the objects the command line's table is
drawn from. Both faces call them: the command line with the rover it reads from the URDF, the service with the one
it has already built from its store (``load``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import STANDING_HINT, OptionError
from .messages import cli_terms
from .model import load_rover_for, model_notes
from .options import shown

THREE_D_ONLY = ("heading", "y", "yaw", "heightmap", "steer", "stiffness", "curvature", "mu", "soil")
PLANAR_ONLY = ("indicators",)


@dataclass(frozen=True)
class Analysis:
    """What ``analyze`` found: ``payload`` is the JSON contract; ``kind`` is "planar", "3d" or "turn"; the planar
    result, its indicators and the terrain's name are kept for the table."""

    payload: dict
    kind: str
    rover: object
    result: object = None
    indicators: dict | None = None
    terrain_name: str | None = None


def check_3d_options(request) -> None:
    """Refuse 3-D options without --3d and planar-only ones with it.

    Raises:
        OptionError: An option given where it has no meaning.
    """
    if not request.three_d:
        given = [name for name in THREE_D_ONLY if getattr(request, name, None) not in (None, {}, 0.0)]
        if given:
            raise OptionError(f"--{given[0]}", shown(given[0], getattr(request, given[0])), "needs --3d")
        return
    given = [name for name in PLANAR_ONLY if getattr(request, name, None) not in (None, False)]
    if given:
        raise OptionError("--indicators", True, "is planar-only (the paper's indicator set; with --3d the 3-D "
                          "indicators are always listed)")
    if request.heading is not None and request.yaw is not None:
        raise OptionError("--heading/--yaw", (request.heading, request.yaw), "give one of them, not both")


def surface_of(request):
    """The 3-D surface a request names: --heightmap, an extruded --terrain-profile, or the plane of --slope."""
    from ..terrain import Extruded, Heightmap, Plane, Profile

    chosen = [name for name in ("slope", "profile", "heightmap") if getattr(request, name, None) is not None]
    if len(chosen) > 1:
        raise OptionError(f"--{chosen[0]}/--{chosen[1]}", None, "give one terrain")
    if request.heightmap is not None:
        from pathlib import Path

        if Path(request.heightmap).suffix.lower() in (".npz", ".csv", ".txt"):
            return Heightmap.from_file(request.heightmap)
        from ..maps import read_dem

        return read_dem(request.heightmap).heightmap  # a GeoTIFF, PDS or other raster (the dem extra)
    if request.profile is not None:
        return Extruded(Profile.from_csv(request.profile))
    return Plane(request.slope or 0.0)


def heading_of(request) -> float:
    """The chassis heading [deg] of --heading or --yaw (default 0)."""
    return request.heading if request.heading is not None else (request.yaw or 0.0)


def run(request, load=load_rover_for) -> Analysis:
    """The analysis a request asks for; ``load(request, spatial=..., steer=...)`` gives the rover."""
    check_3d_options(request)
    if request.drawbar_height is not None and request.drawbar is None:
        raise OptionError("--drawbar-height", request.drawbar_height, "needs --drawbar N")
    if request.three_d:
        return _spatial(request, load)
    return _planar(request, load)


def analyze(request, load=load_rover_for) -> dict:
    """The ``analyze --json`` contract of a request."""
    return run(request, load).payload


def _planar(request, load) -> Analysis:
    from ..contact import settle
    from ..indicators import indicators
    from ..loads import drawbar_force
    from ..observative import ObservativeProblem, split_weights
    from ..terrain import make_terrain

    rover = load(request)
    terrain = make_terrain(request.slope, request.profile)
    loads, q = [], None
    if request.drawbar is not None:
        q = settle(rover, terrain, request.x)
        loads.append(drawbar_force(rover, request.drawbar, request.drawbar_height, q, terrain))
    problem = ObservativeProblem(rover, terrain, speed_m_s=request.speed, x_m=request.x, q=q,
                                 couplings=not request.ignore_mimic, external_forces=loads)
    refuse_moving(request, problem)
    weights = split_weights(rover, alpha=request.alpha, split=request.split)
    result = problem.solve(accel_m_s2=request.accel, torque_Nm=request.torque, weights=weights)
    ind = indicators(problem, result, full=request.indicators)
    payload = result.to_dict()
    payload["indicators"] = ind
    payload["terrain"] = terrain.name
    payload["total_mass_kg"] = rover.total_mass_kg
    payload["urdf_sha256"] = rover.digest
    payload["passive_joint_accelerations_rad_s2"] = result.passive_joint_accelerations(rover)
    payload["warnings"] = [{"code": w["code"], "message": cli_terms(w["message"])} for w in payload["warnings"]]
    payload["forward_axis"] = rover.forward_axis
    payload["notes"] = model_notes(rover)
    payload["joint_roles"] = rover.joint_roles
    for wheel, entry in zip(rover.wheels, payload["wheels"]):
        entry["size_source"] = wheel.size_source
    _add_traction(payload, problem, result, request)
    return Analysis(payload, "planar", rover, result, ind, terrain.name)


def _add_traction(payload: dict, problem, result, request) -> None:
    """The best torques' friction (:func:`rover_pin.traction.traction_fields`) into an analyze contract.

    Raises:
        SplitCannotHoldError: The rover's own split lifts wheels of a rest pose the best torques hold, and its
            mechanism then moves (unless the request allows a moving mechanism: then a warning says so).
    """
    from ..errors import SplitCannotHoldError
    from ..traction import traction_fields

    top, wheels = traction_fields(problem, result)
    payload.update(top)
    for entry, extra in zip(payload["wheels"], wheels):
        entry.update(extra)
    moving = {w["code"] for w in payload["warnings"]} & {"not-held", "pitch-not-held", "passive-joint-moves"}
    if moving and top["min_required_friction"] is not None and not getattr(request, "allow_moving", False):
        lifted = [w.joint for w, rests in zip(result.wheels, problem.settled_stance) if rests and not w.in_contact]
        raise SplitCannotHoldError(problem.unheld_joints(), lifted, top["min_required_friction"],
                                   "allow_moving=True reports the split's first-instant reactions instead")
    if moving and top["min_required_friction"] is not None:  # the split's answer, not the rover's
        payload["warnings"].append({"code": "split-cannot-hold", "message": (
            "the rover's own torque split cannot hold this rest pose (the first-instant reactions above are the "
            "split's); under the best wheel torques it stands on the wheels it rests on, needing a friction of "
            f"{top['min_required_friction']:.3g} (min_required_friction)")})


def _spatial(request, load) -> Analysis:
    from ..indicators import indicators_3d
    from ..loads import drawbar_force
    from ..observative import split_weights
    from ..observative import ObservativeProblem

    if request.curvature is not None and request.com_shift:
        raise OptionError("--com-shift", request.com_shift, "is not available with --curvature yet")
    if request.curvature is not None and getattr(request, "mu", None) is not None:
        raise OptionError("--mu", request.mu, "is not available with --curvature yet")
    rover = load(request, spatial=True, steer=request.steer)
    surface = surface_of(request)
    heading = heading_of(request)
    if request.curvature is not None:
        return _turn(request, rover, surface, heading)
    surface = surface.local_frame()  # solved in the surface's local frame, reported in the world frame
    origin = surface.origin_m
    pose = dict(x_m=request.x - origin[0], y_m=request.y - origin[1], yaw_deg=heading, speed_m_s=request.speed,
                stiffness=request.stiffness, couplings=not request.ignore_mimic)
    loads, rest = [], {}
    if request.drawbar is not None:
        if request.drawbar_height is not None:  # the point is placed on the rest pose, which the load leaves as is
            at_rest = ObservativeProblem(rover, surface, **pose)
            rest = dict(q=at_rest.kin.q, stance=at_rest.settled_stance)
        loads.append(drawbar_force(rover, request.drawbar, request.drawbar_height, rest.get("q"), surface))
    problem = ObservativeProblem(rover, surface, external_forces=loads, **rest, **pose)
    refuse_moving(request, problem)

    def solve(problem):
        return problem.solve(accel_m_s2=request.accel, torque_Nm=request.torque,
                             weights=split_weights(rover, alpha=request.alpha, split=request.split),
                             mu=getattr(request, "mu", None))

    compliance = None
    if getattr(request, "soil", None) is not None:
        if request.stiffness is not None:
            raise OptionError("--soil", request.soil, "sets the contact stiffness itself; give --soil or --stiffness")
        problem, result, compliance = soil_compliance(rover, surface, problem, solve, request.soil,
                                                      external_forces=loads, **pose)
    else:
        result = solve(problem)
    payload = _in_world(result.to_dict(), origin)
    if compliance is not None:
        payload["soil_compliance"] = compliance
        payload["resolution"] = compliance["resolution"]
        for wheel, z in zip(payload["wheels"], compliance["static_sinkage_m"]):
            wheel["static_sinkage_m"] = z
    payload["indicators"] = indicators_3d(result, rover)
    _add_traction(payload, problem, result, request)
    payload["external_forces"] = [force.to_dict() for force in loads]
    payload["urdf_sha256"] = rover.digest
    payload["forward_axis"] = rover.forward_axis
    payload["steering_deg"] = {k: math.degrees(v) for k, v in rover.steer_rad.items()}
    payload["notes"] = model_notes(rover)
    payload["joint_roles"] = rover.joint_roles
    payload["warnings"] = [{"code": w["code"], "message": cli_terms(w["message"])} for w in payload["warnings"]]
    return Analysis(payload, "3d", rover, result)


MOVING_HINT = STANDING_HINT + "; allow_moving=True reports the first instant of the motion instead"


def refuse_moving(request, problem) -> None:
    """Refuse a rover whose mechanism can move (MechanismError naming the joints the wheels do not hold), unless
    the request allows it: its reactions would be those of a motion's first instant, not of a standing rover."""
    from ..errors import MechanismError

    free = problem.unheld_joints()
    if free and not getattr(request, "allow_moving", False):
        raise MechanismError(free, MOVING_HINT)


SOIL_RESOLUTION = ("soil compliance: among the reactions the rigid model allows, the minimum of sum_i |lambda_i|^2 / "
                   "k_i with k_i each wheel's secant pressure-sinkage stiffness N_i / z_i on the soil (the static "
                   "sinkage z_i under its normal load N_i, the predictive model's relation), found by fixed-point "
                   "iteration: at the fixed point the wheels' sinkages are those of a rigid rover pressed into the "
                   "soil (a flat rectangle of wheels: z_FL - z_FR - z_RL + z_RR = 0); the tangential components are "
                   "weighted alike, an approximation")


def soil_compliance(rover, surface, problem, solve, soil_name, tolerance: float = 1e-10, iterations: int = 60,
                    **pose):
    """(problem, result, report): the reactions resolved by the wheels' static pressure-sinkage stiffness on a
    soil instead of equal stiffness (:data:`SOIL_RESOLUTION`). The rest pose and stance stay ``problem``'s (the
    rigid model's; the sinkages are small against the wheels); ``solve(problem)`` solves one problem.

    Raises:
        OptionError: A wheel without a width (the pressure-sinkage relation needs it).
        SimulationError: The iteration does not settle.
    """
    import numpy as np

    from ..errors import SimulationError
    from ..observative import ObservativeProblem
    from ..terramechanics import load_soil
    from ..terramechanics.problems import static_sinkage

    soil = load_soil(soil_name)
    missing = [w.joint for w in rover.wheels if not np.isfinite(w.width_m) or w.width_m <= 0]
    if missing:
        raise OptionError("--soil", soil_name, f"needs every wheel's width; {', '.join(missing)} have none "
                          "(wheels={JOINT: (RADIUS_M, WIDTH_M)})")
    q, stance = problem.kin.q, problem.settled_stance
    stiffness, count = np.ones(len(rover.wheels)), 0
    while True:
        count += 1
        result = solve(problem)
        sinkage = [None] * len(rover.wheels)
        secant = np.ones(len(rover.wheels))
        for i, (wheel, reaction) in enumerate(zip(rover.wheels, result.wheels)):
            if reaction.in_contact and reaction.normal_N > 0:
                sinkage[i] = static_sinkage(soil, wheel.radius_m, wheel.width_m, reaction.normal_N)
                secant[i] = reaction.normal_N / sinkage[i]
        carrying = np.array([z is not None for z in sinkage])
        secant = secant / (secant[carrying].mean() if carrying.any() else 1.0)
        secant[~carrying] = 1.0
        change = float(np.max(np.abs(secant / stiffness - 1.0)))
        stiffness = secant
        if change <= tolerance:
            break
        if count >= iterations:
            raise SimulationError(f"the soil-compliance iteration on {soil.name} did not settle in {iterations} "
                                  f"iterations (last change {change:.2g}); use equal stiffness (no soil)")
        problem = ObservativeProblem(rover, surface, q=q, stance=stance, **{**pose, "stiffness": stiffness})
    return problem, result, {"soil": soil.name, "iterations": count, "resolution": SOIL_RESOLUTION,
                             "static_sinkage_m": sinkage, "relative_stiffness": stiffness.tolist(),
                             "note": "the bridge between the observative model (the reactions the ground must "
                                     "supply) and the predictive one (the soil that supplies them)"}


def _in_world(payload: dict, origin) -> dict:
    """The 3-D payload's positions moved from the local frame whose origin is ``origin`` [m] to the world frame."""
    import numpy as np

    if not np.any(origin):
        return payload
    payload["com_in_world_m"] = [float(v) for v in np.asarray(payload["com_in_world_m"]) + origin]
    for wheel in payload["wheels"]:
        wheel["x_m"] = float(wheel["x_m"] + origin[0])
        wheel["contact_point_in_world_m"] = [float(v) for v in np.asarray(wheel["contact_point_in_world_m"]) + origin]
    for axle in payload["axles"]:
        axle["x_m"] = float(axle["x_m"] + origin[0])
    return payload


def _turn(request, rover, surface, heading) -> Analysis:
    from ..turning import steady_turn
    from .model import model_options

    if request.steer:
        raise OptionError("--steer", request.steer, "--curvature sets the steering angles itself; give one of them")
    options = model_options(request)
    for key in ("spatial", "steer", "hold_steering"):
        options.pop(key)
    payload = steady_turn(request.urdf, request.curvature, request.speed, surface, options, x_m=request.x,
                          y_m=request.y, yaw_deg=heading, stiffness=request.stiffness,
                          couplings=not request.ignore_mimic)
    return Analysis(payload, "turn", rover)
