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

from dataclasses import dataclass

import numpy as np

from .errors import TerrainContactError, TerrainError
from .model import Rover
from .terrain import Terrain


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


def contact_kinematics(rover: Rover, terrain: Terrain, q, v=None) -> ContactKinematics:
    """Pinocchio terms (M, b, Jacobians, drift) and the wheels' contact rows at (q, v)."""
    import pinocchio as pin

    model, data = rover.model, rover.data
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
    rows = np.zeros((2 * n, model.nv))
    drift = np.zeros(2 * n)
    points, tangents, normals = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    curvatures, gaps = np.zeros(n), np.zeros(n)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for i, wheel in enumerate(rover.wheels):
        r = wheel.radius_m
        center = data.oMi[wheel.joint_id].translation[[0, 2]]
        foot_x, distance = terrain.closest_point(center)
        t, nrm, kappa = terrain.frame_at(foot_x)
        if 1.0 - r * kappa <= 1e-9:
            raise TerrainError(terrain.name, f"at x = {foot_x:.3f} m the terrain curves with radius "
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
        points[i] = center - r * nrm
        tangents[i], normals[i], curvatures[i], gaps[i] = t, nrm, kappa, distance - r
    t_ref = tangents.mean(axis=0)
    t_ref /= np.linalg.norm(t_ref)
    return ContactKinematics(q=q, v=v, mass_matrix=mass, nonlinear_effects=nle, rows=rows, drift=drift,
                             contact_points_in_world=points, tangents_in_world=tangents, normals_in_world=normals,
                             curvatures_per_m=curvatures, gaps_m=gaps, forward_row=t_ref @ jcom[[0, 2]],
                             forward_drift=float(t_ref @ com_drift[[0, 2]]), reference_tangent_in_world=t_ref)


def wheel_gaps_m(rover: Rover, terrain: Terrain, q) -> np.ndarray:
    """Distance from each wheel's rim to the terrain [m] at configuration q (negative = penetration)."""
    import pinocchio as pin

    pin.forwardKinematics(rover.model, rover.data, q)
    gaps = np.empty(len(rover.wheels))
    for i, wheel in enumerate(rover.wheels):
        center = rover.data.oMi[wheel.joint_id].translation[[0, 2]]
        gaps[i] = terrain.closest_point(center)[1] - wheel.radius_m
    return gaps


def settle(rover: Rover, terrain: Terrain, x_m: float = 0.0, tolerance_m: float = 1e-7) -> np.ndarray:
    """Configuration with every wheel touching the terrain, the chassis root at abscissa ``x_m`` [m].

    Solves for the root height and pitch and the passive joint angles (nonlinear least squares on the wheels' gaps).

    Raises:
        TerrainContactError: The wheels cannot all touch the terrain.
    """
    import pinocchio as pin
    from scipy.optimize import least_squares

    model = rover.model
    q_ref = rover.q_neutral.copy()
    q_ref[0] = x_m
    lowest = max(w.radius_m - w.z_in_chassis_m for w in rover.wheels)
    q_ref[1] = float(terrain.height(x_m)) + lowest
    free = [1, 2] + [model.joints[model.getJointId(name)].idx_v for name in rover.passive_joints]

    def configuration(u):
        dv = np.zeros(model.nv)
        dv[free] = u
        return pin.integrate(model, q_ref, dv)

    def residual(u):
        return wheel_gaps_m(rover, terrain, configuration(u))

    u0 = np.zeros(len(free))
    try:
        method = "lm" if len(rover.wheels) >= len(free) else "trf"
        solution = least_squares(residual, u0, method=method, xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    except (ValueError, np.linalg.LinAlgError) as e:
        raise TerrainContactError({w.joint: float("nan") for w in rover.wheels}, f"settling failed ({e})") from e
    q = configuration(solution.x)
    gaps = wheel_gaps_m(rover, terrain, q)
    if np.max(np.abs(gaps)) > tolerance_m:
        raise TerrainContactError({w.joint: float(g) for w, g in zip(rover.wheels, gaps)})
    return q

