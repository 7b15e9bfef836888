"""Studies: small value sets of every study, the alpha trend claim, Juno, resume, Dask, failures and bad input."""

from __future__ import annotations

import json

import numpy as np

import pytest

from rover_pin.cli import run_study_command
from rover_pin.studies.engine import run_point
from rover_pin.studies.execution import Cache, execute
from rover_pin.studies.paper import alpha_tasks, juno_study
from rover_pin.terramechanics import load_soil
from tests.conftest import URDF_DIR

CONTRACT_WHEEL = {"joint", "observative_tangential_N", "observative_normal_N", "predictive_tangential_N",
                  "predictive_normal_N", "slip", "sinkage_m"}


def _check_contract(study, parameter):
    assert {"study", "rover", "soil", "points"} <= set(study)
    for p in study["points"]:
        assert parameter in p
        if not p.get("failed"):
            assert "accel_m_s2" in p and all(CONTRACT_WHEEL <= set(w) for w in p["wheels"])


def test_alpha_trend_claim_on_rover2d(tmp_path):
    study = run_study_command("alpha", URDF_DIR / "rover2d.urdf", values="0:2:6", out=tmp_path / "alpha", jobs=2)
    _check_contract(study, "alpha")
    correlations = study["rank_correlation_observative_tangential_vs_slip"]
    assert set(correlations) == {"front_wheel_joint", "rear_wheel_joint"}
    assert all(rho >= 0.9 for rho in correlations.values()), correlations
    # Physics along the sweep: more torque to the rear (alpha up) raises the rear's demand and slip.
    points = study["points"]
    assert points[-1]["wheels"][1]["slip"] > points[0]["wheels"][1]["slip"]
    assert points[-1]["wheels"][0]["observative_tangential_N"] < points[0]["wheels"][0]["observative_tangential_N"]
    for name in ("alpha.csv", "alpha.json", "alpha.png", "alpha.svg"):
        assert (tmp_path / "alpha" / name).stat().st_size > 100
    assert json.loads((tmp_path / "alpha" / "alpha.json").read_text())["study"] == "alpha"


@pytest.mark.parametrize("kind, values, parameter", [("radius", "0.12:0.2:2", "radius_m"),
                                                     ("com", "-0.05:0.05:2", "com_x_m")])
def test_radius_and_com_studies(tmp_path, kind, values, parameter):
    study = run_study_command(kind, URDF_DIR / "rover2d.urdf", values=values, out=tmp_path / kind, duration=6.0,
                              jobs=2)
    _check_contract(study, parameter)
    low, high = study["points"]
    if kind == "radius":  # a larger wheel under the same torque: less net force, less slip (Fig. 5)
        assert high["wheels"][0]["slip"] < low["wheels"][0]["slip"]
        assert high["wheels"][0]["observative_tangential_N"] < low["wheels"][0]["observative_tangential_N"]
    else:  # moving the COM forward loads the front wheel in both models
        for model in ("observative_normal_N", "predictive_normal_N"):
            assert high["wheels"][0][model] > low["wheels"][0][model]
        assert study["com_shift_equal_loads_m"] == pytest.approx(0.0, abs=0.02)


def test_soil_study_reports_a_failed_point_without_aborting(tmp_path):
    # kphi = 3e4 barely carries the rover at rest and not once it moves: that point fails, the others run.
    study = run_study_command("soil", URDF_DIR / "rover2d.urdf", field="kphi_N_m_n2", values="3e4:8.14e5:2",
                              alphas="1:1:1", out=tmp_path / "soil", duration=5.0, jobs=2)
    failed = [p for p in study["points"] if p.get("failed")]
    assert len(failed) == 1 and failed[0]["kphi_N_m_n2"] == 3e4
    assert "sank" in failed[0]["reason"] or "cannot carry" in failed[0]["reason"]
    assert len(study["points"]) == 2


def test_juno_configuration_b_is_more_even_and_pulls_more():
    study = juno_study((URDF_DIR / "juno.urdf").read_text(), (URDF_DIR / "juno_b.urdf").read_text(),
                       load_soil("dry-sand"))
    a, b = study["configurations"]
    assert a["normal_difference_N"] == pytest.approx(1571.6, abs=0.05)
    assert abs(b["normal_difference_N"]) == pytest.approx(812.3, abs=0.05)
    assert abs(b["normal_difference_N"]) < abs(a["normal_difference_N"])
    assert a["drawbar_pull_N"] == pytest.approx(290.0, abs=0.01)  # the calibration
    assert b["drawbar_pull_N"] > a["drawbar_pull_N"]
    assert b["input_power_W"] == pytest.approx(a["input_power_W"], rel=1e-9)  # the equal-power condition


