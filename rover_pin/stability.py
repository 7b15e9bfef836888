"""Static stability in 3-D: the support-polygon margin of a result, and the envelope of slopes over headings.

**Envelope.** A rover standing on a plane of slope s at heading psi (:mod:`rover_pin.terrain`) keeps its pose
relative to the plane, so its KKT matrix is that of flat ground; only gravity turns. In the rover's frame gravity is
g (-sin s cos phi, sin s sin phi, -cos s), with phi the rover's angle in the plane from the uphill direction (the
heading psi is the chassis x axis's yaw about world z, so tan phi = tan psi cos s), and every reaction is linear in
it (at rest, with the forward acceleration held at zero by the drive torque): three solves with unit gravity along
the rover's axes give every reaction at every slope and heading. A wheel lifts where its normal load reaches zero;
with a friction coefficient mu, it slips where |F| = mu N. The envelope is the first of these per heading. Where the model does not determine the normal loads
(a rigid chassis on four wheels), they are the equal-stiffness ones (:mod:`rover_pin.observative`), and the output says so.

**Tip-over.** With unilateral contact a lifted wheel is no failure: the rover rests on the others until its COM,
projected along gravity, leaves the support polygon. For a rover without passive joints, which keeps its flat pose
on the plane, that happens where the projected COM, c + h tan(s) (-cos phi, sin phi) in the plane (h the COM's
height above the contact points), crosses an edge of the contact points' convex hull: ``tip_over_slope_deg``, at
or beyond ``wheel_lift_slope_deg`` (a rigid four-wheeler with its COM centred across lifts its two uphill wheels
and tips at once, atan(b / h) across the slope; off centre it lifts one wheel first).

**Margin.** The distance [m] from the COM to the nearest edge of the support polygon (the convex hull of the contact
points of the stance: a lifted wheel supports nothing), both projected along the resultant of gravity and the inertial force -M a_com onto a plane normal to it;
> 0 inside. At rest that plane is horizontal: ``stability_margin_m`` is a horizontal distance, the one that reaches
zero when the rover tips. ``stability_margin_in_ground_plane_m`` is the same distance projected along the ground's
normal (the mean contact normal) instead, in the plane of the ground: the rover's own geometry, whatever the slope.
On a cross-slope s with the COM at height h above the ground and b across from the downhill edge, the first is
b cos s - h sin s, the second b. ``tip_over_margin_deg`` is the smallest rotation about a support edge that brings
the COM over it (along the same resultant), atan(b / h) - s there: how much steeper the rover may stand. The edge is named by its two wheels, in the order of a walk round the polygon that is
counter-clockwise seen from below the ground.
"""

from __future__ import annotations

import math

import numpy as np

from .kkt import assemble
from .observative import RESOLUTION, ObservativeProblem, ObservativeResult

G = 9.81


def support_margin(result: ObservativeResult, rover) -> dict:
    """The COM's distance to the support polygon's nearest edge [m] (see the module docstring)."""
    stance = [k for k, w in enumerate(result.wheels) if w.in_contact]  # a lifted wheel supports nothing
    points = np.array([result.wheels[k].contact_point_in_world_m for k in stance])
    accel = _com_acceleration(result)
    resultant = result.total_mass_kg * (result.gravity_in_world_m_s2 - accel)
    normal = np.mean([result.contacts.frames_in_world[k][:, 2] for k in stance], axis=0)
    along_resultant = _edge_distance(points, result.com_in_world_m, resultant)
    if along_resultant is None:
        return {"stability_margin_m": None, "stability_margin_edge": None, "tip_over_margin_deg": None,
                "stability_margin_in_ground_plane_m": None,
                "stability_margin_note": "the contact points are collinear: no support polygon"}
    in_ground = _edge_distance(points, result.com_in_world_m, normal)
    tip = support_margins(points[None], np.ones((1, len(stance)), bool), result.com_in_world_m[None],
                          resultant[None] / result.total_mass_kg)[1][0]
    return {"stability_margin_m": along_resultant[0], "tip_over_margin_deg": float(tip),
            "stability_margin_edge": "-".join(rover.wheels[stance[k]].joint for k in along_resultant[1]),
            "stability_margin_in_ground_plane_m": None if in_ground is None else in_ground[0],
            "stability_margin_measured": "stability_margin_m: in the plane normal to gravity minus the COM's "
                                         "acceleration (horizontal at rest); stability_margin_in_ground_plane_m: in "
                                         "the plane of the ground (normal to the mean contact normal)"}


