"""Rest poses of a rigid rover (no passive joint) at many places at once, vectorised over the poses.

A rigid rover's wheel centres, wheel axes and centre of mass are fixed in its chassis frame (the wheels' spin moves
none of them), so a pose is the chassis origin's (x, y) and yaw, given, and its height z, roll and pitch, sought
(the rotation is R = Rz(yaw) Ry(pitch) Rx(roll), :func:`rover_pin.contact.root_configuration`'s). Each wheel's
gap is the height of its rim's lowest point above the surface, as :mod:`rover_pin.contact` defines it.

**The rest pose** minimises the potential energy M g z_COM subject to every gap >= 0. Its minimum is a vertex of
the feasible set: three wheels on the ground (or every wheel, where the ground lets them all touch). So the pose is
found exactly, without an optimiser: Newton puts each triple of wheels on the ground, the triples whose other wheels
stay above it (or on it, within the touch tolerance: they join the stance, and Gauss-Newton then shares the round-off
among all the touching wheels) and whose triangle the COM is over (seen along gravity) are the candidates, and the
one with the lowest COM is the rest pose; where the ground lets every wheel
touch (all gaps within the touch tolerance, :func:`rover_pin.contact.touch_tolerances_m`, after Gauss-Newton on all
of them), the stance is every wheel. No candidate: the rover cannot stand there.

**One contact per wheel.** A wheel's contact point is the fixed point of "the rim's point lowest along the normal
at the contact". Where the ground curves more sharply than the rim (the foot of a step or a cliff), the rim meets
the ground at two places, the iteration jumps between them and never settles: that wheel's gap is then NaN, the
triple is no candidate, and a pose that has no other is flagged ``two_contacts`` (the one-contact model does not
hold there), not "cannot stand".
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from .tree import cross3

NEWTON_ITERATIONS = 20
"""Newton's iterations per triple at most. Three to six put a triple on the ground (the rest poses of the map
benchmark and of a DEM with a cliff are the same with 12 as with 60); a pose still going after 20 wanders where a
wheel's contact jumps between two places, and used to cost the rest of a map's time there."""

HALVINGS = 16
"""Newton's step is halved at most this many times (to 1.5e-5 of it) before the pose counts as converged or stuck."""

NEWTON_RIM_ITERATIONS = 10
"""At most this many iterations of the contact normals per gap evaluation inside Newton (from the last step's
normals, one to three settle them); the final gaps iterate up to 30."""

NEWTON_RIM_TOLERANCE = 1e-9
"""The normals' fixed-point tolerance of the gaps Newton puts on the ground (:meth:`RigidPoses._rim`): their error
is below 1e-18 r, far below Newton's 1e-13 m, and the contact points, within 1e-9 r, only decide which wheels
touch and whether the COM is over them; the reactions' contact geometry is iterated to 1e-13."""


def rigid(rover) -> bool:
    """Whether :class:`RigidPoses` applies: a 3-D rover of three wheels or more without passive joints."""
    return bool(rover.spatial) and not rover.passive_joints and len(rover.wheels) >= 3


def vectorised(surface) -> bool:
    """Whether the surface evaluates arrays of points (heights, gradients, signed distances)."""
    return all(hasattr(surface, name) for name in ("heights", "gradients", "signed_distances_m"))


@dataclass(frozen=True)
class Poses:
    """Rest poses (arrays over N poses).

    Attributes:
        z_m, roll_rad, pitch_rad: (N,) the chassis origin's height and its roll and pitch.
        stance: (N, n_wheels) the wheels on the ground.
        gaps_m: (N, n_wheels) each wheel's gap [m] (within the touch tolerance for the stance).
        contact_points_m: (N, n_wheels, 3) each rim's point closest to the surface, world frame [m].
        contact_normals: (N, n_wheels, 3) the surface's unit upward normals there, world frame (the fixed point
            of :data:`NEWTON_RIM_TOLERANCE`: a start for the contact geometry's).
        stands: (N,) a rest pose was found (False: no three wheels can carry the rover there with the others above
            the ground; the other fields are then NaN).
        tips: (N,) no rest pose, though three wheels can touch with the others above the ground: the COM is beyond
            every such triangle, so the rover rolls over.
        two_contacts: (N,) no rest pose, and on some triple a wheel's rim would meet the ground at two places (see
            the module docstring).
    """

    z_m: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    stance: np.ndarray
    gaps_m: np.ndarray
    contact_points_m: np.ndarray
    contact_normals: np.ndarray
    stands: np.ndarray
    tips: np.ndarray
    two_contacts: np.ndarray


