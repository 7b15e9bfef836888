"""Figure conventions shared by rover-pin's plots: a paper-like style, wheel labels, merged axles, and saving.

* Formats by the file's suffix: PNG at :data:`PNG_DPI` dpi, SVG or PDF; written atomically.
* Wheels whose curves coincide (the left and right wheels of a symmetric rover in a planar run) are drawn once and
  labelled by their axle, "front (×2)": :func:`wheel_groups`.
"""

from __future__ import annotations

import io
import re

import numpy as np

PNG_DPI = 200
FORMATS = ("png", "svg", "pdf")
RC = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8, "xtick.direction": "in",
      "ytick.direction": "in", "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 1.4, "savefig.bbox": "tight",
      "mathtext.fontset": "stix", "font.family": "STIXGeneral"}


def styled(function):
    """Run a figure function inside :data:`RC` (one font family and size for every figure)."""
    import functools

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with pyplot().rc_context(RC):
            return function(*args, **kwargs)

    return wrapper


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


CHECK_ENV = "ROVER_PIN_FIGURE_CHECK"
"""Set to a file path, :func:`save_figure` appends one JSON line per figure to it: the figure's first path and its
:func:`layout_collisions` (the figure tests read it)."""


def layout_collisions(fig) -> list[str]:
    """What overlaps in a drawn figure, in matplotlib's own layout (the extents its renderer gives):

    * a legend over the data of its axes (a line's vertex, a marker or a bar inside the legend's box);
    * a legend over a caption (the figure's suptitle and texts) or over another axes' area;
    * a caption over an axes' area or over another caption;
    * two labelled curves of one axes that coincide (within 0.2 % of the axes' height everywhere) and look alike
      (same colour, no markers on either): the legend would list a line the figure does not show.

    A figure with text that matplotlib wraps is drawn at the PNG's resolution (:data:`PNG_DPI`): matplotlib wraps
    by the pixel width, so a caption can take more lines in the PNG than on a 100 dpi canvas. Without wrapped text
    every extent scales with the dpi alike, and the figure's own (cheaper) resolution gives the same answer.
    Returns one line per collision (empty: a clean figure)."""
    dpi = fig.dpi
    if any(text.get_wrap() for text in fig.findobj(lambda artist: hasattr(artist, "get_wrap"))):
        fig.set_dpi(PNG_DPI)
    try:
        fig.canvas.draw()
        return _collisions(fig, fig.canvas.get_renderer())
    finally:
        fig.set_dpi(dpi)


def _collisions(fig, renderer) -> list[str]:
    out = []
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.name != "3d"]
    captions = [t for t in fig.texts if t.get_visible() and t.get_text().strip()]
    if getattr(fig, "_suptitle", None) is not None and fig._suptitle.get_text().strip() and not any(
            t is fig._suptitle for t in captions):
        captions.append(fig._suptitle)
    caption_boxes = [(t.get_text().strip().splitlines()[0][:40], t.get_window_extent(renderer)) for t in captions]
    legends = [(ax, ax.get_legend()) for ax in axes if ax.get_legend() is not None] + [(None, lg) for lg in fig.legends]
    for owner, legend in legends:
        box = legend.get_window_extent(renderer)
        name = f"legend of '{owner.get_ylabel() or owner.get_title() or 'an axes'}'" if owner is not None else "figure legend"
        twins = [] if owner is None else _twins(owner, axes)
        if owner is not None:
            covered = _covered(box, [owner, *twins])
            if covered:
                out.append(f"{name} covers data ({covered})")
        for text, cbox in caption_boxes:
            if box.overlaps(cbox):
                out.append(f"{name} overlaps the caption '{text}'")
        for ax in axes:
            if ax is not owner and ax not in twins and ax.name != "polar" and box.overlaps(
                    ax.get_window_extent(renderer)):
                out.append(f"{name} overlaps the axes '{ax.get_ylabel() or ax.get_title()}'")
    for ax in axes:
        out += _coinciding(ax)
    for k, (text, cbox) in enumerate(caption_boxes):
        for ax in axes:
            if cbox.overlaps(ax.get_window_extent(renderer)):
                out.append(f"the caption '{text}' overlaps the axes '{ax.get_ylabel() or ax.get_title()}'")
        for other, obox in caption_boxes[k + 1:]:
            if cbox.overlaps(obox):
                out.append(f"the captions '{text}' and '{other}' overlap")
    return out


def _plain_lines(ax) -> list:
    """The visible lines of ``ax`` without markers, in drawing order."""
    return [line for line in ax.lines if line.get_visible() and line.get_marker() in ("None", "none", "", " ", None)]


def _lie_on_each_other(a, b, tolerance: float) -> bool:
    xa, ya, xb, yb = (np.asarray(v, float) for v in (a.get_xdata(), a.get_ydata(), b.get_xdata(), b.get_ydata()))
    return (xa.shape == xb.shape and ya.shape == yb.shape and np.allclose(xa, xb)
            and bool(np.all(np.abs(ya - yb) <= tolerance)))


