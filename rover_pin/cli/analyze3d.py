"""``rover-pin analyze --3d`` and ``rover-pin stability``: the 3-D observative analysis on the command line."""

from __future__ import annotations

import argparse
import math

from ._common import (_fmt, _table, cli_terms, finite_float, float_list, load_rover_from_args, model_notes,
                      roles_summary)

THREE_D_ONLY = ("heading", "y", "yaw", "heightmap", "steer", "stiffness", "curvature")
PLANAR_ONLY = ("indicators", "drawbar_height")


def steer_list(text: str) -> dict:
    """argparse type: JOINT=DEG[,JOINT=DEG...] -> {joint: angle [rad]}."""
    out = {}
    for part in text.split(","):
        joint, sep, value = part.partition("=")
        if not sep or not joint:
            raise argparse.ArgumentTypeError(f"{part!r} is not JOINT=DEG, e.g. front_left_steer=12")
        out[joint.strip()] = math.radians(finite_float(value))
    return out


def add_pose_options(group) -> None:
    """--heading, --y, --heightmap and --steer: where the 3-D rover stands (analyze, stability and simulate)."""
    group.add_argument("--heading", type=finite_float, default=None, metavar="DEG",
                       help="yaw of the chassis x axis from world +x about +z [deg]; on --slope, 0 drives straight "
                            "uphill and 90 traverses with the left side downhill (default 0)")
    group.add_argument("--y", type=finite_float, default=0.0, metavar="M", help="chassis origin y [m] (default 0)")
    group.add_argument("--heightmap", metavar="FILE", help="terrain heights: .npz with x_m (nx), y_m (ny), z_m "
                       "(ny x nx), or a CSV x_m,y_m,z_m on a regular grid")
    group.add_argument("--steer", type=steer_list, default={}, metavar="JOINT=DEG,...",
                       help="hold steering joints (revolute about z with a wheel below) at these angles [deg]")


def add_3d_options(p) -> None:
    group = p.add_argument_group("3-D analysis (with --3d; see the README's 3-D conventions)")
    group.add_argument("--3d", dest="three_d", action="store_true",
                       help="the 3-D analysis: free-flyer chassis, three reactions per wheel (longitudinal, lateral, "
                            "normal), equal-stiffness resolution of what the rigid model does not determine")
    add_pose_options(group)
    group.add_argument("--yaw", type=finite_float, default=None, metavar="DEG", help="the same as --heading [deg]")
    group.add_argument("--stiffness", type=float_list, default=None, metavar="k1,k2,...",
                       help="relative contact stiffness per wheel, front to rear (default equal)")
    group.add_argument("--curvature", type=finite_float, default=None, metavar="PER_M",
                       help="steady turn of this path curvature [1/m] (> 0 left) at --speed: steering angles that "
                            "put every wheel on one centre of rotation, centripetal reactions and load transfer")


def check_3d_options(args) -> None:
    from ..errors import OptionError

    if not args.three_d:
        given = [name for name in THREE_D_ONLY if getattr(args, name, None) not in (None, {}, 0.0)]
        if given:
            raise OptionError(f"--{given[0]}", getattr(args, given[0]), "needs --3d")
        return
    given = [name for name in PLANAR_ONLY if getattr(args, name, None) not in (None, False)]
    if given:
        flag = "--" + given[0].replace("_", "-")
        why = {"indicators": "the paper's indicator set; with --3d the 3-D indicators are always listed",
               "drawbar_height": "with --3d the drawbar acts at the chassis origin, as in simulate"}[given[0]]
        raise OptionError(flag, getattr(args, given[0]), f"is planar-only ({why})")
    if args.heading is not None and args.yaw is not None:
        raise OptionError("--heading/--yaw", (args.heading, args.yaw), "give one of them, not both")


def surface_from_args(args):
    from ..errors import OptionError
    from ..terrain import Profile
    from ..terrain3d import Extruded, Heightmap, Plane

    chosen = [name for name in ("slope", "profile", "heightmap") if getattr(args, name, None) is not None]
    if len(chosen) > 1:
        raise OptionError(f"--{chosen[0]}/--{chosen[1]}", None, "give one terrain")
    if args.heightmap is not None:
        return Heightmap.from_file(args.heightmap)
    if args.profile is not None:
        return Extruded(Profile.from_csv(args.profile))
    return Plane(args.slope or 0.0)