class RimContacts:
    """The contact points of wheel rims on a surface, over arrays (:meth:`contact_points`): what the rest poses of
    rigid (:class:`RigidPoses`) and articulated (:class:`rover_pin.articulated.ArticulatedPoses`) rovers share.
    Needs ``surface`` and ``radii_m`` (per wheel [m])."""

    def _surface(self, x, y):
        """(h [m], unit normals (..., 3)) at arrays of points: one pass over a heightmap's spline."""
        if hasattr(self.surface, "evaluate"):
            h, hx, hy = self.surface.evaluate(x, y)
        else:
            h, (hx, hy) = self.surface.heights(x, y), self.surface.gradients(x, y)
        m = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
        return h, m / np.sqrt(1.0 + hx * hx + hy * hy)[..., None]

    def _normals(self, x, y):
        return self._surface(x, y)[1]

    def _rim(self, centers, axes, normals=None, iterations: int = 30, radii=None, tolerance: float = 1e-13,
             unsettled_nan: bool = False):
        """(points, normals, gaps): :meth:`contact_points` and the points' signed distances to the surface, from
        the last evaluation of the fixed point (the height there, carried to the final point to first order: the
        two are within 1e-13 r). Each point iterates until its normal moves less than ``tolerance``; the gap is
        stationary along the rim at the contact point, so a normal off by d changes it by about r d^2 / 2 (1e-9:
        below 1e-18 r), while the point itself moves by r d. With ``unsettled_nan``, the gap of a point whose
        iteration has not settled after ``iterations`` is NaN (two contacts: the module docstring)."""
        shape = centers.shape
        radii = np.broadcast_to(self.radii_m if radii is None else radii, shape[:-1]).reshape(-1)
        centers, axes = centers.reshape(-1, 3), axes.reshape(-1, 3)

        def point(n, rows=slice(None)):
            a = axes[rows]
            w = n - np.sum(n * a, axis=-1, keepdims=True) * a
            return centers[rows] - radii[rows, None] * w / np.sqrt(np.sum(w * w, axis=-1, keepdims=True))

        n = self._normals(centers[:, 0], centers[:, 1]) if normals is None else normals.reshape(-1, 3).copy()
        p = point(n)
        h, new = self._surface(p[:, 0], p[:, 1])
        pending = np.flatnonzero(np.max(np.abs(new - n), axis=1) >= tolerance)
        n = new
        for _ in range(iterations - 1):
            if not pending.size:
                break
            p_now = point(n[pending], pending)
            h_now, n_now = self._surface(p_now[:, 0], p_now[:, 1])
            moved = np.max(np.abs(n_now - n[pending]), axis=1)
            p[pending], h[pending], n[pending] = p_now, h_now, n_now
            pending = pending[moved >= tolerance]  # (1e-15 is below the round-off of some points)
        final = point(n)
        unsettled = pending  # no fixed point: the rim meets the ground at two places (module docstring)
        # the surface at the final point from the last evaluation: h(P) = h(p) + grad h . (P - p), grad h = -n_xy / n_z
        height = h - (n[:, 0] * (final[:, 0] - p[:, 0]) + n[:, 1] * (final[:, 1] - p[:, 1])) / n[:, 2]
        if hasattr(self.surface, "evaluate"):
            gaps = (final[:, 2] - height) * n[:, 2]  # (z - h) / sqrt(1 + |grad h|^2), as signed_distance_m
        else:
            gaps = self.surface.signed_distances_m(final)
        if unsettled_nan:
            gaps[unsettled] = np.nan
        return final.reshape(shape), n.reshape(shape), gaps.reshape(shape[:-1])

    def contact_points(self, centers, axes, normals=None, iterations: int = 30, radii=None):
        """(points (..., 3) [m], normals (..., 3)): each rim's point closest to the surface and the normal there:
        :func:`rover_pin.contact.contact_point` over arrays (the normal at the rim point, iterated to a fixed
        point), from ``normals`` when given (a nearby pose's) instead of the normals below the centres."""
        return self._rim(centers, axes, normals, iterations, radii)[:2]


