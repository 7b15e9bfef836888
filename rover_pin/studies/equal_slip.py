"""Fig. 7 as the paper draws it: wheels coupled to one slip, and the sum of their net tangential forces against
the load distribution (``study com --condition equal-slip``).

For each chassis COM shift the observative statics at rest give each wheel's normal load W_k: the constraint
reactions, with no soil parameters. Each wheel then runs at the common slip i on the soil. Its sinkage solves
F_n(z, i) = W_k (:func:`rover_pin.terramechanics.static_sinkage`), and its drawbar pull is DP_k = F_t - R_c there.
The study sums DP_k over the wheels. The sum peaks at the best load distribution for that slip. At low slip the
model's DP is convex in the load (a deeper sinkage lengthens the shear path), so the peak can sit away from equal
loads; that is a finding about the model, not a failure.

Each point (one per shift and slip) keeps the study contract: per wheel ``slip`` is the common slip,
``predictive_normal_N`` the static load used, and ``predictive_tangential_N`` that wheel's DP. ``accel_m_s2`` is
sum(DP) / M, the acceleration that pull would give the rover on flat ground, and the observative reactions are
solved at it.
"""

from __future__ import annotations

from ..errors import RoverPinError
from ..model import axles, rover_from_urdf_bytes
from .paper import check_com_inside
from .params import with_chassis_com_shift

RESULT_FIELDS = ("drawbar_pull_sum_N", "front_load_share")
"""The points' result fields beside the study contract's."""


def equal_slip_point(urdf: str, soil, shift_m: float, slips, model: str = "bekker", rover_options=None) -> list[dict]:
    """The points of one COM shift, one per slip (module docstring); ``rover_options`` are
    :func:`rover_pin.model.rover_from_urdf_bytes`'s (the study's --hold, --differential, ...)."""
    from ..observative import ObservativeProblem
    from ..terramechanics import static_sinkage, wheel_forces

    text = with_chassis_com_shift(urdf, shift_m)
    rover = rover_from_urdf_bytes(text.encode("utf-8"), source="study URDF", **(rover_options or {}))
    problem = ObservativeProblem(rover)
    loads = [w.normal_N for w in problem.solve(accel_m_s2=0.0).wheels]
    front = axles(rover)[0]
    share = sum(loads[k] for k in front) / sum(loads)
    points = []
    for slip in slips:
        point = {"com_x_m": float(shift_m), "slip": float(slip)}
        try:
            dp, sinkages = [], []
            for wheel, load in zip(rover.wheels, loads):
                if load <= 0:
                    raise RoverPinError(f"wheel {wheel.joint} carries no load ({load:.1f} N) at this COM shift")
                z = static_sinkage(soil, wheel.radius_m, wheel.width_m, load, float(slip), model)
                forces = wheel_forces(soil, wheel.radius_m, wheel.width_m, z, float(slip), model=model)
                dp.append(float(forces.drawbar_pull_N))
                sinkages.append(z)
            accel = sum(dp) / rover.total_mass_kg
            observative = problem.solve(accel_m_s2=accel).wheels
        except RoverPinError as e:
            point.update({"failed": True, "reason": str(e)})
            points.append(point)
            continue
        point.update({"accel_m_s2": accel, "drawbar_pull_sum_N": sum(dp), "front_load_share": share, "warnings": [],
                      "wheels": [{"joint": w.joint, "observative_tangential_N": o.tangential_N,
                                  "observative_normal_N": o.normal_N,
                                  "observative_tangential_determinate": o.tangential_determinate,
                                  "predictive_tangential_N": d, "drawbar_pull_N": d, "predictive_normal_N": load,
                                  "slip": float(slip),
                                  "sinkage_m": z}
                                 for w, o, d, load, z in zip(rover.wheels, observative, dp, loads, sinkages)]})
        points.append(point)
    return points


PEAK_TIE_REL = 1e-9
"""Sums of DP within this fraction of the peak's (of 1 N at least) tie with it: the study names every tied shift."""


