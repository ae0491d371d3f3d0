"""Figures of the variable stiffness (paper Fig. 1, Fig. 2a-c, Fig. 3c-d).

Every function takes arrays or records and an output path, writes one PNG atomically and
returns its path. matplotlib is imported inside the functions and only its object API
(``Figure`` + the Agg canvas) is used: no pyplot state, no backend switching.

Geometry (Fig. 2a-c): 2-D data get one panel; 3-D data a large 3-D view and the three
plane projections on one scale (:mod:`vilcli.plots.layout`). An ellipsoid is projected as
its shadow on the plane, the ellipse of the 2x2 sub-block of its shape matrix (for a
covariance: the marginal covariance). Ellipses along a motion are placed sparsely
(:func:`vilcli.plots.marks.sparse`): one is drawn only where it keeps clear of those
already drawn, so each can be read. Lengths are in ``unit`` (the demonstrations' length
unit). A stiffness with [s_min, s_max] = [0, 1] is the paper's normalised stiffness
(Fig. 3d, :meth:`StiffnessParams.normalised`) and is labelled dimensionless; any other in
N/m.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from vilcli.impedance.field import GMMLike, StiffnessField
from vilcli.impedance.mapping import (
    Center,
    StiffnessParams,
    jump_warning,
    jumps,
    stiffness_of_sigma,
    tanh_branch,
)
from vilcli.plots import layout as lay
from vilcli.plots.marks import (
    along,
    ellipse,
    ellipsoid_mesh,
    ends_first,
    halo_effect,
    path_length,
    sparse,
    strokes,
)
from vilcli.plots.marks import y_scale as _y_scale

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from vilcli.data.demoset import DemoSet
    from vilcli.ds.model import DSModel
    from vilcli.impedance.field import StiffnessEval
    from vilcli.impedance.learn import StiffnessResult, TimeStiffnessResult
    from vilcli.impedance.variability import AcrossMotionField

__all__ = [
    "FIGURES",
    "TIME_FIGURES",
    "figure_files",
    "plot_demos_gmm",
    "plot_motion_sigma",
    "plot_sigma_eigvals",
    "plot_stiffness_curve",
    "plot_stiffness_eigvals",
    "plot_stiffness_map",
    "stiffness_figures",
    "stiffness_unit",
]

PathLike = str | os.PathLike[str]
Normalisation = Literal["none", "unit", "ratio"]

#: The figures of ``vil stiffness --plots``: short name -> file name part.
FIGURES: dict[str, str] = {
    "fig1": "fig1-stiffness-curve",
    "fig2a": "fig2a-demos-gmm",
    "fig2b": "fig2b-motion-sigma",
    "fig2c": "fig2c-stiffness",
    "fig3c": "fig3c-sigma-eigenvalues",
    "fig3d": "fig3d-stiffness-eigenvalues",
}
#: The figures of a time-indexed stiffness (K(t) is no field of x: no 2b, 2c).
TIME_FIGURES = ("fig1", "fig2a", "fig3c", "fig3d")

_DEMO_COLOR = "0.15"
_PATH_COLOR = "tab:blue"
_DPI = 120
#: Candidate positions per path for the sparse ellipses.
_CANDIDATES = 240


# =========================================================================== helpers
def _figure(figsize: tuple[float, float], constrained: bool = True) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, dpi=_DPI, layout="constrained" if constrained else None)


def _save(fig: Figure, path: PathLike) -> Path:
    """Render to PNG in memory, then write atomically."""
    from vilcli.plots.save import save_png

    return save_png(fig, path, _DPI)


def stiffness_unit(params: StiffnessParams) -> str:
    """``"N/m"``, or ``""`` for the normalised stiffness ([s_min, s_max] = [0, 1])."""
    return "" if (params.s_min, params.s_max) == (0.0, 1.0) else "N/m"


def _with_unit(value: str, unit: str) -> str:
    return f"{value} {unit}" if unit else value


def _axis_unit(unit: str) -> str:
    return f"[{unit}]" if unit else "(dimensionless)"


def _as_paths(paths: np.ndarray | Sequence[np.ndarray], d: int | None = None) -> list[np.ndarray]:
    """A list of (M_n, d) float arrays from one (M, d) array or a sequence of them."""
    seq: list[Any] = [paths] if isinstance(paths, np.ndarray) and paths.ndim == 2 else list(paths)
    out = [np.asarray(p, dtype=np.float64) for p in seq]
    if not out:
        raise ValueError("no paths to plot")
    dim = out[0].shape[1] if d is None else d
    for p in out:
        if p.ndim != 2 or p.shape[1] != dim or p.shape[0] == 0:
            raise ValueError(f"each path must have shape (M, {dim}), got {p.shape}")
    if dim not in (2, 3):
        raise ValueError(f"figures are drawn for d = 2 or 3, got d = {dim}")
    return out


def _labels(d: int, unit: str) -> list[str]:
    return [f"$x_{i + 1}$ [{unit}]" for i in range(d)]


def _gmm_arrays(gmm: GMMLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    priors = np.asarray(gmm.priors, dtype=np.float64)
    att = np.asarray(gmm.attractor, dtype=np.float64)
    mu = np.asarray(gmm.mu_x, dtype=np.float64) + att
    cov = np.asarray(gmm.cov_x, dtype=np.float64)
    return priors, mu, cov, att


def _lines(layout: lay.SpatialLayout, paths: Sequence[np.ndarray], label: str, **kw: Any) -> None:
    """Draw paths on every panel (labelled once) and in the 3-D view."""
    for plane in layout.planes:
        for n, p in enumerate(paths):
            plane.ax.plot(p[:, plane.h], p[:, plane.v], label=label if n == 0 else None, **kw)
    if layout.view3d is not None:
        for p in paths:
            layout.view3d.plot(p[:, 0], p[:, 1], p[:, 2], **kw)


def _attractor(layout: lay.SpatialLayout, att: np.ndarray, **kw: Any) -> None:
    style = {"marker": "*", "color": "k", "ms": 13, "ls": "none", **kw}
    for plane in layout.planes:
        plane.ax.plot(att[plane.h], att[plane.v], label="attractor x*", **style)
    if layout.view3d is not None:
        layout.view3d.scatter([att[0]], [att[1]], [att[2]], marker="*", color="k", s=120)


def _shadows(
    layout: lay.SpatialLayout,
    centers: np.ndarray,
    shapes: np.ndarray,
    colors: Sequence[Any],
    label: str | None,
    **kw: Any,
) -> None:
    """Each ellipsoid's shadow on every panel, and its wireframe in the 3-D view."""
    for plane in layout.planes:
        ix = np.ix_([plane.h, plane.v], [plane.h, plane.v])
        for n, (c, m) in enumerate(zip(centers, shapes, strict=True)):
            ellipse(
                plane.ax, c[[plane.h, plane.v]], m[ix], edgecolor=colors[n],
                label=label if n == 0 else None, **kw,
            )  # fmt: skip
    if layout.view3d is not None:
        for n, (c, m) in enumerate(zip(centers, shapes, strict=True)):
            xs, ys, zs = ellipsoid_mesh(c, m, n=14)
            layout.view3d.plot_wireframe(xs, ys, zs, color=colors[n], lw=0.5, alpha=0.6)


