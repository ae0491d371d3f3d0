"""``vil report``: one page with every figure and the paper's claims, checked."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vilcli.cli._common import info, warn

ConstraintsOpt = Annotated[
    Path, typer.Option(help="Output folder of the task-constraints experiment (Fig. 2).")
]
PointToPointOpt = Annotated[
    Path, typer.Option(help="Output folder of the point-to-point and robot experiment (Fig. 3-5).")
]
BeyondOpt = Annotated[
    Path | None,
    typer.Option(
        help="Folder of make beyond's studies (delay, passivity, variability sweeps): adds "
        "the section Beyond the paper.",
        show_default=False,
    ),
]
StillOpt = Annotated[
    Path | None,
    typer.Option(
        "--still",
        help="Use this still frame (a PNG of vil still of point-to-point/run-variable.yaml) "
        "instead of rendering one; it is copied to NAME-arm.png.",
        show_default=False,
    ),
]
OutputOpt = Annotated[
    Path,
    typer.Option(
        "--output",
        "-o",
        help="Markdown report; an HTML page (.html) and a still frame of the arm "
        "(NAME-arm.png) are written beside it.",
    ),
]


def report_cmd(
    constraints: ConstraintsOpt = Path("out/constraints"),
    point_to_point: PointToPointOpt = Path("out/point-to-point"),
    output: OutputOpt = Path("out/REPORT.md"),
    beyond: BeyondOpt = None,
    still: StillOpt = None,
) -> None:
    """Write the reproduction report (Markdown, HTML, a still frame of the arm) from the
    experiments' artifacts.

    Example: vil report --constraints out/constraints --point-to-point out/point-to-point
    -o out/REPORT.md
    """

    from vilcli.stages.report import run_report

    done = run_report(constraints, point_to_point, output, beyond=beyond, still_file=still)
    for c in (*done.claims, *done.beyond_claims):
        info(f"  [{'ok' if c.holds else 'NO'}] {c.experiment}: {c.claim}: {c.measured}")
    n_ok = sum(c.holds for c in done.claims)
    if not done.still_rendered:
        warn([done.still_note])
    info(
        f"wrote {done.markdown}, {done.html} and {done.still}: "
        f"{n_ok}/{len(done.claims)} claims hold"
    )
    if done.beyond_claims:
        n_b = sum(c.holds for c in done.beyond_claims)
        info(f"beyond the paper: {n_b}/{len(done.beyond_claims)} rows hold; figures:")
        for path in done.beyond_figures:
            info(f"  wrote {path}")


def register(app: typer.Typer) -> None:
    app.command("report")(report_cmd)
