"""The fit that picks its model (``fit --model auto``), the fit's speed-ups, and the soil's own domain in the fit.

Independent references: the sinkage under a load by Brent on each state; the leave-one-slip-out folds and their
RMS built here from the data; synthetic data of known models, whose model the selection must recover.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import brentq

from rover_pin.terramechanics import LIBRARY, load_soil, wheel_forces
from rover_pin.terramechanics.fit import (CANDIDATES, EXPONENT_SUM, fit_auto, fit_soil, predict, predict_soils,
                                          sinkage_under_load)
from rover_pin.terramechanics.measurements import QUANTITIES, Measurements, read_measurements
from tests.conftest import ROOT

DATA = ROOT / "tests" / "data"
SHIPPED = ("wang2016_kls1_smooth", "wang2016_kls1_grousered", "hurrell2025_fjs1_rashid")


def test_the_sinkage_under_a_load_is_brents_root_of_each_state():
    rng = np.random.default_rng(3)
    for name in ("dry-sand", "lunar-nominal", "hit-lss1", "azimi-2013"):
        for model in ("bekker", "wong-reece"):
            soil = LIBRARY[name].with_values(slip_sinkage="ding", n1=0.3) if name != "azimi-2013" else LIBRARY[name]
            r, b, h = 0.085, 0.08, float(rng.choice([0.0, 0.01]))
            load, slip = rng.uniform(20.0, 150.0, 6), rng.uniform(-0.4, 0.9, 6)
            z, saturated = sinkage_under_load(soil, r, b, load, slip, model, h)
            for k in np.flatnonzero(~saturated):
                root = brentq(_excess, 0.0, r * (1 - 1e-9), args=(soil, r, b, slip[k], model, h, load[k]),
                              xtol=1e-15, rtol=1e-14)
                assert z[k] == pytest.approx(root, rel=1e-10, abs=1e-14)


def _excess(z, soil, r, b, slip, model, h, load):
    return float(wheel_forces(soil, r, b, z, slip, model=model, lug_height_m=h).normal_N) - load


def test_several_soils_in_one_batch_equal_each_soil_alone():
    data = read_measurements(DATA / "wang2016_kls1_grousered.csv")
    soils = [LIBRARY["lunar-nominal"].with_values(phi_deg=phi, K_m=k) for phi, k in ((30.0, 0.01), (38.0, 0.02))]
    together = predict_soils(soils, data, "wong-reece")
    for row, soil in enumerate(soils):
        alone = predict(soil, data, "wong-reece")
        for q in QUANTITIES:
            np.testing.assert_allclose(together[q][row], alone[q], rtol=1e-12)


def synthetic(soil, model, seed: int, noise: float = 0.01) -> Measurements:
    """The model's steady states at 2 loads x 6 slips (r 0.12 m, b 0.1 m), plus Gaussian noise of ``noise`` times
    each quantity's spread."""
    loads, slips = np.repeat([50.0, 110.0], 6), np.tile(np.linspace(0.05, 0.7, 6), 2)
    n = loads.size
    empty = {q: np.full(n, np.nan) for q in QUANTITIES}
    points = Measurements("", f"synthetic-{model}-{soil.slip_sinkage}-{seed}", np.full(n, 0.12), np.full(n, 0.1),
                          loads, slips, empty, np.arange(n) + 2)
    clean = predict(soil, points, model)
    rng = np.random.default_rng(seed)
    measured = {q: clean[q] + noise * np.std(clean[q], ddof=1) * rng.standard_normal(n) for q in QUANTITIES}
    return Measurements("", points.digest, points.radius_m, points.width_m, loads, slips, measured, points.lines)


TRUE_SOIL = LIBRARY["lunar-nominal"].with_values(name="truth", c_Pa=400.0, phi_deg=33.0, K_m=0.012, n=1.0,
                                                 kphi_N_m_n2=1.2e6, c1=0.42, c2=0.3)


