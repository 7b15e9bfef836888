"""One scene builder and one playback builder for both root joints, each taking a surface.

:func:`build_view` draws an observative result (the rover at rest or moving, its contact points, a lifted wheel's
gap, and one arrow per reaction component), :func:`build_playback` animates a run (the rover's links and each
wheel's soil force, one arrow per component). Both read the contact geometry from the one contact layer
(:func:`rover_pin.contact.contact_geometry`): points and frames (t, n) on the planar root, (t, l, n) on the free
flyer, so the arrows are drawn by the same code on both. What differs between the roots is how the scene is framed,
and it is one :class:`Stage` per root (:data:`STAGES`):

* the planar root is seen from the side (the plane of motion), over a 2 m wide strip of the terrain's x-z section,
  with the slip of each wheel shown by colour in the playback;
* the free flyer is seen from ahead-right and above, over a square patch of the surface, with the COM's path.

Scene paths (used by the browser tests): ``world/rover/<link>``, ``world/terrain``, ``world/contacts/<joint>`` (red
where the wheel touches, grey where it is lifted), ``world/gaps/<joint>`` (a lifted wheel's gap),
``world/forces/<joint>/<component>`` (:attr:`Stage.names`), ``world/slip/<joint>/<band>`` (planar playback),
``world/path`` (3-D playback), and ``legend`` (a card, in the scene only with ``card``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .playback import animate
from .scene import (CAMERA_DIRECTION, SLIP_BANDS, SLIP_COLORS, add_arrow, add_legend, add_rover, add_surface,
                    add_terrain, arrow_transform_3d, camera_distance_3d_m, facing_rotation, frame_camera_3d,
                    link_transforms, rover_extent_m, set_rover, side_camera)

BLUE, ORANGE, GREEN = 0x1565C0, 0xEF6C00, 0x2E7D32
"""The arrows' colours: the tangential (longitudinal) component, the lateral one, the normal one."""


@dataclass(frozen=True)
class Stage:
    """How one root's scene is framed; the drawing itself is shared (:func:`build_view`, :func:`build_playback`).

    Attributes:
        names: The reaction components' node names, in the contact frames' column order.
        colours: Their arrows' colours.
        view_framing, playback_framing: The camera's distance (times the rover's size, at least [m]) for a page with
            an overlay legend and for a scene with a legend card.
    """

    names: tuple
    colours: tuple
    view_framing: tuple
    playback_framing: tuple


