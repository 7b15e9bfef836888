"""The time series of a run file: speed, slip, sinkage, net tangential and normal force, and the torques per wheel;
3-D runs add the lateral force and slip angle per wheel, and the COM's drift and the chassis yaw.

Frames and signs are those of :class:`rover_pin.predictive.simulate.Run`. The summary window (where the means of
the summary are taken) is shaded. Wheels whose curves coincide are drawn once (:func:`.style.wheel_groups`); where
two groups coincide in one panel only, the one below is drawn wider (:func:`.style.reveal_coinciding`). One key
below the panels gives the wheels' colours and the line styles, so no legend covers a curve.
"""

from __future__ import annotations

import numpy as np

from .style import RC, axle_label, legend_and_caption_below, pyplot, reveal_coinciding, save_figure, wheel_groups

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


    # forces are compared on the loads' scale: a net tangential force that nearly cancels (0.2 N of 1400 N loads)
    # differs between mirror wheels by rounding, which is no difference to draw
    load_scale_N = float(np.nanmax(np.abs(run.normal_N), initial=1.0))
    groups = wheel_groups(run.wheel_joints, run.slip, run.sinkage_m, run.drive_torque_Nm, run.resisting_torque_Nm)
    for forces in (run.drawbar_pull_N, run.normal_N):
        groups = _split_where_different(groups, forces, 1e-6 * load_scale_N)
    slip_angle = None
    if lateral:
        # the slip angle atan2(v_lateral, v_forward) is not determined at a standstill: not drawn there
        slip_angle = np.where(np.abs(run.forward_speed_m_s)[:, None] >= STANDSTILL_M_S, run.slip_angle_deg, np.nan)
        groups = _split_where_different(groups, run.lateral_N, 1e-6 * load_scale_N)
        groups = _split_where_different(groups, slip_angle, 0.05)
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
            _spatial_panels(run, axes[6], axes[7], groups, slip_angle)
        for ax in axes:  # wheels whose curves coincide in one panel only both show there
            reveal_coinciding(ax, halo=1.2)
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
        # one key below the panels (issue 37: legends inside them covered the slip curves, and one placed under
        # its panel opened a gap between every row): the wheels' colours, then what the line styles mean
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=f"C{g}") for g in range(len(groups))]
        keys = list(labels)
        handles.append(Line2D([], [], color="0.3"))
        keys.append("solid: drive torque")
        handles.append(Line2D([], [], color="0.3", ls="--"))
        keys.append("dashed: soil resisting torque $T_r$" + (", slip angle $\\beta$" if lateral else ""))
        legend_and_caption_below(fig, handles, keys, CAPTION_3D if lateral else CAPTION, ncol=min(4, len(keys)),
                                 top=0.97)
        save_figure(fig, path)
    return labels


CAPTION = "Each colour is a wheel (or wheels whose curves coincide, drawn once); time series of the run file."
CAPTION_3D = (CAPTION + " Lateral panel: the lateral force (solid, left scale) and the slip angle (dashed, right "
              "scale; left out below 1 mm/s, where it is not determined). Motion panel: the COM's drift toward the initial left (black, left scale) and the yaw change "
              "(red dashed, right scale).")


STANDSTILL_M_S = 1e-3
"""Below this forward speed [m/s] the slip angle is not determined (the ratio of two vanishing velocities): the
figure leaves it out there."""


def _split_where_different(groups, values, atol: float) -> list[list[int]]:
    """``groups`` cut where their wheels' columns of ``values`` (samples, wheels) differ by more than ``atol``."""
    out = []
    for group in groups:
        parts: list[list[int]] = []
        for k in group:
            for part in parts:
                if np.allclose(values[:, k], values[:, part[0]], rtol=0.0, atol=atol, equal_nan=True):
                    part.append(k)
                    break
            else:
                parts.append([k])
        out += parts
    return sorted(out, key=lambda g: g[0])


def _spatial_panels(run, lateral_ax, motion_ax, groups, slip_angle):
    """The lateral force F_y per wheel (> 0 pushes it left), dashed with its slip angle on a twin axis (where the
    rover moves: :data:`STANDSTILL_M_S`), and the COM's drift along the initial left with the chassis yaw (from the
    start) on a twin axis (the figure's key and caption say which is which)."""


    from ..predictive.summary import heading_deg

    for g, group in enumerate(groups):
        lateral_ax.plot(run.t, run.lateral_N[:, group[0]], color=f"C{g}")
    lateral_ax.set_ylabel(r"lateral force $F_y$ [N] (> 0 left)")
    angle_ax = lateral_ax.twinx()
    for g, group in enumerate(groups):
        angle_ax.plot(run.t, slip_angle[:, group[0]], "--", color=f"C{g}", lw=0.9)
    angle_ax.set_ylabel(r"slip angle $\beta$ [deg] (dashed)")
    reveal_coinciding(angle_ax, halo=1.2)
    inputs = run.summary_inputs or {}
    left0 = np.asarray(inputs.get("left0_in_world", (0.0, 1.0, 0.0)), float)
    drift = (run.com_in_world_m - run.com_in_world_m[0]) @ left0
    motion_ax.plot(run.t, 100 * drift, "k", label="COM drift toward the initial left")
    motion_ax.set_ylabel("COM drift toward the initial left [cm]")
    yaw_ax = motion_ax.twinx()
    yaw = heading_deg(run)
    yaw_ax.plot(run.t, yaw - yaw[0], "C3--", label="yaw change (> 0 counter-clockwise)")
    yaw_ax.set_ylabel(r"yaw change $\Delta\psi$ [deg] (dashed, > 0 left)")

