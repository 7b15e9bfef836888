"""``rover-pin view`` and ``rover-pin playback``: Meshcat scenes."""

from __future__ import annotations


from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, add_model_options,  # noqa: F401
                      deprecated_alias, finite_float, float_list, load_rover_from_args, package_dir, positive_float)


def _add_view(sub):
    p = sub.add_parser("view", help="show a rover, its terrain and its observative reactions in Meshcat",
                       description="Serves a Meshcat scene on 127.0.0.1 (the next free port if the default is "
                                   "taken) and prints its URL; runs until Ctrl-C. With --html, writes a "
                                   "self-contained HTML file instead and exits.")
    add_model_options(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--accel", type=finite_float, metavar="M_S2", help="forward acceleration [m/s^2]")
    mode.add_argument("--torque", type=finite_float, metavar="N_M", help="total drive torque [N·m]")
    split = p.add_mutually_exclusive_group()
    split.add_argument("--alpha", type=finite_float, metavar="A",
                       help="two-axle torque split T_rear = A · T_front [-] (Eq. 26)")
    split.add_argument("--split", type=float_list, metavar="a,b,...",
                       help="torque ratios per wheel (front to rear) or per axle (default: equal per wheel)")
    p.add_argument("--ignore-mimic", action="store_true",
                   help="drive <mimic>-coupled wheels independently (needed where coupled wheels would have to slip)")
    p.add_argument("--com-shift", type=finite_float, default=None, metavar="M",
                   help="move the chassis COM along the chassis (URDF) x axis first [m] (> 0 forward), as analyze does")
    terrain = p.add_mutually_exclusive_group()
    terrain.add_argument("--slope", type=finite_float, metavar="DEG", help="constant slope [deg], > 0 uphill")
    terrain.add_argument("--terrain-profile", "--profile", dest="profile", metavar="FILE",
                         action=deprecated_alias("--terrain-profile"),
                         help="terrain height profile CSV x_m,z_m (--profile: deprecated alias)")
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML file and exit")
    p.add_argument("--commands", metavar="FILE", help="write the scene as Meshcat commands in JSON (no server; for a "
                   "page that shows the scene already: its viewer.handle_command applies them) and exit")
    from .analyze3d import add_3d_options

    add_3d_options(p)
    p.set_defaults(handler=_cmd_view)


def _cmd_view(args) -> int:
    from ..io import check_writable_target
    from ..terrain import make_terrain
    from ..viz.playback import build_view

    for target in (args.html, args.commands):
        if target:
            check_writable_target(target)
    if args.html and args.commands:
        from ..errors import OptionError

        raise OptionError("--commands", args.commands, "give either --html or --commands")
    from .analyze3d import check_3d_options

    check_3d_options(args)
    if args.three_d:
        return _view_3d(args)
    from ..observative import analyze

    rover = load_rover_from_args(args)
    warn_missing_meshes(rover)
    terrain = make_terrain(args.slope, args.profile)
    result = analyze(rover, terrain, accel_m_s2=args.accel, torque_Nm=args.torque, alpha=args.alpha,
                     split=args.split, couplings=not args.ignore_mimic)
    return _show(lambda vis: build_view(vis, rover, terrain, result) or "", args.html, args.commands)


def _view_3d(args) -> int:
    from ..errors import OptionError
    from ..spatial import SpatialProblem
    from ..viz.scene3d import build_view_3d
    from .analyze3d import surface_from_args

    if args.curvature is not None:
        raise OptionError("--curvature", args.curvature, "view shows a rover at rest or moving straight; use "
                          "'analyze --3d --curvature' for a turn")
    rover = load_rover_from_args(args, spatial=True, steer=args.steer)
    warn_missing_meshes(rover)
    surface = surface_from_args(args)
    heading = args.heading if args.heading is not None else (args.yaw or 0.0)
    from ..observative import split_weights

    result = SpatialProblem(rover, surface, x_m=getattr(args, "x", 0.0), y_m=args.y, yaw_deg=heading,
                            stiffness=args.stiffness, couplings=not args.ignore_mimic).solve(
        accel_m_s2=args.accel, torque_Nm=args.torque, weights=split_weights(rover, alpha=args.alpha, split=args.split))
    return _show(lambda vis: build_view_3d(vis, rover, surface, result) or "", args.html, args.commands)


def warn_missing_meshes(rover) -> None:
    """One line on stderr naming the meshes the scene cannot find (the links fall back to their other shapes)."""
    import sys

    from ..viz.scene import unresolved_meshes

    missing = unresolved_meshes(rover)
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        print(f"rover-pin: warning: {len(missing)} mesh file(s) not found: {shown}; those links are drawn from "
              "their other shapes or left out (give --package-dir NAME=DIR or set ROS_PACKAGE_PATH)", file=sys.stderr)


def _show(build, html, commands=None) -> int:
    """Build a Meshcat scene, then export it to ``html`` (and stop the server) or serve it until Ctrl-C; or write
    its commands to ``commands`` (no server)."""
    from ..viz.playback import close_visualizer, export_html, open_visualizer, serve_until_interrupted

    if commands:
        import json

        from ..io import atomic_write_text
        from ..viz.commands import scene_commands

        recorded = scene_commands(build)
        atomic_write_text(commands, json.dumps({"commands": recorded}))
        print(f"wrote {commands} ({len(recorded)} commands)")
        return 0

    vis = open_visualizer(quiet=bool(html))
    try:
        note = build(vis)
        if html:
            export_html(vis, html)
            print(f"wrote {html}" + (f" ({note})" if note else ""))
            return 0
    except BaseException:
        close_visualizer(vis)
        raise
    finally:
        if html:
            close_visualizer(vis)
    return serve_until_interrupted(vis)


def _add_playback(sub):
    p = sub.add_parser("playback", help="play a simulate run file as a Meshcat animation",
                       description="Animates a run file (time slider): the rover moving and sinking, its wheels "
                                   "turning, per-wheel force arrows, and slip by colour. Serves on 127.0.0.1 until "
                                   "Ctrl-C, or writes a self-contained HTML file with --html.")
    p.add_argument("run", help="run file from 'rover-pin simulate'")
    p.add_argument("--urdf", help="check the run against this URDF (its SHA-256 must match the run's)")
    p.add_argument("--time-scale", "--speed", dest="speed", type=positive_float, default=1.0, metavar="FACTOR",
                   action=deprecated_alias("--time-scale"),
                   help="playback speed against real time [-] (2: twice as fast; --speed: deprecated alias)")
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML file and exit")
    p.add_argument("--package-dir", type=package_dir, action="append", default=[], metavar="NAME=DIR",
                   help="folder of package NAME for package:// mesh names (ROS_PACKAGE_PATH and this environment's "
                        "share folders, e.g. example-robot-data's, are searched too)")
    p.set_defaults(handler=_cmd_playback)


def _cmd_playback(args) -> int:
    import hashlib

    from ..errors import InputError
    from ..io import check_writable_target
    from ..model import read_urdf_bytes, rover_from_urdf_bytes
    from ..predictive.runfile import load_run
    from ..terrain import make_terrain
    from ..viz.playback import build_playback

    if args.html:
        check_writable_target(args.html)
    run = load_run(args.run)
    if args.urdf:
        data = read_urdf_bytes(args.urdf)
        if hashlib.sha256(data).hexdigest() != run.urdf_sha256:
            raise InputError(f"{args.run} was simulated with another URDF than {args.urdf} (SHA-256 differs); "
                             "give the URDF of the run, or none")
    else:
        data = run.urdf_text.encode("utf-8")
    terrain_spec = run.terrain or {}
    if run.spatial:
        import math

        from ..terrain3d import Heightmap, Plane
        from ..viz.playback3d import build_playback_3d

        steer = {k: math.radians(v) for k, v in terrain_spec.get("steering_deg", {}).items()}
        rover = rover_from_urdf_bytes(data, source=str(args.urdf or run.rover), spatial=True, steer=steer,
                                      hold_steering="steering_profile" not in terrain_spec,
                                      package_dirs=dict(args.package_dir))
        warn_missing_meshes(rover)
        surface = (Heightmap.from_file(terrain_spec["heightmap"]) if terrain_spec.get("heightmap")
                   else Plane(terrain_spec.get("slope_deg") or 0.0))
        return _show(lambda vis: f"{build_playback_3d(vis, rover, surface, run, speed=args.speed)} frames",
                     args.html)
    rover = rover_from_urdf_bytes(data, source=str(args.urdf or run.rover), package_dirs=dict(args.package_dir))
    warn_missing_meshes(rover)
    terrain = make_terrain(terrain_spec.get("slope_deg"), terrain_spec.get("profile"))
    return _show(lambda vis: f"{build_playback(vis, rover, terrain, run, speed=args.speed)} frames", args.html)