class RigidPoses(RimContacts):
    """The wheels and the COM of a rigid rover in its chassis frame, and its gaps and rest poses on a surface."""

    def __init__(self, rover, surface):
        import pinocchio as pin

        from .contact import touch_tolerances_m
        from .contact import root_configuration, wheel_axes_in_world

        if not rigid(rover):
            raise ValueError("RigidPoses needs a 3-D rover of three wheels or more without passive joints")
        data = rover.new_data()
        q = root_configuration(rover, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        pin.forwardKinematics(rover.model, data, q)
        self.rover, self.surface = rover, surface
        self.centers_in_chassis_m = np.array([data.oMi[w.joint_id].translation for w in rover.wheels])
        self.axes_in_chassis = np.array(wheel_axes_in_world(rover, data))
        self.radii_m = np.array([w.radius_m for w in rover.wheels])
        self.com_in_chassis_m = np.array(pin.centerOfMass(rover.model, data, q))
        self.tolerance_m = touch_tolerances_m(rover)

    @staticmethod
    def rotations(roll, pitch, yaw) -> np.ndarray:
        """(N, 3, 3) R = Rz(yaw) Ry(pitch) Rx(roll)."""
        cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
        out = np.empty(np.shape(roll) + (3, 3))
        out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -sp, cp * sr, cp * cr
        return out

    def wheels_in_world(self, x, y, yaw, u, wheels=None):
        """(centres (N, k, 3) [m], axes (N, k, 3)) of the ``wheels`` (default all) with u = (z, roll, pitch)."""
        rotation = self.rotations(u[:, 1], u[:, 2], yaw)
        origin = np.stack([x, y, u[:, 0]], axis=-1)
        chosen = slice(None) if wheels is None else wheels
        centers = origin[:, None, :] + np.einsum("nij,wj->nwi", rotation, self.centers_in_chassis_m[chosen])
        axes = np.einsum("nij,wj->nwi", rotation, self.axes_in_chassis[chosen])
        return centers, axes

    def gaps(self, x, y, yaw, u, normals=None, wheels=None, tolerance: float = 1e-13, iterations: int = 30,
             unsettled_nan: bool = False):
        """(gaps (N, k) [m], contact points (N, k, 3), normals (N, k, 3)) of the ``wheels`` (default all) at
        u = (z, roll, pitch) (N, 3); ``tolerance``, ``iterations`` and ``unsettled_nan`` of the normals' fixed
        point, as :meth:`_rim`."""
        centers, axes = self.wheels_in_world(x, y, yaw, u, wheels)
        radii = None if wheels is None else self.radii_m[wheels]
        points, normals, gaps = self._rim(centers, axes, normals, iterations, radii, tolerance, unsettled_nan)
        return gaps, points, normals

    def start(self, x, y) -> np.ndarray:
        """(N, 3): level, at the height where the lowest wheel's rim meets the ground under the origin."""
        lowest = float(np.max(self.radii_m - self.centers_in_chassis_m[:, 2]))
        return np.stack([self.surface.heights(x, y) + lowest, np.zeros_like(x), np.zeros_like(x)], axis=-1)

    def _jacobian(self, x, y, yaw, u, points, normals) -> np.ndarray:
        """(N, k, 3) d gaps / d u at the contact points (k wheels) with their normals: the rim point moves with the
        chassis (it is the rim's lowest point, so its sliding along the rim changes the gap only at second order),
        and at the ground a gap changes by n · dP: dP/dz = e_z; dP/d roll = x_chassis × (P - o); dP/d pitch =
        (Rz(yaw) e_y) × (P - o), R = Rz Ry Rx."""
        origin = np.stack([x, y, u[:, 0]], axis=-1)[:, None, :]
        lever = points - origin
        roll_axis = self.rotations(u[:, 1], u[:, 2], yaw)[:, :, 0][:, None, :]
        pitch_axis = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=-1)[:, None, :]
        return np.stack([normals[..., 2], np.sum(normals * cross3(roll_axis, lever), axis=-1),
                         np.sum(normals * cross3(pitch_axis, lever), axis=-1)], axis=-1)

    def put_on_ground(self, x, y, yaw, wheels, u=None, iterations: int = NEWTON_ITERATIONS, normals=None):
        """(u (N, 3), gaps (N, nw), contact points (N, nw, 3), normals there (N, nw, 3)): Newton on the gaps of
        ``wheels`` (minimum-norm least-squares steps with the Jacobian of :meth:`_jacobian`, halved until the
        residual falls), from ``u`` (default :meth:`start`) and the contact normals ``normals`` of a nearby pose
        (default those below the wheel centres). Newton's gaps iterate the contact normals at most
        :data:`NEWTON_RIM_ITERATIONS` times; at the end every wheel's gap is evaluated to its fixed point, NaN where
        it has none (two contacts)."""
        wheels = np.asarray(wheels)
        u = self.start(x, y) if u is None else np.array(u, dtype=float)
        others = np.setdiff1d(np.arange(len(self.radii_m)), wheels)
        warm = (None, None) if normals is None else (normals[:, wheels], normals[:, others])
        residual, points, normals = self.gaps(x, y, yaw, u, warm[0], wheels, NEWTON_RIM_TOLERANCE,
                                              NEWTON_RIM_ITERATIONS)
        active = np.ones(len(x), bool)
        for _ in range(iterations):
            active &= np.max(np.abs(residual), axis=1) >= 1e-13
            if not active.any():
                break
            idx = np.flatnonzero(active)
            jac = self._jacobian(x[idx], y[idx], yaw[idx], u[idx], points[idx], normals[idx])
            step = _newton_steps(jac, residual[idx])
            norm = np.linalg.norm(residual[idx], axis=1)
            improved = np.zeros(idx.size, bool)
            for _halving in range(HALVINGS):
                pending = np.flatnonzero(~improved)
                trial_u = u[idx[pending]] + step[pending]
                trial = self.gaps(x[idx[pending]], y[idx[pending]], yaw[idx[pending]], trial_u,
                                  normals[idx[pending]], wheels, NEWTON_RIM_TOLERANCE, NEWTON_RIM_ITERATIONS)
                better = np.linalg.norm(trial[0], axis=1) < norm[pending]
                chosen = idx[pending[better]]
                u[chosen], residual[chosen], points[chosen], normals[chosen] = (
                    trial_u[better], trial[0][better], trial[1][better], trial[2][better])
                improved[pending[better]] = True
                if improved.all():
                    break
                step[pending[~better]] *= 0.5
            active[idx[~improved]] = False  # no step lowers the residual: converged (or stuck)
        nw = len(self.radii_m)
        start = np.empty((len(x), nw, 3))
        start[:, wheels] = normals
        if others.size and warm[1] is not None:
            start[:, others] = warm[1]
        elif others.size:  # the normals below their centres
            centers = self.wheels_in_world(x, y, yaw, u, others)[0]
            start[:, others] = self._normals(centers[..., 0], centers[..., 1])
        gaps, rim, all_normals = self.gaps(x, y, yaw, u, start, None, NEWTON_RIM_TOLERANCE, unsettled_nan=True)
        return u, gaps, rim, all_normals

    def coms_in_world(self, x, y, yaw, u) -> np.ndarray:
        """(N, 3) the rover's COM [m]."""
        rotation = self.rotations(u[:, 1], u[:, 2], yaw)
        return np.stack([x, y, u[:, 0]], axis=-1) + rotation @ self.com_in_chassis_m

    @staticmethod
    def _over_triangle(points, com) -> np.ndarray:
        """(N,) whether the COM (N, 2+) is over the triangle of three contact points (N, 3, 2+), seen along gravity
        (world -z), its edges included (at the tipping point it is on one): its barycentric coordinates all >= -1e-9."""
        a, b, c = points[:, 0], points[:, 1], points[:, 2]
        area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            wa = ((b[:, 0] - com[:, 0]) * (c[:, 1] - com[:, 1]) - (b[:, 1] - com[:, 1]) * (c[:, 0] - com[:, 0])) / area
            wb = ((c[:, 0] - com[:, 0]) * (a[:, 1] - com[:, 1]) - (c[:, 1] - com[:, 1]) * (a[:, 0] - com[:, 0])) / area
            wc = 1.0 - wa - wb  # (inf - inf where the triangle is flat: NaN, and not over it)
            return (np.abs(area) > 0) & (np.minimum(np.minimum(wa, wb), wc) >= -1e-9)

    def rest(self, x, y, yaw) -> Poses:
        """The rest poses at chassis origins (x, y) [m] and headings yaw [rad] (arrays of N).

        Each triple of wheels is put on the ground first; where some triple's other wheels come within ten touch
        tolerances of the ground, every wheel may touch, and Gauss-Newton on all the gaps decides (all within the
        tolerance: the stance is every wheel)."""
        x, y, yaw = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, yaw))
        count, nw = x.size, len(self.radii_m)
        tolerance, every = self.tolerance_m, np.arange(nw)
        best_u, best_gaps = np.full((count, 3), np.nan), np.full((count, nw), np.nan)
        best_points, best_normals = np.full((count, nw, 3), np.nan), np.full((count, nw, 3), np.nan)
        best_stance = np.zeros((count, nw), bool)
        energy, rolls, unsettled = np.full(count, np.inf), np.zeros(count, bool), np.zeros(count, bool)
        near_all = np.zeros(count, bool) if nw > 3 else np.ones(count, bool)
        warm, warm_normals = None, None  # the first triple's pose and contact normals start the others (nearby:
        # the same place, tilted a little)
        for triple in combinations(range(nw), 3) if nw >= 3 else ():
            wheels = np.array(triple)
            others = np.setdiff1d(every, wheels)
            u, gaps, rim, normals = self.put_on_ground(x, y, yaw, wheels, warm, normals=warm_normals)
            if warm is None:
                found = np.isfinite(u).all(axis=1) & np.isfinite(normals).all(axis=(1, 2))
                warm = np.where(found[:, None], u, self.start(x, y))
                warm_normals = np.where(found[:, None, None], normals, np.array([0.0, 0.0, 1.0]))
            unsettled |= ~np.isfinite(gaps).all(axis=1)
            on = np.all(np.abs(gaps[:, wheels]) <= tolerance[wheels], axis=1)
            if others.size:  # the others above the ground, or on it within the tolerance (they join the stance)
                clear = np.all(gaps[:, others] >= -tolerance[others], axis=1)
                near_all |= on & np.all(np.abs(gaps[:, others]) <= 10 * tolerance[others], axis=1)
            else:
                clear = np.ones(count, bool)
            com = self.coms_in_world(x, y, yaw, u)
            height = com[:, 2]
            touching = on & clear & np.isfinite(height)
            over = touching & self._over_triangle(rim[:, wheels], com)
            rolls |= touching & ~over
            better = over & (height < energy)
            energy[better] = height[better]
            best_u[better], best_gaps[better], best_points[better] = u[better], gaps[better], rim[better]
            best_normals[better] = normals[better]
            best_stance[better] = np.abs(gaps[better]) <= tolerance
            best_stance[np.ix_(np.flatnonzero(better), wheels)] = True
        self._polish(x, y, yaw, best_u, best_gaps, best_points, best_normals, best_stance)
        if nw > 3 and near_all.any():
            idx = np.flatnonzero(near_all)
            u, gaps, rim, normals = self.put_on_ground(x[idx], y[idx], yaw[idx], every, warm[idx],
                                                       normals=warm_normals[idx])
            com = self.coms_in_world(x[idx], y[idx], yaw[idx], u)
            touching = np.all(np.abs(gaps) <= tolerance, axis=1)
            over = np.zeros(idx.size, bool)  # the COM over the support polygon: over some triangle of its wheels
            for triple in combinations(range(nw), 3):
                over |= self._over_triangle(rim[:, list(triple)], com)
            rolls[idx[touching & ~over]] = True
            touching &= over
            chosen = idx[touching]
            best_u[chosen], best_gaps[chosen], best_stance[chosen] = u[touching], gaps[touching], True
            best_points[chosen], best_normals[chosen] = rim[touching], normals[touching]
        stands = np.isfinite(best_u).all(axis=1)
        return Poses(best_u[:, 0], best_u[:, 1], best_u[:, 2], best_stance, best_gaps, best_points, best_normals,
                     stands, rolls & ~stands, unsettled & ~stands & ~rolls)

    def _polish(self, x, y, yaw, u, gaps, points, normals, stance) -> None:
        """Where more than three wheels (but not all) touch, Gauss-Newton on all of theirs (in place): the pose that
        shares a CAD export's round-off among them, as the all-wheel settle does."""
        nw = stance.shape[1]
        many = np.flatnonzero((stance.sum(axis=1) > 3) & (stance.sum(axis=1) < nw) & np.isfinite(u).all(axis=1))
        for pattern in np.unique(stance[many], axis=0) if many.size else ():
            members = many[np.all(stance[many] == pattern, axis=1)]
            polished, new_gaps, new_points, new_normals = self.put_on_ground(
                x[members], y[members], yaw[members], np.flatnonzero(pattern), u[members], normals=normals[members])
            keep = np.all(np.abs(new_gaps[:, pattern]) <= self.tolerance_m[pattern], axis=1) & np.all(
                new_gaps[:, ~pattern] > -self.tolerance_m[~pattern], axis=1)
            chosen = members[keep]
            u[chosen], gaps[chosen], points[chosen] = polished[keep], new_gaps[keep], new_points[keep]
            normals[chosen] = new_normals[keep]

    def configurations(self, x, y, yaw, poses: Poses) -> np.ndarray:
        """(N, nq) the Pinocchio configurations of rest poses (other joints neutral)."""
        from .contact import root_configuration

        return np.array([root_configuration(self.rover, a, b, z, r, p, c) for a, b, c, z, r, p in
                         zip(x, y, yaw, poses.z_m, poses.roll_rad, poses.pitch_rad)])


