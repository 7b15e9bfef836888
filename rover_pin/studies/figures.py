"""Study figures laid out like the paper's: observative dashed, predictive solid, one colour per wheel, SI units."""

from __future__ import annotations

import io

from ..io import atomic_write_bytes
from .engine import RESULT_KEYS

LABELS = {"alpha": "torque split alpha = T_rear / T_front [-]", "radius_m": "wheel radius r [m]",
          "com_x_m": "chassis COM shift along x [m]", "kc_N_m_n1": "kc [N/m^(n+1)]",
          "kphi_N_m_n2": "kphi [N/m^(n+2)]"}


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def study_figure(study: dict, parameter: str, paths) -> None:
    """Two panels: net tangential force (observative dashed, predictive solid) and slip (or normal forces)."""
    plt = _figure()
    points = [p for p in study["points"] if not p.get("failed")]
    if not points:
        return
    show_normal = parameter == "com_x_m"
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    groups = {}
    for p in points:
        key = tuple((k, v) for k, v in p.items() if k != parameter and k not in RESULT_KEYS)
        groups.setdefault(key, []).append(p)
    styles = ["-", "-.", ":"]
    for g, (key, members) in enumerate(sorted(groups.items())):
        members.sort(key=lambda p: p[parameter])
        x = [p[parameter] for p in members]
        suffix = "" if not key else " (" + ", ".join(f"{k} {v:.3g}" for k, v in key) + ")"
        for k, wheel in enumerate(members[0]["wheels"]):
            color = f"C{k}"
            name = wheel["joint"].replace("_joint", "")
            axes[0].plot(x, [p["wheels"][k]["predictive_tangential_N"] for p in members], styles[g % 3], color=color,
                         label=f"{name} predictive{suffix}")
            if g == 0:
                axes[0].plot(x, [p["wheels"][k]["observative_tangential_N"] for p in members], "--", color=color,
                             label=f"{name} observative")
            if show_normal:
                axes[1].plot(x, [p["wheels"][k]["predictive_normal_N"] for p in members], styles[g % 3],
                             color=color, label=f"{name} predictive")
                axes[1].plot(x, [p["wheels"][k]["observative_normal_N"] for p in members], "--", color=color,
                             label=f"{name} observative")
            else:
                axes[1].plot(x, [p["wheels"][k]["slip"] for p in members], styles[g % 3], color=color,
                             label=f"{name}{suffix}")
    axes[0].set_ylabel("net tangential force F_u = F_t - R_c, lambda_u [N]")
    axes[1].set_ylabel("normal force [N]" if show_normal else "slip i [-] (predictive)")
    for ax in axes:
        ax.set_xlabel(LABELS.get(parameter, parameter))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{study['study']} study: {study['rover']} on {study['soil']}")
    fig.tight_layout()
    _save(fig, plt, paths)


def juno_figure(study: dict, paths) -> None:
    plt = _figure()
    configs = study["configurations"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    names = [c["name"] for c in configs]
    axes[0].bar(names, [abs(c["normal_difference_N"]) for c in configs], color=["C0", "C1"])
    axes[0].set_ylabel("|front - rear normal force| (observative) [N]")
    width = 0.35
    xs = range(len(configs))
    axes[1].bar([x - width / 2 for x in xs], [c["drawbar_pull_N"] for c in configs], width, label="predictive")
    axes[1].bar([x + width / 2 for x in xs], [c["measured_drawbar_pull_N"] for c in configs], width,
                label="measured (paper)")
    axes[1].set_xticks(list(xs), names)
    axes[1].set_ylabel("drawbar pull [N]")
    axes[1].legend()
    fig.suptitle(f"Juno A and B on {study['soil']} ({study['condition']})")
    fig.tight_layout()
    _save(fig, plt, paths)


def _save(fig, plt, paths) -> None:
    for path in paths:
        buffer = io.BytesIO()
        fig.savefig(buffer, format=str(path).rsplit(".", 1)[1], dpi=110)
        atomic_write_bytes(path, buffer.getvalue())
    plt.close(fig)
