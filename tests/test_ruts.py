"""Multi-pass (rover_pin.terramechanics.ruts): each check derives the answer independently of the kernel.

The stress integrals are written out here (the reloading law of the module docstring) and integrated with adaptive
quad; the elastic pass and the compaction resistance have closed forms. Soils and states are seeded.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from rover_pin.terramechanics import LIBRARY, Rut, Wheel, points_in_tracks, static_sinkage, wheel_forces
from rover_pin.terramechanics.ruts import rebound, tracks
from rover_pin.terramechanics.soil_columns import soil_columns

R, B = 0.25, 0.20


def frictionless(soil_name="dry-sand", **changes):
    """No cohesion, no friction: no shear stress, so F_n and R_c are the normal stress's alone."""
    return LIBRARY[soil_name].with_values(c_Pa=0.0, phi_deg=0.0, **changes)


def written_out(soil, z, slip, rut: Rut | None, model="bekker"):
    """(R_c, F_t, F_n, T_r) of a smooth wheel by adaptive quad of the reloading law written out (Bekker form,
    no slip-sinkage; Wong-Reece's rear region by its equivalent angle)."""
    k, n = soil.modulus(B), soil.n
    if rut is None:
        delta, slope, surface, zstar, prior = 0.0, 0.0, 0.0, 0.0, 0.0
    else:
        delta = min(rut.pressure_Pa / soil.reload_modulus_Pa_m, rut.depth_m)
        slope = rut.pressure_Pa / delta
        surface = rut.depth_m - delta
        zstar = (rut.pressure_Pa / k) ** (1 / n)
        prior = float(rut.shear_m)
    th1 = math.acos(1 - (z - surface) / R)
    thm = min(max(soil.c1 + soil.c2 * slip, 0.0), 1.0) * th1 if model == "wong-reece" else 0.0

    def sigma(th):
        eq = th if th >= thm else th1 - th / thm * (th1 - thm)
        zeta = R * (math.cos(eq) - math.cos(th1))
        if zeta <= 0:
            return 0.0
        if rut is None:
            return k * zeta**n
        return slope * zeta if zeta <= delta else k * (zeta - delta + zstar) ** n

    def tau(th):
        j = R * (th1 - th) - (1 - slip) * R * (math.sin(th1) - math.sin(th)) + prior
        return (soil.c_Pa + sigma(th) * math.tan(math.radians(soil.phi_deg))) * (1 - math.exp(-j / soil.K_m))

    kink = math.acos(min(math.cos(th1) + delta / R, 1.0)) if rut is not None else th1
    image = (th1 - kink) * thm / (th1 - thm) if th1 > thm else 0.0  # where the rear's equivalent angle is kink
    points = [p for p in (thm, kink, image) if 0 < p < th1]
    options = dict(epsabs=0.0, epsrel=1e-12, limit=500, points=points or None)
    rc = R * B * quad(lambda t: sigma(t) * math.sin(t), 0.0, th1, **options)[0]
    ft = R * B * quad(lambda t: tau(t) * math.cos(t), 0.0, th1, **options)[0]
    fn = R * B * quad(lambda t: sigma(t) * math.cos(t) + tau(t) * math.sin(t), 0.0, th1, **options)[0]
    tr = R * R * B * quad(tau, 0.0, th1, **options)[0]
    return np.array([rc, ft, fn, tr])


def kernel(soil, z, slip, rut, model="bekker"):
    f = wheel_forces(soil, R, B, np.array([z]), np.array([slip]), model=model, rut=rut)
    return np.array([float(f.compaction_resistance_N[0]), float(f.traction_N[0]), float(f.normal_N[0]),
                     float(f.resisting_torque_Nm[0])])


