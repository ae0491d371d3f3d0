"""Figures of a learned DS: demonstrations, rollouts, GMM position ellipses and streamlines.

matplotlib is imported inside the functions (Agg canvas), never at import time.

- 2-D: one panel, sized to the data.
- 3-D: a 3-D view (demonstrations, rollouts, attractor) and the three plane projections
  on one scale (:mod:`vilcli.plots.layout`). Each projection shows the demonstrations,
  rollouts and ellipses projected onto the plane, and the streamlines of the in-plane
  components of f evaluated on the plane through the attractor (the third coordinate
  held at x*). Higher dimensions: the first three coordinates.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from vilcli.plots.marks import streamlines

if TYPE_CHECKING:
    from vilcli.data.demoset import DemoSet
    from vilcli.ds.model import DSModel


#: Panel side [in] from which ``plot_model`` draws its streamlines at full density (the
#: 2-D panels are larger; the short sides of the 3-D projections get fewer lines).
_FULL_DENSITY_IN = 4.0


def _ellipse_points(mean: np.ndarray, cov: np.ndarray, n: int = 60) -> np.ndarray:
    """(n, 2) points of the 1-standard-deviation ellipse of a 2-D Gaussian."""
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    ang = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(ang), np.sin(ang)])
    return (mean[:, None] + vec @ (np.sqrt(np.maximum(lam, 0.0))[:, None] * circle)).T


def _extent(points: np.ndarray, attractor: np.ndarray, pad: float = 0.15) -> np.ndarray:
    """(2, 2) [[lo1, hi1], [lo2, hi2]] box around points and attractor, padded."""
    pts = np.vstack([points, attractor[None, :]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi - lo, 1e-9 * max(1.0, float(np.max(np.abs(pts)))))
    span = np.maximum(span, 0.2 * span.max())
    return np.stack([lo - pad * span, hi + pad * span], axis=1)


@dataclass(frozen=True)
class PlaneStyle:
    """What :func:`draw_plane` draws besides the streamlines, and how densely.

    Attributes:
        grid: streamline grid resolution per side.
        density: streamline density (matplotlib ``streamplot``; cost grows as its square).
        ellipses: draw each component's 1-std position ellipse.
        legend: add a legend.
        labels: label the axes with coordinate names and units.
        demo_style: matplotlib line properties of the demonstrations (over the defaults).
        full_density_in: with a value, a panel side shorter than this many inches gets
            proportionally fewer streamlines across it (the lines keep the spacing they
            have on a panel of that size instead of crowding a small one; the cost of
            ``streamplot`` falls with it); None: ``density`` on every side.
    """

    grid: int = 80
    density: float = 1.1
    ellipses: bool = True
    legend: bool = True
    labels: bool = True
    demo_style: Mapping[str, Any] | None = None
    full_density_in: float | None = None


def draw_plane(
    ax: Any,
    model: DSModel,
    demos: DemoSet | None,
    axes: tuple[int, int] = (0, 1),
    *,
    style: PlaneStyle = PlaneStyle(),
    box: np.ndarray | None = None,
) -> None:
    """Draw demonstrations, ellipses and streamlines on one matplotlib Axes.

    Args:
        ax: a matplotlib Axes.
        model: the DS.
        demos: demonstrations to draw (positions [units]), or None.
        axes: the two coordinates forming the plane.
        style: the grid, density and the optional parts (see :class:`PlaneStyle`).
        box: (2, 2) [[lo_i, hi_i], [lo_j, hi_j]] region of the streamlines; the caller
            then sets the limits and aspect. Default: around the data, set here.
    """
    i, j = axes
    att = model.attractor
    pts = demos.x[:, [i, j]] if demos is not None else model.mu_x[:, [i, j]] + att[[i, j]]
    own_box = box is None
    box = _extent(pts, att[[i, j]]) if box is None else np.asarray(box, dtype=np.float64)
    _streamlines(ax, model, axes, box, style)
    line = {"color": "C0", "lw": 1.2, "alpha": 0.9}
    line.update(style.demo_style or {})
    if demos is not None:
        for n, sl in enumerate(demos.slices()):
            ax.plot(
                demos.x[sl, i],
                demos.x[sl, j],
                label="demonstrations" if n == 0 else None,
                **line,
            )
    if style.ellipses:
        idx = np.array([i, j])
        for k in range(model.K):
            e = _ellipse_points(model.mu_x[k, idx] + att[idx], model.cov_x[k][np.ix_(idx, idx)])
            ax.plot(e[:, 0], e[:, 1], color="C3", lw=1.0, label="GMM (1 std)" if k == 0 else None)
    ax.plot(att[i], att[j], marker="*", color="k", ms=10, ls="none", label="attractor")
    if own_box:
        ax.set_xlim(box[0])
        ax.set_ylim(box[1])
        ax.set_aspect("equal", adjustable="box")
    if style.labels:
        ax.set_xlabel(f"x{i + 1} [{model.units}]")
        ax.set_ylabel(f"x{j + 1} [{model.units}]")
    if style.legend:
        ax.legend(loc="best", fontsize="small", framealpha=0.8)


def _streamlines(
    ax: Any, model: DSModel, axes: tuple[int, int], box: np.ndarray, style: PlaneStyle
) -> None:
    """Streamlines of the in-plane components of f over ``box`` (2, 2) [units], evaluated
    on the plane through the attractor (the other coordinates held at x*)."""
    i, j = axes
    att = model.attractor
    g1 = np.linspace(box[0, 0], box[0, 1], style.grid)
    g2 = np.linspace(box[1, 0], box[1, 1], style.grid)
    mesh1, mesh2 = np.meshgrid(g1, g2)
    q = np.repeat(att[None, :], mesh1.size, axis=0)
    q[:, i] = mesh1.ravel()
    q[:, j] = mesh2.ravel()
    f = model.velocity(q)
    u = f[:, i].reshape(mesh1.shape)
    v = f[:, j].reshape(mesh1.shape)
    density: float | tuple[float, float] = style.density
    if style.full_density_in is not None:
        fw, fh = ax.figure.get_size_inches()
        pos = ax.get_position()
        sides = (pos.width * fw, pos.height * fh)
        density = tuple(style.density * min(1.0, s / style.full_density_in) for s in sides)
    streamlines(ax, g1, g2, u, v, density=density, color="0.6", linewidth=0.6, arrowsize=0.7)
    ax.plot([], [], color="0.6", lw=0.8, label="learned DS (streamlines)")


def _rollouts(model: DSModel, demos: DemoSet | None) -> list[np.ndarray]:
    """Rollouts of the DS from each demonstration's start (dt = 0.01 s, within 0.1 % of the
    demonstrations' extent of the attractor, at most 60 s); none without demonstrations."""
    if demos is None:
        return []
    extent = float(np.max(np.ptp(demos.x, axis=0)))
    roll = model.rollout(demos.start_points(), dt=0.01, tol=1e-3 * max(extent, 1e-12))
    return [roll.x[sl] for sl in roll.slices()]


