"""Lyapunov-function figures of 2-D models with a quadratic Lyapunov function.

Each panel shows the level sets of ``V(x) = (x - x*)^T P (x - x*)`` (ellipses around the
attractor, geometrically spaced) over the streamlines of the learned field, the
demonstrations, and in red the demonstration samples that move *against* V
(``(x - x*)^T P xdot > 0``): no model with this P can follow those exactly.

Works with any model exposing ``P`` (d, d), ``attractor`` (d,) and ``velocity(x)``
(e.g. :class:`vilcli.ds.lpvds.LPVDSFit`). matplotlib is imported inside the functions
(Agg backend), never at import time.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from vilcli.plots.marks import streamlines


class QuadraticLyapunovModel(Protocol):
    """What the figures need of a model."""

    @property
    def P(self) -> np.ndarray: ...

    @property
    def attractor(self) -> np.ndarray: ...

    def velocity(self, x: np.ndarray) -> np.ndarray: ...


def _box(points: np.ndarray, attractor: np.ndarray, pad: float = 0.15) -> np.ndarray:
    pts = np.vstack([points, attractor[None, :]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi - lo, 1e-9 * max(1.0, float(np.max(np.abs(pts)))))
    span = np.maximum(span, 0.2 * span.max())
    return np.stack([lo - pad * span, hi + pad * span], axis=1)


def draw_lyapunov(
    ax: Any,
    model: QuadraticLyapunovModel,
    x: np.ndarray | None = None,
    starts: np.ndarray | None = None,
    xdot: np.ndarray | None = None,
    *,
    grid: int = 80,
    levels: int = 10,
    density: float = 1.0,
    labels: bool = True,
    units: str = "",
) -> None:
    """Draw V's level sets, the streamlines, and the demonstrations on one Axes.

    Args:
        ax: a matplotlib Axes.
        model: a 2-D model with ``P``, ``attractor``, ``velocity``.
        x: (M, 2) demonstration positions, or None; starts: (N+1,) their row offsets
            (one line per demonstration; all one line if None).
        xdot: (M, 2) demonstration velocities: samples with ``(x - x*)^T P xdot > 0`` are
            marked in red. None skips the marking.
        grid: streamline grid resolution per side; levels: number of level sets;
        density: streamline density; labels: axis labels; units: length unit for them.
    """
    p = np.asarray(model.P, dtype=np.float64)
    att = np.asarray(model.attractor, dtype=np.float64)
    if p.shape != (2, 2) or att.shape != (2,):
        raise ValueError("the Lyapunov figure is for 2-D models")
    pts = np.asarray(x, dtype=np.float64) if x is not None else att[None, :] + np.eye(2)
    box = _box(pts, att)
    g1 = np.linspace(box[0, 0], box[0, 1], grid)
    g2 = np.linspace(box[1, 0], box[1, 1], grid)
    m1, m2 = np.meshgrid(g1, g2)
    q = np.stack([m1.ravel(), m2.ravel()], axis=1)
    f = model.velocity(q)
    u1, u2 = f[:, 0].reshape(m1.shape), f[:, 1].reshape(m1.shape)
    streamlines(ax, g1, g2, u1, u2, density=density, color="0.65", linewidth=0.5, arrowsize=0.6)
    y = q - att[None, :]
    v = np.einsum("ni,ij,nj->n", y, p, y).reshape(m1.shape)
    vmax = float(v.max())
    if vmax > 0:
        lv = vmax * np.geomspace(1e-3, 0.9, levels)
        ax.contour(g1, g2, v, levels=lv, colors="C0", linewidths=0.7, alpha=0.8)
    if x is not None:
        bounds = np.asarray(starts) if starts is not None else np.array([0, len(pts)])
        for a, b in itertools.pairwise(bounds):
            ax.plot(pts[a:b, 0], pts[a:b, 1], color="k", lw=0.9)
        if xdot is not None:
            yd = pts - att[None, :]
            climb = np.einsum("ni,ij,nj->n", yd, p, np.asarray(xdot, dtype=np.float64)) > 0
            if climb.any():
                ax.plot(pts[climb, 0], pts[climb, 1], ls="none", marker=".", ms=2.0, color="C3")
    ax.plot(att[0], att[1], marker="*", color="k", ms=9, ls="none")
    ax.set_xlim(box[0])
    ax.set_ylim(box[1])
    ax.set_aspect("equal", adjustable="box")
    if labels:
        unit = f" [{units}]" if units else ""
        ax.set_xlabel(f"x1{unit}")
        ax.set_ylabel(f"x2{unit}")


def plot_lyapunov(
    model: QuadraticLyapunovModel,
    path: str | os.PathLike[str],
    x: np.ndarray | None = None,
    starts: np.ndarray | None = None,
    xdot: np.ndarray | None = None,
    *,
    title: str | None = None,
    units: str = "",
    grid: int = 80,
    dpi: int = 120,
) -> Path:
    """Write one PNG: V's level sets over the streamlines (see :func:`draw_lyapunov`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vilcli.plots.save import save_png

    fig, ax = plt.subplots(figsize=(5.5, 5.8))
    draw_lyapunov(ax, model, x, starts, xdot, grid=grid, units=units)
    proxies = [
        ax.plot([], [], color="C0", lw=0.8, label="level sets of V")[0],
        ax.plot([], [], color="0.65", lw=0.8, label="learned field")[0],
    ]
    if x is not None:
        proxies.append(ax.plot([], [], color="k", lw=0.9, label="demonstrations")[0])
        if xdot is not None:
            proxies.append(
                ax.plot([], [], ls="none", marker=".", color="C3", label="moving against V")[0]
            )
    ax.legend(
        handles=proxies,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=2,
        fontsize="small",
        frameon=False,
    )
    ax.set_title(title or "V(x) = (x - x*)^T P (x - x*) over the learned field", fontsize="medium")
    fig.tight_layout()
    out = save_png(fig, path, dpi)
    plt.close(fig)
    return out


def plot_lyapunov_grid(
    panels: Sequence[tuple[str, QuadraticLyapunovModel, np.ndarray, np.ndarray, np.ndarray]],
    path: str | os.PathLike[str],
    *,
    ncol: int = 6,
    title: str | None = None,
    dpi: int = 80,
) -> Path:
    """Many models in a grid: panels of (title, model, x (M, 2), starts, xdot)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vilcli.plots.save import save_png

    nrow = max(1, int(np.ceil(len(panels) / ncol)))
    fig, axs = plt.subplots(nrow, ncol, figsize=(3.0 * ncol, 3.0 * nrow), squeeze=False)
    for ax in axs.ravel()[len(panels) :]:
        ax.set_axis_off()
    for ax, (name, model, x, starts, xdot) in zip(axs.ravel(), panels, strict=False):
        draw_lyapunov(ax, model, x, starts, xdot, grid=50, density=0.6, labels=False)
        ax.set_title(name, fontsize="small")
        ax.tick_params(labelsize="x-small")
    if title:
        fig.suptitle(title, fontsize="medium")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97 if title else 1.0))
    out = save_png(fig, path, dpi)
    plt.close(fig)
    return out
