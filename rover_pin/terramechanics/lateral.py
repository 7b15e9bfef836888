"""Lateral terramechanics of a rigid wheel: slip angle, lateral shear and side-wall bulldozing (Ishigami et al. 2007).

Frames and signs (the wheel frame of :mod:`.wheel`, plus its lateral axis):
    * t is the rolling direction (the wheel travels along +t), l the wheel's axis toward its left, n out of the
      ground; v_t, v_l [m/s] are the wheel centre's velocity along t and l, r omega [m/s] its rim speed.
    * **Slip angle** beta = atan2(v_l, v_t) [rad], in [-90 deg, 90 deg] for v_t >= 0: > 0 when the wheel slides toward
      its left. The longitudinal slip i is the planar one (:mod:`.wheel`).
    * **Lateral slip ratio** lambda_l = v_l / V [-] with V = max(|r omega|, |v_t|): the lateral displacement of the
      wheel against a soil element, per unit of rolled arc. Derivation: a soil element enters the contact at
      theta_1 and is under the wheel until theta, for a time (theta_1 - theta) r / V (the rim passes over it at
      r omega when driving; when skidding the soil streams under the wheel at v_t); meanwhile the wheel moves
      v_l t sideways, so j_y(theta) = r (theta_1 - theta) lambda_l. Driving (r omega >= v_t):
      lambda_l = (1 - i) tan beta, Ishigami's j_y = r (1 - i) (theta_1 - theta) tan beta; in skid lambda_l = tan beta.
      Near rest V is floored at the regularisation speed v_eps (as the slip is), so the lateral force is a smooth
      function of the velocities.
    * **Lateral shear** (Janosi-Hanamoto with its own modulus K_y): tau_y = -(c + sigma tan phi)
      (1 - exp(-|j_y| / K_y)) sign(j_y), opposing the slide (< 0 for beta > 0). Ishigami's form: tau_x and tau_y each
      mobilise the full Mohr-Coulomb strength c + sigma tan phi, independently (no combined-slip limit).
    * **Side-wall bulldozing** (Ishigami et al. 2007 after Hegedus): per unit length of the wheel's side wall,
      R_b(h) = D1 (c h + D2 gamma h^2 / 2) [N/m], with h(theta) = r (cos theta - cos theta_1) the local sinkage,
      gamma = rho g the weight density, X_c = 45 deg - phi / 2, D1 = cot X_c + tan(X_c + phi) and
      D2 = cot X_c + cot^2 X_c / cot phi; the force on the wheel is
      F_b = -sign(beta) m integral_{theta_2}^{theta_1} R_b(h(theta)) (r - h(theta) cos theta) dtheta.
      rover-pin's regularisation: the factor m = 1 - exp(-|j_y(theta_2)| / K_y) mobilises the side wall with the
      largest lateral displacement in the contact (1 to within 1e-6 once that is 14 K_y), so the force is continuous
      and odd in beta; Ishigami's model has m = 1 for every beta != 0 (a jump at beta = 0).
    * **Totals** on the wheel: lateral force F_y = r b integral tau_y dtheta + F_b [N] along l; about the wheel centre
      C, the lateral stresses at the rim points C + r (sin theta t - cos theta n) give the overturning moment
      M_t = r (r b integral tau_y cos theta dtheta + F_b) [N·m] about t (the bulldozing force taken at the rim's
      lowest point) and the aligning moment M_n = r (r b integral tau_y sin theta dtheta) [N·m] about n.
At beta = 0 every lateral term is exactly zero and the longitudinal and normal forces are the planar ones (the lateral
shear does not enter them).
"""

from __future__ import annotations

import math

import numpy as np

GRAVITY_M_S2 = 9.81
"""g [m/s^2] for the soil's weight density gamma = rho g (the rover models' gravity)."""


def bulldozing_coefficients(phi_deg: float) -> tuple[float, float]:
    """(D1, D2) of the side-wall resistance for the internal friction angle phi [deg] (see the module docstring)."""
    phi = math.radians(phi_deg)
    xc = math.pi / 4 - phi / 2
    cot = 1.0 / math.tan(xc)
    return cot + math.tan(xc + phi), cot + cot * cot * math.tan(phi)


