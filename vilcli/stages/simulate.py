"""``vil simulate``: the learned DS and stiffness through the impedance controller, on the arm."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vilcli.artifacts.model import read_arm_model
from vilcli.artifacts.run import write_run
from vilcli.artifacts.scenario import read_scenario
from vilcli.artifacts.stiffness import read_stiffness_source
from vilcli.artifacts.store import (
    ArtifactTransaction,
    FigureStage,
    artifact_transaction,
    sha256_file,
)
from vilcli.errors import ConfigError, DivergedError, OutputError, UsageError, blame
from vilcli.fast.ds import velocity_function
from vilcli.impedance.source import position_function
from vilcli.sim.runner import ProgressFn, SimResult, simulate_with_response
from vilcli.sim.scenario import Scenario
from vilcli.stages import Notify, quiet
from vilcli.stages._runs import finite_part


@dataclass(frozen=True)
class SimulateRequest:
    """The files of one ``vil simulate``.

    Attributes:
        model: a 3-D ``vil.model`` artifact [m].
        scenario: a scenario file (schema ``vil.scenario``).
        output: the ``vil.run`` manifest to write.
        stiffness: the model's ``vil.stiffness`` artifact (needed for ``variable`` mode).
        duration: overrides the scenario's duration [s].
        mcap: also write the run log (MCAP, Foxglove schemas) here.
        video: also render the run (``.mp4``, ``.gif`` or a folder of PNG frames) here.
        plots: a folder for this run's figures.
        start_time_ns: the stamp of t = 0 in the run log [ns since the epoch]; None: the
            wall clock when the run starts (so the log differs from run to run).
        video_size: (width, height) of the video frames [px].
        video_fps: video frames per second of simulated time (real-time playback).
    """

    model: Path
    scenario: Path
    output: Path
    stiffness: Path | None = None
    duration: float | None = None
    mcap: Path | None = None
    video: Path | None = None
    plots: Path | None = None
    start_time_ns: int | None = None
    video_size: tuple[int, int] = (1280, 720)
    video_fps: float = 30.0


@dataclass(frozen=True)
class SimulateOutcome:
    """What ``vil simulate`` wrote: the run artifact, the run, and its side files."""

    output: Path
    result: SimResult
    files: tuple[Path, ...]

    @property
    def warnings(self) -> tuple[str, ...]:
        """A run that ended away from its goal (``stalled``) says why."""
        s = self.result.summary
        if s["status"] == "stalled":
            return (f"{self.output}: run stalled: {s.get('status_reason')}",)
        return ()

    def diverged(self) -> DivergedError | None:
        """The error to report when the run went unstable (the partial run was written)."""
        if self.result.status != "diverged":
            return None
        s = self.result.summary
        return DivergedError(
            f"the run diverged ({s.get('diverged_reason')}) at t = {s['duration_s']:.3f} s; "
            "the partial run was written",
            self.output,
        )


def run_simulate(
    req: SimulateRequest, progress: ProgressFn | None = None, notify: Notify = quiet
) -> SimulateOutcome:
    """Simulate the scenario; write the run with its log and video (one transaction), then
    its figures.

    A scenario with disturbances is also run without them (same start, same reference; from
    the first disturbance on, ``vilcli.sim.runner.simulate_with_response``), so that the
    summary holds each disturbance's own effect (:mod:`vilcli.sim.response`).
    """
    inputs = [req.model, req.scenario] + ([req.stiffness] if req.stiffness else [])
    if req.mcap is not None and req.mcap.suffix != ".mcap":
        raise OutputError("the run log must end in .mcap", req.mcap)
    video_dir = _video_format(req) == "frames"
    side_files = [p for p in (req.mcap, None if video_dir else req.video) if p is not None]
    with artifact_transaction(
        req.output,
        inputs=inputs,
        side_files=side_files,
        side_dirs=[req.video] if video_dir and req.video is not None else [],
        figures=req.plots,
    ) as tx:
        run = _simulate(req, notify, progress)
        start_ns = time.time_ns() if req.start_time_ns is None else req.start_time_ns
        _stage_side_files(tx, req, run, start_ns)
        figures = _figures(req.output, run.result, tx.figures)
        params = {
            "scenario": run.scenario.to_dict(),
            "model_sha256": run.model_sha256,
            "stiffness_sha256": run.stiffness_sha256,
        }
        write_run(tx, run.result, params=params, inputs=[*inputs, req.model.with_suffix(".npz")])
    return SimulateOutcome(req.output, run.result, (*side_files, *figures))


#: The option behind each video parameter (:func:`vilcli.sim.video.video_format`).
_VIDEO_OPTIONS = {"video": "--video", "video_size": "--video-size"}


def _video_format(req: SimulateRequest) -> str | None:
    """The format of ``--video`` (None: no video), checked before any input is read: an
    unknown suffix, no MP4 encoder or an odd MP4 frame size is a UsageError naming the
    option (exit 2), not a failure after the whole simulation."""
    if req.video is None:
        return None
    from vilcli.sim.video import mp4_encoder, video_format

    try:
        fmt = video_format(req.video)
        if fmt == "mp4":
            mp4_encoder(*req.video_size)
    except ConfigError as exc:
        raise UsageError(exc.message, _VIDEO_OPTIONS.get(exc.field or "", "--video")) from None
    return fmt


@dataclass(frozen=True)
class _Run:
    result: SimResult
    scenario: Scenario
    model_sha256: str
    stiffness_sha256: str | None


def _simulate(req: SimulateRequest, notify: Notify, progress: ProgressFn | None) -> _Run:
    scenario = read_scenario(req.scenario)
    if req.duration is not None:
        try:
            scenario = dataclasses.replace(scenario, duration=req.duration)
        except ConfigError as exc:
            raise UsageError(exc.message.removeprefix("duration: "), "--duration") from None
    model, model_art = read_arm_model(req.model)
    stiff_fn, stiff_sha = None, None
    if req.stiffness is not None:
        stiff, manifest = read_stiffness_source(req.stiffness, model, model_art.payload_sha256)
        _check_mode(scenario, manifest, req)
        stiff_fn, stiff_sha = position_function(stiff), str(manifest["payload"]["sha256"])
    elif scenario.stiffness_mode != "constant":
        raise ConfigError(
            f"stiffness mode {scenario.stiffness_mode!r} needs a stiffness artifact "
            "(from vil stiffness)",
            req.scenario,
        )
    ds = velocity_function(model)
    if scenario.disturbances:
        notify(
            f"simulating {req.output.name}, and from its first disturbance on without them "
            "(to isolate them)..."
        )
    with blame(req.scenario):  # e.g. an unreachable start: the scenario's fault
        result, responses = simulate_with_response(
            ds, stiff_fn, scenario, model.attractor, progress=progress
        )
    if responses:  # (none when the run diverged)
        for entry, resp in zip(result.summary["disturbances"], responses, strict=True):
            entry["response"] = resp
    return _Run(result, scenario, model_art.payload_sha256, stiff_sha)


def _check_mode(scenario: Scenario, manifest: dict[str, Any], req: SimulateRequest) -> None:
    """A time-indexed artifact for the time-indexed mode, K(x) for the variable mode."""
    index = (manifest.get("variant") or {}).get("index", "position")
    mode = scenario.stiffness_mode
    if mode == "time-indexed" and index != "time":
        raise ConfigError(
            "stiffness mode 'time-indexed' needs a time-indexed stiffness (vil stiffness "
            f"--index time); {req.stiffness} is indexed by position",
            req.scenario,
        )
    if mode == "variable" and index == "time":
        raise ConfigError(
            f"{req.stiffness} is time-indexed: give the scenario stiffness.mode: time-indexed",
            req.scenario,
        )


def _stage_side_files(
    tx: ArtifactTransaction, req: SimulateRequest, run: _Run, start_ns: int
) -> None:
    """The run log and the video, staged in the run's transaction."""
    if req.mcap is not None:
        from vilcli.sim.runlog import run_log_from_sim, write_run_log

        log = run_log_from_sim(
            run.result,
            start_time_ns=start_ns,
            scenario_sha256=sha256_file(req.scenario),
            model_sha256=run.model_sha256,
            stiffness_sha256=run.stiffness_sha256,
        )
        tx.add_file(req.mcap, lambda path: write_run_log(path, log))
    if req.video is not None:
        from vilcli.sim.video import render_video

        width, height = req.video_size
        tx.add_file(
            req.video,
            lambda path: render_video(
                run.result, path, fps=req.video_fps, width=width, height=height
            ),
        )


def _figures(out: Path, result: SimResult, stage: FigureStage | None) -> tuple[Path, ...]:
    """This run's figures (tracking error, stiffness eigenvalues, 3-D path), drawn into
    the transaction's figure folder; returns where they will be."""
    if stage is None:
        return ()
    from vilcli.plots.sim import plot_path_3d, plot_stiffness_eigenvalues, plot_tracking_error

    runs = {out.stem: finite_part(result, out)[0]}
    with stage.drawing() as folder:
        drawn = [
            fn(runs, folder / f"{out.stem}-{name}.png")
            for fn, name in (
                (plot_tracking_error, "error"),
                (plot_stiffness_eigenvalues, "stiffness"),
                (plot_path_3d, "path3d"),
            )
        ]
    return stage.final(drawn)