@pytest.mark.parametrize("seed", range(4))
def test_the_rut_integrals_equal_adaptive_quad(seed):
    rng = np.random.default_rng(seed)
    for _ in range(10):
        soil = LIBRARY[str(rng.choice(["dry-sand", "paper-table1", "lete-sand", "lunar-nominal"]))].with_values(
            reload_modulus_Pa_m=float(10 ** rng.uniform(6.5, 9.0)))
        model = str(rng.choice(["bekker", "wong-reece"]))
        z_p = R * rng.uniform(0.02, 0.3)
        rut = Rut(z_p, soil.modulus(B) * z_p**soil.n * rng.uniform(0.6, 1.0), rng.uniform(0.0, 0.03))
        z, slip = z_p + R * rng.uniform(0.0, 0.15), rng.uniform(0.0, 0.8)
        np.testing.assert_allclose(kernel(soil, z, slip, rut, model), written_out(soil, z, slip, rut, model),
                                   rtol=1e-6, atol=1e-9)


def written_out_lugged(soil, z, slip, rut: Rut, lug_height_m):
    """(R_c, F_t, F_n, T_r) by adaptive quad of the reloading law written out with grousers (the shear on the
    radius r_s = r + lambda h, slip defined on the rim) and the soil's slip-sinkage terms (Lyasko's compressed
    fraction s(i), Ding's exponent n(i)), Bekker form, driving."""
    k = soil.modulus(B)
    n = soil.n + soil.n1 * slip if soil.slip_sinkage == "ding" else soil.n
    s = (1 - 0.5 * slip) / (1 + slip) if soil.slip_sinkage == "lyasko" else 1.0
    r_s = R + soil.lug_shear_fraction * lug_height_m
    delta = min(rut.pressure_Pa / soil.reload_modulus_Pa_m, rut.depth_m)
    slope = rut.pressure_Pa / delta
    surface = rut.depth_m - delta
    zstar = (rut.pressure_Pa / k) ** (1 / n) / s  # the virgin depth of the rut's pressure at this slip
    th1 = math.acos(1 - max(z - surface, 0.0) / R)

    def sigma(th):
        zeta = R * (math.cos(th) - math.cos(th1))
        if zeta <= 0:
            return 0.0
        return slope * zeta if zeta <= delta else k * (s * (zeta - delta + zstar)) ** n

    def tau(th):
        j = r_s * (th1 - th) - (1 - slip) * R * (math.sin(th1) - math.sin(th)) + float(rut.shear_m)
        return (soil.c_Pa + sigma(th) * math.tan(math.radians(soil.phi_deg))) * (1 - math.exp(-j / soil.K_m))

    kink = math.acos(min(math.cos(th1) + delta / R, 1.0))
    options = dict(epsabs=0.0, epsrel=1e-12, limit=500, points=[kink] if 0 < kink < th1 else None)
    rc = R * B * quad(lambda t: sigma(t) * math.sin(t), 0.0, th1, **options)[0]
    ft = r_s * B * quad(lambda t: tau(t) * math.cos(t), 0.0, th1, **options)[0]
    fn = (R * B * quad(lambda t: sigma(t) * math.cos(t), 0.0, th1, **options)[0]
          + r_s * B * quad(lambda t: tau(t) * math.sin(t), 0.0, th1, **options)[0])
    tr = r_s * r_s * B * quad(tau, 0.0, th1, **options)[0]
    return np.array([rc, ft, fn, tr])


