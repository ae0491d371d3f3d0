"""Figures of simulated runs (paper Fig. 4 and 5, stiffness along the run, 3-D path).

matplotlib is imported inside the functions; figures are drawn on ``matplotlib.figure.
Figure`` with the Agg canvas, so pyplot's global state and backend are never touched.
Each function takes runs by label (``{"constant": run_c, "variable": run_v}``), writes one
PNG and returns its path.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vilcli.plots import layout as lay

if TYPE_CHECKING:
    from vilcli.sim.runner import SimResult

#: Line styles by run label (others cycle through matplotlib's colours).
STYLES: dict[str, dict[str, Any]] = {
    "constant": {"color": "tab:blue", "linestyle": "--", "linewidth": 1.6},
    "variable": {"color": "black", "linestyle": "-", "linewidth": 1.4},
    "reference": {"color": "tab:red", "linestyle": ":", "linewidth": 1.8},
}


def _figure(width: float, height: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height))


def _style(label: str, k: int) -> dict[str, Any]:
    return STYLES.get(label, {"color": f"C{k % 10}", "linewidth": 1.4})


def _save(fig: Any, path: str | os.PathLike[str], dpi: int) -> Path:
    from vilcli.plots.save import save_png

    return save_png(fig, path, dpi)


def _stiffness_label(run: SimResult) -> str:
    sc = run.scenario
    if sc.stiffness_mode == "constant" and sc.constant_k is not None:
        diag = np.diag(sc.constant_k)
        return "K = diag(" + ", ".join(f"{v:g}" for v in diag) + ") N/m"
    return "K(x) learned"


def _shade_disturbances(ax: Any, run: SimResult, t_max: float, label: bool = False) -> None:
    """Shade each disturbance window (the first one named in the legend when ``label``)."""
    for i, dist in enumerate(run.scenario.disturbances):
        if dist.start <= t_max:
            force = float(np.linalg.norm(dist.force))
            name = (
                f"impulse ({force:g} N, {dist.duration * 1e3:g} ms)" if label and i == 0 else None
            )
            ax.axvspan(
                dist.start, dist.start + dist.duration, color="tab:orange", alpha=0.3, label=name
            )


def plot_tracking_error(
    runs: Mapping[str, SimResult],
    path: str | os.PathLike[str],
    *,
    zoom_s: float = 3.0,
    dpi: int = 130,
) -> Path:
    """Fig. 4: |x - x_ref| [m] over time for each run, in two panels: the first ``zoom_s``
    seconds on a linear axis (where the start-up error and the impulse are), and the
    whole run on a log axis (the slow approach and the hold at the goal). Disturbance
    windows are shaded."""
    fig = _figure(8.0, 6.6)
    ax_z, ax_all = lay.stack_panels(fig, 2, top_in=0.6, gap_in=0.5, ratios=(1.25, 1.0))
    first = next(iter(runs.values()))
    t_end = max(float(r.t[-1]) for r in runs.values())
    zoom = min(zoom_s, t_end)
    positive = []
    for k, (label, run) in enumerate(runs.items()):
        err = run.tracking_error
        st = _style(label, k)
        sel = run.t <= zoom
        ax_z.plot(run.t[sel], err[sel], label=f"{label} ({_stiffness_label(run)})", **st)
        ax_all.plot(run.t, err, **st)
        positive.append(err[(err > 0) & np.isfinite(err)])
    for ax, t_max in ((ax_z, zoom), (ax_all, t_end)):
        _shade_disturbances(ax, first, t_max, label=ax is ax_z)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_ylabel("error [m]")
        ax.set_xlim(0.0, t_max)
    ax_z.set_ylim(bottom=0.0)
    ax_z.set_title(f"first {zoom:g} s", fontsize=10)
    ax_z.legend(loc="upper right", fontsize=9)
    values = np.concatenate(positive) if positive else np.array([1.0])
    ax_all.set_yscale("log", nonpositive="mask")
    if values.size:
        ax_all.set_ylim(max(float(np.percentile(values, 1)) * 0.5, 1e-9), 2.0 * values.max())
    ax_all.set_title(f"whole run ({t_end:.3g} s), log scale", fontsize=10)
    ax_all.set_xlabel("time [s]")
    fig.suptitle("End-effector position error |x - x_d| (executed vs integrated DS)")
    return _save(fig, path, dpi)


def plot_impulse_response(
    runs: Mapping[str, SimResult],
    path: str | os.PathLike[str],
    *,
    t_max: float = 1.5,
    axis: int = 0,
    dpi: int = 130,
) -> Path:
    """Fig. 5: x_axis position (reference and runs) and x_axis acceleration for t <= t_max.

    The reference is that of the first run (every run integrates the same DS from the
    same x(0)). Disturbance windows are shaded.
    """
    fig = _figure(7.0, 5.6)
    ax_p, ax_a = lay.stack_panels(fig, 2, top_in=0.45, gap_in=0.2, sharex=True)
    first = next(iter(runs.values()))
    sel = first.t <= t_max
    ax_p.plot(first.t[sel], first.x_ref[sel, axis], label="reference", **STYLES["reference"])
    for k, (label, run) in enumerate(runs.items()):
        s = run.t <= t_max
        st = _style(label, k)
        ax_p.plot(run.t[s], run.x[s, axis], label=f"{label} stiffness", **st)
        ax_a.plot(run.t[s], run.xddot[s, axis], label=f"{label} stiffness", **st)
    for dist in first.scenario.disturbances:
        if dist.start <= t_max:
            for ax in (ax_p, ax_a):
                ax.axvspan(dist.start, dist.start + dist.duration, color="tab:orange", alpha=0.3)
            ax_a.annotate(
                f"{np.linalg.norm(dist.force):g} N, {1000 * dist.duration:g} ms",
                xy=(dist.start + dist.duration, 0.0),
                xytext=(8, 12),
                textcoords="offset points",
                fontsize=8,
                color="tab:orange",
            )
    name = f"x{axis + 1}"
    ax_p.set_ylabel(f"{name} [m]")
    ax_p.set_title(f"End-effector position and acceleration along {name}")
    ax_a.set_ylabel(f"a{axis + 1} [m/s$^2$]")
    ax_a.set_xlabel("time [s]")
    for ax in (ax_p, ax_a):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax_a.set_xlim(0.0, t_max)
    return _save(fig, path, dpi)


def plot_stiffness_eigenvalues(
    runs: Mapping[str, SimResult], path: str | os.PathLike[str], *, dpi: int = 130
) -> Path:
    """Eigenvalues s_1 <= s_2 <= s_3 of K [N/m] over time, one panel per run."""
    fig = _figure(7.0, 2.2 + 1.6 * len(runs))
    axes = lay.stack_panels(fig, len(runs), top_in=0.4, gap_in=0.4, sharex=True)
    for ax, (label, run) in zip(axes, runs.items(), strict=True):
        ks = 0.5 * (run.K + np.swapaxes(run.K, 1, 2))
        eig = np.linalg.eigvalsh(ks)
        for i, ls in zip(range(eig.shape[1]), ("-", "--", ":"), strict=False):
            ax.plot(run.t, eig[:, i], label=f"s{i + 1}", color=f"C{i}", linestyle=ls, lw=1.5)
        ax.set_ylabel("[N/m]")
        ax.set_title(f"{label}: eigenvalues of K", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8, ncols=3)
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path, dpi)


def plot_path_3d(
    runs: Mapping[str, SimResult],
    path: str | os.PathLike[str],
    *,
    demos: Sequence[np.ndarray] | None = None,
    dpi: int = 120,
) -> Path:
    """The tool path of each run with the reference, x(0), the goal and (if given) the
    demonstrations [m]: a 3-D view and the three projections on one scale
    (:mod:`vilcli.plots.layout`).

    Args:
        runs: simulated runs by label.
        path: output PNG.
        demos: demonstrations (M_n, 3) in the robot base frame [m], drawn for comparison.
        dpi: resolution.
    """
    from vilcli.plots import layout as lay

    first = next(iter(runs.values()))
    ref = first.x_ref[np.all(np.isfinite(first.x_ref), axis=1)]
    demo_list = [np.asarray(d, dtype=np.float64) for d in demos or ()]
    lines: list[tuple[np.ndarray, str, dict[str, Any]]] = [
        *((d, "demonstrations", {"color": "0.65", "lw": 0.9}) for d in demo_list),
        (ref, "reference (integrated DS)", STYLES["reference"]),
        *((r.x, label, _style(label, k)) for k, (label, r) in enumerate(runs.items())),
    ]
    lo, hi = lay.bounds([a for a, _, _ in lines] + [first.goal[None, :]])
    layout = lay.spatial_figure(lo, hi, dpi=dpi)
    seen: set[str] = set()
    for pts, label, style in lines:
        for plane in layout.planes:
            name = None if label in seen else label
            plane.ax.plot(pts[:, plane.h], pts[:, plane.v], label=name, **style)
        seen.add(label)
        layout.view3d.plot(pts[:, 0], pts[:, 1], pts[:, 2], **style)
    for pos, style in ((ref[0], _START), (first.goal, _GOAL)):
        for plane in layout.planes:
            plane.ax.plot(pos[plane.h], pos[plane.v], ls="none", **style)
        layout.view3d.scatter(
            [pos[0]], [pos[1]], [pos[2]], marker=style["marker"], color=style["color"],
            s=3 * style["ms"] ** 2, depthshade=False,
        )  # fmt: skip
    labels = [f"x{i + 1} [m]" for i in range(3)]
    lay.finish_planes(layout, labels)
    lay.finish_view3d(layout, labels, "3-D view (one scale on all axes)")
    lay.legend(layout, layout.planes[0].ax)
    lay.title(layout, "End-effector path (robot base frame)")
    return _save(layout.fig, path, dpi)


_START: dict[str, Any] = {"marker": "o", "color": "tab:green", "ms": 7, "label": "x(0)"}
_GOAL: dict[str, Any] = {"marker": "*", "color": "tab:red", "ms": 12, "label": "goal"}


def plot_sim_figures(
    runs: Mapping[str, SimResult],
    out_dir: str | os.PathLike[str],
    *,
    prefix: str = "sim",
    demos: Sequence[np.ndarray] | None = None,
) -> list[Path]:
    """All four figures into ``out_dir``: PREFIX-error.png, -impulse.png, -stiffness.png,
    -path3d.png (with the demonstrations, if given). Returns their paths."""
    from vilcli.plots.parallel import draw_all

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    return draw_all(
        [
            lambda: plot_tracking_error(runs, d / f"{prefix}-error.png"),
            lambda: plot_impulse_response(runs, d / f"{prefix}-impulse.png"),
            lambda: plot_stiffness_eigenvalues(runs, d / f"{prefix}-stiffness.png"),
            lambda: plot_path_3d(runs, d / f"{prefix}-path3d.png", demos=demos),
        ]
    )
