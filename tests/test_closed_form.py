"""Closed forms of the two-wheel rover against an independent Lagrangian derivation (sympy) and against Pinocchio.

Three independent routes to the same reactions:
1. rover_pin.closed_form: Newton-Euler by hand (module docstring).
2. This file: Lagrange's equations of the 5-DOF model derived by sympy, with the contact forces' generalized forces
   from the rim-point velocity v_P = v_C + omega x (P - C), solved as a linear KKT system.
3. rover_pin.observative: Pinocchio's CRBA / nonlinear effects / Jacobians from the URDF, solved by SVD.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from rover_pin.closed_form import optimal_alpha_two_wheel, paper_equations_22_25, two_wheel_reactions
from rover_pin.model import rover_from_urdf_bytes
from rover_pin.observative import ObservativeProblem, split_weights
from rover_pin.terrain import Slope
from rover_pin.urdf_build import TwoWheelParams

G = 9.81


def random_params(rng) -> TwoWheelParams:
    return TwoWheelParams(m_b=rng.uniform(5, 100), I_b=rng.uniform(0.1, 10), m_1=rng.uniform(0.5, 10),
                          m_2=rng.uniform(0.5, 10), I_1=rng.uniform(0.001, 0.5), I_2=rng.uniform(0.001, 0.5),
                          r=rng.uniform(0.05, 0.5), width=rng.uniform(0.05, 0.3), b_1=rng.uniform(0.1, 1.0),
                          b_2=rng.uniform(0.1, 1.0), h=rng.uniform(0.0, 0.5))


@functools.lru_cache(maxsize=1)
def lagrangian_model():
    """Lambdified M(q), gravity forces, constraint rows A(q) and their drift A_dot(q, qd) qd of the 5-DOF rover."""
    import sympy as sp

    t = sp.symbols("t")
    m_b, i_b, m_1, m_2, i_1, i_2, r, b_1, b_2, h, g, theta = sp.symbols("m_b I_b m_1 m_2 I_1 I_2 r b_1 b_2 h g theta")
    x, z, psi, phi_1, phi_2 = (sp.Function(n)(t) for n in ("x", "z", "psi", "phi_1", "phi_2"))
    q = sp.Matrix([x, z, psi, phi_1, phi_2])
    qd = q.diff(t)
    # Planar rotation of the chassis about +y (REP 103): body x axis -> (cos psi, -sin psi) in world (x, z).
    rot = sp.Matrix([[sp.cos(psi), sp.sin(psi)], [-sp.sin(psi), sp.cos(psi)]])
    com = sp.Matrix([x, z])
    centres = [com + rot * sp.Matrix([b_1, -h]), com + rot * sp.Matrix([-b_2, -h])]
    spins = [psi.diff(t) + phi_1.diff(t), psi.diff(t) + phi_2.diff(t)]
    kinetic = (m_b * com.diff(t).dot(com.diff(t)) + i_b * psi.diff(t) ** 2
               + sum(m * c.diff(t).dot(c.diff(t)) + i * w**2 for m, i, c, w in
                     zip((m_1, m_2), (i_1, i_2), centres, spins))) / 2
    potential = g * (m_b * z + m_1 * centres[0][1] + m_2 * centres[1][1])
    lagrangian = kinetic - potential
    qdd_syms = sp.symbols("xdd zdd psidd phidd_1 phidd_2")
    qd_syms = sp.symbols("xd zd psid phid_1 phid_2")
    q_syms = sp.symbols("xs zs psis phis_1 phis_2")
    subs_dd = dict(zip(q.diff(t, 2), qdd_syms))
    subs_d = dict(zip(qd, qd_syms))
    subs_q = dict(zip(q, q_syms))

    def plain(expr):
        return expr.subs(subs_dd).subs(subs_d).subs(subs_q)

    eom = sp.Matrix([lagrangian.diff(qd[k]).diff(t) - lagrangian.diff(q[k]) for k in range(5)])
    eom = plain(eom)  # = generalized forces Q
    mass = eom.jacobian(sp.Matrix(qdd_syms))
    bias = eom.subs({s: 0 for s in qdd_syms})
    # Contact: tangent and normal of the slope in 3-D (x, y, z); the rim point P = C - r n.
    tan3 = sp.Matrix([sp.cos(theta), 0, sp.sin(theta)])
    nor3 = sp.Matrix([-sp.sin(theta), 0, sp.cos(theta)])
    rows = []
    for c, w in zip(centres, spins):
        v_c = sp.Matrix([c.diff(t)[0], 0, c.diff(t)[1]])
        v_p = v_c + sp.Matrix([0, w, 0]).cross(-r * nor3)
        rows.append((tan3.dot(v_p), nor3.dot(v_p)))
    constraint = sp.Matrix([rows[0][0], rows[1][0], rows[0][1], rows[1][1]])  # [t1, t2, n1, n2] . qd
    a_rows = plain(constraint.jacobian(qd))
    drift = plain(constraint.diff(t)).subs({s: 0 for s in qdd_syms})
    params = (m_b, i_b, m_1, m_2, i_1, i_2, r, b_1, b_2, h, g, theta)
    args = params + q_syms + qd_syms
    return (sp.lambdify(args, mass), sp.lambdify(args, bias), sp.lambdify(args, a_rows), sp.lambdify(args, drift))


def lagrange_reactions(p: TwoWheelParams, accel, alpha, slope_deg, speed=0.0):
    """Solve the Lagrangian KKT system at the settled configuration on the slope."""
    mass_f, bias_f, rows_f, drift_f = lagrangian_model()
    theta = np.radians(slope_deg)
    # Settled: chassis parallel to the slope (psi = -theta, nose up uphill), body COM at h + r above the slope.
    tangent, normal = np.array([np.cos(theta), np.sin(theta)]), np.array([-np.sin(theta), np.cos(theta)])
    com = (p.h + p.r) * normal
    qs = (com[0], com[1], -theta, 0.0, 0.0)
    qds = (speed * tangent[0], speed * tangent[1], 0.0, speed / p.r, speed / p.r)
    args = (p.m_b, p.I_b, p.m_1, p.m_2, p.I_1, p.I_2, p.r, p.b_1, p.b_2, p.h, G, theta) + qs + qds
    mass, bias = np.array(mass_f(*args), float), np.array(bias_f(*args), float).ravel()
    rows, drift = np.array(rows_f(*args), float), np.array(drift_f(*args), float).ravel()
    # Unknowns: qdd (5), lambda = [u1, u2, v1, v2], T. Dynamics: M qdd + bias = A^T lambda + tau(T).
    K = np.zeros((10, 10))
    rhs = np.zeros(10)
    K[:5, :5] = mass
    K[:5, 5:9] = -rows.T
    K[3, 9] = -1 / (1 + alpha)
    K[4, 9] = -alpha / (1 + alpha)
    rhs[:5] = -bias
    K[5:9, :5] = rows
    rhs[5:9] = -drift
    K[9, 0], K[9, 1] = tangent  # required motion: acceleration of the body COM along the slope
    rhs[9] = accel
    sol = np.linalg.solve(K, rhs)
    return {"tangential_N": sol[5:7], "normal_N": sol[7:9], "total_torque_Nm": sol[9]}


def pinocchio_reactions(p: TwoWheelParams, accel, alpha, slope_deg, speed=0.0):
    rover = rover_from_urdf_bytes(p.urdf().encode())
    problem = ObservativeProblem(rover, Slope(slope_deg), speed_m_s=speed)
    result = problem.solve(accel_m_s2=accel, weights=split_weights(rover, alpha=alpha))
    return result


@pytest.mark.parametrize("seed", range(6))
def test_closed_form_matches_lagrangian_derivation(seed):
    rng = np.random.default_rng(seed)
    p = random_params(rng)
    accel, alpha, slope = rng.uniform(-2, 2), rng.uniform(0, 3), rng.uniform(-25, 25)
    closed = two_wheel_reactions(p, accel, alpha, slope)
    lagrange = lagrange_reactions(p, accel, alpha, slope, speed=rng.uniform(0, 3))
    scale = (p.m_b + p.m_1 + p.m_2) * G
    np.testing.assert_allclose(np.array(closed["tangential_N"]), lagrange["tangential_N"], rtol=1e-10, atol=1e-10 * scale)
    np.testing.assert_allclose(np.array(closed["normal_N"]), lagrange["normal_N"], rtol=1e-10, atol=1e-10 * scale)
    np.testing.assert_allclose(closed["total_torque_Nm"], lagrange["total_torque_Nm"], rtol=1e-10)


@pytest.mark.parametrize("seed", range(12))
def test_pinocchio_kkt_matches_closed_form_random_parameters(seed):
    rng = np.random.default_rng(100 + seed)
    p = random_params(rng)
    accel, alpha = rng.uniform(-2, 2), rng.uniform(0, 3)
    slope = 0.0 if seed < 4 else rng.uniform(-25, 25)
    result = pinocchio_reactions(p, accel, alpha, slope)
    closed = two_wheel_reactions(p, accel, alpha, slope)
    scale = (p.m_b + p.m_1 + p.m_2) * G
    # Both are exact; the tolerance covers round-off only (relative 1e-9, absolute 1e-9 of the weight).
    np.testing.assert_allclose(result.tangential_N(), closed["tangential_N"], rtol=1e-9, atol=1e-9 * scale)
    np.testing.assert_allclose(result.normal_N(), closed["normal_N"], rtol=1e-9, atol=1e-9 * scale)
    np.testing.assert_allclose(result.total_torque_Nm, closed["total_torque_Nm"], rtol=1e-9, atol=1e-9 * scale * p.r)
    np.testing.assert_allclose([w.drive_torque_Nm for w in result.wheels], closed["torque_Nm"], rtol=1e-9,
                               atol=1e-9 * scale * p.r)
    assert result.rank_deficiency == 0
    assert all(w.tangential_determinate and w.normal_determinate for w in result.wheels)


def test_paper_equations_22_23_hold_and_errata_in_24_25_and_a19():
    p = TwoWheelParams(m_b=24.0, m_1=3.0, m_2=3.0, I_1=0.05, I_2=0.05, b_1=0.35, b_2=0.25, h=0.1, r=0.15)
    accel, alpha = 0.8, 1.7
    ours = two_wheel_reactions(p, accel, alpha)
    paper = paper_equations_22_25(p, accel, alpha)
    # Eqs. (22)-(23) are right.
    np.testing.assert_allclose(paper["tangential_N"], ours["tangential_N"], rtol=1e-12)
    # Erratum: (24)-(25) gravity terms are ours with the paper's sign (lambda_v < 0 supports) ...
    paper_static = paper_equations_22_25(p, 0.0, alpha)
    ours_static = two_wheel_reactions(p, 0.0, alpha)
    np.testing.assert_allclose(paper_static["normal_N"], -np.array(ours_static["normal_N"]), rtol=1e-12)
    # ... but the inertial part has the sign that loads the front wheel under forward acceleration.
    paper_inertial = np.array(paper["normal_N"]) - np.array(paper_static["normal_N"])
    ours_inertial = np.array(ours["normal_N"]) - np.array(ours_static["normal_N"])
    assert ours_inertial[0] < 0 < ours_inertial[1], "forward acceleration unloads the front wheel"
    np.testing.assert_allclose(paper_inertial, ours_inertial, rtol=1e-12)  # same sign: inconsistent with gravity's
    # Erratum: (A.19) with b_2 breaks vertical balance when b_1 != b_2; (25) with b_1 keeps it.
    mass = p.m_b + p.m_1 + p.m_2
    assert sum(paper["normal_N"]) == pytest.approx(-mass * G, rel=1e-12)
    a19 = paper_equations_22_25(p, accel, alpha, appendix_a19=True)
    assert abs(sum(a19["normal_N"]) + mass * G) > 0.1 * mass * G * abs(p.b_1 - p.b_2) / (p.b_1 + p.b_2)
    # Erratum: (A.20)'s T_1 has the opposite sign of a forward-driving torque.
    assert paper["torque_Nm"][0] == pytest.approx(-ours["torque_Nm"][0], rel=1e-12)


@pytest.mark.parametrize("slope", [0.0, 12.0])
def test_optimal_alpha_equalises_friction_ratios(slope):
    p = TwoWheelParams(b_1=0.35, b_2=0.25)
    accel = 0.5
    alpha = optimal_alpha_two_wheel(p, accel, slope)
    out = two_wheel_reactions(p, accel, alpha, slope)
    ratios = np.array(out["tangential_N"]) / np.array(out["normal_N"])
    assert ratios[0] == pytest.approx(ratios[1], rel=1e-10)
    # It is the minimum of the largest ratio: any other alpha makes one wheel worse.
    for other in (alpha - 0.05, alpha + 0.05):
        o = two_wheel_reactions(p, accel, other, slope)
        assert max(np.abs(np.array(o["tangential_N"]) / np.array(o["normal_N"]))) > ratios.max()
