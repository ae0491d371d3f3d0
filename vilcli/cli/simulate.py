"""``vil simulate`` and ``vil compare``: the learned behaviour on a simulated KUKA LWR4+."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer

from vilcli.cli._common import info, output_option, warn
from vilcli.cli.progress import Bar

ModelPathArg = Annotated[
    Path, typer.Argument(metavar="MODEL.yaml", help="A vil.model artifact (3-D, m).")
]
ScenarioPathOpt = Annotated[
    Path,
    typer.Option(
        "--scenario",
        help="Scenario YAML (schema vil.scenario): start, duration, gains, disturbances.",
        show_default=False,
    ),
]
OutputOpt = Annotated[Path, output_option("run (vil.run)")]
StiffnessPathOpt = Annotated[
    Path | None,
    typer.Option(
        "--stiffness",
        help="The model's vil.stiffness artifact (needed for stiffness mode 'variable').",
        show_default=False,
    ),
]
DurationOpt = Annotated[
    float | None, typer.Option(help="Override the scenario's duration [s].", show_default=False)
]
McapOpt = Annotated[
    Path | None,
    typer.Option(
        help="Also write the run as an MCAP log that Foxglove shows as the arm (URDF on "
        "/robot_description, /tf, /joint_states, stiffness ellipsoid, force arrow), 100 Hz.",
        show_default=False,
    ),
]
StartTimeOpt = Annotated[
    str | None,
    typer.Option(
        "--start-time",
        help="Time of t = 0 in the MCAP log: ISO 8601 (2024-05-01T12:00:00Z) or integer "
        "ns since the epoch. Default: the wall clock at the start of the run.",
        show_default=False,
    ),
]
VideoOpt = Annotated[
    Path | None,
    typer.Option(
        help="Render the arm offscreen to an .mp4 (H.264), a .gif, or a folder of PNG frames.",
        show_default=False,
    ),
]
VideoSizeOpt = Annotated[str, typer.Option(help="Video frame size WIDTHxHEIGHT [px].")]
VideoFpsOpt = Annotated[
    float, typer.Option(min=1.0, max=240.0, help="Video frame rate (real-time playback) [1/s].")
]
PlotsOpt = Annotated[
    Path | None,
    typer.Option(
        help="Folder for PNG plots of this run (tracking error, stiffness, 3-D path).",
        show_default=False,
    ),
]


def simulate_cmd(
    model_path: ModelPathArg,
    scenario_path: ScenarioPathOpt,
    output: OutputOpt,
    stiffness_path: StiffnessPathOpt = None,
    duration: DurationOpt = None,
    mcap: McapOpt = None,
    start_time: StartTimeOpt = None,
    video: VideoOpt = None,
    video_size: VideoSizeOpt = "1280x720",
    video_fps: VideoFpsOpt = 30.0,
    plots: PlotsOpt = None,
) -> None:
    """Run the learned DS and stiffness through the Cartesian impedance controller.

    tau = J^T F + n(q, qdot), F = K(x)(x_d - x) + D(x)(xdot_d - xdot), on a 7-DOF KUKA LWR4+
    in MuJoCo at the scenario's dt. Exits with code 3 (and writes the partial run) if the
    run diverges.

    Example: vil simulate out/model.yaml --stiffness out/stiffness.yaml
    --scenario examples/scenarios/paper-variable.yaml -o out/run-variable.yaml
    """

    _import_mujoco_headless()
    from vilcli.stages.simulate import SimulateRequest, run_simulate

    req = SimulateRequest(
        model_path, scenario_path, output, stiffness_path, duration, mcap, video, plots,
        start_time_ns=None if start_time is None else _start_time_ns(start_time),
        video_size=_video_size(video_size),
        video_fps=video_fps,
    )  # fmt: skip
    with Bar(f"simulating {output.name}", total=1) as bar:
        done = run_simulate(req, progress=_progress(bar), notify=info)
    s = done.result.summary
    wall = done.result.wall_time_s
    rtf = s["duration_s"] / wall if wall > 0 else float("nan")
    info(
        f"wrote {done.output}: status {s['status']}, final error {s['final_error_m'] * 1e3:.3f} "
        f"mm, max tracking error {s['max_tracking_error_m'] * 1e3:.2f} mm, reached and held: "
        f"{'yes' if s['reached_and_held'] else 'no'}, MuJoCo warnings {s['mujoco_warnings']} "
        f"({rtf:.1f}x real time)"
    )
    for path in done.files:
        info(f"wrote {path}")
    warn(done.warnings)
    error = done.diverged()
    if error is not None:
        raise error


def _import_mujoco_headless() -> None:
    """Import mujoco without its GLFW binding (its cffi set-up is a fifth of mujoco's
    import time): a run needs no window system, and ``--video`` makes its own offscreen
    context (:func:`vilcli.sim.video.offscreen_context`). Only when mujoco is not imported
    yet and ``MUJOCO_GL`` is not set; the environment is left as it was."""
    import os
    import sys

    if "mujoco" in sys.modules or "MUJOCO_GL" in os.environ:
        return
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401
    finally:
        del os.environ["MUJOCO_GL"]


def _progress(bar: Bar) -> Callable[[int, int], None]:
    """The runner's progress(steps_done, steps_total) drawn on ``bar``."""

    def progress(done: int, total: int) -> None:
        bar.update(done, total)

    return progress


def _start_time_ns(text: str) -> int:
    """``--start-time``: integer ns since the epoch, or an ISO 8601 time (UTC if no zone)."""
    import datetime as dt

    from vilcli.errors import UsageError

    value = text.strip()
    if value.lstrip("-").isdigit():
        ns = int(value)
    else:
        try:
            when = dt.datetime.fromisoformat(value.replace("Z", "+00:00"))
        except ValueError:
            raise UsageError(
                f"{text!r} is neither ISO 8601 nor ns since the epoch", "--start-time"
            ) from None
        if when.tzinfo is None:
            when = when.replace(tzinfo=dt.UTC)
        delta = when - dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
        ns = (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1000
    if ns < 0:
        raise UsageError(f"{text!r} is before 1970", "--start-time")
    if ns >= _START_TIME_END_NS:
        raise UsageError(
            f"{text!r} is after 2037 (the run log's ROS 2 stamps end in January 2038)",
            "--start-time",
        )
    return ns


#: ``--start-time`` must be before 2038-01-01: the ROS 2 stamps of the run log hold their
#: seconds in an int32, which ends at 2038-01-19 (a run's stamps then fit for 18 days).
_START_TIME_END_NS = 2_145_916_800 * 1_000_000_000


def _video_size(text: str) -> tuple[int, int]:
    """``--video-size``: WIDTHxHEIGHT [px], each 16..4096."""
    from vilcli.errors import UsageError

    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise UsageError(f"{text!r} is not WIDTHxHEIGHT, e.g. 1280x720", "--video-size")
    w, h = int(parts[0]), int(parts[1])
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise UsageError(f"{text!r}: each side must be 16..4096 px", "--video-size")
    return w, h


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate_cmd)
