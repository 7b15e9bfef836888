"""Study figures laid out like the paper's: observative dashed, predictive solid, one colour per axle, SI units.

Wheels whose curves coincide (the left and right wheels of a symmetric rover in the planar model) are drawn once
and labelled by their axle, "front (×2)"; a curve that coincides with one already drawn (the observative curve of
two soils that reach the same acceleration) is not drawn again, its legend entry names both. So every legend entry
is one visible line. PNG at 200 dpi, SVG and PDF (:mod:`rover_pin.viz.style`).
"""

from __future__ import annotations

import numpy as np

from ..viz.style import RC, axle_label, legend_and_caption_below, pyplot, reveal_coinciding, save_figure, wheel_groups
from .engine import RESULT_KEYS

LABELS = {"alpha": r"torque split $\alpha = T_\mathrm{rear} / T_\mathrm{front}$ [-]",
          "radius_m": r"wheel radius $r$ [m]", "com_x_m": r"chassis COM shift $\Delta x_\mathrm{COM}$ [m]",
          "kc_N_m_n1": r"$k_c$ [N/m$^{n+1}$]", "kphi_N_m_n2": r"$k_\varphi$ [N/m$^{n+2}$]", "n": r"$n$ [-]",
          "c_Pa": r"$c$ [Pa]", "phi_deg": r"$\varphi$ [deg]", "K_m": r"$K$ [m]", "soil": "soil"}
SYMBOLS = {"kc_N_m_n1": r"$k_c$", "kphi_N_m_n2": r"$k_\varphi$", "n": r"$n$", "c_Pa": r"$c$",
           "phi_deg": r"$\varphi$", "K_m": r"$K$", "soil": "soil", "alpha": r"$\alpha$"}
STYLE_NAMES = ("solid", "dash-dot", "dotted", "dash-dot-dot")
"""The predictive line styles of the groups (soils, fixed parameters), in order."""


def caption(groups: int, model: str = "bekker") -> str:
    """The study figure's caption: what is drawn, and only that (one group: solid and dashed; more: each group's
    style and marker)."""
    name = "Wong-Reece" if model == "wong-reece" else "Bekker"
    if groups <= 1:
        return (f"Predictive ({name} terramechanics): solid. Observative (no slip, no penetration): dashed; it needs "
                "no soil parameters.")
    styles = ", ".join(STYLE_NAMES[k % len(STYLE_NAMES)] for k in range(groups))
    return (f"Predictive ({name} terramechanics): {styles} for the {groups} groups in the legend's order. "
            "Observative (no slip, no penetration): dashed, a marker per group; it needs no soil parameters, and "
            "differs between groups only through the acceleration each predictive run reaches.")


class _Lines:
    """Lines of one axes, drawn once each: a line equal to one already drawn joins its legend entry instead."""

    def __init__(self, ax):
        self.ax, self.drawn = ax, []

    def add(self, x, y, style: str, color: str, label: str, note: str = "") -> None:
        x, y = np.asarray(x, float), np.asarray(y, float)
        for entry in self.drawn:
            if (_dashes(entry["style"]) == _dashes(style) and entry["color"] == color and entry["x"].shape == x.shape
                    and np.allclose(entry["x"], x)
                    and np.allclose(entry["y"], y, rtol=1e-6, atol=1e-9 * max(1.0, float(np.abs(y).max())))):
                if note:
                    entry["notes"].append(note)
                    entry["line"].set_label(f"{entry['label']} ({', '.join(entry['notes'])})")
                return
        (line,) = self.ax.plot(x, y, style, color=color, label=label + (f" ({note})" if note else ""))
        self.drawn.append({"x": x, "y": y, "style": style, "color": color, "line": line, "label": label,
                           "notes": [note] if note else []})


def _dashes(style):
    """The line pattern of a format string without its marker ("o--" and "s--" draw the same dashes)."""
    return style.lstrip("".join(MARKERS)) if isinstance(style, str) else style


