"""Rolling contact of wheels on a surface, for both root joints: contact points, constraint rows and their drift
terms, and the rest poses. The root joint is chosen in three places only: :func:`contacts`, :func:`settle` and
:func:`settle_unilateral` (rows (t, n) per wheel on the planar root, (t, l, n) on the free-flyer root).

**The planar root** (PX · PZ · RY, the paper's model: the rover in the plane y = 0 on the surface's x-z section,
:mod:`rover_pin.terrain`).

For a wheel of radius r with centre C (world frame) on a terrain, the **contact point** P is the point of the rim
closest to the terrain along the local terrain normal: P = C - r n, where n is the terrain normal at the foot of the
perpendicular from C (see :mod:`rover_pin.terrain` for t, n and the curvature kappa).

The kinematic specifications are imposed on this *geometric* contact point, not on a material point of the rim:

* no penetration: ``n · v_C = 0``  (the distance from C to the terrain stays r);
* no slip: ``t · v_C - r omega_y = 0``  (the rim point at P has no tangential velocity; omega_y is the wheel's
  absolute angular velocity about world +y, positive when rolling forward).

Differentiating in time with the foot moving along the terrain at ds/dt = (t · v_C) / (1 - r kappa):

* ``n · a_C - kappa (t · v_C) ds/dt = 0``
* ``t · a_C + kappa (n · v_C) ds/dt - r alpha_y = 0``

so the drift terms contain the terrain-curvature term but no centripetal term of the rim: on flat ground, the
reactions do not depend on wheel speed. Rows are stacked as ``[tangential rows of all wheels; normal rows]``.

**The free-flyer root** (3-D).

For a wheel of radius r, centre C and unit axis a (pointing to the rover's left), on a surface of normal n:

* the **contact point** is the rim point closest to the surface, P = C - r u with u = normalize(n - (n·a) a), the
  normal taken at P (a fixed point; for a plane it is the normal everywhere);
* the **contact frame**: normal n (out of the ground), lateral l = normalize(a - (a·n) n) (toward the rover's left),
  longitudinal t = l x n (the rolling direction, forward);
* the constraints: the wheel's material point at P does not move, v_P = v_C + omega x (P - C) = J_P v = 0, with
  J_P = J_lin - [P - C]_x J_ang; the rows are t·J_P (no longitudinal slip), l·J_P (no lateral slip), n·J_P (no
  penetration), stacked per wheel as (longitudinal, lateral, normal).

**Drift.** Differentiating g = E^T J_P v with the *geometric* point P(q) (it slides along the rim, so no rim-centripetal
term enters), and v_P = 0 on the constraint (which removes dE/dt):
``d/dt g = E^T J_P a + E^T [a_C,bias + alpha_bias x (P - C) + omega x (dP/dt - v_C)]``, where the biases are the
classical accelerations at a = 0, dP/dt - v_C = -r du/dt, and du/dt follows from w = n - (n·a) a,
dw/dt = (I - a a^T) dn/dt - (n · da/dt) a - (n·a) da/dt, da/dt = omega x a, dn/dt = (dn/dP) dP/dt,
du/dt = (I - u u^T) dw/dt / |w|: a 3x3 linear solve for dP/dt. On a profile extruded along y this is exactly the planar
root's drift above (tests check it, and check every drift by finite differences).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import OptionError, TerrainContactError, TerrainError
from .model import Rover
from .terrain import Plane, Surface


@dataclass(frozen=True)
class WheelTerrain:
    """Where each wheel centre stands over the terrain (arrays over the wheels, front to rear; world frame, x-z).

    Attributes:
        centers_in_world_m: (n, 2) wheel centres C [m].
        feet_x_m: (n,) abscissa of the foot of the perpendicular from C to the terrain [m].
        distances_m: (n,) distance from the terrain to C along the normal at the foot [m], > 0 above the ground.
        tangents_in_world: (n, 2) unit tangents t at the feet (forward).
        normals_in_world: (n, 2) unit normals n at the feet (out of the ground).
        curvatures_per_m: (n,) signed terrain curvature at the feet [1/m] (> 0 in a valley).
    """

    centers_in_world_m: np.ndarray
    feet_x_m: np.ndarray
    distances_m: np.ndarray
    tangents_in_world: np.ndarray
    normals_in_world: np.ndarray
    curvatures_per_m: np.ndarray

    def contact_points_in_world_m(self, radii_m) -> np.ndarray:
        """Contact points P = C - r n [m] (the rim point closest to the terrain)."""
        return self.centers_in_world_m - np.asarray(radii_m)[:, None] * self.normals_in_world


def wheel_centers_in_world_m(rover: Rover, data) -> np.ndarray:
    """(n, 2) wheel centres (x, z) [m] from ``data.oMi``; the caller has just run forward kinematics on ``data``."""
    return np.array([data.oMi[w.joint_id].translation for w in rover.wheels])[:, [0, 2]]


def wheel_terrain(terrain: Surface, centers_in_world_m) -> WheelTerrain:
    """The terrain under each wheel centre: the one place where wheel-to-terrain geometry is computed."""
    centers = np.asarray(centers_in_world_m, dtype=float)
    n = centers.shape[0]
    if isinstance(terrain, Plane):  # one tangent and normal for every wheel
        t, nrm, _ = terrain.frame_at(0.0)
        along = centers @ t
        frames = np.empty((2, n, 2))  # the same frame under every wheel
        frames[0], frames[1] = t, nrm
        return WheelTerrain(centers, along * t[0], centers @ nrm, frames[0], frames[1], np.zeros(n))
    feet, distances = np.empty(n), np.empty(n)
    tangents, normals, curvatures = np.empty((n, 2)), np.empty((n, 2)), np.empty(n)
    for k in range(n):
        feet[k], distances[k] = terrain.closest_point(centers[k])
        tangents[k], normals[k], curvatures[k] = terrain.frame_at(feet[k])
    return WheelTerrain(centers, feet, distances, tangents, normals, curvatures)


@dataclass(frozen=True)
class ConstraintTerms:
    """What every root's contact rows give the KKT solve at one state (q, v): the Pinocchio terms and the rows.

    Attributes:
        q: Configuration. v: Velocity.
        mass_matrix: M(q), (nv, nv) [kg, kg·m, kg·m^2].
        nonlinear_effects: b(q, v) = Coriolis, centrifugal and gravity generalized forces, (nv,) [N, N·m].
        rows: Constraint rows A, (k n_wheels, nv): k = 2 on the planar root, 3 on the free-flyer root
            (:attr:`reaction_rows` says which row is which).
        drift: A_dot v terms, (k n_wheels,) [m/s^2], same order: A a + drift = 0 holds on the constraint.
        forward_row: The COM's velocity along the rover's forward direction in the contact plane, as a row (nv,)
            [-]: the reference tangent on the planar root, the chassis x axis in the mean contact plane on the
            free-flyer root.
        forward_drift: Its bias acceleration d/dt(f · v_com) - f_row · a [m/s^2].
        gaps_m: (n_wheels,) distance from the rim to the terrain [m] (0 in contact, > 0 in the air).
    """

    q: np.ndarray
    v: np.ndarray
    mass_matrix: np.ndarray
    nonlinear_effects: np.ndarray
    rows: np.ndarray
    drift: np.ndarray
    forward_row: np.ndarray
    forward_drift: float
    gaps_m: np.ndarray

    @property
    def components(self) -> int:
        """Reaction components per wheel: 2 (t, n) on the planar root, 3 (t, l, n) on the free-flyer root."""
        return self.rows.shape[0] // self.gaps_m.size

    @property
    def reaction_rows(self) -> np.ndarray:
        """(n_wheels, components) int: the row of :attr:`rows` (and the reaction unknown) of each wheel's component,
        tangential first and normal last (read-only)."""
        return _reaction_rows(self.gaps_m.size, self.components)


@dataclass(frozen=True)
class ContactKinematics(ConstraintTerms):
    """The planar root's terms (:class:`ConstraintTerms`) and contact geometry of all wheels at one state (q, v).

    Attributes:
        rows: Constraint rows A, (2 n_wheels) x nv; tangential rows first, then normal rows.
        contact_points_in_world: (n_wheels, 2) contact points P (x, z) [m].
        tangents_in_world: (n_wheels, 2) unit tangents t (x, z).
        normals_in_world: (n_wheels, 2) unit normals n (x, z), out of the ground.
        curvatures_per_m: (n_wheels,) terrain curvature at the contact [1/m].
        reference_tangent_in_world: Unit reference tangent (x, z): mean of the wheels' tangents (the forward
            direction of :attr:`forward_row`).
    """

    contact_points_in_world: np.ndarray
    tangents_in_world: np.ndarray
    normals_in_world: np.ndarray
    curvatures_per_m: np.ndarray
    reference_tangent_in_world: np.ndarray

    @functools.cached_property
    def contact_points_in_world_m(self) -> np.ndarray:
        """(n_wheels, 3) contact points [m] in the world frame (y = 0: the plane of motion)."""
        return in_space(self.contact_points_in_world)

    @functools.cached_property
    def frames_in_world(self) -> np.ndarray:
        """(n_wheels, 3, 2) the contact frames' columns (t, n) in the world frame, as the free-flyer root's (t, l, n)
        without l: the ground's force on a wheel is frames @ (tangential, normal)."""
        frames = np.zeros((len(self.tangents_in_world), 3, 2))
        frames[:, 0, 0], frames[:, 2, 0] = self.tangents_in_world[:, 0], self.tangents_in_world[:, 1]
        frames[:, 0, 1], frames[:, 2, 1] = self.normals_in_world[:, 0], self.normals_in_world[:, 1]
        return frames


