"""tools/forkserver.py, the fork server of ``make reproduce``: a stage run through it prints,
exits and writes as a fresh ``vil`` process does; without a server, or with another
environment, the client runs the fresh process itself."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.data import REPO

TOOL = REPO / "tools" / "forkserver.py"
VIL = Path(sys.executable).parent / "vil"

# Run under the server: each command through the client and as a fresh process; their
# stdout, stderr and exit codes, as JSON.
DRIVER = """
import json, subprocess, sys
tool, vil, runs = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
out = []
for cwd, args in runs:
    pair = []
    for cmd in ([sys.executable, "-S", "-E", tool, "vil", vil, *args], [vil, *args]):
        p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
        pair.append([p.returncode, p.stdout, p.stderr])
    out.append(pair)
print(json.dumps(out))
"""


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "VIL_FORKSERVER"}
    env["PYTHONPATH"] = str(REPO)
    env["MPLBACKEND"] = "Agg"
    return env


def _through_server(runs: list[tuple[Path, list[str]]]) -> list[list[list[object]]]:
    spec = json.dumps([[str(cwd), args] for cwd, args in runs])
    cmd = [sys.executable, str(TOOL), "run", "--", sys.executable, "-c", DRIVER]
    proc = subprocess.run(
        [*cmd, str(TOOL), str(VIL), spec], capture_output=True, text=True, env=_env(), timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    result: list[list[list[object]]] = json.loads(proc.stdout)
    return result


@pytest.fixture(autouse=True)
def _need_vil() -> None:
    if not VIL.exists() or not hasattr(os, "fork"):
        pytest.skip("needs the vil script beside the interpreter and os.fork")


def test_a_stage_through_the_server_is_a_fresh_process(tmp_path: Path) -> None:
    ingest = (REPO / "pipelines" / "paper-constraints.yaml").read_text()
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "p.yaml").write_text(ingest)
    (tmp_path / "b" / "p.yaml").write_text(ingest)
    examples = REPO / "examples"
    (tmp_path / "a" / "examples").symlink_to(examples)
    (tmp_path / "b" / "examples").symlink_to(examples)
    stage = ["ingest", "-c", "p.yaml", "-o", "demos.yaml"]
    runs = [
        (tmp_path, ["--version"]),
        (tmp_path, ["fit", "no-such-file.yaml", "-o", "m.yaml"]),  # exit 1, one error line
        (tmp_path, ["fit", "--no-such-option"]),  # usage: exit 2
        (tmp_path / "a", stage),
    ]
    results = _through_server(runs)
    for (cwd, args), (served, fresh) in zip(runs, results, strict=True):
        assert served == fresh, (cwd, args)
    assert [r[0][0] for r in results] == [0, 1, 2, 0]
    assert str(results[1][0][2]).startswith("error: ")
    # the fresh ingest of the driver wrote into a/ too (after the served one): compare it
    # with one served into b/
    (served_b, _), *_ = _through_server([(tmp_path / "b", stage)])
    assert served_b[0] == 0
    for name in ("demos.yaml", "demos.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_without_a_server_the_client_runs_vil_itself(tmp_path: Path) -> None:
    env = {**_env(), "VIL_FORKSERVER": str(tmp_path / "no-such-socket")}
    cmd = [sys.executable, "-S", "-E", str(TOOL), "vil", str(VIL), "--version"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    direct = subprocess.run([str(VIL), "--version"], capture_output=True, text=True, env=env)
    assert (proc.returncode, proc.stdout) == (0, direct.stdout)


def test_another_environment_is_refused() -> None:
    sys.path.insert(0, str(TOOL.parent))
    try:
        import forkserver
    finally:
        sys.path.pop(0)
    ours = {"PATH": "/bin", "PYTHONHASHSEED": "0", "MAKELEVEL": "1"}
    assert forkserver._same_environment({**ours, "MAKELEVEL": "2", "MAKEFLAGS": "-j"}, ours)
    assert not forkserver._same_environment({**ours, "PYTHONHASHSEED": "1"}, ours)
    assert not forkserver._same_environment({**ours, "OPENBLAS_NUM_THREADS": "1"}, ours)


def test_the_late_imports_wait_for_the_fits_or_an_idle_server() -> None:
    """PRELOAD in order; LATE (numba, mujoco: the simulation's) only once LATE_AFTER children
    were forked (make reproduce's ingests, preprocessing and fits) or after IDLE_S idle."""
    sys.path.insert(0, str(TOOL.parent))
    try:
        import forkserver as fs
    finally:
        sys.path.remove(str(TOOL.parent))
    steps, late = ["a", "b"], ["numba", "mujoco"]
    assert fs.next_step(steps, late, 0, 0.0) == "a"
    assert fs.next_step(steps, late, 0, 0.0) == "b"
    busy = 0.5 * fs.IDLE_S
    assert fs.next_step(steps, late, fs.LATE_AFTER - 1, busy) is None  # a fit may be coming
    assert late == ["numba", "mujoco"]
    assert fs.next_step(steps, late, fs.LATE_AFTER - 1, fs.IDLE_S) == "numba"  # idle: now
    assert fs.next_step(steps, late, fs.LATE_AFTER, 0.0) == "mujoco"  # the fits have started
    assert fs.next_step(steps, late, fs.LATE_AFTER, 0.0) is None and not steps and not late
    assert set(fs.LATE) >= {"numba", "mujoco"} and not set(fs.LATE) & set(fs.PRELOAD)


def test_a_stop_during_an_import_is_not_lost() -> None:
    """SIGTERM ends the server even when it arrives inside a weakref callback, as it does
    while the server imports (the import system's module-lock callbacks): a handler that
    raised there had its exception printed and dropped, and the server never ended."""
    code = (
        "import os, signal, sys, weakref; sys.path.insert(0, sys.argv[1])\n"
        "import forkserver as fs\n"
        "signal.signal(signal.SIGTERM, fs._stop)\n"
        "class T: pass\n"
        "def cb(_):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    for _ in range(1000): pass  # the handler runs here, inside the callback\n"
        "t = T(); r = weakref.ref(t, cb); del t\n"
        "assert fs._stopping, 'the stop was lost'\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(TOOL.parent)], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Exception ignored" not in proc.stderr, proc.stderr


def test_the_server_ends_when_its_command_ends_during_the_imports() -> None:
    """A command that ends at once stops the server in the middle of its first imports."""
    cmd = [sys.executable, str(TOOL), "run", "--", sys.executable, "-c", "pass"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
