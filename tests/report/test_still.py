"""``vil still``: a frame of a run as PNG with its caption and provenance inside, and the
report using it (``vil report --still``) only when it shows the run being reported."""

from __future__ import annotations

import zlib
from pathlib import Path

import pytest

from tests.support.data import PNG_MAGIC, error_line, ok, vil
from vilcli.errors import InputError
from vilcli.report.page import png_header_size
from vilcli.sim.video import NoOffscreenGL
from vilcli.stages import still as still_mod
from vilcli.stages.report import run_report, still_path
from vilcli.stages.still import (
    CAPTION_KEY,
    RENDERED_KEY,
    RUN_KEY,
    png_text,
    read_still,
    render_run_still,
    write_still,
)


def _run_sha(run: Path) -> str:
    import yaml

    return str(yaml.safe_load(run.read_text())["payload"]["sha256"])


@pytest.fixture(scope="module")
def still(experiments: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("still") / "arm.png"
    r = vil("still", experiments / "point-to-point" / "run-variable.yaml", "-o", out,
            "--placeholder-ok")  # fmt: skip
    ok(r)
    return out


def _rendered(png: Path) -> bool:
    return png_text(png.read_bytes(), png)[RENDERED_KEY] == "yes"


def test_still_carries_its_caption_and_the_runs_payload_hash(
    experiments: Path, still: Path
) -> None:
    run = experiments / "point-to-point" / "run-variable.yaml"
    png = still.read_bytes()
    assert png.startswith(PNG_MAGIC)
    text = png_text(png, still)
    assert text[RUN_KEY] == _run_sha(run)
    assert text[RENDERED_KEY] in ("yes", "no")
    if _rendered(still):
        assert png_header_size(png) == (1280, 720)
        # the default instant: 20 ms after the 5 ms impulse at 0.5 s
        assert "run run-variable (scenario paper-variable) at t = 0.525 s" in text[CAPTION_KEY]
        assert "impulse on link7" in text[CAPTION_KEY]
    else:
        assert text[CAPTION_KEY].startswith("No still frame of the arm")
    frame = read_still(still, run)  # it shows this run
    assert frame.png == png and frame.caption == text[CAPTION_KEY]


def test_same_run_same_still_bytes(experiments: Path, still: Path, tmp_path: Path) -> None:
    again = tmp_path / "again.png"
    ok(vil("still", experiments / "point-to-point" / "run-variable.yaml", "-o", again,
           "--placeholder-ok"))  # fmt: skip
    assert again.read_bytes() == still.read_bytes()


def test_time_and_size_options(experiments: Path, tmp_path: Path) -> None:
    run = experiments / "point-to-point" / "run-variable.yaml"
    out = tmp_path / "small.png"
    r = vil("still", run, "-o", out, "--time", "0.8", "--width", "320", "--height", "200")
    if r.code != 0 and "no offscreen OpenGL" in r.err:
        pytest.skip("no offscreen OpenGL here")
    ok(r)
    png = out.read_bytes()
    assert png_header_size(png) == (320, 200)
    assert "at t = 0.8 s, as asked" in png_text(png, out)[CAPTION_KEY]
    assert "at t = 0.8 s" in r.err


def test_bad_time_or_output_is_one_line_and_writes_nothing(
    experiments: Path, tmp_path: Path
) -> None:
    run = experiments / "point-to-point" / "run-variable.yaml"
    out = tmp_path / "late.png"
    r = vil("still", run, "-o", out, "--time", "5")  # the test run lasts 1 s
    assert r.code == 2, r.err
    assert "--time" in error_line(r) and "outside the run [0, 0.999] s" in error_line(r)
    r = vil("still", run, "-o", tmp_path / "arm.jpg")
    assert r.code == 2 and "must be a .png file" in error_line(r)
    r = vil("still", tmp_path / "missing.yaml", "-o", out)
    assert r.code == 1 and "missing.yaml" in error_line(r)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_no_offscreen_gl_fails_unless_a_placeholder_is_asked_for(
    experiments: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vilcli.sim.video as video

    def no_gl(*_a: object, **_k: object) -> bytes:
        raise NoOffscreenGL("no offscreen OpenGL context could be created (egl: failed)")

    monkeypatch.setattr(video, "render_still", no_gl)
    run = experiments / "point-to-point" / "run-variable.yaml"
    out = tmp_path / "arm.png"
    with pytest.raises(NoOffscreenGL):
        write_still(run, out)
    assert not out.exists()
    frame = write_still(run, out, placeholder_ok=True)
    assert not frame.rendered and frame.time is None
    text = png_text(out.read_bytes(), out)
    assert text[RENDERED_KEY] == "no" and text[RUN_KEY] == _run_sha(run)
    assert "rendering is not available here (no offscreen OpenGL" in text[CAPTION_KEY]
    # the report says so, as when it renders (and fails) itself
    md = tmp_path / "rep" / "REPORT.md"
    md.parent.mkdir()
    done = run_report(experiments / "constraints", experiments / "point-to-point", md,
                      still_file=out)  # fmt: skip
    assert not done.still_rendered
    assert "rendering is not available here" in md.read_text()
    assert still_path(md).read_bytes() == out.read_bytes()


def test_report_uses_the_still_it_is_given(experiments: Path, still: Path, tmp_path: Path) -> None:
    md = tmp_path / "REPORT.md"
    r = vil("report", "--constraints", experiments / "constraints", "--point-to-point",
            experiments / "point-to-point", "--still", still, "-o", md)  # fmt: skip
    ok(r)
    assert still_path(md).read_bytes() == still.read_bytes()
    caption = png_text(still.read_bytes(), still)[CAPTION_KEY]
    assert caption in md.read_text()
    if _rendered(still):
        assert f"]({still_path(md).name})" in md.read_text()


def _forged(png: bytes, key: str, value: str) -> bytes:
    """``png`` with the iTXt chunk of ``key`` given another value (CRC recomputed)."""
    import struct

    pos, out = 8, png[:8]
    while pos < len(png):
        (n,) = struct.unpack("!I", png[pos : pos + 4])
        kind, data = png[pos + 4 : pos + 8], png[pos + 8 : pos + 8 + n]
        if kind == b"iTXt" and data.startswith(key.encode() + b"\0"):
            data = key.encode() + b"\0\0\0\0\0" + value.encode()
        out += struct.pack("!I", len(data)) + kind + data
        out += struct.pack("!I", zlib.crc32(kind + data))
        pos += 12 + n
    return out


def test_report_refuses_a_still_of_another_run_and_keeps_its_files(
    experiments: Path, still: Path, tmp_path: Path
) -> None:
    md = tmp_path / "REPORT.md"
    ok(vil("report", "--constraints", experiments / "constraints", "--point-to-point",
           experiments / "point-to-point", "--still", still, "-o", md))  # fmt: skip
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    stale = tmp_path / "stale.png"
    stale.write_bytes(_forged(still.read_bytes(), RUN_KEY, "0" * 64))
    plain = tmp_path / "plain.png"
    plain.write_bytes(still_mod.placeholder_png("not a still"))  # a PNG without the chunks
    broken = tmp_path / "broken.png"
    broken.write_bytes(still.read_bytes()[:60])  # inside the first text chunk
    no_end = tmp_path / "no-end.png"
    no_end.write_bytes(still.read_bytes()[:-12])  # every chunk but IEND
    cut = tmp_path / "cut.png"
    cut.write_bytes(still.read_bytes()[: len(still.read_bytes()) // 2])  # in the image data
    for bad, why in ((stale, "is a frame of another run than"),
                     (plain, "is not a still frame of vil still"),
                     (broken, "truncated or corrupt PNG (chunk b'iTXt')"),
                     (no_end, "truncated or corrupt PNG (no IEND chunk)"),
                     (cut, "truncated or corrupt PNG (chunk b'IDAT')")):  # fmt: skip
        r = vil("report", "--constraints", experiments / "constraints", "--point-to-point",
                experiments / "point-to-point", "--still", bad, "-o", md)  # fmt: skip
        assert r.code == 1, r.err
        line = error_line(r, bad)
        assert why in line, line
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert {k: after[k] for k in before} == before  # the report's files are untouched


def test_png_text_reads_text_and_refuses_corruption(tmp_path: Path) -> None:
    png = still_mod._with_text(still_mod.placeholder_png("x"), "a caption ü", "ab" * 32, True)
    path = tmp_path / "x.png"
    assert png_text(png, path) == {CAPTION_KEY: "a caption ü", RUN_KEY: "ab" * 32,
                                   RENDERED_KEY: "yes"}  # fmt: skip
    flipped = bytearray(png)
    flipped[40] ^= 0xFF  # inside the first text chunk: its CRC no longer matches
    with pytest.raises(InputError, match="truncated or corrupt PNG"):
        png_text(bytes(flipped), path)
    with pytest.raises(InputError, match="is not a PNG file"):
        png_text(b"GIF89a", path)


def test_render_run_still_validates_the_size(experiments: Path) -> None:
    from vilcli.errors import ConfigError

    with pytest.raises(ConfigError, match="frame size 8x720 is not valid"):
        render_run_still(experiments / "point-to-point" / "run-variable.yaml", size=(8, 720))
