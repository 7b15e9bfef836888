"""Terramechanics: accuracy against adaptive quad, exact closed forms, limits, Bekker's z0, the Wong-Reece check case."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from scipy.integrate import quad

from rover_pin.errors import SoilError, WheelStateError
from rover_pin.terramechanics import (LIBRARY, Soil, Wheel, bekker_sinkage_approximation, load_soil, slip_from_speeds,
                                      static_sinkage, stress_distribution, wheel_forces)


def quad_forces(soil, r, b, z, i, model):
    """Reference: Eqs. 7-10 by adaptive quadrature of the pointwise stresses (breakpoints at theta_m)."""
    f = wheel_forces(soil, r, b, z, i, model=model)
    t1, t2, tm = float(f.theta1_rad), float(f.theta2_rad), float(f.thetam_rad)

    def s(th):
        sg, ta = stress_distribution(soil, r, b, z, i, np.array([th]), model)
        return sg[0], ta[0]

    opts = dict(limit=500, epsabs=0.0, epsrel=1e-12, points=[tm] if model != "bekker" else None)
    rc = quad(lambda th: s(th)[0] * math.sin(th), t2, t1, **opts)[0]
    ft = quad(lambda th: s(th)[1] * math.cos(th), t2, t1, **opts)[0]
    fn = quad(lambda th: s(th)[1] * math.sin(th) + s(th)[0] * math.cos(th), t2, t1, **opts)[0]
    tr = quad(lambda th: s(th)[1], t2, t1, **opts)[0]
    return f, np.array([rc, ft, fn, r * tr]) * r * b


SOILS = ["paper-table1", "heavy-clay-wes-25", "snow-us", "lete-sand", "azimi-2013", "dry-sand"]


@pytest.mark.parametrize("soil_name", SOILS)
@pytest.mark.parametrize("model", ["bekker", "wong-reece"])
@pytest.mark.filterwarnings("ignore:The occurrence of roundoff error")  # the reference's own, far below 1e-6
def test_fixed_quadrature_matches_adaptive_quad(soil_name, model):
    soil = LIBRARY[soil_name]
    if model == "wong-reece":
        soil = soil.with_values(rear_ratio=0.9)  # exercise the rear region too
    rng = np.random.default_rng(zlib.crc32(f"{soil_name}/{model}".encode()))  # the same states in every run
    for _ in range(6):
        r, b = rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.4)
        z, i = r * rng.uniform(0.001, 0.95), rng.uniform(-1, 1)
        f, ref = quad_forces(soil, r, b, z, i, model)
        got = np.array([float(f.compaction_resistance_N), float(f.traction_N), float(f.normal_N),
                        float(f.resisting_torque_Nm)])
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-12 * abs(ref).max())
        # DP = Ft - Rc can cancel; its error is bounded by its parts' errors.
        assert abs(float(f.drawbar_pull_N) - (ref[1] - ref[0])) <= 1e-6 * (abs(ref[1]) + abs(ref[0]))


@pytest.mark.parametrize("model", ["bekker", "wong-reece"])
@pytest.mark.filterwarnings("ignore:The occurrence of roundoff error")  # quad at epsrel 1e-12 meets roundoff, far
def test_skid_states_match_adaptive_quad(model):  # below the 1e-6 bar it checks
    """Skid (shear roots inside the contact, each interval on its own graded rule) to the 1e-6 contract, on seeded
    deep and strong skid states of every test soil."""
    rng = np.random.default_rng(20261214)
    for soil_name in SOILS:
        soil = LIBRARY[soil_name].with_values(rear_ratio=0.9) if model == "wong-reece" else LIBRARY[soil_name]
        for _ in range(3):
            r, b = rng.uniform(0.05, 0.5), rng.uniform(0.05, 0.4)
            z, i = r * rng.uniform(0.001, 0.95), -rng.uniform(0.001, 1.0)
            f, ref = quad_forces(soil, r, b, z, i, model)
            got = np.array([float(f.compaction_resistance_N), float(f.traction_N), float(f.normal_N),
                            float(f.resisting_torque_Nm)])
            np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-12 * abs(ref).max())


def test_blended_kernel_is_the_two_calls_it_replaces():
    """Near rest the predictive model takes F_t, F_n, T_r of the blended contact and R_c of the travelling one.
    The one-pass kernel (driving and skid together, cos and sin by series) equals wheel_forces at the blend and at
    motion 1, on driving and skid states, blends 0 to 1, slip-sinkage, soil columns and more states than a piece."""
    from rover_pin.terramechanics.rest_contact import PIECE_STATES, blended_bekker_forces
    from rover_pin.terramechanics.soil_columns import soil_columns

    rng = np.random.default_rng(19)
    count = 3 * PIECE_STATES + 5
    z, i = rng.uniform(0.0005, 0.095, count), rng.uniform(-0.95, 0.95, count)
    zd, c, s = rng.normal(0.0, 0.02, count), rng.uniform(0.0, 800.0, count), rng.uniform(0.0, 1.0, count)
    s[:20], s[20:40] = 0.0, 1.0
    soils = [LIBRARY["paper-table1"], LIBRARY["snow-us"].with_values(slip_sinkage="lyasko"),
             LIBRARY["dry-sand"].with_values(slip_sinkage="ding", n1=0.3),
             soil_columns([LIBRARY["dry-sand"], LIBRARY["heavy-clay-wes-25"]], rng.integers(0, 2, count))]
    for soil in soils:
        blended = wheel_forces(soil, 0.1, 0.08, z, i, zd, damping_Ns_m=c, check=False, motion=s)
        travelling = wheel_forces(soil, 0.1, 0.08, z, i, check=False, motion=np.ones(count))
        got = blended_bekker_forces(soil, 0.1, 0.08, z, i, zd, c, s)
        for value, ref in zip(got, (blended.traction_N, travelling.compaction_resistance_N, blended.normal_N,
                                    blended.resisting_torque_Nm)):
            np.testing.assert_allclose(value, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


def test_rest_contact_series_are_cos_and_sin():
    from rover_pin.terramechanics.rest_contact import _series, _series_coefficients
    from rover_pin.terramechanics.wheel import _both_ends_rule

    ub, _ = _both_ends_rule()
    blended, travelling = _series_coefficients()
    for x, coefficients, fractions in ((np.linspace(0.0, math.pi, 41), blended, 1.0 - ub),
                                       (np.linspace(0.0, math.pi / 2, 41), travelling, ub)):
        cos_t, sin_t = _series(x, coefficients)
        np.testing.assert_allclose(cos_t, np.cos(np.multiply.outer(x, fractions)), rtol=0, atol=2e-15)
        np.testing.assert_allclose(sin_t, np.sin(np.multiply.outer(x, fractions)), rtol=0, atol=2e-15)


def test_bekker_closed_forms_for_a_frictionless_linear_soil():
    # n = 1, c = 0, phi = 0: tau = 0, and with k = kc / b + kphi:
    # R_c = b k z^2 / 2, F_n = r^2 b k (theta_1 / 2 - sin(2 theta_1) / 4) exactly.
    soil = Soil("linear", 1.0, 0.0, 0.0, 2.0e3, 5.0e5, 0.02)
    r, b = 0.2, 0.12
    z = np.linspace(0.001, 0.15, 9)
    f = wheel_forces(soil, r, b, z, 0.3)
    k = soil.modulus(b)
    theta1 = np.arccos(1 - z / r)
    np.testing.assert_allclose(f.compaction_resistance_N, b * k * z**2 / 2, rtol=1e-12)
    np.testing.assert_allclose(f.normal_N, r**2 * b * k * (theta1 / 2 - np.sin(2 * theta1) / 4), rtol=1e-12)
    np.testing.assert_allclose(f.traction_N, 0.0, atol=1e-12)


def test_full_shear_is_mobilised_at_slip_one():
    # At i = 1 the shear displacement is j = r (theta_1 - theta); with K -> 0, tau -> c + sigma tan(phi) everywhere.
    soil = LIBRARY["paper-table1"].with_values(K_m=1e-7)
    r, b, z = 0.15, 0.1, 0.03
    f = wheel_forces(soil, r, b, z, 1.0)
    theta1 = float(f.theta1_rad)
    k, tan_phi = soil.modulus(b), math.tan(math.radians(soil.phi_deg))

    def tau_max(th):
        return soil.c_Pa + k * (r * (math.cos(th) - math.cos(theta1))) ** soil.n * tan_phi

    full = r * b * quad(lambda th: tau_max(th) * math.cos(th), 0, theta1, epsrel=1e-12)[0]
    assert float(f.traction_N) == pytest.approx(full, rel=1e-5)
    # With the real K, traction grows with slip toward that limit.
    real = wheel_forces(LIBRARY["paper-table1"], r, b, z, np.linspace(0, 1, 11)).traction_N
    assert np.all(np.diff(real) > 0) and real[-1] < full


@pytest.mark.parametrize("soil_name", ["paper-table1", "dry-sand", "lete-sand", "lunar-nominal", "sandy-loam-lll-15"])
def test_drawbar_pull_is_monotone_in_slip(soil_name):
    wheel = Wheel(soil_name, 0.15, 0.10)
    points = wheel.slip_curve(np.linspace(0.0, 1.0, 21), load_N=100.0)
    dp = np.array([float(p.forces.drawbar_pull_N) for p in points])
    assert np.all(np.diff(dp) > 0)
    skid = wheel.slip_curve(np.linspace(-1.0, 0.0, 11), load_N=100.0)
    dp_skid = np.array([float(p.forces.drawbar_pull_N) for p in skid])
    assert np.all(np.diff(dp_skid) > 0) and dp_skid[0] < 0  # braking pulls back


def test_normal_force_vanishes_with_sinkage():
    soil = LIBRARY["paper-table1"]
    z = np.array([1e-9, 1e-7, 1e-5, 1e-3])
    fn = wheel_forces(soil, 0.15, 0.1, z, 0.2).normal_N
    assert fn[0] < 1e-8 * fn[-1] and np.all(np.diff(fn) > 0)
    assert float(wheel_forces(soil, 0.15, 0.1, 0.0, 0.2).normal_N) == 0.0


def test_forces_are_continuous_through_the_zero_speed_regularisation():
    soil = LIBRARY["paper-table1"]
    v = np.linspace(-0.05, 0.05, 2001)  # wheel-centre speed; the rim speed r omega is 0.01 m/s
    slip = slip_from_speeds(v, 0.01)
    assert np.all(np.isfinite(slip)) and np.all(np.abs(slip) <= 1)
    f = wheel_forces(soil, 0.15, 0.1, 0.02, slip)
    for force in (f.traction_N, f.resisting_torque_Nm, f.normal_N):
        assert np.abs(np.diff(force)).max() < 0.01 * np.abs(force).max()
    # Away from rest the definitions are the paper's: driving and skid slip.
    assert slip_from_speeds(0.9, 1.0) == pytest.approx(0.1)
    assert slip_from_speeds(1.25, 1.0) == pytest.approx(-0.2)
    assert slip_from_speeds(0.0, 0.0) == 0.0


@pytest.mark.parametrize("load", [5.0, 20.0, 50.0])
def test_bekker_approximation_error_is_the_chord_error(load):
    """Bekker's z0 replaces the contact arc by a parabola (z ~ x^2 / D) and ignores shear.

    For n = 1 without shear the exact model gives W = k b r^2 (theta_1^3 / 3)(1 - theta_1^2 / 5 + ...), the chord
    W = k b r^2 (theta_1^3 / 3)(1 - theta_1^2 / 8 + ...); at equal W, z0 / z - 1 = -theta_1^2 / 20 = -(1/5) z / D.
    """
    soil = LIBRARY["paper-table1"].with_values(c_Pa=0.0, phi_deg=0.0)
    r, b = 0.25, 0.15
    z = static_sinkage(soil, r, b, load)
    assert float(wheel_forces(soil, r, b, z, 0.0).normal_N) == pytest.approx(load, rel=1e-10)
    z0 = bekker_sinkage_approximation(soil, r, b, load)
    ratio = z / (2 * r)
    assert ratio < 0.02
    assert (z0 / z - 1) / ratio == pytest.approx(-0.2, abs=0.002)


@pytest.mark.parametrize("soil_name, load", [("paper-table1", 50.0), ("paper-table1", 150.0), ("lete-sand", 400.0),
                                             ("dry-sand", 200.0)])
def test_static_sinkage_agrees_with_bekkers_approximation_within_its_accuracy(soil_name, load):
    # With shear, tau sin(theta) carries part of the load too, which Bekker's z0 ignores; together with the chord
    # error (-(1/5) z / D for n = 1; its coefficient depends on n), z0 is within 5 % of the exact root while
    # z / D < 0.05 (measured: 0.2 % for the paper's soil, 3 % for LETE sand with n = 0.79).
    soil = LIBRARY[soil_name]
    r, b = 0.25, 0.15
    z = static_sinkage(soil, r, b, load, slip=0.0)
    assert float(wheel_forces(soil, r, b, z, 0.0).normal_N) == pytest.approx(load, rel=1e-10)
    assert z / (2 * r) < 0.05
    assert bekker_sinkage_approximation(soil, r, b, load) == pytest.approx(z, rel=0.05)


def test_wong_reece_check_case_azimi_2013():
    wheel = Wheel("azimi-2013", 0.15, 0.10, "wong-reece")
    point = wheel.at_load(165.0, 0.2)
    theta1_deg = math.degrees(float(point.forces.theta1_rad))
    assert theta1_deg == pytest.approx(45.3, abs=0.3)
    theta = np.radians(np.linspace(-5.0, 50.0, 11001))
    sigma, tau = stress_distribution(wheel.soil, 0.15, 0.10, point.sinkage_m, 0.2, theta, "wong-reece")
    assert sigma.max() == pytest.approx(20.3e3, rel=0.01)
    assert math.degrees(theta[sigma.argmax()]) == pytest.approx(11.0, abs=0.5)
    assert tau.max() == pytest.approx(10.4e3, rel=0.02)


def test_soil_library_and_toml(tmp_path):
    assert LIBRARY["paper-table1"].kphi_N_m_n2 == 814e3 and LIBRARY["paper-table1"].K_m == 0.025
    good = tmp_path / "my_soil.toml"
    good.write_text('[soil]\nn = 1.0\nc_Pa = 500\nphi_deg = 30\nkc_N_m_n1 = 1000\nkphi_N_m_n2 = 5e5\nK_m = 0.01\n')
    assert load_soil(good).name == "my_soil"
    for text, fragment in [("n = 1\n", "missing"), ("[soil\nn=1", "malformed TOML"),
                           ('[soil]\nn=1\nc_Pa=1\nphi_deg=30\nkc_N_m_n1=1\nkphi_N_m_n2=1\nK_m=0.01\nfoo=1\n', "unknown"),
                           ('[soil]\nn=1\nc_Pa=1\nphi_deg=30\nkc_N_m_n1=1\nkphi_N_m_n2=1\nK_m=-1\n', "K_m")]:
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(SoilError, match=fragment):
            load_soil(bad)
    with pytest.raises(SoilError, match="known soils: paper-table1"):
        load_soil("moon-cheese")


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(radius_m=0.0), "radius"), (dict(width_m=-0.1), "width"), (dict(sinkage_m=0.15), "sinkage"),
    (dict(sinkage_m=-0.01), "sinkage"), (dict(slip=1.5), "slip"), (dict(slip=float("nan")), "slip"),
])
def test_bad_wheel_states(kwargs, fragment):
    args = dict(soil=LIBRARY["paper-table1"], radius_m=0.15, width_m=0.1, sinkage_m=0.02, slip=0.2)
    args.update(kwargs)
    with pytest.raises(WheelStateError, match=fragment):
        wheel_forces(**args)


def test_large_batches_in_pieces_equal_one_pass(monkeypatch):
    # wheel_forces splits big batches into cache-sized pieces; the result must not depend on the split
    from rover_pin.terramechanics import wheel as module

    soil = LIBRARY["lete-sand"]
    rng = np.random.default_rng(3)
    z, i = 0.15 * rng.uniform(0.001, 0.9, 2500), rng.uniform(-1, 1, 2500)
    lam = rng.uniform(-0.5, 0.5, 2500)
    pieces = wheel_forces(soil, 0.15, 0.1, z, i, lateral_slip=lam, model="wong-reece")
    monkeypatch.setattr(module, "CHUNK_STATES", 10**9)
    whole = wheel_forces(soil, 0.15, 0.1, z, i, lateral_slip=lam, model="wong-reece")
    for name in ("traction_N", "normal_N", "compaction_resistance_N", "resisting_torque_Nm", "lateral_N",
                 "theta1_rad"):
        np.testing.assert_allclose(getattr(pieces, name), getattr(whole, name), rtol=1e-13, atol=1e-12)


def test_node_trig_series_is_exact_to_rounding_up_to_a_right_angle():
    from rover_pin.terramechanics.wheel import _trig_series, graded_rule

    theta1 = np.linspace(1e-6, math.pi / 2 - 1e-9, 500)
    u, _ = graded_rule()
    nodes = np.multiply.outer(theta1, 1.0 - u)
    cos_t, sin_t = _trig_series(theta1)
    np.testing.assert_allclose(cos_t, np.cos(nodes), rtol=0, atol=1e-15)  # a few ulps
    np.testing.assert_allclose(sin_t, np.sin(nodes), rtol=0, atol=1e-15)


@pytest.mark.parametrize("soil_name", ["paper-table1", "heavy-clay-wes-25", "lete-sand"])
def test_forces_toward_rest_match_adaptive_quad(soil_name):
    # The rest blend s: the contact widens to theta_2 = -(1 - s) theta_1 and the shear displacement scales by s.
    soil = LIBRARY[soil_name]
    rng = np.random.default_rng(11)
    r, b = 0.15, 0.1
    k, tan_phi = soil.modulus(b), math.tan(math.radians(soil.phi_deg))
    for _ in range(5):
        z, i, s = r * rng.uniform(0.01, 0.6), rng.uniform(0.0, 0.9), rng.uniform(0.05, 0.95)
        f = wheel_forces(soil, r, b, np.array([z]), np.array([i]), motion=np.array([s]))
        t1 = math.acos(1 - z / r)
        t2 = -(1 - s) * t1

        def sigma(th, t1=t1):
            return k * max(r * (math.cos(th) - math.cos(t1)), 0.0) ** soil.n

        def tau(th, t1=t1, i=i, s=s):
            j = s * r * ((t1 - th) - (1 - i) * (math.sin(t1) - math.sin(th)))
            return (soil.c_Pa + sigma(th) * tan_phi) * (1 - math.exp(-j / soil.K_m))

        opts = dict(limit=400, epsabs=0.0, epsrel=1e-12, points=[0.0])
        ref = np.array([quad(lambda th: sigma(th) * math.sin(th), t2, t1, **opts)[0],
                        quad(lambda th: tau(th) * math.cos(th), t2, t1, **opts)[0],
                        quad(lambda th: tau(th) * math.sin(th) + sigma(th) * math.cos(th), t2, t1, **opts)[0],
                        r * quad(tau, t2, t1, **opts)[0]]) * r * b
        got = np.array([float(f.compaction_resistance_N[0]), float(f.traction_N[0]), float(f.normal_N[0]),
                        float(f.resisting_torque_Nm[0])])
        np.testing.assert_allclose(got, ref, rtol=2e-5, atol=1e-9 * abs(ref).max())


def test_shear_roots_on_floats_equal_the_array_iteration(monkeypatch):
    from rover_pin.terramechanics import wheel as module

    rng = np.random.default_rng(5)
    theta1 = rng.uniform(0.05, 1.3, 6)
    theta2 = -rng.uniform(0.0, 1.0, 6) * theta1
    rho = rng.uniform(1.0001, 3.0, 6)
    floats = module._shear_roots(theta1, theta2, np.sin(theta1), rho)
    monkeypatch.setattr(module, "SCALAR_ROOT_STATES", 0)
    arrays = module._shear_roots(theta1, theta2, np.sin(theta1), rho)
    np.testing.assert_allclose(floats, arrays, rtol=0, atol=1e-12)
    assert np.isfinite(floats).any()
    # and they are roots: j(theta) = 0
    found = np.isfinite(floats)
    th = floats[found]
    t1 = np.broadcast_to(theta1[:, None], floats.shape)[found]
    rh = np.broadcast_to(rho[:, None], floats.shape)[found]
    np.testing.assert_allclose((t1 - th) - rh * (np.sin(t1) - np.sin(th)), 0.0, atol=1e-12)
