"""Figures drawn in forked workers: the same bytes as in one process, in the order asked,
and a failure in a worker raised in the parent as raised there."""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from vilcli.errors import ConfigError
from vilcli.plots.parallel import WORKERS_ENV, draw_all, figure_workers
from vilcli.plots.save import save_png

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


def _figure(path: Path, k: int) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 3.0), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    t = np.linspace(0.0, 1.0, 200)
    ax.plot(t, np.sin((k + 1) * 6.0 * t), label=f"k = {k}")
    ax.legend()
    ax.set_title(f"figure {k} (pid-independent)")
    return save_png(fig, path, 80)


def _fails(path: Path) -> Path:
    raise ConfigError(f"no figure at {path.name}", field="figures")


def _draw(tmp: Path, workers: int, monkeypatch: pytest.MonkeyPatch) -> list[bytes]:
    monkeypatch.setenv(WORKERS_ENV, str(workers))
    tmp.mkdir()
    jobs = [partial(_figure, tmp / f"f{k}.png", k) for k in range(5)]
    paths = draw_all(jobs)
    assert paths == [tmp / f"f{k}.png" for k in range(5)]
    return [p.read_bytes() for p in paths]


def test_the_same_bytes_with_one_or_three_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    one = _draw(tmp_path / "one", 1, monkeypatch)
    three = _draw(tmp_path / "three", 3, monkeypatch)
    assert one == three
    assert len(set(one)) == 5  # five different figures


def test_a_worker_s_failure_is_raised_as_itself(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(WORKERS_ENV, "2")
    jobs = [partial(_figure, tmp_path / "a.png", 0), partial(_fails, tmp_path / "b.png")]
    jobs += [partial(_figure, tmp_path / "c.png", 2)]
    with pytest.raises(ConfigError, match=r"no figure at b\.png"):
        draw_all(jobs)
    assert (tmp_path / "a.png").is_file() and (tmp_path / "c.png").is_file()


def test_the_number_of_workers(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(WORKERS_ENV, "4")
    assert figure_workers(3) == 3 and figure_workers(9) == 4
    monkeypatch.setenv(WORKERS_ENV, "1")
    assert figure_workers(9) == 1
    monkeypatch.setenv(WORKERS_ENV, "many")
    assert figure_workers(9) == 1