def study_axes(study: dict, parameter: str):
    """The study figure (two panels): net tangential force, and slip (or the normal forces for the COM study).
    Returns the matplotlib figure (the caller saves or inspects it), or None without a finished point."""
    plt = pyplot()
    points = [p for p in study["points"] if not p.get("failed")]
    if not points:
        return None
    show_normal = parameter == "com_x_m"
    groups: dict = {}
    for p in points:
        key = tuple((k, v) for k, v in p.items() if k != parameter and k not in RESULT_KEYS)
        groups.setdefault(key, []).append(p)
    styles = ["-", "-.", ":", (0, (5, 1, 1, 1))]
    with plt.rc_context(RC):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.0))
        left, right = _Lines(axes[0]), _Lines(axes[1])
        keys = sorted({k for key in groups for k, _ in key})
        for g, (key, members) in enumerate(sorted(groups.items(), key=lambda kv: _order(kv[0]))):
            members.sort(key=lambda p: p[parameter])
            x = [p[parameter] for p in members]
            if "soil" in keys and "soil" not in dict(key):  # the study's own soil, beside the extra soils
                key = (("soil", study["soil"]),) + key
            note = ", ".join(f"{SYMBOLS.get(k, k)} = {_number(v)}" if isinstance(v, float) else f"{SYMBOLS.get(k, k)} {v}"
                             for k, v in key)
            joints = [w["joint"] for w in members[0]["wheels"]]
            series = {f: np.array([[w[f] for w in p["wheels"]] for p in members]) for f in (
                "predictive_tangential_N", "observative_tangential_N", "predictive_normal_N", "observative_normal_N",
                "slip")}
            style, marker = styles[g % len(styles)], MARKERS[g % len(MARKERS)] if len(groups) > 1 else ""
            for c, wheels in enumerate(wheel_groups(joints, *series.values())):
                k, name, color = wheels[0], axle_label([joints[j] for j in wheels]), f"C{c}"
                left.add(x, series["predictive_tangential_N"][:, k], style, color, f"{name}, predictive", note)
                left.add(x, series["observative_tangential_N"][:, k], marker + "--", color, f"{name}, observative", note)
                if show_normal:
                    right.add(x, series["predictive_normal_N"][:, k], style, color, f"{name}, predictive", note)
                    right.add(x, series["observative_normal_N"][:, k], marker + "--", color, f"{name}, observative", note)
                else:
                    right.add(x, series["slip"][:, k], style, color, name, note)
        axes[0].set_ylabel(r"net tangential force $F_u = F_t - R_c$, $\lambda_u$ [N]")
        axes[1].set_ylabel(r"normal force $F_n$, $\lambda_n$ [N]" if show_normal else r"slip $i$ [-] (predictive)")
        for ax in axes:
            ax.set_xlabel(LABELS.get(parameter, parameter))
        handles, labels = axes[0].get_legend_handles_labels()  # the right panel repeats the left's styles
        handles = [_proxy(h) for h in handles]  # keys of the lines as drawn, before any is widened below
        for ax in axes:  # wheels whose curves coincide in one panel only (a bogie's equal split) both show there
            reveal_coinciding(ax, halo=1.2)
        if "com_shift_equal_loads_m" in study and show_normal and study["com_shift_equal_loads_m"] is not None:
            for ax in axes:
                ax.axvline(study["com_shift_equal_loads_m"], color="0.4", lw=0.8, ls=":")
        fig.suptitle(f"{study['study']} study: {study['rover']} on {study['soil']}")
        legend_and_caption_below(fig, handles, labels, caption(len(groups), study.get("model", "bekker")))
    return fig


def _proxy(line):
    """A legend key with ``line``'s colour, dashes, width and marker, independent of the line itself."""
    from matplotlib.lines import Line2D

    return Line2D([], [], color=line.get_color(), linestyle=line.get_linestyle(), linewidth=line.get_linewidth(),
                  marker=line.get_marker(), markersize=line.get_markersize())


MARKERS = ("o", "s", "^", "v", "D")
"""Observative markers, one per group (soil) when there are several: the dashed lines then stay apart."""


def _order(key) -> tuple:
    """Sort groups: the study's own first (fewest keys), then by their values, numbers numerically."""
    return (len(key), tuple((k, (0, v, "") if isinstance(v, (int, float)) else (1, 0, str(v))) for k, v in key))


def _number(value: float) -> str:
    """A parameter value for a legend: 4e+05 as $4\times10^{5}$, plain numbers as they are (3 digits)."""
    text = f"{value:.3g}"
    if "e" not in text:
        return text
    mantissa, exponent = text.split("e")
    return rf"${mantissa}\times10^{{{int(exponent)}}}$"



def study_figure(study: dict, parameter: str, paths) -> None:
    """Draw :func:`study_axes` to ``paths`` (.png, .svg, .pdf)."""
    fig = study_axes(study, parameter)
    if fig is not None:
        save_figure(fig, paths)


def juno_figure(study: dict, paths) -> None:
    """Juno A and B: the observative normal-force difference, and the predictive against the measured DP."""
    plt = pyplot()
    configs = study["configurations"]
    with plt.rc_context(RC):
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
        names = [c["name"] for c in configs]
        axes[0].bar(names, [abs(c["normal_difference_N"]) for c in configs], color=["C0", "C1"])
        axes[0].set_ylabel(r"$|\lambda_{n,\mathrm{front}} - \lambda_{n,\mathrm{rear}}|$ (observative) [N]")
        width = 0.35
        xs = range(len(configs))
        axes[1].bar([x - width / 2 for x in xs], [c["drawbar_pull_N"] for c in configs], width, label="predictive")
        axes[1].bar([x + width / 2 for x in xs], [c["measured_drawbar_pull_N"] for c in configs], width,
                    label="measured (paper)")
        axes[1].set_xticks(list(xs), names)
        axes[1].set_ylabel(r"drawbar pull $DP$ [N]")
        axes[1].legend()
        fig.suptitle(f"Juno A and B on {study['soil']} ({study['condition']})")
        fig.tight_layout()
    save_figure(fig, paths)