def _tasks():
    text = (URDF_DIR / "rover2d.urdf").read_text()
    return alpha_tasks(text, load_soil("paper-table1"), [0.5, 1.0, 1.5], duration_s=4.0)


class _Interrupt(Exception):
    pass


def test_resume_after_an_interruption(tmp_path):
    tasks = _tasks()
    cache = Cache(tmp_path / "cache")
    calls = []

    def interrupted(task):
        if len(calls) == 2:
            raise _Interrupt
        calls.append(task["param"]["alpha"])
        return run_point(task)

    with pytest.raises(_Interrupt):
        execute(tasks, jobs=1, cache=cache, runner=interrupted)
    assert len(list((tmp_path / "cache").glob("*.json"))) == 2
    resumed = []

    def counting(task):
        resumed.append(task["param"]["alpha"])
        return run_point(task)

    results = execute(tasks, jobs=1, cache=cache, runner=counting)
    assert resumed == [1.5]  # only the unfinished point ran
    assert [r["alpha"] for r in results] == [0.5, 1.0, 1.5]
    again = execute(tasks, jobs=1, cache=cache, runner=counting)
    assert resumed == [1.5] and again == results  # a rerun with the same inputs reuses every point


@pytest.mark.parametrize("jobs", [1, 2])
def test_progress_moves_while_a_lockstep_batch_runs(monkeypatch, jobs):
    """A batch of points reports its members' progress as it runs (in this process, or from the pool's workers
    through their queue), not only when it ends; the count never goes back and ends at the number of points."""
    from rover_pin.studies import execution

    monkeypatch.setattr(execution, "PROGRESS_S", 0.0)  # (this process only; the pool's workers keep theirs)
    tasks = _tasks() * 2  # six points that batch together (the same rover, drive kind and duration)
    seen = []
    results = execute(tasks, jobs=jobs, progress=lambda done, total: seen.append((done, total)))
    assert all(total == len(tasks) for _, total in seen) and seen[-1][0] == len(tasks)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    if jobs == 1:  # one batch of six: the count moves before it ends
        assert any(0 < d < len(tasks) for d, _ in seen)
    assert [r["alpha"] for r in results] == [0.5, 1.0, 1.5] * 2


def test_dask_local_cluster_gives_the_same_numbers():
    distributed = pytest.importorskip("distributed")
    tasks = _tasks()[:2]
    local = execute(tasks, jobs=2)  # the same batches as the Dask run's (a lockstep batch and a single run agree
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = execute(tasks, jobs=2, scheduler=cluster.scheduler_address)  # to the tolerance, not bitwise)
        from rover_pin.studies import execution

        cut = []
        original = execution._batches
        execution._batches = lambda *args, **kwargs: cut.append(args[2]) or original(*args, **kwargs)
        try:  # without jobs, the batches are cut for the cluster's one thread, not for this machine's cores
            execute(tasks, scheduler=cluster.scheduler_address)
        finally:
            execution._batches = original
        assert cut == [1]
    for a, b in zip(local, remote):
        assert a["accel_m_s2"] == b["accel_m_s2"]
        assert [w["slip"] for w in a["wheels"]] == [w["slip"] for w in b["wheels"]]


def test_montecarlo_spread_beside_the_observative_indicator(tmp_path):
    ranges = tmp_path / "ranges.toml"
    ranges.write_text("[ranges]\nkphi_N_m_n2 = [6e5, 1.0e6]\nK_m = [0.015, 0.03]\n")
    study = run_study_command("montecarlo", URDF_DIR / "rover2d.urdf", samples=3, soil_ranges=ranges,
                              duration=5.0, out=tmp_path / "mc", jobs=2)
    summary = study["summary"]
    assert summary["samples"] == 3 and summary["failed"] == 0
    for wheel in summary["wheels"]:
        assert wheel["slip_std"] > 0  # the soil changes the predictive slip ...
        # ... while the observative reaction per unit acceleration is soil-independent
        assert wheel["observative_tangential_per_accel_std_kg"] < 1e-6 * abs(wheel["observative_tangential_per_accel_kg"])


