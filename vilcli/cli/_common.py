"""Small helpers shared by the subcommand modules (no heavy imports: ``vil --help`` is fast).

The subcommand modules import the library inside their command function, so that
``vil --help`` and ``vil COMMAND --help`` load neither numpy nor anything heavier.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import typer

from vilcli.cli import progress

if TYPE_CHECKING:
    from vilcli.config import Origins

T = TypeVar("T")


CONFIG_HELP = (
    "Pipeline YAML (schema vil.pipeline); this command reads its own section. "
    "Options given here override it."
)


def config_option() -> Any:
    """The ``--config/-c PIPELINE.yaml`` option (for ``Annotated[Path | None, ...]``)."""
    return typer.Option("--config", "-c", help=CONFIG_HELP, show_default=False)


def output_option(what: str, note: str = "") -> Any:
    """The ``--output/-o NAME.yaml`` option of a command writing an artifact (required
    with ``Annotated[Path, ...]``; ``note``: a sentence added to its help)."""
    help_text = f"Output manifest (.yaml) of the {what}; the arrays go to the same stem with .npz."
    return typer.Option(
        "--output",
        "-o",
        help=f"{help_text} {note}" if note else help_text,
        show_default=False,
    )


def warn(messages: Iterable[str]) -> None:
    """Print each warning as ``warning: ...`` on stderr (never changes the exit code)."""
    for m in messages:
        print(f"warning: {m}", file=sys.stderr)


def info(message: str) -> None:
    """Progress and results meant for a person, on stderr (stdout stays for data); nothing
    with ``vil --quiet``."""
    if not progress.QUIET:
        print(message, file=sys.stderr)


def split_csv(value: str | None) -> tuple[str, ...] | None:
    if value is None:
        return None
    parts = tuple(p.strip() for p in value.split(",") if p.strip())
    return parts or None


def stage_config(
    cls: type[T],
    config: Path | None,
    stage: str,
    values: Mapping[str, Any],
    options: Mapping[str, str] | None = None,
) -> tuple[T, Origins]:
    """``cls`` from its defaults, the ``stage`` section of ``config`` and the given options
    (None = not given): defaults < pipeline file < command line. Returns it with the
    :class:`~vilcli.config.Origins` of its values: run the stage inside
    ``origins.blame()`` so that a parameter the data rejects names its option or the file.

    ``options`` maps fields to option names that are not ``--field-name``.
    """
    from vilcli.config import configure, stage_section

    return configure(cls, stage_section(config, stage), values, config, options)


def parse_floats(value: str, option: str) -> tuple[float, ...]:
    """``"1,2.5,-3"`` -> (1.0, 2.5, -3.0); a UsageError naming ``option`` (which should
    show the value, e.g. ``--start 1,x``) otherwise."""
    from vilcli.errors import UsageError

    try:
        return tuple(float(v) for v in value.split(","))
    except ValueError:
        raise UsageError("is not a comma-separated list of numbers", option) from None