def _finish(
    layout: lay.SpatialLayout, labels: list[str], title: str, legend_ax: Any, **legend_kw: Any
) -> None:
    lay.finish_planes(layout, labels)
    lay.finish_view3d(layout, labels, "3-D view (one scale on all axes)")
    lay.legend(layout, legend_ax, **legend_kw)
    lay.title(layout, title, fontsize=11.5)


# =========================================================================== Fig. 1
def _curve(ax: Any, params: StiffnessParams, center: Center, sig: np.ndarray, unit: str) -> None:
    """One reading of the centre c: eq. 10, the tanh branch continued, the jumps."""
    styles = {
        "paper": ("tab:red", "c = (σmax − σmin)/2"),
        "midpoint": ("tab:blue", "c = (σmax + σmin)/2"),
    }
    p = replace(params, center=center)
    s_span = params.s_max - params.s_min
    color, formula = styles[center]
    used = ", in use" if center == params.center else ""
    j_lo, j_hi = jumps(p)
    label = (
        f"{center}: {formula} = {p.c:g}{used}; jumps "
        f"{_with_unit(f'{j_lo:.3g}', unit)} ({100 * j_lo / s_span:.2g} %) at σmin, "
        f"{_with_unit(f'{j_hi:.3g}', unit)} ({100 * j_hi / s_span:.2g} %) at σmax"
    )
    ax.plot(sig, stiffness_of_sigma(sig, p), color=color, lw=2.2, label=label)
    ax.plot(sig, tanh_branch(sig, p), color=color, lw=1.0, ls=":", alpha=0.8)
    ax.axvline(p.c, color=color, lw=0.8, ls="--", alpha=0.6)
    ends = ((params.sigma_min, params.s_max, j_lo), (params.sigma_max, params.s_min + j_hi, j_hi))
    for s_at, top, jump in ends:
        ax.plot([s_at, s_at], [top - jump, top], color=color, lw=5, alpha=0.45)
        if jump > 0.01 * s_span:
            ax.annotate(
                _with_unit(f"jump {jump:.3g}", unit),
                xy=(s_at, top - 0.5 * jump),
                xytext=(14, 0),
                textcoords="offset points",
                color=color,
                fontsize=9,
                va="center",
                arrowprops={"arrowstyle": "-", "color": color, "lw": 0.8},
            )


