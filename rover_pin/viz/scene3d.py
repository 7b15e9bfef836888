"""Meshcat scene of a 3-D observative result: the terrain surface (plane or heightmap), the rover in its settled
pose, and the three reaction components of every wheel as arrows (longitudinal blue, lateral orange, normal green),
with a legend giving the scale in N. Scene paths: ``world/rover/<link>``, ``world/terrain``,
``world/contacts/<joint>`` (red where the wheel touches, grey where it is lifted), ``world/gaps/<joint>`` (a lifted
wheel's gap: a grey bar from the ground up to the rim, along the ground's normal), ``world/forces/<joint>/{longitudinal,lateral,normal}``,
``legend`` (which names the lifted wheels and their gaps).
"""

from __future__ import annotations

import numpy as np

from .scene import add_arrow, add_legend, add_rover, link_transforms, rover_extent_m, set_rover

COLORS = {"longitudinal": 0x1565C0, "lateral": 0xEF6C00, "normal": 0x2E7D32}


def arrow_transform_3d(origin, direction, length_m: float) -> np.ndarray:
    """4x4 placing a +z unit arrow at ``origin`` along the unit ``direction``, scaled to ``length_m`` [m]."""
    z = np.asarray(direction, dtype=float)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    transform = np.eye(4)
    transform[:3, :3] = np.column_stack([x, np.cross(z, x), z]) @ np.diag([1.0, 1.0, max(length_m, 1e-6)])
    transform[:3, 3] = origin
    return transform


def add_surface(node, surface, center_xy, half_size_m: float = 2.5, samples: int = 61) -> None:
    """The terrain as a triangle mesh over a square around ``center_xy`` (clipped to a heightmap's extent)."""
    import meshcat.geometry as g

    (x0, x1), (y0, y1) = surface.bounds_m()
    xs = np.linspace(max(center_xy[0] - half_size_m, x0), min(center_xy[0] + half_size_m, x1), samples)
    ys = np.linspace(max(center_xy[1] - half_size_m, y0), min(center_xy[1] + half_size_m, y1), samples)
    vertices = np.array([[x, y, surface.height(x, y)] for y in ys for x in xs])
    faces = []
    for j in range(samples - 1):
        for i in range(samples - 1):
            a, b = j * samples + i, j * samples + i + 1
            c, d = a + samples, b + samples
            faces += [[a, b, c], [b, d, c]]
    node.set_object(g.TriangularMeshGeometry(vertices, np.array(faces)),
                    g.MeshLambertMaterial(color=0xC8A46E, reflectivity=0.1))


def build_view_3d(vis, rover, surface, result, card: bool = True) -> list[str]:
    """The rover in its settled pose on the surface, with its contact points and reaction arrows, framed by the
    camera of :func:`frame_camera_3d`. Returns the legend's lines, drawn as a card in the scene when ``card`` (a
    page shows them as an overlay instead: :func:`.scene.legend_overlay`)."""
    import meshcat.geometry as g

    center = result.q[:3]
    ground = np.mean([w.contact_point_in_world_m for w in result.wheels], axis=0)
    offset = np.eye(4)
    offset[:3, 3] = -0.5 * (center + ground)  # midway between the chassis and its contacts: wheels and body in view
    world = vis["world"]
    world.set_transform(offset)  # Meshcat's orbit controls look at the origin: put the rover there
    links = add_rover(world, rover)
    set_rover(world, link_transforms(rover, result.q), links)
    add_surface(world["terrain"], surface, center[:2])
    frames = result.contacts.frames_in_world
    largest = max(max(abs(w.longitudinal_N), abs(w.lateral_N), abs(w.normal_N)) for w in result.wheels) or 1.0
    arrow_m = round(VIEW_ARROW_SIZES * rover_extent_m(rover), 2)
    scale = arrow_m / largest
    lifted = []
    for k, wheel in enumerate(result.wheels):
        point = np.asarray(wheel.contact_point_in_world_m)
        contact = np.eye(4)
        contact[:3, 3] = point
        colour = 0xD32F2F if wheel.in_contact else 0x9E9E9E  # a lifted wheel's rim point: grey, its gap drawn
        world["contacts"][wheel.joint].set_object(g.Sphere(0.02), g.MeshLambertMaterial(color=colour))
        world["contacts"][wheel.joint].set_transform(contact)
        if not wheel.in_contact:  # the gap: a 2 cm grey bar from the ground, along its normal, up to the rim
            below = point - wheel.gap_m * frames[k][:, 2]
            bar = np.eye(4)
            bar[2, 3] = 0.5  # the unit box from z = 0 to 1, then scaled to the gap
            world["gaps"][wheel.joint].set_object(g.Box([0.02, 0.02, 1.0]), g.MeshLambertMaterial(color=0x616161))
            world["gaps"][wheel.joint].set_transform(arrow_transform_3d(below, frames[k][:, 2], wheel.gap_m) @ bar)
            lifted.append(f"{wheel.joint}: lifted, gap {wheel.gap_m * 1e3:.0f} mm")
        for column, name in enumerate(("longitudinal", "lateral", "normal")):
            value = getattr(wheel, f"{name}_N")
            node = world["forces"][wheel.joint][name]
            add_arrow(node, COLORS[name])
            direction = frames[k][:, column] * (1.0 if value >= 0 else -1.0)
            node.set_transform(arrow_transform_3d(point, direction, abs(value) * scale))
    lines = [f"{result.rover}: 3-D observative reactions", f"{result.terrain}, heading {result.heading_deg:.3g} deg",
             f"arrow {arrow_m:g} m = {largest:.0f} N", "blue long., orange lateral, green normal",
             *(lifted or ["every wheel touches (red points)"])]
    if card:
        add_legend(vis, lines, position=(0.0, -1.2, 1.2), width_m=0.9)
    frame_camera_3d(vis, rover, VIEW_FRAMING)
    return lines


CAMERA_DIRECTION = np.array([0.6, -0.9, 0.5])
"""From the rover toward the 3-D views' camera, a unit vector once normalised (world frame, REP 103: ahead-right
and above of a rover heading +x). Meshcat's rotated camera frame holds a world (x, y, z) as (x, z, -y)."""


VIEW_FRAMING = (1.2, 1.0)
"""The 3-D view's camera distance: (times the rover's size, at least [m]); the rover spans about a third of the
view's width, its arrows (:data:`VIEW_ARROW_SIZES` of its size) in view."""
PLAYBACK_FRAMING = (1.67, 1.8)
"""The 3-D playback's camera distance, farther than the view's: the legend card and the path share the view."""
VIEW_ARROW_SIZES = 0.6
"""The 3-D view's largest reaction arrow, in rover sizes (:func:`.scene.rover_extent_m`)."""


def camera_distance_3d_m(rover, framing=PLAYBACK_FRAMING) -> float:
    """How far a 3-D scene's camera sits from the rover [m]: ``framing[0]`` times its size
    (:func:`.scene.rover_extent_m`), at least ``framing[1]``."""
    from .scene import rover_extent_m

    return max(framing[1], framing[0] * rover_extent_m(rover))


def frame_camera_3d(vis, rover, framing=PLAYBACK_FRAMING) -> float:
    """Put the camera at :func:`camera_distance_3d_m` along :data:`CAMERA_DIRECTION` from Meshcat's origin (where
    the rover is placed; the orbit controls look there). Returns the distance [m]."""
    distance = camera_distance_3d_m(rover, framing)
    camera = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION) * distance
    vis["/Cameras/default"].set_transform(np.eye(4))
    vis["/Cameras/default/rotated/<object>"].set_property("position", [camera[0], camera[2], -camera[1]])
    return distance
