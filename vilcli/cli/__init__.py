"""The ``vil`` command line: a thin typer layer over the library.

Each subcommand lives in its own module, parses options, calls one library function and
writes its artifact. No maths here. Library imports happen inside the commands, so
``vil --help`` starts without numpy's heavy friends (mujoco, cvxpy, matplotlib, mcap).
"""

from __future__ import annotations

import os
import sys

import typer

from vilcli import __version__
from vilcli.cli import (
    bench,
    compare,
    evaluate,
    export,
    fit,
    ingest,
    preprocess,
    report,
    rollout,
    simulate,
    stiffness,
    still,
    sweep,
)

app = typer.Typer(
    name="vil",
    help=(
        "Learn a motion (a stable dynamical system, SEDS) and an impedance behaviour (a "
        "state-dependent stiffness) from demonstrations, and simulate them on a 7-DOF arm.\n\n"
        "Stages read and write artifacts (NAME.yaml manifest + NAME.npz arrays): "
        "ingest -> preprocess -> fit -> stiffness -> simulate."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"vil {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
    quiet: bool = typer.Option(
        False,
        "--quiet",
        "-q",
        help="No progress bars and no result lines on stderr (warnings and errors stay). "
        "Bars are drawn only when stderr is a terminal.",
    ),
) -> None:
    """vil: learn motion and impedance behaviours from human demonstrations."""
    from vilcli.cli.progress import set_quiet

    set_quiet(quiet)


def _register() -> None:
    for module in (
        ingest,
        preprocess,
        fit,
        rollout,
        evaluate,
        stiffness,
        simulate,
        still,
        compare,
        report,
        export,
        sweep,
        bench,
    ):
        module.register(app)


_register()


def main(argv: list[str] | None = None) -> None:
    """Console entry point: one-line errors, non-zero exit codes, no tracebacks.

    Exit codes: 0 done, 1 bad input (a file or its data), 2 a bad option value or usage,
    3 a simulation that diverged (the partial run is written), 70 an internal error (a bug),
    130 interrupted.
    """
    sys.exit(_run(sys.argv[1:] if argv is None else argv))


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: object = None,
    line: str | None = None,
) -> None:
    """A library's warning (numpy, cvxpy, ...) as one ``warning:`` line, no source line."""
    from vilcli.errors import one_line

    print(f"warning: {one_line(str(message), 300)} ({category.__name__})", file=sys.stderr)


def _run(argv: list[str]) -> int:
    import warnings

    if argv and not {"-h", "--help"} & set(argv):  # `vil` and `--help`: no ctypes (6 ms)
        from vilcli.fast.alloc import keep_freed_memory

        keep_freed_memory()

    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run_app(argv)


def _run_app(argv: list[str]) -> int:
    from vilcli.errors import VilError, one_line

    try:
        code = app(args=argv, prog_name="vil", standalone_mode=False)
    except VilError as exc:
        return _fail(str(exc), exc.exit_code)
    except typer.TyperException as exc:  # usage: bad option values, unknown options (exit 2)
        if type(exc).__name__ == "NoArgsIsHelpError":  # plain `vil` or `vil COMMAND`: help
            typer.echo(exc.format_message())
            return 0
        return _fail(exc.format_message(), int(getattr(exc, "exit_code", 2)))
    except (KeyboardInterrupt, typer.Abort):
        return _fail("interrupted", 130)
    except Exception as exc:  # a bug: say so in one line unless debugging
        if os.environ.get("VIL_DEBUG"):
            raise
        return _fail(
            f"internal error ({type(exc).__name__}: {one_line(str(exc), 300)}); "
            "rerun with VIL_DEBUG=1 for the traceback and report it",
            70,
        )
    return code if isinstance(code, int) else 0


def _fail(message: str, code: int) -> int:
    from vilcli.errors import one_line

    print(f"error: {one_line(message) or 'failed'}", file=sys.stderr)
    return code