def plot_stiffness_curve(
    params: StiffnessParams,
    path: PathLike,
    *,
    sigma_range: tuple[float, float] | None = None,
) -> Path:
    """Fig. 1: s(sigma) of eq. 10-11 for ``params``, with both readings of the centre c.

    Solid: eq. 10 (saturated outside [sigma_min, sigma_max]); dotted: the tanh branch
    continued past the ends, so the jumps show; thick bars mark each jump, whose size is
    given in the legend (and next to the bar when above 1 % of s_max - s_min).

    Args:
        params: stiffness parameters (its ``center`` is marked as the one in use).
        path: output PNG.
        sigma_range: x-axis range of rescaled sigma (default: the interval +- 25 %).
    """
    unit = stiffness_unit(params)
    fig = _figure((9.0, 6.4))
    ax = fig.add_subplot(1, 1, 1)
    span = params.sigma_max - params.sigma_min
    s_span = params.s_max - params.s_min
    lo, hi = sigma_range or (params.sigma_min - 0.25 * span, params.sigma_max + 0.25 * span)
    sig = np.linspace(lo, hi, 1201)
    centers: tuple[Center, ...] = ("paper", "midpoint")
    for center in centers:
        _curve(ax, params, center, sig, unit)
    for s_at, name in ((params.sigma_min, "σmin"), (params.sigma_max, "σmax")):
        ax.axvline(s_at, color="0.3", lw=1.0)
        ax.text(s_at, params.s_max + 0.05 * s_span, f"{name} = {s_at:g}", ha="center", fontsize=9)
    for s_val in (params.s_min, params.s_max):
        ax.axhline(s_val, color="0.6", lw=0.8, ls="--")
    ax.set_xlim(lo, hi)
    ax.set_ylim(params.s_min - 0.08 * s_span, params.s_max + 0.14 * s_span)
    ax.set_xlabel("rescaled standard deviation σ_i (dimensionless)")
    ax.set_ylabel(f"stiffness eigenvalue s_i {_axis_unit(unit)}")
    warn = " (jump > 1 % with the centre in use)" if jump_warning(params) else ""
    ax.set_title(
        f"Eq. 10-11: s_min = {_with_unit(f'{params.s_min:g}', unit)}, "
        f"s_max = {_with_unit(f'{params.s_max:g}', unit)}, k0 = {params.k0:g}{warn}",
        fontsize=11,
    )
    fig.legend(
        loc="outside lower center",
        ncols=1,
        fontsize=8.5,
        title="solid: eq. 10   dotted: tanh branch continued   dashed: centre c",
        title_fontsize=8.5,
    )
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


