"""Closed-form reactions of the paper's two-wheel rover (Eqs. 22-25, A.16-A.20), derived afresh, on a slope.

Model: a rigid body (mass m_b, COM G) with two wheels of equal radius r at (+b_1, -h) and (-b_2, -h) from G in the
chassis frame, wheel masses m_1, m_2 and axial inertias I_1, I_2. The terrain is a straight slope rising forward by
theta (theta = 0: flat). With no slip and no penetration the chassis translates parallel to the slope with
acceleration a [m/s^2] along it; every wheel spins at omega = v / r about +y (REP 103: positive rolls forward).

Derivation (Newton-Euler in slope coordinates u along the slope, v normal to it; M = m_b + m_1 + m_2):

* Force along the slope:    lambda_u1 + lambda_u2 = M (a + g sin theta)
* Spin of wheel i:          I_i a / r = T_i - lambda_ui r        (T_i: drive torque on wheel i, forward sense)
* Force normal to the slope: lambda_v1 + lambda_v2 = M g cos theta
* Moment about the rear contact point, with dL/dt = sum m_k a z_k + sum I_i a / r (z_k: height above the slope):
  -(b_1 + b_2) lambda_v1 + g cos theta (m_b b_2 + m_1 (b_1 + b_2)) - g sin theta H = a (H + (I_1 + I_2) / r),
  where H = m_b (h + r) + (m_1 + m_2) r is the first moment of mass about the slope surface.

With T_1 = T / (1 + alpha), T_2 = alpha T / (1 + alpha) (Eq. 26) this gives :func:`two_wheel_reactions`.
``tests/test_closed_form.py`` re-derives the same from a Lagrangian in sympy, and checks Pinocchio's KKT against it.

Signs here: lambda_u > 0 pushes the wheel forward along the slope; lambda_v > 0 pushes it out of the ground;
T > 0 drives forward.

**Errata in the paper** (found by this derivation; see also the README):

1. Eq. (A.19) has ``m_b g b_2`` where Eq. (25) has ``m_b g b_1``; b_1 is right (vertical balance
   lambda_v1 + lambda_v2 = -M g in the paper's convention holds only with b_1).
2. Eqs. (24)-(25) and (A.18)-(A.19): the gravity terms are negative (the paper's lambda_v < 0 means the ground
   pushes up) but the inertial terms have the sign that *loads* the front wheel under forward acceleration. A forward
   acceleration transfers load to the rear (moment balance above); in the paper's convention the inertial terms of
   lambda_v1 and lambda_v2 must change sign. Magnitudes agree.
3. Eq. (A.7) states phi_dot_i = x_dot_G / r_i, but the virtual work (A.10) gives the contact-point velocity
   x_dot + r (psi_dot + phi_dot_i), whose no-slip condition is phi_dot_i = -x_dot_G / r_i - psi_dot. (A.20)'s
   negative T_1 follows (A.10), not (A.7). With one consistent convention T_1 > 0 for a forward acceleration.
4. Eqs. (22)-(23) are right for equal wheels: lambda_u1 = [M a + (1 - alpha) I_w a / r^2] / (1 + alpha). They hold
   on flat ground only; on a slope add M g sin theta to M a (see below).
5. The paper's gravity vector f_o = [0, +M g, ...] (A.6) implies a y axis pointing down, while Fig. 2 and the
   text use y up; rover-pin uses REP 103 (z up) throughout.
"""

from __future__ import annotations

import numpy as np

from .urdf_build import TwoWheelParams

STANDARD_GRAVITY_M_S2 = 9.81
"""Gravity used by Pinocchio's default model [m/s^2] (and therefore by rover-pin)."""


