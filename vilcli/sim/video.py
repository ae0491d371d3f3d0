"""Render a simulated run to an H.264 MP4, an animated GIF or PNG frames.

Rendering is offscreen, on the CPU where there is no GPU (Mesa's software rasteriser
behind EGL or OSMesa). The OpenGL context is created here rather than through
``mujoco.Renderer``, so it works whatever ``MUJOCO_GL`` was when mujoco was first imported:
the backend named by ``MUJOCO_GL`` (egl, osmesa, glfw) is tried first, then EGL, then
OSMesa. The replay only sets joint positions on a scratch ``MjData`` and runs the
kinematics; it never steps the physics.

Each frame shows the arm, the whole reference path (blue line) with the reference point
x_d(t) on it (blue ball), the goal (green ball), the tool's path so far (orange line), the
stiffness ellipsoid at the tool (diameter ``eigenvalue x k_size`` along each eigenvector of
K, coloured by its smallest eigenvalue on the viridis map over the run's range, as in the
run log), and a red arrow ending at the pushed body's centre of mass while a disturbance
acts (held ``arrow_hold_s`` longer: a 5 ms impulse would otherwise fall between frames).
A text overlay gives the time, the scenario, K's eigenvalues and the force.

Defaults: 1280x720 (720p, 16:9) at 30 fps: the common minimum for a paper's supplementary
video and what players and conference sites expect; H.264 (libx264, yuv420p, CRF 18) plays
everywhere. Frame k shows the step nearest to t = k / fps (real-time playback).

Outputs, by the suffix of ``path``: ``.mp4`` (the ffmpeg binary that the ``imageio-ffmpeg``
wheel ships, else an ``ffmpeg`` on PATH; raw RGB frames piped to it), ``.gif`` (Pillow), no
suffix: a folder of PNG frames.
"""

from __future__ import annotations

import importlib
import itertools
import math
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vilcli.errors import ConfigError
from vilcli.sim.arm import Arm, load_arm
from vilcli.sim.runner import SimResult
from vilcli.sim.scene import eigenvalue_range, ellipsoid_frame, unit_interval, viridis

#: Default camera: the paper's workspace (x < 0) seen from the -x side, the motion (along y)
#: crossing the image from right to left.
CAMERA = {"lookat": (-0.45, -0.1, 0.32), "distance": 1.55, "azimuth": -35.0, "elevation": -30.0}

#: Default frame size [px] and rate [1/s] (see the module doc).
DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_FPS = 1280, 720, 30.0


@dataclass(frozen=True)
class VideoStyle:
    """Markers of the video.

    Attributes:
        k_size: stiffness ellipsoid diameter per eigenvalue [m per N/m] (as the run log).
        force_length: arrow length per newton [m/N].
        arrow_hold_s: how long the arrow stays after the force stops [s].
        path_step_s: spacing of the reference path's and the trail's segments [s].
        alpha: opacity of the ellipsoid.
    """

    k_size: float = 1e-3
    force_length: float = 0.01
    arrow_hold_s: float = 0.25
    path_step_s: float = 0.02
    alpha: float = 0.4


class NoOffscreenGL(ConfigError):
    """No offscreen OpenGL context can be made here (no EGL, OSMesa or display)."""


def offscreen_context(width: int, height: int) -> tuple[Any, str]:
    """Create and make current an offscreen OpenGL context; returns (context, backend name).

    Raises:
        NoOffscreenGL: no backend works here (the message lists what each one said).
    """
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    order = [b for b in (wanted, "egl", "osmesa") if b in ("egl", "osmesa", "glfw")]
    errors = []
    for name in dict.fromkeys(order):
        try:
            module = importlib.import_module(f"mujoco.{name}")
            ctx = module.GLContext(width, height)
            ctx.make_current()
            return ctx, name
        except Exception as exc:  # each backend fails in its own way
            errors.append(f"{name}: {type(exc).__name__}: {exc}".splitlines()[0])
    raise NoOffscreenGL(
        "no offscreen OpenGL context could be created (" + "; ".join(errors) + "); "
        "install Mesa's EGL or OSMesa, or set MUJOCO_GL before starting Python"
    )