# =========================================================================== Fig. 2a
def plot_demos_gmm(
    demos: Sequence[np.ndarray],
    gmm: GMMLike,
    path: PathLike,
    *,
    unit: str = "m",
) -> Path:
    """Fig. 2a: demonstrations with the GMM position covariances as 1-std ellipses.

    Args:
        demos: N arrays (M_n, d) of positions, demonstrations' frame [unit].
        gmm: anything with ``priors``, ``mu_x`` (attractor frame), ``cov_x``, ``attractor``
            (a :class:`~vilcli.impedance.field.StiffnessField` or the DS model).
        path: output PNG.
        unit: length unit for the axis labels.
    """
    from matplotlib import colormaps

    priors, mu, cov, att = _gmm_arrays(gmm)
    d = att.size
    demo_list = _as_paths(demos, d)
    std = np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
    lo, hi = lay.bounds([*demo_list, mu + std, mu - std, att[None, :]])
    layout = lay.spatial_figure(lo, hi, dpi=_DPI)
    colors = colormaps["tab10"](np.arange(len(priors)) % 10)
    weights = priors / priors.sum()
    _lines(layout, demo_list, "demonstrations", color=_DEMO_COLOR, lw=1.0)
    for plane in layout.planes:
        ix = np.ix_([plane.h, plane.v], [plane.h, plane.v])
        for k in range(len(priors)):
            ellipse(
                plane.ax, mu[k, [plane.h, plane.v]], cov[k][ix], facecolor=colors[k],
                edgecolor=colors[k], alpha=0.35, lw=1.5, label=f"Σ{k + 1}, π = {weights[k]:.2f}",
            )  # fmt: skip
            plane.ax.plot(mu[k, plane.h], mu[k, plane.v], "+", color=colors[k], ms=9, mew=2)
    if layout.view3d is not None:
        for k in range(len(priors)):
            xs, ys, zs = ellipsoid_mesh(mu[k], cov[k])
            layout.view3d.plot_wireframe(xs, ys, zs, color=colors[k], lw=0.6, alpha=0.7)
    _attractor(layout, att)
    title = "Demonstrations and GMM position covariances Σk (1-std ellipses)"
    if d == 3:
        title += "; projections are the ellipsoids' shadows"
    _finish(layout, _labels(d, unit), title, layout.planes[0].ax)
    return _save(layout.fig, path)


# =========================================================================== Fig. 2b
def _size_colors(values: np.ndarray, cmap: str) -> tuple[list[Any], Any]:
    """Colours of ``values`` on ``cmap`` (log scale when they span a decade) and the
    mappable for the colour bar."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, LogNorm, Normalize

    from vilcli.plots.marks import decades

    lo, hi = float(values.min()), float(values.max())
    if hi <= lo:
        lo, hi = lo * 0.9, hi * 1.1 + 1e-300
    norm: Any = LogNorm(lo, hi) if decades(values) >= 1.0 else Normalize(lo, hi)
    # the map's light end would vanish on white: stop at 85 %
    cm = ListedColormap(colormaps[cmap](np.linspace(0.0, 0.85, 256)))
    mappable = ScalarMappable(norm=norm, cmap=cm)
    return [mappable.to_rgba(v) for v in values], mappable


def plot_motion_sigma(
    paths: np.ndarray | Sequence[np.ndarray],
    field: StiffnessField | AcrossMotionField,
    path: PathLike,
    *,
    n_ellipses: int = 16,
    demos: Sequence[np.ndarray] | None = None,
    unit: str = "m",
) -> Path:
    """Fig. 2b: the GMR motion with Sigma_x(x) as 1-std ellipses along it.

    The ellipses are placed sparsely along the motion (the first path first): at least
    1/(n_ellipses - 1) of the longest path apart, and only where one keeps clear of the
    others. Their colour gives their largest standard deviation, so they can be seen to
    shrink where the demonstrations agree.

    Args:
        paths: rollout path(s) of the learned DS, (M, d) or a list of them [unit].
        field: the stiffness field (gives Sigma_x of eq. 7).
        path: output PNG.
        n_ellipses: the most ellipses along one path.
        demos: optional demonstrations, drawn faintly for context.
        unit: length unit for the axis labels.
    """
    d = field.d
    path_list = _as_paths(paths, d)
    demo_list = _as_paths(demos, d) if demos else []
    cands, which = along(path_list, _CANDIDATES)
    cands = cands[ends_first(which)]
    sig_all = field.sigma_x(cands)
    step = max(path_length(p) for p in path_list) / max(n_ellipses - 1, 1)
    idx = sparse(cands, sig_all, gap=0.55, min_dist=step, max_n=n_ellipses * len(path_list))
    pts, sig = cands[idx], sig_all[idx]
    std = np.sqrt(np.diagonal(sig, axis1=1, axis2=2))
    largest = np.sqrt(np.linalg.eigvalsh(sig)[:, -1])
    lo, hi = lay.bounds([*path_list, *demo_list, pts + std, pts - std])
    layout = lay.spatial_figure(lo, hi, colorbar=True, dpi=_DPI)
    colors, mappable = _size_colors(largest, "plasma")
    _lines(layout, demo_list, "demonstrations", color="0.6", lw=0.8)
    for plane in layout.planes:
        ix = np.ix_([plane.h, plane.v], [plane.h, plane.v])
        for n, (p, m) in enumerate(zip(pts, sig, strict=True)):
            ellipse(
                plane.ax, p[[plane.h, plane.v]], m[ix], facecolor=(*colors[n][:3], 0.12),
                edgecolor=colors[n], lw=1.4, label="Σx(x), 1 std" if n == 0 else None,
            )  # fmt: skip
    if layout.view3d is not None:
        for p, m, c in zip(pts, sig, colors, strict=True):
            xs, ys, zs = ellipsoid_mesh(p, m, n=14)
            layout.view3d.plot_wireframe(xs, ys, zs, color=c, lw=0.5, alpha=0.6)
    _lines(layout, path_list, "GMR motion", color=_PATH_COLOR, lw=2.0)
    for plane in layout.planes:
        starts = np.array([q[0] for q in path_list])
        plane.ax.plot(starts[:, plane.h], starts[:, plane.v], "o", color=_PATH_COLOR, ms=5,
                      label="start")  # fmt: skip
    _attractor(layout, field.attractor)
    lay.colorbar(layout, mappable, f"largest standard deviation of Σx(x) [{unit}]")
    title = "GMR motion and the regression covariance Σx(x) of eq. 7 (1-std ellipses)"
    _finish(layout, _labels(d, unit), title, layout.planes[0].ax)
    return _save(layout.fig, path)


# =========================================================================== Fig. 2c
def _slice_points(
    layout: lay.SpatialLayout, plane: lay.Plane, through: np.ndarray, n_h: int, n_v: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid on the plane of ``plane`` through ``through`` (the other coordinate fixed):
    (h values (n_h,), v values (n_v,), points (n_v * n_h, d))."""
    lo, hi = layout.lo, layout.hi
    gh = np.linspace(lo[plane.h], hi[plane.h], n_h)
    gv = np.linspace(lo[plane.v], hi[plane.v], n_v)
    mh, mv = np.meshgrid(gh, gv)
    pts = np.tile(through, (mh.size, 1))
    pts[:, plane.h] = mh.ravel()
    pts[:, plane.v] = mv.ravel()
    return gh, gv, pts