@pytest.mark.parametrize("model, slip_sinkage", CANDIDATES)
def test_auto_recovers_the_model_that_made_the_data(model, slip_sinkage):
    truth = TRUE_SOIL.with_values(slip_sinkage=slip_sinkage, n1=0.6 if slip_sinkage == "ding" else 0.0)
    data = synthetic(truth, model, seed=CANDIDATES.index((model, slip_sinkage)))
    candidates, chosen, how = fit_auto(data, truth.with_values(slip_sinkage="none", n1=0.0), starts=1)
    picked = candidates[chosen]
    assert (picked.model, picked.slip_sinkage) == (model, slip_sinkage), (how, [
        (c.model, c.slip_sinkage, c.cv_score) for c in candidates])
    assert all(c.result is not None for c in candidates)


def test_the_cross_validation_folds_are_leave_one_slip_out():
    """The folds and the CV RMS rebuilt here: for each distinct slip, fit on the others from the whole fit's soil
    (one start, the whole dataset's spreads), predict the held slip, and take the RMS of the errors."""
    data = read_measurements(DATA / "wang2016_kls1_smooth.csv")
    candidates, _, _ = fit_auto(data, load_soil("lunar-nominal"), starts=2, candidates=(("bekker", "none"),))
    candidate = candidates[0]
    spreads = {q: data.spread(q) for q in QUANTITIES}
    errors = {q: [] for q in QUANTITIES}
    slips = sorted(set(float(i) for i in data.slip))
    for slip in slips:
        held = np.isclose(data.slip, slip, rtol=0, atol=1e-12)
        fold = fit_soil(data.subset(~held), candidate.result.soil, free=list(candidate.free), model="bekker",
                        starts=1, spreads=spreads, max_evaluations=100)
        predicted = predict(fold.soil, data.subset(held), "bekker")
        for q in QUANTITIES:
            errors[q] += list(predicted[q] - data.measured[q][held])
    assert candidate.folds == len(slips) == 5
    for q in QUANTITIES:
        assert candidate.cv_rms[q] == pytest.approx(float(np.sqrt(np.mean(np.square(errors[q])))), rel=1e-9)
    scaled = np.concatenate([np.array(errors[q]) / spreads[q] for q in QUANTITIES])
    assert candidate.cv_score == pytest.approx(float(np.sqrt(np.mean(scaled**2))), rel=1e-9)


@pytest.mark.parametrize("name", [n for n in SHIPPED if n != "wang2016_kls1_grousered"])  # (the CLI test below)
def test_no_fit_on_the_shipped_data_ends_in_an_error(name):
    data = read_measurements(DATA / f"{name}.csv")
    candidates, chosen, _ = fit_auto(data, load_soil("hit-lss1"), starts=1)
    assert chosen is not None
    for c in candidates:
        assert c.result is not None, c.reason
        soil = c.result.soil
        if soil.slip_sinkage == "ding":
            assert EXPONENT_SUM[0] <= soil.n + soil.n1 <= EXPONENT_SUM[1]
        if c.cv_score is None:  # only where a fold has no more values than parameters
            assert "no more measured values than parameters" in c.reason


def test_a_fit_pressed_against_the_exponent_bound_stays_in_the_soils_domain():
    """Data of a soil whose exponent at full slip is near 3: the optimiser wants beyond n + n1 = 3, where the soil
    refuses to exist; the fit ends on the edge and says so."""
    truth = TRUE_SOIL.with_values(n=1.9, n1=1.1, slip_sinkage="ding", kphi_N_m_n2=5e7)
    data = synthetic(truth, "bekker", seed=5, noise=0.05)
    start = truth.with_values(n=2.3, n1=0.69)
    result = fit_soil(data, start, free=["c", "phi", "K", "n", "kphi", "n1"], model="bekker", starts=3)
    assert result.soil.n + result.soil.n1 <= 3.0 + 1e-12
    edge = [p for p in result.parameters if "n + n1" in p.reason]
    if result.soil.n + result.soil.n1 > 3.0 - 1e-9:
        assert edge and not edge[0].identifiable