def run_3d(args) -> int:
    from ..errors import OptionError
    from ..io import dumps
    from ..loads import drawbar_force
    from ..observative import split_weights
    from ..spatial import SpatialProblem

    if args.curvature is not None and getattr(args, "com_shift", None):
        raise OptionError("--com-shift", args.com_shift, "is not available with --curvature yet")
    rover = load_rover_from_args(args, spatial=True, steer=args.steer)
    surface = surface_from_args(args)
    heading = args.heading if args.heading is not None else (args.yaw or 0.0)
    if args.curvature is not None:
        return _run_turn(args, surface, heading)
    loads = [drawbar_force(rover, args.drawbar)] if args.drawbar is not None else []
    problem = SpatialProblem(rover, surface, x_m=args.x, y_m=args.y, yaw_deg=heading, speed_m_s=args.speed,
                             stiffness=args.stiffness, couplings=not args.ignore_mimic, external_forces=loads)
    result = problem.solve(accel_m_s2=args.accel, torque_Nm=args.torque,
                           weights=split_weights(rover, alpha=args.alpha, split=args.split))
    payload = result.to_dict()
    payload["indicators"] = indicators_3d(result, rover)
    payload["urdf_sha256"] = rover.digest
    payload["forward_axis"] = rover.forward_axis
    payload["steering_deg"] = {k: math.degrees(v) for k, v in rover.steer_rad.items()}
    payload["notes"] = model_notes(rover)
    payload["joint_roles"] = rover.joint_roles
    payload["warnings"] = [{"code": w["code"], "message": cli_terms(w["message"])} for w in payload["warnings"]]
    print(dumps(payload) if args.json else "\n".join([report_3d(payload), roles_summary(rover)]))
    return 0


def _run_turn(args, surface, heading) -> int:
    from ..errors import OptionError
    from ..io import dumps
    from ..turning import steady_turn

    if args.steer:
        raise OptionError("--steer", args.steer, "--curvature sets the steering angles itself; give one of them")
    options = dict(lock_passive=args.lock_passive, wheels=dict(args.wheel), forward=args.forward,
                   package_dirs=dict(args.package_dir), hold_joints=list(args.hold),
                   free_joints=list(args.free_joints), differential=args.differential, couple=list(args.couple))
    payload = steady_turn(args.urdf, args.curvature, args.speed, surface, options, x_m=args.x, y_m=args.y,
                          yaw_deg=heading, stiffness=args.stiffness, couplings=not args.ignore_mimic)
    if args.json:
        print(dumps(payload))
        return 0
    turn = payload["turn"]
    rows = [[w["joint"], _fmt(w["lateral_N"], 2), _fmt(w["normal_N"], 2), _fmt(w["load_transfer_N"], 2),
             _fmt(w["longitudinal_N"], 2), _fmt(w["friction_ratio"])] for w in payload["wheels"]]
    steering = ", ".join(f"{k} {v:+.2f} deg" for k, v in turn["steering_deg"].items())
    print(f"{payload['rover']} (3-D) in a steady turn of radius {turn['radius_m']:.3f} m at {turn['speed_m_s']:g} "
          f"m/s on {payload['terrain']}: yaw rate {turn['yaw_rate_rad_s']:.4g} rad/s, centripetal acceleration "
          f"{turn['centripetal_accel_m_s2']:.4g} m/s^2\nsteering: {steering}\n")
    print(_table(["wheel (front to rear)", "lateral [N]", "normal [N]", "load transfer [N]", "longitudinal [N]",
                  "friction"], rows))
    if payload["resolution"]:
        print(f"\nnote: {payload['rank_deficiency']} reaction direction(s) undetermined, resolved by "
              f"{payload['resolution']}.")
    return 0


def indicators_3d(result, rover) -> dict:
    """The 3-D indicators, with the planar contract's keys kept (null where the 3-D analysis does not give them)."""
    from ..stability import support_margin

    # over the stance: a lifted wheel carries nothing and needs no friction (it is listed in lifted_wheels)
    stance = [w for w in result.wheels if w.in_contact]
    low = min(stance, key=lambda w: w.normal_N)
    high = max(stance, key=lambda w: w.friction_ratio)
    axle_loads = [a["normal_N"] for a in result.axles]
    return {"max_friction_ratio": high.friction_ratio, "max_friction_ratio_joint": high.joint,
            "min_normal_N": low.normal_N, "min_normal_joint": low.joint,
            "lifted_wheels": [w.joint for w in result.wheels if not w.in_contact],
            "normal_load_spread_N": max(axle_loads) - min(axle_loads),
            "com_shift_equal_loads_m": None, "total_com_shift_equal_loads_m": None,
            "com_shift_note": "the COM shift for equal loads is a planar indicator (analyze without --3d)",
            **support_margin(result, rover)}