@functools.lru_cache(maxsize=64)
def _reaction_rows(n: int, components: int) -> np.ndarray:
    if components == 2:  # the planar rows: every wheel's tangential row, then every wheel's normal row
        rows = np.arange(n)[:, None] + n * np.arange(2)
    else:
        rows = 3 * np.arange(n)[:, None] + np.arange(3)
    rows.setflags(write=False)  # shared by every state of that many wheels
    return rows


def in_space(xz) -> np.ndarray:
    """(n, 3) world vectors (x, 0, z) of (n, 2) vectors (x, z) of the plane of motion."""
    out = np.zeros((len(xz), 3))
    out[:, 0], out[:, 2] = xz[:, 0], xz[:, 1]
    return out


def contact_kinematics(rover: Rover, terrain: Surface, q, v=None, data=None) -> ContactKinematics:
    """Pinocchio terms (M, b, Jacobians, drift) and the wheels' contact rows at (q, v).

    ``data`` is the caller's own Pinocchio Data (a fresh one by default); every quantity is computed here from q
    and v, none is read from an earlier call.
    """
    import pinocchio as pin

    model = rover.model
    data = rover.new_data() if data is None else data
    q = np.asarray(q, dtype=float)
    v = np.zeros(model.nv) if v is None else np.asarray(v, dtype=float)
    zero = np.zeros(model.nv)
    pin.computeAllTerms(model, data, q, v)  # M (upper), nle, joint Jacobians, COM and its Jacobian
    mass = np.triu(data.M) + np.triu(data.M, 1).T
    nle = data.nle.copy()
    jcom = data.Jcom.copy()
    pin.forwardKinematics(model, data, q, v, zero)
    pin.centerOfMass(model, data, q, v, zero)
    com_drift = data.acom[0].copy()

    n = len(rover.wheels)
    radii = np.array([w.radius_m for w in rover.wheels])
    under = wheel_terrain(terrain, wheel_centers_in_world_m(rover, data))
    rows = np.zeros((2 * n, model.nv))
    drift = np.zeros(2 * n)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for i, wheel in enumerate(rover.wheels):
        r = wheel.radius_m
        t, nrm, kappa = under.tangents_in_world[i], under.normals_in_world[i], under.curvatures_per_m[i]
        if 1.0 - r * kappa <= 1e-9:
            raise TerrainError(terrain.name, f"at x = {under.feet_x_m[i]:.3f} m the terrain curves with radius "
                               f"{1 / kappa:.3f} m, tighter than wheel '{wheel.joint}' (r = {r:.3f} m)")
        jac = pin.getJointJacobian(model, data, wheel.joint_id, lwa)
        rows[i] = t[0] * jac[0] + t[1] * jac[2] - r * jac[4]
        rows[n + i] = nrm[0] * jac[0] + nrm[1] * jac[2]
        acc = pin.getClassicalAcceleration(model, data, wheel.joint_id, lwa)
        vel_c = jac[[0, 2]] @ v
        v_t, v_n = t @ vel_c, nrm @ vel_c
        s_dot = v_t / (1.0 - r * kappa)
        drift[i] = t @ acc.linear[[0, 2]] + kappa * v_n * s_dot - r * acc.angular[1]
        drift[n + i] = nrm @ acc.linear[[0, 2]] - kappa * v_t * s_dot
    t_ref = under.tangents_in_world.mean(axis=0)
    t_ref /= np.linalg.norm(t_ref)
    return ContactKinematics(q=q, v=v, mass_matrix=mass, nonlinear_effects=nle, rows=rows, drift=drift,
                             contact_points_in_world=under.contact_points_in_world_m(radii),
                             tangents_in_world=under.tangents_in_world, normals_in_world=under.normals_in_world,
                             curvatures_per_m=under.curvatures_per_m, gaps_m=under.distances_m - radii,
                             forward_row=t_ref @ jcom[[0, 2]], forward_drift=float(t_ref @ com_drift[[0, 2]]),
                             reference_tangent_in_world=t_ref)


def wheel_gaps_m(rover: Rover, terrain: Surface, q, data=None) -> np.ndarray:
    """Distance from each wheel's rim to the terrain [m] at configuration q (negative = penetration)."""
    import pinocchio as pin

    data = rover.new_data() if data is None else data
    pin.forwardKinematics(rover.model, data, q)
    radii = np.array([w.radius_m for w in rover.wheels])
    return wheel_terrain(terrain, wheel_centers_in_world_m(rover, data)).distances_m - radii


TOUCH_TOLERANCE = 1e-6
"""A wheel whose rim is within this fraction of its radius from the terrain touches it. CAD exports place wheels to
a few nanometres (six wheels that miss a common plane by 10 nm); what remains after settling is reported as
``geometry_mismatch_m``, not refused."""