def equal_slip_study(urdf: str, soil, shifts, slips, rover_name: str, model: str = "bekker", progress=None,
                     rover_options=None) -> dict:
    """The study's JSON contract: points over shifts x slips, and the peak of the DP sum per slip."""
    rover = rover_from_urdf_bytes(urdf.encode("utf-8"), source="study URDF", **(rover_options or {}))
    for shift in shifts:
        check_com_inside(rover, shift)
    points = []
    for k, shift in enumerate(shifts):
        points += equal_slip_point(urdf, soil, shift, slips, model, rover_options)
        if progress is not None:
            progress(k + 1, len(shifts))
    peaks = {}
    for slip in slips:
        good = [p for p in points if p["slip"] == float(slip) and not p.get("failed")]
        if good:
            best = max(good, key=lambda p: p["drawbar_pull_sum_N"])
            at_edge = best["com_x_m"] in (min(shifts), max(shifts))
            # shifts whose sum equals the peak's to rounding (a symmetric rover's mirrored loads): no single peak
            tied = sorted(p["com_x_m"] for p in good if abs(p["drawbar_pull_sum_N"] - best["drawbar_pull_sum_N"])
                          <= PEAK_TIE_REL * max(1.0, abs(best["drawbar_pull_sum_N"])))
            peaks[f"{slip:g}"] = {"com_x_m": best["com_x_m"], "drawbar_pull_sum_N": best["drawbar_pull_sum_N"],
                                  "front_load_share": best["front_load_share"], "at_range_edge": at_edge,
                                  "tied_com_x_m": tied}
    return {"study": "com", "condition": "equal-slip", "rover": rover_name, "soil": soil.name, "model": model,
            "slips": [float(s) for s in slips], "points": points, "peak_per_slip": peaks}


def equal_slip_figure(study: dict, paths) -> None:
    """Draw :func:`equal_slip_axes` to ``paths`` (.png, .svg, .pdf)."""
    from ..viz.style import save_figure

    save_figure(equal_slip_axes(study), paths)


def equal_slip_axes(study: dict):
    """Sum of DP against the COM shift, one curve per slip, the equal-load shift marked; and the static loads."""
    from ..viz.style import RC, axle_label, place_legend, pyplot, wheel_groups

    plt = pyplot()
    with plt.rc_context(RC):
        fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.0))
        equal = study.get("com_shift_equal_loads_m")
        for c, slip in enumerate(study["slips"]):
            good = sorted((p for p in study["points"] if p["slip"] == slip and not p.get("failed")),
                          key=lambda p: p["com_x_m"])
            if not good:
                continue
            # relative to the point nearest equal loads, so that every slip's shape shows on one axis
            ref = min(good, key=lambda p: abs(p["com_x_m"] - (equal if equal is not None else 0.0)))
            left.plot([p["com_x_m"] for p in good], [p["drawbar_pull_sum_N"] - ref["drawbar_pull_sum_N"] for p in good],
                      "o-", color=f"C{c}", ms=3, label=f"$i$ = {slip:g} ({ref['drawbar_pull_sum_N']:.1f} N there)")
        first = sorted((p for p in study["points"] if p["slip"] == study["slips"][0] and not p.get("failed")),
                       key=lambda p: p["com_x_m"])
        if first:
            import numpy as np

            joints = [w["joint"] for w in first[0]["wheels"]]
            loads = np.array([[w["predictive_normal_N"] for w in p["wheels"]] for p in first])
            for c, wheels in enumerate(wheel_groups(joints, loads)):
                right.plot([p["com_x_m"] for p in first], loads[:, wheels[0]], color=f"C{c}",
                           label=axle_label([joints[k] for k in wheels]))
        for ax in (left, right):
            if equal is not None:
                ax.axvline(equal, color="0.35", ls=":", lw=1.0, label="equal normal loads")
            ax.set_xlabel(r"chassis COM shift $\Delta x_\mathrm{COM}$ [m]")
        left.set_ylabel(r"$\sum_k DP_k$ at a common slip, from its value at equal loads [N]")
        right.set_ylabel(r"static normal load $\lambda_n$ (observative) [N]")
        fig.suptitle(f"COM study at equal slip: {study['rover']} on {study['soil']} (the paper's Fig. 7)")
        fig.tight_layout()
        for ax in (left, right):
            place_legend(ax, fontsize=7)
        fig.tight_layout()
    return fig