def _hides(top, below) -> bool:
    """Whether ``top``, drawn after ``below`` on it, hides it: the same dashes, and ``below`` no wider."""
    return top.get_linestyle() == below.get_linestyle() and below.get_linewidth() <= top.get_linewidth() + 0.5


def _coinciding(ax) -> list[str]:
    """Pairs of labelled lines of ``ax`` that lie on each other (within 0.2 % of the axes' height everywhere) and
    either look alike (same colour) or of which the later hides the earlier (same dashes, the earlier no wider): the
    legend would list a line the figure does not show (:func:`layout_collisions`)."""
    from matplotlib.colors import to_rgba

    lines = [line for line in _plain_lines(ax) if not line.get_label().startswith("_")]
    low, high = ax.get_ylim()
    tolerance = 2e-3 * abs(high - low)
    out = []
    for k, a in enumerate(lines):
        for b in lines[k + 1:]:
            if not _lie_on_each_other(a, b, tolerance):
                continue
            if to_rgba(a.get_color()) == to_rgba(b.get_color()):
                out.append(f"the curves '{a.get_label()}' and '{b.get_label()}' coincide and look alike")
            elif _hides(b, a):
                out.append(f"the curve '{a.get_label()}' lies hidden under '{b.get_label()}'")
    return out


def reveal_coinciding(ax, halo: float = 1.6) -> None:
    """Widen each line of ``ax`` that a later one would hide (:func:`_coinciding`), so that it shows as a band of
    its own colour around the later one: two wheels whose curves coincide in this panel only (the rocker-bogie's
    middle and rear normal loads under its bogie's equal split) both stay visible, as their legend says. Call it
    once the axes' data limits are final."""
    ax.relim()
    ax.autoscale_view()
    low, high = ax.get_ylim()
    tolerance = 2e-3 * abs(high - low)
    lines = _plain_lines(ax)
    for k in range(len(lines) - 2, -1, -1):  # from the top down, so that a stack of three widens in steps
        below = lines[k]
        for top in lines[k + 1:]:
            if _lie_on_each_other(below, top, tolerance) and _hides(top, below):
                below.set_linewidth(top.get_linewidth() + halo)


def _twins(ax, axes) -> list:
    """The axes drawn over the same area as ``ax`` (twinx, twiny)."""
    here = ax.get_position().get_points()
    return [other for other in axes if other is not ax and np.allclose(other.get_position().get_points(), here)]


def _covered(box, axes) -> str | None:
    """What data of ``axes`` lies inside the display box (None: nothing)."""
    for ax in axes:
        for artist, points in _data_points(ax):
            inside = (points[:, 0] > box.x0) & (points[:, 0] < box.x1) & (points[:, 1] > box.y0) & (points[:, 1] < box.y1)
            if inside.any():
                return artist
    return None


LEGEND_PLACES = ("best", "upper left", "upper right", "lower left", "lower right", "center left", "center right",
                 "upper center", "lower center")


def place_legend(ax, handles=None, labels=None, twins=(), **kwargs):
    """A legend on ``ax`` that covers none of its data (nor that of ``twins``, axes drawn over the same area):
    matplotlib's placements in turn; where every one covers data, below the axes (call the figure's layout again
    after). Call it once the figure's layout is done. (Drawn at the figure's own resolution: a legend's text does
    not wrap, so its place in the axes does not change with the dpi, and the draws cost a quarter of the PNG's.)"""
    fig = ax.figure
    if handles is None:
        handles, labels = ax.get_legend_handles_labels()
    for loc in LEGEND_PLACES:
        legend = ax.legend(handles, labels, loc=loc, **kwargs)
        fig.canvas.draw()
        if _covered(legend.get_window_extent(fig.canvas.get_renderer()), [ax, *twins]) is None:
            return legend
    return ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, **kwargs)


def legend_and_caption_below(fig, handles, labels, caption: str, ncol: int = 3, fontsize: float = 7,
                             top: float = 1.0):
    """A figure legend and a caption under the axes, stacked so that neither overlaps the other or the axes: the
    caption wrapped to the figure's width at the bottom, the legend above it, the axes above both. Measured at the
    PNG's resolution, where matplotlib's own wrapping differs from a 100 dpi canvas."""
    import textwrap

    dpi = fig.dpi
    fig.set_dpi(PNG_DPI)
    try:
        width_px = fig.get_figwidth() * PNG_DPI
        chars = max(40, len(caption))
        text = fig.text(0.5, 0.005, caption, ha="center", va="bottom", fontsize=fontsize)
        while True:
            fig.canvas.draw()
            renderer = fig.canvas.get_renderer()
            if text.get_window_extent(renderer).width <= 0.96 * width_px or chars <= 40:
                break
            chars = int(chars * 0.9)
            text.set_text("\n".join(textwrap.wrap(caption, chars)))
        height = fig.get_figheight() * PNG_DPI
        caption_top = text.get_window_extent(renderer).y1 / height
        legend = fig.legend(handles, labels, loc="lower center", ncol=min(ncol, len(labels)), fontsize=fontsize,
                            frameon=False, bbox_to_anchor=(0.5, caption_top + 0.01))
        fig.canvas.draw()
        legend_top = legend.get_window_extent(fig.canvas.get_renderer()).y1 / height
        fig.tight_layout(rect=(0, legend_top + 0.01, 1, top))
    finally:
        fig.set_dpi(dpi)
    return legend, text


