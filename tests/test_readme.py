"""Every ``$ vil ...`` command in README.md runs, in order, on the bundled examples.

(``vil report`` needs the outputs of ``make reproduce``; the regression suite runs it.)
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.data import REPO

ROOT = REPO  # the repository root


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```console\n(.*?)```", text, flags=re.S)
    return [ln[2:].strip() for b in blocks for ln in b.splitlines() if ln.startswith("$ vil ")]


def test_readme_has_an_example_per_subcommand() -> None:
    used = {cmd.split()[1] for cmd in readme_commands()}
    wanted = {
        "ingest",
        "preprocess",
        "fit",
        "rollout",
        "evaluate",
        "stiffness",
        "simulate",
        "compare",
        "still",
        "report",
    }
    assert wanted <= used, f"README lacks examples of {sorted(wanted - used)}"
    assert "make reproduce" in (ROOT / "README.md").read_text()
    assert "make test" in (ROOT / "README.md").read_text()


@pytest.mark.slow
def test_readme_commands_run(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    (tmp_path / "out").mkdir()
    vil = Path(sys.executable).parent / "vil"
    env = dict(os.environ, MPLBACKEND="Agg")
    for cmd in readme_commands():
        if cmd.startswith("vil report"):
            continue
        out_dir = re.findall(r"out/readme/[^ ]*", cmd)
        if out_dir:
            (tmp_path / "out" / "readme").mkdir(exist_ok=True)
        proc = subprocess.run(
            f"{vil} {cmd.removeprefix('vil ')}",
            shell=True,
            cwd=tmp_path,
            capture_output=True,
            text=True,
            env=env,
        )
        assert proc.returncode == 0, f"{cmd}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr
    produced = {p.name for p in (tmp_path / "out" / "readme").iterdir()}
    for name in (
        "model.yaml",
        "stiffness.yaml",
        "run-variable.yaml",
        "run-variable.mcap",
        "compare-error.png",
        "arm.png",
    ):
        assert name in produced or (tmp_path / "out/readme/plots" / name).exists(), name


def test_readme_python_snippet_imports_resolve() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README lacks its Python example"
    imports = [ln for b in blocks for ln in b.splitlines() if ln.startswith("from vilcli")]
    assert len(imports) >= 3
    namespace: dict[str, object] = {}
    exec("\n".join(imports), namespace)  # the README's own import lines
    assert callable(namespace["fit"]) and callable(namespace["read_demoset"])