def _stroke_vectors(ev: StiffnessEval, plane: lay.Plane, params: StiffnessParams, half: float):
    """Half-segments along the compliant direction (the eigenvector of the smallest s),
    projected onto the plane, of length ``half`` x the anisotropy (s_1 - s_d)/(s_max - s_min)."""
    vec = np.asarray(ev.eigvecs)[:, :, -1][:, [plane.h, plane.v]]
    s = np.asarray(ev.s)
    aniso = (s[:, 0] - s[:, -1]) / (params.s_max - params.s_min)
    aniso = np.where(aniso >= 0.05, aniso, 0.0)
    return half * aniso[:, None] * vec


def _background(
    layout: lay.SpatialLayout,
    field: StiffnessField | AcrossMotionField,
    through: np.ndarray,
    grid: int,
) -> Any:
    """Each panel: the smallest stiffness eigenvalue on its plane through ``through``, and
    the compliant direction as short strokes on a coarse grid. Returns the colour mesh."""
    p = field.params
    fw = layout.fig.get_size_inches()[0]
    mesh = None
    for plane in layout.planes:
        span_h = layout.hi[plane.h] - layout.lo[plane.h]
        span_v = layout.hi[plane.v] - layout.lo[plane.v]
        n_v = max(8, round(grid * span_v / span_h))
        gh, gv, pts = _slice_points(layout, plane, through, grid, n_v)
        smallest = field.evaluate(pts).s[:, -1].reshape(len(gv), len(gh))
        mesh = plane.ax.pcolormesh(
            gh, gv, smallest, cmap="viridis", vmin=p.s_min, vmax=p.s_max, shading="auto",
            rasterized=True,
        )  # fmt: skip
        width_in = plane.ax.get_position().width * fw
        step = span_h / max(4, int(width_in / 0.3))
        ch = np.arange(layout.lo[plane.h] + 0.5 * step, layout.hi[plane.h], step)
        cv = np.arange(layout.lo[plane.v] + 0.5 * step, layout.hi[plane.v], step)
        mh, mv = np.meshgrid(ch, cv)
        cpts = np.tile(through, (mh.size, 1))
        cpts[:, plane.h], cpts[:, plane.v] = mh.ravel(), mv.ravel()
        vec = _stroke_vectors(field.evaluate(cpts), plane, p, 0.42 * step)
        label = "compliant direction (length: anisotropy)"
        strokes(plane.ax, cpts[:, [plane.h, plane.v]], vec, lw=1.0, label=label)
    return mesh


