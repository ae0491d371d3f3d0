"""The spatial layout: one scale on every projection, no overlap, readable ticks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vilcli.plots import layout as lay

CASES = {
    "flat": (np.array([-0.7, -0.6, 0.12]), np.array([-0.4, 0.3, 0.33])),  # the robot's
    "cube": (np.zeros(3), np.ones(3)),
    "tall": (np.zeros(3), np.array([0.2, 0.3, 1.0])),
}


def _inches(layout: lay.SpatialLayout, ax: object) -> tuple[float, float, float, float]:
    fw, fh = layout.fig.get_size_inches()
    p = ax.get_position()  # type: ignore[attr-defined]
    return p.x0 * fw, p.y0 * fh, p.width * fw, p.height * fh


@pytest.mark.parametrize("case", sorted(CASES))
def test_projections_share_one_scale_and_do_not_overlap(case: str) -> None:
    lo, hi = CASES[case]
    layout = lay.spatial_figure(lo, hi, colorbar=True)
    lay.finish_planes(layout, ["x1", "x2", "x3"])
    assert len(layout.planes) == 3 and layout.view3d is not None
    assert {frozenset((p.h, p.v)) for p in layout.planes} == {
        frozenset(s) for s in ((0, 1), (0, 2), (1, 2))
    }
    scales = []
    for p in layout.planes:
        _, _, w, h = _inches(layout, p.ax)
        scales += [w / (hi[p.h] - lo[p.h]), h / (hi[p.v] - lo[p.v])]
    assert max(scales) / min(scales) == pytest.approx(1.0, abs=1e-9), scales
    boxes = [_inches(layout, p.ax) for p in layout.planes]
    for (x0, y0, w0, h0), (x1, y1, w1, h1) in itertools.combinations(boxes, 2):
        assert (
            x0 + w0 <= x1 + 1e-9
            or x1 + w1 <= x0 + 1e-9
            or y0 + h0 <= y1 + 1e-9
            or (y1 + h1 <= y0 + 1e-9)
        )
    fw, fh = layout.fig.get_size_inches()
    for x, y, w, h in [*boxes, _inches(layout, layout.view3d)]:
        assert 0 <= x and 0 <= y and x + w <= fw + 1e-9 and y + h <= fh + 1e-9
    assert fw == lay.WIDTH and fh < 14.0


def test_the_3d_view_goes_beside_cubic_data_and_above_flat_data() -> None:
    flat = lay.spatial_figure(*CASES["flat"])
    _, y, _, _ = _inches(flat, flat.view3d)
    assert all(y >= _inches(flat, p.ax)[1] + _inches(flat, p.ax)[3] - 1e-9 for p in flat.planes)
    cube = lay.spatial_figure(*CASES["cube"])
    x, _, w, _ = _inches(cube, cube.view3d)
    assert all(x + w <= _inches(cube, p.ax)[0] + 1e-9 for p in cube.planes)
    assert w >= 0.35 * lay.WIDTH


def test_2d_panel_follows_the_data_aspect() -> None:
    layout = lay.spatial_figure(np.array([-36.0, -13.0]), np.array([36.0, 13.0]), colorbar=True)
    assert len(layout.planes) == 1 and layout.view3d is None and layout.cbar_rect is not None
    _, _, w, h = _inches(layout, layout.planes[0].ax)
    assert w / h == pytest.approx(72.0 / 26.0, rel=1e-9)


@pytest.mark.parametrize("case", sorted(CASES))
def test_tick_labels_do_not_overlap(case: str) -> None:
    lo, hi = CASES[case]
    layout = lay.spatial_figure(lo, hi)
    lay.finish_planes(layout, ["$x_1$ [m]", "$x_2$ [m]", "$x_3$ [m]"])
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(layout.fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    for p in layout.planes:
        for axis in (p.ax.xaxis, p.ax.yaxis):
            boxes = [
                t.get_window_extent(renderer)
                for t in axis.get_ticklabels()
                if t.get_visible() and t.get_text()
            ]
            assert len(boxes) >= 2
            for a, b in itertools.pairwise(sorted(boxes, key=lambda bb: (bb.x0, bb.y0))):
                assert not a.overlaps(b), (case, [t.get_text() for t in axis.get_ticklabels()])


def test_bounds_pad_and_widen_thin_axes() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.01, 0.0]])
    lo, hi = lay.bounds([pts], margin=0.0, min_frac=0.25)
    np.testing.assert_allclose(hi - lo, [1.0, 0.25, 0.25])
    assert lo[1] < 0.0 < 0.01 < hi[1]
    with pytest.raises(ValueError, match="d = 2 or 3"):
        lay.spatial_figure(np.zeros(4), np.ones(4))


def test_the_3d_view_does_not_clip_its_marks() -> None:
    """The zoomed box reaches beyond the 3-D axes' aspect-fitted bounding box: marks near
    the box's edge must still be drawn whole."""
    layout = lay.spatial_figure(*CASES["flat"])
    ax = layout.view3d
    ax.plot([-0.6, -0.5], [-0.5, 0.25], [0.2, 0.3])
    ax.scatter([-0.6], [0.25], [0.3], s=400)
    lay.finish_view3d(layout, ["x1", "x2", "x3"])
    marks = [*ax.lines, *ax.collections]
    assert len(marks) == 2 and not any(m.get_clip_on() for m in marks)


@pytest.mark.parametrize(("top_in", "gap_in", "sharex"), [(0.6, 0.5, False), (0.4, 0.4, True)])
def test_stacked_panels_keep_their_text_inside_the_figure_and_apart(
    top_in: float, gap_in: float, sharex: bool
) -> None:
    """Panels with a title, y label, log ticks and an x label (as the run figures have):
    every panel's extent with its text lies inside the figure, and two panels' extents
    do not overlap."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 6.0), dpi=100)
    FigureCanvasAgg(fig)
    axes = lay.stack_panels(fig, 3, top_in=top_in, gap_in=gap_in, sharex=sharex)
    t = np.linspace(0.0, 22.0, 200)
    for i, ax in enumerate(axes):
        ax.plot(t, np.exp(-t) + 1e-9)
        ax.set_yscale("log")
        ax.set_ylabel("error [m]")
        ax.set_title(f"panel {i}: eigenvalues of K", fontsize=10)
    axes[-1].set_xlabel("time [s]")
    if top_in >= 0.6:
        fig.suptitle("a figure title")
    renderer = fig.canvas.get_renderer()
    boxes = [ax.get_tightbbox(renderer) for ax in axes]
    page = fig.bbox
    for b in boxes:
        assert b.x0 >= page.x0 and b.y0 >= page.y0 and b.x1 <= page.x1 and b.y1 <= page.y1
    for upper, lower in itertools.pairwise(boxes):
        assert lower.y1 <= upper.y0 + 1.0  # (1 px of antialiasing)
