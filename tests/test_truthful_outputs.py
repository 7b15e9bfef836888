"""Outputs that say when they mean nothing: external loads in the observative solve, validity warnings, null
correlations, no false warnings, library errors in API terms, and no stale kinematics."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest

from rover_pin.loads import ExternalForce, drawbar_force
from rover_pin.model import rover_from_urdf_bytes
from rover_pin.observative import ObservativeProblem, analyze, split_weights
from rover_pin.terrain import Profile, Slope
from rover_pin.urdf_build import RoverSpec, TwoWheelParams, WheelSpec, build_urdf
from tests.conftest import run_cli
from tests.test_observative import three_axle_rover

G = 9.81


# --- external loads (the drawbar) ------------------------------------------------------------------------------


@pytest.mark.parametrize("height_m", [None, 0.05, 0.4])
def test_drawbar_reactions_by_hand_statics(rover2d, height_m):
    """At rest on flat ground with a drawbar F pulling back at height h: sum T = F, sum N = W, and the moment about
    the rear contact, -(x_f - x_r) N_f + (x_c - x_r) W - F h = 0, gives N_f = ((x_c - x_r) W - F h) / (x_f - x_r)."""
    pull = 60.0
    terrain = Slope(0.0)
    free = ObservativeProblem(rover2d, terrain)
    load = drawbar_force(rover2d, pull, height_m, free.kin.q, terrain)
    result = ObservativeProblem(rover2d, terrain, q=free.kin.q, external_forces=[load]).solve(accel_m_s2=0.0)
    weight = rover2d.total_mass_kg * G
    x_f, x_r = result.wheels[0].x_m, result.wheels[1].x_m
    x_c = float(rover2d.com_in_chassis_m()[0] + free.kin.q[0])
    h = height_m if height_m is not None else float(free.kin.q[1])  # the chassis origin's height above the ground
    assert sum(w.tangential_N for w in result.wheels) == pytest.approx(pull, rel=1e-10)
    assert sum(w.normal_N for w in result.wheels) == pytest.approx(weight, rel=1e-10)
    assert result.wheels[0].normal_N == pytest.approx(((x_c - x_r) * weight - pull * h) / (x_f - x_r), rel=1e-9)


def test_external_force_jacobian_against_finite_differences(juno):
    """J_P^T f equals the virtual work of f on the point's finite-difference displacement."""
    import pinocchio as pin

    from rover_pin.loads import generalized_forces, point_in_world_m

    rng = np.random.default_rng(4)
    q = ObservativeProblem(juno, Slope(5.0)).kin.q
    force = ExternalForce(juno.chassis_link, tuple(rng.uniform(-0.3, 0.3, 3)), (rng.uniform(-50, 50), 0.0,
                                                                              rng.uniform(-50, 50)))
    generalized = generalized_forces(juno, q, [force])
    data = juno.new_data()
    step = 1e-6
    for k in range(juno.model.nv):
        dv = np.zeros(juno.model.nv)
        dv[k] = step
        points = []
        for sign in (1.0, -1.0):
            pin.forwardKinematics(juno.model, data, pin.integrate(juno.model, q, sign * dv))
            points.append(point_in_world_m(juno, data, force))
        work = np.asarray(force.force_in_world_N) @ (points[0] - points[1]) / (2 * step)
        assert generalized[k] == pytest.approx(work, rel=1e-6, abs=1e-6)