def _slice_notes(layout: lay.SpatialLayout, through: np.ndarray, unit: str) -> None:
    """For 3-D data: which slice each panel's background shows, inside the panel."""
    if len(layout.planes) == 1:
        return
    for plane in layout.planes:
        (k,) = {0, 1, 2} - {plane.h, plane.v}
        plane.ax.text(
            0.01, 0.97, f"background: slice x{k + 1} = {through[k]:.3g} {unit}",
            transform=plane.ax.transAxes, ha="left", va="top", fontsize=7.5,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
        )  # fmt: skip


def plot_stiffness_map(
    paths: np.ndarray | Sequence[np.ndarray],
    field: StiffnessField | AcrossMotionField,
    path: PathLike,
    *,
    n_ellipses: int = 12,
    grid: int = 160,
    demos: Sequence[np.ndarray] | None = None,
    unit: str = "m",
) -> Path:
    """Fig. 2c: stiffness ellipses along the motion over a map of the smallest eigenvalue.

    Each ellipse has semi-axes alpha * s_i along the stiffness eigenvectors, with one
    alpha [unit per N/m] for the whole figure, chosen so that an s_max semi-axis is 45 %
    of 1/(n_ellipses - 1) of the longest path (stated in the title); ellipses are placed
    sparsely (as in Fig. 2b). The colour map is min_i s_i(x), the stiffness in the most
    compliant direction, on a grid over the figure's region, with that direction as short
    white strokes (their length is the anisotropy (s_max(x) - s_min(x))/(s_max - s_min):
    no stroke where K is nearly isotropic). For 3-D data each panel's background is a slice
    through the mean of the motion (named in the panel); the ellipses are shadows.

    Args:
        paths: rollout path(s), (M, d) or a list of them [unit].
        field: the stiffness field.
        path: output PNG.
        n_ellipses: the most ellipses along one path.
        grid: grid points along the longer axis of each panel's colour map.
        demos: optional demonstrations, drawn faintly for context.
        unit: length unit for the axis labels.
    """
    d = field.d
    p = field.params
    s_unit = stiffness_unit(p)
    path_list = _as_paths(paths, d)
    demo_list = _as_paths(demos, d) if demos else []
    cands, which = along(path_list, _CANDIDATES)
    cands = cands[ends_first(which)]
    ev_all = field.evaluate(cands)
    step = max(max(path_length(q) for q in path_list) / max(n_ellipses - 1, 1), 1e-12)
    alpha = 0.45 * step / p.s_max
    shapes_all = np.einsum("pij,pjk->pik", ev_all.K, ev_all.K) * alpha**2
    idx = sparse(cands, shapes_all, gap=1.0, min_dist=step, max_n=n_ellipses * len(path_list))
    pts, shapes = cands[idx], shapes_all[idx]
    reach = alpha * p.s_max
    lo, hi = lay.bounds([*path_list, *demo_list, pts + reach, pts - reach])
    layout = lay.spatial_figure(lo, hi, colorbar=True, title_lines=2, dpi=_DPI)
    through = np.vstack(path_list).mean(axis=0)
    mesh = _background(layout, field, through, grid)
    _lines(layout, demo_list, "demonstrations", color="0.85", lw=0.7, alpha=0.8)
    _lines(layout, path_list, "GMR motion", color="tab:red", lw=1.6)
    smallest = np.asarray(ev_all.s)[idx, -1]
    colors = [mesh.to_rgba(v) for v in smallest] if d == 3 else ["white"] * len(pts)
    _shadows(layout, pts, shapes, ["white"] * len(pts), "stiffness ellipse", facecolor="none",
             lw=1.6, path_effects=halo_effect(1.6))  # fmt: skip
    if layout.view3d is not None:
        for c, m, col in zip(pts, shapes, colors, strict=True):
            xs, ys, zs = ellipsoid_mesh(c, m, n=14)
            layout.view3d.plot_wireframe(xs, ys, zs, color=col, lw=0.6, alpha=0.9)
    _attractor(layout, field.attractor, mec="w")
    _slice_notes(layout, through, unit)
    lay.colorbar(layout, mesh, f"smallest stiffness eigenvalue min_i s_i {_axis_unit(s_unit)}")
    per = f"{unit} per {s_unit}" if s_unit else unit
    scale = (
        f"α = {alpha:.3g} {per}: s_max = {_with_unit(f'{p.s_max:g}', s_unit)} ↔ "
        f"{alpha * p.s_max:.3g} {unit}"
    )
    if d == 3:
        scale += "; 3-D view: ellipsoids coloured by their smallest s_i"
    title = (
        "Stiffness along the motion: ellipses with semi-axes α s_i along the eigenvectors "
        f"of K, over the smallest eigenvalue\n({scale})"
    )
    # white marks: a grey legend box so that their handles show
    _finish(layout, _labels(d, unit), title, layout.planes[0].ax, facecolor="0.72")
    return _save(layout.fig, path)