class PlanarStage(Stage):
    """The side view of the planar root (the paper's model): the camera on -y, the terrain's section as a strip."""

    playback_arrow_m = 0.5
    """Length of the longest force arrow [m] (the legend gives its force)."""

    def view_arrow_m(self, rover) -> float:
        """Length of the longest reaction arrow [m] (the legend gives its force)."""
        return 0.5

    def distance_m(self, rover, framing) -> float:
        """A side view's camera distance that frames the rover [m]: ``framing[0]`` times its length (wheelbase plus
        a wheel diameter), at least ``framing[1]``."""
        xs = [w.x_in_chassis_m for w in rover.wheels]
        radius = max(w.radius_m for w in rover.wheels)
        return max(framing[1], framing[0] * (max(xs) - min(xs) + 2 * radius))

    def view_world(self, vis, result):
        return _World(vis, float(result.q[0]))

    def view_ground(self, world, surface, result) -> None:
        x = float(result.q[0])
        add_terrain(world, surface, x - 2.0, x + 2.0)

    def view_legend(self, result, arrow_m: float, largest_N: float, lifted: list) -> list[str]:
        return [f"{result.rover}: observative reactions (planar)", f"accel {result.accel_m_s2:.3g} m/s², "
                f"slope {result.slope_deg:.3g} deg", f"arrow {arrow_m} m = {largest_N:.0f} N",
                "blue: tangential, green: normal", *lifted]

    def view_camera(self, vis, world, rover, result, lines, card: bool) -> None:
        if card:
            distance = self.distance_m(rover, self.playback_framing)
            add_legend(world, lines, position=(float(result.q[0]) - 0.6 * distance, 0.0, 0.95), width_m=0.8)
            side_camera(vis, (0.0, 0.3), distance)
        else:  # a page's overlay legend leaves the whole view to the rover: closer
            side_camera(vis, (0.0, 0.3), self.distance_m(rover, self.view_framing))

    def playback_world(self, vis, run):
        xs = run.q[:, 0]
        return _World(vis, 0.5 * (float(xs.min()) + float(xs.max())))

    def follow(self, run):
        """The world node's offset at sample k: minus the chassis position (x, and z from the start)."""
        z_ref = float(run.q[0, 1])

        def follow(k) -> np.ndarray:
            offset = np.eye(4)
            offset[0, 3], offset[2, 3] = -float(run.q[k, 0]), -(float(run.q[k, 1]) - z_ref)
            return offset

        return follow

    def playback_ground(self, world, surface, run) -> None:
        xs = run.q[:, 0]
        add_terrain(world, surface, float(xs.min()) - 2.0, float(xs.max()) + 2.0)

    def run_components(self, run) -> np.ndarray:
        """(samples, wheels, 2): F_t - R_c and F_n [N]."""
        return np.stack([run.traction_N - run.compaction_resistance_N, run.normal_N], axis=2)

    def playback_legend(self, run, arrow_m: float, largest_N: float) -> list[str]:
        return [f"{run.rover} on {run.soil.get('name', '')}", f"arrow {arrow_m} m = {largest_N:.0f} N",
                "blue: Ft - Rc, green: Fn", "slip: green < 0.05 < olive < 0.1 < amber",
                "       < 0.2 < orange < 0.4 < red"]

    def playback_card(self, vis, rover, lines) -> None:
        distance = self.distance_m(rover, self.playback_framing)
        add_legend(vis, lines, **legend_placement(distance))

    def playback_camera(self, vis, rover, card: bool) -> None:
        side_camera(vis, (0.0, 0.3), self.distance_m(rover, self.playback_framing if card else self.view_framing))

    def add_markers(self, world, rover) -> None:
        """The slip markers: one box per band and wheel, the band's shown (:func:`slip_markers`)."""
        import meshcat.geometry as g

        for wheel in rover.wheels:
            for band, color in enumerate(SLIP_COLORS):
                world["slip"][wheel.joint][str(band)].set_object(g.Box([0.06, 0.02, 0.06]),
                                                                 g.MeshLambertMaterial(color=color))

    def set_markers(self, target, rover, run, k: int, points) -> None:
        for w, wheel in enumerate(rover.wheels):
            band = min(int(np.searchsorted(SLIP_BANDS, abs(run.slip[k, w]))), len(SLIP_COLORS) - 1)
            above = np.eye(4)
            above[:3, 3] = points[w] + np.array([0.0, 0.0, 0.3 + wheel.radius_m * 2])
            for b in range(len(SLIP_COLORS)):
                place(target["slip"][wheel.joint][str(b)], above, [1.0, 1.0, 1.0] if b == band else [1e-3] * 3)


class FreeFlyerStage(Stage):
    """The view of the free-flyer root from ahead-right and above (:data:`.scene.CAMERA_DIRECTION`), over a square
    patch of the surface; the playback draws the COM's path."""

    view_arrow_sizes = 0.6
    """The view's largest reaction arrow, in rover sizes (:func:`.scene.rover_extent_m`)."""
    playback_arrow_m = 0.6

    def view_world(self, vis, result):
        center = result.q[:3]
        ground = np.mean([w.contact_point_in_world_m for w in result.wheels], axis=0)
        offset = np.eye(4)
        offset[:3, 3] = -0.5 * (center + ground)  # midway between the chassis and its contacts: all in view
        world = vis["world"]
        world.set_transform(offset)  # Meshcat's orbit controls look at the origin: put the rover there
        return world

    def view_arrow_m(self, rover) -> float:
        return round(self.view_arrow_sizes * rover_extent_m(rover), 2)

    def view_ground(self, world, surface, result) -> None:
        add_surface(world["terrain"], surface, result.q[:2])

    def view_legend(self, result, arrow_m: float, largest_N: float, lifted: list) -> list[str]:
        return [f"{result.rover}: 3-D observative reactions", f"{result.terrain}, heading {result.heading_deg:.3g} deg",
                f"arrow {arrow_m:g} m = {largest_N:.0f} N", "blue long., orange lateral, green normal",
                *(lifted or ["every wheel touches (red points)"])]

    def view_camera(self, vis, world, rover, result, lines, card: bool) -> None:
        if card:
            add_legend(vis, lines, position=(0.0, -1.2, 1.2), width_m=0.9)
        frame_camera_3d(vis, rover, self.view_framing)

    def playback_world(self, vis, run):
        world = vis["world"]
        world.set_transform(self.follow(run)(0))
        return world

    def follow(self, run):
        """The world node's offset at sample k: minus the COM."""
        path = run.com_in_world_m

        def follow(k) -> np.ndarray:
            offset = np.eye(4)
            offset[:3, 3] = -path[k]
            return offset

        return follow

    def playback_ground(self, world, surface, run) -> None:
        import meshcat.geometry as g

        path = run.com_in_world_m
        middle = 0.5 * (path.min(axis=0) + path.max(axis=0))
        span = float(np.max(path.max(axis=0)[:2] - path.min(axis=0)[:2]))
        add_surface(world["terrain"], surface, middle[:2], half_size_m=max(2.5, 0.5 * span + 1.5))
        world["path"].set_object(g.Line(g.PointsGeometry(path.T.astype(np.float32)),
                                        g.LineBasicMaterial(color=0x6A1B9A, linewidth=3)))

    def run_components(self, run) -> np.ndarray:
        """(samples, wheels, 3): F_t - R_c, F_y and F_n [N]."""
        return np.stack([run.traction_N - run.compaction_resistance_N, run.lateral_N, run.normal_N], axis=2)

    def playback_legend(self, run, arrow_m: float, largest_N: float) -> list[str]:
        return [f"{run.rover} on {run.soil.get('name', '')} (3-D run)", f"arrow {arrow_m} m = {largest_N:.0f} N",
                "blue Ft - Rc, orange Fy, green Fn", "purple: path of the COM"]

    def playback_card(self, vis, rover, lines) -> None:
        """The legend up and to the left of the rover in the camera's view, facing it, a third of the view wide."""
        distance = camera_distance_3d_m(rover, self.playback_framing) / float(np.linalg.norm(CAMERA_DIRECTION))
        rotation = facing_rotation(CAMERA_DIRECTION)
        right, up = rotation[:, 0], rotation[:, 1]
        add_legend(vis, lines, position=tuple(-0.5 * distance * right + 0.42 * distance * up),
                   width_m=0.7 * distance, facing=tuple(CAMERA_DIRECTION))

    def playback_camera(self, vis, rover, card: bool) -> None:
        frame_camera_3d(vis, rover, self.playback_framing if card else self.view_framing)  # an overlay frees it

    def add_markers(self, world, rover) -> None:
        """No markers (the path shows the motion)."""

    def set_markers(self, target, rover, run, k: int, points) -> None:
        """No markers."""


