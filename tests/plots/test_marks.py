"""Marks: sparse ellipse placement keeps ellipses apart; log axes where values span decades."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from vilcli.plots.marks import along, decades, ends_first, sparse, streamlines, y_scale


def _inside(points: np.ndarray, center: np.ndarray, shape: np.ndarray) -> np.ndarray:
    y = points - center
    return np.einsum("pi,ij,pj->p", y, np.linalg.inv(shape), y) < 1.0 - 1e-9


def _boundary(center: np.ndarray, shape: np.ndarray, n: int = 400) -> np.ndarray:
    lam, vec = np.linalg.eigh(shape)
    a = np.linspace(0.0, 2 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)])
    return (center[:, None] + vec @ (np.sqrt(lam)[:, None] * circle)).T


def test_sparse_ellipses_with_gap_one_do_not_overlap() -> None:
    rng = np.random.default_rng(3)
    centers = rng.uniform(0.0, 10.0, (300, 2))
    shapes = []
    for _ in range(300):
        m = rng.normal(size=(2, 2))
        shapes.append(m @ m.T * rng.uniform(0.05, 1.0) + 0.01 * np.eye(2))
    shapes_a = np.array(shapes)
    idx = sparse(centers, shapes_a, gap=1.0, max_n=1000)
    assert 10 <= len(idx) < 300 and idx[0] == 0 and np.all(np.diff(idx) > 0)
    for i in idx:
        edge = _boundary(centers[i], shapes_a[i])
        for j in idx:
            if j != i:
                assert not np.any(_inside(edge, centers[j], shapes_a[j])), (i, j)


def test_sparse_respects_min_dist_and_max_n() -> None:
    pts = np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])
    tiny = np.tile(1e-6 * np.eye(2), (101, 1, 1))
    idx = sparse(pts, tiny, min_dist=2.5)
    np.testing.assert_allclose(pts[idx, 0], [0.0, 2.5, 5.0, 7.5, 10.0])
    assert len(sparse(pts, tiny, min_dist=0.5, max_n=4)) == 4


def test_ends_first_orders_last_then_first_points() -> None:
    paths = [np.column_stack([np.arange(5.0), np.zeros(5)]), np.ones((3, 2)) * [[1, 2]]]
    _, which = along(paths, 4)
    assert which.tolist() == [0, 0, 0, 0, 1]  # a path of zero length gives one point
    order = ends_first(which)
    assert order.tolist() == [3, 4, 0, 1, 2]  # each point once


def test_log_axis_only_over_a_decade() -> None:
    ax = Figure().add_subplot()
    assert y_scale(ax, np.array([1.0, 5.0])) == "linear" and ax.get_yscale() == "linear"
    ax = Figure().add_subplot()
    assert y_scale(ax, np.array([2e-6, 3e-4])) == "log" and ax.get_yscale() == "log"
    ax = Figure().add_subplot()
    assert y_scale(ax, np.array([0.0, 1e-3, 1.0])) == "symlog"
    assert decades(np.array([0.0, -1.0])) == 0.0
    assert decades(np.array([1e-3, 1.0])) == pytest.approx(3.0)


def test_streamlines_have_one_head_per_line_along_the_flow() -> None:
    """A rotation field: the lines are matplotlib's, no arrow patch is added, and each line
    gets one head at its middle pointing along the flow (within the line's discretisation)."""
    fig = Figure(figsize=(4, 4), dpi=100)
    ax = fig.add_subplot()
    g = np.linspace(-1.0, 1.0, 40)
    xx, yy = np.meshgrid(g, g)
    lines = streamlines(ax, g, g, -yy, xx, density=0.8, arrowsize=0.7, linewidth=0.6)
    segs = [s for s in lines.get_segments() if len(s) >= 2]
    assert len(segs) >= 10
    assert not ax.patches  # no FancyArrowPatch per line
    (heads,) = ax.collections[-1:]
    at = heads.get_offsets()
    uv = np.column_stack([heads.U, heads.V])
    assert len(at) == len(segs)
    flow = np.column_stack([-at[:, 1], at[:, 0]])
    cos = np.sum(uv * flow, axis=1) / (np.hypot(*uv.T) * np.hypot(*flow.T))
    assert np.min(cos) > 0.99
    head_dots = (4.0 * 0.7 + 0.6) * 100 / 72.0  # as long as streamplot's -|> head
    np.testing.assert_allclose(np.hypot(*uv.T), head_dots, rtol=1e-12)