def test_the_cli_fits_the_grousered_data_with_the_lug_model_and_lists_its_candidates(cli, tmp_path):
    done = cli("fit", str(DATA / "wang2016_kls1_grousered.csv"), "--json", "--out", str(tmp_path / "soil.toml"),
               "--starts", "2")
    assert done.status == 0, done.stderr
    payload = json.loads(done.stdout)
    assert payload["selection"]["mode"] == "auto"
    assert [(c["model"], c["slip_sinkage"]) for c in payload["candidates"]] == list(CANDIDATES)
    assert sum(c["selected"] for c in payload["candidates"]) == 1
    picked = next(c for c in payload["candidates"] if c["selected"])
    assert (picked["model"], picked["slip_sinkage"]) == (payload["model"], payload["soil"]["slip_sinkage"])
    assert all(p["lug_height_m"] == 0.010 and p["lugs_in_contact"] > 0 for p in payload["points"])
    assert load_soil(tmp_path / "soil.toml").stress_model == payload["model"]
    assert payload["verdict"] == "poor" and any("sinkage RMS" in r for r in payload["reasons"])
    table = cli("fit", str(DATA / "wang2016_kls1_smooth.csv"), "--starts", "1", "--slip-sinkage", "none")
    assert "candidate models" in table.stdout and "CV score" in table.stdout
    assert table.stdout.startswith("fit verdict: poor (")
    # the count it states: every measured value (DP, sinkage, torque per point) less the free parameters
    import re

    smooth = read_measurements(DATA / "wang2016_kls1_smooth.csv")
    counted = re.search(r"\((\d+) points: (\d+) measured values for (\d+) free parameters, (\d+) residual",
                        table.stdout)
    points, values, free, residual = map(int, counted.groups())
    measured = sum(int(np.isfinite(values).sum()) for values in smooth.measured.values())
    assert (points, values, residual) == (len(smooth), measured, measured - free)
    assert "grousers from the data" not in table.stdout  # smooth wheels: no lug line
    from rover_pin.cli.fit import _lug_line

    assert _lug_line(read_measurements(DATA / "wang2016_kls1_grousered.csv")) == [
        "grousers from the data (the model's lugs): 10 mm high, 16 lugs"]


def test_the_verdict_weighs_the_errors_against_the_measured_spread():
    from rover_pin.terramechanics.fit import VERDICT_RATIOS, verdict

    clean = synthetic(TRUE_SOIL, "bekker", seed=9, noise=0.02)
    good = fit_soil(clean, TRUE_SOIL.with_values(phi_deg=28.0, K_m=0.02), free=["c", "phi", "K", "n", "kphi"],
                    starts=2)
    assert verdict(good) == ("good", [])
    poor_data = read_measurements(DATA / "wang2016_kls1_grousered.csv")
    poor = fit_soil(poor_data, load_soil("lunar-nominal"), model="bekker", starts=2)
    level, reasons = verdict(poor)
    ratio = poor.rms["sinkage_m"] / poor_data.spread("sinkage_m")  # the ratio the verdict reads, computed here
    assert ratio > VERDICT_RATIOS[1] and level == "poor"
    assert any(r.startswith("sinkage RMS") and f"{ratio:.2f}" in r for r in reasons)


def test_a_candidate_the_start_soil_refuses_is_a_failed_row_not_an_error():
    """Reece's pressure form holds b^n, which Ding's slip-dependent exponent would change: the soil refuses it, and
    auto reports those rows and picks among the others."""
    data = read_measurements(DATA / "hurrell2025_fjs1_rashid.csv")
    candidates, chosen, _ = fit_auto(data, load_soil("azimi-2013"), starts=1,
                                     candidates=(("bekker", "none"), ("bekker", "ding"), ("wong-reece", "ding")))
    failed = [(c.model, c.slip_sinkage) for c in candidates if c.result is None]
    assert failed == [("bekker", "ding"), ("wong-reece", "ding")]
    assert all("pressure_form" in c.reason for c in candidates if c.result is None)
    assert chosen is not None and candidates[chosen].result is not None
