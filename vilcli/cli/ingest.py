"""``vil ingest``: demonstrations from CSV, MCAP or LASA into a demoset artifact."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from vilcli.cli._common import (
    config_option,
    info,
    output_option,
    split_csv,
    stage_config,
    warn,
)
from vilcli.errors import InputError

SourcesArg = Annotated[
    list[str] | None,
    typer.Argument(
        help="Files, globs, folders (rosbag2 folders or folders of .csv/.mcap) or lasa:NAME "
        "(a LASA handwriting shape, e.g. lasa:Sshape). Default: the config's sources.",
        show_default=False,
    ),
]
OutputOpt = Annotated[Path, output_option("demonstration set")]
ConfigOpt = Annotated[Path | None, config_option()]
ColumnsOpt = Annotated[
    str | None,
    typer.Option(
        help="CSV columns, time first then positions, comma separated "
        "[default: t,x,y,z when the header has z, else t,x,y].",
        show_default=False,
    ),
]
TimeUnitOpt = Annotated[
    str | None,
    typer.Option(
        help="Unit of the CSV time column: s, ms, us, ns, or auto (inferred from the stamps' "
        "interval and span, refused when ambiguous) [default: auto].",
        show_default=False,
    ),
]
UnitsOpt = Annotated[
    str | None,
    typer.Option(
        help="Length unit of CSV positions, recorded in the demoset [default: m].",
        show_default=False,
    ),
]
TopicOpt = Annotated[
    str | None,
    typer.Option(help="MCAP topic [default: the only usable topic].", show_default=False),
]
FrameOpt = Annotated[
    str | None,
    typer.Option(
        help="Child frame of the transform to use (tf2_msgs/TFMessage, foxglove.FrameTransform).",
        show_default=False,
    ),
]
ParentOpt = Annotated[
    str | None, typer.Option(help="Parent frame of the transform to use.", show_default=False)
]
SplitGapOpt = Annotated[
    float | None,
    typer.Option(
        help="Split a recording into demonstrations where its stream pauses longer than this [s].",
        show_default=False,
    ),
]


def ingest_cmd(
    output: OutputOpt,
    sources: SourcesArg = None,
    config: ConfigOpt = None,
    columns: ColumnsOpt = None,
    time_unit: TimeUnitOpt = None,
    units: UnitsOpt = None,
    topic: TopicOpt = None,
    frame: FrameOpt = None,
    parent: ParentOpt = None,
    split_gap: SplitGapOpt = None,
) -> None:
    """Read demonstrations (CSV, MCAP, rosbag2, LASA) into a demoset.

    One file is one demonstration (a CSV with a 'demo' column holds several).

    Example: vil ingest examples/constraints-2d/*.csv -o out/demos.yaml
    """

    from vilcli.data.sources import IngestConfig
    from vilcli.stages.ingest import run_ingest

    values = {
        "sources": tuple(sources) if sources else None,
        "columns": split_csv(columns),
        "time_unit": time_unit,
        "units": units,
        "topic": topic,
        "frame": frame,
        "parent": parent,
        "split_gap": split_gap,
    }
    cfg, origins = stage_config(
        IngestConfig, config, "ingest", values, options={"sources": "SOURCES"}
    )
    with origins.blame(), _sources_of(config if not sources else None):
        done = run_ingest(cfg, output)
    warn(done.warnings)
    for stats in done.stats:
        info(f"  {stats.line()}")
    d = done.demos
    info(
        f"wrote {done.output}: {d.n_demos} demonstrations, {d.n_samples} samples, d={d.dim} "
        f"[{d.units}], attractor {[round(float(v), 6) for v in d.attractor()]}"
    )


#: The errors of a source that is not there (vilcli.data.sources.expand_sources).
_MISSING = ("glob matches no file", "no such file or folder")


@contextmanager
def _sources_of(pipeline: Path | None) -> Iterator[None]:
    """Say where a missing source came from when it was read from a pipeline file."""
    try:
        yield
    except InputError as exc:
        if pipeline is None or exc.message not in _MISSING:
            raise
        raise InputError(
            f"{exc.message} (a source in {pipeline}, where paths are relative to the working "
            "directory, not to the file)",
            exc.path,
        ) from None


def register(app: typer.Typer) -> None:
    app.command("ingest")(ingest_cmd)
