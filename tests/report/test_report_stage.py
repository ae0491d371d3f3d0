"""``vil report`` on both experiments: the three files, written all or nothing, the same
bytes for the same artifacts, and a page Chromium lays out without horizontal scroll."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.support.chromium import find_chromium, measure
from tests.support.data import PNG_MAGIC, ok, vil
from vilcli.report.page import FIGURES, png_header_size
from vilcli.sim.video import NoOffscreenGL
from vilcli.stages.report import run_report, still_path
from vilcli.stages.still import StillFrame


def _report(root: Path, name: str) -> Path:
    out = root / name
    out.mkdir(exist_ok=True)
    return out / "REPORT.md"


@pytest.fixture(scope="module")
def report(experiments: Path) -> Path:
    md = _report(experiments, "a")
    r = ok(vil("report", "--constraints", experiments / "constraints", "--point-to-point",
               experiments / "point-to-point", "-o", md))  # fmt: skip
    assert "claims hold" in r.err
    return md


def _rendered(md: Path) -> bool:
    return "rendering is not available" not in md.read_text()


def test_report_writes_markdown_html_and_a_still_frame(report: Path) -> None:
    html, still = report.with_suffix(".html"), still_path(report)
    assert sorted(p.name for p in report.parent.iterdir()) == sorted(
        [report.name, html.name, still.name]
    )
    text = report.read_text()
    # the claims table first, then the robot, the parameters, the figures, the artifacts
    heads = [line for line in text.splitlines() if line.startswith("## ")]
    assert heads[:3] == ["## Claims", "## The robot", "## Learned parameters"]
    assert heads[-1] == "## Artifacts" and all(h.startswith("## Figures") for h in heads[3:-1])
    for exp, name, title in FIGURES:  # every figure, linked to the full PNG
        rel = f"../{exp}/plots/{name}"
        assert f"[![{title}]({rel})]({rel})" in text, name
        assert f'<a href="{rel}"><img src="{rel}"' in html.read_text(), name
    for art in ("run-variable.mcap", "run-constant.npz", "stiffness-normalised.yaml"):
        m = re.search(rf"\| \[\.\./point-to-point/{art}\]\(\.\./point-to-point/{art}\) \| "
                      r"[^|]+ \| ([\d.]+) (B|kB|MB) \|", text)  # fmt: skip
        assert m, art
    assert "scenario-variable.yml" not in text  # not an artifact
    png = still.read_bytes()
    assert png.startswith(PNG_MAGIC)
    if _rendered(report):
        assert png_header_size(png) == (1280, 720)
        assert "[![" in text and f"]({still.name})" in text


def test_same_artifacts_same_report_bytes(experiments: Path, report: Path) -> None:
    again = _report(experiments, "b")
    run_report(experiments / "constraints", experiments / "point-to-point", again)
    for a, b in ((report, again), (report.with_suffix(".html"), again.with_suffix(".html")),
                 (still_path(report), still_path(again))):  # fmt: skip
        assert a.read_bytes() == b.read_bytes(), a.name


def test_report_is_written_all_or_nothing(experiments: Path, report: Path) -> None:
    out = _report(experiments, "c")
    first = StillFrame(PNG_MAGIC + b"first", "first", True, "", 0.0)
    run_report(experiments / "constraints", experiments / "point-to-point", out,
               still_renderer=lambda _: first)  # fmt: skip
    before = {p.name: p.read_bytes() for p in out.parent.iterdir()}
    assert len(before) == 3

    def broken(_: Path) -> StillFrame:
        raise RuntimeError("renderer crashed")

    with pytest.raises(RuntimeError, match="renderer crashed"):
        run_report(experiments / "constraints", experiments / "point-to-point", out, broken)
    assert {p.name: p.read_bytes() for p in out.parent.iterdir()} == before


def test_without_offscreen_rendering_the_report_says_so(
    experiments: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vilcli.sim.video as video

    out = _report(experiments, "d")

    def no_gl(*_a: object, **_k: object) -> bytes:
        raise NoOffscreenGL("no offscreen OpenGL context could be created (egl: failed)")

    monkeypatch.setattr(video, "render_still", no_gl)  # the report's own renderer meets it
    done = run_report(experiments / "constraints", experiments / "point-to-point", out)
    assert not done.still_rendered
    for page in (out, out.with_suffix(".html")):
        text = page.read_text()
        assert "rendering is not available here (no offscreen OpenGL" in text
        assert "REPORT-arm.png" not in text
    assert done.still.read_bytes().startswith(PNG_MAGIC)  # a placeholder: same set of files


@pytest.mark.parametrize("width", [1400, 820])
def test_page_in_chromium_has_no_horizontal_scroll_and_loads_every_image(
    report: Path, width: int
) -> None:
    if find_chromium() is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium)")
    m = measure(report.with_suffix(".html"), width=width)
    assert m["innerWidth"] == width
    assert m["scrollWidth"] <= m["innerWidth"], m["scrollWidth"]
    assert m["widest"] <= m["innerWidth"] + 0.5
    images = m["images"]
    assert len(images) == len(FIGURES) + (1 if _rendered(report) else 0)
    for img in images:
        assert img["complete"] and img["naturalWidth"] > 0, img["src"]
        assert img["width"] <= min(img["naturalWidth"], width) + 0.5  # never blown up
    html_dir = report.parent
    for href in m["links"]:
        assert (html_dir / href).is_file(), href