STAGES = {
    False: PlanarStage(("tangential", "normal"), (BLUE, GREEN), view_framing=(1.2, 0.7), playback_framing=(1.6, 1.0)),
    True: FreeFlyerStage(("longitudinal", "lateral", "normal"), (BLUE, ORANGE, GREEN), view_framing=(1.2, 1.0),
                         playback_framing=(1.67, 1.8)),
}
"""The two roots' stages by ``rover.spatial``: the one place the views choose between them."""


def build_view(vis, rover, surface, result, card: bool = True) -> list[str]:
    """The rover in its settled pose on the surface, with its contact points (grey with its gap where a wheel is
    lifted) and one arrow per reaction component, framed by its root's :class:`Stage`. Returns the legend's lines,
    drawn as a card in the scene when ``card`` (a page shows them as an overlay instead:
    :func:`.scene.legend_overlay`)."""
    import meshcat.geometry as g

    stage = STAGES[bool(rover.spatial)]
    world = stage.view_world(vis, result)
    links = add_rover(world, rover)
    set_rover(world, link_transforms(rover, result.q), links)
    stage.view_ground(world, surface, result)
    frames = result.kinematics.frames_in_world  # (wheels, 3, components)
    values = np.array([[w.tangential_N, w.lateral_N, w.normal_N] if w.lateral_N is not None
                       else [w.tangential_N, w.normal_N] for w in result.wheels])
    largest = float(np.abs(values).max()) or 1.0
    arrow_m = stage.view_arrow_m(rover)
    lifted = []
    for k, wheel in enumerate(result.wheels):
        point = np.asarray(wheel.contact_point_in_world_m, dtype=float)
        contact = np.eye(4)
        contact[:3, 3] = point
        colour = 0xD32F2F if wheel.in_contact else 0x9E9E9E  # a lifted wheel's rim point: grey, its gap drawn
        world["contacts"][wheel.joint].set_object(g.Sphere(0.02), g.MeshLambertMaterial(color=colour))
        world["contacts"][wheel.joint].set_transform(contact)
        if not wheel.in_contact:  # the gap: a 2 cm grey bar from the ground, along its normal, up to the rim
            normal = frames[k][:, -1]
            bar = np.eye(4)
            bar[2, 3] = 0.5  # the unit box from z = 0 to 1, then scaled to the gap
            world["gaps"][wheel.joint].set_object(g.Box([0.02, 0.02, 1.0]), g.MeshLambertMaterial(color=0x616161))
            world["gaps"][wheel.joint].set_transform(
                arrow_transform_3d(point - wheel.gap_m * normal, normal, wheel.gap_m) @ bar)
            lifted.append(f"{wheel.joint}: lifted, gap {wheel.gap_m * 1e3:.0f} mm")
        _arrows(world["forces"][wheel.joint], stage, point, frames[k], values[k], arrow_m / largest, create=True)
    lines = stage.view_legend(result, arrow_m, largest, lifted)
    stage.view_camera(vis, world, rover, result, lines, card)
    return lines