def test_analyze_drawbar_option_and_its_errors(cli):
    out = cli("analyze", "juno", "--drawbar", "290", "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert sum(w["tangential_N"] for w in data["wheels"]) == pytest.approx(290.0, rel=1e-10)
    assert data["external_forces"][0]["force_in_world_N"] == [-290.0, 0.0, 0.0]
    bad = cli("analyze", "juno", "--drawbar-height", "0.3")
    assert bad.status == 2 and "--drawbar" in bad.stderr


def test_simulate_with_a_drawbar_compares_like_with_like(cli, tmp_path):
    """The issue's case: the observative column carries the drawbar too (it summed to 0 N before)."""
    out = cli("simulate", "juno", "--soil", "dry-sand", "--wheel-speed", "0.5", "--drawbar", "290", "--duration",
              "6", "--out", tmp_path / "j.npz", "--json")
    assert out.status == 0, out.stderr
    summary = json.loads(out.stdout)
    predictive = sum(w["tangential_mean_N"] for w in summary["wheels"])
    observative = sum(w["tangential_N"] for w in summary["observative"])
    # steady state: both supply the drawbar plus M a (a ~ 0), within 1 %
    assert observative == pytest.approx(predictive, rel=0.01)
    assert observative == pytest.approx(290.0 + 428.9 * summary["accel_mean_m_s2"], rel=0.01)
    # the drawbar's moment unloads the front: more even than at rest (1571.6 N front - rear)
    normals = [w["normal_N"] for w in summary["observative"]]
    assert normals[0] + normals[1] - normals[2] - normals[3] < 1571.6 - 100.0


# --- validity warnings ------------------------------------------------------------------------------------------


def test_validity_thresholds():
    from rover_pin.predictive.summary import BLEND_SPEED_M_S, validity_warnings

    def codes(speed, slips, forward=True):
        return [w["code"] for w in validity_warnings(speed, slips, ["a", "b"][:len(slips)], forward)]

    # the rest blend 1 - exp(-v^2 / v_eps^2) departs from 1 by 1e-6 exactly at the threshold
    assert -np.expm1(-(BLEND_SPEED_M_S / 0.02) ** 2) == pytest.approx(1.0 - 1e-6, abs=1e-12)
    assert codes(0.5, [0.1, 0.2]) == []
    assert codes(0.005, [0.1, 0.2]) == ["stalled"]
    assert codes(-0.2, [0.1, 0.2]) == ["stalled"]  # backward under a forward drive
    assert codes(-0.2, [0.1, 0.2], forward=False) == []
    assert codes(0.04, [0.1, 0.2]) == ["low-speed"]
    assert codes(0.5, [0.95, 0.2]) == ["high-slip"]


@pytest.mark.parametrize("args, code", [
    (["--slope", "15", "--peak", "2"], "stalled"),  # rolls back downhill under a forward torque
    (["--wheel-speed", "0.3"], "low-speed"),  # 0.045 m/s at the rim, below the blend speed
])
def test_runs_outside_the_models_range_say_so(cli, tmp_path, args, code):
    out = cli("simulate", "rover2d", "--soil", "paper-table1", "--duration", "5", *args, "--out", tmp_path / "r.npz",
              "--json")
    assert out.status == 0, out.stderr
    summary = json.loads(out.stdout)
    assert [w["code"] for w in summary["warnings"]] == [code]
    table = cli("simulate", "rover2d", "--soil", "paper-table1", "--duration", "5", *args, "--out", tmp_path / "r.npz")
    assert f"warning ({code})" in table.stdout


def test_the_papers_manoeuvre_carries_no_warning(cli, tmp_path):
    from rover_pin.predictive.summary import BLEND_SPEED_M_S

    out = cli("simulate", "rover2d", "--soil", "paper-table1", "--out", tmp_path / "r.npz", "--json")
    summary = json.loads(out.stdout)
    assert summary["warnings"] == [] and summary["speed_mean_m_s"] > BLEND_SPEED_M_S


def test_study_points_carry_their_warnings(tmp_path):
    from rover_pin.studies.engine import run_point
    from rover_pin.studies.paper import _task
    from rover_pin.terramechanics import load_soil
    from rover_pin.shipped import shipped_urdf

    task = _task(shipped_urdf("rover2d").read_text(), load_soil("paper-table1"), {"alpha": 1.0},
                 {"kind": "trapezoid", "alpha": 1.0, "peak_Nm": 2.0}, 5.0, slope_deg=15.0)
    point = run_point(task)
    assert [w["code"] for w in point["warnings"]] == ["stalled"] and point["speed_mean_m_s"] < 0


# --- rank correlations ------------------------------------------------------------------------------------------


def _point(alpha, tangential, slip, determinate=True):
    return {"alpha": alpha, "accel_m_s2": 0.1, "wheels": [
        {"joint": joint, "observative_tangential_N": t, "slip": s, "observative_tangential_determinate": d}
        for joint, t, s, d in zip(("trend", "undetermined", "zero"), tangential, slip, determinate)]}


def test_rank_correlations_are_null_where_they_mean_nothing():
    from rover_pin.studies.paper import rank_correlations

    points = [_point(a, [1.0 + a, 3.0 - a, 1e-13 * (-1) ** k], [0.1 + 0.1 * a, 0.3 - 0.1 * a, 0.2 + 0.01 * a],
                     [True, False, True]) for k, a in enumerate(np.linspace(0, 2, 5))]
    values, notes = rank_correlations({"points": points})
    assert values["trend"] == pytest.approx(1.0, abs=1e-12) and "trend" not in notes
    assert values["undetermined"] is None and "does not determine" in notes["undetermined"]
    assert values["zero"] is None and "constant" in notes["zero"]  # round-off would rank as -1.000


def test_juno_alpha_study_has_no_correlation_of_undetermined_reactions(tmp_path, cli):
    out = cli("study", "alpha", "juno", "--values", "0.5:2:3", "--duration", "4", "--jobs", "1", "--out",
              tmp_path / "a", "--json")
    assert out.status == 0, out.stderr
    study = json.loads(out.stdout)
    assert all(v is None for v in study["rank_correlation_observative_tangential_vs_slip"].values())
    assert set(study["rank_correlation_notes"]) == {w.joint for w in
                                                     rover_from_urdf_bytes(Path(_juno()).read_bytes()).wheels}
    table = cli("study", "alpha", "juno", "--values", "0.5:2:3", "--duration", "4", "--jobs", "1", "--out",
                tmp_path / "a")
    assert "none (" in table.stdout and "-1.000" not in table.stdout


def _juno():
    from rover_pin.shipped import shipped_urdf

    return shipped_urdf("juno")


# --- false warnings and silent no-ops ---------------------------------------------------------------------------


def _bumps():
    x = np.linspace(-2.0, 6.0, 401)
    return Profile(x, 0.1 * np.sin(1.3 * x))


def test_no_tip_warning_where_the_terrain_forces_the_pitch(rover2d):
    result = analyze(rover2d, _bumps(), accel_m_s2=0.2, speed_m_s=0.5, x_m=2.0)
    assert abs(result.chassis_pitch_accel_rad_s2) > 1e-3  # the curvature does pitch the chassis ...
    assert [code for code, _ in result.warnings] == []  # ... but the wheels hold it: no tip


def test_a_single_axle_rover_does_get_the_tip_warning():
    wheels = [WheelSpec("left_wheel_joint", (0.0, 0.2, -0.1), 0.15, 0.1, 2.0),
              WheelSpec("right_wheel_joint", (0.0, -0.2, -0.1), 0.15, 0.1, 2.0)]
    spec = RoverSpec("segway", 20.0, (0.3, 0.4, 0.3), wheels, chassis_com_m=(0.05, 0.0, 0.2))
    result = analyze(rover_from_urdf_bytes(build_urdf(spec).encode()), accel_m_s2=0.0)
    assert [code for code, _ in result.warnings] == ["pitch-not-held"]


def test_a_split_that_couplings_make_pointless_says_so(juno, rover2d, cli):
    result = analyze(juno, accel_m_s2=0.2, split=[1, 1, 2, 2])
    codes = dict(result.warnings)
    assert "split-no-effect" in codes and "rear_left_wheel_joint mimics front_left_wheel_joint" in codes[
        "split-no-effect"]
    base = analyze(juno, accel_m_s2=0.2)
    assert result.normal_N() == pytest.approx(base.normal_N(), rel=1e-12)  # it really changes nothing determined
    assert analyze(rover2d, accel_m_s2=0.2, alpha=2.0).warnings == ()  # an uncoupled split does matter
    assert "changes no reaction" in cli("analyze", "juno", "--split", "1,1,2,2", "--accel", "0.2").stdout


def test_alpha_studies_on_three_axles_are_refused_before_running(tmp_path, monkeypatch):
    from rover_pin.errors import InputError
    from rover_pin.studies import paper
    from rover_pin.studies.command import run_study_command

    def no_run(*args, **kwargs):
        raise AssertionError("the study ran points before refusing")

    monkeypatch.setattr(paper, "execute", no_run)  # the name the studies call (engine's was never called)
    urdf = tmp_path / "three.urdf"
    urdf.write_bytes(three_axle_rover())
    for kind in ("soil", "alpha", "radius"):
        with pytest.raises(InputError, match="two-axle split alpha.*3 axles"):
            run_study_command(kind, urdf, out=tmp_path / kind)


def test_a_rocker_bogie_without_differential_is_explained(tmp_path):
    from tests.rocker_bogie import rocker_bogie_urdf

    (tmp_path / "rb.urdf").write_text(rocker_bogie_urdf(differential=False))
    out = run_cli("simulate", tmp_path / "rb.urdf", "--soil", "paper-table1", "--out", tmp_path / "x.npz")
    assert out.status == 2 and not (tmp_path / "x.npz").exists()
    line = out.stderr.strip()
    assert "\n" not in line and "chassis pitch" in line and 'multiplier=\\"-1\\"' not in line
    assert 'multiplier="-1"' in line and "--lock-passive" in line


# --- the library speaks API, the CLI speaks flags ---------------------------------------------------------------


def test_library_messages_name_no_cli_flags():
    """No string in the library (outside the two faces, cli/ and service/ which builds job command lines, the
    commands/ layer below them, which defines the options both faces show and speaks in their names, and the flags
    of the programs it runs: Chromium, git) names a --flag; docstrings may."""
    import re

    import rover_pin

    package = Path(rover_pin.__file__).resolve().parent
    offenders = []
    for path in package.rglob("*.py"):
        relative = path.relative_to(package).as_posix()
        if relative.startswith(("cli/", "service/", "commands/")) or relative in ("viz/browser.py", "provenance.py"):
            continue
        tree = ast.parse(path.read_text())
        docstrings = {id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Expr)}
        offenders += [f"{relative}:{node.lineno}: {node.value[:60]!r}" for node in ast.walk(tree)
                      if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings
                      and re.search(r"(^|[\s'(])--[a-z]", node.value)]
    assert offenders == []