def frame_steps(run: SimResult, fps: float) -> np.ndarray:
    """Step index of each frame: the step nearest to t = k / fps, k = 0 .. ceil(T fps) - 1."""
    n = len(run.t)
    dt = run.scenario.dt
    count = max(1, math.ceil(n * dt * fps - 1e-9)) if n else 0
    return np.minimum(np.rint(np.arange(count) / (fps * dt)).astype(int), n - 1)


def render_frames(
    run: SimResult,
    *,
    fps: float = DEFAULT_FPS,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    arm: Arm | None = None,
    camera: dict[str, Any] | None = None,
    style: VideoStyle | None = None,
    steps: Sequence[int] | None = None,
) -> Iterator[np.ndarray]:
    """Frames of the run at ``fps`` (simulated time), each (height, width, 3) uint8 RGB;
    or of the given ``steps`` (indices into ``run.t``) instead."""
    import mujoco

    arm = load_arm() if arm is None else arm
    model = arm.model
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    st = VideoStyle() if style is None else style
    ctx, _ = offscreen_context(width, height)
    try:
        data = mujoco.MjData(model)
        scene = mujoco.MjvScene(model, maxgeom=4000)
        # software rendering: skip the costly passes
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        opt = mujoco.MjvOption()
        cam = _camera({**CAMERA, **(camera or {})})
        scale = mujoco.mjtFontScale
        font = scale.mjFONTSCALE_150 if height >= 600 else scale.mjFONTSCALE_100
        con = mujoco.MjrContext(model, font)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        rect = mujoco.MjrRect(0, 0, width, height)
        rgb = np.zeros((height, width, 3), dtype=np.uint8)
        marks = _Marks(run, st)
        for i in frame_steps(run, fps) if steps is None else steps:
            data.qpos[:] = run.q[i]
            mujoco.mj_kinematics(model, data)
            mujoco.mjv_updateScene(
                model, data, opt, None, cam, int(mujoco.mjtCatBit.mjCAT_ALL), scene
            )
            labels = marks.draw(scene, int(i), data, arm)
            mujoco.mjr_render(rect, scene, con)
            left, right = labels
            mujoco.mjr_overlay(
                mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, rect,
                left, right, con,
            )  # fmt: skip
            mujoco.mjr_readPixels(rgb, None, rect, con)
            yield np.flipud(rgb).copy()
    finally:
        ctx.free()


def _camera(cfg: dict[str, Any]) -> Any:
    import mujoco

    cam = mujoco.MjvCamera()
    cam.lookat[:] = cfg["lookat"]
    cam.distance = float(cfg["distance"])
    cam.azimuth = float(cfg["azimuth"])
    cam.elevation = float(cfg["elevation"])
    return cam