@pytest.mark.parametrize("slip_sinkage", ["none", "lyasko", "ding"])
def test_a_large_batch_in_ruts_equals_adaptive_quad_state_by_state(slip_sinkage):
    """9,000 states at once, one soil each (the batch goes through in blocks and pieces), on grousered wheels in
    ruts from barely pressed to fully loaded: 16 of its states, drawn at random, against the integrals written out
    state by state."""
    rng = np.random.default_rng({"none": 11, "lyasko": 12, "ding": 13}[slip_sinkage])
    count, lugs = 9000, 0.012
    names = ["dry-sand", "paper-table1", "lete-sand", "lunar-nominal", "sandy-loam-lll-15"]
    soils = [LIBRARY[str(rng.choice(names))].with_values(
        reload_modulus_Pa_m=float(10 ** rng.uniform(6.5, 9.0)), slip_sinkage=slip_sinkage,
        n1=0.3 if slip_sinkage == "ding" else 0.0) for _ in range(count)]
    columns = soil_columns(soils)
    depth = R * rng.uniform(0.02, 0.3, count)
    pressure = columns.modulus(B) * depth**columns.n * 10 ** rng.uniform(-4.0, 0.0, count)
    shear = np.where(rng.uniform(size=count) < 0.5, 0.0, rng.uniform(0.0, 0.03, count))
    z = np.maximum(depth + R * rng.uniform(-0.02, 0.15, count), 0.0)
    slip = rng.uniform(0.0, 0.9, count)
    f = wheel_forces(columns, R, B, z, slip, lug_height_m=lugs, rut=Rut(depth, pressure, shear))
    ours = np.stack([f.compaction_resistance_N, f.traction_N, f.normal_N, f.resisting_torque_Nm], axis=1)
    for k in rng.choice(count, 16, replace=False):
        expected = written_out_lugged(soils[k], z[k], slip[k], Rut(depth[k], pressure[k], shear[k]), lugs)
        np.testing.assert_allclose(ours[k], expected, rtol=1e-6, atol=1e-9 * max(1.0, abs(expected[2])))


def test_a_light_follower_sinks_by_the_elastic_reload_alone():
    """All of the contact on the elastic branch: sigma = K_eff zeta', so F_n = K_eff r^2 b (theta' - sin theta'
    cos theta') / 2 (frictionless soil: no shear); its sinkage into the rut follows from K_e alone."""
    soil = frictionless(reload_modulus_Pa_m=2e6)
    lead = Wheel(soil, R, B).at_load(1500.0, 0.2)
    rut = lead.rut_behind()
    delta, slope, surface = (float(v) for v in rebound(soil.reload_modulus_Pa_m, rut.depth_m, rut.pressure_Pa))
    load = 40.0

    def carried(theta):
        return slope * R * R * B * (theta - math.sin(theta) * math.cos(theta)) / 2 - load

    theta = brentq(carried, 1e-9, 1.0, xtol=1e-15)
    elastic = R * (1 - math.cos(theta))
    assert elastic < delta  # the whole contact is on the elastic branch
    z = static_sinkage(soil, R, B, load, 0.2, rut=rut)
    assert z - surface == pytest.approx(elastic, rel=1e-9)
    assert z < rut.depth_m  # it does not reach the depth the lead pressed the soil to


@pytest.mark.parametrize("factor", [1.0, 1.6])
def test_a_second_pass_sinks_by_the_virgin_curve_from_the_rut(factor):
    """A pass at the lead's load (1.0) or heavier (1.6) carries part of its load beyond z_p, on the virgin curve
    continued below the rut: the sinkage that carries it, by quad of the written-out law and Brent."""
    soil = LIBRARY["dry-sand"]
    slip, load = 0.2, 1000.0
    lead = Wheel(soil, R, B).at_load(load, slip)
    rut = lead.rut_behind()
    expected = brentq(lambda z: written_out(soil, z, slip, rut)[2] - factor * load, rut.depth_m - 1e-4, 0.9 * R,
                      xtol=1e-13)
    assert static_sinkage(soil, R, B, factor * load, slip, rut=rut) == pytest.approx(expected, rel=1e-7)
    assert expected > lead.sinkage_m  # the rigid wheel's contact in the rut is shorter: it must go deeper


