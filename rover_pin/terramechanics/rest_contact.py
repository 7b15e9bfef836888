"""The wheel's contact blended toward rest, as the predictive model evaluates it near rest: one pass per state.

Near rest the predictive model (:func:`rover_pin.predictive.dynamics.planar_soil_forces`) takes, per wheel state
(sinkage z [m], slip i, sinkage rate dz/dt [m/s], damping c_z [N·s/m], rest blend s in [0, 1]; signs and frames as
:mod:`.wheel`):

    * F_t, F_n and T_r of the contact blended toward rest, ``wheel_forces(..., motion=s)``: the exit angle
      theta_2 = -(1 - s) theta_1 (Bekker), the shear displacement scaled by s;
    * R_c of the travelling contact, ``wheel_forces(..., motion=1).compaction_resistance_N``: R_c = r b int sigma
      sin theta over [0, theta_1] involves no shear, so the normal stress alone gives it.

:func:`blended_bekker_forces` computes all four in one pass over both node sets (the rule graded toward both ends,
on [theta_2, theta_1] and on [0, theta_1]), for driving and skid states alike: the shear law
tau = (c + sigma tan phi)(1 - exp(-|j| / K)) sign(j) is the driving one, -(c + sigma tan phi) expm1(-j / K), wherever
j >= 0, so one formula serves both (``wheel_forces`` splits them, since away from rest skid takes another rule). It
agrees with the two calls it replaces to rounding (``tests/test_terramechanics.py``). Wong-Reece, grousers and lateral
slip are not handled here; their callers use ``wheel_forces``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .soil_columns import soil_of_states
from .wheel import (CHUNK_STATES, SERIES_MIN_STATES, _both_ends_rule, _col, _normal_stress, _tan_phi,
                    speed_ratio)

PIECE_STATES = CHUNK_STATES // 2
"""States per piece, so that each (states x nodes) temporary stays in cache and below glibc's mmap threshold (as
:data:`.wheel.CHUNK_STATES`)."""


def blended_bekker_forces(soil, radius_m: float, width_m: float, sinkage_m, slip, sinkage_rate_m_s, damping_Ns_m,
                          blend):
    """(F_t, R_c of the travelling contact, F_n with damping, T_r) of Bekker states blended toward rest (module
    docstring), each as the flat inputs.

    Args:
        soil: A :class:`~.soil.Soil`, or soil columns (one soil per state).
        radius_m: r [m]; ``width_m`` b [m].
        sinkage_m: z [m], 0 < z < r; ``slip`` i in [-1, 1]; ``sinkage_rate_m_s`` dz/dt [m/s] (> 0 sinking).
        damping_Ns_m: c_z [N·s/m] per state; ``blend`` the rest blend s in [0, 1] per state.
    """
    z, i = np.asarray(sinkage_m, dtype=float), np.asarray(slip, dtype=float)
    zd, c, s = (np.asarray(x, dtype=float) for x in (sinkage_rate_m_s, damping_Ns_m, blend))
    out = np.empty((4, z.size))
    for k in range(0, z.size, PIECE_STATES):
        piece = slice(k, k + PIECE_STATES)
        here = soil_of_states(soil, piece) if z.size > PIECE_STATES else soil
        out[:, piece] = _piece(here, float(radius_m), float(width_m), z[piece], i[piece], s[piece])
    ft, rc, fn, tr = out
    fn += c * zd
    return ft, rc, fn, tr


def _piece(soil, r, b, z, i, s):
    """(F_t, R_c, F_n without damping, T_r) of one piece of states."""
    ub, wb = _both_ends_rule()
    cos1 = 1.0 - z / r
    theta1 = np.arccos(cos1)
    sin1 = np.sin(theta1)
    span = theta1 * (2.0 - s)  # theta_1 - theta_2 with theta_2 = -(1 - s) theta_1
    offsets = np.multiply.outer(span, 1.0 - ub)  # theta_1 - theta of the blended nodes
    few = z.size < SERIES_MIN_STATES  # a few states: cos and sin directly (fewer calls than the series)
    blended, travelling = _series_coefficients()
    # travelling contact, nodes theta = theta_1 u_k over [0, theta_1]: R_c only
    if few:
        nodes = np.multiply.outer(theta1, ub)
        cos_t, sin_t = np.cos(nodes), np.sin(nodes)
    else:
        cos_t, sin_t = _series(theta1, travelling)
    sigma = _normal_stress(soil, r, b, None, cos_t, theta1, None, None, cos1, "bekker", i)
    sigma *= sin_t
    rc = r * b * theta1 * (sigma @ wb)
    # blended contact, nodes theta = theta_1 - span v_k (v = 1 - u) over [theta_2, theta_1]: by the angle difference
    if few:
        nodes = theta1[:, None] - offsets
        cos_t, sin_t = np.cos(nodes), np.sin(nodes)
    else:
        cos_v, sin_v = _series(span, blended)
        cos_t = cos1[:, None] * cos_v
        cos_t += sin1[:, None] * sin_v
        sin_t = sin1[:, None] * cos_v
        sin_v *= cos1[:, None]
        sin_t -= sin_v
    sigma = _normal_stress(soil, r, b, None, cos_t, theta1, None, None, cos1, "bekker", i)
    # x = -s j / K with j / r = (theta_1 - theta) - rho (sin theta_1 - sin theta); then
    # sign(x) expm1(-|x|) = (1 - exp(-s |j| / K)) sign(j), and tau = (c + sigma tan phi) times that
    rho = speed_ratio(i)
    e = offsets
    e += rho[:, None] * sin_t
    e -= (rho * sin1)[:, None]
    e *= _col(-r / soil.K_m)
    e *= s[:, None]
    sign = np.sign(e)
    np.abs(e, out=e)
    np.negative(e, out=e)
    np.expm1(e, out=e)
    e *= sign
    tau = sigma * _tan_phi(soil)
    tau += _col(soil.c_Pa)
    tau *= e
    scale = r * b * span
    ft = scale * ((tau * cos_t) @ wb)
    fn = scale * ((sigma * cos_t) @ wb + (tau * sin_t) @ wb)
    tr = r * scale * (tau @ wb)
    return ft, rc, fn, tr



SERIES_TERMS = (15, 11)
"""Terms of the power series of cos and sin (:func:`_series`) for the blended nodes (argument span v <= 2 theta_1 <
pi: the first term left out is below pi^30 / 30! = 3e-18) and the travelling ones (theta_1 u <= pi / 2: below
(pi/2)^22 / 22! = 1.8e-17)."""


@lru_cache(maxsize=1)
def _series_coefficients():
    """((C, S) of the blended nodes' fractions v = 1 - u, (C, S) of the travelling ones u), u the both-ends rule:
    cos(x f_k) = sum_p x^(2p) C[p, k] and sin(x f_k) = x sum_p x^(2p) S[p, k], C[p, k] = (-1)^p f_k^(2p) / (2p)!,
    S[p, k] = (-1)^p f_k^(2p+1) / (2p+1)!."""
    ub, _ = _both_ends_rule()
    out = []
    for fractions, terms in zip((1.0 - ub, ub), SERIES_TERMS):
        p = np.arange(terms)[:, None]
        even = np.array([float(math.factorial(2 * k)) for k in range(terms)])[:, None]
        out.append(((-1.0) ** p * fractions ** (2 * p) / even,
                    (-1.0) ** p * fractions ** (2 * p + 1) / (even * (2 * p + 1))))
    return tuple(out)


def _series(x, coefficients):
    """(cos(x f_k), sin(x f_k)), (states, nodes), by two matrix products (:func:`_series_coefficients`)."""
    cos_coef, sin_coef = coefficients
    terms = cos_coef.shape[0]
    powers = np.empty((x.size, terms))
    powers[:, 0] = 1.0
    np.cumprod(np.broadcast_to((x * x)[:, None], (x.size, terms - 1)), axis=1, out=powers[:, 1:])
    cos_t = powers @ cos_coef
    powers *= x[:, None]
    return cos_t, powers @ sin_coef