class _Marks:
    """The run's markers, drawn into an ``MjvScene`` after ``mjv_updateScene``."""

    def __init__(self, run: SimResult, style: VideoStyle) -> None:
        self.run, self.style = run, style
        dt = run.scenario.dt
        self.path_every = max(1, round(style.path_step_s / dt))
        self.k_range = eigenvalue_range(run.K)
        self.windows = []  # (first step, step it stops, end of the arrow's hold, disturbance)
        hold = round(style.arrow_hold_s / dt)
        for dist in run.scenario.disturbances:
            s0 = round(dist.start / dt)
            s1 = s0 + max(1, round(dist.duration / dt))
            if np.any(np.asarray(dist.force) != 0.0):
                self.windows.append((s0, s1, s1 + hold, dist))
        ref = run.x_ref[:: self.path_every]
        self.ref = ref[np.all(np.isfinite(ref), axis=1)]

    def draw(self, scene: Any, i: int, data: Any, arm: Arm) -> tuple[str, str]:
        """Add the markers of step ``i``; returns the overlay's (labels, values) text."""
        run, st = self.run, self.style
        blue, orange = (0.15, 0.35, 0.95, 1.0), (1.0, 0.55, 0.1, 1.0)
        _polyline(scene, self.ref, 2.0, blue)
        _polyline(scene, np.vstack([run.x[: i + 1 : self.path_every], run.x[i]]), 5.0, orange)
        _sphere(scene, run.goal, 0.018, (0.1, 0.8, 0.2, 1.0))
        _sphere(scene, run.x_ref[i], 0.012, blue)
        labels = ["t", "scenario", "K eigenvalues"]
        values = [f"{run.t[i]:5.2f} s", run.scenario.name or "-", "-"]
        k = run.K[i]
        if np.all(np.isfinite(k)) and np.all(np.isfinite(run.x[i])):
            s, rot = ellipsoid_frame(k)
            rgb = viridis(unit_interval(float(s[0]), *self.k_range))
            half = 0.5 * st.k_size * np.maximum(s, 1e-9)
            _ellipsoid(scene, run.x[i], half, rot, (*rgb, st.alpha))
            values[2] = " / ".join(f"{v:.0f}" for v in s) + " N/m"
        for s0, s1, end, dist in self.windows:
            if s0 <= i < end:
                f = np.asarray(dist.force, dtype=float)
                tip = data.xipos[arm.body_id(dist.body)]
                length = st.force_length * float(np.linalg.norm(f))
                _arrow(scene, tip - length * f / np.linalg.norm(f), tip, (0.9, 0.1, 0.1, 1.0))
                labels.append("force")
                acting = "" if i < s1 else f" (shown {st.arrow_hold_s:g} s longer)"
                values.append(f"{np.linalg.norm(f):.0f} N for {dist.duration * 1e3:.0f} ms{acting}")
        return "\n".join(labels), "\n".join(values)


def _add(scene: Any, kind: Any, size: Any, pos: Any, mat: Any, rgba: Any) -> Any:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        geom,
        int(kind),
        np.asarray(size, dtype=float),
        np.asarray(pos, dtype=float),
        np.asarray(mat, dtype=float).ravel(),
        np.asarray(rgba, dtype=np.float32),
    )
    scene.ngeom += 1
    return geom


def _sphere(scene: Any, pos: Any, radius: float, rgba: tuple[float, ...]) -> None:
    import mujoco

    _add(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [radius, 0, 0], pos, np.eye(3), rgba)


def _ellipsoid(scene: Any, pos: Any, half: Any, rot: Any, rgba: tuple[float, ...]) -> None:
    import mujoco

    _add(scene, mujoco.mjtGeom.mjGEOM_ELLIPSOID, half, pos, rot, rgba)


def _polyline(scene: Any, points: np.ndarray, width: float, rgba: tuple[float, ...]) -> None:
    """Consecutive points joined by line segments ``width`` pixels wide."""
    import mujoco

    kind = int(mujoco.mjtGeom.mjGEOM_LINE)
    for a, b in itertools.pairwise(points):
        if np.array_equal(a, b):
            continue
        geom = _add(scene, kind, np.zeros(3), np.zeros(3), np.eye(3), rgba)
        if geom is None:
            return
        mujoco.mjv_connector(geom, kind, width, np.asarray(a), np.asarray(b))


def _arrow(scene: Any, start: np.ndarray, end: np.ndarray, rgba: tuple[float, ...]) -> None:
    import mujoco

    kind = int(mujoco.mjtGeom.mjGEOM_ARROW)
    geom = _add(scene, kind, np.zeros(3), np.zeros(3), np.eye(3), rgba)
    if geom is not None:
        mujoco.mjv_connector(geom, kind, 0.012, np.asarray(start), np.asarray(end))


