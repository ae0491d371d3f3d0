"""``vil still``: one frame of a simulated run as PNG, with its caption and its provenance
inside the file.

The frame is the video renderer's (:func:`vilcli.sim.video.render_still`): the arm, the
reference path and point, the goal, the tool's path so far, the stiffness ellipsoid and the
force arrow. The PNG carries three international text chunks (``iTXt``, UTF-8), so a still
can stand on its own and the report can check that it shows the run it reports on:

- ``Description``: the caption (what the frame shows, when, which run);
- ``vil:run_sha256``: the SHA-256 of the run's payload (its manifest's ``payload.sha256``);
- ``vil:rendered``: ``yes``, or ``no`` for a placeholder (``placeholder_ok``: where no
  offscreen OpenGL exists, a small PNG that says why instead of an error).

The same run, time and size give the same bytes on the same renderer (no time stamps).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from vilcli.errors import ConfigError, InputError, OutputError

#: By default the frame shows the run this long after the end of its first disturbance
#: [s] (the video holds the force arrow 0.25 s after a 5 ms impulse); half way without one.
STILL_AFTER_S = 0.02
#: Default frame size [px] (the video's default, 720p).
STILL_SIZE = (1280, 720)
#: The smallest and largest side of a still [px].
MIN_SIZE, MAX_SIZE = 16, 4096

#: The PNG text keywords of a still (module docstring).
CAPTION_KEY = "Description"
RUN_KEY = "vil:run_sha256"
RENDERED_KEY = "vil:rendered"

_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class StillFrame:
    """A still and what it shows.

    Attributes:
        png: the PNG bytes, text chunks included.
        caption: what the frame shows (or why there is no frame, when not ``rendered``).
        rendered: False for the placeholder written where rendering is not available.
        run_sha256: the payload SHA-256 of the run it shows.
        time: the instant shown [s] (None for a placeholder).
    """

    png: bytes
    caption: str
    rendered: bool
    run_sha256: str
    time: float | None


def render_run_still(
    run_path: Path,
    *,
    time: float | None = None,
    size: tuple[int, int] = STILL_SIZE,
    placeholder_ok: bool = False,
) -> StillFrame:
    """A frame of the run ``run_path`` (a ``vil.run`` manifest) at ``time`` [s].

    Args:
        run_path: the run artifact.
        time: the instant to show [s]; None: STILL_AFTER_S after the end of the first
            disturbance, or half way through a run without one.
        size: (width, height) [px].
        placeholder_ok: where no offscreen OpenGL exists, return a placeholder PNG that
            says so (``rendered`` False) instead of raising.

    Raises:
        InputError: the run cannot be read.
        ConfigError: a bad time or size, or no offscreen OpenGL (unless ``placeholder_ok``).
    """
    from vilcli.artifacts.run import read_run

    width, height = size
    if not (MIN_SIZE <= width <= MAX_SIZE and MIN_SIZE <= height <= MAX_SIZE):
        raise ConfigError(
            f"frame size {width}x{height} is not valid (each side {MIN_SIZE} to {MAX_SIZE} px)",
            field="size",
        )
    run, manifest = read_run(run_path)
    run_sha = str(manifest["payload"]["sha256"])
    t_end = float(run.t[-1]) if len(run.t) else 0.0
    dists = run.scenario.disturbances
    if time is not None:
        if not 0.0 <= time <= t_end:
            raise ConfigError(f"time {time:g} s is outside the run [0, {t_end:g}] s", field="time")
        t, when = float(time), "as asked"
    elif dists:
        d0 = dists[0]
        t = d0.start + d0.duration + STILL_AFTER_S
        force = sum(f * f for f in d0.force) ** 0.5
        when = (
            f"{1000 * STILL_AFTER_S:.0f} ms after the {force:g} N x {1000 * d0.duration:g} ms "
            f"impulse on {d0.body}"
        )
    else:
        t, when = 0.5 * t_end, "half way"
    from vilcli.sim.video import NoOffscreenGL, render_still

    try:
        png = render_still(run, t, width=width, height=height)
    except NoOffscreenGL as exc:
        if not placeholder_ok:
            raise
        caption = f"No still frame of the arm: rendering is not available here ({exc})."
        png = placeholder_png(caption)
        return StillFrame(_with_text(png, caption, run_sha, False), caption, False, run_sha, None)
    caption = (
        f"The KUKA LWR4+ in MuJoCo, run {run_path.stem} (scenario "
        f"{run.scenario.name or '-'}) at t = {t:.3g} s, {when}: the reference path (blue line) "
        "and point (blue ball), the goal (green), the tool's path so far (orange), the "
        "stiffness ellipsoid at the tool (axes along the eigenvectors of K, coloured by its "
        "smallest eigenvalue) and the force arrow (red). A frame of the video renderer "
        "(vil simulate --video), rendered offscreen."
    )
    return StillFrame(_with_text(png, caption, run_sha, True), caption, True, run_sha, t)


def write_still(
    run_path: Path,
    output: Path,
    *,
    time: float | None = None,
    size: tuple[int, int] = STILL_SIZE,
    placeholder_ok: bool = False,
) -> StillFrame:
    """Render the still of ``run_path`` (:func:`render_run_still`) and write it to
    ``output`` (.png) atomically; nothing is written on failure."""
    from vilcli.artifacts.store import output_transaction

    if output.suffix.lower() != ".png":
        raise OutputError("the still frame must be a .png file", output)
    with output_transaction([output], inputs=[run_path]) as tx:
        frame = render_run_still(run_path, time=time, size=size, placeholder_ok=placeholder_ok)
        tx.add_file(output, frame.png)
        tx.commit_files()
    return frame


def read_still(path: Path, run_path: Path | None = None) -> StillFrame:
    """A still written by :func:`write_still`, checked; with ``run_path``, also that it
    shows that run (the payload hash in its manifest).

    Raises:
        InputError: not a PNG, not a vil still (no caption or run hash), or a frame of
            another run than ``run_path`` (render it again).
    """
    p = Path(path)
    try:
        png = p.read_bytes()
    except FileNotFoundError:
        raise InputError("still frame not found", p) from None
    except OSError as exc:
        raise InputError(f"cannot read the still frame ({exc.strerror})", p) from None
    text = png_text(png, p)
    missing = [k for k in (CAPTION_KEY, RUN_KEY, RENDERED_KEY) if k not in text]
    if missing:
        raise InputError(
            f"is not a still frame of vil still (no {', '.join(missing)} in its PNG text)", p
        )
    run_sha = text[RUN_KEY]
    if run_path is not None:
        from vilcli.artifacts.store import load_yaml

        doc = load_yaml(run_path, "run manifest")
        want = doc.get("payload", {}).get("sha256") if isinstance(doc, dict) else None
        if run_sha != want:
            raise InputError(
                f"is a frame of another run than {run_path} (payload {run_sha[:12]}, the run "
                f"has {str(want)[:12]}): render it again with vil still",
                p,
            )
    return StillFrame(png, text[CAPTION_KEY], text[RENDERED_KEY] == "yes", run_sha, None)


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


# --------------------------------------------------------------------------- PNG text
def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack("!I", len(data)) + kind + data + struct.pack("!I", zlib.crc32(kind + data))


def _itxt(key: str, value: str) -> bytes:
    """An uncompressed iTXt chunk (keyword, no language tag, UTF-8 text)."""
    return _chunk(b"iTXt", key.encode("latin-1") + b"\0\0\0\0\0" + value.encode("utf-8"))


def _with_text(png: bytes, caption: str, run_sha: str, rendered: bool) -> bytes:
    """``png`` with the still's text chunks right after its header chunk (IHDR)."""
    if not png.startswith(_SIGNATURE) or png[12:16] != b"IHDR":
        raise ValueError("not a PNG with an IHDR chunk first")
    end = 8 + 12 + struct.unpack("!I", png[8:12])[0]  # signature, IHDR (length+type+data+crc)
    chunks = b"".join(
        _itxt(k, v)
        for k, v in (
            (CAPTION_KEY, caption),
            (RUN_KEY, run_sha),
            (RENDERED_KEY, "yes" if rendered else "no"),
        )
    )
    return png[:end] + chunks + png[end:]