def test_errors_carry_api_names_and_the_cli_maps_them(rover2d, cli):
    from rover_pin.errors import OptionError, RunFileError
    from rover_pin.predictive.drive import trapezoid
    from rover_pin.studies.paper import value_range

    with pytest.raises(OptionError) as speed:
        ObservativeProblem(rover2d, speed_m_s=float("nan"))
    assert speed.value.option == "speed_m_s" and "--" not in str(speed.value)
    with pytest.raises(OptionError) as peak:
        trapezoid(split_weights(rover2d), float("inf"))
    assert peak.value.option == "peak_Nm"
    with pytest.raises(OptionError) as values:
        value_range("2:0:5")
    assert values.value.option == "values" and values.value.value == "2:0:5"
    assert issubclass(RunFileError, __import__("rover_pin.errors").errors.InputError)
    out = cli("study", "alpha", "rover2d", "--values", "2:0:5")
    assert out.status == 2 and "--values '2:0:5'" in out.stderr


# --- no stale kinematics ----------------------------------------------------------------------------------------


def test_rover_has_no_shared_scratch_data(rover2d):
    assert not hasattr(rover2d, "data")
    assert rover2d.new_data() is not rover2d.new_data()


def test_com_check_of_the_com_study_uses_the_real_com():
    """Wheels far from symmetric about the chassis COM: b_1 = 0.5 m with 10 kg, b_2 = 0.1 m with 1 kg."""
    from rover_pin.errors import InputError
    from rover_pin.studies.paper import com_tasks
    from rover_pin.terramechanics import load_soil

    params = TwoWheelParams(b_1=0.5, b_2=0.1, m_1=10.0, m_2=1.0, I_1=0.1, I_2=0.01)
    urdf = params.urdf("lopsided")
    rover = rover_from_urdf_bytes(urdf.encode())
    mass = 24.0 + 10.0 + 1.0
    com_x = (10.0 * 0.5 - 1.0 * 0.1) / mass  # by hand: the body COM at 0
    assert rover.com_in_chassis_m()[0] == pytest.approx(com_x, rel=1e-12)
    soil = load_soil("paper-table1")
    # shift -0.25: the rover COM moves to com_x - 24 * 0.25 / 35 = -0.031 m, inside [-0.1, 0.5]
    assert len(com_tasks(urdf, soil, [-0.25])) == 1
    # shift +0.55: 0.517 m, outside (with the wheels counted at x = 0 it read 0.377 m and was accepted)
    with pytest.raises(InputError, match="would leave the wheelbase"):
        com_tasks(urdf, soil, [0.55])


