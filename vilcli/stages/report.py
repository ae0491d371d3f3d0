"""``vil report``: the reproduction report (Markdown, HTML and a still frame of the arm)
from the experiments' artifacts, written all or nothing."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vilcli.artifacts.store import output_transaction
from vilcli.errors import OutputError
from vilcli.report.claims import Claim
from vilcli.report.page import (
    FigureEntry,
    Still,
    collect,
    html_page,
    markdown,
    png_header_size,
)
from vilcli.stages.still import StillFrame, read_still, render_run_still

#: Renders the still of a run manifest (default: ``render_run_still`` of
#: :mod:`vilcli.stages.still`, with its placeholder where no offscreen OpenGL exists).
StillRenderer = Callable[[Path], StillFrame]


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


def _render_still(run_path: Path) -> StillFrame:
    return render_run_still(run_path, placeholder_ok=True)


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
    still_file: Path | None = None,
) -> ReportOutcome:
    """Check the paper's claims on the two experiment folders; write ``output`` (.md), the
    .html beside it and the still frame ``NAME-arm.png``, all or nothing.

    The still is a frame of ``point_to_point/run-variable.yaml`` from the video renderer
    (``still_renderer``, default :func:`vilcli.stages.still.render_run_still`). Where no
    offscreen OpenGL exists the pages say so and the PNG is a placeholder that says the
    same, so the set of files written never changes. With ``beyond`` (the folder of
    ``make beyond``'s studies) the pages get the "Beyond the paper" section
    (:mod:`vilcli.report.beyond`) and its three figures go beside the report
    (:func:`beyond_figure_paths`). The files are one transaction (checked and locked before
    any artifact is read): all are replaced, or none.

    With ``still_file`` (a PNG of ``vil still``) that frame is used instead of rendering
    one (its caption and whether it was rendered come from its text chunks); it must show
    ``point_to_point/run-variable.yaml`` as it is now (its payload hash), else InputError.
    """
    if output.suffix != ".md":
        raise OutputError("the report must end in .md (the HTML page goes beside it)", output)
    html, still = output.with_suffix(".html"), still_path(output)
    render = _render_still if still_renderer is None else still_renderer
    extra = beyond_figure_paths(output) if beyond is not None else ()
    run = point_to_point / "run-variable.yaml"
    inputs = [still_file] if still_file is not None else []
    with output_transaction([output, html, still, *extra], inputs=inputs) as tx:
        content = collect(constraints, point_to_point, output)
        if beyond is not None:
            content = _with_beyond(content, beyond, extra, tx)
        frame = read_still(still_file, run) if still_file is not None else render(run)
        tx.add_file(still, frame.png)
        caption, rendered = frame.caption, frame.rendered
        staged = Still(still.name, caption, *png_header_size(frame.png)) if rendered else None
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
