"""``vil report``: the reproduction report (Markdown, HTML and a still frame of the arm)
from the experiments' artifacts, written all or nothing."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vilcli.artifacts.store import output_transaction
from vilcli.errors import ConfigError, OutputError
from vilcli.report.claims import Claim
from vilcli.report.page import (
    FigureEntry,
    Still,
    collect,
    html_page,
    markdown,
    png_header_size,
)

#: The still frame shows the variable-stiffness run this long after the end of its first
#: disturbance [s] (the video holds the force arrow 0.25 s after a 5 ms impulse).
STILL_AFTER_S = 0.02
#: Size of the still frame [px] (the video's default, 720p).
STILL_SIZE = (1280, 720)

#: Renders the still: (run manifest) -> (PNG bytes, caption). Raises ConfigError when
#: there is no offscreen OpenGL here.
StillRenderer = Callable[[Path], tuple[bytes, str]]


@dataclass(frozen=True)
class ReportOutcome:
    """The claims checked, the files written and whether the still could be rendered."""

    claims: tuple[Claim, ...]
    markdown: Path
    html: Path
    still: Path
    still_rendered: bool
    still_note: str
    beyond_claims: tuple[Claim, ...] = ()
    beyond_figures: tuple[Path, ...] = ()


def still_path(output: Path) -> Path:
    """Where the still frame of the report ``output`` (``NAME.md``) goes: ``NAME-arm.png``."""
    return output.with_name(f"{output.stem}-arm.png")


def render_run_still(run_path: Path) -> tuple[bytes, str]:
    """A frame of the run just after its first disturbance (else half way), and its caption."""
    from vilcli.artifacts.run import read_run
    from vilcli.sim.video import render_still

    run, _ = read_run(run_path)
    dists = run.scenario.disturbances
    if dists:
        d0 = dists[0]
        t = d0.start + d0.duration + STILL_AFTER_S
        force = sum(f * f for f in d0.force) ** 0.5
        when = (
            f"{1000 * STILL_AFTER_S:.0f} ms after the {force:g} N x {1000 * d0.duration:g} ms "
            f"impulse on {d0.body}"
        )
    else:
        t = 0.5 * float(run.t[-1])
        when = "half way"
    width, height = STILL_SIZE
    png = render_still(run, t, width=width, height=height)
    caption = (
        f"The KUKA LWR4+ in MuJoCo, run {run_path.stem} (scenario "
        f"{run.scenario.name or '-'}) at t = {t:.3g} s, {when}: the reference path (blue line) "
        "and point (blue ball), the goal (green), the tool's path so far (orange), the "
        "stiffness ellipsoid at the tool (axes along the eigenvectors of K, coloured by its "
        "smallest eigenvalue) and the force arrow (red). A frame of the video renderer "
        "(vil simulate --video), rendered offscreen."
    )
    return png, caption


def placeholder_png(text: str, width: int = 960, height: int = 90) -> bytes:
    """A small PNG that says why there is no still frame (same text, same bytes)."""
    import io
    import textwrap

    from PIL import Image, ImageDraw

    img = Image.new("RGB", (width, height), (245, 245, 245))
    draw = ImageDraw.Draw(img)
    draw.multiline_text((10, 10), "\n".join(textwrap.wrap(text, 150)[:5]), fill=(120, 60, 0))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def beyond_figure_paths(output: Path) -> tuple[Path, ...]:
    """Where the "Beyond the paper" figures of the report ``output`` go:
    ``NAME-beyond-{delay,passivity,variability}.png``."""
    return tuple(
        output.with_name(f"{output.stem}-beyond-{key}.png")
        for key in ("delay", "passivity", "variability")
    )


def run_report(
    constraints: Path,
    point_to_point: Path,
    output: Path,
    still_renderer: StillRenderer | None = None,
    beyond: Path | None = None,
) -> ReportOutcome:
    """Check the paper's claims on the two experiment folders; write ``output`` (.md), the
    .html beside it and the still frame ``NAME-arm.png``, all or nothing.

    The still is a frame of ``point_to_point/run-variable.yaml`` from the video renderer
    (``still_renderer``, default :func:`render_run_still`). Where no offscreen OpenGL
    exists the pages say so and the PNG is a placeholder that says the same, so the set
    of files written never changes. With ``beyond`` (the folder of ``make beyond``'s
    studies) the pages get the "Beyond the paper" section (:mod:`vilcli.report.beyond`) and
    its three figures go beside the report (:func:`beyond_figure_paths`). The files are one
    transaction (checked and locked before any artifact is read): all are replaced, or none.
    """
    if output.suffix != ".md":
        raise OutputError("the report must end in .md (the HTML page goes beside it)", output)
    html, still = output.with_suffix(".html"), still_path(output)
    render = render_run_still if still_renderer is None else still_renderer
    extra = beyond_figure_paths(output) if beyond is not None else ()
    with output_transaction([output, html, still, *extra]) as tx:
        content = collect(constraints, point_to_point, output)
        if beyond is not None:
            content = _with_beyond(content, beyond, extra, tx)
        try:
            png, caption = render(point_to_point / "run-variable.yaml")
            rendered = True
        except ConfigError as exc:
            caption = f"No still frame of the arm: rendering is not available here ({exc})."
            png, rendered = placeholder_png(caption), False
        tx.add_file(still, png)
        staged = Still(still.name, caption, *png_header_size(png)) if rendered else None
        content = replace(content, still=staged or Still(None, caption))
        tx.add_file(html, html_page(content).encode())
        tx.add_file(output, markdown(content).encode())
        tx.commit_files()
    return ReportOutcome(
        tuple(content.claims), output, html, still, rendered, caption,
        content.beyond_claims, extra,
    )  # fmt: skip


def _with_beyond(content: Any, folder: Path, paths: tuple[Path, ...], tx: Any) -> Any:
    """The content with the beyond section; its figures staged in the transaction."""
    from vilcli.report.beyond import beyond_section

    section = beyond_section(folder)
    entries = []
    for path, (_key, caption, png) in zip(paths, section.figures, strict=True):
        tx.add_file(path, png)
        entries.append(FigureEntry("beyond", caption, path.name, *png_header_size(png)))
    return replace(content, beyond_claims=section.claims, beyond_figures=tuple(entries))