def render_video(
    run: SimResult,
    path: str | os.PathLike[str],
    fps: float = DEFAULT_FPS,
    *,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    arm: Arm | None = None,
    camera: dict[str, Any] | None = None,
    style: VideoStyle | None = None,
) -> Path:
    """Render ``run`` to ``path`` (.mp4, .gif, or a folder of PNG frames); returns the path.

    Args:
        run: a simulated run.
        path: output; its suffix picks the format (see module doc).
        fps: frames per second of simulated time (playback in real time).
        width, height: frame size [px]; even numbers for MP4 (yuv420p).
        arm: the arm model to replay on (a fresh one by default).
        camera: overrides of ``CAMERA`` (lookat, distance, azimuth, elevation).
        style: marker scales (``VideoStyle``).

    Raises:
        ConfigError: unknown suffix, bad size or rate, MP4 without ffmpeg, no offscreen
            OpenGL.
    """
    out = Path(path)
    try:
        fmt = video_format(out)
        ffmpeg = mp4_encoder(width, height) if fmt == "mp4" else None
    except ConfigError as exc:
        raise ConfigError(exc.message, out) from None
    if not (math.isfinite(fps) and fps > 0) or width < 16 or height < 16:
        raise ConfigError(f"video size {width}x{height} at {fps} fps is not valid", out)
    frames = render_frames(
        run, fps=fps, width=width, height=height, arm=arm, camera=camera, style=style
    )
    if fmt == "gif":
        _write_gif(frames, out, fps)
    elif fmt == "mp4":
        assert ffmpeg is not None
        write_mp4(frames, out, fps, width, height, ffmpeg)
    else:
        _write_pngs(frames, out)
    return out


def render_still(
    run: SimResult,
    t: float,
    *,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    arm: Arm | None = None,
    camera: dict[str, Any] | None = None,
    style: VideoStyle | None = None,
) -> bytes:
    """One frame of ``run`` as PNG bytes: the step nearest to time ``t`` [s], drawn as in
    the video (arm, reference path, trail, stiffness ellipsoid, force arrow, overlay).

    The PNG has no metadata (no time stamp): the same run gives the same bytes on the
    same renderer.

    Raises:
        ConfigError: bad size, or no offscreen OpenGL here.
    """
    import io

    from PIL import Image

    if width < 16 or height < 16:
        raise ConfigError(f"frame size {width}x{height} is not valid")
    if len(run.t) == 0:
        raise ConfigError("the run has no steps to render")
    step = int(np.argmin(np.abs(np.asarray(run.t) - t)))
    frames = render_frames(
        run, width=width, height=height, arm=arm, camera=camera, style=style, steps=[step]
    )
    frame = next(iter(frames))
    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


#: The video formats, by the suffix of the path (any case); no suffix: a folder of PNGs.
VIDEO_FORMATS = {".mp4": "mp4", ".gif": "gif", "": "frames"}


def video_format(path: str | os.PathLike[str]) -> str:
    """The format a video path asks for: ``"mp4"``, ``"gif"`` or ``"frames"`` (a folder).

    Cheap (no rendering, no file access): callers check it before any work.

    Raises:
        ConfigError: another suffix (``field="video"``, no path).
    """
    suffix = Path(path).suffix.lower()
    fmt = VIDEO_FORMATS.get(suffix)
    if fmt is None:
        raise ConfigError(
            f"format {suffix!r} not supported (use .mp4, .gif or a folder)", field="video"
        )
    return fmt


def mp4_encoder(width: int, height: int) -> str:
    """The ffmpeg binary that will encode an MP4 of ``width`` x ``height`` frames [px].

    Raises:
        ConfigError: no encoder here (``field="video"``), or an odd width or height, which
            yuv420p cannot hold (``field="video_size"``); no path.
    """
    ffmpeg = ffmpeg_executable()
    if ffmpeg is None:
        raise ConfigError(
            "no MP4 encoder here (install imageio-ffmpeg); write a .gif", field="video"
        )
    if width % 2 or height % 2:
        raise ConfigError(
            f"MP4 needs an even width and height, got {width}x{height}", field="video_size"
        )
    return ffmpeg


