"""Marks shared by the figures: ellipses and ellipsoids, their sparse placement along a
path, direction strokes, and the choice of a log axis.

An ellipse (ellipsoid) is given by its centre c and a symmetric positive semi-definite
shape matrix M: the set {c + y : y' M^-1 y <= 1}. For a covariance, M = Sigma is the
1-std ellipse; for a stiffness drawn with semi-axes alpha s_i, M = alpha^2 K^2. Its
shadow on a coordinate plane is the ellipse of the 2 x 2 sub-block of M.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def ellipse(ax: Axes, center: np.ndarray, shape2: np.ndarray, **kw: Any) -> Any:
    """Draw the ellipse {c + y : y' shape2^-1 y <= 1} (shape2: 2 x 2 SPD); returns the patch."""
    from matplotlib.patches import Ellipse

    lam, vec = np.linalg.eigh(0.5 * (shape2 + shape2.T))
    lam = np.maximum(lam, 0.0)
    angle = float(np.degrees(np.arctan2(vec[1, 1], vec[0, 1])))
    width, height = 2.0 * np.sqrt(lam[1]), 2.0 * np.sqrt(lam[0])
    patch = Ellipse((float(center[0]), float(center[1])), width, height, angle=angle, **kw)
    ax.add_patch(patch)
    return patch


def ellipsoid_mesh(
    center: np.ndarray, shape3: np.ndarray, n: int = 16
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface points (X, Y, Z) of {c + y : y' shape3^-1 y <= 1} for ``plot_wireframe``."""
    lam, vec = np.linalg.eigh(0.5 * (shape3 + shape3.T))
    radii = np.sqrt(np.maximum(lam, 0.0))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2 + 1))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = (sphere * radii) @ vec.T + center
    return pts[..., 0], pts[..., 1], pts[..., 2]


def along(paths: Sequence[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points per path, evenly spaced in arc length (ends included).

    Returns:
        (points (sum n_i, d), index of the path of each point (sum n_i,)).
    """
    out, which = [], []
    for k, p in enumerate(paths):
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        if s[-1] <= 0.0:
            pts = p[:1]
        else:
            targets = np.linspace(0.0, s[-1], max(n, 2))
            pts = np.column_stack([np.interp(targets, s, p[:, j]) for j in range(p.shape[1])])
        out.append(pts)
        which.append(np.full(len(pts), k))
    return np.vstack(out), np.concatenate(which)


def ends_first(which: np.ndarray) -> np.ndarray:
    """An order of the points of :func:`along` for :func:`sparse`: the last point of each
    path (where a motion settles, often with the smallest ellipse), then the first of
    each, then the others path by path."""
    n = len(which)
    last = np.flatnonzero(np.r_[which[1:] != which[:-1], True])
    first = np.flatnonzero(np.r_[True, which[1:] != which[:-1]])
    ends = list(dict.fromkeys(int(i) for i in np.concatenate([last, first])))  # a 1-point path
    rest = np.setdiff1d(np.arange(n), ends)
    return np.concatenate([np.asarray(ends, dtype=np.int64), rest]).astype(np.int64)


def path_length(path: np.ndarray) -> float:
    """Arc length of a polyline (M, d)."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def sparse(
    centers: np.ndarray,
    shapes: np.ndarray,
    *,
    gap: float = 1.0,
    min_dist: float = 0.0,
    max_n: int = 60,
) -> np.ndarray:
    """Indices of ellipsoids, taken in order, that keep clear of those already taken.

    Candidate i is taken when, for every ellipsoid j taken before, the distance between
    the centres is at least ``min_dist`` and at least ``gap`` times the sum of their
    half-widths along the line joining the centres (the half-width of M along the unit
    vector u is sqrt(u' M u)). With ``gap >= 1`` that is a sufficient condition for the two
    not to overlap (their shadows on that line are disjoint).

    Args:
        centers: (n, d) centres, in the order of preference (e.g. along a path).
        shapes: (n, d, d) shape matrices (see the module docstring).
        gap: clearance factor; < 1 lets neighbours overlap a little.
        min_dist: smallest distance between two centres [data units].
        max_n: stop after this many.
    """
    taken: list[int] = []
    for i in range(len(centers)):
        if len(taken) >= max_n:
            break
        if not taken:
            taken.append(i)
            continue
        prev = np.asarray(taken)
        diff = centers[prev] - centers[i]
        dist = np.linalg.norm(diff, axis=1)
        u = diff / np.maximum(dist, 1e-300)[:, None]
        half_i = np.sqrt(np.maximum(np.einsum("pi,ij,pj->p", u, shapes[i], u), 0.0))
        half_j = np.sqrt(np.maximum(np.einsum("pi,pij,pj->p", u, shapes[prev], u), 0.0))
        if np.all(dist >= np.maximum(min_dist, gap * (half_i + half_j))):
            taken.append(i)
    return np.asarray(taken, dtype=np.int64)


def strokes(
    ax: Axes,
    points: np.ndarray,
    vectors: np.ndarray,
    *,
    color: str = "white",
    halo: str | None = "0.1",
    lw: float = 1.1,
    label: str | None = None,
) -> None:
    """Short line segments centred at ``points`` (n, 2), of half-length and direction
    ``vectors`` (n, 2) [data units], drawn with a darker halo so they read on any
    background."""
    from matplotlib.collections import LineCollection

    seg = np.stack([points - vectors, points + vectors], axis=1)
    keep = np.linalg.norm(vectors, axis=1) > 0
    lines = LineCollection(seg[keep], colors=color, linewidths=lw, label=label)
    if halo is not None:
        lines.set_path_effects(halo_effect(lw, halo))
    ax.add_collection(lines)


def halo_effect(lw: float, color: str = "0.1") -> list[Any]:
    """Path effects that draw a line over a darker, wider copy of itself."""
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=lw + 1.6, foreground=color)]


