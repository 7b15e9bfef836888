"""Meshcat playback of a 3-D run: the surface under the whole path, the rover's links, each wheel's soil force as
three arrows in its contact frame (F_t - R_c blue, F_y orange, F_n green), and the COM's path.

Scene paths: ``world/rover/<link>``, ``world/terrain``, ``world/path``, ``world/forces/<joint>/{longitudinal,
lateral,normal}``, ``legend``. The ``world`` node moves under the fixed camera: at every frame it is offset by minus
the COM, so the rover stays at Meshcat's origin, where its orbit controls look, framed at its own size however far it
drives; the surface and the COM's path slide past.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .playback import animate
from .scene import add_arrow, add_legend, add_rover, link_transforms
from .scene3d import (CAMERA_DIRECTION, COLORS, PLAYBACK_FRAMING, VIEW_FRAMING, add_surface, arrow_transform_3d,
                      camera_distance_3d_m, frame_camera_3d)

ARROW_M = 0.6
"""Length of the largest force's arrow [m]."""


def _contact_frames(rover, surface, q, data):
    import pinocchio as pin

    from ..contact import rim_contacts, wheel_axes_in_chassis

    pin.forwardKinematics(rover.model, data, q)
    ids = [w.joint_id for w in rover.wheels]
    rotations = np.array([data.oMi[j].rotation for j in ids])
    centers = np.array([data.oMi[j].translation for j in ids])
    axes = np.einsum("nij,nj->ni", rotations, wheel_axes_in_chassis(rover))
    rim = rim_contacts(surface, centers, axes, [w.radius_m for w in rover.wheels], [w.joint for w in rover.wheels])
    return rim.points_in_world_m, rim.frames_in_world


def _legend_placement_3d(distance_m: float) -> dict:
    """The legend up and to the left of the rover in the camera's view, facing it, a third of the view wide
    (``distance_m``: the camera's distance over the norm of :data:`.scene3d.CAMERA_DIRECTION`)."""
    from .scene import facing_rotation

    rotation = facing_rotation(CAMERA_DIRECTION)
    right, up = rotation[:, 0], rotation[:, 1]
    return {"position": tuple(-0.5 * distance_m * right + 0.42 * distance_m * up), "width_m": 0.7 * distance_m,
            "facing": tuple(CAMERA_DIRECTION)}


def build_playback_3d(vis, rover, surface, run, speed: float = 1.0, fps: float = 25.0,
                      card: bool = True) -> tuple[int, list[str]]:
    """The 3-D run as a Meshcat animation, its legend a card in the scene with ``card`` (a page shows it as an
    overlay instead); returns (the number of frames, the legend's lines)."""
    import meshcat.geometry as g

    if not run.t.size:
        raise InputError("the run file holds no samples to play")
    path = run.com_in_world_m
    middle = 0.5 * (path.min(axis=0) + path.max(axis=0))

    def follow(k) -> np.ndarray:
        offset = np.eye(4)
        offset[:3, 3] = -path[k]
        return offset

    world = vis["world"]
    world.set_transform(follow(0))
    distance = camera_distance_3d_m(rover)
    links = add_rover(world, rover)
    span = float(np.max(path.max(axis=0)[:2] - path.min(axis=0)[:2]))
    add_surface(world["terrain"], surface, middle[:2], half_size_m=max(2.5, 0.5 * span + 1.5))
    world["path"].set_object(g.Line(g.PointsGeometry(path.T.astype(np.float32)),
                                    g.LineBasicMaterial(color=0x6A1B9A, linewidth=3)))
    net = run.traction_N - run.compaction_resistance_N
    largest = float(max(np.abs(net).max(), np.abs(run.lateral_N).max(), np.abs(run.normal_N).max(), 1.0))
    scale = ARROW_M / largest
    for wheel in rover.wheels:
        for name in ("longitudinal", "lateral", "normal"):
            add_arrow(world["forces"][wheel.joint][name], COLORS[name])
    lines = [f"{run.rover} on {run.soil.get('name', '')} (3-D run)", f"arrow {ARROW_M} m = {largest:.0f} N",
             "blue Ft - Rc, orange Fy, green Fn", "purple: path of the COM"]
    if card:
        add_legend(vis, lines, **_legend_placement_3d(distance / float(np.linalg.norm(CAMERA_DIRECTION))))
    data = rover.new_data()

    def apply(target, k):
        q = run.q[k]
        transforms = link_transforms(rover, q)
        for link in links:
            if link in transforms:
                target["rover"][link].set_transform(transforms[link])
        points, frames = _contact_frames(rover, surface, q, data)
        for w, wheel in enumerate(rover.wheels):
            for column, (name, value) in enumerate((("longitudinal", net[k, w]), ("lateral", run.lateral_N[k, w]),
                                                    ("normal", run.normal_N[k, w]))):
                direction = frames[w][:, column] * (1.0 if value >= 0 else -1.0)
                target["forces"][wheel.joint][name].set_transform(
                    arrow_transform_3d(points[w], direction, abs(value) * scale))

    apply(world, 0)
    frame_camera_3d(vis, rover, PLAYBACK_FRAMING if card else VIEW_FRAMING)  # an overlay frees the view
    return animate(vis, run, follow, apply, fps, speed), lines