def support_margins(points, stance, com, resultant):
    """(margin [m], tip-over margin [deg]) per pose, arrays (N,): the COM's distance to the nearest edge of the
    stance's support polygon, both projected along ``resultant`` (gravity minus the COM's acceleration) onto the
    plane normal to it (> 0 inside), and the smallest rotation about a support edge that brings the COM over it
    (:func:`_tip_angles_deg`)."""
    count, nw = stance.shape
    direction = resultant / np.linalg.norm(resultant, axis=1, keepdims=True)
    margin = np.full(count, np.inf)
    tip = np.full(count, np.inf)
    for i in range(nw):
        for j in range(nw):
            if i == j:
                continue
            edge = points[:, j] - points[:, i]
            # the edge's outward side, in the plane normal to the resultant: others all to its left (inside)
            normal_in = np.cross(direction, edge)
            length = np.linalg.norm(normal_in, axis=1)
            inward = normal_in / np.where(length > 0, length, 1.0)[:, None]
            side = np.einsum("nwk,nk->nw", points - points[:, i][:, None], inward)
            others = stance.copy()
            others[:, [i, j]] = False
            hull_edge = stance[:, i] & stance[:, j] & (length > 0) & np.all(~others | (side >= -1e-12), axis=1)
            distance = np.einsum("nk,nk->n", com - points[:, i], inward)
            margin = np.where(hull_edge, np.minimum(margin, distance), margin)
            tip = np.where(hull_edge, np.minimum(tip, _tip_angles_deg(points[:, i], points[:, j], com, direction)),
                           tip)
    margin[~np.isfinite(margin)] = np.nan
    tip[~np.isfinite(tip)] = np.nan
    return margin, tip


def _tip_angles_deg(a, b, com, direction):
    """The rotation [deg] about the edge a-b that brings the COM over it (> 0 while the COM is on the inside): the
    angle, in the plane normal to the edge, between the edge-to-COM vector and the reverse of ``direction``."""
    e = (b - a) / np.linalg.norm(b - a, axis=-1, keepdims=True)
    v = com - a
    v = v - np.sum(v * e, axis=-1, keepdims=True) * e
    up = -direction - np.sum(-direction * e, axis=-1, keepdims=True) * e
    sine = np.sum(np.cross(up, v) * e, axis=-1)
    cosine = np.sum(up * v, axis=-1)
    inside = np.sum(np.cross(direction, b - a) * (com - a), axis=-1)
    return np.degrees(np.arctan2(np.abs(sine), cosine)) * np.sign(inside)


def _edge_distance(points, com, direction):
    """(The COM's distance [m] to the nearest edge of the contact points' convex hull, that edge's two wheel
    indices), both projected along ``direction`` onto the plane normal to it; None if the points are collinear."""
    direction = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    basis = np.linalg.svd(np.eye(3) - np.outer(direction, direction))[0][:, :2]  # the plane normal to direction
    if np.linalg.det(np.column_stack([basis, direction])) < 0:  # (b1, b2, direction) right-handed: one orientation
        basis[:, 1] *= -1.0  # (the SVD's signs are arbitrary: a round-off could reverse an edge's name)
    flat_points, flat_com = points @ basis, com @ basis
    hull = _convex_hull(flat_points)
    if len(hull) < 3:
        return None
    best = (math.inf, None)
    for k in range(len(hull)):
        i, j = hull[k], hull[(k + 1) % len(hull)]
        edge = flat_points[j] - flat_points[i]
        inward = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # counter-clockwise hull: left is inside
        distance = float(inward @ (flat_com - flat_points[i]))
        if distance < best[0]:
            best = (distance, (i, j))
    return best


def _com_acceleration(result: ObservativeResult) -> np.ndarray:
    kin = result.contacts
    return kin.com_jacobian @ result.joint_accelerations + kin.com_drift