def touch_tolerances_m(rover: Rover) -> np.ndarray:
    """Per wheel, the gap [m] within which it touches the terrain: :data:`TOUCH_TOLERANCE` of its radius."""
    return TOUCH_TOLERANCE * np.array([w.radius_m for w in rover.wheels])


def _settle_planar_unilateral(rover: Rover, terrain: Surface, x_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(q, gaps [m] per wheel): the rest pose of a planar rover where not every wheel can touch (an articulated one:
    :func:`_settle_planar_stances`).

    Its pose is the chassis root's height and pitch at the abscissa ``x_m`` [m]; the rest pose minimises the
    potential energy (the COM's height) subject to every gap >= 0, at a vertex: two wheels on the ground, with the
    others above it and the COM (along gravity, -z) between their contact points. Newton with the exact Jacobian
    n_i · dC_i/du (:func:`_settle_planar`'s) puts each pair of wheels on the ground; wheels within the touch tolerance
    join the stance. The lowest COM among the candidates wins.

    Raises:
        TerrainContactError: No pair of wheels (no stance, for an articulated rover) carries it with the others
            above the ground.
    """
    import pinocchio as pin

    from .limits import check_position

    model, data = rover.model, rover.new_data()
    tolerance = touch_tolerances_m(rover)
    start = rover.q_neutral.copy()
    start[0] = check_position("x_m", x_m)
    start[1] = float(terrain.height(x_m)) + max(w.radius_m - w.z_in_chassis_m for w in rover.wheels)
    if rover.passive_joints:
        return _settle_planar_stances(rover, terrain, start)
    gaps_and_jacobian = _gap_evaluator(rover, terrain, data, [1, 2])
    best, best_height, best_gaps = None, math.inf, None
    for i in range(len(rover.wheels)):
        for j in range(i + 1, len(rover.wheels)):
            try:
                q, gaps, feet = _gauss_newton(gaps_and_jacobian, start, model, [1, 2], [i, j])
            except TerrainError:  # an iterate where a wheel finds no single ground point: no candidate
                continue
            on = np.abs(gaps[[i, j]]) <= tolerance[[i, j]]
            if not (on.all() and np.all(gaps >= -tolerance)):
                continue
            com = pin.centerOfMass(model, data, q)
            low, high = sorted((feet[i], feet[j]))
            if not (low - 1e-12 <= com[0] <= high + 1e-12) or high - low < 1e-9:
                continue  # the COM beyond the pair: it would roll over them
            if com[2] < best_height:
                best, best_height, best_gaps = q, float(com[2]), gaps
    if best is None:
        try:
            gaps = gaps_and_jacobian(start)[0]
        except TerrainError:
            gaps = np.full(len(rover.wheels), np.nan)
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, gaps)},
                                  "no two wheels carry the rover here with the others above the ground, its COM "
                                  "between them; move the rover")
    return best, best_gaps


def limited_joints(rover: Rover) -> list[tuple]:
    """(name, idx_q, lower, upper) [rad] of the passive joints and their coupled followers that have URDF limits
    (1-dof revolute joints with finite limits; Pinocchio stores "none" as about +-1.8e308)."""
    model = rover.model
    names = list(rover.passive_joints) + [c.follower for c in rover.couplings if c.leader in rover.passive_joints]
    out = []
    for name in names:
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1:
            continue
        lower, upper = float(model.lowerPositionLimit[joint.idx_q]), float(model.upperPositionLimit[joint.idx_q])
        out.append((name, joint.idx_q, lower if abs(lower) < 1e10 else -np.inf, upper if abs(upper) < 1e10 else np.inf))
    return out


def beyond_limits(rover: Rover, q) -> np.ndarray:
    """(N,) whether configurations q (N, nq) turn a limited joint (:func:`limited_joints`) beyond its limits
    (1e-9 rad)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    out = np.zeros(q.shape[0], bool)
    for _, iq, lower, upper in limited_joints(rover):
        out |= (q[:, iq] < lower - 1e-9) | (q[:, iq] > upper + 1e-9)
    return out


def joints_beyond_limits(rover: Rover, q) -> dict:
    """{joint: (angle, lower, upper)} [rad] of the limited joints that one configuration ``q`` turns beyond their
    limits (1e-9 rad)."""
    q = np.asarray(q, dtype=float)
    return {name: (float(q[iq]), lower, upper) for name, iq, lower, upper in limited_joints(rover)
            if q[iq] < lower - 1e-9 or q[iq] > upper + 1e-9}


def passive_motions(rover: Rover) -> np.ndarray:
    """(nv, k): per passive joint (:attr:`Rover.passive_joints`), the joint velocities of a unit rate of it: 1 at
    its own velocity, and each joint coupled to it (a differential's other rocker, ``<mimic>``) moving with it by
    the coupling's multiplier, so that a rest pose keeps the couplings in position, not only in velocity."""
    model = rover.model
    out = np.zeros((model.nv, len(rover.passive_joints)))
    column = {}
    for k, name in enumerate(rover.passive_joints):
        out[model.joints[model.getJointId(name)].idx_v, k] = 1.0
        column[name] = k
    for coupling in rover.couplings:
        if coupling.leader in column:
            out[coupling.idx_v_follower, column[coupling.leader]] = coupling.multiplier
    return out


def _settle_planar_stances(rover: Rover, terrain: Surface, start) -> tuple[np.ndarray, np.ndarray]:
    """(q, gaps [m]): an articulated planar rover's rest on as many wheels as it has unknowns (root height, pitch,
    the passive joints with their followers), the others lifted, where its wheels cannot all touch (a joint held on
    its stop): each such stance put on the profile by Gauss-Newton from ``start``, kept where the lifted wheels are
    above the ground, no joint is beyond its limits and the energy minimum's loads are >= 0 (the COM's gradient a
    non-negative combination of the stance's gap gradients); the lowest COM wins (as
    :func:`rover_pin.articulated.settle_stances`).

    Raises:
        TerrainContactError: No stance carries the rover here.
    """
    from itertools import combinations

    import pinocchio as pin

    model, data = rover.model, rover.new_data()
    free = np.c_[np.eye(model.nv)[:, [1, 2]], passive_motions(rover)]  # height, pitch, passive (and followers)
    evaluate = _gap_evaluator(rover, terrain, data, free)
    tolerance = touch_tolerances_m(rover)
    weight_N = rover.total_mass_kg * float(np.linalg.norm(model.gravity.linear))
    motions = _motions(model, free)
    best, best_height, best_gaps = None, math.inf, None
    for stance in combinations(range(len(rover.wheels)), min(free.shape[1], len(rover.wheels))):
        stance = list(stance)
        try:
            q, gaps, _ = _gauss_newton(evaluate, start, model, free, stance)
            _, jac, _ = evaluate(q)
        except TerrainError:  # an iterate where a wheel finds no single ground point: no candidate
            continue
        gradient = (pin.jacobianCenterOfMass(model, data, q)[2] @ motions) * weight_N
        height = float(data.com[0][2])
        if not _rests_on(rover, stance, q, gaps, jac, gradient, tolerance, weight_N):
            continue
        if height < best_height:
            best, best_height, best_gaps = q, height, gaps
    if best is None:
        raise TerrainContactError({}, "no stance of the rover's wheels carries it here with the others above the "
                                  "profile; move the rover")
    return best, best_gaps


def _rests_on(rover: Rover, stance, q, gaps, jac, gravity_gradient_N, tolerance, weight_N: float) -> bool:
    """Whether a stance's solution q is a rest pose: the stance's wheels on the ground (gaps [m] within
    ``tolerance``), the others clear of it, no joint beyond its limits, and the energy minimum's KKT conditions:
    the gradient of M g z_COM over the unknowns [N or N·m] a non-negative combination of the stance's gap
    gradients ``jac`` [m per unknown] (the loads [N], balanced to 1e-8 of the weight, each >= -1e-9 of it)."""
    if not (np.all(np.abs(gaps[stance]) <= tolerance[stance]) and np.all(gaps >= -tolerance)):
        return False
    if beyond_limits(rover, q)[0]:
        return False
    loads = np.linalg.lstsq(jac[stance].T, gravity_gradient_N, rcond=None)[0]
    return bool(np.linalg.norm(jac[stance].T @ loads - gravity_gradient_N) <= 1e-8 * weight_N
                and np.all(loads >= -1e-9 * weight_N))  # balanced on these wheels, none pulled down


def _gap_evaluator(rover: Rover, terrain: Surface, data, free):
    """q -> (gaps [m], d gaps / d v over the velocities ``free`` (n_wheels, len(free)), the feet's x [m]): each
    wheel's distance to the terrain minus its radius, with the exact Jacobian n_i · dC_i/dv (the distance changes
    along the normal at the foot)."""
    import pinocchio as pin

    model = rover.model
    radii = np.array([w.radius_m for w in rover.wheels])
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    motions = _motions(model, free)

    def evaluate(q):
        pin.computeJointJacobians(model, data, q)  # runs forward kinematics too
        centers = wheel_centers_in_world_m(rover, data)
        try:
            under = wheel_terrain(terrain, centers)
        except TerrainError as e:  # say which wheel (the profile's message names only an abscissa)
            raise _naming_the_wheel(e, rover, terrain, centers) from None
        jac = np.array([under.normals_in_world[i] @ pin.getJointJacobian(model, data, w.joint_id, lwa)[[0, 2]]
                        for i, w in enumerate(rover.wheels)]) @ motions
        return under.distances_m - radii, jac, under.feet_x_m

    return evaluate


def _naming_the_wheel(error, rover: Rover, terrain: Surface, centers_in_world_m) -> TerrainError:
    """``error`` (a wheel found no single ground point) with the first wheel that finds none named in it."""
    for wheel, center in zip(rover.wheels, np.asarray(centers_in_world_m)):
        try:
            wheel_terrain(terrain, center[None, :])
        except TerrainError:
            return TerrainError(error.source, f"wheel {wheel.joint}: {error.reason}")
    return error


def _motions(model, free) -> np.ndarray:
    """(nv, k) the joint velocities of the unknowns ``free``: velocity indices, or already such a matrix."""
    free = np.asarray(free)
    return free.astype(float) if free.ndim == 2 else np.eye(model.nv)[:, free]


def _gauss_newton(evaluate, q, model, free, wheels=slice(None)):
    """(q, gaps, feet x): Gauss-Newton on the gaps of ``wheels`` (default all) over the velocities ``free``, with
    minimum-norm steps halved until the gaps shrink (far from contact on a curved profile), from ``q``."""
    import pinocchio as pin

    motions = _motions(model, free)
    gaps, jac, feet = evaluate(q)
    for _ in range(60):
        if np.max(np.abs(gaps[wheels])) < 1e-13:
            break
        step = np.linalg.lstsq(jac[wheels], -gaps[wheels], rcond=None)[0]
        for _halving in range(30):
            trial = pin.integrate(model, q, motions @ step)
            try:
                trial_gaps, trial_jac, trial_feet = evaluate(trial)
            except TerrainError:  # a trial that puts a wheel over a tight dip: a shorter step
                step = 0.5 * step
                continue
            if np.linalg.norm(trial_gaps[wheels]) < np.linalg.norm(gaps[wheels]):
                break
            step = 0.5 * step
        else:
            break
        q, gaps, jac, feet = trial, trial_gaps, trial_jac, trial_feet
        if np.max(np.abs(step)) < 1e-15:
            break
    return q, gaps, feet


def _settle_planar(rover: Rover, terrain: Surface, x_m: float = 0.0, tolerance_m: float | None = None) -> np.ndarray:
    """Configuration with every wheel touching the terrain, the chassis root at abscissa ``x_m`` [m].

    Solves for the root height and pitch and the passive joint angles by Gauss-Newton on the wheels' gaps, with the
    exact Jacobian d(gap_i)/du = n_i · dC_i/du (the distance to the terrain changes along the normal at the foot)
    and minimum-norm steps, so that a rover with more free joints than wheels moves as little as possible.

    Raises:
        TerrainContactError: The wheels cannot all touch the terrain.
    """
    from .limits import check_position

    model, data = rover.model, rover.new_data()
    q = rover.q_neutral.copy()
    q[0] = check_position("x_m", x_m)
    q[1] = float(terrain.height(x_m)) + max(w.radius_m - w.z_in_chassis_m for w in rover.wheels)
    free = np.c_[np.eye(model.nv)[:, [1, 2]], passive_motions(rover)]  # height, pitch, passive (and followers)
    q, gaps, _ = _gauss_newton(_gap_evaluator(rover, terrain, data, free), q, model, free)
    limit = touch_tolerances_m(rover) if tolerance_m is None else tolerance_m
    if not np.all(np.isfinite(gaps)) or np.any(np.abs(gaps) > limit):
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, gaps)})
    return q




