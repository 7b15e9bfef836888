"""The time series of a run file: speed, slip, sinkage, net tangential and normal force, and the torques per wheel;
3-D runs add the lateral force and slip angle per wheel, and the COM's drift and the chassis yaw.

Frames and signs are those of :class:`rover_pin.predictive.simulate.Run`. The summary window (where the means of
the summary are taken) is shaded. Wheels whose curves coincide are drawn once (:func:`.style.wheel_groups`).
"""

from __future__ import annotations

from .style import RC, axle_label, place_legend, pyplot, save_figure, wheel_groups

PANELS = (
    ("slip", r"slip $i$ [-]", 1.0),
    ("sinkage_m", r"sinkage $z$ [mm]", 1e3),
    ("drawbar_pull_N", r"net tangential force $F_t - R_c$ [N]", 1.0),
    ("normal_N", r"normal force $F_n$ [N]", 1.0),
)


def plot_run(run, path, summary: dict | None = None) -> list[str]:
    """Draw ``run`` to ``path`` (.png, .svg, .pdf); returns the legend labels (one per drawn wheel line)."""
    plt = pyplot()
    summary = summary if summary is not None else run.extras.get("summary", {})
    lateral = run.lateral_N is not None and run.com_in_world_m is not None  # a 3-D run: two more panels
    series = [getattr(run, name) for name, _, _ in PANELS] + [run.drive_torque_Nm, run.resisting_torque_Nm]
    if lateral:
        series += [run.lateral_N, run.slip_angle_deg]
    groups = wheel_groups(run.wheel_joints, *series)
    labels = [axle_label([run.wheel_joints[k] for k in group]) for group in groups]
    with plt.rc_context(RC):
        fig, axes = plt.subplots(3 + lateral, 2, figsize=(9.5, 8.0 + 2.5 * lateral), sharex=True)
        axes = axes.ravel()
        axes[0].plot(run.t, run.forward_speed_m_s, "k", label="chassis COM")
        axes[0].set_ylabel(r"forward speed $v$ [m/s]")
        for ax, (name, ylabel, scale) in zip(axes[1:5], PANELS):
            values = getattr(run, name)
            for g, group in enumerate(groups):
                ax.plot(run.t, values[:, group[0]] * scale, color=f"C{g}", label=labels[g])
            ax.set_ylabel(ylabel)
        for g, group in enumerate(groups):
            axes[5].plot(run.t, run.drive_torque_Nm[:, group[0]], color=f"C{g}", label=f"{labels[g]}, drive")
            axes[5].plot(run.t, run.resisting_torque_Nm[:, group[0]], "--", color=f"C{g}",
                         label=f"{labels[g]}, soil $T_r$")
        axes[5].set_ylabel(r"torque [N$\cdot$m]")
        if lateral:
            motion_lines, twins = _spatial_panels(run, axes[6], axes[7], groups, labels, summary)
        window = summary.get("window_s")
        for ax in axes:
            if window:
                ax.axvspan(window[0], window[1], color="0.85", zorder=0, lw=0)
            ax.grid(True, alpha=0.3)
        for ax in axes[-2:]:
            ax.set_xlabel(r"time $t$ [s]")
        title = f"{run.rover} on {run.soil.get('name', 'soil')} ({run.model})"
        if window:
            title += f"; shaded: summary window {window[0]:.2f}-{window[1]:.2f} s"
        if run.partial:
            title += f"\npartial run: {run.failure}"
        fig.suptitle(title)
        fig.tight_layout()
        place_legend(axes[1], title="wheels")
        place_legend(axes[5], fontsize=7)
        if lateral:
            place_legend(axes[7], motion_lines, [line.get_label() for line in motion_lines], twins=twins[1:],
                         fontsize=7)
        fig.tight_layout()
        save_figure(fig, path)
    return labels


def _spatial_panels(run, lateral_ax, motion_ax, groups, labels, summary):
    """The lateral force F_y per wheel (> 0 pushes it left), dashed with its slip angle on a twin axis, and the
    COM's drift along the initial left with the chassis yaw (from the start) on a twin axis. Returns the motion
    panel's lines (for its legend) and the twin axes."""
    import numpy as np

    from ..predictive.summary import heading_deg

    for g, group in enumerate(groups):
        lateral_ax.plot(run.t, run.lateral_N[:, group[0]], color=f"C{g}", label=labels[g])
    lateral_ax.set_ylabel(r"lateral force $F_y$ [N] (> 0 left)")
    angle_ax = lateral_ax.twinx()
    for g, group in enumerate(groups):
        angle_ax.plot(run.t, run.slip_angle_deg[:, group[0]], "--", color=f"C{g}", lw=0.9)
    angle_ax.set_ylabel(r"slip angle $\beta$ [deg] (dashed)")
    inputs = run.summary_inputs or {}
    left0 = np.asarray(inputs.get("left0_in_world", (0.0, 1.0, 0.0)), float)
    drift = (run.com_in_world_m - run.com_in_world_m[0]) @ left0
    motion_ax.plot(run.t, 100 * drift, "k", label="COM drift toward the initial left")
    motion_ax.set_ylabel("drift [cm]")
    yaw_ax = motion_ax.twinx()
    yaw = heading_deg(run)
    yaw_ax.plot(run.t, yaw - yaw[0], "C3--", label="yaw change (> 0 counter-clockwise)")
    yaw_ax.set_ylabel(r"yaw change $\Delta\psi$ [deg]")
    return motion_ax.get_lines() + yaw_ax.get_lines(), [angle_ax, yaw_ax]