def decades(values: np.ndarray) -> float:
    """log10 of the ratio of the largest to the smallest positive finite value (0 if none)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0:
        return 0.0
    return float(np.log10(v.max() / v.min()))


def y_scale(ax: Axes, values: np.ndarray, *, min_decades: float = 1.0) -> str:
    """A log y axis when the values span ``min_decades`` decades or more, else linear.

    Values at or below zero (a stiffness saturated at s_min = 0) make it ``symlog``, linear
    below the smallest positive value. Returns the scale used.
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0 or decades(v) < min_decades:
        return "linear"
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator, NullFormatter

    positive = v[v > 0]
    if np.all(v > 0):
        ax.set_yscale("log")
        scale = "log"
    else:
        ax.set_yscale("symlog", linthresh=float(positive.min()), linscale=0.3)
        scale = "symlog"
    if scale == "log":
        # labels at 1, 2, 5 x 10^k over a decade or two, at the powers of ten beyond
        subs = (1.0, 2.0, 5.0) if decades(v) < 2.0 else (1.0,)
        ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=subs))
        ax.yaxis.set_major_formatter(LogFormatterSciNotation(labelOnlyBase=False))
        ax.yaxis.set_minor_formatter(NullFormatter())
    return scale


def streamlines(
    ax: Axes,
    g1: np.ndarray,
    g2: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    *,
    density: float | tuple[float, float] = 1.0,
    color: str = "0.6",
    linewidth: float = 0.6,
    arrowsize: float = 0.7,
) -> Any:
    """Streamlines of the grid field (u, v) (len(g2), len(g1)) over the grid g1 x g2, with
    one arrowhead at the middle of each line; returns the lines' ``LineCollection``.

    matplotlib's ``streamplot`` traces the lines (the same lines); the arrowheads are one
    ``quiver`` instead of one ``FancyArrowPatch`` per line, which matplotlib lays out one by
    one (two thirds of the cost of a streamline panel). A head is as long and as wide as
    ``streamplot``'s ``-|>`` head of the same ``arrowsize`` (0.4 and 2 x 0.2 of a mutation
    scale of 10 arrowsize points, plus its outline of ``linewidth``), with its tip where
    ``streamplot`` puts it (half a step past the middle of the line), along the line.
    """
    sp = ax.streamplot(
        g1, g2, u, v, density=density, color=color, linewidth=linewidth, num_arrows=0
    )
    tails, dirs = [], []
    for seg in sp.lines.get_segments():
        if len(seg) < 2:
            continue
        step = np.hypot(*np.diff(seg, axis=0).T)
        s = np.cumsum(step)
        i = min(int(np.searchsorted(s, 0.5 * s[-1])), len(seg) - 2)
        d = seg[i + 1] - seg[i]
        norm = float(np.hypot(*d))
        if norm > 0.0:
            tails.append(seg[i] + 0.5 * d)
            dirs.append(d / norm)
    if tails:
        head = (4.0 * arrowsize + linewidth) * ax.figure.dpi / 72.0  # [dots]
        at, uv = np.array(tails), np.array(dirs)
        ax.quiver(
            at[:, 0], at[:, 1], uv[:, 0] * head, uv[:, 1] * head, angles="xy",
            scale_units="dots", scale=1.0, units="dots", width=head / 4.0,
            headwidth=4.0, headlength=4.0, headaxislength=4.0, minlength=0.0, minshaft=0.0,
            pivot="tip", color=color, linewidth=0.0, zorder=sp.lines.get_zorder(),
        )  # fmt: skip
    return sp.lines
