"""The cross-slope traverse study: the 3-D predictive drift of a rover traversing slopes of increasing steepness,
beside the 3-D observative indicators at the same motion.

Per cross-slope (the rover heading 90 deg: its left side downhill, see :mod:`rover_pin.terrain`), a speed-controlled
3-D run gives the drift per metre travelled in the summary window (> 0 downhill), the heading error (the yaw change
over the run, > 0 counter-clockwise from above), and each wheel's mean slip, slip angle and sinkage. The observative
model at the window's mean motion gives the normal loads, the **downhill load share** (the downhill wheels' share of
the total normal load) and the **required lateral friction ratio** |sum of lateral reactions| / sum of normal ones.

Rank correlations (Spearman) of each indicator with the drift follow the planar studies' honesty rules: None with a
reason when fewer than 3 points succeeded or a series is constant. Over a one-parameter sweep both sides grow with
the slope, so a correlation of 1 says only that they are monotone together; the study says so in its notes.
"""

from __future__ import annotations

import math

import numpy as np

INDICATORS = ("downhill_load_share", "lateral_friction_ratio")


def traverse_point(urdf_text: str, soil, cross_slope_deg: float, speed_control_rad_s: float, duration_s: float,
                   source: str = "<urdf>", rover_options=None) -> dict:
    """One cross-slope: the 3-D run's drift, heading error and wheels, and the observative indicators."""
    from ..errors import RoverPinError
    from ..model import rover_from_urdf_bytes
    from ..predictive.drive import SpeedDrive
    from ..predictive.dynamics3d import PredictiveModel3D
    from ..predictive.simulate import run_simulation, summarize
    from ..terrain import Plane

    point = {"cross_slope_deg": float(cross_slope_deg)}
    try:
        rover = rover_from_urdf_bytes(urdf_text.encode("utf-8"), source=source, spatial=True, **(rover_options or {}))
        model = PredictiveModel3D(rover, Plane(cross_slope_deg), soil, SpeedDrive(speed_control_rad_s), yaw_deg=90.0)
        run = run_simulation(model, duration_s)
        summary = summarize(run, model)
    except RoverPinError as e:
        return {**point, "failed": True, "reason": str(e)}
    if run.partial or not summary.get("wheels"):
        return {**point, "failed": True, "reason": run.failure or "no samples"}
    observative = {o["joint"]: o for o in summary.get("observative", [])}
    downhill = {w.joint for w in rover.wheels if w.y_in_chassis_m > 0}  # heading 90: the left side is downhill
    normals = {j: o["normal_N"] for j, o in observative.items()}
    total = sum(normals.values())
    point.update({
        "failed": False, "drift_per_m": summary["drift_per_m"], "lateral_drift_m": summary["lateral_drift_m"],
        "travel_m": summary["travel_m"], "heading_error_deg": summary["yaw_change_deg"],
        "speed_mean_m_s": summary["speed_mean_m_s"], "warnings": summary["warnings"],
        "downhill_load_share": sum(normals[j] for j in downhill) / total if total > 0 else None,
        "lateral_friction_ratio": (abs(summary.get("observative_lateral_sum_N", math.nan)) / total
                                   if total > 0 else None),
        "wheels": [{"joint": w["joint"], "slip": w["slip_mean"], "slip_angle_deg": w["slip_angle_mean_deg"],
                    "sinkage_m": w["sinkage_mean_m"], "predictive_normal_N": w["normal_mean_N"],
                    "predictive_lateral_N": w["lateral_mean_N"],
                    "observative_normal_N": observative.get(w["joint"], {}).get("normal_N"),
                    "observative_lateral_N": observative.get(w["joint"], {}).get("lateral_N")}
                   for w in summary["wheels"]]})
    return point


def traverse_study(urdf_text: str, soil, cross_slopes_deg, speed_control_rad_s: float = 0.5,
                   duration_s: float = 8.0, rover_name: str = "", progress=None, source: str = "<urdf>",
                   rover_options=None) -> dict:
    """The study's JSON contract: {"kind", "rover", "soil", "points", "rank_correlations", "rank_correlation_notes"}."""
    points = []
    for k, slope in enumerate(cross_slopes_deg):
        points.append(traverse_point(urdf_text, soil, float(slope), speed_control_rad_s, duration_s, source,
                                     rover_options))
        if progress is not None:
            progress(k + 1, len(cross_slopes_deg))
    values, notes = rank_correlations(points)
    return {"kind": "traverse", "rover": rover_name, "soil": soil.name, "heading_deg": 90.0,
            "speed_control_rad_s": speed_control_rad_s, "duration_s": duration_s, "points": points,
            "rank_correlations": values, "rank_correlation_notes": notes}


def rank_correlations(points) -> tuple[dict, dict]:
    """Spearman rho of each observative indicator against the predictive drift per metre, or None with a reason."""
    from scipy.stats import spearmanr

    good = [p for p in points if not p.get("failed") and p.get("drift_per_m") is not None]
    values, notes = {}, {}
    drift = np.array([p["drift_per_m"] for p in good], dtype=float)
    for name in INDICATORS:
        series = np.array([p[name] if p[name] is not None else np.nan for p in good], dtype=float)
        if len(good) < 3:
            values[name], notes[name] = None, f"only {len(good)} points succeeded; a rank correlation needs 3"
        elif not np.all(np.isfinite(series)):
            values[name], notes[name] = None, "the indicator is undefined at some points (no normal load)"
        elif np.ptp(series) <= 1e-9 * max(np.abs(series).max(), 1e-300):
            values[name], notes[name] = None, f"the indicator is constant over the study ({series.mean():.3g})"
        elif np.ptp(drift) <= 1e-9 * max(np.abs(drift).max(), 1e-300):
            values[name], notes[name] = None, "the predictive drift is constant over the study"
        else:
            values[name] = float(spearmanr(series, drift).statistic)
            notes[name] = ("one-parameter sweep: both grow with the cross-slope, so rho = 1 says only that they rise "
                           "together, not how well the indicator predicts the drift across rovers or soils")
    return values, notes


def traverse_figure(study: dict, paths) -> None:
    """Drift per metre and heading error against the cross-slope, and the observative indicators beside them."""
    from ..viz.style import RC, place_legend, pyplot, save_figure

    plt = pyplot()
    good = [p for p in study["points"] if not p.get("failed")]
    slope = [p["cross_slope_deg"] for p in good]
    with plt.rc_context(RC):
        fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
        left.plot(slope, [100 * p["drift_per_m"] for p in good], "o-C0", label="drift (predictive)")
        left.set_xlabel(r"cross-slope $\psi$ [deg]")
        left.set_ylabel("downhill drift [cm per m travelled]")
        twin = left.twinx()
        twin.plot(slope, [p["heading_error_deg"] for p in good], "s--C3", label="heading error (predictive)")
        twin.set_ylabel(r"heading error $\Delta\psi_{yaw}$ [deg]")
        lines = left.get_lines() + twin.get_lines()
        right.plot(slope, [p["downhill_load_share"] for p in good], "o-C2", label="downhill load share")
        right.plot(slope, [p["lateral_friction_ratio"] for p in good], "^-C1", label=r"lateral friction ratio $|F_y|/F_n$")
        right.set_xlabel(r"cross-slope $\psi$ [deg]")
        right.set_ylabel("observative indicator [-]")
        for ax in (left, right):
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"{study['rover']} traversing cross-slopes on {study['soil']} (3-D)")
        fig.tight_layout()
        place_legend(left, lines, [line.get_label() for line in lines], twins=[twin])
        place_legend(right)
        fig.tight_layout()
    save_figure(fig, paths)