def _data_points(ax):
    """(what, (n, 2) display coordinates) of the data drawn in ``ax``: points along every line (each segment
    sampled, so that a legend over the middle of a long segment counts), scatter offsets, and the tops of bars.
    Unlabelled two-point lines (axvline, axhline: references, not data) are left out."""
    from matplotlib.collections import PathCollection
    from matplotlib.patches import Rectangle

    for line in ax.lines:
        xy = np.column_stack([np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)])
        if not line.get_visible() or (line.get_label().startswith("_") and len(xy) <= 2):
            continue
        points = line.get_transform().transform(xy[np.all(np.isfinite(xy), axis=1)])
        if len(points) > 1 and line.get_linestyle() not in ("None", "none", "", " "):
            fractions = np.linspace(0.0, 1.0, 9)[:, None, None]
            points = (points[:-1][None] * (1 - fractions) + points[1:][None] * fractions).reshape(-1, 2)
        if len(points):
            yield f"line '{line.get_label()}'", points
    for collection in ax.collections:
        if isinstance(collection, PathCollection) and collection.get_visible() and len(collection.get_offsets()):
            yield "markers", collection.get_offset_transform().transform(np.asarray(collection.get_offsets(), float))
    for patch in ax.patches:
        if isinstance(patch, Rectangle) and patch.get_visible() and patch.get_height():
            x, y = patch.get_xy()
            w, h = patch.get_width(), patch.get_height()
            top = [(x + f * w, y + h) for f in (0.0, 0.5, 1.0)]
            yield "a bar", ax.transData.transform(top)


def _report_layout(fig, paths) -> None:
    import json
    import os

    target = os.environ.get(CHECK_ENV)
    if not target:
        return
    first = paths if isinstance(paths, (str, bytes)) or hasattr(paths, "suffix") else list(paths)[0]
    with open(target, "a", encoding="utf-8") as f:
        f.write(json.dumps({"figure": str(first), "collisions": layout_collisions(fig)}) + "\n")


def save_figure(fig, paths) -> None:
    """Write ``fig`` to a path or a list of paths (.png at 200 dpi, .svg, .pdf), each atomically; then close it.
    With :data:`CHECK_ENV` set, its layout is checked first (:func:`layout_collisions`)."""
    from ..io import atomic_write_bytes

    _report_layout(fig, paths)
    for path in [paths] if isinstance(paths, (str, bytes)) or hasattr(paths, "suffix") else paths:
        suffix = str(path).rsplit(".", 1)[-1].lower()
        buffer = io.BytesIO()
        fig.savefig(buffer, format=suffix, dpi=PNG_DPI)
        atomic_write_bytes(path, buffer.getvalue())
    pyplot().close(fig)


def wheel_label(joint: str) -> str:
    """A short wheel name from its joint: "front_left_wheel_joint" -> "front left"."""
    name = re.sub(r"(_wheel)?(_joint)?$", "", joint)
    return name.replace("_", " ") or joint


def axle_label(joints) -> str:
    """The label of wheels drawn as one line: their common name without left/right, with the count."""
    if len(joints) == 1:
        return wheel_label(joints[0])
    words = [[w for w in wheel_label(j).split() if w not in ("left", "right", "l", "r")] for j in joints]
    common = " ".join(w for w in words[0] if all(w in other for other in words[1:]))
    return f"{common or ', '.join(wheel_label(j) for j in joints)} (×{len(joints)})"


def wheel_groups(joints, *series, rtol: float = 1e-6, atol: float = 1e-9) -> list[list[int]]:
    """Wheel indices grouped where every (samples, wheels) array of ``series`` coincides, in front-to-rear order.

    Two wheels share a group when all their columns agree within ``rtol``/``atol`` (relative to each column's
    largest value), so that one drawn line stands for both."""
    groups: list[list[int]] = []
    for k in range(len(joints)):
        for group in groups:
            first = group[0]
            if all(np.allclose(s[:, k], s[:, first], rtol=rtol, atol=atol + rtol * float(np.nanmax(np.abs(s), initial=0.0)))
                   for s in series):
                group.append(k)
                break
        else:
            groups.append([k])
    return groups