def test_the_compaction_resistance_in_a_rut_is_the_area_under_the_reloading_curve():
    """R_c = r b int sigma sin theta dtheta = b int sigma dzeta': b [sigma_p delta / 2 + k ((z' - delta + z*)^(n+1)
    - z*^(n+1)) / (n + 1)] (Bekker, no slip-sinkage)."""
    soil = LIBRARY["lete-sand"].with_values(reload_modulus_Pa_m=3e7)
    rut = Wheel(soil, R, B).at_load(900.0, 0.3).rut_behind()
    delta, _, surface = (float(v) for v in rebound(soil.reload_modulus_Pa_m, rut.depth_m, rut.pressure_Pa))
    k, n = soil.modulus(B), soil.n
    zstar = (rut.pressure_Pa / k) ** (1 / n)
    for z in (rut.depth_m + 0.002, rut.depth_m + 0.01):
        local = z - surface
        area = rut.pressure_Pa * delta / 2 + k * ((local - delta + zstar) ** (n + 1) - zstar ** (n + 1)) / (n + 1)
        assert kernel(soil, z, 0.3, rut)[0] == pytest.approx(B * area, rel=1e-7)


@pytest.mark.parametrize("soil_name", ["dry-sand", "paper-table1", "lete-sand", "lunar-nominal",
                                       "sandy-loam-lll-15", "hit-lss1"])
def test_a_second_pass_meets_less_compaction_resistance_and_pulls_more(soil_name):
    wheel = Wheel(LIBRARY[soil_name], R, B)
    for slip in (0.1, 0.3, 0.6):
        first, second = wheel.passes(600.0, slip, passes=2)
        assert second.rut_depth_m > 0
        assert float(second.forces.compaction_resistance_N) < float(first.forces.compaction_resistance_N)
        assert float(second.forces.drawbar_pull_N) > float(first.forces.drawbar_pull_N)
        assert second.sinkage_m > first.sinkage_m


def test_virgin_soil_is_unchanged_and_an_empty_rut_is_virgin_soil():
    soil = LIBRARY["dry-sand"]
    z, slip = np.array([0.01, 0.03, 0.06]), np.array([0.1, 0.4, 0.7])
    for model in ("bekker", "wong-reece"):
        virgin = wheel_forces(soil, R, B, z, slip, model=model)
        empty = wheel_forces(soil, R, B, z, slip, model=model, rut=Rut(np.zeros(3), np.zeros(3)))
        for name in ("compaction_resistance_N", "traction_N", "normal_N", "resisting_torque_Nm"):
            np.testing.assert_allclose(getattr(empty, name), getattr(virgin, name), rtol=1e-6)
    # the rut's points carry no rut, and multi-pass off puts every wheel on virgin soil, bit for bit
    wheels = [Wheel(soil, R, B)] * 2
    off = points_in_tracks(wheels, [800.0, 500.0], [0.2, 0.2], [0.5, -0.5], [0.0, 0.0], multi_pass=False)
    alone = [Wheel(soil, R, B).at_load(load, 0.2) for load in (800.0, 500.0)]
    assert [p.sinkage_m for p in off] == [p.sinkage_m for p in alone]
    assert [float(p.forces.drawbar_pull_N) for p in off] == [float(p.forces.drawbar_pull_N) for p in alone]


def test_tracks_follow_the_order_of_travel_and_half_the_narrower_width():
    # a rocker-bogie: three wheels a side, front to rear; a wheel offset by more than half a width has its own track
    x = [0.5, 0.0, -0.5, 0.5, 0.0, -0.5, -0.9]
    y = [0.4, 0.4, 0.4, -0.4, -0.4, -0.4, 0.4 + 0.11]
    widths = [0.2] * 7
    assert tracks(x, y, widths) == [[0, 1, 2], [3, 4, 5], [6]]
    assert tracks(x, y, widths, forward=False) == [[6], [2, 1, 0], [5, 4, 3]]
    assert tracks([0.5, -0.5], [0.0, 0.09], [0.2, 0.2]) == [[0, 1]]  # within half the narrower width


def _run(*args):
    return subprocess.run([sys.executable, "-m", "rover_pin", *args], capture_output=True, text=True, timeout=300)