# =========================================================================== Fig. 3c-d
def _time_axis(n: int, dt: float | None) -> tuple[np.ndarray, str]:
    if dt is None:
        return np.arange(n, dtype=np.float64), "rollout step"
    return dt * np.arange(n, dtype=np.float64), "time [s]"


def _eigen_panels(
    t: np.ndarray,
    values: np.ndarray,
    ylabel: Callable[[int], str],
    color: str,
    xlabel: str,
    title: str,
    y_range: tuple[float, float] | None = None,
) -> Figure:
    """One panel per column of ``values`` (T, d) over ``t``; log y where a column spans a
    decade or more (its scale is named on the panel)."""
    d = values.shape[1]
    fig = _figure((8.0, 1.2 + 2.0 * d), constrained=False)
    axes = lay.stack_panels(
        fig, d, top_in=0.45, gap_in=0.3, sharex=True, margins_in=(0.9, 0.2, 0.55)
    )
    for i, ax in enumerate(axes):
        ax.plot(t, values[:, i], color=color, lw=1.8)
        ax.set_ylabel(ylabel(i))
        ax.grid(True, which="both", alpha=0.3)
        scale = _y_scale(ax, values[:, i])
        if scale == "linear":
            if y_range is not None:
                ax.set_ylim(*y_range)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
        else:
            ax.text(0.995, 0.94, f"{scale} scale", transform=ax.transAxes, ha="right",
                    va="top", fontsize=8, color="0.35")  # fmt: skip
    axes[-1].set_xlabel(xlabel)
    fig.suptitle(title, fontsize=10.5)
    return fig


def plot_sigma_eigvals(
    eigvals: np.ndarray,
    path: PathLike,
    *,
    dt: float | None = None,
    unit: str = "m",
) -> Path:
    """Fig. 3c: eigenvalues lambda_i of Sigma_x along a rollout, one panel each.

    A panel whose values span a decade or more has a log y axis.

    Args:
        eigvals: (T, d) eigenvalues, ascending along axis 1 (``StiffnessEval.eigvals``)
            [unit^2].
        path: output PNG.
        dt: rollout time step [s]; the x axis is time if given, else the step index.
        unit: length unit (the eigenvalues are in unit^2).
    """
    lam = np.asarray(eigvals, dtype=np.float64)
    if lam.ndim != 2 or lam.shape[0] == 0:
        raise ValueError(f"eigvals must have shape (T, d), got {lam.shape}")
    t, xlabel = _time_axis(lam.shape[0], dt)
    fig = _eigen_panels(
        t, lam, lambda i: f"λ_{i + 1} [{unit}²]", "tab:purple", xlabel,
        "Eigenvalues of Σx along the rollout (λ_1 ≤ … ≤ λ_d)",
    )  # fmt: skip
    return _save(fig, path)


