"""``vil ingest`` on MCAP recordings, end to end through the CLI (files from official writers)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from tests.support.data import REPO, assert_no_outputs, write_chatter_mcap
from tests.support.mcap_writers import WriteOptions, write_pose_stamped_mcap
from vilcli.artifacts.demoset import read_demoset


def _poses(n: int = 400) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) * 0.01
    x = np.column_stack([np.cos(t), np.sin(t), 0.1 * t])
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return t, x, q


def test_pose_stamped_to_demoset(tmp_path: Path, run_vil: Callable) -> None:
    t, x, q = _poses()
    src = write_pose_stamped_mcap(tmp_path / "rec.mcap", t, x, q, frame_id="base")
    r = run_vil("ingest", src, "-o", tmp_path / "d.yaml")
    assert r.code == 0, r.err
    d = read_demoset(tmp_path / "d.yaml")
    np.testing.assert_allclose(d.x, x, atol=1e-12)
    np.testing.assert_allclose(d.t, t, atol=1e-9)
    assert d.quat is not None and d.frame == "base" and d.units == "m"


def test_truncated_recording_recovers_with_warning(tmp_path: Path, run_vil: Callable) -> None:
    t, x, q = _poses(3000)
    src = write_pose_stamped_mcap(
        tmp_path / "rec.mcap", t, x, q, options=WriteOptions(chunk_size=8192)
    )
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.6 * len(data))])
    r = run_vil("ingest", cut, "-o", tmp_path / "d.yaml")
    assert r.code == 0, r.err
    assert r.err.startswith(f"warning: {cut.as_posix()}: recording is truncated: recovered ")
    d = read_demoset(tmp_path / "d.yaml")
    assert 0.4 * 3000 < d.n_samples < 0.7 * 3000
    np.testing.assert_allclose(d.x, x[: d.n_samples], atol=1e-12)


def test_truncated_before_first_chunk(tmp_path: Path, run_vil: Callable) -> None:
    t, x, q = _poses(3000)
    src = write_pose_stamped_mcap(
        tmp_path / "rec.mcap", t, x, q, options=WriteOptions(chunk_size=1 << 20)
    )
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[:2000])
    r = run_vil("ingest", cut, "-o", tmp_path / "d.yaml")
    assert r.code != 0
    assert r.err.strip() == f"error: {cut}: recording is truncated before its first complete chunk"
    assert_no_outputs(tmp_path, "d")


def test_no_usable_topic(tmp_path: Path, run_vil: Callable) -> None:
    path = write_chatter_mcap(tmp_path / "chatter.mcap")
    r = run_vil("ingest", path, "-o", tmp_path / "d.yaml")
    assert r.code != 0
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: no usable pose topic")
    assert "Traceback" not in r.err
    assert_no_outputs(tmp_path, "d")


def test_bundled_examples_mcap_equals_csv(run_vil: Callable, tmp_path: Path) -> None:
    root = REPO / "examples" / "point-to-point-3d"
    assert run_vil("ingest", root / "mcap", "-o", tmp_path / "m.yaml").code == 0
    assert run_vil("ingest", str(root / "csv" / "*.csv"), "-o", tmp_path / "c.yaml").code == 0
    m, c = read_demoset(tmp_path / "m.yaml"), read_demoset(tmp_path / "c.yaml")
    assert m.n_demos == c.n_demos == 5
    np.testing.assert_allclose(m.x, c.x, atol=1e-9)  # CSV keeps 9 decimals
    np.testing.assert_allclose(m.t, c.t, atol=1e-9)


def test_a_pipeline_source_that_is_not_there_names_the_pipeline(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tests.support.data import vil

    monkeypatch.chdir(tmp_path)  # the pipeline's sources are relative to the repository
    pipe = REPO / "pipelines" / "paper-constraints.yaml"
    r = vil("ingest", "-c", pipe, "-o", tmp_path / "d.yaml")
    assert r.code == 1
    assert r.err.strip() == (
        f"error: examples/constraints-2d/*.csv: glob matches no file (a source in {pipe}, "
        "where paths are relative to the working directory, not to the file)"
    )
    assert not (tmp_path / "d.yaml").exists()
    r = vil("ingest", "nothere*.csv", "-o", tmp_path / "d.yaml")  # given: no hint
    assert r.err.strip() == "error: nothere*.csv: glob matches no file"
