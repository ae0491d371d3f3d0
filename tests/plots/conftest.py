"""Fixtures of the figure tests: the figures a plotting call draws, kept for inspection."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Any]]:
    """Every matplotlib Figure saved through ``vilcli.plots.save.save_png`` during the
    test, in order (the PNG is still rendered and written as usual)."""
    import vilcli.plots.save as save

    figures: list[Any] = []
    real = save.save_png
    monkeypatch.setenv("VIL_FIGURE_WORKERS", "1")  # a forked worker's figures stay there

    def keep(fig: Any, path: Any, dpi: int) -> Any:
        figures.append(fig)
        return real(fig, path, dpi)

    monkeypatch.setattr(save, "save_png", keep)
    yield figures