def plot_stiffness_eigvals(
    s: np.ndarray,
    params: StiffnessParams,
    path: PathLike,
    *,
    dt: float | None = None,
    normalise: Normalisation = "none",
) -> Path:
    """Fig. 3d: stiffness eigenvalues along a rollout, one panel each.

    ``normalise="none"`` (default) plots s_i as they are: in N/m, or dimensionless for
    the normalised stiffness [s_min, s_max] = [0, 1], which is the paper's Fig. 3d.
    ``"unit"`` plots (s - s_min) / (s_max - s_min); that is exactly eq. 10 recomputed with
    [0, 1] and k0 scaled by 1 / s_max (:meth:`StiffnessParams.normalised`).
    ``"ratio"`` plots s / s_max (in [s_min / s_max, 1]). A panel whose values span a
    decade or more has a log y axis.

    Args:
        s: (T, d) stiffness eigenvalues (``StiffnessEval.s``; s_i belongs to the
            direction of lambda_i).
        params: the parameters that produced ``s``.
        path: output PNG.
        dt: rollout time step [s]; the x axis is time if given, else the step index.
        normalise: ``"none"``, ``"unit"`` or ``"ratio"``.
    """
    sv = np.asarray(s, dtype=np.float64)
    if sv.ndim != 2 or sv.shape[0] == 0:
        raise ValueError(f"s must have shape (T, d), got {sv.shape}")
    unit = stiffness_unit(params)
    if normalise == "none":
        y, what, y_lo, y_hi = sv, "s_i", params.s_min, params.s_max
    elif normalise == "unit":
        y = (sv - params.s_min) / (params.s_max - params.s_min)
        what, y_lo, y_hi, unit = "(s_i − s_min)/(s_max − s_min)", 0.0, 1.0, ""
    elif normalise == "ratio":
        y, what, unit = sv / params.s_max, "s_i / s_max", ""
        y_lo, y_hi = params.s_min / params.s_max, 1.0
    else:
        raise ValueError(f"normalise must be 'none', 'unit' or 'ratio', got {normalise!r}")
    t, xlabel = _time_axis(sv.shape[0], dt)
    pad = 0.05 * (y_hi - y_lo)
    rng = _with_unit(f"s in [{params.s_min:g}, {params.s_max:g}]", stiffness_unit(params))
    title = (
        f"Stiffness eigenvalues along the rollout: {what} {_axis_unit(unit)}\n"
        f"(s_i in the direction of λ_i; {rng})"
    )
    fig = _eigen_panels(
        t, y, lambda i: f"s_{i + 1} {_axis_unit(unit)}", "tab:green", xlabel, title,
        (y_lo - pad, y_hi + pad),
    )  # fmt: skip
    return _save(fig, path)


# =========================================================================== all of them
def figure_files(stem: str, selection: Sequence[str] | None = None) -> list[str]:
    """File names ``stiffness_figures`` writes for ``stem`` and a selection of FIGURES keys."""
    keys = list(FIGURES) if selection is None else list(selection)
    unknown = [k for k in keys if k not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure(s) {', '.join(unknown)} (known: {', '.join(FIGURES)})")
    return [f"{stem}-{FIGURES[k]}.png" for k in FIGURES if k in keys]


def stiffness_figures(
    model: DSModel,
    demos: DemoSet,
    result: StiffnessResult | TimeStiffnessResult,
    folder: Path,
    stem: str,
    selection: Sequence[str] | None = None,
) -> list[Path]:
    """Write the figures (all, or the ``selection`` of FIGURES keys) as
    ``folder/<stem>-<figure>.png``; return the paths.

    2b and 2c draw every rollout; 3c and 3d the one from the first demonstration's start.
    A time-indexed stiffness (no field of x) has no 2b and 2c: :data:`TIME_FIGURES`.
    """
    unit = demos.units
    demo_paths = [demos.x[sl] for sl in demos.slices()]
    roll = result.rollout
    paths = [roll.x[sl] for sl in roll.slices()]
    first = roll.slices()[0]
    params = result.params
    field = getattr(result, "field", None)
    draw: dict[str, Callable[[Path], Path]] = {
        "fig1": lambda p: plot_stiffness_curve(params, p),
        "fig2a": lambda p: plot_demos_gmm(demo_paths, model, p, unit=unit),
        "fig3c": lambda p: plot_sigma_eigvals(
            np.asarray(result.along.eigvals)[first], p, dt=roll.dt, unit=unit
        ),
        "fig3d": lambda p: plot_stiffness_eigvals(
            np.asarray(result.along.s)[first], params, p, dt=roll.dt
        ),
    }
    if field is not None:
        draw["fig2b"] = lambda p: plot_motion_sigma(paths, field, p, demos=demo_paths, unit=unit)
        draw["fig2c"] = lambda p: plot_stiffness_map(paths, field, p, demos=demo_paths, unit=unit)
    elif selection is None:
        selection = TIME_FIGURES
    names = figure_files(stem, selection)
    keys = [k for k in FIGURES if f"{stem}-{FIGURES[k]}.png" in names]
    missing = [k for k in keys if k not in draw]
    if missing:
        raise ValueError(f"a time-indexed stiffness has no figure {', '.join(missing)}")
    from vilcli.plots.parallel import draw_all

    return draw_all([partial(draw[k], folder / f"{stem}-{FIGURES[k]}.png") for k in keys])
