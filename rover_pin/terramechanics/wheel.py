"""Rigid wheel on soft soil: Bekker (the paper's Eqs. 7-12) and Wong-Reece stress integrals, vectorised.

Geometry and signs (wheel frame, the wheel driving forward in +x):
    * theta [rad] is measured at the wheel centre from the downward vertical, positive toward the front;
      the contact runs from the entry angle theta_1 = acos(1 - z / r) (front) to the exit angle theta_2 <= 0 (rear).
    * sinkage z [m] > 0 is the depth of the lowest rim point below the undisturbed surface; the local sinkage is
      zeta(theta) = r (cos theta - cos theta_1).
    * slip i [-]: driving (r omega >= v): i = (r omega - v) / (r omega) in [0, 1] (the paper's definition);
      braking or skid (v > r omega): i = (r omega - v) / v in [-1, 0). In the shear displacement the speed ratio is
      v / (r omega) = 1 - i when driving and 1 / (1 + i) in skid.
    * sinkage rate [m/s] = dz/dt > 0 when the wheel sinks deeper. The damping term of Eq. 9 then reads
      F_n += c_z dz/dt, which opposes the motion (the paper writes -c_z z_dot with z_dot the upward velocity).

Slip-sinkage (``Soil.slip_sinkage``; "none", the paper's model, by default). Both change only the normal stress
sigma = k zeta^n (and with it the shear tau = (c + sigma tan phi)(...)), so under a load the wheel sinks deeper as it
slips; with i+ = clip(i, 0, 1) (skid is left as it is) and both exactly the paper's model at i = 0:
    * "lyasko" (Lyasko 2010, J. Terramechanics 47: z = z0 (1 + i) / (1 - 0.5 i)): only the static part of the
      sinkage compresses the soil, the rest being dug out by the slipping rim, so sigma = k (s zeta)^n with
      s(i) = (1 - 0.5 i+) / (1 + i+). Under a load the sinkage grows by at most Lyasko's factor 1 / s (a little
      less: the deeper contact is also longer; the tests measure it).
    * "ding" (Ding et al. 2011, J. Terramechanics 48: n = n0 + n1 i): the exponent n(i) = n + n1 i+.

Grousers (lugs of height h [m] on the rim of radius r; ``lug_height_m``, 0 by default, which is the smooth wheel):
the soil between the lugs is carried with the wheel and shears on the cylinder through the lugs at the shear radius
r_s = r + lambda h, with lambda = ``Soil.lug_shear_fraction`` in [0, 1] (1 by default: shear along the lug tips,
Jia, Smith and Peng 2012, Robotica 30; a fraction of the lug height is the equivalent radius with which Ding et al.
2011, J. Terramechanics 48, fit their lugged wheels). The normal stress stays on the rim (the sinkage z and the
contact angles are the rim's), and the slip is defined with the rim radius, v = (1 - i) r omega. The soil at contact
angle theta on the shear cylinder moves relative to the wheel centre at omega r_s - v cos theta along the rim, so
    j(theta) = r_s (theta_1 - theta) - (1 - i) r (sin theta_1 - sin theta)
             = r_s [(theta_1 - theta) - rho' (sin theta_1 - sin theta)],  rho' = (v / r omega) r / r_s,
and the shear acts at r_s: F_t = r_s b int tau cos, its vertical part r_s b int tau sin, T_r = r_s^2 b int tau. With
h = 0 all of this is the smooth wheel. The lug count does not enter the forces; :func:`lugs_in_contact` says how many
lugs the contact arc holds (the model assumes at least one, so that the soil between lugs is carried).

Outputs (soil on the wheel): compaction resistance R_c [N] (rearward), traction F_t [N] (forward), normal force
F_n [N] (upward), resisting torque T_r [N·m] (opposing the wheel's spin), drawbar pull DP = F_t - R_c [N].

Quadrature: composite Gauss-Legendre panels graded geometrically toward the end where sigma ~ (theta_1 - theta)^n is
singular (the entry angle, and theta_2 for the Wong-Reece rear region), shared by every state, so a batch of states
is a handful of array operations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import WheelStateError
from . import ruts
from .soil import Soil
from .soil_columns import soil_of_states

MODELS = ("bekker", "wong-reece")


@lru_cache(maxsize=8)
def graded_rule(panels: int = 7, order: int = 8, ratio: float = 0.18):
    """Nodes and weights on [0, 1] of a composite Gauss rule graded geometrically toward 0."""
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.concatenate([[0.0], ratio ** np.arange(panels - 1, -1, -1.0)])
    nodes = np.concatenate([lo + (hi - lo) * (x + 1) / 2 for lo, hi in zip(edges[:-1], edges[1:])])
    weights = np.concatenate([w * (hi - lo) / 2 for lo, hi in zip(edges[:-1], edges[1:])])
    return nodes, weights


SERIES_TERMS = 11
"""Terms of the Taylor series of cos and sin in :func:`_trig_series`: the first left out is below
(pi/2)^22 / 22! = 1.8e-17, so for entry angles up to pi/2 (any sinkage below the radius) the series is exact to
rounding."""


SERIES_MIN_STATES = 32
"""Below this many states :func:`_trig_series` calls cos and sin directly (per-call overhead wins there)."""


@lru_cache(maxsize=4)
def _series_coefficients(panels: int = 7, order: int = 8, ratio: float = 0.18, about_end: bool = False):
    """(C, S), each (SERIES_TERMS, nodes): cos(theta_1 v_k) = sum_p theta_1^(2p) C[p, k] and
    sin(theta_1 v_k) = theta_1 sum_p theta_1^(2p) S[p, k], with v = 1 - u the nodes of :func:`graded_rule` as
    fractions of theta_1 (``about_end``: v = u): C[p, k] = (-1)^p v_k^(2p) / (2p)!, S[p, k] = (-1)^p v_k^(2p+1) / (2p+1)!."""
    u, _ = graded_rule(panels, order, ratio)
    v = u if about_end else 1.0 - u
    p = np.arange(SERIES_TERMS)[:, None]
    sign = (-1.0) ** p
    cos_coef = sign * v ** (2 * p) / np.array([float(math.factorial(2 * k)) for k in range(SERIES_TERMS)])[:, None]
    sin_coef = sign * v ** (2 * p + 1) / np.array([float(math.factorial(2 * k + 1)) for k in range(SERIES_TERMS)])[:, None]
    return cos_coef, sin_coef


def _trig_series(theta1, about_end: bool = False, rule=(7, 8, 0.18)):
    """cos and sin of the nodes theta_1 (1 - u_k) (``about_end``: theta_1 u_k) of :func:`graded_rule` ``(*rule)``,
    (states, nodes), without a transcendental call per node: a power series in theta_1^2 whose coefficients hold the
    nodes (:func:`_series_coefficients`), evaluated as two matrix products. numpy's cos costs about 5 ns a value
    here; the products cost a tenth of that."""
    if theta1.size < SERIES_MIN_STATES:  # a few states: two numpy calls beat the series' seven
        u, _ = graded_rule(*rule)
        nodes = np.multiply.outer(theta1, u if about_end else 1.0 - u)
        return np.cos(nodes), np.sin(nodes)
    return _series(_series_powers(theta1), rule, about_end)


@lru_cache(maxsize=1)
def _skid_rule():
    """The rule of each skid interval: on [0, 1], graded toward both ends, 6 panels of 8 points a side (96 nodes).
    Against adaptive quad on 192 random skid states (8 soils, Bekker and Wong-Reece, r 0.05-0.5 m, z/r up to 0.95,
    i down to -1) its worst relative error is 5.5e-7, as with 7 panels (112 nodes); 5 panels reach 2.2e-6."""
    u, w = graded_rule(6, 8, 0.18)
    return np.concatenate([0.5 * u, 1.0 - 0.5 * u]), np.concatenate([0.5 * w, 0.5 * w])


@lru_cache(maxsize=1)
def _both_ends_rule():
    """A composite Gauss rule on [0, 1] graded toward both ends (for the symmetric contact near rest)."""
    u, w = graded_rule(5, 6, 0.2)
    return np.concatenate([0.5 * u, 1.0 - 0.5 * u]), np.concatenate([0.5 * w, 0.5 * w])


@dataclass(frozen=True, eq=False)
class WheelForces:
    """Soil forces on a wheel (arrays broadcast over the states given).

    Attributes:
        theta1_rad: Entry angle [rad].
        theta2_rad: Exit angle [rad] (<= 0).
        thetam_rad: Angle of maximum normal stress [rad] (Wong-Reece; 0 for Bekker).
        compaction_resistance_N: R_c [N].
        traction_N: F_t [N].
        normal_N: F_n [N], including the damping term.
        resisting_torque_Nm: T_r [N·m].
        lateral_N: F_y [N] along the wheel's left axis l (shear + bulldozing), when a lateral slip was given
            (see :mod:`.lateral`); None otherwise.
        bulldozing_N: The side-wall bulldozing part of F_y [N].
        overturning_moment_Nm: M_t [N·m], the lateral stresses' moment about the wheel centre, about t.
        aligning_moment_Nm: M_n [N·m], their moment about the wheel centre, about n.
    """

    theta1_rad: np.ndarray
    theta2_rad: np.ndarray
    thetam_rad: np.ndarray
    compaction_resistance_N: np.ndarray
    traction_N: np.ndarray
    normal_N: np.ndarray
    resisting_torque_Nm: np.ndarray
    lateral_N: np.ndarray | None = None
    bulldozing_N: np.ndarray | None = None
    overturning_moment_Nm: np.ndarray | None = None
    aligning_moment_Nm: np.ndarray | None = None

    @property
    def drawbar_pull_N(self) -> np.ndarray:
        """DP = F_t - R_c [N]."""
        return self.traction_N - self.compaction_resistance_N


WHEEL_SIZE_M = (1e-3, 10.0)
"""The range of wheel radii and widths the stress integrals are checked for [m] (a 1 mm lab wheel to a 10 m one):
outside it their terms overflow or vanish below round-off."""


def check_wheel(radius_m, width_m) -> None:
    """Refuse non-finite wheel dimensions or ones outside :data:`WHEEL_SIZE_M`."""
    low, high = WHEEL_SIZE_M
    for name, value in (("radius", radius_m), ("width", width_m)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise WheelStateError(f"{name} [m]", value, "must be a finite number > 0")
        if not low <= value <= high:
            raise WheelStateError(f"{name} [m]", value, f"must be from {low:g} to {high:g} m, the range of wheel "
                                  "sizes the model is checked for")


def check_state(radius_m, sinkage_m, slip, sinkage_rate_m_s=0.0) -> None:
    """Refuse sinkage outside [0, r), |slip| > 1, and NaN."""
    z, i, zd = (np.asarray(a, dtype=float) for a in (sinkage_m, slip, sinkage_rate_m_s))
    if not np.all(np.isfinite(z)):
        raise WheelStateError("sinkage [m]", z, "must be finite")
    if np.any(z < 0) or np.any(z >= radius_m):
        bad = z[(z < 0) | (z >= radius_m)].ravel()[0]
        raise WheelStateError("sinkage [m]", float(bad), f"must be in [0, r) = [0, {radius_m}) m")
    if not np.all(np.isfinite(i)) or np.any(np.abs(i) > 1):
        bad = i[~(np.abs(i) <= 1)].ravel()[0]
        raise WheelStateError("slip", float(bad), "must be in [-1, 1] (> 0 driving, < 0 skid)")
    if not np.all(np.isfinite(zd)):
        raise WheelStateError("sinkage rate [m/s]", zd, "must be finite")


def speed_ratio(slip):
    """v / (r omega) from the slip: 1 - i when driving (i >= 0), 1 / (1 + i) in skid (i < 0) [-]."""
    slip = np.asarray(slip, dtype=float)
    return np.where(slip >= 0, 1.0 - slip, 1.0 / np.maximum(1.0 + slip, 1e-12))


def slip_from_speeds(forward_speed_m_s, wheel_speed_m_s, regularisation_m_s: float = 1e-2):
    """Slip from the wheel-centre speed v and the rim speed r omega [m/s], continuous through rest.

    i = (r omega - v) / max(|r omega|, |v|, v_eps). For |r omega| or |v| above v_eps this is the paper's driving slip
    or the skid slip; near rest (both below v_eps = ``regularisation_m_s``) it is linear in the speed difference,
    so there is no division by zero and the forces are continuous. Clipped to [-1, 1].
    """
    v = np.asarray(forward_speed_m_s, dtype=float)
    w = np.asarray(wheel_speed_m_s, dtype=float)
    scale = np.maximum(np.maximum(np.abs(w), np.abs(v)), regularisation_m_s)
    return np.minimum(np.maximum((w - v) / scale, -1.0), 1.0)


def rest_blend(forward_speed_m_s, wheel_speed_m_s, regularisation_m_s: float = 1e-2):
    """Motion factor s = 1 - exp(-(v^2 + (r omega)^2) / v_eps^2) in [0, 1): 0 at rest, 1 once moving.

    Used by :func:`wheel_forces` (``motion``) to make the paper's rolling-wheel model continuous down to rest:
    at rest the contact is symmetric (theta_2 = -theta_1) and nothing has sheared, so R_c = F_t = T_r = 0 and the
    rover can stand still; once moving (s = 1 to machine precision above about 6 v_eps) it is exactly Eqs. 7-12.
    The factor is smooth (C-infinity) in the speeds, which implicit integrators need near rest.
    """
    v = np.asarray(forward_speed_m_s, float)
    w = np.asarray(wheel_speed_m_s, float)
    return -np.expm1(-(v * v + w * w) / regularisation_m_s**2)


def wheel_forces(soil: Soil, radius_m: float, width_m: float, sinkage_m, slip, sinkage_rate_m_s=0.0,
                 model: str = "bekker", damping_Ns_m=0.0, rear_angle: bool | None = None,
                 check: bool = True, motion=None, lateral_slip=None, bulldozing: bool = True,
                 lug_height_m: float = 0.0, rut: ruts.Rut | None = None) -> WheelForces:
    """Soil forces on a rigid wheel, vectorised over sinkage, slip and sinkage rate.

    Args:
        soil: The soil, or a :class:`.soil_columns.SoilColumns` holding one soil per state.
        radius_m: Wheel radius r [m].
        width_m: Wheel width b [m].
        sinkage_m: Sinkage z [m], 0 <= z < r.
        slip: Slip i in [-1, 1] (see the module docstring).
        sinkage_rate_m_s: dz/dt [m/s], > 0 sinking.
        model: "bekker" (the paper: theta_2 = 0, sigma from Eq. 11 over the whole contact) or "wong-reece"
            (theta_m = (c1 + c2 i) theta_1, Wong and Reece's rear-region stress).
        damping_Ns_m: c_z of Eq. 9 [N·s/m].
        rear_angle: Wong-Reece only: use theta_2 = -acos(1 - lambda z / r) with lambda = soil.rear_ratio (default:
            when soil.rear_ratio > 0); otherwise theta_2 = 0.
        check: Validate the inputs (skip in hot loops that already did).
        motion: Optional motion factor s in [0, 1] per state (see :func:`rest_blend`): the exit angle becomes
            theta_2 - (1 - s) (theta_1 + theta_2) and the shear displacement is scaled by s. None means s = 1.
        lateral_slip: Optional lateral slip ratio lambda_l per state (:func:`.lateral.lateral_slip_ratio`; from a
            slip angle, :func:`.lateral.lateral_slip_ratio_from_angle`): adds the lateral force and moments of
            :mod:`.lateral` (not blended by ``motion``). The other forces do not depend on it.
        bulldozing: With ``lateral_slip``: include the side-wall bulldozing force.
        lug_height_m: Grouser height h [m] >= 0 (module docstring); 0 is the smooth wheel. The lateral terms do
            not depend on it.
        rut: The memory of the passes ahead in the same track (:mod:`.ruts`), per state; None (the default) is
            virgin soil. The sinkage is then still measured from the undisturbed surface, and ``theta1_rad`` is the
            angle at which the rim enters the rut.
    """
    if model not in MODELS:
        raise WheelStateError("model", model, f"must be one of {', '.join(MODELS)}")
    if check:
        check_wheel(radius_m, width_m)
        check_state(radius_m, sinkage_m, slip, sinkage_rate_m_s)
        check_lugs(lug_height_m, radius_m)
        if rut is not None:
            ruts.check_rut(rut.depth_m, rut.pressure_Pa, radius_m, rut.shear_m)
    if lateral_slip is not None and soil.per_state:
        raise WheelStateError("soil", soil.name, "the lateral terms take one Soil, not soil columns")
    r, b = float(radius_m), float(width_m)
    z, i, zd, damping, blend, lam, shape = _states(sinkage_m, slip, sinkage_rate_m_s, damping_Ns_m, motion,
                                                    lateral_slip)
    if rut is not None and not (np.shape(rut.depth_m) == np.shape(rut.pressure_Pa) == (z.size,)):
        rut = ruts.Rut(*(np.broadcast_to(np.asarray(a, float), shape).ravel()
                         for a in (rut.depth_m, rut.pressure_Pa, rut.shear_m)))
    if soil.per_state and len(soil) != z.size:
        raise WheelStateError("soil", soil.name, f"holds {len(soil)} states' columns for {z.size} states")
    if _bekker_rut_fast(model, blend, lam, i, rut):
        r_shear = r + soil.lug_shear_fraction * float(lug_height_m) if lug_height_m else r
        return _bekker_rut_forces(soil, r, r_shear, b, z, i, zd, damping, rut, shape)
    if z.size > CHUNK_STATES:  # cache-sized pieces: the (states x nodes) temporaries then stay in cache
        return _chunked(soil, r, b, z, i, zd, model, damping, rear_angle, blend, lam, bulldozing, lug_height_m, shape,
                        rut)
    skid = i < 0
    any_skid = bool(skid.any())
    if any_skid and not skid.all():  # skid states need more nodes: compute the two groups apart
        parts = [wheel_forces(soil_of_states(soil, m), r, b, z[m], i[m], zd[m], model, damping[m], rear_angle,
                              check=False, motion=None if blend is None else blend[m],
                              lateral_slip=None if lam is None else lam[m], bulldozing=bulldozing,
                              lug_height_m=lug_height_m, rut=None if rut is None else rut.take(m))
                 for m in (~skid, skid)]
        merged = {}
        for name in _FIELDS + (_LATERAL_FIELDS if lam is not None else ()):
            out = np.empty(z.size)
            out[~skid], out[skid] = getattr(parts[0], name), getattr(parts[1], name)
            merged[name] = out.reshape(shape)
        return WheelForces(**merged)
    r_shear = r + soil.lug_shear_fraction * float(lug_height_m) if lug_height_m else r
    if rut is not None:
        return _rut_states(soil, r, r_shear, b, z, i, zd, damping, blend, lam, bulldozing, model, rear_angle,
                           any_skid, shape, rut)
    angles = _contact_angles(soil, r, r_shear, z, i, model, rear_angle, blend, any_skid)
    if model == "bekker" and not any_skid and lam is None:  # what a simulation evaluates most
        return _bekker_states(soil, r, r_shear, b, angles, i, zd, damping, blend, shape)
    return _general_states(soil, r, r_shear, b, angles, i, zd, damping, blend, lam, bulldozing, model, any_skid,
                           shape)


def _states(sinkage_m, slip, sinkage_rate_m_s, damping_Ns_m, motion, lateral_slip):
    """(z, i, dz/dt, damping, motion or None, lateral slip or None) as flat arrays of one length, and their shape."""
    z, i, zd = np.asarray(sinkage_m, dtype=float), np.asarray(slip, dtype=float), np.asarray(sinkage_rate_m_s, float)
    if lateral_slip is not None:
        z, i, zd, lateral_slip = np.broadcast_arrays(z, i, zd, np.asarray(lateral_slip, dtype=float))
    elif not (z.shape == i.shape == zd.shape and z.ndim == 1):  # the hot path passes matching 1-D arrays
        z, i, zd = np.broadcast_arrays(z, i, zd)
    shape = z.shape
    z, i, zd = z.ravel(), i.ravel(), zd.ravel()
    damping = np.asarray(damping_Ns_m, dtype=float)
    if damping.shape != shape:
        damping = np.broadcast_to(damping, shape)
    damping = damping.ravel()
    if motion is None:
        blend = None
    else:
        blend = np.asarray(motion, dtype=float)
        if blend.shape != shape:
            blend = np.broadcast_to(blend, shape)
        blend = blend.ravel()
    lam = None if lateral_slip is None else lateral_slip.ravel()
    return z, i, zd, damping, blend, lam, shape


def _contact_angles(soil, r, r_shear, z, i, model, rear_angle, blend, any_skid):
    """(theta_1, theta_2, theta_m [rad], cos theta_1, sin theta_1, rho) of the states: the entry, exit and
    peak-stress angles of the contact and the speed ratio rho (module docstring), grousers and the blend toward
    rest included."""
    cos1 = 1.0 - z / r  # in (0, 1] since 0 <= z < r
    theta1 = np.arccos(cos1)
    sin1 = np.sin(theta1)
    rho = speed_ratio(i) if any_skid else 1.0 - i
    differs = r_shear != r  # a bool for one shear radius: np.any of it would cost 4 us of every call
    if differs if isinstance(differs, bool) else np.any(differs):  # grousers: rho' = (v / r omega) r / r_s
        rho = rho * (r / r_shear)
    if model == "bekker":
        thetam = np.zeros(z.size)
        theta2 = thetam
    else:
        thetam = np.clip(soil.c1 + soil.c2 * i, 0.0, 1.0) * theta1
        use_rear = bool(np.any(soil.rear_ratio > 0)) if rear_angle is None else rear_angle
        theta2 = -np.arccos(np.clip(1.0 - soil.rear_ratio * z / r, -1.0, 1.0)) if use_rear else np.zeros_like(theta1)
    if blend is not None:  # toward rest: the contact widens to the symmetric static one
        theta2 = theta2 - (1.0 - blend) * (theta1 + theta2)
        if model == "bekker":
            thetam = np.minimum(thetam, theta2)
    return theta1, theta2, thetam, cos1, sin1, rho


def _bekker_states(soil, r, r_shear, b, angles, i, zd, damping, blend, shape) -> WheelForces:
    """Bekker states without skid or lateral slip (the simulations' hot path), through :func:`_bekker_kernel`."""
    theta1, theta2, thetam, cos1, sin1, rho = angles
    if blend is None:  # nodes theta_1 (1 - u) of the rule graded toward theta_1
        u, w = graded_rule()
        rc, ft, fn, tr = _bekker_kernel(soil, r, r_shear, b, theta1, theta1, u, w, cos1, sin1, rho, i)
    else:  # toward rest: nodes on [theta_2, theta_1], graded toward both ends (as _contact_nodes)
        ub, wb = _both_ends_rule()
        rc, ft, fn, tr = _bekker_kernel(soil, r, r_shear, b, theta1, theta1 - theta2, 1.0 - ub, wb, cos1, sin1,
                                        rho, i, blend)
    fn += damping * zd
    if shape == theta1.shape:  # 1-D states as they came (the hot path): no reshapes
        return WheelForces(theta1, theta2, thetam, rc, ft, fn, tr)
    return WheelForces(
        theta1_rad=theta1.reshape(shape), theta2_rad=theta2.reshape(shape), thetam_rad=thetam.reshape(shape),
        compaction_resistance_N=rc.reshape(shape), traction_N=ft.reshape(shape), normal_N=fn.reshape(shape),
        resisting_torque_Nm=tr.reshape(shape))


def _rut_states(soil, r, r_shear, b, z, i, zd, damping, blend, lam, bulldozing, model, rear_angle, any_skid, shape,
                rut) -> WheelForces:
    """States in a rut (:mod:`.ruts`): the contact of the sinkage below the rut's surface, the reloading stress,
    and quadrature breakpoints at the kink of the stress (and, for Wong-Reece, its image in the rear region)."""
    exponent, fraction, modulus, delta, slope, surface, zstar = _rut_terms(soil, b, i, rut)
    angles = _contact_angles(soil, r, r_shear, np.maximum(z - surface, 0.0), i, model, rear_angle, blend, any_skid)
    theta1, theta2, thetam = angles[:3]
    kink = ruts.kink_angle(r, theta1, delta)
    lower = np.maximum(thetam, theta2) if model == "wong-reece" else theta2
    front = np.where(kink > lower, kink, np.nan)
    if model == "wong-reece":  # the rear region's equivalent angle reaches theta_k at its image
        span = np.maximum(theta1 - thetam, 1e-300)
        image = np.where(np.isfinite(front) & (thetam > theta2), theta2 + (theta1 - front) * (thetam - theta2) / span,
                         np.nan)
    else:  # toward rest the contact is symmetric: the kink at -theta_k too
        image = np.where(np.isfinite(front) & (theta2 < -front), -front, np.nan)
    shear = np.broadcast_to(np.asarray(rut.shear_m, float), z.shape)
    terms = (delta[:, None], slope[:, None], zstar[:, None], modulus[:, None], exponent[:, None], fraction[:, None])
    return _general_states(soil, r, r_shear, b, angles, i, zd, damping, blend, lam, bulldozing, model, any_skid,
                           shape, rut_terms=terms, kinks=np.column_stack([front, image]),
                           prior_shear=shear / r_shear if np.any(shear) else None)


RUT_ELASTIC_RULE = (1, 12, 1.0)
"""The rule of a rut's elastic branch [theta_k, theta_f] in :func:`_bekker_rut_forces`: plain 12-point Gauss.
sigma = K_eff r (cos theta - cos theta_f) is analytic there and so is the shear factor (its layer of width ~K
starts at theta_f). Against the same integrals on a 216-node graded rule, over 600 random states (every library
soil, K_e 1e6-3e9 Pa/m, r 0.05-0.5 m, ruts 1e-4 r to r / 2 at 1e-6 to 1 of their virgin pressure, grousers and
prior shear), the largest relative error is 1.9e-8 with 10 or 12 points, 2.0e-7 with 8 and 2.2e-5 with 6."""

RUT_VIRGIN_RULE = (6, 8, 0.16)
"""The rule of a rut's virgin branch [0, theta_k] (:func:`_bekker_rut_forces`), graded toward theta_k, where
sigma = k (s (zeta - delta + z*))^n is singular as the rut vanishes (z* -> 0): 6 panels of 8 points (48 nodes).
On the states of :data:`RUT_ELASTIC_RULE` (3,000 more, two seeds) its largest relative error is 8.8e-8, against
3.6e-8 for the 56 nodes of :func:`graded_rule`'s default (which is 10 % slower) and 1.4e-7 at the ratio 0.15."""


def _bekker_rut_fast(model, blend, lam, slip, rut) -> bool:
    """Whether :func:`_bekker_rut_forces` takes the states: Bekker, driving (no skid), no blend toward rest, no
    lateral slip, and a rut whose prior shear is >= 0 (a multi-pass simulation's hot path)."""
    return (rut is not None and model == "bekker" and blend is None and lam is None and bool(np.all(slip >= 0))
            and not np.any(np.asarray(rut.shear_m) < 0))


def _bekker_rut_forces(soil, r, r_shear, b, z, i, zd, damping, rut, shape) -> WheelForces:
    """Bekker states driving in a rut (:func:`_bekker_rut_fast`): the integrals of :func:`_rut_states` over its two
    intervals, the virgin branch [0, theta_k] (:data:`RUT_VIRGIN_RULE`) and the elastic branch [theta_k, theta_f]
    (:data:`RUT_ELASTIC_RULE`; theta_k = 0 where the whole contact is elastic), in fewer passes over the
    (states x nodes) arrays, block by block (:data:`RUT_BLOCK_STATES`, :func:`_bekker_rut_block`)."""
    n = z.size
    out = np.empty((7, n))
    for start in range(0, n, RUT_BLOCK_STATES):
        piece = slice(start, start + RUT_BLOCK_STATES)
        whole = start == 0 and n <= RUT_BLOCK_STATES
        _bekker_rut_block(soil if whole else soil_of_states(soil, piece), r,
                          r_shear if np.ndim(r_shear) == 0 else r_shear[piece], b, z[piece], i[piece], zd[piece],
                          damping[piece], rut if whole else rut.take(piece), out[:, piece])
    return WheelForces(*(row.reshape(shape) for row in out))


RUT_BLOCK_STATES = 4096
"""States per block of :func:`_bekker_rut_forces`: the per-state arrays of a block (32 kB each) stay in cache."""


def _bekker_rut_block(soil, r, r_shear, b, z, i, zd, damping, rut, out) -> None:
    """One block of :func:`_bekker_rut_forces`, written into ``out`` (7, N): the rows of :class:`WheelForces`
    (theta_1, theta_2, theta_m, R_c, F_t, F_n, T_r).

    Everything per state (the rut's terms, the angles, the kink, the powers of the series of :func:`_trig_series`)
    is computed once for the block; only the node arrays are formed piece by piece (:data:`CHUNK_STATES`,
    :data:`ELASTIC_CHUNK_STATES`). The nodes themselves are never formed: the virgin branch's cos and sin come from
    the series of theta_k, the elastic branch's by the angle addition from theta_f, and the weights factor out of
    the sums as in :func:`_bekker_kernel`. The per-state factors of the stresses (the moduli k and K_eff r) multiply
    the sums, not the arrays."""
    exponent, fraction, modulus, delta, slope, surface, zstar = _rut_terms(soil, b, i, rut)
    theta1, theta2, thetam, cos1, sin1, rho = _contact_angles(soil, r, r_shear, np.maximum(z - surface, 0.0), i,
                                                              "bekker", None, None, False)
    kink = ruts.kink_angle(r, theta1, delta, cos_f=cos1)
    k = np.where(kink > 0.0, kink, 0.0)  # NaN (all elastic): an empty virgin branch
    upper = theta1 - k
    n = theta1.size
    gain = np.broadcast_to(-r_shear / np.asarray(soil.K_m, float), (n,))  # exponent of the shear factor per j / r_s
    # the shear factor's exponent gain j / r_s = gain [(theta_f - theta) - rho (sin theta_f - sin theta) + j_p / r_s];
    # theta_f - theta = span u (elastic) or (theta_f - theta_k) + theta_k u (virgin)
    shear = np.broadcast_to(np.asarray(rut.shear_m, float), (n,))
    constant = gain * (shear / r_shear - rho * sin1)
    sine_gain = gain * rho
    elastic = (gain * upper, sine_gain, constant, slope * r, cos1, sin1, upper)
    virgin = (gain * k, sine_gain, constant + gain * upper, r * fraction, fraction * (zstar - delta - r * cos1),
              modulus, k)
    powers_elastic, powers_virgin = _series_powers(upper), _series_powers(k)
    power = ruts._uniform(exponent)
    cohesion = np.broadcast_to(np.asarray(soil.c_Pa, float), (n,))
    tan_phi = np.broadcast_to(np.tan(np.radians(np.asarray(soil.phi_deg, float))), (n,))
    sums = np.zeros((5, n))
    any_virgin = k > 0.0
    work = np.empty(5 * max(ELASTIC_CHUNK_STATES * RUT_ELASTIC_RULE[0] * RUT_ELASTIC_RULE[1],
                            CHUNK_STATES * RUT_VIRGIN_RULE[0] * RUT_VIRGIN_RULE[1]))  # reused by every piece
    for start in range(0, n, ELASTIC_CHUNK_STATES):  # 12 nodes: pieces of more states for as much memory
        piece = slice(start, start + ELASTIC_CHUNK_STATES)
        _elastic_sums(powers_elastic[:, piece], [a[piece] for a in elastic], (tan_phi[piece, None],
                      cohesion[piece, None]), sums[:, piece], work)
    for start in range(0, n, CHUNK_STATES):
        piece = slice(start, start + CHUNK_STATES)
        if any_virgin[piece].any():
            _virgin_sums(powers_virgin[:, piece], [a[piece] for a in virgin], power if np.ndim(power) == 0 else
                         power[piece, None], (tan_phi[piece, None], cohesion[piece, None]), sums[:, piece], work)
    out[0], out[1], out[2] = theta1, theta2, thetam
    np.multiply(sums[0], r * b, out=out[3])
    np.multiply(sums[1], r_shear * b, out=out[4])
    np.multiply(sums[2], r * b, out=out[5])
    out[5] += sums[3] * (r_shear * b)
    out[5] += damping * zd
    np.multiply(sums[4], r_shear * r_shear * b, out=out[6])


def _series_powers(angle):
    """(SERIES_TERMS + 1, N): angle^(2p) for p = 0 .. SERIES_TERMS - 1 (the cosine series' powers, rows 0 ..),
    and in the last row the angle itself (the sine series' powers are the rows times it)."""
    powers = np.empty((SERIES_TERMS + 1, angle.size))
    powers[0] = 1.0
    np.multiply(angle, angle, out=powers[1])
    for p in range(2, SERIES_TERMS):  # row by row: numpy's cumprod down the rows is 50 times slower
        np.multiply(powers[p - 1], powers[1], out=powers[p])
    powers[SERIES_TERMS] = angle
    return powers


def _series(powers, rule, about_end):
    """cos and sin (N, m) of the nodes of :func:`_trig_series` from the angles' :func:`_series_powers`."""
    cos_coef, sin_coef = _series_coefficients(*rule, about_end=about_end)
    even = powers[:SERIES_TERMS].T
    return even @ cos_coef, (even @ sin_coef) * powers[SERIES_TERMS][:, None]


ELASTIC_CHUNK_STATES = 1024
"""States per piece of a rut's elastic branch in :func:`_bekker_rut_forces` (12 nodes: (states x nodes) arrays
of 98 kB, as the 56-node pieces of :data:`CHUNK_STATES`)."""


def _elastic_sums(powers, terms, shear_terms, sums, work):
    """Add the elastic branch's five sums of :func:`_shear_sums` to ``sums`` (5, N) for the states of ``terms``
    (columns of :func:`_bekker_rut_forces`): nodes theta_f - span u, sigma = K_eff r max(cos theta - cos theta_f,
    0), cos and sin by the angle addition from theta_f."""
    node_gain, sine_gain, constant, stiffness, cos1, sin1, span = terms
    u, w = graded_rule(*RUT_ELASTIC_RULE)
    c_u, s_u = _series(powers, RUT_ELASTIC_RULE, True)  # cos, sin of span u
    cos_t = c_u * cos1[:, None]
    cos_t += s_u * sin1[:, None]
    sin_t = c_u
    sin_t *= sin1[:, None]
    s_u *= cos1[:, None]
    sin_t -= s_u
    pressure = cos_t - cos1[:, None]  # sigma / (K_eff r)
    np.maximum(pressure, 0.0, out=pressure)
    _shear_sums(pressure, stiffness, cos_t, sin_t, np.multiply.outer(node_gain, u), sine_gain, constant, shear_terms,
                w, span, sums, work)


def _virgin_sums(powers, terms, exponent, shear_terms, sums, work):
    """Add the virgin branch's five sums to ``sums`` (5, N): nodes theta_k (1 - u), sigma = k (s (zeta - delta +
    z*))^n = k max(s r cos theta + s (z* - delta - r cos theta_f), 0)^n."""
    node_gain, sine_gain, constant, scale, offset, modulus, span = terms
    u, w = graded_rule(*RUT_VIRGIN_RULE)
    cos_t, sin_t = _series(powers, RUT_VIRGIN_RULE, False)
    pressure = cos_t * scale[:, None]  # sigma / k
    pressure += offset[:, None]
    np.maximum(pressure, 0.0, out=pressure)
    np.power(pressure, exponent, out=pressure)
    _shear_sums(pressure, modulus, cos_t, sin_t, np.multiply.outer(node_gain, u), sine_gain, constant, shear_terms,
                w, span, sums, work)


def _shear_sums(pressure, factor, cos_t, sin_t, e, slope, constant, shear_terms, w, span, sums, work):
    """Add one interval's (sum sigma sin, sum tau cos, sum sigma cos, sum tau sin, sum tau) [Pa·rad] to ``sums``
    (5, N). sigma = ``factor`` (N,) x ``pressure`` (N, m); ``e`` (N, m) enters holding gain theta_k u (the part of
    the shear factor's exponent that varies over the rule, :func:`_bekker_rut_forces`) and becomes
    exp(e + slope sin theta + constant) - 1; tau = (c + sigma tan phi)(1 - exp(-j / K)); the rule's weights ``w``
    scaled by ``span`` (N,). The five integrands are written into ``work`` (a flat buffer of at least 5 N m) and
    summed by one matrix product."""
    tan_phi, cohesion = shear_terms
    e += slope[:, None] * sin_t
    e += constant[:, None]
    np.expm1(e, out=e)
    terms = work[:5 * pressure.size].reshape(5, *pressure.shape)
    np.multiply(pressure, sin_t, out=terms[0])
    np.multiply(pressure, cos_t, out=terms[2])
    tau = terms[4]
    np.multiply(pressure, factor[:, None] * -tan_phi, out=tau)  # tau = -(c + sigma tan phi) e
    tau -= cohesion
    tau *= e
    np.multiply(tau, cos_t, out=terms[1])
    np.multiply(tau, sin_t, out=terms[3])
    total = (terms.reshape(-1, w.size) @ w).reshape(5, -1)
    total[0] *= factor
    total[2] *= factor
    total *= span
    sums += total


def _rut_terms(soil, b, slip, rut):
    """(n(i), s(i), k, delta, K_eff, z_s, z*) per state: the slip-sinkage terms, the pressure modulus, and the rut's
    rebound, reloading slope, surface depth and virgin depth of its pressure (:mod:`.ruts`)."""
    exponent, fraction = slip_sinkage_terms(soil, slip)
    modulus = np.broadcast_to(np.asarray(soil.modulus(b), float), exponent.shape)
    delta, slope, surface = ruts.rebound(soil.reload_modulus_Pa_m, rut.depth_m, rut.pressure_Pa)
    return exponent, fraction, modulus, delta, slope, surface, ruts.virgin_depth(rut.pressure_Pa, modulus, exponent,
                                                                                fraction)


def _general_states(soil, r, r_shear, b, angles, i, zd, damping, blend, lam, bulldozing, model, any_skid,
                    shape, rut_terms=None, kinks=None, prior_shear=None) -> WheelForces:
    """Any states: the stresses at the contact nodes integrated (Eqs. 7-12), with the lateral terms when ``lam``;
    ``rut_terms`` and ``kinks``: the reloading stress of :func:`_rut_states` and its breakpoints; ``prior_shear``:
    a rut's shear displacement j_p / r_s per state, added to the shear displacement (:mod:`.ruts`)."""
    theta1, theta2, thetam, cos1, sin1, rho = angles
    if model == "bekker" and blend is None and not any_skid and kinks is None:  # one interval graded toward theta_1
        u, w = graded_rule()
        theta = theta1[:, None] - theta1[:, None] * u
        weight = theta1[:, None] * w
        cos_t, sin_t = _trig_series(theta1)  # nodes theta_1 (1 - u): cos and sin by two small matrix products
    else:
        theta, weight = _contact_nodes(theta1, theta2, thetam, sin1, rho, model, both_ends=blend is not None,
                                       kinks=kinks)
        cos_t = np.cos(theta)
        sin_t = np.sqrt(np.maximum(1.0 - cos_t * cos_t, 0.0))
        np.copysign(sin_t, theta, out=sin_t)
    sigma = _normal_stress(soil, r, b, theta, cos_t, theta1, theta2, thetam, cos1, model, i, rut_terms)
    lateral = {}
    if lam is not None:
        from .lateral import lateral_terms

        terms = lateral_terms(soil, r, b, theta, weight, sigma, cos_t, sin_t, theta1, theta2, cos1, lam, bulldozing)
        lateral = {name: value.reshape(shape) for name, value in zip(
            ("lateral_N", "bulldozing_N", "overturning_moment_Nm", "aligning_moment_Nm"), terms)}
    # Shear displacement j / r_s = (theta_1 - theta) - rho (sin theta_1 - sin theta), and tau (Eq. 12).
    j = theta1[:, None] - theta
    j += rho[:, None] * sin_t
    j -= (rho * sin1)[:, None]
    if prior_shear is not None:
        j += prior_shear[:, None]
    j *= _col(-r_shear / soil.K_m)
    if blend is not None:
        j *= blend[:, None]
    if any_skid or (prior_shear is not None and np.any(prior_shear < 0)):  # j may be negative: tau keeps its sign
        shear = -np.sign(j)  # the sign of the shear displacement itself
        np.abs(j, out=j)
        np.expm1(j * -1.0, out=j)
        j *= shear
    else:
        np.expm1(j, out=j)
    # j now holds -(1 - exp(-|j|/K)) sign(j)
    tau = sigma * _tan_phi(soil)
    tau += _col(soil.c_Pa)
    tau *= j
    tau *= -1.0
    sigma *= weight
    tau *= weight
    scale, shear_scale = r * b, r_shear * b
    rc = scale * np.einsum("ij,ij->i", sigma, sin_t)
    ft = shear_scale * np.einsum("ij,ij->i", tau, cos_t)
    fn = shear_scale * np.einsum("ij,ij->i", tau, sin_t) + scale * np.einsum("ij,ij->i", sigma, cos_t) + damping * zd
    tr = r_shear * shear_scale * tau.sum(axis=1)
    return WheelForces(
        theta1_rad=theta1.reshape(shape), theta2_rad=theta2.reshape(shape), thetam_rad=thetam.reshape(shape),
        compaction_resistance_N=rc.reshape(shape), traction_N=ft.reshape(shape), normal_N=fn.reshape(shape),
        resisting_torque_Nm=tr.reshape(shape), **lateral)


def _bekker_kernel(soil, r, r_shear, b, theta1, span, u, w, cos1, sin1, rho, slip, blend=None):
    """(R_c, F_t, F_n without damping, T_r) of Bekker states without skid or lateral slip: the integrals of the
    general path over the same nodes, with fewer passes over the (states x nodes) arrays.

    The nodes are theta = theta_1 - span u_k with weights span w_k (driving: span = theta_1 and the rule graded
    toward theta_1; toward rest: span = theta_1 - theta_2 and the rule graded toward both ends). The weight factors
    out of every sum, sum_k f_k span w_k = span (f @ w), and theta_1 - theta = span u exactly. Driving nodes take
    cos and sin from :func:`_trig_series`; ``blend`` (the rest blend s) scales the shear displacement."""
    if blend is None:
        cos_t, sin_t = _trig_series(theta1)
    else:
        nodes = theta1[:, None] - np.multiply.outer(span, u)
        cos_t, sin_t = np.cos(nodes), np.sin(nodes)
    sigma = _normal_stress(soil, r, b, None, cos_t, theta1, None, None, cos1, "bekker", slip)
    # j / r_s = span u - rho (sin theta_1 - sin theta); e = expm1(-s j / K) = -(1 - exp(-s j / K))
    e = np.multiply.outer(span, u)
    e += rho[:, None] * sin_t
    e -= (rho * sin1)[:, None]
    e *= _col(-r_shear / soil.K_m)
    if blend is not None:
        e *= blend[:, None]
    np.expm1(e, out=e)
    tau = sigma * -_tan_phi(soil)  # tau = (c + sigma tan phi)(1 - exp(-j / K)) = -(c + ..) e
    tau -= _col(soil.c_Pa)
    tau *= e
    scale, shear_scale = r * b * span, r_shear * b * span
    rc = scale * ((sigma * sin_t) @ w)
    fn = scale * ((sigma * cos_t) @ w)
    fn += shear_scale * ((tau * sin_t) @ w)
    ft = shear_scale * ((tau * cos_t) @ w)
    tr = r_shear * shear_scale * (tau @ w)
    return rc, ft, fn, tr


CHUNK_STATES = 256
"""States per piece of a large batch. The quadrature's temporaries are (states x 56) doubles: 256 states keep each
at 115 kB, in cache and below glibc's 128 KiB threshold for serving an allocation by mmap (above it every temporary
costs fresh pages and their faults, which halved the rate once scipy was loaded). 1.1 to 1.2 M states/s against
0.36 M in one pass over 100 k states (tools/bench_terramechanics.py, one core)."""

_FIELDS = ("theta1_rad", "theta2_rad", "thetam_rad", "compaction_resistance_N", "traction_N", "normal_N",
           "resisting_torque_Nm")
_LATERAL_FIELDS = ("lateral_N", "bulldozing_N", "overturning_moment_Nm", "aligning_moment_Nm")


def _chunked(soil, r, b, z, i, zd, model, damping, rear_angle, blend, lam, bulldozing, lug_height_m, shape, rut=None):
    """:func:`wheel_forces` over flat state arrays, piece by piece, reassembled in ``shape``."""
    parts = []
    for k in range(0, z.size, CHUNK_STATES):
        piece = slice(k, k + CHUNK_STATES)
        parts.append(wheel_forces(soil_of_states(soil, piece), r, b, z[piece], i[piece], zd[piece], model,
                                  damping[piece], rear_angle, check=False,
                                  motion=None if blend is None else blend[piece],
                                  lateral_slip=None if lam is None else lam[piece], bulldozing=bulldozing,
                                  lug_height_m=lug_height_m, rut=None if rut is None else rut.take(piece)))
    names = _FIELDS + (_LATERAL_FIELDS if lam is not None else ())
    return WheelForces(**{name: np.concatenate([getattr(p, name) for p in parts]).reshape(shape) for name in names})


def _col(x):
    """A per-state soil value as a column over the (states x nodes) arrays; a single soil's value as it is."""
    return x if isinstance(x, float) or not np.ndim(x) else x[:, None]


def _tan_phi(soil):
    """tan phi [-] of the soil, a column for soil columns."""
    if not soil.per_state:
        return math.tan(math.radians(soil.phi_deg))
    return np.tan(np.radians(soil.phi_deg))[:, None]


def check_lugs(lug_height_m, radius_m: float | None = None) -> None:
    """Refuse a negative or non-finite grouser height, or (given the wheel's radius) one not below the radius."""
    if isinstance(lug_height_m, bool) or not isinstance(lug_height_m, (int, float, np.floating)) or not (
            math.isfinite(lug_height_m) and lug_height_m >= 0):
        raise WheelStateError("lug height [m]", lug_height_m, "must be a finite number >= 0 (0: a smooth wheel)")
    if radius_m is not None and lug_height_m >= radius_m:
        raise WheelStateError("lug height [m]", lug_height_m, f"must be below the wheel's radius ({radius_m:g} m)")


def lugs_in_contact(lug_count, theta1_rad, theta2_rad):
    """How many lugs the contact arc [theta_2, theta_1] spans on average: count (theta_1 - theta_2) / (2 pi) [-].

    Below 1 the soil between two lugs is not all in the contact, against the assumption of the grouser model.
    """
    return np.asarray(lug_count, float) * (np.asarray(theta1_rad, float) - np.asarray(theta2_rad, float)) / (2 * math.pi)


def slip_sinkage_terms(soil: Soil, slip):
    """(exponent n(i), compressed fraction s(i)) of the soil's slip-sinkage model (module docstring), per slip."""
    i = np.clip(np.asarray(slip, dtype=float), 0.0, 1.0)
    if soil.slip_sinkage == "ding":
        return soil.n + soil.n1 * i, np.ones_like(i)
    if soil.slip_sinkage == "lyasko":
        return np.full_like(i, soil.n), (1.0 - 0.5 * i) / (1.0 + i)
    return np.full_like(i, soil.n), np.ones_like(i)


def _normal_stress(soil, r, b, theta, cos_t, theta1, theta2, thetam, cos1, model, slip=None, rut_terms=None):
    """sigma [Pa] at nodes theta (N, m): Eq. 11 in front of theta_m, Wong-Reece's equivalent angle behind it, with
    the soil's slip-sinkage model at ``slip`` (N,); in a rut (``rut_terms``, columns of :func:`_rut_states`) the
    reloading stress of :func:`.ruts.rut_stress` at the local depth below the rut's surface."""
    if model == "wong-reece":
        span = np.maximum(thetam - theta2, 1e-300)[:, None]
        rear = theta1[:, None] - (theta - theta2[:, None]) / span * (theta1 - thetam)[:, None]
        cos_t = np.where(theta >= thetam[:, None], cos_t, np.cos(rear))
    zeta = cos_t - cos1[:, None]
    zeta *= r
    np.maximum(zeta, 0.0, out=zeta)
    if rut_terms is not None:
        return ruts.rut_stress(zeta, *rut_terms)
    if soil.slip_sinkage != "none" and slip is not None:
        exponent, fraction = slip_sinkage_terms(soil, slip)
        zeta *= fraction[:, None]
        np.power(zeta, exponent[:, None], out=zeta)
    elif (np.any(soil.n != 1.0) if soil.per_state else soil.n != 1.0):
        np.power(zeta, _col(soil.n), out=zeta)
    zeta *= _col(soil.modulus(b))
    return zeta


def _shear_roots(theta1, theta2, sin1, rho):
    """Roots of the shear displacement j(theta) strictly inside (theta_2, theta_1), two slots per state (NaN: none).

    j / r = f(theta) = (theta_1 - theta) - rho (sin theta_1 - sin theta), f(theta_1) = 0, f' = -1 + rho cos theta.
    Driving (rho <= 1): f > 0 on the whole contact, no root. Skid (rho > 1): f is monotone on
    [-theta*, theta*] and on [., -theta*] with theta* = acos(1 / rho); each may hold one sign change.
    """
    roots = np.full((theta1.size, 2), np.nan)
    skid = rho > 1.0
    if not np.any(skid):
        return roots
    if theta1.size <= SCALAR_ROOT_STATES:  # a simulation's few wheels: the same iteration on floats is 10x cheaper
        for k in np.flatnonzero(skid):
            roots[k] = _shear_roots_one(float(theta1[k]), float(theta2[k]), float(sin1[k]), float(rho[k]))
        return roots
    t1, t2, s1, rh = theta1[skid], theta2[skid], sin1[skid], rho[skid]
    star = np.arccos(1.0 / rh)

    def f(th):
        return (t1 - th) - rh * (s1 - np.sin(th))

    pieces = [(np.maximum(t2, -star), np.minimum(star, t1)), (t2, np.minimum(-star, t1))]
    out = np.full((t1.size, 2), np.nan)
    for slot, (lo, hi) in enumerate(pieces):
        lo, hi = lo.copy(), hi.copy()
        f_lo, f_hi = f(lo), f(hi)
        valid = (hi > lo) & (np.sign(f_lo) * np.sign(f_hi) < 0)
        if not valid.any():  # (the piece below -theta* when theta_2 = 0)
            continue
        for _ in range(12):  # bisection to a bracket of 2.4e-4 of the piece, then safeguarded Newton
            mid = 0.5 * (lo + hi)
            f_mid = f(mid)
            left = np.sign(f_mid) == np.sign(f_lo)
            lo = np.where(left, mid, lo)
            f_lo = np.where(left, f_mid, f_lo)
            hi = np.where(left, hi, mid)
        root = 0.5 * (lo + hi)
        for _ in range(4):
            slope = -1.0 + rh * np.cos(root)
            step = np.where(np.abs(slope) > 1e-12, f(root) / np.where(slope == 0, 1.0, slope), 0.0)
            root = np.minimum(np.maximum(root - step, lo), hi)
        lo = hi = root
        out[valid, slot] = 0.5 * (lo + hi)[valid]
    roots[skid] = out
    return roots


SCALAR_ROOT_STATES = 8
"""Up to this many states :func:`_shear_roots` iterates on Python floats instead of arrays."""


def _shear_roots_one(t1: float, t2: float, s1: float, rh: float) -> tuple[float, float]:
    """:func:`_shear_roots` for one skid state (rho > 1), on floats: the same pieces, 12 bisections, then 4
    safeguarded Newton steps."""
    star = math.acos(1.0 / rh)
    out = []
    for lo, hi in ((max(t2, -star), min(star, t1)), (t2, min(-star, t1))):
        f_lo = (t1 - lo) - rh * (s1 - math.sin(lo))
        f_hi = (t1 - hi) - rh * (s1 - math.sin(hi))
        if not (hi > lo and f_lo * f_hi < 0):
            out.append(math.nan)
            continue
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            f_mid = (t1 - mid) - rh * (s1 - math.sin(mid))
            if (f_mid > 0) == (f_lo > 0):
                lo, f_lo = mid, f_mid
            else:
                hi = mid
        root = 0.5 * (lo + hi)
        for _ in range(4):
            slope = -1.0 + rh * math.cos(root)
            if abs(slope) > 1e-12:
                root = min(max(root - ((t1 - root) - rh * (s1 - math.sin(root))) / slope, lo), hi)
        out.append(root)
    return out[0], out[1]


def _contact_nodes(theta1, theta2, thetam, sin1, rho, model, both_ends=False, kinks=None):
    """Quadrature nodes (N, m) and weights over [theta_2, theta_1], with breakpoints at theta_m and the shear roots.

    The interval ending at theta_1 is graded toward theta_1 (sigma ~ (theta_1 - theta)^n, and the shear layer of
    width ~K); for Wong-Reece the rear region is graded toward theta_2 (the same singularity). In skid every interval
    is graded toward both ends, since the shear has a layer on both sides of each root of j. ``kinks`` (N, k; NaN:
    none) are more breakpoints (a rut's stress kinks, :func:`_rut_states`). Driving in a rut, each front interval
    is graded toward its upper end and each rear interval toward its lower end: the stress can only be singular
    there, at the rut's entry and at the kink once the rut vanishes (its virgin branch then starts from zero). In
    skid and toward rest every interval is graded toward both ends.
    """
    u, w = graded_rule()
    if both_ends and model == "bekker" and kinks is None:  # regularised toward rest: sigma is singular at theta_2 = -theta_1 too
        # (a lighter rule: the blend regularises a transient near rest, away from the 1e-6 accuracy contract)
        ub, wb = _both_ends_rule()
        span = (theta1 - theta2)[:, None]
        return theta2[:, None] + span * ub, span * wb
    driving = not np.any(rho > 1.0)  # no shear root inside the contact
    if driving and kinks is None and model == "bekker":  # one interval [theta_2, theta_1], graded toward theta_1
        span = (theta1 - theta2)[:, None]  # (the general path below gives these very numbers, with more steps)
        return theta1[:, None] - span * u, span * w
    if driving:
        inner = np.zeros((theta1.size, 0))
    else:
        roots = _shear_roots(theta1, theta2, sin1, rho)
        roots = roots[:, ~np.isnan(roots).all(axis=0)]  # a slot no state has a root in adds only empty intervals
        fill = thetam[:, None] if model == "wong-reece" else theta2[:, None]
        inner = np.where(np.isnan(roots), fill, roots)
    rear_kinks = 0
    if kinks is not None:
        kinks = kinks[:, ~np.isnan(kinks).all(axis=0)]  # a kink no state has (the rear image) adds empty intervals
        fill = thetam[:, None] if model == "wong-reece" else theta2[:, None]
        inner = np.column_stack([inner, np.where(np.isnan(kinks), fill, kinks)])
        if model == "wong-reece":  # rut kinks behind theta_m: the images of the front ones (_rut_states)
            rear_kinks = int(np.sum(np.nanmax(np.where(np.isnan(kinks), -np.inf, kinks - thetam[:, None]), axis=0)
                                    <= 0.0))
    if model == "wong-reece":
        points = np.sort(np.column_stack([theta2, inner, thetam, theta1]), axis=1)
    else:
        points = np.sort(np.column_stack([theta2, inner, theta1]), axis=1)
    last = points.shape[1] - 2
    skid = bool(np.any(rho > 1.0)) or (kinks is not None and both_ends)
    # driving in a rut: intervals from this one up are in front of theta_m, graded toward their upper ends
    front_from = last if kinks is None else (1 + rear_kinks if model == "wong-reece" else 0)
    # In skid, tau has an exponential layer of width ~K on both sides of each shear root: grade toward both ends.
    ub, wb = _skid_rule()
    size = ub.size if skid else u.size
    nodes = np.empty((theta1.size, (points.shape[1] - 1) * size))
    weights = np.empty_like(nodes)
    for k in range(points.shape[1] - 1):  # each interval's nodes and weights written in place
        lo, hi = points[:, k:k + 1], points[:, k + 1:k + 2]
        span = hi - lo
        at = np.s_[:, k * size:(k + 1) * size]
        if skid:
            np.multiply(span, ub, out=nodes[at])
            nodes[at] += lo
            np.multiply(span, wb, out=weights[at])
        elif k >= front_from:  # ends at theta_1 (or, in a rut, at a kink ahead of theta_m): toward the upper end
            np.multiply(span, -u, out=nodes[at])
            nodes[at] += hi
            np.multiply(span, w, out=weights[at])
        else:  # Wong-Reece rear region, starts at theta_2: graded toward the lower end
            np.multiply(span, u, out=nodes[at])
            nodes[at] += lo
            np.multiply(span, w, out=weights[at])
    return nodes, weights


def exit_shear_displacement(soil: Soil, radius_m: float, sinkage_m, slip, model: str = "bekker",
                            lug_height_m: float = 0.0, rut: ruts.Rut | None = None, rear_angle: bool | None = None):
    """j(theta_2) [m]: the shear displacement the soil has reached when the wheel leaves it, per state,
    r_s (theta_1 - theta_2) - rho r (sin theta_1 - sin theta_2), plus a rut's own j_p (:mod:`.ruts`)."""
    r = float(radius_m)
    z, i = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float)) for a in (sinkage_m, slip)))
    r_shear = r + soil.lug_shear_fraction * float(lug_height_m)
    surface, prior = 0.0, 0.0
    if rut is not None:
        surface = ruts.rebound(soil.reload_modulus_Pa_m, rut.depth_m, rut.pressure_Pa)[2]
        prior = np.asarray(rut.shear_m, float)
    theta1, theta2, _, _, sin1, rho = _contact_angles(soil, r, r_shear, np.maximum(z - surface, 0.0), i, model,
                                                      rear_angle, None, bool(np.any(i < 0)))
    j = r_shear * ((theta1 - theta2) - rho * (sin1 - np.sin(theta2))) + prior
    return j.reshape(np.shape(np.asarray(sinkage_m) + np.asarray(slip)))