def report_3d(payload: dict) -> str:
    def yes(flag):
        return "y" if flag else "n"

    head = (f"{payload['rover']} (3-D) on {payload['terrain']}, heading {_fmt(payload['heading_deg'], 1)} deg: "
            f"acceleration {_fmt(payload['accel_m_s2'], 4)} m/s^2 ({'given' if payload['mode'] == 'accel' else 'resulting'}), "
            f"total drive torque {_fmt(payload['total_torque_Nm'], 3)} N·m")
    rows = [[w["joint"], _fmt(w["longitudinal_N"], 2), _fmt(w["lateral_N"], 2), _fmt(w["normal_N"], 2),
             _fmt(w["friction_ratio"]), _fmt(w["drive_torque_Nm"]),
             "/".join(yes(w[k]) for k in ("longitudinal_determinate", "lateral_determinate", "normal_determinate"))]
            for w in payload["wheels"]]
    parts = [head, "", _table(["wheel (front to rear)", "longitudinal [N]", "lateral [N]", "normal [N]",
                               "friction", "drive torque [N·m]", "determinate l/l/n"], rows)]
    if payload["resolution"]:
        parts += ["", f"note: the rigid model leaves {payload['rank_deficiency']} reaction direction(s) undetermined; "
                      f"those marked n are resolved by {payload['resolution']} (relative stiffness "
                      f"{', '.join(_fmt(w['relative_stiffness'], 2) for w in payload['wheels'])})."]
    ind = payload["indicators"]
    parts += ["", f"smallest normal load            {_fmt(ind['min_normal_N'], 2)} N ({ind['min_normal_joint']})",
              f"largest friction ratio          {_fmt(ind['max_friction_ratio'])} ({ind['max_friction_ratio_joint']})"]
    if ind.get("stability_margin_m") is not None:
        parts.append(f"static stability margin         {_fmt(ind['stability_margin_m'], 3)} m to the support edge "
                     f"{ind['stability_margin_edge']} (horizontal, along gravity and inertia; "
                     f"{_fmt(ind['stability_margin_in_ground_plane_m'], 3)} m in the ground's plane)")
    parts.append(f"KKT relative residual           {payload['kkt_residual']:.1e}")
    parts += [f"warning: {w['message']}." for w in payload["warnings"]]
    parts += payload["notes"]
    return "\n".join(parts)


def _add_stability(sub):
    p = sub.add_parser(
        "stability", help="static stability envelope: the largest slope per heading before a wheel lifts or slips",
        description="For each heading (the rover's yaw relative to the uphill direction: 0 faces uphill, 90 has the "
                    "left side downhill), the largest slope of a plane before a wheel's normal reaction reaches "
                    "zero, from the 3-D observative model at rest; with --mu, also where the required friction ratio "
                    "exceeds MU. With --plot, draws the envelope as a polar figure.")
    from ._common import add_model_options

    add_model_options(p)
    p.add_argument("--headings", default="0:360:73", metavar="A:B:N",
                   help="headings [deg]: N values from A to B (default 0:360:73, every 5 deg)")
    p.add_argument("--mu", type=finite_float, default=None, metavar="MU", help="friction coefficient of the soil [-]")
    p.add_argument("--stiffness", type=float_list, default=None, metavar="k1,k2,...",
                   help="relative contact stiffness per wheel (default equal)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="write the polar figure to FILE (.png, .svg or .pdf); no figure without it")
    p.add_argument("--json", action="store_true", help="print the JSON contract instead of a table")
    p.set_defaults(handler=_cmd_stability)


def _cmd_stability(args) -> int:
    from ..errors import OptionError
    from ..io import check_writable_target, dumps
    from ..model import load_rover
    from ..stability import envelope, envelope_figure
    from ..studies.paper import value_range

    if args.mu is not None and not args.mu > 0:
        raise OptionError("--mu", args.mu, "must be > 0")
    try:
        headings = value_range(args.headings)
    except OptionError as e:
        raise OptionError("--headings", args.headings, e.reason) from e
    rover = load_rover(args.urdf, lock_passive=args.lock_passive, wheels=dict(args.wheel), forward=args.forward,
                       package_dirs=dict(args.package_dir), spatial=True, hold_joints=list(args.hold),
                       free_joints=list(args.free_joints), differential=args.differential,
                       couple=list(args.couple))
    plot = check_writable_target(args.plot) if args.plot else None
    if plot is not None and plot.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise OptionError("--plot", str(plot), "must end in .png, .svg or .pdf")
    result = envelope(rover, headings, mu=args.mu, stiffness=args.stiffness)
    if plot is not None:
        envelope_figure(result, [plot])
    result["figure"] = None if plot is None else str(plot)
    result["joint_roles"] = rover.joint_roles
    if args.json:
        print(dumps(result))
        return 0
    rows = [[_fmt(h["heading_deg"], 1), _fmt(h["max_slope_deg"], 2), h["limit"], h["limiting_wheel"]]
            for h in result["headings"]]
    print(f"{rover.name}: static stability envelope" + (f", mu = {args.mu:g}" if args.mu else "") + "\n")
    print(_table(["heading [deg]", "max slope [deg]", "limit", "limiting wheel"], rows))
    if result["resolution"]:
        print(f"\nnote: the rigid model does not determine the normal loads; they are resolved by {result['resolution']}.")
    print(f"\n{roles_summary(rover)}")
    if plot is not None:
        print(f"\nfigure: {plot}")
    return 0