def _convex_hull(points: np.ndarray) -> list[int]:
    """Indices of the 2-D convex hull, counter-clockwise (Andrew's monotone chain)."""
    order = sorted(range(len(points)), key=lambda k: (points[k][0], points[k][1]))

    def cross(o, a, b):
        return (points[a][0] - points[o][0]) * (points[b][1] - points[o][1]) - (
            points[a][1] - points[o][1]) * (points[b][0] - points[o][0])

    lower, upper = [], []
    for k in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], k) <= 1e-12:
            lower.pop()
        lower.append(k)
    for k in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], k) <= 1e-12:
            upper.pop()
        upper.append(k)
    return lower[:-1] + upper[:-1]


def gravity_responses(rover, weights=None, stiffness=None) -> dict:
    """Reactions per unit gravity along the rover's x, y, z axes at rest on flat ground, forward accel held at 0.

    Returns {"normal", "longitudinal", "lateral"}: arrays (3, n_wheels) [N per m/s^2], and the problem.
    """
    import pinocchio as pin

    from .observative import split_weights

    from .errors import MechanismError

    problem = ObservativeProblem(rover, stiffness=stiffness)
    free = problem.unheld_joints()
    if free:
        raise MechanismError(free, "it tips or folds on any slope, so it has no static stability envelope (a rover "
                             "needs wheels on both sides, and its rockers a differential, differential=(LEFT, RIGHT), or "
                             "lock_passive=True)")
    weights = split_weights(rover) if weights is None else np.asarray(weights, dtype=float)
    model = pin.Model(rover.model)  # a copy: gravity is turned on it, not on the rover's model
    data = model.createData()
    q, nv, nw = problem.kin.q, problem.nv, problem.nw
    per_torque = problem.response @ weights
    row = problem.kin.forward_row
    columns = []
    for axis in np.eye(3):
        model.gravity = pin.Motion(axis, np.zeros(3))
        kin = problem.kin  # at rest: no drift; gravity is the only generalized force
        rhs = assemble(kin.mass_matrix, kin.rows, problem.couplings, -pin.computeGeneralizedGravity(model, data, q),
                       np.zeros(kin.rows.shape[0]), np.zeros((nv, 0)))[1]
        x = problem.kkt.solve(rhs)
        gain = float(row @ per_torque[:nv])
        if abs(gain) > 1e-12:  # the torque that holds the rover still (none where the wheels cannot roll)
            x = x - (row @ x[:nv]) / gain * per_torque
        columns.append(x[nv:nv + 3 * nw].reshape(nw, 3))
    stacked = np.array(columns)  # (3 gravity axes, wheels, 3 components)
    normal_determinate = all(problem.kkt.determinate(np.eye(problem.r0.size)[nv + 3 * i + 2]) for i in range(nw))
    return {"longitudinal": stacked[:, :, 0], "lateral": stacked[:, :, 1], "normal": stacked[:, :, 2],
            "normal_determinate": normal_determinate, "problem": problem}


def _in_plane_angle(heading_rad: float, slope_rad: float) -> float:
    """The rover's angle in the plane from the uphill direction, phi, for a heading psi (the chassis x axis's yaw
    about world z): the x axis (cos phi cos s, sin phi, cos phi sin s) has yaw psi, so tan phi = tan psi cos s."""
    return np.arctan2(math.sin(heading_rad) * np.cos(slope_rad), math.cos(heading_rad))


def _reactions(responses: dict, heading_rad: float, slope_rad):
    """Normal loads (..., nw) and in-plane forces (..., nw, 2) [N] on planes of slope s [rad] (scalar or array) at
    heading psi: gravity in the rover frame is g (-sin s cos phi, sin s sin phi, -cos s)."""
    slope = np.asarray(slope_rad, dtype=float)
    phi = _in_plane_angle(heading_rad, slope)
    gravity = G * np.stack([-np.sin(slope) * np.cos(phi), np.sin(slope) * np.sin(phi), -np.cos(slope)], axis=-1)
    normal = gravity @ responses["normal"]
    in_plane = np.stack([gravity @ responses["longitudinal"], gravity @ responses["lateral"]], axis=-1)
    return normal, in_plane


