"""``vil bench simulate`` finds the bundled example from any working directory."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest


def test_the_benchmark_finds_its_example_from_another_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vilcli.bench.simulate as bench

    monkeypatch.chdir(tmp_path)
    bench = importlib.reload(bench)
    assert (bench.ROOT / bench.PIPELINE).is_file()
    assert (bench.ROOT / bench.SCENARIO).is_file()
    assert bench.ROOT != tmp_path
