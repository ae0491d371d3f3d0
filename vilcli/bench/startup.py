"""``vil bench startup``: what a fresh ``vil`` process costs before it does any work.

Every ``make reproduce`` stage is its own process, so this floor is paid once per stage.
Each command runs ``repeat`` times in fresh interpreters; wall time and CPU time
(user + sys of the child) are printed with their ratio to a bare ``python -c "import
numpy"`` from the same run, the least any of our stages can cost, so the figures mean the
same on another machine:

- ``vil --help``: the command line alone (typer, the command modules);
- ``vil ingest`` and ``vil preprocess`` of the paper's 2-D demonstrations (three CSV
  files, 1200 samples): light stages, where the floor is most of the cost (imports, the
  manifest checks, the atomic writes).

The stages need the repository's examples (run from a checkout); without them only the
first two lines are printed.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The paper's 2-D demonstrations and their pipeline (repository checkout).
_ROOT = Path(__file__).resolve().parents[2]
_PIPELINE = _ROOT / "pipelines" / "paper-constraints.yaml"


def _vil() -> list[str]:
    vil = Path(sys.executable).parent / "vil"
    return [str(vil)] if vil.exists() else [sys.executable, "-m", "vilcli"]


def _child_cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def time_command(cmd: list[str], repeat: int, cwd: Path | None = None) -> dict[str, float]:
    """Median and best wall time and median CPU time of ``cmd`` in fresh processes [s]."""
    walls, cpus = [], []
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for _ in range(repeat):
        c0, t0 = _child_cpu(), time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=cwd, env=env)
        walls.append(time.perf_counter() - t0)
        cpus.append(_child_cpu() - c0)
    return {
        "median_s": statistics.median(walls),
        "best_s": min(walls),
        "cpu_s": statistics.median(cpus),
    }


def _line(name: str, row: dict[str, float], base: dict[str, float]) -> str:
    return (
        f"{name:<34} wall median {row['median_s'] * 1e3:6.0f} ms (best {row['best_s'] * 1e3:4.0f})"
        f"  cpu {row['cpu_s'] * 1e3:5.0f} ms  = {row['median_s'] / base['median_s']:4.2f}x wall, "
        f"{row['cpu_s'] / base['cpu_s']:4.2f}x cpu of bare numpy"
    )


def bench_startup(repeat: int = 9) -> dict[str, dict[str, float]]:
    """The floor of a ``vil`` process against ``import numpy`` (see the module docstring)."""
    out = {"numpy": time_command([sys.executable, "-c", "import numpy"], repeat)}
    out["help"] = time_command([*_vil(), "--help"], repeat)
    numpy = out["numpy"]
    print(
        f"{'python -c ' + repr('import numpy'):<34} wall median {numpy['median_s'] * 1e3:6.0f} ms "
        f"(best {numpy['best_s'] * 1e3:4.0f})  cpu {numpy['cpu_s'] * 1e3:5.0f} ms  (the limit)"
    )
    print(_line("vil --help", out["help"], out["numpy"]))
    if not _PIPELINE.is_file():
        print("(no repository checkout here: the stage figures need examples/)")
        return out
    with tempfile.TemporaryDirectory(prefix="vil-bench-startup-") as tmp:
        demos, train = Path(tmp) / "demos.yaml", Path(tmp) / "train.yaml"
        ingest = [*_vil(), "-q", "ingest", "-c", str(_PIPELINE), "-o", str(demos)]
        out["ingest"] = time_command(ingest, repeat, cwd=_ROOT)
        pre = [*_vil(), "-q", "preprocess", str(demos), "-c", str(_PIPELINE), "-o", str(train)]
        out["preprocess"] = time_command(pre, repeat, cwd=_ROOT)
    print(_line("vil ingest (2-D, 3 CSV files)", out["ingest"], out["numpy"]))
    print(_line("vil preprocess (2-D, 1200 samples)", out["preprocess"], out["numpy"]))
    print(f"over {repeat} fresh processes each; CPU is user + sys of the child")
    return out


def run(options: object) -> dict[str, dict[str, float]]:
    """``vil bench startup``."""
    return bench_startup()
