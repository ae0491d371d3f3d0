"""Figure layouts for positions: one panel for 2-D data; for 3-D data a large 3-D view
and the three plane projections, all on one scale.

The projections of 3-D data are arranged like an engineering drawing. With the axes
ordered by their extent, longest L, middle M, shortest S, the block is a 2 x 2 grid::

    +-----------+-----+
    |  L -> M   |free |     row heights M, S; column widths L, M (data units, one scale)
    +-----------+-----+
    |  L -> S   |M->S |
    +-----------+-----+

(``L -> M``: L horizontal, M vertical). Panels in a column share the horizontal
coordinate, panels in a row the vertical one, and every panel has the same length per
inch, so the projections can be compared directly. The free cell holds the legend. The
3-D view goes beside the block when the block leaves room for it (roughly cubic data),
else above it (flat or elongated data, where the block takes the full width).

Panels are placed by hand (inches, then figure fractions) rather than by matplotlib's
layout engines: an equal scale across panels needs exact sizes, and fixed positions keep
the PNG bytes stable. Tick locators are chosen from each panel's size in inches, so tick
labels never crowd.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Figure width [in] of every spatial figure (1500 px at 120 dpi).
WIDTH = 12.5
#: Margins [in]: left of a panel (y ticks and label), below a panel (x ticks and label),
#: right edge, title band, and the colour bar band (bar plus its label).
_ML, _MB, _MR, _MT, _CBAR = 0.85, 0.62, 0.25, 0.55, 1.05
#: Height [in] of the 3-D view when it sits above the projections, and its smallest size.
_VIEW_H, _VIEW_MIN = 4.8, 4.6
#: Largest height [in] of the block of projections, and the legend band of a 2-D figure.
_BLOCK_H, _LEGEND_H = 6.0, 0.5


@dataclass(frozen=True)
class Plane:
    """One projection panel: ``ax`` shows coordinate ``h`` across and ``v`` up."""

    ax: Axes
    h: int
    v: int


@dataclass(frozen=True)
class SpatialLayout:
    """The axes of a spatial figure.

    Attributes:
        fig: the figure (Agg canvas, no pyplot).
        planes: the projection panels (one for 2-D data, three for 3-D).
        view3d: the 3-D axes (3-D data), else None.
        legend_box: (x0, y0, x1, y1) figure fractions of the free cell (3-D) or of the
            legend band below the panel (2-D), where :func:`legend` puts the legend.
        cbar_rect: (x0, y0, w, h) figure fractions of the colour bar, or None.
        lo, hi: (d,) limits of every axis [data units].
    """

    fig: Figure
    planes: tuple[Plane, ...]
    view3d: Any
    legend_box: tuple[float, float, float, float]
    cbar_rect: tuple[float, float, float, float] | None
    lo: np.ndarray
    hi: np.ndarray


def bounds(
    arrays: Sequence[np.ndarray], margin: float = 0.06, min_frac: float = 0.25
) -> tuple[np.ndarray, np.ndarray]:
    """Limits (lo, hi) around every point of ``arrays`` ((n_i, d) each), padded by
    ``margin`` of each span; an axis spans at least ``min_frac`` of the longest."""
    pts = np.vstack(
        [np.asarray(a, dtype=np.float64).reshape(-1, arrays[0].shape[-1]) for a in arrays]
    )
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi - lo, 1e-9 * max(1.0, float(np.abs(pts).max())))
    grow = np.maximum(span, min_frac * span.max()) - span
    lo, hi = lo - 0.5 * grow, hi + 0.5 * grow
    span = hi - lo
    return lo - margin * span, hi + margin * span


def spatial_figure(
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    view3d: bool = True,
    colorbar: bool = False,
    title_lines: int = 1,
    dpi: int = 120,
) -> SpatialLayout:
    """A figure for 2-D or 3-D positions within [lo, hi] (see the module docstring).

    Args:
        lo, hi: (d,) axis limits (d = 2 or 3); use :func:`bounds`.
        view3d: add the 3-D view (3-D data only).
        colorbar: reserve a band on the right for a colour bar.
        title_lines: lines of the figure title (the band above the panels).
        dpi: resolution the figure is drawn at.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if lo.shape != hi.shape or lo.ndim != 1 or lo.size not in (2, 3):
        raise ValueError(f"limits must be two (d,) arrays with d = 2 or 3, got {lo.shape}")
    top = _MT + 0.22 * (title_lines - 1)
    right = _MR + (_CBAR if colorbar else 0.0)
    if lo.size == 2:
        return _layout_2d(lo, hi, top, right, colorbar, dpi)
    return _layout_3d(lo, hi, top, right, colorbar, view3d, dpi)


