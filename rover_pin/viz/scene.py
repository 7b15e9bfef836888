"""Meshcat scenes: the rover from its URDF shapes, the terrain, contact points, force arrows, a legend, the camera.

Meshcat is z-up like REP 103, so world coordinates go in unchanged. Scene paths (used by the browser tests):
``rover/<link>`` (one node per link, with its visual shapes as children), ``terrain``, ``contacts/<joint>``,
``forces/<joint>/tangential`` and ``.../normal`` (arrows of unit length along +z, scaled by the force),
``slip/<joint>/<band>`` (slip shown by colour), and ``legend``.

The legend is a card in the scene for the live viewer (``view`` with its Meshcat server), and a screen-space
overlay for a page (``view --html``, ``POST /view``, the design page): :func:`legend_overlay` adds it to the exported
HTML as a box fixed at the page's top left, which reads at any zoom and never turns with the camera.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from ..model import Rover
from ..terrain import Plane, Surface

SLIP_BANDS = (0.05, 0.1, 0.2, 0.4, 1.01)
SLIP_COLORS = (0x2E7D32, 0x9E9D24, 0xF9A825, 0xEF6C00, 0xC62828)


def _rgba_to_hex(rgba) -> int:
    r, g, b = (int(255 * float(c)) for c in list(rgba)[:3])
    return (r << 16) + (g << 8) + b


def _shape(geometry, urdf_dir: Path | None, package_dirs=None):
    """A meshcat geometry and the rotation that lays it out like the URDF's (meshcat cylinders run along y)."""
    import meshcat.geometry as g

    from ..meshes import resolve_mesh

    if geometry.kind == "box":
        return g.Box(list(geometry.size_m)), np.eye(4)
    if geometry.kind == "cylinder":
        lay = np.eye(4)
        lay[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # y (meshcat) -> z (URDF)
        return g.Cylinder(float(geometry.length_m), float(geometry.radius_m)), lay
    if geometry.kind == "sphere":
        return g.Sphere(float(geometry.radius_m)), np.eye(4)
    if geometry.kind == "mesh":
        path = resolve_mesh(geometry.filename, urdf_dir, package_dirs)
        loader = {".obj": g.ObjMeshGeometry, ".stl": g.StlMeshGeometry, ".dae": g.DaeMeshGeometry}.get(
            path.suffix.lower()) if path is not None else None
        if loader is not None:
            scale = np.eye(4)
            scale[:3, :3] = np.diag(geometry.scale)
            return loader.from_file(str(path)), scale
    return None, None


def rover_shapes(rover: Rover):
    """(link, origin 4x4, geometry, colour) for every visual shape, falling back to collision shapes per link."""
    from ..urdf import parse_urdf

    description = rover.description or parse_urdf(rover.urdf_text.encode("utf-8"), rover.path)
    urdf_dir = Path(rover.path).resolve().parent if rover.path and Path(rover.path).exists() else None
    shapes = []
    for link in description.links:
        found = []
        for source, default_color in ((link.visuals, 0x8899AA), (link.collisions, 0x99AABB)):
            for element in source:
                geometry, lay = _shape(element.geometry, urdf_dir, rover.package_dirs)
                if geometry is None:
                    continue
                color = _rgba_to_hex(element.rgba) if element.rgba is not None else default_color
                found.append((link.name, element.origin @ lay, geometry, color))
            if found:
                break
        shapes.extend(found)
    return shapes


def unresolved_meshes(rover: Rover) -> list[str]:
    """The URDF's visual and collision mesh names that cannot be found (:func:`rover_pin.meshes.resolve_mesh`): the
    scene draws those links from another shape or leaves them out."""
    from ..meshes import missing_meshes
    from ..urdf import parse_urdf

    description = rover.description or parse_urdf(rover.urdf_text.encode("utf-8"), rover.path)
    urdf_dir = Path(rover.path).resolve().parent if rover.path and Path(rover.path).exists() else None
    names = [e.geometry.filename for link in description.links for e in (*link.visuals, *link.collisions)
             if e.geometry.kind == "mesh"]
    return missing_meshes(names, urdf_dir, rover.package_dirs)


def link_transforms(rover: Rover, q) -> dict:
    """World placement (4x4) of every link frame at configuration q (Pinocchio frame kinematics)."""
    import pinocchio as pin

    model, data = rover.model, rover.new_data()
    pin.framesForwardKinematics(model, data, q)
    out = {}
    for frame_id, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.BODY:
            out[frame.name] = data.oMf[frame_id].homogeneous.copy()
    return out


def add_rover(vis, rover: Rover, opacity: float = 0.55) -> list[str]:
    """The rover's shapes under rover/<link>; semi-transparent so that the contact forces inside show."""
    import meshcat.geometry as g

    links = []
    for k, (link, origin, geometry, color) in enumerate(rover_shapes(rover)):
        node = vis["rover"][link][f"shape{k}"]
        node.set_object(geometry, g.MeshLambertMaterial(color=color, reflectivity=0.4, opacity=opacity,
                                                        transparent=opacity < 1.0))
        node.set_transform(origin)
        links.append(link)
    return sorted(set(links))


def set_rover(vis, transforms: dict, links) -> None:
    for link in links:
        if link in transforms:
            vis["rover"][link].set_transform(transforms[link])


def add_terrain(vis, terrain: Surface, x_lo: float, x_hi: float, width_m: float = 2.0) -> None:
    """The ground between x_lo and x_hi [m]: a slab for a slope, a ribbon mesh for a profile."""
    import meshcat.geometry as g

    material = g.MeshLambertMaterial(color=0xC8A46E, reflectivity=0.1)
    if isinstance(terrain, Plane):
        theta = math.radians(terrain.slope_deg)
        length = (x_hi - x_lo) / math.cos(theta)
        vis["terrain"].set_object(g.Box([length, width_m, 0.02]), material)
        center = 0.5 * (x_lo + x_hi)
        transform = np.eye(4)
        transform[:3, :3] = [[math.cos(theta), 0, -math.sin(theta)], [0, 1, 0], [math.sin(theta), 0, math.cos(theta)]]
        transform[:3, 3] = [center, 0.0, math.tan(theta) * center]
        transform[:3, 3] -= transform[:3, 2] * 0.01
        vis["terrain"].set_transform(transform)
        return
    lo, hi = terrain.x_range_m()
    xs = np.linspace(max(x_lo, lo), min(x_hi, hi), 400)
    zs = terrain.height(xs)
    vertices = np.array([[x, y, z] for x, z in zip(xs, zs) for y in (-width_m / 2, width_m / 2)])
    faces = []
    for k in range(len(xs) - 1):
        a, b, c, d = 2 * k, 2 * k + 1, 2 * k + 2, 2 * k + 3
        faces += [[a, c, b], [b, c, d]]
    vis["terrain"].set_object(g.TriangularMeshGeometry(vertices, np.array(faces)), material)


def add_arrow(node, color: int) -> None:
    """A unit arrow along +z from the node's origin (shaft and head); scale it along z to show a force."""
    import meshcat.geometry as g

    material = g.MeshLambertMaterial(color=color)
    shaft, head = np.eye(4), np.eye(4)
    rot = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    shaft[:3, :3] = rot
    shaft[:3, 3] = [0, 0, 0.4]
    head[:3, :3] = rot
    head[:3, 3] = [0, 0, 0.9]
    node["shaft"].set_object(g.Cylinder(0.8, 0.012), material)
    node["shaft"].set_transform(shaft)
    node["head"].set_object(g.Cylinder(0.2, radiusTop=0.0, radiusBottom=0.035), material)
    node["head"].set_transform(head)


def arrow_transform(origin_xz, direction_xz, length_m: float) -> tuple[np.ndarray, list]:
    """(4x4 placing a +z unit arrow at origin along direction in the x-z plane, scale vector for its length)."""
    dx, dz = direction_xz
    angle = math.atan2(dx, dz)  # rotation about y taking +z to (dx, dz)
    transform = np.eye(4)
    transform[:3, :3] = [[math.cos(angle), 0, math.sin(angle)], [0, 1, 0], [-math.sin(angle), 0, math.cos(angle)]]
    transform[:3, 3] = [origin_xz[0], 0.0, origin_xz[1]]
    return transform, [1.0, 1.0, max(length_m, 1e-6)]


def add_legend(vis, lines, position=(0.0, 0.0, 1.0), width_m=1.2, facing=(0.0, -1.0, 0.0)) -> None:
    """A text panel (rendered by matplotlib into a texture) whose face looks along ``facing`` (toward the camera,
    world frame), upright: its text runs horizontally."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import meshcat.geometry as g

    fig = plt.figure(figsize=(4.8, 0.35 * len(lines) + 0.2), dpi=200)
    for k, line in enumerate(lines):
        fig.text(0.03, 1 - (k + 0.8) / (len(lines) + 0.3), line, fontsize=11, family="monospace")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", facecolor="white")
    plt.close(fig)
    height = width_m * (0.35 * len(lines) + 0.2) / 4.8
    texture = g.ImageTexture(image=g.PngImage(buffer.getvalue()))
    vis["legend"].set_object(g.Box([width_m, height, 0.002]), g.MeshBasicMaterial(map=texture))
    transform = np.eye(4)
    transform[:3, :3] = facing_rotation(facing)
    transform[:3, 3] = position
    vis["legend"].set_transform(transform)


LEGEND_ID = "rover-pin-legend"
"""The id of the legend overlay's element in an exported page (the design page writes into it)."""


def legend_overlay(page_html: str, lines) -> str:
    """The exported Meshcat page with ``lines`` as a screen-space legend: an HTML box fixed at the top left, in
    the page's own font, over the canvas (clicks pass through it to the orbit controls)."""
    import html

    box = (f'<div id="{LEGEND_ID}" style="position: fixed; left: 8px; top: 8px; z-index: 10; padding: 6px 10px; '
           'background: rgba(255, 255, 255, 0.9); border: 1px solid #999; font: 13px/1.4 sans-serif; '
           'color: #222; pointer-events: none; white-space: pre">' + "\n".join(html.escape(line) for line in lines)
           + "</div>")
    at = page_html.rfind("</body>")
    return page_html[:at] + box + page_html[at:] if at >= 0 else page_html + box


def rover_extent_m(rover: Rover) -> float:
    """The rover's size for framing a view [m]: the larger of its wheelbase and its track (wheel centres, chassis
    frame), plus one wheel diameter."""
    xs = [w.x_in_chassis_m for w in rover.wheels]
    ys = [w.y_in_chassis_m for w in rover.wheels]
    return max(max(xs) - min(xs), max(ys) - min(ys)) + 2 * max(w.radius_m for w in rover.wheels)


def facing_rotation(facing) -> np.ndarray:
    """The rotation whose z axis is ``facing`` (normalised) and whose x axis is horizontal: a panel that faces a
    camera along ``facing`` with its text upright (x right, y up on screen)."""
    normal = np.asarray(facing, float) / np.linalg.norm(facing)
    right = np.cross([0.0, 0.0, 1.0], normal)
    right /= np.linalg.norm(right)
    return np.column_stack([right, np.cross(normal, right), normal])


def side_camera(vis, target_xz=(0.0, 0.3), distance_m: float = 3.0) -> None:
    """Side view: the camera on -y, looking at the rover (Meshcat's camera frame is y-up inside 'rotated')."""
    transform = np.eye(4)
    transform[:3, 3] = [target_xz[0], 0.0, target_xz[1]]
    vis["/Cameras/default"].set_transform(transform)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [0.0, camera_height(distance_m), distance_m])