def _margins(responses, heading_rad, slope_rad, mu):
    """Per wheel: the normal load [N] (lift at 0) and mu N - |F| [N] (slip at 0; inf without mu)."""
    normal, in_plane = _reactions(responses, heading_rad, slope_rad)
    grip = mu * normal - np.linalg.norm(in_plane, axis=-1) if mu is not None else np.full(normal.shape, np.inf)
    return normal, grip


def envelope(rover, headings_deg, mu: float | None = None, weights=None, stiffness=None) -> dict:
    """The largest slope per heading before a wheel lifts (or, with ``mu``, slips); the JSON contract.

    Each reaction is linear in gravity (three unit-gravity solves, see the module docstring); the slope where the
    first wheel's normal load (or its grip margin mu N - |F|) reaches zero is bracketed on a 0.25 deg scan of
    [0, 89.75] deg and refined by Brent's method. ``max_slope_deg`` is the first of these; ``wheel_lift_slope_deg``
    the first lift alone; for a rover without passive joints ``tip_over_slope_deg`` is where it tips over
    (:class:`_Support`, the same scan), with the support edge it tips over (``tip_over_edge``).
    """
    if mu is not None:
        from .limits import FRICTION_COEFFICIENT, check_interval

        mu = check_interval("mu", mu, (1e-6, FRICTION_COEFFICIENT), "", "a soil's friction coefficient")
    from .limits import check_heading

    headings_deg = [check_heading("headings_deg", h) for h in headings_deg]
    responses = gravity_responses(rover, weights, stiffness)
    support = None if rover.passive_joints else _Support(responses["problem"], rover)
    grid = np.radians(np.arange(0.0, 89.76, 0.25))
    out = []
    for heading in headings_deg:
        psi = math.radians(heading)
        lift = _first_zero(lambda s, psi=psi: _margins(responses, psi, s, None)[0], grid)
        slip = None if mu is None else _first_zero(lambda s, psi=psi: _margins(responses, psi, s, mu)[1], grid)
        best = (math.pi / 2, "wheel-lift", None)
        for kind, first in (("wheel-lift", lift), ("friction", slip)):
            if first is not None and first[0] < best[0]:
                best = (first[0], kind, rover.wheels[first[1]].joint)
        row = {"heading_deg": float(heading), "max_slope_deg": math.degrees(best[0]), "limit": best[1],
               "limiting_wheel": best[2],
               "wheel_lift_slope_deg": None if lift is None else math.degrees(lift[0]),
               "tip_over_slope_deg": None, "tip_over_edge": None}
        if support is not None:
            tip = _first_zero(lambda s, psi=psi: support.margins(psi, s)[:, None], grid)
            if tip is not None:
                row["tip_over_slope_deg"] = math.degrees(tip[0])
                row["tip_over_edge"] = support.edge_name(psi, tip[0])
        out.append(row)
    return {"rover": rover.name, "mu": mu, "headings": out, "normal_loads_determinate":
            responses["normal_determinate"], "resolution": None if responses["normal_determinate"] else RESOLUTION,
            "tip_over_note": TIP_OVER_NOTE if support is not None else (
                "no tip-over slope: the rover has passive joints, whose mechanism may move once a wheel lifts, so "
                "the flat pose's support polygon does not hold beyond wheel_lift_slope_deg")}


TIP_OVER_NOTE = ("tip_over_slope_deg: the slope where the COM, projected along gravity, leaves the support polygon "
                 "of the contact points (unilateral contact: the rover rests on the wheels that can still push, "
                 "lifting the others); wheel_lift_slope_deg, before it, is where the first wheel's normal load "
                 "reaches zero (equal stiffness), today's max_slope_deg when no wheel slips first")


def _first_zero(values, grid):
    """(s, index) of the first zero of ``values(s)`` (arrays (slopes, k)) along the slope scan, refined by Brent's
    method in the first bracket where any column falls to <= 0; None if none does. 0 where it starts at or below.

    Columns whose limits tie (within :data:`~rover_pin.limits.TIE_RTOL` of the slope, mirror-image wheels on a
    symmetric rover) give the first of them: which one rounding makes smaller is not physics, and differs between
    BLAS kernels."""
    from scipy.optimize import brentq

    from .limits import TIE_RTOL

    scan = values(grid)
    first = None
    for i in range(scan.shape[1]):
        below = np.flatnonzero(scan[:, i] <= 0.0)
        if not below.size:
            continue
        k = int(below[0])
        limit = 0.0 if k == 0 else brentq(lambda s, i=i: float(np.atleast_2d(values(np.array([s])))[0, i]),
                                          grid[k - 1], grid[k], xtol=1e-13)
        if first is None or limit < first[0] - TIE_RTOL * max(abs(first[0]), 1e-3):
            first = (limit, i)
    return first


