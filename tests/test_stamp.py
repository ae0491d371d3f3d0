"""tools/stamp.py: a pipeline's sections, written only when they change, without numpy."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# runs the tool's main in this interpreter and reports whether numpy was imported
_RUN = (
    "import runpy, sys; ns = runpy.run_path(sys.argv[1]); code = ns['main'](sys.argv[2:]); "
    "print('numpy' in sys.modules); sys.exit(code)"
)


def _stamp(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-c", _RUN, str(ROOT / "tools" / "stamp.py"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)


def test_sections_written_once_and_numpy_never_imported(tmp_path: Path) -> None:
    out = tmp_path / "params"
    first = _stamp(str(ROOT / "pipelines" / "paper-point-to-point.yaml"), str(out))
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == "False"  # a stage section is YAML: 0.1 s without numpy
    names = sorted(p.name for p in out.iterdir())
    stages = ("ingest", "preprocess", "fit", "rollout", "evaluate", "stiffness")
    assert names == sorted(f"{n}.yaml" for n in (*stages, "stiffness_normalised"))
    fit = (out / "fit.yaml").read_text()
    assert "schema: vil.pipeline" in fit and "seds-likelihood" in fit
    for p in out.iterdir():  # an old time: a rewrite shows even on coarse file systems
        os.utime(p, ns=(1_000_000_000_000_000_000, 1_000_000_000_000_000_000))
    (out / "fit.yaml").write_text("schema: vil.pipeline\nversion: 1\nfit: {}\n")  # stale
    again = _stamp(str(ROOT / "pipelines" / "paper-point-to-point.yaml"), str(out))
    assert again.returncode == 0, again.stderr
    assert (out / "fit.yaml").read_text() == fit  # the stale section was rewritten
    kept = {p.name for p in out.iterdir() if p.stat().st_mtime_ns == 1_000_000_000_000_000_000}
    assert kept == set(names) - {"fit.yaml"}  # the unchanged ones were not


def test_a_bad_pipeline_is_one_line_and_exit_1(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema: vil.pipeline\nversion: 1\nfit: {method: nope}\n")
    r = _stamp(str(bad), str(tmp_path / "params"))
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "bad.yaml" in lines[0]
    assert not (tmp_path / "params" / "fit.yaml").exists()