def build_playback(vis, rover, surface, run, speed: float = 1.0, fps: float = 25.0,
                   card: bool = True) -> tuple[int, list[str]]:
    """The run as a Meshcat animation (time slider): the links, one arrow per soil force component, the rover kept
    in view. The camera stays where Meshcat's orbit controls put it (looking at the origin), and the ``world`` node
    moves under it with the rover (:meth:`PlanarStage.follow`, :meth:`FreeFlyerStage.follow`), so the rover stays
    framed however far it travels. The legend is a card in the scene with ``card`` (a page shows it as an overlay
    instead). Returns (the number of animation frames, the legend's lines)."""
    from ..contact import contact_geometry

    if not run.t.size:
        raise InputError("the run file holds no samples to play")
    stage = STAGES[bool(rover.spatial)]
    follow = stage.follow(run)
    world = stage.playback_world(vis, run)
    links = add_rover(world, rover)
    stage.playback_ground(world, surface, run)
    values = stage.run_components(run)  # (samples, wheels, components)
    largest = float(max(np.abs(values).max(), 1.0))
    scale = stage.playback_arrow_m / largest
    for wheel in rover.wheels:
        for name, colour in zip(stage.names, stage.colours):
            add_arrow(world["forces"][wheel.joint][name], colour)
    stage.add_markers(world, rover)
    lines = stage.playback_legend(run, stage.playback_arrow_m, largest)
    if card:
        stage.playback_card(vis, rover, lines)
    data = rover.new_data()

    def apply(target, k):
        transforms = link_transforms(rover, run.q[k])
        for link in links:
            if link in transforms:
                target["rover"][link].set_transform(transforms[link])
        geometry = contact_geometry(rover, surface, run.q[k], data)
        for w, wheel in enumerate(rover.wheels):
            _arrows(target["forces"][wheel.joint], stage, geometry.points_in_world_m[w], geometry.frames_in_world[w],
                    values[k, w], scale)
        stage.set_markers(target, rover, run, k, geometry.points_in_world_m)

    apply(world, 0)  # the static scene is the run's first state (what shows before the animation plays)
    vis["world"].set_transform(follow(0))
    stage.playback_camera(vis, rover, card)
    return animate(vis, run, follow, apply, fps, speed), lines


def _arrows(node, stage: Stage, point, frame, values, scale: float, create: bool = False) -> None:
    """One arrow per component at the contact ``point`` (3,), along the frame's column (3, c) signed by its value
    [N], ``scale`` [m/N] long."""
    for column, (name, colour) in enumerate(zip(stage.names, stage.colours)):
        if create:
            add_arrow(node[name], colour)
        value = float(values[column])
        direction = frame[:, column] * (1.0 if value >= 0 else -1.0)
        place(node[name], arrow_transform_3d(point, direction, 1.0), [1.0, 1.0, max(abs(value) * scale, 1e-6)])


def place(node, transform, scale_vec) -> None:
    """Place and scale a node: animation frames get a scale track (an animation records a node's position and
    quaternion from its 4x4, so a scale inside it would be lost, and would bend the quaternion); the static scene
    gets the scale inside the 4x4 (Meshcat's static set_property('scale') is ignored by the viewer, while it
    decomposes a scaled matrix)."""
    from meshcat.animation import AnimationFrameVisualizer

    if isinstance(node, AnimationFrameVisualizer):
        node.set_transform(transform)
        node.set_property("scale", "vector3", list(scale_vec))
    else:
        node.set_transform(transform @ np.diag([*scale_vec, 1.0]))


def legend_placement(distance_m: float) -> dict:
    """Where the legend goes in the side view of :func:`.scene.side_camera` at ``distance_m``: above the rover
    toward the left, a third of the view wide so that its text reads at the default zoom, tilted to face the
    camera."""
    from .scene import camera_height

    width = 0.65 * distance_m  # its right edge left of the rear wheel's slip marker
    return {"position": (-0.64 * distance_m, 0.0, 0.3 + 0.36 * distance_m), "width_m": width,
            "facing": (0.0, -distance_m, camera_height(distance_m))}


class _World:
    """The 'world' node, offset so that the region of interest (at x_center [m]) sits at Meshcat's origin (its
    orbit controls always look at the origin). World coordinates are used below it unchanged."""

    def __init__(self, vis, x_center: float):
        self.node = vis["world"]
        offset = np.eye(4)
        offset[0, 3] = -x_center
        self.node.set_transform(offset)

    def __getitem__(self, key):
        return self.node[key]