def two_wheel_reactions(p: TwoWheelParams, accel_m_s2, alpha=1.0, slope_deg=0.0, g=STANDARD_GRAVITY_M_S2) -> dict:
    """Reactions and torques of the two-wheel rover with no slip and no penetration (vectorised over inputs).

    Args:
        p: Rover parameters.
        accel_m_s2: Acceleration of the rover along the slope [m/s^2].
        alpha: Torque split, T_2 = alpha T_1 (rear = alpha · front).
        slope_deg: Slope [deg], > 0 uphill.
        g: Gravity [m/s^2].

    Returns:
        dict with "tangential_N" (front, rear), "normal_N" (front, rear) [N], "torque_Nm" (T_1, T_2) [N·m] and
        "total_torque_Nm" [N·m], each entry broadcast over the inputs.
    """
    a = np.asarray(accel_m_s2, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    theta = np.radians(np.asarray(slope_deg, dtype=float))
    mass = p.m_b + p.m_1 + p.m_2
    wheel_inertia = p.I_1 + p.I_2
    base = p.b_1 + p.b_2
    first_moment = p.m_b * (p.h + p.r) + (p.m_1 + p.m_2) * p.r
    along = a + g * np.sin(theta)
    total_torque = p.r * mass * along + wheel_inertia * a / p.r
    t_1 = total_torque / (1.0 + alpha)
    t_2 = alpha * total_torque / (1.0 + alpha)
    lam_u1 = t_1 / p.r - p.I_1 * a / p.r**2
    lam_u2 = t_2 / p.r - p.I_2 * a / p.r**2
    pitch_moment = along * first_moment + a * wheel_inertia / p.r
    lam_v1 = (g * np.cos(theta) * (p.m_b * p.b_2 + p.m_1 * base) - pitch_moment) / base
    lam_v2 = (g * np.cos(theta) * (p.m_b * p.b_1 + p.m_2 * base) + pitch_moment) / base
    return {"tangential_N": (lam_u1, lam_u2), "normal_N": (lam_v1, lam_v2), "torque_Nm": (t_1, t_2),
            "total_torque_Nm": total_torque}


def paper_equations_22_25(p: TwoWheelParams, accel_m_s2, alpha=1.0, g=STANDARD_GRAVITY_M_S2,
                          appendix_a19: bool = False) -> dict:
    """The paper's printed Eqs. (22)-(25) (or (A.19) for lambda_v2), transcribed verbatim, for the errata tests.

    Needs equal wheels (m_1 = m_2, I_1 = I_2). Returns the paper's signs: lambda_v < 0 when the ground pushes up.
    """
    m_b, m_w, i_w, r, h, b_1, b_2 = p.m_b, p.m_1, p.I_1, p.r, p.h, p.b_1, p.b_2
    a = np.asarray(accel_m_s2, dtype=float)
    lam_u1 = (m_b + 2 * m_w - alpha * i_w / r**2 + i_w / r**2) * a / (alpha + 1)
    lam_u2 = (alpha * (m_b + 2 * m_w) + alpha * i_w / r**2 - i_w / r**2) * a / (alpha + 1)
    inertial = (m_b * h + 2 * m_w * r + m_b * r) * a
    lam_v1 = (-inertial - m_w * g * (b_1 + b_2) - m_b * g * b_2 - 2 * i_w / r * a) / (b_1 + b_2)
    lever_v2 = b_2 if appendix_a19 else b_1
    lam_v2 = (inertial - m_w * g * (b_1 + b_2) - m_b * g * lever_v2 + 2 * i_w / r * a) / (b_1 + b_2)
    t_1 = -r / (alpha + 1) * (m_b + 2 * m_w + 2 * i_w / r**2) * a
    return {"tangential_N": (lam_u1, lam_u2), "normal_N": (lam_v1, lam_v2), "torque_Nm": (t_1, alpha * t_1)}


def optimal_alpha_two_wheel(p: TwoWheelParams, accel_m_s2: float, slope_deg: float = 0.0,
                            g: float = STANDARD_GRAVITY_M_S2) -> float:
    """The alpha that equalises the required friction ratios |lambda_u| / lambda_v of the two wheels.

    For a forward acceleration both tangential reactions are positive at the optimum, and the largest friction
    ratio is minimised where the two ratios are equal: lambda_u1 / lambda_v1 = lambda_u2 / lambda_v2. With
    lambda_u1 + lambda_u2 = F fixed (independent of alpha) and lambda_v independent of alpha, that is
    lambda_u1 = F lambda_v1 / (lambda_v1 + lambda_v2); solving lambda_u1(alpha) for alpha gives the value returned.
    """
    ref = two_wheel_reactions(p, accel_m_s2, 1.0, slope_deg, g)
    lam_v1, lam_v2 = (float(x) for x in ref["normal_N"])
    total_torque = float(ref["total_torque_Nm"])
    mass = p.m_b + p.m_1 + p.m_2
    force = mass * (accel_m_s2 + g * np.sin(np.radians(slope_deg)))
    target_u1 = force * lam_v1 / (lam_v1 + lam_v2)
    # lambda_u1 = T / ((1 + alpha) r) - I_1 a / r^2  =>  1 + alpha = T / (r (target + I_1 a / r^2))
    return float(total_torque / (p.r * (target_u1 + p.I_1 * accel_m_s2 / p.r**2)) - 1.0)