def _new_figure(width: float, height: float, dpi: int) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=dpi)


def _frac(fig: Figure, x: float, y: float, w: float, h: float) -> tuple[float, float, float, float]:
    """Inches from the bottom-left corner -> figure fractions (x0, y0, w, h)."""
    fw, fh = fig.get_size_inches()
    return (x / fw, y / fh, w / fw, h / fh)


def _layout_2d(
    lo: np.ndarray, hi: np.ndarray, top: float, right: float, colorbar: bool, dpi: int
) -> SpatialLayout:
    span = hi - lo
    pw = WIDTH - _ML - right
    ph = float(np.clip(pw * span[1] / span[0], 1.6, 7.5))
    pw = min(pw, ph * span[0] / span[1])  # a tall panel: narrower, still one scale
    height = top + ph + _MB + _LEGEND_H
    fig = _new_figure(WIDTH, height, dpi)
    x0 = _ML + 0.5 * (WIDTH - _ML - right - pw)
    y0 = _MB + _LEGEND_H
    ax = fig.add_axes(_frac(fig, x0, y0, pw, ph))
    cbar = _frac(fig, x0 + pw + 0.25, y0, 0.22, ph) if colorbar else None
    legend = (0.0, 0.0, 1.0, _LEGEND_H / height)
    return SpatialLayout(fig, (Plane(ax, 0, 1),), None, legend, cbar, lo, hi)


def _order(span: np.ndarray) -> tuple[int, int, int]:
    """Axes by decreasing span (ties: lower index first)."""
    big, mid, small = sorted(range(3), key=lambda i: (-span[i], i))
    return big, mid, small


def _layout_3d(
    lo: np.ndarray,
    hi: np.ndarray,
    top: float,
    right: float,
    colorbar: bool,
    view3d: bool,
    dpi: int,
) -> SpatialLayout:
    span = hi - lo
    big, mid, small = _order(span)
    wl, wm, hs = span[big], span[mid], span[small]
    room_w = WIDTH - 2 * _ML - right
    scale = min(room_w / (wl + wm), (_BLOCK_H - 2 * _MB) / (wm + hs))  # inches per unit
    block_w = 2 * _ML + scale * (wl + wm)
    block_h = 2 * _MB + scale * (wm + hs)
    beside = view3d and WIDTH - block_w - right >= 0.4 * WIDTH
    if beside:
        view_w = WIDTH - block_w - right
        height = top + max(block_h, _VIEW_MIN)
        bx, by = view_w, height - top - block_h
        view = (0.0, 0.0, view_w, height - top)
    else:
        view_h = _VIEW_H if view3d else 0.0
        height = top + view_h + block_h
        bx, by = 0.5 * (WIDTH - right - block_w), 0.0
        view = (0.0, block_h, WIDTH - right, view_h)
    fig = _new_figure(WIDTH, height, dpi)
    col_x = (bx + _ML, bx + 2 * _ML + scale * wl)
    row_y = (by + 2 * _MB + scale * hs, by + _MB)  # top row, bottom row
    cells = (
        ((0, 0), big, mid, wl, wm),
        ((1, 0), big, small, wl, hs),
        ((1, 1), mid, small, wm, hs),
    )
    planes = []
    for (r, c), h, v, w, ht in cells:
        ax = fig.add_axes(_frac(fig, col_x[c], row_y[r], scale * w, scale * ht))
        planes.append(Plane(ax, h, v))
    ax3 = fig.add_axes(_frac(fig, *view), projection="3d") if view3d else None
    free = _frac(
        fig, col_x[1] - _ML + 0.1, row_y[0] - _MB + 0.1, _ML + scale * wm, _MB + scale * wm
    )
    legend = (free[0], free[1], free[0] + free[2], free[1] + free[3])
    cbar = None
    if colorbar:
        cx = bx + block_w + 0.2
        cbar = _frac(fig, cx, by + _MB, 0.22, block_h - 2 * _MB + _MB)
    return SpatialLayout(fig, tuple(planes), ax3, legend, cbar, lo, hi)


def finish_planes(layout: SpatialLayout, labels: Sequence[str]) -> None:
    """Limits, equal aspect, axis labels, grid and size-aware tick locators of every panel."""
    from matplotlib.ticker import MaxNLocator

    fw, fh = layout.fig.get_size_inches()
    for p in layout.planes:
        ax = p.ax
        ax.set_xlim(layout.lo[p.h], layout.hi[p.h])
        ax.set_ylim(layout.lo[p.v], layout.hi[p.v])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(labels[p.h])
        ax.set_ylabel(labels[p.v])
        ax.grid(True, alpha=0.3)
        pos = ax.get_position()
        ax.xaxis.set_major_locator(MaxNLocator(max(2, int(pos.width * fw / 0.85))))
        ax.yaxis.set_major_locator(MaxNLocator(max(2, int(pos.height * fh / 0.42))))


