"""``rover-pin view`` and ``rover-pin playback``: Meshcat scenes."""

from __future__ import annotations

from ._common import EXIT_INPUT, EXIT_SIMULATION  # noqa: F401


def _cmd_view(args) -> int:
    from ..commands.view import scene
    from ..errors import OptionError
    from ..io import check_writable_target
    from ._build import request_of

    for target in (args.html, args.commands):
        if target:
            check_writable_target(target)
    if args.html and args.commands:
        raise OptionError("--commands", args.commands, "give either --html or --commands")
    build, warnings = scene(request_of(args))
    print_warnings(warnings)
    return _show(build, args.html, args.commands)


def warn_missing_meshes(rover) -> None:
    """One line on stderr naming the meshes the scene cannot find (the links fall back to their other shapes)."""
    from ..commands.view import missing_meshes

    print_warnings(missing_meshes(rover))


def print_warnings(warnings) -> None:
    import sys

    for warning in warnings:
        print(f"rover-pin: warning: {warning}", file=sys.stderr)


def _show(build, html, commands=None) -> int:
    """Show a scene builder (:func:`..commands.view.scene`): export it to ``html`` (its legend an overlay), write
    its commands to ``commands`` (no server), or serve it until Ctrl-C (its legend a card in the scene)."""
    from ..io import atomic_write_text
    from ..viz.playback import close_visualizer, open_visualizer, serve_until_interrupted

    if commands:
        import json

        from ..commands.view import record_scene

        recorded = record_scene(build)
        atomic_write_text(commands, json.dumps(recorded))
        print(f"wrote {commands} ({len(recorded['commands'])} commands)")
        return 0
    if html:
        from ..commands.view import scene_html

        atomic_write_text(html, scene_html(build))
        print(f"wrote {html}")
        return 0
    vis = open_visualizer()
    try:
        build(vis)
    except BaseException:
        close_visualizer(vis)
        raise
    return serve_until_interrupted(vis)


def _cmd_playback(args) -> int:
    import hashlib
    import math

    from ..errors import InputError
    from ..io import check_writable_target
    from ..model import read_urdf_bytes, rover_from_urdf_bytes
    from ..predictive.runfile import load_run
    from ..terrain import Heightmap, make_terrain
    from ..viz.views import build_playback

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
    spec = run.terrain or {}  # the run's terrain and steering, as simulate recorded them
    steer = {k: math.radians(v) for k, v in spec.get("steering_deg", {}).items()}
    rover = rover_from_urdf_bytes(data, source=str(args.urdf or run.rover), spatial=run.spatial, steer=steer,
                                  hold_steering="steering_profile" not in spec, package_dirs=dict(args.package_dir))
    warn_missing_meshes(rover)
    surface = (Heightmap.from_file(spec["heightmap"]) if spec.get("heightmap")
               else make_terrain(spec.get("slope_deg"), spec.get("profile")))
    return _show_animation(lambda vis, card: build_playback(vis, rover, surface, run, speed=args.speed, card=card),
                           args.html)


def _show_animation(build, html) -> int:
    """Build a run's animation (``build(vis, card)`` returns its frame count and legend), then export it to ``html``
    (the legend an overlay) or serve it until Ctrl-C (the legend a card in the scene)."""
    from ..io import atomic_write_text
    from ..viz.playback import close_visualizer, open_visualizer, serve_until_interrupted
    from ..viz.scene import legend_overlay

    vis = open_visualizer(quiet=bool(html))
    try:
        frames, lines = build(vis, card=not html)
        if html:
            atomic_write_text(html, legend_overlay(vis.static_html(), lines))
            print(f"wrote {html} ({frames} frames)")
            return 0
    except BaseException:
        close_visualizer(vis)
        raise
    finally:
        if html:
            close_visualizer(vis)
    return serve_until_interrupted(vis)