@dataclass(frozen=True)
class Contacts3D(ConstraintTerms):
    """The free-flyer root's terms (:class:`ConstraintTerms`) and contact geometry of all wheels at one state
    (q, v); world frame.

    Attributes:
        rows: (3 n, nv) constraint rows, per wheel (longitudinal, lateral, normal).
        drift: (3 n,) drift terms [m/s^2]: rows a + drift = 0 on the constraint.
        contact_points_in_world_m: (n, 3). frames_in_world: (n, 3, 3), columns (t, l, n).
        centers_in_world_m: (n, 3) wheel centres. gaps_m: (n,) contact-point height above the surface [m].
        com_in_world_m: (3,) rover COM [m]. com_jacobian: (3, nv). com_drift: (3,) COM bias acceleration.
        chassis_rotation: (3, 3) chassis frame in the world frame.
        com_velocity_in_world_m_s: (3,) COM velocity. chassis_angular_velocity_in_world: (3,) [rad/s].
        forward_in_world: (3,) the rover's forward direction f: the chassis x axis in the mean contact plane (unit);
            :attr:`forward_row` is f · J_com and :attr:`forward_drift` the velocity part of d/dt (f · v_com): f
            turns with the chassis's yaw about the mean ground normal n (df/dt = (omega · n) n x f), so a steady
            turn, whose COM speed along f is constant, has f · a_com = -((omega · n) n x f) · v_com. Pitching over
            bumps does not turn the heading: as on the planar root, the acceleration there is along the terrain.
    """

    contact_points_in_world_m: np.ndarray
    frames_in_world: np.ndarray
    centers_in_world_m: np.ndarray
    gaps_m: np.ndarray
    com_in_world_m: np.ndarray
    com_jacobian: np.ndarray
    com_drift: np.ndarray
    chassis_rotation: np.ndarray
    com_velocity_in_world_m_s: np.ndarray
    chassis_angular_velocity_in_world: np.ndarray
    forward_in_world: np.ndarray