def test_montecarlo_with_default_ranges_reports_its_statistics(cli, tmp_path):
    from rover_pin.studies.montecarlo import DEFAULT_RANGES

    result = cli("study", "montecarlo", "rover2d", "--samples", "6", "--duration", "4", "--jobs", "2", "--out",
                 tmp_path / "mc", "--json")
    assert result.status == 0, result.stderr
    study = json.loads(result.stdout)
    assert study["ranges"] == {k: list(v) for k, v in DEFAULT_RANGES.items()}
    good = [p for p in study["points"] if not p.get("failed")]
    for p in study["points"]:  # every field sampled inside its default range
        for field, (lo, hi) in DEFAULT_RANGES.items():
            assert lo <= p[field] <= hi
    summary = study["summary"]
    accel = np.array([p["accel_m_s2"] for p in good])
    assert summary["accel_mean_m_s2"] == pytest.approx(accel.mean(), rel=1e-12)
    assert summary["accel_std_m_s2"] == pytest.approx(accel.std(), rel=1e-12)
    for k, wheel in enumerate(summary["wheels"]):
        slip = np.array([p["wheels"][k]["slip"] for p in good])
        sinkage = np.array([p["wheels"][k]["sinkage_m"] for p in good])
        assert [wheel["slip_p5"], wheel["slip_p50"], wheel["slip_p95"]] == pytest.approx(
            list(np.percentile(slip, [5, 50, 95])), rel=1e-12)
        assert wheel["sinkage_p95_m"] == pytest.approx(np.percentile(sinkage, 95), rel=1e-12)
        assert wheel["slip_p5"] <= wheel["slip_p50"] <= wheel["slip_p95"]
    assert set(summary["rank_correlation_observative_tangential_vs_slip"]) == {"front_wheel_joint", "rear_wheel_joint"}
    clean = [p for p in good if not p["warnings"]]  # in range: the same statistics without the flagged samples
    assert summary["in_range"]["samples"] == len(clean)
    if clean:
        assert summary["in_range"]["accel_mean_m_s2"] == pytest.approx(np.mean([p["accel_m_s2"] for p in clean]),
                                                                      rel=1e-12)
        assert summary["in_range"]["wheels"][0]["slip_p50"] == pytest.approx(
            np.median([p["wheels"][0]["slip"] for p in clean]), rel=1e-12)
        assert set(summary["in_range"]["rank_correlation_observative_tangential_vs_slip"]) == {
            "front_wheel_joint", "rear_wheel_joint"}
    for suffix in ("png", "svg", "pdf", "csv", "json"):
        assert (tmp_path / "mc" / f"montecarlo.{suffix}").stat().st_size > 0
    table = cli("study", "montecarlo", "rover2d", "--samples", "6", "--duration", "4", "--out", tmp_path / "mc")
    assert "5 %" in table.stdout and "95 %" in table.stdout and "rank correlation" in table.stdout


def test_montecarlo_report_says_when_every_sample_is_flagged():
    """With every sample outside the model's range the printout says so instead of an in-range table."""
    from rover_pin.cli.study import _montecarlo_report
    from rover_pin.studies.montecarlo import montecarlo_summary

    def point(k):
        wheel = {"joint": "front", "slip": 0.1 * k, "sinkage_m": 0.01 * k, "predictive_tangential_N": 10.0 + k,
                 "observative_tangential_N": 5.0 + k, "observative_tangential_determinate": True}
        return {"sample": k, "accel_m_s2": 0.01 * (k + 1), "wheels": [wheel],
                "warnings": [{"code": "low-speed", "message": "slow"}]}

    study = {"points": [point(k) for k in range(4)]}
    summary = montecarlo_summary(study)
    assert summary["in_range"] == {"samples": 0}
    report = _montecarlo_report(summary, study["points"])
    assert "every sample carries a validity warning" in report and "without validity warnings\n" not in report
    study["points"][0]["warnings"] = []
    assert montecarlo_summary(study)["in_range"]["samples"] == 1


