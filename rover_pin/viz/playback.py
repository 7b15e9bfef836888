"""Build the Meshcat scenes of ``view`` and ``playback``, serve them on 127.0.0.1, or export static HTML."""

from __future__ import annotations

import signal
import sys
import time

import numpy as np

from ..errors import InputError
from .scene import (SLIP_BANDS, SLIP_COLORS, add_arrow, add_legend, add_rover, add_terrain, arrow_transform,
                    link_transforms, set_rover, side_camera)

ARROW_M = 0.5
"""Length of the longest force arrow [m]; the legend gives its force."""


def open_visualizer(quiet: bool = False):
    """A Meshcat visualizer with its own server on 127.0.0.1 (the next free port if the default is taken), a child
    that dies with this process (:mod:`.meshcat_server`); ``quiet`` keeps Meshcat's "open the visualizer at
    http://..." line off stdout (when only a file is written). :func:`close_visualizer` stops the server."""
    import contextlib
    import io

    import meshcat

    from .meshcat_server import start_server, stop_server

    try:
        proc, zmq_url, _ = start_server()
    except Exception as e:  # noqa: BLE001 - the server subprocess may fail in many ways
        raise InputError(f"cannot start the Meshcat server ({e})") from e
    # redirect_stdout swaps sys.stdout for every thread; under the service, whose stdout already keeps each
    # thread's output apart (service.bridge), that would swallow other requests' output: leave it alone there
    isolated = getattr(sys.stdout, "thread_local", False)
    try:
        with contextlib.redirect_stdout(io.StringIO()) if quiet and not isolated else contextlib.nullcontext():
            vis = meshcat.Visualizer(zmq_url=zmq_url)
        vis.window.server_proc = proc
        vis.delete()
    except BaseException:
        stop_server(proc)
        raise
    return vis


def close_visualizer(vis) -> None:
    """Stop the Meshcat server subprocess (no orphans)."""
    from .meshcat_server import stop_server

    proc = getattr(vis.window, "server_proc", None)
    if proc is not None:
        stop_server(proc)
        vis.window.server_proc = None
    close = getattr(getattr(vis.window, "zmq_socket", None), "close", None)
    if close is not None:
        close(linger=0)


def _contact_geometry(rover, terrain, q):
    import pinocchio as pin

    from ..contact import wheel_centers_in_world_m, wheel_terrain

    data = rover.new_data()
    pin.forwardKinematics(rover.model, data, q)
    under = wheel_terrain(terrain, wheel_centers_in_world_m(rover, data))
    radii = np.array([w.radius_m for w in rover.wheels])
    return under.contact_points_in_world_m(radii), under.tangents_in_world, under.normals_in_world


def build_view(vis, rover, terrain, result, card: bool = True) -> list[str]:
    """The rover at rest on the terrain with its contact points and observative reaction arrows, seen from the side
    at :func:`_camera_distance`. Returns the legend's lines, drawn as a card in the scene when ``card`` (a page
    shows them as an overlay instead: :func:`.scene.legend_overlay`)."""
    import meshcat.geometry as g

    x = float(result.q[0])
    vis = _world(vis, x)
    links = add_rover(vis, rover)
    set_rover(vis, link_transforms(rover, result.q), links)
    add_terrain(vis, terrain, x - 2.0, x + 2.0)
    points, tangents, normals = _contact_geometry(rover, terrain, result.q)
    largest = max(max(abs(w.tangential_N), abs(w.normal_N)) for w in result.wheels) or 1.0
    scale = ARROW_M / largest
    for k, wheel in enumerate(result.wheels):
        vis["contacts"][wheel.joint].set_object(g.Sphere(0.02), g.MeshLambertMaterial(color=0xD32F2F))
        vis["contacts"][wheel.joint].set_transform(_translation(points[k]))
        for name, direction, value, color in (("tangential", tangents[k], wheel.tangential_N, 0x1565C0),
                                              ("normal", normals[k], wheel.normal_N, 0x2E7D32)):
            node = vis["forces"][wheel.joint][name]
            add_arrow(node, color)
            sign = 1.0 if value >= 0 else -1.0
            transform, scale_vec = arrow_transform(points[k], sign * direction, abs(value) * scale)
            _place(node, transform, scale_vec)
    lines = [f"{result.rover}: observative reactions (planar)", f"accel {result.accel_m_s2:.3g} m/s², "
             f"slope {result.slope_deg:.3g} deg", f"arrow {ARROW_M} m = {largest:.0f} N",
             "blue: tangential, green: normal"]
    if card:
        add_legend(vis, lines, position=(x - 0.6 * _camera_distance(rover), 0.0, 0.95), width_m=0.8)
        side_camera(vis.root, (0.0, 0.3), _camera_distance(rover))
    else:  # a page's overlay legend leaves the whole view to the rover: closer
        side_camera(vis.root, (0.0, 0.3), _camera_distance(rover, VIEW_FRAMING))
    return lines


