"""``rover-pin report``: run the paper's studies and write one self-contained HTML report (figures inlined)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from .io import atomic_write_text

ERRATA = [
    "Eq. (A.19) has m_b g b_2 where Eq. (25) has m_b g b_1; b_1 is right (only then do the normal reactions "
    "balance the weight).",
    "Eqs. (24)-(25), (A.18)-(A.19): the gravity terms carry the paper's sign (lambda_v < 0 supports), but the "
    "inertial terms carry the sign that loads the front wheel under forward acceleration; forward acceleration "
    "unloads it. Magnitudes agree.",
    "Eq. (A.7) states phi_dot = x_dot / r, but the virtual work (A.10) implies phi_dot = -x_dot / r - psi_dot; "
    "(A.20)'s negative T_1 follows (A.10).",
    "Eqs. (22)-(23) hold on flat ground with equal wheels only; on a slope M a becomes M (a + g sin theta).",
    "f_o = [0, +M g, ...] (A.6) implies a y axis pointing down, while Fig. 2 draws y up.",
    "Eq. (9): -c_z z_dot with z_dot the upward velocity of the wheel centre is +c_z dz/dt with dz/dt the sinkage "
    "rate; the paper gives no c_z (rover-pin: near-critical damping of each wheel's vertical mode at rest).",
]

ASSUMPTIONS = [
    "rover2d: body 24 kg, I_b = 1.0 kg m^2; wheels 3 kg, r = 0.15 m, b = 0.10 m, I_w = m r^2 / 2; b_1 = b_2 = 0.30 m; "
    "body COM 0.10 m above the axles (the paper gives no dimensions).",
    "Juno: wheelbase 0.834 m and COM positions derived from the paper's normal-force differences (1571.6 N, "
    "-812.3 N: B is rear-heavy, else the wheelbase would exceed the rover's length); wheel r = 0.25 m, b = 0.20 m, "
    "15 kg; track 1.40 m; payload A at the front tip (+0.69 m), B 0.91 m behind it (assumed).",
    "c_z: near-critical damping (zeta = 1) of each wheel's vertical soil mode at rest.",
    "Near rest (below about 0.1 m/s with v_eps = 0.02 m/s) the rolling-wheel model is blended smoothly to the "
    "symmetric static contact without shear; the compaction resistance opposes the actual travel.",
    "Juno drawbar pull: steady state at 0.5 rad/s with the static loads; equal input power for A and B (the paper "
    "kept runs with equal motor currents), with A's torque calibrated to the measured 290 N on dry sand (LLL), the "
    "library's loose sand (the test soil is not characterised in the paper).",
]


def _image(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}" style="max-width:100%">'


def _table(headers, rows) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _study_rows(study, parameter):
    rows = []
    for p in study["points"]:
        if p.get("failed"):
            rows.append([p.get(parameter), "failed: " + p.get("reason", ""), "", "", "", ""])
            continue
        for w in p["wheels"]:
            rows.append([f"{p[parameter]:.4g}", w["joint"], f"{w['observative_tangential_N']:.2f}",
                         f"{w['predictive_tangential_N']:.2f}", f"{w['predictive_normal_N']:.1f}", f"{w['slip']:.4f}"])
    return rows


def _validation_section(out: Path, data_path, soil_name) -> str:
    """The soil against testbed data: the figure and the errors per quantity (model - measured)."""
    from .terramechanics import load_soil
    from .terramechanics.fit import validation_payload
    from .terramechanics.measurements import read_measurements
    from .viz.fit_figure import plot_fit

    data, soil = read_measurements(data_path), load_soil(soil_name)
    payload = validation_payload(soil, data)
    plot_fit(out / "validation.png", soil, data, "bekker", title=f"{soil.name} against {len(data)} points")
    rows = [[q, s["count"], f"{s['rms']:.4g}", f"{s['bias']:+.4g}", f"{s['max_abs']:.4g}"]
            for q, s in payload["errors"].items() if s]
    source = "; ".join(data.notes) or "no source given in the file"
    return (f"<h2>Validation: {html.escape(soil.name)} against testbed data</h2>"
            f"<p>{html.escape(data.path)} (SHA-256 {data.digest[:16]}&hellip;): {html.escape(source)}</p>"
            + _image(out / "validation.png")
            + _table(["quantity", "points", "RMS error", "bias (model - measured)", "largest error"], rows)
            + "".join(f"<p>warning: {html.escape(w)}</p>" for w in payload["warnings"]))


def write_report(out_dir, jobs=None, scheduler=None, progress=None, duration=None, validate=None,
                 validate_soil="paper-table1") -> Path:
    """Run alpha, radius, com, soil and juno; write OUT/report.html (and each study's files beside it).

    ``validate``: a testbed measurement CSV (:mod:`rover_pin.terramechanics.measurements`); the report then holds a
    section comparing ``validate_soil`` (a name or TOML, e.g. from ``rover-pin fit``) with it.
    """
    from .studies.command import run_study_command

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from .shipped import shipped_urdf

    urdf = shipped_urdf("rover2d")
    common = dict(jobs=jobs, scheduler=scheduler, duration=duration)
    studies = {
        "alpha": run_study_command("alpha", urdf, out=out / "alpha", progress=progress, **common),
        "radius": run_study_command("radius", urdf, out=out / "radius", progress=progress, **common),
        "com": run_study_command("com", urdf, values="-0.08:0.08:5", out=out / "com", progress=progress, **common),
        "soil": run_study_command("soil", urdf, alphas="0:2:5", out=out / "soil", progress=progress, **common),
        "juno": run_study_command("juno", out=out / "juno"),
    }
    parameters = {"alpha": "alpha", "radius": "radius_m", "com": "com_x_m", "soil": "alpha"}
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>rover-pin report</title><style>"
             "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #bbb;padding:3px 8px}"
             "th{background:#eee}</style></head><body>",
             "<h1>rover-pin: observative versus predictive</h1>",
             "<p>Observative reactions (no slip, no penetration; no soil parameters) against predictive forward "
             "dynamics with Bekker terramechanics, for the studies of the reference paper. Observative dashed, "
             "predictive solid, one colour per wheel.</p>"]
    titles = {"alpha": "Torque split alpha (Fig. 3)", "radius": "Wheel radius (Fig. 5)",
              "com": "COM position (Fig. 7)", "soil": "Soil parameters (Fig. 4): kphi x 0.5, 1, 2"}
    for name, title in titles.items():
        study = studies[name]
        parts.append(f"<h2>{html.escape(title)}</h2>")
        parts.append(_image(out / name / f"{name}.png"))
        if "rank_correlation_observative_tangential_vs_slip" in study:
            notes = study.get("rank_correlation_notes", {})
            rows = [[j, f"{r:+.3f}" if r is not None else f"none: {notes.get(j, 'not determined')}"]
                    for j, r in study["rank_correlation_observative_tangential_vs_slip"].items()]
            parts.append("<p>Trend agreement: Spearman rank correlation between the observative tangential "
                         "reaction and the predictive slip, per wheel.</p>" + _table(["wheel", "rank correlation"], rows))
        if name == "com" and study.get("com_shift_equal_loads_m") is not None:
            parts.append(f"<p>Observative COM shift that equalises the normal loads: "
                         f"{study['com_shift_equal_loads_m']:+.4f} m (chassis COM, &gt; 0 forward).</p>")
        parts.append(_table([parameters[name], "wheel", "observative tangential [N]", "predictive Ft - Rc [N]",
                             "predictive Fn [N]", "slip"], _study_rows(study, parameters[name])))
    juno = studies["juno"]
    parts.append("<h2>Juno, configurations A and B (Section 5)</h2>")
    parts.append(_image(out / "juno" / "juno.png"))
    parts.append(f"<p>Soil {html.escape(juno['soil'])}, {html.escape(juno['condition'])} at "
                 f"{juno['wheel_speed_rad_s']} rad/s; {html.escape(juno['calibration'])}.</p>")
    parts.append(_table(["configuration", "front - rear normal force [N] (observative)", "predictive drawbar pull [N]",
                         "measured drawbar pull [N] (paper)", "slip"],
                        [[c["name"], f"{c['normal_difference_N']:.1f}", f"{c['drawbar_pull_N']:.1f}",
                          f"{c['measured_drawbar_pull_N']:.0f}", f"{c['slip']:.4f}"] for c in juno["configurations"]]))
    if validate is not None:
        parts.append(_validation_section(out, validate, validate_soil))
    parts.append("<h2>Errata found in the paper's equations</h2><ol>"
                 + "".join(f"<li>{html.escape(e)}</li>" for e in ERRATA) + "</ol>")
    parts.append("<h2>Assumptions</h2><ul>" + "".join(f"<li>{html.escape(a)}</li>" for a in ASSUMPTIONS) + "</ul>")
    parts.append("</body></html>")
    path = out / "report.html"
    atomic_write_text(path, "\n".join(parts))
    return path
