"""The figures of the "Beyond the paper" report section, one per study, from its sweeps.

Each function takes the study's :class:`~vilcli.study.artifact.SweepTable` (or two) and
returns PNG bytes (the report stage writes them in its transaction). matplotlib is
imported inside (Agg canvas, pyplot untouched); the PNG carries no metadata that would
change between runs.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from vilcli.study.artifact import SweepTable

_DPI = 110
_STYLE = {
    "state": {"color": "black", "label": "K(x), state-dependent (paper)"},
    "time": {"color": "tab:red", "label": "K(t), time-indexed"},
}


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    from vilcli.plots.save import PNG_OPTIONS

    fig.savefig(buf, format="png", dpi=_DPI, metadata={"Software": None}, pil_kwargs=PNG_OPTIONS)
    return buf.getvalue()


def _figure(ncols: int, nrows: int = 1) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.3 * ncols, 3.4 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, [a for row in axes for a in row]


def _rows(table: SweepTable, **match: Any) -> np.ndarray:
    """Indices of the finished points (ok or stalled) whose parameters equal ``match``."""
    keep = np.isin(table.status, ("ok", "stalled"))
    for name, value in match.items():
        keep &= table.params[name] == value
    return np.flatnonzero(keep)


def _series(
    ax: Any, table: SweepTable, figure: str, x_axis: str, scale: float, **match: Any
) -> None:
    """One line per stiffness artifact (solid) and reference policy (dashed: continue)."""
    has_policy = "scenario.holds.0.reference" in table.params
    policies: list[str | None] = ["wait", "continue"] if has_policy else [None]
    for source, style in _STYLE.items():
        for policy in policies:
            m = dict(match, **{"stiffness.artifact": source})
            if policy is not None:
                m["scenario.holds.0.reference"] = policy
            idx = _rows(table, **m)
            if not idx.size:
                continue
            order = idx[np.argsort(table.params[x_axis][idx])]
            ax.plot(
                table.params[x_axis][order],
                scale * table.figures[figure][order],
                marker="o",
                ms=3.5,
                color=style["color"],
                linestyle="-" if policy in (None, "wait") else "--",
                label=f"{style['label']}" + (f", reference {policy}s" if policy else ""),
            )


def delay_figure(table: SweepTable) -> bytes:
    """Stiffness and deviation in the constrained start, stiffness in the free middle and
    the peak wall force, against the delay (the hold's length)."""
    fig, axes = _figure(2, 2)
    x = "scenario.holds.0.duration"
    panels = (
        ("regions.start.K_min_mean_Npm", 1.0, "constrained start: smallest K eigenvalue [N/m]"),
        ("regions.middle.K_min_mean_Npm", 1.0, "free middle: smallest K eigenvalue [N/m]"),
        ("regions.start.max_path_deviation_m", 1e3, "constrained start: off the path [mm]"),
        ("holds.0.peak_force_N", 1.0, "peak force on the blocking wall [N]"),
    )
    load = {"impulse.magnitude": 1.0} if "impulse.magnitude" in table.params else {}
    for ax, (name, scale, title) in zip(axes, panels, strict=True):
        _series(ax, table, name, x, scale, **load)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("delay: the arm held for [s]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, handlelength=3.5)  # long enough to show the dashes
    fig.suptitle(
        "Delay: the lifted constraints task held at 0.3 s (1 N across the path); "
        "mean over the steps in each region",
        fontsize=10,
    )
    return _png(fig)


def passivity_figure(table: SweepTable) -> bytes:
    """Storage excess, stiffness in the stiff end part and tracking error against the
    hold's length, per tank setting, for K(x)."""
    fig, axes = _figure(3)
    x = "scenario.holds.0.duration"
    tanks = sorted(set(table.params["scenario.passivity"].tolist()))
    panels = (
        ("energy.storage_excess_J", 1.0, "storage excess [J] (> 0: not passive)"),
        ("regions.end.K_min_mean_Npm", 1.0, "stiff end part: smallest K eigenvalue [N/m]"),
        ("rms_tracking_error_m", 1e3, "RMS tracking error [mm]"),
    )
    for ax, (name, scale, title) in zip(axes, panels, strict=True):
        for j, tank in enumerate(tanks):
            idx = _rows(table, **{"stiffness.artifact": "state", "scenario.passivity": tank})
            order = idx[np.argsort(table.params[x][idx])]
            ax.plot(
                table.params[x][order],
                scale * table.figures[name][order],
                marker="o",
                ms=3.5,
                color=("black", "tab:blue", "tab:green", "tab:purple")[j % 4],
                label=_tank_label(tank),
            )
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("arm held for [s]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, handlelength=3.5)  # long enough to show the dashes
    fig.suptitle(
        "Passivity: K(x) on the lifted constraints task, held in the compliant middle, "
        "released into the stiff end",
        fontsize=10,
    )
    return _png(fig)


def _tank_label(value: str) -> str:
    import json

    block = json.loads(value)
    if block.get("mode") != "tank":
        return "no tank"
    return f"tank {block['initial']:g} J (max {block['max']:g} J)"


def variability_figure(tables: Sequence[tuple[str, SweepTable]]) -> bytes:
    """Along-path tracking error, across-path stiffness and across-path error, paper vs
    across, per task."""
    fig, axes = _figure(3)
    panels = (
        ("path.along_error_rms_m", 1e3, "RMS tracking error along the path [mm]"),
        ("path.K_across_min_mean_Npm", 1.0, "most compliant K across the path [N/m]"),
        ("path.across_error_rms_m", 1e3, "RMS error across the path, 1 N load [mm]"),
    )
    width = 0.38
    for ax, (name, scale, title) in zip(axes, panels, strict=True):
        for j, variant in enumerate(("paper", "across")):
            vals = []
            for _, table in tables:
                idx = _rows(table, **{"stiffness.artifact": variant})
                vals.append(scale * float(table.figures[name][idx[0]]) if idx.size else np.nan)
            pos = np.arange(len(tables)) + (j - 0.5) * width
            ax.bar(
                pos, vals, width, color=("0.35", "tab:orange")[j], label=f"variability {variant}"
            )
        ax.set_xticks(np.arange(len(tables)), [label for label, _ in tables], fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=7, handlelength=3.5)  # long enough to show the dashes
    fig.suptitle("Variability: the paper's Sigma_x against its part across the motion", fontsize=10)
    return _png(fig)