def sidewall_resistance_N_m(soil, local_sinkage_m, gravity_m_s2: float = GRAVITY_M_S2):
    """R_b(h) = D1 (c h + D2 rho g h^2 / 2) [N/m] for local sinkage h [m] >= 0."""
    d1, d2 = bulldozing_coefficients(soil.phi_deg)
    h = np.asarray(local_sinkage_m, dtype=float)
    return d1 * (soil.c_Pa * h + 0.5 * d2 * soil.density_kg_m3 * gravity_m_s2 * h * h)


def slip_angle_rad(forward_speed_m_s, lateral_speed_m_s):
    """beta = atan2(v_l, |v_t|) [rad], in [-pi/2, pi/2]; > 0 when the wheel slides toward its left."""
    return np.arctan2(np.asarray(lateral_speed_m_s, float), np.abs(np.asarray(forward_speed_m_s, float)))


def lateral_slip_ratio(forward_speed_m_s, lateral_speed_m_s, rim_speed_m_s, regularisation_m_s: float = 1e-2):
    """lambda_l = v_l / max(|r omega|, |v_t|, v_eps) [-] (see the module docstring)."""
    v = np.abs(np.asarray(forward_speed_m_s, float))
    w = np.abs(np.asarray(rim_speed_m_s, float))
    return np.asarray(lateral_speed_m_s, float) / np.maximum(np.maximum(v, w), regularisation_m_s)


def lateral_slip_ratio_from_angle(slip, slip_angle_deg):
    """lambda_l from the slip i and the slip angle beta [deg]: (1 - i) tan beta driving, tan beta in skid.

    At |beta| = 90 deg (pure sideways sliding) tan beta is infinite; it is capped at 1e12 (the lateral shear is
    then saturated everywhere but at theta_1).
    """
    beta = np.radians(np.asarray(slip_angle_deg, dtype=float))
    tan = np.clip(np.tan(beta), -1e12, 1e12)
    i = np.asarray(slip, dtype=float)
    return np.where(i >= 0, 1.0 - i, 1.0) * tan


def lateral_terms(soil, r: float, b: float, theta, weight, sigma, cos_t, sin_t, theta1, theta2, cos1, lateral_slip,
                  bulldozing: bool = True, gravity_m_s2: float = GRAVITY_M_S2):
    """(F_y, F_b, M_t, M_n) per state from the contact quadrature of :func:`.wheel.wheel_forces`.

    ``theta`` and ``weight`` (N, m) are the nodes and weights, ``sigma`` (N, m) the normal stress there [Pa] (not yet
    weighted), ``cos_t``/``sin_t`` its cosines and sines; ``lateral_slip`` (N,) is lambda_l.
    """
    lam = np.asarray(lateral_slip, dtype=float)
    ky = soil.lateral_K_m
    jy = (r / ky) * (theta1[:, None] - theta) * np.abs(lam)[:, None]  # |j_y| / K_y >= 0 on the contact
    sign = -np.sign(lam)
    strength = soil.c_Pa + sigma * math.tan(math.radians(soil.phi_deg))
    tau = -np.expm1(-jy) * strength * sign[:, None] * weight  # tau_y dtheta
    shear = r * b * tau.sum(axis=1)
    overturning = r * r * b * np.einsum("ij,ij->i", tau, cos_t)
    aligning = r * r * b * np.einsum("ij,ij->i", tau, sin_t)
    push = np.zeros_like(shear)
    if bulldozing:
        h = r * np.maximum(cos_t - cos1[:, None], 0.0)
        wall = sidewall_resistance_N_m(soil, h, gravity_m_s2) * (r - h * cos_t) * weight
        mobilised = -np.expm1(-(r / ky) * (theta1 - theta2) * np.abs(lam))
        push = sign * mobilised * wall.sum(axis=1)
        overturning = overturning + r * push
    return shear + push, push, overturning, aligning