@pytest.mark.parametrize("args, fragment", [
    (["alpha", URDF_DIR / "rover2d.urdf", "--values", "2:0:5"], "empty or reversed"),
    (["alpha", URDF_DIR / "rover2d.urdf", "--values", "0:1:0"], "empty or reversed"),
    (["radius", URDF_DIR / "rover2d.urdf", "--values", "-0.1:0.2:3"], "radius_m = -0.1"),
    (["com", URDF_DIR / "rover2d.urdf", "--values", "0:2:3"], "leave the wheelbase"),
    (["alpha", URDF_DIR / "rover2d.urdf", "--values", "0:1:2", "--scheduler", "tcp://127.0.0.1:9"],
     "cannot reach the Dask scheduler"),
])
def test_study_bad_input(cli, tmp_path, args, fragment, monkeypatch):
    import rover_pin.studies.execution as execution

    monkeypatch.setattr(execution, "SCHEDULER_TIMEOUT_S", 1.0)  # a refused scheduler: 1 s is as good as 10
    result = cli("study", *args, "--out", tmp_path / "out", "--duration", "3")
    assert result.status == 2, (result.stdout, result.stderr)
    assert fragment in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_report_writes_a_self_contained_html(cli, tmp_path):
    from tests.conftest import ROOT, run_cli_subprocess

    data = ROOT / "tests" / "data" / "wang2016_kls1_smooth.csv"
    # from an empty folder, as a user runs it (the installed package's data only)
    result = run_cli_subprocess("report", "--out", tmp_path / "report", "--duration", "4", "--jobs", "2",
                                "--validate", str(data), "--validate-soil", "lunar-nominal", timeout=600)
    assert result.status == 0, result.stderr
    text = (tmp_path / "report" / "report.html").read_text()
    assert "<img" in text and "rover2d" in text
    for fragment in ("Torque split alpha", "rank correlation", "Juno", "Errata", "Assumptions",
                     "data:image/png;base64,", "Validation: lunar-nominal against testbed data", "Wang and Han 2016",
                     "drawbar_pull_N"):
        assert fragment in text
    bad = cli("report", "--out", tmp_path / "r2", "--validate", str(tmp_path / "none.csv"))
    assert bad.status == 2 and "file not found" in bad.stderr and not (tmp_path / "r2").exists()
    assert "src=\"http" not in text  # nothing loaded from the network
    # traceable: version, date, command line, and the digests of the rovers and soils it used
    import hashlib

    from rover_pin import __version__
    from rover_pin.shipped import shipped_urdf
    from rover_pin.terramechanics import load_soil
    from rover_pin.terramechanics.soil import soil_sha256

    assert f"<td>rover-pin</td><td>{__version__}</td>" in text and "date (UTC)" in text
    assert f"rover-pin report --out {tmp_path / 'report'} --duration 4" in text
    assert hashlib.sha256(shipped_urdf("rover2d").read_bytes()).hexdigest() in text
    for soil in ("paper-table1", "dry-sand", "lunar-nominal"):
        assert soil_sha256(load_soil(soil)) in text
    assert "paper-table1, kphi_N_m_n2 = 407000" in text and "soils.md" not in text  # the soil study's 0.5 kphi
    # each study's table has its parameter columns and its warnings
    soil_section = text.split("Soil parameters (Fig. 4)")[1].split("<h2>")[0]
    assert "<th>alpha [-]</th>" in soil_section and "<th>kphi [N/m^(n+2)]</th>" in soil_section
    assert "<th>warnings</th>" in soil_section and "failed:" not in soil_section


def test_moving_junos_payload_by_urdf_edit_reproduces_configuration_b():
    # An independent route to B: edit A's URDF (yourdfpy) instead of generating B from JunoParams.
    from rover_pin.juno import JunoParams
    from rover_pin.model import rover_from_urdf_bytes
    from rover_pin.observative import analyze
    from rover_pin.studies.params import with_payload_x

    params = JunoParams()
    edited = with_payload_x((URDF_DIR / "juno.urdf").read_text(), "payload", params.front_tip_x_m - 0.91)
    rover = rover_from_urdf_bytes(edited.encode())
    front, rear = analyze(rover).axles
    assert front.normal_N - rear.normal_N == pytest.approx(-812.3, abs=0.05)
    assert rover.total_mass_kg == pytest.approx(428.9, abs=1e-9)