def camera_height(distance_m: float) -> float:
    """Height of the side camera above its target [m], at a horizontal distance ``distance_m``."""
    return 0.4 + 0.25 * distance_m


# --- the free flyer's scene: a surface patch, arrows in 3-D, a camera ahead-right and above ---------------------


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


CAMERA_DIRECTION = np.array([0.6, -0.9, 0.5])
"""From the rover toward the 3-D views' camera, a unit vector once normalised (world frame, REP 103: ahead-right
and above of a rover heading +x). Meshcat's rotated camera frame holds a world (x, y, z) as (x, z, -y)."""


def camera_distance_3d_m(rover, framing) -> float:
    """How far a 3-D scene's camera sits from the rover [m]: ``framing[0]`` times its size
    (:func:`rover_extent_m`), at least ``framing[1]``."""
    return max(framing[1], framing[0] * rover_extent_m(rover))


def frame_camera_3d(vis, rover, framing) -> float:
    """Put the camera at :func:`camera_distance_3d_m` along :data:`CAMERA_DIRECTION` from Meshcat's origin (where
    the rover is placed; the orbit controls look there). Returns the distance [m]."""
    distance = camera_distance_3d_m(rover, framing)
    camera = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION) * distance
    vis["/Cameras/default"].set_transform(np.eye(4))
    vis["/Cameras/default/rotated/<object>"].set_property("position", [camera[0], camera[2], -camera[1]])
    return distance
