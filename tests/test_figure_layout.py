"""Figures without overlaps (rover_pin.viz.style.layout_collisions), captions that describe what is drawn, 3-D run
panels, and Monte Carlo samples outside the model's range drawn apart.

Every figure the suite saves is checked (tests/conftest.py fails the run on a collision); the tests here check the
checker itself on figures built to collide, and render the kinds the other tests do not.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from rover_pin.viz.style import RC, layout_collisions, legend_and_caption_below, place_legend, pyplot
from tests.conftest import URDF_DIR, figure_reports


def _figure():
    plt = pyplot()
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=(5, 3.5))
        x = np.linspace(0.0, 1.0, 50)
        ax.plot(x, 1.0 - x, label="falling")
        ax.plot(x, x, label="rising")
    return fig, ax


def test_the_checker_sees_a_legend_over_data_and_a_caption_over_a_legend():
    fig, ax = _figure()
    ax.legend(loc="center")  # the two lines cross under it
    assert any("covers data" in c for c in layout_collisions(fig))
    fig, ax = _figure()
    fig.legend(loc="lower center", bbox_to_anchor=(0.5, 0.0))
    fig.text(0.5, 0.01, "a caption on the legend", ha="center", va="bottom")
    found = layout_collisions(fig)
    assert any("overlaps the caption" in c for c in found) and any("overlaps the axes" in c for c in found)
    fig, ax = _figure()
    fig.text(0.5, 0.5, "a caption over the axes", ha="center")
    assert any("caption 'a caption over the axes' overlaps the axes" in c for c in layout_collisions(fig))


def test_the_checker_sees_coinciding_curves_that_look_alike():
    plt = pyplot()
    fig, ax = plt.subplots()
    x = np.linspace(0.0, 1.0, 20)
    ax.plot(x, x, "C0", label="drive")
    ax.plot(x, x + 1e-6, "C0--", label="soil")  # dashed over solid of the same colour: one line to the eye
    assert any("coincide" in c for c in layout_collisions(fig))
    ax.lines[1].set_color("C1")
    assert not any("coincide" in c for c in layout_collisions(fig))
    ax.lines[1].set_color("C0")
    ax.lines[1].set_marker("x")
    assert not any("coincide" in c for c in layout_collisions(fig))
    plt.close(fig)


def test_the_placements_leave_the_data_and_the_caption_clear():
    fig, ax = _figure()
    fig.tight_layout()
    place_legend(ax)
    assert layout_collisions(fig) == []
    fig, ax = _figure()
    handles, labels = ax.get_legend_handles_labels()
    legend_and_caption_below(fig, handles * 3, [f"{label} {k}" for k in range(3) for label in labels],
                             "A long caption that must wrap at the figure's width in the PNG, whatever the canvas "
                             "said at 100 dpi: " + "words " * 40)
    assert layout_collisions(fig) == []


def test_a_studys_caption_names_only_the_styles_it_draws():
    from rover_pin.studies.figures import caption

    one = caption(1)
    assert "solid" in one and "dashed" in one and "dash-dot" not in one and "marker" not in one
    three = caption(3)
    assert "solid, dash-dot, dotted for the 3 groups" in three and "a marker per group" in three
    assert "Wong-Reece" in caption(2, "wong-reece")


@pytest.fixture(scope="module")
def spatial_run():
    from rover_pin.model import load_rover
    from rover_pin.predictive.drive import SpeedDrive
    from rover_pin.predictive.dynamics3d import PredictiveModel3D
    from rover_pin.predictive.simulate import run_simulation, summarize
    from rover_pin.terrain import Plane
    from rover_pin.terramechanics import load_soil

    model = PredictiveModel3D(load_rover(URDF_DIR / "juno.urdf", spatial=True), Plane(10.0), load_soil("dry-sand"),
                              SpeedDrive(0.5), yaw_deg=90.0)
    run = run_simulation(model, 3.0)
    return run, summarize(run, model)


def test_a_3d_run_figure_adds_lateral_slip_angle_drift_and_yaw_panels(spatial_run, tmp_path):
    from rover_pin.predictive.summary import heading_deg
    from rover_pin.viz.run_figure import plot_run

    run, summary = spatial_run
    before = len(figure_reports())
    plot_run(run, tmp_path / "run.png", summary)
    report = figure_reports()[before:]
    assert [r["collisions"] for r in report] == [[]]
    # the drift panel draws the COM's displacement along the initial left, which the summary reports at the end
    left0 = np.asarray(run.summary_inputs["left0_in_world"])
    assert float((run.com_in_world_m[-1] - run.com_in_world_m[0]) @ left0) == pytest.approx(
        summary["lateral_drift_m"], rel=1e-12)
    assert float(heading_deg(run)[-1] - heading_deg(run)[0]) == pytest.approx(summary["yaw_change_deg"], rel=1e-12)


def test_every_study_kind_draws_a_clean_figure(cli, tmp_path):
    """The figure kinds no other test draws: the radius and soil studies (the alpha one's layout)."""
    before = len(figure_reports())
    for kind, extra in (("radius", ["--values", "0.1:0.2:2"]), ("soil", ["--values", "4e5:8e5:2", "--alphas", "0:1:2"])):
        done = cli("study", kind, str(URDF_DIR / "rover2d.urdf"), *extra, "--duration", "2", "--jobs", "1",
                   "--out", str(tmp_path / kind), "--json")
        assert done.status == 0, done.stderr
        assert json.loads(done.stdout)["points"]
    drawn = figure_reports()[before:]
    assert {r["figure"].rsplit("/", 1)[-1] for r in drawn} >= {"radius.png", "soil.png"}
    assert all(r["collisions"] == [] for r in drawn), drawn


def test_monte_carlo_draws_the_flagged_samples_apart(tmp_path):
    from rover_pin.studies.montecarlo import montecarlo_axes, montecarlo_figure

    def point(k, warned):
        wheels = [{"joint": j, "slip": 0.1 + 0.01 * k + 0.05 * w, "sinkage_m": 0.02 + 0.001 * k,
                   "observative_tangential_N": 5.0 + k} for w, j in enumerate(("front_wheel_joint", "rear_wheel_joint"))]
        return {"accel_m_s2": 0.1 * k, "wheels": wheels,
                "warnings": [{"code": "low-speed", "message": "slow"}] if warned else []}

    study = {"rover": "rover2d", "points": [point(k, k % 3 == 0) for k in range(12)], "summary": {"failed": 0}}
    before = len(figure_reports())
    montecarlo_figure(study, [tmp_path / "mc.png"])
    (report,) = figure_reports()[before:]
    assert report["collisions"] == []
    fig = montecarlo_axes(study)
    labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert "flagged (outside the model's range)" in labels and any(label.endswith(", flagged") for label in labels)
    assert "4 flagged" in fig._suptitle.get_text()
    # the 4 flagged samples are in the scatter as open markers, the 8 others filled
    scatter = fig.axes[3]
    open_markers = [line for line in scatter.lines if line.get_markerfacecolor() == "none"]
    assert sum(len(line.get_xdata()) for line in open_markers) == 2 * 4  # two wheels (apart: their slips differ)
    pyplot().close(fig)