def test_study_juno_reports_the_gain_of_each_soil_model(tmp_path):
    from rover_pin.studies.paper import MEASURED_GAIN_B_OVER_A

    done = _run("study", "juno", "--out", str(tmp_path / "j"), "--json")
    assert done.returncode == 0, done.stderr
    study = json.loads(done.stdout)
    gains = {g["model"]: g for g in study["gains"]}
    assert set(gains) == {"virgin", "multi-pass", "ruts-only"}
    for g in gains.values():
        assert g["drawbar_pull_a_N"] == pytest.approx(290.0, abs=1e-6)  # A calibrated to the measurement
        assert g["gain_b_over_a"] == pytest.approx(g["drawbar_pull_b_N"] / g["drawbar_pull_a_N"] - 1, rel=1e-12)
        assert g["measured_gain_b_over_a"] == pytest.approx(MEASURED_GAIN_B_OVER_A, rel=1e-12)
    assert study["multi_pass"] is True
    a, b = study["configurations"]
    assert b["drawbar_pull_N"] == pytest.approx(gains["multi-pass"]["drawbar_pull_b_N"], rel=1e-12)
    # the rear wheels ran in the ruts of the front wheels of their side; the front wheels on virgin soil
    for config in (a, b):
        depth = {w["joint"]: w["rut_depth_m"] for w in config["wheels"]}
        sink = {w["joint"]: w["sinkage_m"] for w in config["wheels"]}
        for side in ("left", "right"):
            assert depth[f"front_{side}_wheel_joint"] == 0.0
            assert 0 < depth[f"rear_{side}_wheel_joint"] <= sink[f"front_{side}_wheel_joint"]
    # virgin: the paper's model as before, every wheel on its own (the old per-wheel sum, written out)
    off = _run("study", "juno", "--out", str(tmp_path / "k"), "--json", "--no-multi-pass")
    virgin = json.loads(off.stdout)["configurations"]
    assert virgin[1]["drawbar_pull_N"] == pytest.approx(gains["virgin"]["drawbar_pull_b_N"], rel=1e-12)
    soil = LIBRARY["dry-sand"]
    total = sum(float(Wheel(soil, 0.25, 0.20).at_load(w["normal_N"], virgin[1]["slip"]).forces.drawbar_pull_N)
                for w in virgin[1]["wheels"])
    assert total == pytest.approx(virgin[1]["drawbar_pull_N"], rel=1e-12)
    assert (tmp_path / "j" / "juno_gains.csv").read_text().count("\n") == 4


@pytest.mark.parametrize("args, words", [
    (("--prior-pass", "-300"), "--prior-pass"),
    (("--passes", "0"), "--passes"),
    (("--lugs", "-0.01,16"), "--lugs"),
    (("--lugs", "0.01,2.5"), "whole number"),
    (("--lug-count", "2.5"), "--lug-count"),
])
def test_bad_multi_pass_and_lug_input_is_one_line_and_exit_2(args, words):
    done = _run("wheel", "--soil", "dry-sand", "--radius", "0.25", "--width", "0.2", "--load", "300", *args)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in done.stderr


def test_wheel_reports_the_rut_it_found():
    done = _run("wheel", "--soil", "dry-sand", "--radius", "0.25", "--width", "0.2", "--load", "300",
                "--prior-pass", "500", "--json")
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout)
    lead = Wheel(LIBRARY["dry-sand"], 0.25, 0.2).at_load(500.0, 0.2)
    rut = lead.rut_behind()
    surface = float(rebound(2e8, rut.depth_m, rut.pressure_Pa)[2])
    assert record["rut_depth_m"] == pytest.approx(surface, rel=1e-12)
    assert record["sinkage_m"] > record["rut_depth_m"]
    assert record["compaction_resistance_N"] > 0 and record["prior_pass_N"] == 500.0