# --- one CSV reader ---------------------------------------------------------------------------------------------


def test_csv_reader_takes_headers_comments_separators_and_names_bad_lines(tmp_path):
    from rover_pin.io import read_csv_numbers

    (tmp_path / "a.csv").write_text("# from a spreadsheet\nx_m,z_m\n\n0,1,\n1,2 # note\n2.5,-3e-2\n")
    assert read_csv_numbers(tmp_path / "a.csv") == pytest.approx(np.array([[0, 1], [1, 2], [2.5, -0.03]]))
    (tmp_path / "b.csv").write_text("t;T\n0;1\n1;2\n")
    assert read_csv_numbers(tmp_path / "b.csv").shape == (2, 2)
    (tmp_path / "c.csv").write_text("x,z\n0,0\n\n1,zero\n")
    with pytest.raises(ValueError, match="line 4 is not numbers"):
        read_csv_numbers(tmp_path / "c.csv")
    (tmp_path / "d.csv").write_text("0,0\n1,0,5\n")
    with pytest.raises(ValueError, match="line 2 has 3 columns"):
        read_csv_numbers(tmp_path / "d.csv")


@pytest.mark.parametrize("argv", [
    ["wheel", "--soil", "dry-sand", "--radius", "0.2", "--width", "0.1", "--load", "100", "--slip-range",
     "-0.3:0.3:3", "--json"],
    ["wheel", "--soil", "dry-sand", "--radius", "0.2", "--width", "0.1", "--load", "100", "--slip", "-0.3", "--json"],
])
def test_negative_values_need_no_equals_sign(cli, argv):
    result = cli(*argv)
    assert result.status == 0, result.stderr
    payload = json.loads(result.stdout)
    slips = [p["slip"] for p in payload["points"]] if "points" in payload else [payload["slip"]]
    assert slips[0] == pytest.approx(-0.3)