def peak_normal_stress(soil: Soil, radius_m: float, width_m: float, sinkage_m, slip, model: str = "bekker",
                       rut: ruts.Rut | None = None):
    """sigma_max [Pa]: the largest normal stress of the contact, per state: at theta = 0 for Bekker, at theta_m for
    Wong-Reece (the rear region's equivalent angles repeat the front's stresses); in a rut, with its reloading
    stress (:mod:`.ruts`). The memory a pass leaves (:func:`.ruts.after_pass`)."""
    r, b = float(radius_m), float(width_m)
    z, i = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (sinkage_m, slip))
    z, i = np.broadcast_arrays(z, i)
    if rut is None:
        exponent, fraction = slip_sinkage_terms(soil, i)
        modulus, surface = np.asarray(soil.modulus(b), float), 0.0
    else:
        exponent, fraction, modulus, delta, slope, surface, zstar = _rut_terms(soil, b, i, rut)
    theta1 = np.arccos(np.clip(1.0 - np.maximum(z - surface, 0.0) / r, -1.0, 1.0))
    thetam = np.clip(soil.c1 + soil.c2 * i, 0.0, 1.0) * theta1 if model == "wong-reece" else np.zeros_like(theta1)
    zeta = r * (np.cos(thetam) - np.cos(theta1))
    if rut is None:
        sigma = modulus * (fraction * zeta) ** exponent
    else:
        sigma = ruts.rut_stress(zeta, delta, slope, zstar, modulus, exponent, fraction)
    return sigma.reshape(np.shape(np.asarray(sinkage_m) + np.asarray(slip)))


