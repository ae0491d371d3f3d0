"""The figures ``make reproduce`` writes: one name per figure, and exactly those the report
lists. Read from the Makefile's own commands (``make -n -B reproduce``), so a figure added
to a stage or a changed selection shows up here."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import pytest

from tests.support.data import REPO
from vilcli.plots.stiffness import figure_files
from vilcli.report.page import FIGURES
from vilcli.stages.report import still_path

COMPARE = ("error", "impulse", "stiffness", "path3d")


def _commands(tmp_path: Path) -> list[list[str]]:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    stamp = tmp_path / "stamp"
    stamp.touch()
    proc = subprocess.run(
        ["make", "-n", "-B", "reproduce", "VIL=vil", "BIN=/no-such-venv", f"STAMP={stamp}"],
        cwd=REPO, capture_output=True, text=True, check=True,
    )  # fmt: skip
    text = proc.stdout.replace("\\\n", " ")
    return [shlex.split(line) for line in text.splitlines() if line.startswith("vil ")]


def _option(cmd: list[str], name: str) -> str | None:
    return cmd[cmd.index(name) + 1] if name in cmd else None


def _figures(cmd: list[str]) -> list[Path]:
    """The figure files one ``vil`` command of the Makefile writes."""
    plots = _option(cmd, "--plots")
    if plots is None:
        return []
    folder = Path(plots)
    stem = Path(_option(cmd, "-o") or "").stem
    if cmd[1] == "fit":
        return [folder / f"{stem}-field.png"]
    if cmd[1] == "stiffness":  # (without -o: figures only, named by --prefix)
        stem = _option(cmd, "--prefix") or Path(_option(cmd, "-o") or "stiffness").stem
        picked = _option(cmd, "--figures")
        return [folder / n for n in figure_files(stem, picked.split(",") if picked else None)]
    if cmd[1] == "compare":
        prefix = _option(cmd, "--prefix") or "compare"
        return [folder / f"{prefix}-{k}.png" for k in COMPARE]
    raise AssertionError(f"unexpected --plots in {cmd}")


def test_every_figure_has_one_name_and_the_report_lists_them_all(tmp_path: Path) -> None:
    cmds = _commands(tmp_path)
    stiffness = [c for c in cmds if c[1] == "stiffness"]
    # the three stiffness artifacts, and the robot's figures drawn as a stage of their own
    assert sorted(_option(c, "-o") is None for c in stiffness) == [False, False, False, True]
    written = [f for c in cmds for f in _figures(c)]
    twice = [f for f, n in Counter(written).items() if n > 1]
    assert not twice, f"written by two stages: {twice}"
    made = {(f.parent.parent.name, f.name) for f in written}
    listed = {(exp, name) for exp, name, _ in FIGURES}
    assert made == listed, (sorted(made - listed), sorted(listed - made))
    assert len(FIGURES) == len(listed)  # the report lists each once


def test_the_makefile_tracks_every_file_the_report_writes(tmp_path: Path) -> None:
    (report,) = [c for c in _commands(tmp_path) if c[1] == "report"]
    md = Path(_option(report, "-o") or "")
    m = re.search(r"^REPORT\s*:=\s*(.+)$", (REPO / "Makefile").read_text(), flags=re.M)
    assert m, "no REPORT := ... in the Makefile"
    assert m.group(1).split() == [str(md), str(md.with_suffix(".html")), str(still_path(md))]


def test_the_report_uses_the_still_stage_and_it_is_not_a_figure(tmp_path: Path) -> None:
    """make reproduce renders the still with vil still beside the run (a PNG in a plots
    folder would be listed by the report as a figure: the arm twice) and gives it to the
    report."""
    cmds = _commands(tmp_path)
    (still,) = [c for c in cmds if c[1] == "still"]
    (report,) = [c for c in cmds if c[1] == "report"]
    png = Path(_option(still, "-o") or "")
    assert png.suffix == ".png" and "plots" not in png.parts, png
    assert still[2] == str(png.parent / "run-variable.yaml")
    assert _option(report, "--still") == str(png)
    assert cmds.index(still) < cmds.index(report)