def ffmpeg_executable() -> str | None:
    """The ffmpeg binary of the imageio-ffmpeg wheel, else ``ffmpeg`` on PATH, else None."""
    try:
        import imageio_ffmpeg

        exe: str = imageio_ffmpeg.get_ffmpeg_exe()
        return exe
    except (ImportError, RuntimeError):
        return shutil.which("ffmpeg")


def _write_gif(frames: Iterator[np.ndarray], out: Path, fps: float) -> None:
    from PIL import Image

    images = [
        Image.fromarray(f).quantize(colors=128, method=Image.Quantize.FASTOCTREE) for f in frames
    ]
    if not images:
        raise ConfigError("the run has no frames to render", out)
    tmp = out.with_name(f".{out.name}.tmp")
    images[0].save(
        tmp,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=round(1000.0 / fps),
        loop=0,
        optimize=False,
    )
    os.replace(tmp, out)


def _write_pngs(frames: Iterator[np.ndarray], out: Path) -> None:
    from PIL import Image

    out.mkdir(parents=True, exist_ok=True)
    for k, frame in enumerate(frames):
        Image.fromarray(frame).save(out / f"frame_{k:05d}.png")


def write_mp4(
    frames: Iterator[np.ndarray], out: Path, fps: float, width: int, height: int, ffmpeg: str
) -> None:
    """Encode RGB frames (height, width, 3) uint8 as H.264 MP4 (replaced atomically).

    libx264, CRF 18, preset medium, yuv420p, ``+faststart`` (plays while downloading),
    no metadata and bit-exact muxing, so the same frames give the same bytes.
    """
    tmp = out.with_name(f".{out.name}.tmp")
    cmd = [
        ffmpeg, "-hide_banner", "-loglevel", "error", "-y",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
        "-framerate", f"{fps:g}", "-i", "-",
        "-an", "-c:v", "libx264", "-preset", "medium", "-crf", "18", "-pix_fmt", "yuv420p",
        "-movflags", "+faststart", "-map_metadata", "-1", "-fflags", "+bitexact",
        "-f", "mp4", str(tmp),
    ]  # fmt: skip
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=err)
        try:
            count = _pipe_frames(frames, proc, out, width, height)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        err.seek(0)
        message = err.read().decode(errors="replace").strip().splitlines()
    if proc.returncode != 0 or count == 0:
        tmp.unlink(missing_ok=True)
        code = proc.returncode
        why = message[-1] if message else ("no frames" if count == 0 else f"exit code {code}")
        raise ConfigError(f"ffmpeg failed to encode the video: {why}", out)
    os.replace(tmp, out)


def _pipe_frames(
    frames: Iterator[np.ndarray], proc: subprocess.Popen[bytes], out: Path, width: int, height: int
) -> int:
    """Write the frames to ffmpeg's stdin, close it and wait; returns the frames written."""
    assert proc.stdin is not None
    count = 0
    try:
        for frame in frames:
            if frame.shape != (height, width, 3):
                raise ConfigError(f"frame of shape {frame.shape}, not {height}x{width}", out)
            proc.stdin.write(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
            count += 1
    except BrokenPipeError:
        pass  # ffmpeg stopped: its message tells why
    finally:
        try:
            proc.stdin.close()
        except BrokenPipeError:
            pass
        proc.wait()
    return count


def video_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Frame count, duration [s], size [px] and rate [1/s] of a video, read with ffmpeg.

    Uses imageio-ffmpeg (``count_frames_and_secs`` and the metadata of ``read_frames``),
    which runs its ffmpeg binary: no ffprobe needed.
    """
    import imageio_ffmpeg

    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    reader = imageio_ffmpeg.read_frames(str(path))
    try:
        meta = next(reader)
    finally:
        reader.close()
    return {
        "frames": int(frames),
        "duration_s": float(secs),
        "size": tuple(int(v) for v in meta["size"]),
        "fps": float(meta["fps"]),
        "codec": str(meta.get("codec", "")),
        "bytes": Path(path).stat().st_size,
    }