def stress_distribution(soil: Soil, radius_m: float, width_m: float, sinkage_m: float, slip: float, theta_rad,
                        model: str = "bekker", rear_angle: bool | None = None, lug_height_m: float = 0.0):
    """Normal and shear stress [Pa] at contact angles theta [rad] (0 outside the contact), for plots and checks.

    With grousers the shear stress acts on the cylinder of radius r_s (module docstring)."""
    r, b, z, i = float(radius_m), float(width_m), float(sinkage_m), float(slip)
    theta = np.asarray(theta_rad, dtype=float)
    theta1 = math.acos(1 - z / r)
    if model == "bekker":
        thetam, theta2 = 0.0, 0.0
    else:
        thetam = min(max(soil.c1 + soil.c2 * i, 0.0), 1.0) * theta1
        use_rear = soil.rear_ratio > 0 if rear_angle is None else rear_angle
        theta2 = -math.acos(1 - soil.rear_ratio * z / r) if use_rear else 0.0
    k = soil.modulus(b)
    front = theta >= thetam
    with np.errstate(invalid="ignore", divide="ignore"):
        equivalent = np.where(front, theta, theta1 - (theta - theta2) / max(thetam - theta2, 1e-300) * (theta1 - thetam))
    exponent, fraction = (float(v) for v in slip_sinkage_terms(soil, i))
    sigma = k * (fraction * np.maximum(r * (np.cos(equivalent) - math.cos(theta1)), 0.0)) ** exponent
    inside = (theta <= theta1) & (theta >= theta2)
    sigma = np.where(inside, sigma, 0.0)
    r_shear = r + soil.lug_shear_fraction * float(lug_height_m)
    rho = float(speed_ratio(i))
    j = r_shear * (theta1 - theta) - rho * r * (math.sin(theta1) - np.sin(theta))
    tau = (soil.c_Pa + sigma * math.tan(math.radians(soil.phi_deg))) * np.sign(j) * -np.expm1(-np.abs(j) / soil.K_m)
    return sigma, np.where(inside, tau, 0.0)