def rest_pose(rover, surface, x_m: float, y_m: float, yaw_rad: float):
    """(q, touching per wheel) of a rigid rover at rest (:class:`rover_pin.poses.RigidPoses`, the pose the maps
    use too), with the chassis and its wheels checked to be on the surface where it is known.

    Raises:
        TerrainError: The chassis or a wheel is off the terrain, or on a heightmap's holes.
        TerrainContactError: No three wheels carry the rover with the others above the ground.
    """
    from .errors import TerrainContactError

    poses = RigidPoses(rover, surface)
    surface.check_inside(x_m, y_m, "the chassis")
    level = poses.wheels_in_world(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]), poses.start([x_m], [y_m]))
    for wheel, center in zip(rover.wheels, level[0][0]):
        surface.check_inside(center[0], center[1], f"wheel {wheel.joint}")
    found = poses.rest([x_m], [y_m], [yaw_rad])
    if not found.stands[0]:
        level = poses.gaps(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]), poses.start([x_m], [y_m]))[0][0]
        why = ("the rover rolls over here: its centre of mass is over no triangle of three wheels on the ground (too "
               "steep across or along); move the rover" if found.tips[0] else
               "a wheel's rim would meet the ground at two places here (the foot of a step or a cliff, curved more "
               "sharply than the wheel), where one contact per wheel does not hold; move the rover"
               if found.two_contacts[0] else
               "no pose puts three wheels on the ground with the others above it (a terrain the rover cannot stand "
               "on here); move the rover or check the URDF")
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, level)}, why)
    q = poses.configurations([x_m], [y_m], [yaw_rad], found)[0]
    centers, _ = poses.wheels_in_world(np.array([x_m]), np.array([y_m]), np.array([yaw_rad]),
                                       np.array([[found.z_m[0], found.roll_rad[0], found.pitch_rad[0]]]))
    for wheel, center, point in zip(rover.wheels, centers[0], found.contact_points_m[0]):
        surface.check_inside(center[0], center[1], f"wheel {wheel.joint}")
        surface.check_solid(point[0], point[1], f"wheel {wheel.joint}")
    return q, found.stance[0].copy()


def _newton_steps(jac, residual) -> np.ndarray:
    """(N, 3) -J^+ r per pose: an LU solve where J is square and regular, the minimum-norm least-squares step
    (pseudo-inverse) elsewhere."""
    if jac.shape[1] == jac.shape[2]:
        regular = np.abs(np.linalg.det(jac)) > 1e-12 * np.prod(np.linalg.norm(jac, axis=2), axis=1)
        step = np.zeros((jac.shape[0], jac.shape[2]))
        if regular.any():
            step[regular] = -np.linalg.solve(jac[regular], residual[regular][:, :, None])[:, :, 0]
        if (~regular).any():
            step[~regular] = -np.einsum("nij,nj->ni", np.linalg.pinv(jac[~regular]), residual[~regular])
        return step
    return -np.einsum("nij,nj->ni", np.linalg.pinv(jac), residual)
