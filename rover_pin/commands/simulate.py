"""``simulate``: predictive forward dynamics on soft soil, as a typed request (:data:`.specs.SIMULATE`) run by a
plain function below both faces. :func:`prepare` checks the request and builds the rover, soil, surface, drive and
model; :func:`execute` runs it, writes the run file (and its CSV and MATLAB copies) and returns the summary, the JSON
contract of ``simulate --json``. The command line prints it; the service runs it as a job (a process)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .model import load_rover_for


@dataclass
class Simulation:
    """A checked simulate request, ready to run: the model, how long, where to write, and the run's records."""

    request: object
    out: Path
    model: object
    soil: object
    duration_s: float
    terrain_dict: dict
    drive_dict: dict


@dataclass(frozen=True)
class Outcome:
    """What a simulation gave: the summary (the JSON contract), the run, where it was written, and whether the run
    failed part way (partial: what was computed is written and flagged)."""

    summary: dict
    run: object
    out: Path

    @property
    def partial(self) -> bool:
        return bool(self.run.partial)


def prepare(request, load=load_rover_for) -> Simulation:
    """Check ``request`` and build its model (errors: :class:`~rover_pin.errors.RoverPinError`, in the options'
    flag names)."""
    from ..errors import OptionError
    from ..io import check_writable_target
    from ..observative import split_weights
    from ..predictive.dynamics import PredictiveModel
    from ..terrain import make_terrain
    from ..terramechanics import load_soil

    _check_3d(request)
    out = check_writable_target(request.out)
    if request.duration is not None and request.duration <= 0:
        raise OptionError("--duration", request.duration, "must be > 0 [s]")
    if request.drawbar and request.speed_control is None and request.skid_steer is None and request.yaw_rate is None:
        raise OptionError("--drawbar", request.drawbar, "needs --wheel-speed")
    steering = None
    if request.steer_profile is not None:
        from ..predictive.drive import steering_profile_csv

        steering = steering_profile_csv(request.steer_profile)
    rover = load(request, spatial=request.three_d, steer=request.steer, hold_steering=steering is None)
    soil = load_soil(request.soil)
    terrain = _surface(request) if request.three_d else make_terrain(request.slope, request.terrain_profile)
    weights = split_weights(rover, alpha=request.alpha, split=request.split)
    drive, drive_dict, duration = _drive(request, rover, weights)
    terrain_dict = {"name": terrain.name, "slope_deg": getattr(terrain, "slope_deg", None),
                    "profile": request.terrain_profile}
    if request.three_d:
        from ..predictive.dynamics3d import PredictiveModel3D

        terrain_dict.update(heightmap=request.heightmap, heading_deg=request.heading or 0.0,
                            steering_deg={k: math.degrees(v) for k, v in rover.steer_rad.items()},
                            bulldozing=not request.no_bulldozing)
        model = PredictiveModel3D(rover, terrain, soil, drive, model=request.model,
                                  damping_ratio=request.damping_ratio, bulldozing=not request.no_bulldozing,
                                  yaw_deg=request.heading or 0.0, steering=steering, lugs=_lugs(request),
                                  multi_pass=request.multi_pass)
        if steering is not None:
            terrain_dict["steering_profile"] = model.steering.to_dict()
    else:
        model = PredictiveModel(rover, terrain, soil, drive, model=request.model, damping_ratio=request.damping_ratio,
                                lugs=_lugs(request), multi_pass=request.multi_pass)
    terrain_dict["multi_pass"] = {"tracks": [[model.rover.wheels[k].joint for k in track] for track in model.tracks],
                                  "reload_modulus_Pa_m": soil.reload_modulus_Pa_m} if request.multi_pass else None
    terrain_dict["lugs"] = {joint: {"lug_height_m": h, "lug_count": n} for joint, (h, n) in model.lugs.items()}
    return Simulation(request, Path(out), model, soil, duration, terrain_dict, drive_dict)


def execute(simulation: Simulation, progress=None) -> Outcome:
    """Run a prepared simulation (``progress(fraction)`` as it goes), write the run file (and, as the request asks,
    its CSV and MATLAB copies next to it) and summarise it over the request's window."""
    from ..predictive.runfile import save_csv, save_mat, save_run
    from ..predictive.simulate import run_simulation, summarize

    request, model, soil, out = simulation.request, simulation.model, simulation.soil, simulation.out
    run = run_simulation(model, simulation.duration_s, x_m=request.x, rate_hz=request.rate, rtol=request.rtol,
                         progress=progress, soil_dict=soil.to_dict(), terrain_dict=simulation.terrain_dict,
                         drive_dict=simulation.drive_dict, y_m=request.y)
    summary = summarize(run, model, window_s=request.window)
    summary["soil"] = soil.name
    save_run(run, out, summary)
    if request.csv:
        save_csv(run, out.with_suffix(".csv"))
    if request.mat:
        save_mat(run, out.with_suffix(".mat"), summary)
    return Outcome(summary, run, out)