@pytest.fixture(scope="module")
def juno_runs(tmp_path_factory):
    """Juno A pulling 290 N at a steady wheel speed, with and without multi-pass: 25 s, so that the rear wheels
    (0.83 m behind) are deep in the front wheels' ruts over the summary window 15-25 s."""
    from tests.conftest import run_cli

    folder = tmp_path_factory.mktemp("multipass")
    out = {}
    for name, extra in (("multi", ["--multi-pass"]), ("virgin", [])):
        done = run_cli("simulate", "juno", "--soil", "dry-sand", "--wheel-speed", "0.5", "--drawbar", "290",
                       "--duration", "25", "--window", "15:25", "--out", folder / f"{name}.npz", "--json", *extra)
        assert done.status == 0, done.stderr
        out[name] = (json.loads(done.stdout), folder / f"{name}.npz")
    return out


def test_a_multi_pass_run_puts_the_rear_wheels_in_the_front_wheels_ruts(juno_runs):
    """The rut the run finds under each rear wheel is the front wheel's pass, derived here by hand: z_p its sinkage,
    sigma_p = (k_c / b + k_phi) z_p^n (Bekker's peak, at the bottom), the rebound sigma_p / K_e. Each wheel's mean
    DP is the steady single-wheel state at its mean load and slip in that rut (the drawbar's 290 N between them), and
    the followers meet less compaction resistance than on virgin soil."""
    summary, _ = juno_runs["multi"]
    soil = LIBRARY["dry-sand"]
    wheels = {w["joint"]: w for w in summary["wheels"]}
    assert sum(w["drawbar_pull_mean_N"] for w in summary["wheels"]) == pytest.approx(290.0, rel=2e-3)
    virgin = {w["joint"]: w for w in juno_runs["virgin"][0]["wheels"]}
    assert all(w["rut_depth_mean_m"] is None for w in virgin.values())
    for side in ("left", "right"):
        front, rear = wheels[f"front_{side}_wheel_joint"], wheels[f"rear_{side}_wheel_joint"]
        assert front["rut_depth_mean_m"] == 0.0
        z_p = front["sinkage_mean_m"]
        sigma_p = (soil.kc_N_m_n1 / B + soil.kphi_N_m_n2) * z_p ** soil.n  # Juno: r 0.25 m, b 0.20 m
        z_s = z_p - min(sigma_p / soil.reload_modulus_Pa_m, z_p)
        assert rear["rut_depth_mean_m"] == pytest.approx(z_s, rel=2e-3)
        assert rear["sinkage_mean_m"] > rear["rut_depth_mean_m"]  # it rolls in the rut, below its surface
        theta1 = math.acos(1 - z_p / R)  # the front wheel's exit shear, Bekker (theta_2 = 0)
        j_p = R * theta1 - (1 - front["slip_mean"]) * R * math.sin(theta1)
        rut = Rut(z_p, sigma_p, j_p)
        for wheel, in_rut in ((front, None), (rear, rut)):
            steady = Wheel(soil, R, B).at_load(wheel["normal_mean_N"], wheel["slip_mean"], in_rut)
            assert wheel["drawbar_pull_mean_N"] == pytest.approx(float(steady.forces.drawbar_pull_N), rel=0.02,
                                                                 abs=0.5)
        assert rear["compaction_resistance_mean_N"] < virgin[rear["joint"]]["compaction_resistance_mean_N"]
    # the rear wheels pull most of the drawbar: the whole rover slips less (the study's finding, now in a run)
    rears = sum(w["drawbar_pull_mean_N"] for w in summary["wheels"] if w["joint"].startswith("rear_"))
    assert rears > 0.9 * 290.0  # the two rear wheels pull over 90 % of the drawbar
    assert summary["wheels"][0]["slip_mean"] < 0.5 * juno_runs["virgin"][0]["wheels"][0]["slip_mean"]