def _translation(point_xz) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, 3] = [point_xz[0], 0.0, point_xz[1]]
    return transform


def build_playback(vis, rover, terrain, run, speed: float = 1.0, fps: float = 25.0,
                   card: bool = True) -> tuple[int, list[str]]:
    """The run as a Meshcat animation (time slider): links, force arrows, slip by colour, the rover kept in view.

    The camera stays where Meshcat's orbit controls put it (looking at the origin), and the ``world`` node moves
    under it with the chassis: at every frame it is offset by minus the chassis position, so the rover stays framed
    at the size of :func:`_camera_distance` however far it travels, and the terrain slides past. The legend hangs
    on the root, fixed in view (with ``card``; a page shows it as an overlay instead). Returns (the number of
    animation frames, the legend's lines).
    """
    import meshcat.geometry as g

    if not run.t.size:
        raise InputError("the run file holds no samples to play")
    xs = run.q[:, 0]
    middle = 0.5 * (float(xs.min()) + float(xs.max()))
    root = vis
    vis = _world(vis, middle)
    links = add_rover(vis, rover)
    add_terrain(vis, terrain, float(xs.min()) - 2.0, float(xs.max()) + 2.0)
    net = run.traction_N - run.compaction_resistance_N
    largest = float(max(np.abs(net).max(), np.abs(run.normal_N).max(), 1.0))
    scale = ARROW_M / largest
    for wheel in rover.wheels:
        for name, color in (("tangential", 0x1565C0), ("normal", 0x2E7D32)):
            add_arrow(vis["forces"][wheel.joint][name], color)
        for band, color in enumerate(SLIP_COLORS):
            vis["slip"][wheel.joint][str(band)].set_object(g.Box([0.06, 0.02, 0.06]),
                                                           g.MeshLambertMaterial(color=color))
    distance = _camera_distance(rover, PLAYBACK_FRAMING if card else VIEW_FRAMING)  # an overlay frees the view
    lines = [f"{run.rover} on {run.soil.get('name', '')}", f"arrow {ARROW_M} m = {largest:.0f} N",
             "blue: Ft - Rc, green: Fn", "slip: green < 0.05 < olive < 0.1 < amber",
             "       < 0.2 < orange < 0.4 < red"]
    if card:
        add_legend(root, lines, **legend_placement(distance))
    z_ref = float(run.q[0, 1])

    def follow(k) -> np.ndarray:
        """The world node's offset at sample k: minus the chassis position (x, and z from the start)."""
        offset = np.eye(4)
        offset[0, 3], offset[2, 3] = -float(run.q[k, 0]), -(float(run.q[k, 1]) - z_ref)
        return offset

    def apply(target, k):
        q = run.q[k]
        transforms = link_transforms(rover, q)
        points, tangents, normals = _contact_geometry(rover, terrain, q)
        for link in links:
            if link in transforms:
                target["rover"][link].set_transform(transforms[link])
        for w, wheel in enumerate(rover.wheels):
            for name, direction, value in (("tangential", tangents[w], net[k, w]),
                                           ("normal", normals[w], run.normal_N[k, w])):
                sign = 1.0 if value >= 0 else -1.0
                transform, scale_vec = arrow_transform(points[w], sign * direction, abs(value) * scale)
                _place(target["forces"][wheel.joint][name], transform, scale_vec)
            band = min(int(np.searchsorted(SLIP_BANDS, abs(run.slip[k, w]))), len(SLIP_COLORS) - 1)
            above = points[w] + np.array([0.0, 0.3 + wheel.radius_m * 2])
            for b in range(len(SLIP_COLORS)):
                _place(target["slip"][wheel.joint][str(b)], _translation(above),
                       [1.0, 1.0, 1.0] if b == band else [1e-3] * 3)

    apply(vis, 0)  # the static scene is the run's first state (what shows before the animation plays)
    root["world"].set_transform(follow(0))
    side_camera(root, (0.0, 0.3), distance)
    return animate(root, run, follow, apply, fps, speed), lines