def _drive(request, rover, weights):
    """(drive, its record, the default duration [s]) of the request's drive options."""
    from ..predictive.drive import SpeedDrive, torque_profile_csv, trapezoid

    if request.skid_steer is not None or request.yaw_rate is not None:
        drive, drive_dict = _skid_steer(request, rover)
        return drive, drive_dict, request.duration or 10.0
    if request.speed_control is not None:
        return (SpeedDrive(request.speed_control, request.drawbar),
                {"kind": "speed", "omega_rad_s": request.speed_control, "drawbar_N": request.drawbar},
                request.duration or 10.0)
    if request.profile:
        drive = torque_profile_csv(request.profile, weights, len(rover.wheels))
        return (drive, {"kind": "torque-profile", "file": str(request.profile), "weights": weights.tolist()},
                request.duration or float(drive.times_s[-1]))
    return (trapezoid(weights, request.peak), {"kind": "trapezoid", "peak_Nm": request.peak,
                                               "weights": weights.tolist()}, request.duration or 13.0)


def _lugs(request):
    """{joint or None: (height, count)} of the repeated --lugs (a joint's own entry wins over every wheel's)."""
    entries = request.lugs or []
    out = {}
    for joint, height, count in entries:
        if joint in out:
            from ..errors import OptionError

            raise OptionError("--lugs", joint or f"{height},{count}", "is given twice"
                              + (" for this wheel" if joint else " for every wheel"))
        out[joint] = (height, count)
    return out or None


def _check_3d(request) -> None:
    from ..errors import OptionError
    from .options import shown

    if not request.three_d:
        for name in ("heading", "heightmap", "skid_steer", "yaw_rate", "steer_profile"):
            if getattr(request, name) is not None:
                raise OptionError("--" + name.replace("_", "-"), shown(name, getattr(request, name)), "needs --3d")
        for name, unset in (("steer", {}), ("y", 0.0), ("no_bulldozing", False)):
            if getattr(request, name) != unset:
                raise OptionError("--" + name.replace("_", "-"), shown(name, getattr(request, name)), "needs --3d")
        return
    if request.terrain_profile is not None:
        raise OptionError("--terrain-profile", request.terrain_profile, "is planar-only; with --3d give --heightmap")
    if request.heightmap is not None and request.slope is not None:
        raise OptionError("--slope/--heightmap", None, "give one terrain")
    if request.steer_profile is not None and request.steer:
        raise OptionError("--steer-profile", str(request.steer_profile), "sets the steering angles itself; leave out "
                          "--steer")
    if request.skid_steer is not None and request.yaw_rate is not None:
        raise OptionError("--skid-steer/--yaw-rate", None, "give side speeds or a yaw rate, not both")
    if request.skid_steer is not None and len(request.skid_steer) != 2:
        raise OptionError("--skid-steer", request.skid_steer, "give two speeds LEFT,RIGHT [rad/s]")
    if request.skid_steer is not None and request.speed_control is not None:
        raise OptionError("--skid-steer", request.skid_steer, "sets the wheel speeds itself; leave out --wheel-speed")
    if (request.skid_steer is not None or request.yaw_rate is not None) and request.profile is not None:
        raise OptionError("--skid-steer", request.skid_steer, "is a speed drive; leave out --torque-profile")


def _surface(request):
    from ..terrain import Heightmap, Plane

    if request.heightmap is not None:
        return Heightmap.from_file(request.heightmap)
    return Plane(request.slope or 0.0)


def _skid_steer(request, rover):
    import numpy as np

    from ..predictive.drive import skid_steer

    sides = [1.0 if w.y_in_chassis_m > 0 else -1.0 for w in rover.wheels]
    if request.skid_steer is not None:
        left, right = request.skid_steer
        drive = skid_steer(sides, left, right, drawbar_N=request.drawbar)
        return drive, {"kind": "skid-steer", "left_rad_s": left, "right_rad_s": right, "drawbar_N": request.drawbar}
    lefts = [w for w in rover.wheels if w.y_in_chassis_m > 0]
    rights = [w for w in rover.wheels if w.y_in_chassis_m < 0]
    track = (np.mean([w.y_in_chassis_m for w in lefts]) - np.mean([w.y_in_chassis_m for w in rights])
             if lefts and rights else float("nan"))
    radius = float(np.mean([w.radius_m for w in rover.wheels]))
    drive = skid_steer(sides, omega_rad_s=request.speed_control or 0.0, yaw_rate_rad_s=math.radians(request.yaw_rate),
                       track_m=track, radius_m=radius, drawbar_N=request.drawbar)
    return drive, {"kind": "skid-steer", "yaw_rate_deg_s": request.yaw_rate, "omega_rad_s": request.speed_control or 0.0,
                   "wheel_omegas_rad_s": list(drive.wheel_omegas_rad_s), "drawbar_N": request.drawbar}