def finish_view3d(layout: SpatialLayout, labels: Sequence[str], title: str | None = None) -> None:
    """Equal scale on the three axes of the 3-D view, a view across its longest extent,
    and at most three ticks on each axis (two on short ones)."""
    from matplotlib.ticker import MaxNLocator

    ax = layout.view3d
    if ax is None:
        return
    lo, hi = layout.lo, layout.hi
    span = hi - lo
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    # a flat or elongated box fills less of the axes than a cube: zoom in on it
    mid = float(np.sort(span)[1] / span.max())
    ax.set_box_aspect(tuple(float(v) for v in span), zoom=0.95 * (1.0 + 1.0 * (1.0 - mid)))
    ax.view_init(elev=20, azim=-28 if span[1] >= span[0] else -62)
    for axis, sp, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), span, labels, strict=True):
        axis.set_major_locator(MaxNLocator(3 if sp >= 0.5 * span.max() else 2))
        axis.set_label_text(name)
    ax.tick_params(labelsize=8, pad=1)
    # the zoom draws the box beyond the axes' aspect-fitted bounding box: do not clip the
    # data to it (every mark lies inside the box, the limits are the data's)
    for artist in (*ax.lines, *ax.collections, *ax.patches):
        artist.set_clip_on(False)
    if title:
        ax.text2D(0.01, 0.98, title, transform=ax.transAxes, fontsize=9, color="0.3", va="top")


def legend(layout: SpatialLayout, ax: Axes, *, fontsize: float = 8.5, **kw: Any) -> None:
    """One legend for the figure (handles of ``ax``): in the free cell of a 3-D figure,
    in the band below the panel of a 2-D one."""
    handles, labels = ax.get_legend_handles_labels()
    x0, y0, x1, y1 = layout.legend_box
    if len(layout.planes) == 1:
        layout.fig.legend(
            handles, labels, loc="center", bbox_to_anchor=(x0, y0, x1 - x0, y1 - y0),
            ncols=min(len(labels), 6), fontsize=fontsize, **kw,
        )  # fmt: skip
    else:
        layout.fig.legend(
            handles, labels, loc="upper left", bbox_to_anchor=(x0, y0, x1 - x0, y1 - y0),
            fontsize=fontsize, borderaxespad=0.0, **kw,
        )  # fmt: skip


def colorbar(layout: SpatialLayout, mappable: Any, label: str) -> Any:
    """A vertical colour bar in the band reserved by ``spatial_figure(colorbar=True)``."""
    if layout.cbar_rect is None:
        raise ValueError("the layout has no colour bar band (colorbar=True)")
    cax = layout.fig.add_axes(layout.cbar_rect)
    bar = layout.fig.colorbar(mappable, cax=cax)
    bar.set_label(label)
    return bar


def title(layout: SpatialLayout, text: str, fontsize: float = 12) -> None:
    """The figure title, in the band above the panels."""
    fh = layout.fig.get_size_inches()[1]
    layout.fig.suptitle(text, fontsize=fontsize, y=1.0 - 0.1 / fh, va="top")


def stack_panels(
    fig: Figure,
    n: int,
    *,
    top_in: float,
    gap_in: float,
    ratios: Sequence[float] | None = None,
    sharex: bool = False,
    margins_in: tuple[float, float, float] = (0.8, 0.15, 0.5),
) -> list[Axes]:
    """n panels stacked on fixed margins [in]: ``top_in`` above the first (its title and
    the figure's), ``gap_in`` between two (a title, tick labels), ``margins_in`` = (left:
    y ticks and label, right, bottom: x ticks and label); ``ratios`` their heights.

    Fixed margins rather than matplotlib's constrained layout, which lays all text out
    once more per draw (about a third of the cost of a figure of line plots).
    """
    width, height = fig.get_size_inches()
    left_in, right_in, bottom_in = margins_in
    mean_h = (height - top_in - bottom_in - (n - 1) * gap_in) / n
    grid = {
        "left": left_in / width,
        "right": 1.0 - right_in / width,
        "bottom": bottom_in / height,
        "top": 1.0 - top_in / height,
        "hspace": gap_in / mean_h,
    }
    axes = fig.subplots(n, 1, sharex=sharex, squeeze=False, height_ratios=ratios,
                        gridspec_kw=grid)  # fmt: skip
    return list(axes[:, 0])