def test_a_multi_pass_run_enters_the_ruts_smoothly_and_records_them(juno_runs):
    """Until a rear wheel passes its front wheel's start it rolls on virgin soil; it then enters the rut over one
    wheel radius of travel (the onset of rover_pin.predictive.multipass, written out here); the run file keeps the
    series, and the summary window of a run without multi-pass gives none."""
    from rover_pin.predictive.runfile import load_run
    from rover_pin.shipped import shipped_urdf
    from rover_pin.model import load_rover

    run = load_run(juno_runs["multi"][1])
    assert load_run(juno_runs["virgin"][1]).rut_depth_m is None
    rover = load_rover(shipped_urdf("juno"))
    joints = [w.joint for w in rover.wheels]
    front, rear = joints.index("front_left_wheel_joint"), joints.index("rear_left_wheel_joint")
    spacing = rover.wheels[front].x_in_chassis_m - rover.wheels[rear].x_in_chassis_m
    travelled = run.q[:, 0] - run.q[0, 0]  # flat ground: the wheel centres move with the chassis along x
    s = np.clip((travelled - spacing) / R, 0.0, 1.0)
    onset = s * s * (3 - 2 * s)
    ruts = run.rut_depth_m[:, rear]
    assert np.all(ruts[travelled < spacing - 1e-3] == 0.0) and np.all(run.rut_depth_m[:, front] == 0.0)
    deep = onset > 0.999
    assert deep.sum() > 100
    # within the onset the rut grows with w, the front pass's rut scaled (the depth and pressure are scaled alike)
    partial = (onset > 0.05) & (onset < 0.95)
    assert partial.any()
    full = float(np.median(ruts[deep]))
    assert np.all(np.diff(ruts[partial]) > -1e-6)
    assert ruts[partial] == pytest.approx(onset[partial] * full, rel=0.05, abs=5e-4)


def test_a_rocker_bogie_chains_its_ruts_and_the_3d_model_agrees_with_the_plane(tmp_path):
    """The middle wheel runs in the front wheel's rut, the rear wheel in the rut the front and middle wheels left
    together (the deeper of the two passes, by hand as above); on flat ground heading 0 the 3-D model finds the same
    ruts and forces as the planar one."""
    from tests.conftest import run_cli

    soil = LIBRARY["dry-sand"]
    runs = {}
    for name, extra in (("plane", []), ("3d", ["--3d"])):
        done = run_cli("simulate", "rocker_bogie", *extra, "--soil", "dry-sand", "--wheel-speed", "3", "--duration",
                       "6", "--window", "4.5:6", "--multi-pass", "--out", tmp_path / f"{name}.npz", "--json")
        assert done.status == 0, done.stderr
        runs[name] = {w["joint"]: w for w in json.loads(done.stdout)["wheels"]}
    plane = runs["plane"]
    b = 0.1  # the shipped rocker-bogie's wheels: r 0.1 m, b 0.1 m
    for side in ("left", "right"):
        front, middle, rear = (plane[f"{side}_{p}_wheel_joint"] for p in ("front", "middle", "rear"))
        assert front["rut_depth_mean_m"] == 0.0
        for ahead, behind in ((front, middle), (middle, rear)):
            z_p = max(ahead["sinkage_mean_m"], front["sinkage_mean_m"])  # the deepest pass so far
            sigma_p = (soil.kc_N_m_n1 / b + soil.kphi_N_m_n2) * z_p ** soil.n
            expected = z_p - min(sigma_p / soil.reload_modulus_Pa_m, z_p)
            assert behind["rut_depth_mean_m"] == pytest.approx(expected, rel=5e-3)
            assert behind["sinkage_mean_m"] > behind["rut_depth_mean_m"]
    for joint, wheel in runs["3d"].items():
        for key in ("rut_depth_mean_m", "sinkage_mean_m", "normal_mean_N", "drawbar_pull_mean_N"):
            assert wheel[key] == pytest.approx(plane[joint][key], rel=1e-4, abs=1e-4), (joint, key)
