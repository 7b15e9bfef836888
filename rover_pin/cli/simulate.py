"""``rover-pin simulate``: predictive forward dynamics on soft soil."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, load_rover_from_args,  # noqa: F401
                      report_progress)


class _Progress:
    """A progress bar on stderr, shown only on a terminal (stdout and stderr) and not with --json."""

    def __init__(self, label: str, quiet: bool = False):
        self.label = label
        self.enabled = sys.stderr.isatty() and sys.stdout.isatty() and not quiet

    def __call__(self, fraction: float):
        report_progress(fraction)
        if self.enabled:
            bar = "#" * int(30 * fraction)
            print(f"\r{self.label} [{bar:<30s}] {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)

    def close(self):
        if self.enabled:
            print(file=sys.stderr)


def _lugs(args):
    """{joint or None: (height, count)} of the repeated --lugs (a joint's own entry wins over every wheel's)."""
    entries = getattr(args, "lugs", None) or []
    out = {}
    for joint, height, count in entries:
        if joint in out:
            from ..errors import OptionError

            raise OptionError("--lugs", joint or f"{height},{count}", "is given twice"
                              + (" for this wheel" if joint else " for every wheel"))
        out[joint] = (height, count)
    return out or None


def _cmd_simulate(args) -> int:
    from ..errors import OptionError
    from ..io import check_writable_target, dumps
    from ..observative import split_weights
    from ..predictive.drive import SpeedDrive, torque_profile_csv, trapezoid
    from ..predictive.dynamics import PredictiveModel
    from ..predictive.runfile import save_csv, save_mat, save_run
    from ..predictive.simulate import run_simulation, summarize
    from ..terrain import make_terrain
    from ..terramechanics import load_soil

    _check_3d(args)
    out = check_writable_target(args.out)
    if args.duration is not None and args.duration <= 0:
        raise OptionError("--duration", args.duration, "must be > 0 [s]")
    if args.drawbar and args.speed_control is None and args.skid_steer is None and args.yaw_rate is None:
        raise OptionError("--drawbar", args.drawbar, "needs --wheel-speed")
    steering = None
    if args.steer_profile is not None:
        from ..predictive.drive import steering_profile_csv

        steering = steering_profile_csv(args.steer_profile)
    rover = load_rover_from_args(args, spatial=args.three_d, steer=args.steer, hold_steering=steering is None)
    soil = load_soil(args.soil)
    terrain = _surface(args) if args.three_d else make_terrain(args.slope, args.terrain_profile)
    weights = split_weights(rover, alpha=args.alpha, split=args.split)
    if args.skid_steer is not None or args.yaw_rate is not None:
        drive, drive_dict = _skid_steer(args, rover)
        duration = args.duration or 10.0
    elif args.speed_control is not None:
        drive = SpeedDrive(args.speed_control, args.drawbar)
        drive_dict = {"kind": "speed", "omega_rad_s": args.speed_control, "drawbar_N": args.drawbar}
        duration = args.duration or 10.0
    elif args.profile:
        drive = torque_profile_csv(args.profile, weights, len(rover.wheels))
        drive_dict = {"kind": "torque-profile", "file": str(args.profile), "weights": weights.tolist()}
        duration = args.duration or float(drive.times_s[-1])
    else:
        drive = trapezoid(weights, args.peak)
        drive_dict = {"kind": "trapezoid", "peak_Nm": args.peak, "weights": weights.tolist()}
        duration = args.duration or 13.0
    terrain_dict = {"name": terrain.name, "slope_deg": getattr(terrain, "slope_deg", None),
                    "profile": args.terrain_profile}
    if args.three_d:
        from ..predictive.dynamics3d import PredictiveModel3D

        terrain_dict.update(heightmap=args.heightmap, heading_deg=args.heading or 0.0,
                            steering_deg={k: math.degrees(v) for k, v in rover.steer_rad.items()},
                            bulldozing=not args.no_bulldozing)
        model = PredictiveModel3D(rover, terrain, soil, drive, model=args.model, damping_ratio=args.damping_ratio,
                                  bulldozing=not args.no_bulldozing, yaw_deg=args.heading or 0.0, steering=steering,
                                  lugs=_lugs(args), multi_pass=args.multi_pass)
        if steering is not None:
            terrain_dict["steering_profile"] = model.steering.to_dict()
    else:
        model = PredictiveModel(rover, terrain, soil, drive, model=args.model, damping_ratio=args.damping_ratio,
                                lugs=_lugs(args), multi_pass=args.multi_pass)
    terrain_dict["multi_pass"] = {"tracks": [[model.rover.wheels[k].joint for k in track] for track in model.tracks],
                                  "reload_modulus_Pa_m": soil.reload_modulus_Pa_m} if args.multi_pass else None
    terrain_dict["lugs"] = {joint: {"lug_height_m": h, "lug_count": n} for joint, (h, n) in model.lugs.items()}
    progress = _Progress(f"simulating {duration:g} s", quiet=args.json)
    run = run_simulation(model, duration, x_m=args.x, rate_hz=args.rate, rtol=args.rtol, progress=progress,
                         soil_dict=soil.to_dict(), terrain_dict=terrain_dict, drive_dict=drive_dict, y_m=args.y)
    progress.close()
    summary = summarize(run, model, window_s=args.window)
    summary["soil"] = soil.name
    save_run(run, out, summary)
    if args.csv:
        save_csv(run, Path(out).with_suffix(".csv"))
    if args.mat:
        save_mat(run, Path(out).with_suffix(".mat"), summary)
    if args.json:
        print(dumps(summary))
    else:
        print(_simulation_report(summary, out))
    if run.partial:
        print(f"rover-pin simulate: error: {run.failure}; the partial run is in {out}", file=sys.stderr)
        return EXIT_SIMULATION
    return 0


def _check_3d(args) -> None:
    from ..errors import OptionError

    if not args.three_d:
        for name in ("heading", "heightmap", "skid_steer", "yaw_rate", "steer_profile"):
            if getattr(args, name) is not None:
                raise OptionError("--" + name.replace("_", "-"), str(getattr(args, name)), "needs --3d")
        for name, unset in (("steer", {}), ("y", 0.0), ("no_bulldozing", False)):
            if getattr(args, name) != unset:
                raise OptionError("--" + name.replace("_", "-"), str(getattr(args, name)), "needs --3d")
        return
    if args.terrain_profile is not None:
        raise OptionError("--terrain-profile", args.terrain_profile, "is planar-only; with --3d give --heightmap")
    if args.heightmap is not None and args.slope is not None:
        raise OptionError("--slope/--heightmap", None, "give one terrain")
    if args.steer_profile is not None and args.steer:
        raise OptionError("--steer-profile", str(args.steer_profile), "sets the steering angles itself; leave out "
                          "--steer")
    if args.skid_steer is not None and args.yaw_rate is not None:
        raise OptionError("--skid-steer/--yaw-rate", None, "give side speeds or a yaw rate, not both")
    if args.skid_steer is not None and len(args.skid_steer) != 2:
        raise OptionError("--skid-steer", args.skid_steer, "give two speeds LEFT,RIGHT [rad/s]")
    if args.skid_steer is not None and args.speed_control is not None:
        raise OptionError("--skid-steer", args.skid_steer, "sets the wheel speeds itself; leave out --wheel-speed")
    if (args.skid_steer is not None or args.yaw_rate is not None) and args.profile is not None:
        raise OptionError("--skid-steer", args.skid_steer, "is a speed drive; leave out --torque-profile")


def _surface(args):
    from ..terrain import Heightmap, Plane

    if args.heightmap is not None:
        return Heightmap.from_file(args.heightmap)
    return Plane(args.slope or 0.0)


def _skid_steer(args, rover):
    import numpy as np

    from ..predictive.drive import skid_steer

    sides = [1.0 if w.y_in_chassis_m > 0 else -1.0 for w in rover.wheels]
    if args.skid_steer is not None:
        left, right = args.skid_steer
        drive = skid_steer(sides, left, right, drawbar_N=args.drawbar)
        return drive, {"kind": "skid-steer", "left_rad_s": left, "right_rad_s": right, "drawbar_N": args.drawbar}
    lefts = [w for w in rover.wheels if w.y_in_chassis_m > 0]
    rights = [w for w in rover.wheels if w.y_in_chassis_m < 0]
    track = (np.mean([w.y_in_chassis_m for w in lefts]) - np.mean([w.y_in_chassis_m for w in rights])
             if lefts and rights else float("nan"))
    radius = float(np.mean([w.radius_m for w in rover.wheels]))
    drive = skid_steer(sides, omega_rad_s=args.speed_control or 0.0, yaw_rate_rad_s=math.radians(args.yaw_rate),
                       track_m=track, radius_m=radius, drawbar_N=args.drawbar)
    return drive, {"kind": "skid-steer", "yaw_rate_deg_s": args.yaw_rate, "omega_rad_s": args.speed_control or 0.0,
                   "wheel_omegas_rad_s": list(drive.wheel_omegas_rad_s), "drawbar_N": args.drawbar}


def _simulation_report(summary: dict, out) -> str:
    head = (f"{summary['rover']} on {summary['soil']} ({summary['model']}): {summary['sim_duration_s']:.2f} s "
            f"simulated in {summary['integration_wall_s']:.2f} s")
    if summary.get("realtime_factor"):
        head += f" ({summary['realtime_factor']:.0f}x real time)"
    lines = [head]
    if summary.get("window_s"):
        t0, t1 = summary["window_s"]
        lines.append(f"window {t0:.2f}-{t1:.2f} s: mean acceleration {_fmt(summary['accel_mean_m_s2'], 4)} m/s^2, "
                     f"mean speed {_fmt(summary['speed_mean_m_s'], 4)} m/s\n")
        observative = {o["joint"]: o for o in summary.get("observative", [])}
        rows = [[w["joint"], _fmt(w["tangential_mean_N"], 2), _fmt(w["normal_mean_N"], 2), _fmt(w["slip_mean"]),
                 _fmt(w["sinkage_mean_m"] * 1e3, 2), _fmt(observative.get(w["joint"], {}).get("tangential_N"), 2),
                 _fmt(observative.get(w["joint"], {}).get("normal_N"), 2)] for w in summary["wheels"]]
        rows.append(["sum", _fmt(summary["predictive_tangential_sum_N"], 2), "", "", "",
                     _fmt(summary.get("observative_tangential_sum_N"), 2), ""])
        lines.append(_table(["wheel", "Ft - Rc [N]", "Fn [N]", "slip", "sinkage [mm]", "observative t [N]",
                             "observative n [N]"], rows))
        if summary.get("drawbar_load_N"):
            lines.append(f"both carry the drawbar load of {summary['drawbar_load_N']:g} N at the chassis origin")
        if any(w.get("rut_depth_mean_m") for w in summary["wheels"]):  # multi-pass: the followers' ruts
            lines.append("multi-pass, in the window: " + "; ".join(
                f"{w['joint']} in a rut {w['rut_depth_mean_m'] * 1e3:.1f} mm deep (R_c "
                f"{w['compaction_resistance_mean_N']:.1f} N)" for w in summary["wheels"] if w["rut_depth_mean_m"]))
    if "lateral_drift_m" in summary:
        lines.append(_spatial_report(summary))
    for warning in summary.get("warnings", []):
        lines.append(f"warning ({warning['code']}): {warning['message']}")
    lines.append(f"\nrun file: {out}")
    return "\n".join(lines)


def _spatial_report(summary: dict) -> str:
    per_m = summary.get("drift_per_m")
    lines = [f"\n3-D: lateral drift {summary['lateral_drift_m']:+.4f} m over {summary['travel_m']:.3f} m travelled "
             f"(> 0 toward the initial left; {_fmt(per_m, 4)} m per m in the window), yaw change "
             f"{summary['yaw_change_deg']:+.2f} deg (> 0 counter-clockwise from above)\n"]
    observative = {o["joint"]: o for o in summary.get("observative", [])}
    rows = [[w["joint"], _fmt(w["lateral_mean_N"], 2), _fmt(w["slip_angle_mean_deg"], 3),
             _fmt(observative.get(w["joint"], {}).get("lateral_N"), 2)] for w in summary["wheels"]]
    rows.append(["sum", _fmt(summary.get("predictive_lateral_sum_N"), 2), "",
                 _fmt(summary.get("observative_lateral_sum_N"), 2)])
    lines.append(_table(["wheel", "lateral Fy [N]", "slip angle [deg]", "observative lateral [N]"], rows))
    return "\n".join(lines)