def plot_model(
    model: DSModel,
    demos: DemoSet | None,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    grid: int = 80,
    dpi: int = 120,
) -> None:
    """Write a PNG of the model: demonstrations, rollouts of the DS from their starts, GMM
    ellipses (1 std), streamlines (see the module docstring)."""
    from vilcli.plots import layout as lay

    if model.d < 2:
        raise ValueError("plot_model needs a model of dimension >= 2")
    k = min(model.d, 3)
    att = model.attractor
    rolls = _rollouts(model, demos)
    std = np.sqrt(np.diagonal(model.cov_x, axis1=1, axis2=2))
    mu = model.mu_x + att
    data = [mu + std, mu - std, att[None, :], *rolls] + ([demos.x] if demos is not None else [])
    lo, hi = lay.bounds([a[:, :k] for a in data])
    layout = lay.spatial_figure(lo, hi, dpi=dpi)
    for plane in layout.planes:
        box = np.array([[lo[plane.h], hi[plane.h]], [lo[plane.v], hi[plane.v]]])
        draw_plane(plane.ax, model, demos, (plane.h, plane.v),
                   style=PlaneStyle(grid=grid, legend=False, labels=False,
                                    full_density_in=_FULL_DENSITY_IN), box=box)  # fmt: skip
        for n, r in enumerate(rolls):
            plane.ax.plot(r[:, plane.h], r[:, plane.v], color="C1", lw=1.3, ls="--",
                          label="rollouts of the DS (dt = 0.01 s)" if n == 0 else None)  # fmt: skip
    if layout.view3d is not None:
        _view3d(layout.view3d, model, demos, rolls)
    labels = [f"x{i + 1} [{model.units}]" for i in range(k)]
    lay.finish_planes(layout, labels)
    lay.finish_view3d(layout, labels, "3-D view (one scale on all axes)")
    lay.legend(layout, layout.planes[0].ax)
    what = "streamlines on the planes through the attractor" if k == 3 else "streamlines"
    lay.title(layout, f"{title or f'learned DS, K = {model.K}'}: {what}")
    from vilcli.plots.save import save_png

    save_png(layout.fig, path, dpi)


def _view3d(ax: Any, model: DSModel, demos: DemoSet | None, rolls: list[np.ndarray]) -> None:
    """Demonstrations, rollouts and the attractor in the 3-D view."""
    if demos is not None:
        for sl in demos.slices():
            ax.plot(*(demos.x[sl, i] for i in range(3)), color="C0", lw=1.0)
    for r in rolls:
        ax.plot(r[:, 0], r[:, 1], r[:, 2], color="C1", lw=1.3, ls="--")
    att = model.attractor
    ax.scatter([att[0]], [att[1]], [att[2]], marker="*", color="k", s=100)
