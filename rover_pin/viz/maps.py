"""The figure of a traversability map: the DEM's hillshade, the required friction ratio over it, the cells where the
rover cannot go greyed and hatched, a colour bar with its unit, a scale bar in metres and north up."""

from __future__ import annotations

import numpy as np

from .style import save_figure, styled


HOLE = 2
"""The reason code of a pose with a wheel within reach of a hole (:data:`rover_pin.maps.REASONS`)."""


def _hillshade(dem, x, y):
    from matplotlib.colors import LightSource

    hm = dem.heightmap
    X, Y = np.meshgrid(x, y)
    z = hm.heights(X, Y)
    dx = float(x[1] - x[0]) if x.size > 1 else 1.0
    dy = float(y[1] - y[0]) if y.size > 1 else 1.0
    return LightSource(azdeg=315, altdeg=45).hillshade(z[::-1], vert_exag=1.0, dx=dx, dy=dy)[::-1]


def _scale_bar(ax, x, y) -> None:
    span = float(x[-1] - x[0]) if x.size > 1 else 1.0
    length = 10 ** np.floor(np.log10(max(span / 4, 1e-9)))
    for factor in (5, 2, 1):
        if factor * length <= span / 3:
            length *= factor
            break
    x0 = float(x[0]) + 0.05 * span
    y0 = float(y[0]) + 0.05 * (float(y[-1] - y[0]) if y.size > 1 else 1.0)
    ax.plot([x0, x0 + length], [y0, y0], color="k", lw=3, solid_capstyle="butt")
    ax.text(x0 + length / 2, y0, f"{length:g} m\n", ha="center", va="bottom", fontsize=8)


def _north(ax) -> None:
    ax.annotate("N", xy=(0.95, 0.93), xytext=(0.95, 0.80), xycoords="axes fraction", ha="center", fontsize=9,
                arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.2})


HOLE_COLOR = "#7a1f1f"
"""Cells over the DEM's holes (no data): dark red, cross-hatched, apart from the grey, hatched cells where the
rover cannot go (they are not known to be impassable: nothing is known there)."""


def _cell_edges(values) -> np.ndarray:
    """The edges of cells centred on ``values`` (a regular grid) [m]."""
    half = 0.5 * _step(values)
    return np.concatenate([values - half, values[-1:] + half])


def _panel(ax, result, dem, friction, traversable, title, norm, cmap, hole=None):
    """One map panel; ``hole`` (ny, nx): the cells over a hole of the DEM, drawn apart from the no-go cells. Every
    cell is hatched whole, on its own edges (issue 37: a contour of the no-go cells cut through cells diagonally and
    left the map's outer half-cell ring unhatched)."""
    x, y = result.x_m, result.y_m
    extent = [x[0] - 0.5 * _step(x), x[-1] + 0.5 * _step(x), y[0] - 0.5 * _step(y), y[-1] + 0.5 * _step(y)]
    ax.imshow(_hillshade(dem, x, y), cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    shown = np.ma.masked_where(~traversable, friction)
    image = ax.imshow(shown, cmap=cmap, norm=norm, origin="lower", extent=extent, alpha=0.75, interpolation="nearest")
    hole = np.zeros(traversable.shape, bool) if hole is None else np.asarray(hole, bool)
    no_go = ~traversable & ~hole
    edges_x, edges_y = _cell_edges(x), _cell_edges(y)
    if no_go.any():
        ax.pcolor(edges_x, edges_y, np.ma.masked_where(~no_go, np.ones(no_go.shape)), cmap="Greys", vmin=0,
                  vmax=2.5, alpha=0.6, hatch="////", edgecolor="none", linewidth=0.0)
    if hole.any():
        ax.pcolor(edges_x, edges_y, np.ma.masked_where(~hole, np.ones(hole.shape)), cmap=_single(HOLE_COLOR),
                  vmin=0, vmax=1, alpha=0.85, hatch="xx", edgecolor="none", linewidth=0.0)
    ax.set_title(title, fontsize=9)
    ax.grid(False)  # a map reads its coordinates off the axes; grid lines would cross the field
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.ticklabel_format(axis="both", style="plain", useOffset=False)  # UTM coordinates in full, not as 4.0012e6
    for label in ax.get_xticklabels():
        label.set_rotation(30)
        label.set_horizontalalignment("right")
    _scale_bar(ax, x, y)
    _north(ax)
    return image


def _single(color):
    from matplotlib.colors import ListedColormap

    return ListedColormap([color])


def _step(values) -> float:
    return float(values[1] - values[0]) if len(values) > 1 else 1.0


@styled
def map_figure(result, dem, path, per_heading: bool = False, title: str = "") -> None:
    """Write the figure to ``path`` (.png at 200 dpi, .svg or .pdf): the best heading's required friction ratio per
    cell, or one panel per heading (``per_heading``)."""

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize


    fields = result.fields
    best_torques = result.traction == "best"
    needed = result.judged_friction
    label = (r"min required friction $\mu^*$ (best torques) [-]" if best_torques
             else r"required friction ratio $|F_t|\,/\,F_n$ [-]")
    ratio = np.where(fields["traversable"], needed, np.nan)
    with np.errstate(invalid="ignore"):
        best = np.where(fields["traversable"].any(axis=0), np.nanmin(np.where(fields["traversable"], ratio, np.inf),
                                                                      axis=0), np.nan)
    shown = ratio if per_heading else best
    finite = shown[np.isfinite(shown)]
    top = float(np.nanpercentile(finite, 99)) if finite.size else 1.0  # the colours span what is drawn
    norm, cmap = Normalize(vmin=0.0, vmax=max(top, 1e-6)), "viridis"
    if per_heading:
        count = len(result.heading_deg)
        columns = min(4, count)
        rows = int(np.ceil(count / columns))
        fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 3.0 * rows + 0.6), squeeze=False,
                                 constrained_layout=True)
        image = None
        for k, ax in enumerate(axes.ravel()):
            if k >= count:
                ax.set_visible(False)
                continue
            image = _panel(ax, result, dem, ratio[k], fields["traversable"][k],
                           f"heading {result.heading_deg[k]:g} deg", norm, cmap, hole=fields["reason"][k] == HOLE)
        fig.colorbar(image, ax=axes, label=label, shrink=0.8)
    else:
        fig, ax = plt.subplots(figsize=(6.4, 5.2), constrained_layout=True)
        image = _panel(ax, result, dem, best, fields["traversable"].any(axis=0),
                       "required friction ratio at the best heading", norm, cmap,
                       hole=np.all(fields["reason"] == HOLE, axis=0))
        fig.colorbar(image, ax=ax, label=label, shrink=0.85)
    mu = f", mu = {result.mu:g}" if result.mu is not None else ""
    holes = " (cross-hatched red: a hole in the DEM, no data)" if (fields["reason"] == HOLE).any() else ""
    fig.suptitle(f"{title}{mu}: hatched where the rover cannot go{holes}", fontsize=10)
    save_figure(fig, path)