def test_an_unknown_option_is_still_an_option_error(cli):
    result = cli("wheel", "--soil", "dry-sand", "--radius", "0.2", "--width", "0.1", "--load", "100", "-x")
    assert result.status == 2 and "unexpected argument -x" in result.stderr and result.stdout == ""


def test_no_value_is_null_and_zero_has_no_sign(cli, tmp_path):
    import re

    run = cli("simulate", "rover2d", "--soil", "paper-table1", "--duration", "1", "--out", tmp_path / "r.npz",
              "--json")
    assert run.status == 0, run.stderr
    assert json.loads(run.stdout)["failure"] is None  # was ""
    from rover_pin.io import dumps

    assert dumps({"a": -0.0, "b": [np.float64(-0.0), 1e-300, -2.0]}) == dumps({"a": 0.0, "b": [0.0, 1e-300, -2.0]})
    for argv in (["analyze", "juno", "--json"], ["analyze", "juno", "--3d", "--json"]):
        text = cli(*argv).stdout
        assert not re.search(r"-0\.0(?![0-9])", text), argv


def test_a_rocker_bogie_without_differential_is_flagged_on_flat_ground_in_the_plane_and_in_3d(cli, tmp_path):
    """The same rank test in both models: without a differential the rockers let the chassis pitch, even on flat
    ground where symmetry leaves the first-instant pitch acceleration at zero. analyze refuses it by default (a
    mechanism that cannot stand is refused, not tabulated); with --allow-moving it is flagged and its COM shift is
    no result."""
    from tests.rocker_bogie import rocker_bogie_urdf

    free = tmp_path / "free.urdf"
    free.write_text(rocker_bogie_urdf(differential=False))
    held = tmp_path / "held.urdf"
    held.write_text(rocker_bogie_urdf(differential=True))
    for extra in ([], ["--3d"]):  # refused by default: it cannot stand, so its reactions are no result
        refused = cli("analyze", free, *extra)
        assert refused.status == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
        assert "chassis pitch" in refused.stderr and "--differential" in refused.stderr
    planar = json.loads(cli("analyze", free, "--json", "--allow-moving").stdout)
    assert "pitch-not-held" in [w["code"] for w in planar["warnings"]]
    assert planar["indicators"]["com_shift_equal_loads_m"] is None
    spatial = json.loads(cli("analyze", free, "--3d", "--json", "--allow-moving").stdout)
    assert "not-held" in [w["code"] for w in spatial["warnings"]]
    with_differential = json.loads(cli("analyze", held, "--json").stdout)
    assert [w["code"] for w in with_differential["warnings"]] == []


def test_a_kkt_matrix_the_solver_cannot_take_is_a_specification_error_naming_the_inputs():
    from rover_pin.errors import SpecificationError
    from rover_pin.kkt import KKT

    for matrix in (np.full((4, 4), np.nan), np.diag([1.0, np.inf, 1.0, 1.0])):
        with pytest.raises(SpecificationError, match=r"an input \(x_m = 2, speed_m_s = 0\)"):
            KKT(matrix, inputs="x_m = 2, speed_m_s = 0")
