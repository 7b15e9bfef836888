"""``view``: the Meshcat scene of a rover on its terrain with its observative reactions, as a builder for a live
viewer, as Meshcat commands (JSON, no server) or as a self-contained HTML page."""

from __future__ import annotations

from ..errors import OptionError
from .analyze import check_3d_options, heading_of, surface_of
from .model import load_rover_for


def scene(request, load=load_rover_for):
    """(build, warnings): ``build(vis, card=True)`` draws the scene on a Meshcat visualizer and returns the
    legend's lines (drawn in the scene as a card when ``card``; a page shows them as an overlay), and the warnings
    say what the scene lacks (meshes not found)."""
    check_3d_options(request)
    if request.three_d:
        return _scene_3d(request, load)
    from ..observative import analyze
    from ..terrain import make_terrain
    from ..viz.views import build_view

    rover = load(request)
    terrain = make_terrain(request.slope, request.profile)
    result = analyze(rover, terrain, accel_m_s2=request.accel, torque_Nm=request.torque, alpha=request.alpha,
                     split=request.split, couplings=not request.ignore_mimic)
    return (lambda vis, card=True: build_view(vis, rover, terrain, result, card)), missing_meshes(rover)


def _scene_3d(request, load):
    from ..observative import split_weights
    from ..observative import ObservativeProblem
    from ..viz.views import build_view

    if request.curvature is not None:
        raise OptionError("--curvature", request.curvature, "view shows a rover at rest or moving straight; use "
                          "'analyze --3d --curvature' for a turn")
    rover = load(request, spatial=True, steer=request.steer)
    surface = surface_of(request).local_frame()  # as analyze --3d solves it (the scene is centred on the rover)
    origin = surface.origin_m
    result = ObservativeProblem(rover, surface, x_m=(request.x or 0.0) - origin[0],
                            y_m=(request.y or 0.0) - origin[1], yaw_deg=heading_of(request),
                            stiffness=request.stiffness, couplings=not request.ignore_mimic).solve(
        accel_m_s2=request.accel, torque_Nm=request.torque,
        weights=split_weights(rover, alpha=request.alpha, split=request.split))
    return (lambda vis, card=True: build_view(vis, rover, surface, result, card)), missing_meshes(rover)


def missing_meshes(rover) -> list[str]:
    """One warning naming the meshes the scene cannot find (the links fall back to their other shapes), or none."""
    from ..viz.scene import unresolved_meshes

    missing = unresolved_meshes(rover)
    if not missing:
        return []
    shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
    return [f"{len(missing)} mesh file(s) not found: {shown}; those links are drawn from their other shapes or left "
            "out (give --package-dir NAME=DIR or set ROS_PACKAGE_PATH)"]


def scene_commands(request, load=load_rover_for) -> dict:
    """The scene as Meshcat commands and its legend, ``{"commands": [...], "legend": [lines]}`` (what ``view
    --commands FILE`` writes); the legend is left to the page (an overlay), not drawn in the scene."""
    build, _ = scene(request, load)
    return record_scene(build)


def record_scene(build) -> dict:
    """``{"commands", "legend"}`` of a scene builder (:func:`scene`), recorded without a Meshcat server."""
    from ..viz.commands import scene_commands as record

    legend = []
    commands = record(lambda vis: legend.extend(build(vis, card=False)))
    return {"commands": commands, "legend": legend}


def html_page(request, load=load_rover_for) -> str:
    """The scene as a self-contained HTML page with its legend as a screen-space overlay (what ``view --html
    FILE`` writes); a Meshcat server runs meanwhile."""
    build, _ = scene(request, load)
    return scene_html(build)


def scene_html(build) -> str:
    """The self-contained page of a scene builder (:func:`scene`): Meshcat's static HTML and the legend overlay."""
    from ..viz.playback import close_visualizer, open_visualizer
    from ..viz.scene import legend_overlay

    vis = open_visualizer(quiet=True)
    try:
        lines = build(vis, card=False)
        return legend_overlay(vis.static_html(), lines)
    finally:
        close_visualizer(vis)