def wheel_axes_in_world(rover: Rover, data) -> list[np.ndarray]:
    """Each wheel's unit axis in the world frame, oriented to the rover's left (axis_sign · URDF axis)."""
    axes = []
    for wheel in rover.wheels:
        joint = rover.description.joint(wheel.joint)
        axes.append(wheel.axis_sign * (data.oMi[wheel.joint_id].rotation @ joint.axis))
    return axes


def contact_point(surface: Surface, center, axis, radius: float, iterations: int = 30):
    """(P, u, n): the rim point closest to the surface, the unit direction from C to it reversed, the normal at P."""
    n = surface.normal(center[0], center[1])
    for _ in range(iterations):
        w = n - (n @ axis) * axis
        u = w / np.linalg.norm(w)
        point = center - radius * u
        new = surface.normal(point[0], point[1])
        if np.linalg.norm(new - n) < 1e-14:
            n = new
            break
        n = new
    w = n - (n @ axis) * axis
    u = w / np.linalg.norm(w)
    return center - radius * u, u, n


def contact_frame(n: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Columns (t, l, n): longitudinal, lateral (left), normal."""
    lateral = axis - (axis @ n) * n
    lateral /= np.linalg.norm(lateral)
    return np.column_stack([np.cross(lateral, n), lateral, n])


def wheel_axes_in_chassis(rover: Rover) -> np.ndarray:
    """(n, 3) each wheel's unit axis toward the rover's left in its joint frame (axis_sign · URDF axis)."""
    return np.array([w.axis_sign * rover.description.joint(w.joint).axis for w in rover.wheels], dtype=float)


@dataclass(frozen=True)
class RimContacts:
    """Where each wheel's rim meets the surface (world frame; arrays over the wheels).

    Attributes:
        points_in_world_m: (n, 3) contact points P = C - r u [m]. directions_in_world: (n, 3) u.
        frames_in_world: (n, 3, 3), columns (t, l, n). gaps_m: (n,) height of P above the surface [m] (< 0: the rim
        is below the surface by the sinkage -gap).
    """

    points_in_world_m: np.ndarray
    directions_in_world: np.ndarray
    frames_in_world: np.ndarray
    gaps_m: np.ndarray


def cross_rows(a, b) -> np.ndarray:
    """Row-wise cross products of (n, 3) arrays (numpy's cross costs tens of microseconds in a hot loop)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def rim_contacts(surface: Surface, centers_in_world_m, axes_in_world, radii_m, names=None) -> RimContacts:
    """Contact point, frame and gap of every wheel (the module docstring's geometry); vectorised on a plane."""
    centers, axes = np.asarray(centers_in_world_m, float), np.asarray(axes_in_world, float)
    radii = np.asarray(radii_m, float)
    if isinstance(surface, Plane):
        n = surface.normal(0.0, 0.0)
        along = (axes @ n)[:, None]
        w = n[None, :] - along * axes
        u = w / np.sqrt((w * w).sum(1))[:, None]
        points = centers - radii[:, None] * u
        lateral = axes - along * n[None, :]
        lateral /= np.sqrt((lateral * lateral).sum(1))[:, None]
        frames = np.empty((len(radii), 3, 3))
        frames[:, :, 0] = cross_rows(lateral, n[None, :])
        frames[:, :, 1] = lateral
        frames[:, :, 2] = n
        return RimContacts(points, u, frames, points @ n)
    count = len(radii)
    points, u, frames, gaps = np.zeros((count, 3)), np.zeros((count, 3)), np.zeros((count, 3, 3)), np.zeros(count)
    for i in range(count):
        surface.check_inside(centers[i, 0], centers[i, 1], f"wheel {names[i]}" if names else f"wheel {i}")
        points[i], u[i], normal = contact_point(surface, centers[i], axes[i], radii[i])
        surface.check_solid(points[i][0], points[i][1], f"wheel {names[i]}" if names else f"wheel {i}")
        frames[i] = contact_frame(normal, axes[i])
        gaps[i] = surface.signed_distance_m(points[i])
    return RimContacts(points, u, frames, gaps)


def free_flyer_contacts(rover: Rover, surface: Surface, q, v=None, data=None) -> Contacts3D:
    """Pinocchio terms and the three rows per wheel at (q, v) (see the module docstring)."""
    import pinocchio as pin

    model = rover.model
    data = rover.new_data() if data is None else data
    q = np.asarray(q, dtype=float)
    v = np.zeros(model.nv) if v is None else np.asarray(v, dtype=float)
    pin.computeAllTerms(model, data, q, v)
    mass = np.triu(data.M) + np.triu(data.M, 1).T
    nle, jcom, com = data.nle.copy(), data.Jcom.copy(), data.com[0].copy()
    chassis = data.oMi[rover.chassis_joint_id].rotation.copy()
    jacobians = [pin.getJointJacobian(model, data, w.joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()
                 for w in rover.wheels]
    axes = wheel_axes_in_world(rover, data)
    centers = np.array([data.oMi[w.joint_id].translation for w in rover.wheels])
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.centerOfMass(model, data, q, v, np.zeros(model.nv))
    com_drift, com_velocity = data.acom[0].copy(), data.vcom[0].copy()
    chassis_omega = pin.getVelocity(model, data, rover.chassis_joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).angular
    n_w = len(rover.wheels)
    rows, drift = np.zeros((3 * n_w, model.nv)), np.zeros(3 * n_w)
    points, frames, gaps = np.zeros((n_w, 3)), np.zeros((n_w, 3, 3)), np.zeros(n_w)
    rim = rim_contacts(surface, centers, np.array(axes), [w.radius_m for w in rover.wheels],
                       [w.joint for w in rover.wheels])
    for i, wheel in enumerate(rover.wheels):
        r, a, c = wheel.radius_m, axes[i], centers[i]
        p, u, frame = rim.points_in_world_m[i], rim.directions_in_world[i], rim.frames_in_world[i]
        n = frame[:, 2]
        jac = jacobians[i]
        lever = p - c
        j_point = jac[:3] - np.cross(lever, jac[3:].T).T
        rows[3 * i:3 * i + 3] = frame.T @ j_point
        bias = pin.getClassicalAcceleration(model, data, wheel.joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        motion = pin.getVelocity(model, data, wheel.joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        omega, v_c = motion.angular, motion.linear
        rim_motion = _rim_point_rate(surface, p, u, n, a, r, v_c[:, None], omega[:, None])[:, 0] - v_c  # dP/dt - v_C
        drift[3 * i:3 * i + 3] = frame.T @ (bias.linear + np.cross(bias.angular, lever) + np.cross(omega, rim_motion))
        points[i], frames[i], gaps[i] = p, frame, rim.gaps_m[i]
    normal = frames[:, :, 2].mean(axis=0)
    normal /= np.linalg.norm(normal)
    forward = chassis[:, 0] - (chassis[:, 0] @ normal) * normal
    forward /= np.linalg.norm(forward)
    turning = float(chassis_omega @ normal) * np.cross(normal, forward) @ com_velocity
    return Contacts3D(q=q, v=v, mass_matrix=mass, nonlinear_effects=nle, rows=rows, drift=drift,
                      forward_row=forward @ jcom, forward_drift=float(forward @ com_drift + turning), gaps_m=gaps,
                      contact_points_in_world_m=points, frames_in_world=frames, centers_in_world_m=centers,
                      com_in_world_m=com, com_jacobian=jcom, com_drift=com_drift,
                      chassis_rotation=chassis, com_velocity_in_world_m_s=com_velocity,
                      chassis_angular_velocity_in_world=chassis_omega.copy(), forward_in_world=forward)


def _rim_point_rate(surface, p, u, n, a, radius, center_rate, omega_rate) -> np.ndarray:
    """dP/dt (3, k) [m/s] of the geometric rim contact point for k columns of wheel-centre velocity v_C [m/s] and
    angular velocity omega [rad/s], world frame (module docstring's drift): with G = (I - u u^T) / |w| and
    Pa = I - a a^T, (I + r G Pa N) dP/dt = v_C - r G w_a, w_a = -(n · da) a - (n·a) da, da = omega x a. The drift
    takes one column (its dP/dt - v_C = -r du/dt); the settle's Jacobian one column per unknown."""
    w = n - (n @ a) * a
    g = (np.eye(3) - np.outer(u, u)) / np.linalg.norm(w)
    a_rate = np.cross(omega_rate.T, a).T  # (3, k): omega x a per column
    w_from_axis = -np.outer(a, n @ a_rate) - (n @ a) * a_rate
    project = np.eye(3) - np.outer(a, a)
    shape = surface.normal_derivative(p[0], p[1])
    return np.linalg.solve(np.eye(3) + radius * g @ project @ shape, center_rate - radius * g @ w_from_axis)


def root_configuration(rover: Rover, x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad, q_joints=None) -> np.ndarray:
    """q with the chassis frame at (x, y, z) [m] and fixed-axis roll, pitch, yaw [rad]; other joints neutral."""
    import pinocchio as pin

    q = rover.q_neutral.copy() if q_joints is None else np.array(q_joints, dtype=float)
    q[:3] = (x_m, y_m, z_m)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(roll_rad, pitch_rad, yaw_rad)).coeffs()
    return q


class RestPose:
    """The unknowns of a rest pose, u = (chassis height [m], roll, pitch [rad], passive joint angles [rad] from
    neutral), with the chassis origin's x, y [m] and yaw [rad] given: the configuration they give and the wheels'
    gaps [m] there (contact-point heights above the surface)."""

    def __init__(self, rover: Rover, surface: Surface, x_m: float, y_m: float, yaw_rad: float):
        surface.check_inside(x_m, y_m, "the chassis")
        self.rover, self.surface, self.x_m, self.y_m, self.yaw_rad = rover, surface, x_m, y_m, yaw_rad
        self.data = rover.new_data()
        self.passive = passive_motions(rover)  # (nv, k): a passive joint's unit rate, its coupled followers' too

    def start(self) -> np.ndarray:
        """The chassis at the height where its lowest wheel's rim meets the ground under its origin, level."""
        u = np.zeros(3 + self.passive.shape[1])
        u[0] = self.surface.height(self.x_m, self.y_m) + max(w.radius_m - w.z_in_chassis_m for w in self.rover.wheels)
        return u

    def configuration(self, u) -> np.ndarray:
        import pinocchio as pin

        dv = self.passive @ u[3:]  # joint angles from neutral (continuous joints are (cos, sin) in q), followers too
        return pin.integrate(self.rover.model, root_configuration(self.rover, self.x_m, self.y_m, u[0], u[1], u[2],
                                                                  self.yaw_rad), dv)

    def gaps(self, u) -> np.ndarray:
        import pinocchio as pin

        pin.forwardKinematics(self.rover.model, self.data, self.configuration(u))
        out = []
        for wheel, axis in zip(self.rover.wheels, wheel_axes_in_world(self.rover, self.data)):
            out.append(self._rim_point(wheel, axis)[3])
        return np.array(out)

    def _rim_point(self, wheel, axis):
        """(P, u, n, gap) of one wheel after forward kinematics on ``self.data`` (refusing a point off the map)."""
        center = self.data.oMi[wheel.joint_id].translation
        self.surface.check_inside(center[0], center[1], f"wheel {wheel.joint}")
        point, direction, normal = contact_point(self.surface, center, axis, wheel.radius_m)
        self.surface.check_solid(point[0], point[1], f"wheel {wheel.joint}")
        return point, direction, normal, self.surface.signed_distance_m(point)

    def velocity_of_unknowns(self, u) -> np.ndarray:
        """dv/du (nv, nu): the generalized velocity of a unit rate of each unknown. The free-flyer's v is the
        chassis twist in its own frame: a height rate moves the origin along world z, (R^T e_z, 0); roll and pitch
        rates turn it by the rpy Jacobian in the local frame with the origin fixed; a passive angle is its joint's
        velocity."""
        import pinocchio as pin

        out = np.zeros((self.rover.model.nv, u.size))
        rpy = np.array([u[1], u[2], self.yaw_rad])
        out[:3, 0] = pin.rpy.rpyToMatrix(rpy)[2]  # R^T e_z: the third row of R
        out[3:6, 1:3] = pin.rpy.computeRpyJacobian(rpy, pin.ReferenceFrame.LOCAL)[:, :2]
        out[:, 3:] = self.passive
        return out

    def gaps_and_jacobian(self, u) -> tuple[np.ndarray, np.ndarray]:
        """(gaps [m], d gaps / du): the exact Jacobian of the rim contact points P(q) (module docstring: dP/dt from
        the wheel centre's velocity and the turning axis, the contact point sliding along the rim), chained with the
        surface's distance gradient and :meth:`velocity_of_unknowns`. Pinocchio's joint Jacobians, no differences."""
        import pinocchio as pin

        model, data = self.rover.model, self.data
        pin.computeJointJacobians(model, data, self.configuration(u))  # runs forward kinematics too
        rates = self.velocity_of_unknowns(u)
        gaps, jacobian = np.zeros(len(self.rover.wheels)), np.zeros((len(self.rover.wheels), u.size))
        for i, (wheel, axis) in enumerate(zip(self.rover.wheels, wheel_axes_in_world(self.rover, data))):
            point, direction, normal, gaps[i] = self._rim_point(wheel, axis)
            joint = pin.getJointJacobian(model, data, wheel.joint_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED) @ rates
            point_rate = _rim_point_rate(self.surface, point, direction, normal, axis, wheel.radius_m, joint[:3],
                                         joint[3:])
            jacobian[i] = self.surface.signed_distance_gradient(point) @ point_rate
        return gaps, jacobian

    def put_on_ground(self, u, wheels=slice(None)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, gaps [m], d gaps / du): Gauss-Newton on the gaps of ``wheels`` (default all) from ``u``, with the
        exact Jacobian (:meth:`gaps_and_jacobian`) and minimum-norm steps, halved (on the gaps alone) until the
        gaps shrink."""
        residual, jac = self.gaps_and_jacobian(u)
        for _ in range(60):
            if np.max(np.abs(residual[wheels])) < 1e-13:
                break
            step = np.linalg.lstsq(jac[wheels], -residual[wheels], rcond=None)[0]
            for _halving in range(30):  # the gaps alone while halving; the Jacobian once a step is taken
                trial = u + step
                trial_residual = self.gaps(trial)
                if np.linalg.norm(trial_residual[wheels]) < np.linalg.norm(residual[wheels]):
                    break
                step = 0.5 * step
            else:
                break
            u = trial
            residual, jac = self.gaps_and_jacobian(u)
        return u, residual, jac

    def com_height(self, u) -> float:
        """z of the COM [m]."""
        import pinocchio as pin

        return float(pin.centerOfMass(self.rover.model, self.data, self.configuration(u))[2])

    def com_height_and_gradient(self, u) -> tuple[float, np.ndarray]:
        """(z of the COM [m], its gradient over u) from Pinocchio's COM Jacobian."""
        import pinocchio as pin

        jcom = pin.jacobianCenterOfMass(self.rover.model, self.data, self.configuration(u))
        return float(self.data.com[0][2]), jcom[2] @ self.velocity_of_unknowns(u)


def _settle_free_flyer(rover: Rover, surface: Surface, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0,
                       tolerance_m: float | None = None) -> np.ndarray:
    """Configuration with every wheel touching the surface; the chassis origin at (x, y) [m], its yaw given.

    Gauss-Newton on the wheels' gaps (contact-point heights above the surface) over the chassis height, roll and
    pitch and the passive joints, with the exact Jacobian (:meth:`RestPose.gaps_and_jacobian`) and minimum-norm
    steps.

    Raises:
        TerrainContactError: The wheels cannot all touch the surface.
    """
    from .limits import check_position

    x_m, y_m = check_position("x_m", x_m), check_position("y_m", y_m)
    pose = RestPose(rover, surface, x_m, y_m, yaw_rad)
    unknowns, residual, _ = pose.put_on_ground(pose.start())
    limit = touch_tolerances_m(rover) if tolerance_m is None else tolerance_m
    if not np.all(np.isfinite(residual)) or np.any(np.abs(residual) > limit):
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, residual)},
                                  "the rover's wheels cannot all reach the terrain here (a passive joint at its "
                                  "limit, or a terrain no wheel can touch); move the rover or check the URDF")
    return pose.configuration(unknowns)


def settle_stances_pose_by_pose(rover: Rover, surface: Surface, x_m: float = 0.0, y_m: float = 0.0,
                                yaw_rad: float = 0.0, start=None) -> tuple[np.ndarray, np.ndarray]:
    """(q, gaps [m] per wheel): :func:`rover_pin.articulated.settle_stances` one stance at a time on Pinocchio's
    kinematics (a surface the batch does not take, and the batch's reference in the tests): every stance put on
    the ground by Newton on its gaps from ``start`` (:class:`RestPose`'s unknowns; default the level start), kept
    where the lifted wheels are above the ground, no joint is beyond its limits and the loads that hold the
    energy's minimum there are >= 0 (its KKT conditions: the gravity gradient is a non-negative combination of the
    stance's gap gradients); the lowest COM wins.

    Raises:
        TerrainContactError: No stance carries the rover here.
    """
    from itertools import combinations

    pose = RestPose(rover, surface, x_m, y_m, yaw_rad)
    nw, nu = len(rover.wheels), 3 + pose.passive.shape[1]
    tolerance = touch_tolerances_m(rover)
    weight_N = rover.total_mass_kg * float(np.linalg.norm(rover.model.gravity.linear))
    start = pose.start() if start is None else np.asarray(start, dtype=float)
    best, best_height, best_gaps = None, math.inf, None
    for stance in combinations(range(nw), min(nu, nw)):
        stance = list(stance)
        try:
            u, gaps, jac = pose.put_on_ground(start.copy(), stance)
        except (TerrainError, TerrainContactError):  # an iterate where a wheel finds no single ground point
            continue
        q = pose.configuration(u)
        height, gradient = pose.com_height_and_gradient(u)
        if not _rests_on(rover, stance, q, gaps, jac, gradient * weight_N, tolerance, weight_N):
            continue
        if height < best_height:
            best, best_height, best_gaps = q, float(height), gaps
    if best is None:
        raise TerrainContactError({}, "no stance of the rover's wheels carries it here with the others above the "
                                  "ground; move the rover")
    terms = contacts(rover, surface, best)
    check_wheels_on_terrain(rover, surface, terms.centers_in_world_m, terms.contact_points_in_world_m)
    return best, best_gaps


def check_wheels_on_terrain(rover: Rover, surface: Surface, centers_in_world_m, contact_points_in_world_m) -> None:
    """What a rest pose must meet on a surface, as the settle checks it: every wheel centre on its extent and every
    contact point clear of its holes (TerrainError naming the wheel otherwise)."""
    for wheel, center, point in zip(rover.wheels, centers_in_world_m, contact_points_in_world_m):
        surface.check_inside(center[0], center[1], f"wheel {wheel.joint}")
        surface.check_solid(point[0], point[1], f"wheel {wheel.joint}")


def _settle_free_flyer_unilateral(rover: Rover, surface: Surface, x_m: float = 0.0, y_m: float = 0.0,
                                  yaw_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The rest pose of a rover that need not touch with every wheel: (q, gaps [m] per wheel).

    The pose minimises the potential energy M g z_COM over the chassis height, roll and pitch and the passive
    joints, subject to non-penetration (every wheel's gap >= 0), with the chassis origin at (x, y) and its yaw
    held (scipy's SLSQP, with the exact gradients of the COM height and the gaps: Pinocchio's COM and joint
    Jacobians). A rigid four-wheeler on twisted ground then rests on three wheels and lifts the fourth. The wheels
    that touch (gap within :func:`touch_tolerances_m`) are then put exactly on the surface by
    Gauss-Newton on their gaps alone, as :func:`_settle_free_flyer` does for all.

    Raises:
        TerrainContactError: No pose puts at least three wheels on the ground with the others above it.
    """
    from scipy.optimize import minimize

    pose = RestPose(rover, surface, x_m, y_m, yaw_rad)
    last = {}

    def gaps_and_jacobian(u):  # SLSQP asks for the constraint and its Jacobian at the same u, one after the other
        key = u.tobytes()
        if key not in last:
            last.clear()
            last[key] = pose.gaps_and_jacobian(u)
        return last[key]

    radii = np.array([w.radius_m for w in rover.wheels])
    start = pose.start()
    start[0] -= min(0.0, float(np.min(pose.gaps(start)))) - 0.01 * float(np.max(radii))  # every wheel above ground
    scale = float(np.max(radii))

    def gaps(u):  # the line search asks for values alone: no Jacobian unless one is cached at u
        known = last.get(u.tobytes())
        return pose.gaps(u) if known is None else known[0]

    found = minimize(lambda u: pose.com_height(u) / scale, start, method="SLSQP",  # M g z_COM / (M g scale)
                     jac=lambda u: pose.com_height_and_gradient(u)[1] / scale,
                     constraints=[{"type": "ineq", "fun": lambda u: gaps(u) / scale,
                                   "jac": lambda u: gaps_and_jacobian(u)[1] / scale}],
                     options={"ftol": 1e-14, "maxiter": 300})
    u = found.x
    final, jac = pose.gaps_and_jacobian(u)
    touching = final <= np.maximum(1e-4 * radii, 1e-7)
    if not np.all(np.isfinite(final)) or np.min(final) < -1e-4 * scale or touching.sum() < 3:
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, final)},
                                  "no pose puts three wheels on the ground with the others above it (a terrain "
                                  "the rover cannot stand on here); move the rover or check the URDF")
    for _ in range(30):  # the touching wheels exactly on the surface (minimum-norm Gauss-Newton steps)
        residual = final[touching]
        if np.max(np.abs(residual)) < 1e-13:
            break
        trial = u + np.linalg.lstsq(jac[touching], -residual, rcond=None)[0]
        trial_gaps, trial_jac = pose.gaps_and_jacobian(trial)
        if np.linalg.norm(trial_gaps[touching]) >= np.linalg.norm(residual):
            break
        u, final, jac = trial, trial_gaps, trial_jac
    limit = touch_tolerances_m(rover)
    if np.any(np.abs(final[touching]) > limit[touching]) or np.any(final[~touching] <= 0.0):
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, final)},
                                  "the rover's stance did not settle (a passive joint with no rest here); move "
                                  "the rover or check the URDF")
    return pose.configuration(u), final


@dataclass(frozen=True)
class ContactGeometry:
    """Where the wheels meet the surface at one configuration, on either root (world frame; arrays over the wheels):
    what a view draws, without the Pinocchio terms of :func:`contacts`.

    Attributes:
        points_in_world_m: (n, 3) contact points P [m] (y = 0 on the planar root).
        frames_in_world: (n, 3, c) the contact frames' columns: (t, n) on the planar root, (t, l, n) on the free
            flyer (as :attr:`ConstraintTerms.reaction_rows` orders the components).
        gaps_m: (n,) the rim's height above the surface [m] (< 0: sunk by -gap).
    """

    points_in_world_m: np.ndarray
    frames_in_world: np.ndarray
    gaps_m: np.ndarray


def _planar_geometry(rover: Rover, surface: Surface, data) -> ContactGeometry:
    under = wheel_terrain(surface, wheel_centers_in_world_m(rover, data))
    radii = np.array([w.radius_m for w in rover.wheels])
    return ContactGeometry(in_space(under.contact_points_in_world_m(radii)),
                           np.stack([in_space(under.tangents_in_world), in_space(under.normals_in_world)], axis=2),
                           under.distances_m - radii)


def _free_flyer_geometry(rover: Rover, surface: Surface, data) -> ContactGeometry:
    centers = np.array([data.oMi[w.joint_id].translation for w in rover.wheels])
    rim = rim_contacts(surface, centers, np.array(wheel_axes_in_world(rover, data)), [w.radius_m for w in rover.wheels],
                       [w.joint for w in rover.wheels])
    return ContactGeometry(rim.points_in_world_m, rim.frames_in_world, rim.gaps_m)


def contact_geometry(rover: Rover, surface: Surface, q, data=None) -> ContactGeometry:
    """The wheels' contact points, frames and gaps at q (:class:`ContactGeometry`), on the rover's root; ``data``:
    the caller's own Pinocchio Data (a fresh one by default)."""
    import pinocchio as pin

    data = rover.new_data() if data is None else data
    pin.forwardKinematics(rover.model, data, np.asarray(q, dtype=float))
    return CONTACT_ROOTS[bool(rover.spatial)].geometry(rover, surface, data)


# --- the two roots: where the root joint is chosen -----------------------------------------------------------------


@dataclass(frozen=True)
class ContactRoot:
    """One root joint's contact functions (:data:`CONTACT_ROOTS`): the rows, the settle and the unilateral settle
    with one signature on both roots, and whether the rover stays in the plane y = 0 heading along +x."""

    name: str
    contacts: Callable  # (rover, surface, q, v, data) -> ConstraintTerms
    settle: Callable  # (rover, surface, x_m, y_m, yaw_rad, tolerance_m) -> q
    settle_unilateral: Callable  # (rover, surface, x_m, y_m, yaw_rad) -> (q, gaps [m])
    geometry: Callable  # (rover, surface, data after forward kinematics) -> ContactGeometry
    in_plane: bool


CONTACT_ROOTS = {
    False: ContactRoot("planar", contact_kinematics,
                       lambda rover, surface, x_m, y_m, yaw_rad, tolerance_m: _settle_planar(rover, surface, x_m,
                                                                                          tolerance_m),
                       lambda rover, surface, x_m, y_m, yaw_rad: _settle_planar_unilateral(rover, surface, x_m),
                       _planar_geometry, in_plane=True),
    True: ContactRoot("free-flyer", free_flyer_contacts, _settle_free_flyer, _settle_free_flyer_unilateral,
                      _free_flyer_geometry, in_plane=False),
}
"""The two roots by ``rover.spatial``: the one place the contact layer chooses between them."""


def contacts(rover: Rover, surface: Surface, q, v=None, data=None) -> ConstraintTerms:
    """The wheels' constraint rows and drift at (q, v): (t, n) per wheel for a planar rover
    (:func:`contact_kinematics`), (t, l, n) for a spatial one (:func:`free_flyer_contacts`)."""
    return CONTACT_ROOTS[bool(rover.spatial)].contacts(rover, surface, q, v, data)


def check_in_plane(rover: Rover, y_m: float, yaw_rad: float) -> None:
    """Refuse a y or a heading for a rover on the planar root."""
    if CONTACT_ROOTS[bool(rover.spatial)].in_plane and (y_m or yaw_rad):
        name, value = ("y_m", y_m) if y_m else ("yaw_rad", yaw_rad)
        raise OptionError(name, value, "a planar rover stands in the plane y = 0 heading along +x; load it with "
                          "spatial=True for a position across or a heading")


def settle(rover: Rover, surface: Surface, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0,
           tolerance_m: float | None = None) -> np.ndarray:
    """Configuration with every wheel touching the surface, the chassis origin at (x, y) [m] with yaw [rad] (a
    planar rover takes x only): Gauss-Newton on the wheels' gaps with their exact Jacobian and minimum-norm steps.

    Raises:
        OptionError: A y or a yaw for a planar rover.
        TerrainContactError: The wheels cannot all touch the surface (gaps beyond ``tolerance_m``, by default
            :func:`touch_tolerances_m`).
    """
    check_in_plane(rover, y_m, yaw_rad)
    return CONTACT_ROOTS[bool(rover.spatial)].settle(rover, surface, x_m, y_m, yaw_rad, tolerance_m)


def settle_unilateral(rover: Rover, surface: Surface, x_m: float = 0.0, y_m: float = 0.0,
                      yaw_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(q, gaps [m] per wheel): the rest pose of a rover that need not touch with every wheel, its lowest COM with
    every gap >= 0; the wheels within :func:`touch_tolerances_m` touch. Planar: a rigid rover on two wheels
    (:func:`_settle_planar_unilateral`); spatial: SLSQP on the energy (:func:`_settle_free_flyer_unilateral`).

    Raises:
        OptionError: A y or a yaw for a planar rover.
        TerrainContactError: No stance carries the rover here.
    """
    check_in_plane(rover, y_m, yaw_rad)
    return CONTACT_ROOTS[bool(rover.spatial)].settle_unilateral(rover, surface, x_m, y_m, yaw_rad)
