"""``vil still``: one frame of a simulated run as PNG (the report's picture of the arm)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vilcli.cli._common import info, warn

RunArg = Annotated[Path, typer.Argument(metavar="RUN.yaml", help="A vil.run artifact.")]
OutputOpt = Annotated[
    Path,
    typer.Option(
        "--output",
        "-o",
        help="PNG file; its caption, the run's payload hash and whether it was rendered "
        "are stored in its text chunks.",
        show_default=False,
    ),
]
TimeOpt = Annotated[
    float | None,
    typer.Option(
        "--time",
        "-t",
        help="Instant to show [s]. Default: 20 ms after the end of the first disturbance, "
        "or half way through a run without one.",
        show_default=False,
    ),
]
WidthOpt = Annotated[int, typer.Option(help="Frame width [px].", min=16, max=4096)]
HeightOpt = Annotated[int, typer.Option(help="Frame height [px].", min=16, max=4096)]
PlaceholderOpt = Annotated[
    bool,
    typer.Option(
        "--placeholder-ok",
        help="Where no offscreen OpenGL exists, write a small PNG that says so (and warn) "
        "instead of failing.",
    ),
]


def still_cmd(
    run: RunArg,
    output: OutputOpt,
    time: TimeOpt = None,
    width: WidthOpt = 1280,
    height: HeightOpt = 720,
    placeholder_ok: PlaceholderOpt = False,
) -> None:
    """Render one frame of a run as PNG (offscreen): the arm, the reference path, the goal,
    the tool's path so far, the stiffness ellipsoid and the force arrow.

    Example: vil still out/point-to-point/run-variable.yaml -o out/arm.png --time 0.525
    """
    from vilcli.errors import ConfigError, UsageError
    from vilcli.stages.still import write_still

    try:
        frame = write_still(
            run, output, time=time, size=(width, height), placeholder_ok=placeholder_ok
        )
    except ConfigError as exc:
        if exc.field != "time":
            raise
        raise UsageError(exc.message, "--time") from None
    if not frame.rendered:
        warn([frame.caption])
        info(f"wrote {output}: a placeholder (no frame rendered)")
    else:
        info(f"wrote {output}: {run.stem} at t = {frame.time:.3g} s, {width}x{height} px")


def register(app: typer.Typer) -> None:
    app.command("still")(still_cmd)
