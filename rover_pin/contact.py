"""Rolling contact of wheels on a terrain: contact points, constraint rows and their drift terms.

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
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from .errors import TerrainContactError, TerrainError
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
class ContactKinematics:
    """Contact geometry and constraint terms of all wheels at one state (q, v).

    Attributes:
        q: Configuration.
        v: Velocity.
        mass_matrix: M(q), nv x nv [kg, kg·m, kg·m^2].
        nonlinear_effects: b(q, v) = Coriolis, centrifugal and gravity generalized forces, nv [N, N·m].
        rows: Constraint rows A, (2 n_wheels) x nv; tangential rows first, then normal rows.
        drift: A_dot v terms, 2 n_wheels [m/s^2], same order: A a + drift = 0 holds on the constraint.
        contact_points_in_world: (n_wheels, 2) contact points P (x, z) [m].
        tangents_in_world: (n_wheels, 2) unit tangents t (x, z).
        normals_in_world: (n_wheels, 2) unit normals n (x, z), out of the ground.
        curvatures_per_m: (n_wheels,) terrain curvature at the contact [1/m].
        gaps_m: (n_wheels,) distance from the rim to the terrain [m] (0 in contact, > 0 in the air).
        forward_row: COM velocity along the reference tangent as a row (1 x nv) [-].
        forward_drift: Its drift term [m/s^2].
        reference_tangent_in_world: Unit reference tangent (x, z): mean of the wheels' tangents.
    """

    q: np.ndarray
    v: np.ndarray
    mass_matrix: np.ndarray
    nonlinear_effects: np.ndarray
    rows: np.ndarray
    drift: np.ndarray
    contact_points_in_world: np.ndarray
    tangents_in_world: np.ndarray
    normals_in_world: np.ndarray
    curvatures_per_m: np.ndarray
    gaps_m: np.ndarray
    forward_row: np.ndarray
    forward_drift: float
    reference_tangent_in_world: np.ndarray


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


def settle_unilateral(rover: Rover, terrain: Surface, x_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(q, stance): the rest pose of a rigid planar rover (no passive joint) where not every wheel can touch.

    Its pose is the chassis root's height and pitch at the abscissa ``x_m`` [m]; the rest pose minimises the
    potential energy (the COM's height) subject to every gap >= 0, at a vertex: two wheels on the ground, with the
    others above it and the COM (along gravity, -z) between their contact points. Newton with the exact Jacobian
    n_i · dC_i/du (:func:`settle`'s) puts each pair of wheels on the ground; wheels within the touch tolerance
    join the stance. The lowest COM among the candidates wins.

    Raises:
        TerrainContactError: The rover has passive joints (not built: the planar settle of an articulated rover
            needs every wheel down), or no pair of wheels carries it with the others above the ground.
    """
    import pinocchio as pin

    from .limits import check_position

    model, data = rover.model, rover.new_data()
    tolerance = touch_tolerances_m(rover)
    gaps_and_jacobian = _gap_evaluator(rover, terrain, data, [1, 2])
    if rover.passive_joints:
        raise TerrainContactError({}, "an articulated planar rover rests with every wheel down here or not at all "
                                  "(its unilateral settle is 3-D only: spatial=True)")
    start = rover.q_neutral.copy()
    start[0] = check_position("x_m", x_m)
    start[1] = float(terrain.height(x_m)) + max(w.radius_m - w.z_in_chassis_m for w in rover.wheels)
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
    return best, np.abs(best_gaps) <= tolerance


def _gap_evaluator(rover: Rover, terrain: Surface, data, free):
    """q -> (gaps [m], d gaps / d v over the velocities ``free`` (n_wheels, len(free)), the feet's x [m]): each
    wheel's distance to the terrain minus its radius, with the exact Jacobian n_i · dC_i/dv (the distance changes
    along the normal at the foot)."""
    import pinocchio as pin

    model = rover.model
    radii = np.array([w.radius_m for w in rover.wheels])
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def evaluate(q):
        pin.computeJointJacobians(model, data, q)  # runs forward kinematics too
        under = wheel_terrain(terrain, wheel_centers_in_world_m(rover, data))
        jac = np.array([(under.normals_in_world[i] @ pin.getJointJacobian(model, data, w.joint_id, lwa)[[0, 2]])
                        [free] for i, w in enumerate(rover.wheels)])
        return under.distances_m - radii, jac, under.feet_x_m

    return evaluate


def _gauss_newton(evaluate, q, model, free, wheels=slice(None)):
    """(q, gaps, feet x): Gauss-Newton on the gaps of ``wheels`` (default all) over the velocities ``free``, with
    minimum-norm steps halved until the gaps shrink (far from contact on a curved profile), from ``q``."""
    import pinocchio as pin

    gaps, jac, feet = evaluate(q)
    for _ in range(60):
        if np.max(np.abs(gaps[wheels])) < 1e-13:
            break
        step = np.linalg.lstsq(jac[wheels], -gaps[wheels], rcond=None)[0]
        for _halving in range(30):
            dv = np.zeros(model.nv)
            dv[free] = step
            trial = pin.integrate(model, q, dv)
            trial_gaps, trial_jac, trial_feet = evaluate(trial)
            if np.linalg.norm(trial_gaps[wheels]) < np.linalg.norm(gaps[wheels]):
                break
            step = 0.5 * step
        else:
            break
        q, gaps, jac, feet = trial, trial_gaps, trial_jac, trial_feet
        if np.max(np.abs(step)) < 1e-15:
            break
    return q, gaps, feet


def settle(rover: Rover, terrain: Surface, x_m: float = 0.0, tolerance_m: float | None = None) -> np.ndarray:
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
    free = [1, 2] + [model.joints[model.getJointId(name)].idx_v for name in rover.passive_joints]
    q, gaps, _ = _gauss_newton(_gap_evaluator(rover, terrain, data, free), q, model, free)
    limit = touch_tolerances_m(rover) if tolerance_m is None else tolerance_m
    if not np.all(np.isfinite(gaps)) or np.any(np.abs(gaps) > limit):
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, gaps)})
    return q