class _Support:
    """The support polygon of a rigid rover standing on a plane, in its flat pose (it keeps that pose relative to
    the plane): the convex hull of the contact points, the COM at height h above them. On a slope s at heading psi,
    gravity projects the COM onto the plane at c + h tan(s) (-cos phi, sin phi) (the downhill direction in the rover's
    frame, phi as :func:`_in_plane_angle`); the rover tips where that point leaves the hull."""

    def __init__(self, problem, rover):
        points = np.asarray(problem.kin.contact_points_in_world_m, dtype=float)
        com = np.asarray(problem.kin.com_in_world_m, dtype=float)
        self.height_m = float(com[2] - points[:, 2].mean())
        self.com_xy = com[:2]
        hull = _convex_hull(points[:, :2])
        self.edges = [(hull[k], hull[(k + 1) % len(hull)]) for k in range(len(hull))]
        self.points = points[:, :2]
        self.joints = [w.joint for w in rover.wheels]

    def _distances(self, heading_rad, slope_rad):
        """(slopes, edges): the projected COM's distance inside each hull edge [m] (> 0 inside)."""
        slope = np.atleast_1d(np.asarray(slope_rad, dtype=float))
        phi = _in_plane_angle(heading_rad, slope)
        shift = self.height_m * np.tan(slope)
        c = self.com_xy[None] + shift[:, None] * np.stack([-np.cos(phi), np.sin(phi)], axis=-1)
        out = []
        for i, j in self.edges:
            edge = self.points[j] - self.points[i]
            inward = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # counter-clockwise hull: left inside
            out.append((c - self.points[i]) @ inward)
        return np.stack(out, axis=-1)

    def margins(self, heading_rad, slope_rad):
        """(slopes,) the projected COM's distance to the nearest hull edge [m]."""
        return self._distances(heading_rad, slope_rad).min(axis=-1)

    def edge_name(self, heading_rad, slope_rad) -> str:
        i, j = self.edges[int(np.argmin(self._distances(heading_rad, slope_rad)[0]))]
        return f"{self.joints[i]}-{self.joints[j]}"


def envelope_figure(result: dict, paths) -> None:
    """Polar figure: heading (angle, 0 = facing uphill, counter-clockwise) against the largest slope [deg]."""
    from .viz.style import pyplot, save_figure

    plt = pyplot()
    fig = plt.figure(figsize=(5.6, 5.6))
    ax = fig.add_subplot(projection="polar")
    headings = np.radians([h["heading_deg"] for h in result["headings"]])
    slopes = np.array([h["max_slope_deg"] for h in result["headings"]])
    ax.plot(np.append(headings, headings[:1]), np.append(slopes, slopes[:1]), "-", color="0.2", lw=1.2,
            label="first wheel lift or slip")
    for limit, marker, color in (("wheel-lift", "o", "C0"), ("friction", "s", "C3")):
        mask = np.array([h["limit"] == limit for h in result["headings"]])
        if mask.any():
            ax.plot(headings[mask], slopes[mask], marker, color=color, ms=4, label=limit)
    tip = np.array([np.nan if h.get("tip_over_slope_deg") is None else h["tip_over_slope_deg"]
                    for h in result["headings"]])
    if np.isfinite(tip).any():
        ax.plot(np.append(headings, headings[:1]), np.append(tip, tip[:1]), "--", color="C2", lw=1.2,
                label="tip-over (unilateral contact)")
    ax.set_theta_zero_location("N")
    ax.set_title(f"{result['rover']}: largest static slope [deg] against heading"
                 + (f" (mu = {result['mu']:g})" if result["mu"] is not None else ""), fontsize=10)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=8, frameon=False)
    save_figure(fig, paths)