def png_text(png: bytes, path: Path) -> Mapping[str, str]:
    """The iTXt / tEXt chunks of a PNG (keyword -> text) before its image data; every chunk
    up to IEND is checked (length and CRC), so a truncated file is refused.

    Raises:
        InputError: not a PNG, or a truncated or corrupt chunk, or no IEND.
    """
    if not png.startswith(_SIGNATURE):
        raise InputError("is not a PNG file", path)
    out: dict[str, str] = {}
    pos, image = len(_SIGNATURE), False
    while True:
        head = png[pos : pos + 8]
        kind = head[4:]
        n = struct.unpack("!I", head[:4])[0] if len(head) == 8 else -1
        data = png[pos + 8 : pos + 8 + n] if n >= 0 else b""
        crc = png[pos + 8 + n : pos + 12 + n] if n >= 0 else b""
        if (
            n < 0
            or len(data) != n
            or len(crc) != 4
            or crc != struct.pack("!I", zlib.crc32(kind + data))
        ):
            where = f"chunk {kind!r}" if len(head) == 8 else "no IEND chunk"
            raise InputError(f"is a truncated or corrupt PNG ({where})", path)
        if kind == b"IEND":
            return out
        image = image or kind == b"IDAT"
        if not image and kind in (b"tEXt", b"iTXt"):
            out.update([_text_chunk(kind, data, path)])
        pos += 12 + n


def _text_chunk(kind: bytes, data: bytes, path: Path) -> tuple[str, str]:
    """(keyword, text) of a tEXt or an uncompressed iTXt chunk's data."""
    key, _, rest = data.partition(b"\0")
    try:
        if kind == b"tEXt":
            return key.decode("latin-1"), rest.decode("latin-1")
        if rest[:1] != b"\0":  # compressed iTXt: not what write_still writes
            return key.decode("latin-1"), ""
        _lang, _, rest = rest[2:].partition(b"\0")
        _tkey, _, value = rest.partition(b"\0")
        return key.decode("latin-1"), value.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"has a PNG text chunk that is not valid text ({kind!r})", path) from None