def animate(root, run, follow, apply, fps: float, speed: float) -> int:
    """Record the run as Meshcat animation frames at ``fps`` (played at ``speed`` times real time): per frame the
    world node's offset ``follow(k)`` and the scene ``apply(target, k)`` of the run's sample k at or after the
    frame's time. Returns the number of frames."""
    from meshcat.animation import Animation

    times = np.arange(run.t[0], run.t[-1] + 1e-9, 1.0 / fps)
    animation = Animation(default_framerate=fps * speed)
    for frame, t in enumerate(times):
        k = min(int(np.searchsorted(run.t, t)), run.t.size - 1)
        with animation.at_frame(root, frame) as f:
            f["world"].set_transform(follow(k))
            apply(f["world"], k)
    root.set_animation(animation, play=False)
    return len(times)


def legend_placement(distance_m: float) -> dict:
    """Where the legend goes in the side view of :func:`.scene.side_camera` at ``distance_m``: above the rover
    toward the left, a third of the view wide so that its text reads at the default zoom, tilted to face the
    camera."""
    from .scene import camera_height

    width = 0.65 * distance_m  # its right edge left of the rear wheel's slip marker
    return {"position": (-0.64 * distance_m, 0.0, 0.3 + 0.36 * distance_m), "width_m": width,
            "facing": (0.0, -distance_m, camera_height(distance_m))}


def _place(node, transform, scale_vec) -> None:
    """Place and scale a node: animation frames get a scale track; the static scene gets the scale inside the
    4x4 (Meshcat's static set_property('scale') is ignored by the viewer, while it decomposes a scaled matrix)."""
    from meshcat.animation import AnimationFrameVisualizer

    if isinstance(node, AnimationFrameVisualizer):
        node.set_transform(transform)
        node.set_property("scale", "vector3", list(scale_vec))
    else:
        node.set_transform(transform @ np.diag([*scale_vec, 1.0]))


PLAYBACK_FRAMING = (1.6, 1.0)
"""The side view's camera distance with a legend card in the scene (playback, the live view): (times the rover's
length, at least [m]); the rover spans about a quarter of the view's width."""
VIEW_FRAMING = (1.2, 0.7)
"""The side view's camera distance on a page with an overlay legend: the rover spans a third to a half of the
view's width (its wheelbase frames it; a body far larger than its wheelbase takes more)."""


def _camera_distance(rover, framing=PLAYBACK_FRAMING) -> float:
    """A side view's camera distance that frames the rover [m]: ``framing[0]`` times its length (wheelbase plus a
    wheel diameter), at least ``framing[1]``."""
    xs = [w.x_in_chassis_m for w in rover.wheels]
    radius = max(w.radius_m for w in rover.wheels)
    return max(framing[1], framing[0] * (max(xs) - min(xs) + 2 * radius))


class _World:
    """The 'world' node, offset so that the region of interest sits at Meshcat's origin (its orbit controls always
    look at the origin). World coordinates are used below it unchanged; ``root`` is the visualizer itself."""

    def __init__(self, vis, x_center: float):
        self.root = vis
        self.node = vis["world"]
        offset = np.eye(4)
        offset[0, 3] = -x_center
        self.node.set_transform(offset)

    def __getitem__(self, key):
        return self.node[key]


def _world(vis, x_center: float) -> _World:
    return _World(vis, x_center)


def serve_until_interrupted(vis) -> int:
    """Keep the server up until Ctrl-C (or SIGTERM); then stop it cleanly."""
    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        print(f"Meshcat scene at {vis.url()} (Ctrl-C to stop)", flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        close_visualizer(vis)
