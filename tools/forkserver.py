"""A fork server for the Makefile: every ``vil`` stage of ``make reproduce`` without paying
the imports again.

    python tools/forkserver.py run -- COMMAND...       # serve while COMMAND (make) runs
    python -S -E tools/forkserver.py vil VIL ARGS...   # one ``vil ARGS`` through the server

A fresh ``vil`` stage spends 0.45 s importing numpy, typer and vilcli before any work, and
up to 2 s more on the libraries of its stage (matplotlib for figures, numba and
mujoco for a run): a third of the CPU time of ``make reproduce``,
which runs 18 stages. ``run`` opens a Unix socket in a private temporary folder, forks the
server and runs COMMAND with ``VIL_FORKSERVER`` naming the socket; when COMMAND ends the
server is stopped and the folder removed. The server imports those libraries once, in
steps, answering requests between the steps; for each request it forks a child that takes
the client's standard streams, working folder, environment and arguments and runs
``vilcli.cli`` as the ``vil`` script would (exit code, warnings and errors as from a fresh
process, interpreter shutdown included: non-daemon threads joined, ``atexit`` run).

A child is the same code on the same inputs, so the outputs are the bytes a fresh process
writes (``make reproduce`` checked file by file). The server only imports modules: it
starts no thread of its own and makes no OpenGL context, so a child may do anything a fresh
process does (numba's thread pools, MuJoCo's offscreen rendering, its own forks).

The client (``vil``) is standard library only (``-S -E``: 20 ms). It runs the real ``VIL``
instead, as a fresh process, when ``VIL_FORKSERVER`` is unset, the server does not answer,
or the client's environment differs from the server's in anything but make's own variables
(an environment read at import time would otherwise be the server's). Signals it receives
(SIGINT, SIGTERM, SIGHUP) are passed to the child, which runs in its own process group.
"""

from __future__ import annotations

import io
import json
import os
import select
import signal
import socket
import struct
import sys
import time
from typing import NoReturn, cast

#: Environment variable: the server's socket (set by ``run`` for COMMAND).
SOCKET_ENV = "VIL_FORKSERVER"
#: Variables that make and the shell set per recursion level, job or command; ignored when
#: the client's environment is compared with the server's (``VIL``: the Makefile's).
_IGNORED = frozenset(
    {"MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES", "MAKE_TERMOUT", "MAKE_TERMERR", "VIL"}
    | {"_", "SHLVL", "PWD", "OLDPWD"}
)
#: What the server imports, one module per step, answering the requests that wait between
#: two steps (the base first: every stage needs it; then in the order make's stages need
#: them). One module per step: a request waits at most one import (numba's, 0.4 s, is the
#: longest); in steps of three, the stages early in ``make reproduce`` waited up to 0.8 s.
#: matplotlib.figure is three steps (matplotlib, its backend base, the axes and figure:
#: 0.2-0.3 s each); as one (0.5-0.8 s) the fits' requests waited for it.
PRELOAD: tuple[str, ...] = (
    "numpy", "yaml", "vilcli.cli",
    "vilcli.stages.ingest", "vilcli.data.mcap", "vilcli.stages.preprocess",
    "vilcli.stages.rollout", "vilcli.stages.evaluate", "vilcli.stages.fit", "vilcli.ds.fit",
    "matplotlib", "matplotlib.backend_bases", "matplotlib.figure",
    "matplotlib.backends.backend_agg", "matplotlib.patheffects",
    "mpl_toolkits.mplot3d", "vilcli.plots.ds", "vilcli.plots.stiffness",
    "vilcli.stages.stiffness", "vilcli.plots.sim", "vilcli.stages.compare",
)  # fmt: skip
#: What the server imports after PRELOAD, for the simulation and the report only: numba's
#: 0.4-0.6 s step made the point-to-point fit wait for it. These steps start once the
#: server has forked LATE_AFTER children (make reproduce's ingests, preprocessing and fits),
#: or when it has had no child and no request for IDLE_S (a make that starts later in the
#: chain, e.g. at the simulation, gets them at once).
LATE: tuple[str, ...] = ("mujoco", "numba", "vilcli.stages.simulate", "vilcli.stages.report")
LATE_AFTER = 6
IDLE_S = 0.3
_HEADER = struct.Struct("!I")


# ------------------------------------------------------------------------------ client
def client(vil: str, args: list[str]) -> int:
    """Run ``vil args`` through the server named by ``VIL_FORKSERVER``, else as ``vil``."""
    path = os.environ.get(SOCKET_ENV)
    conn = _connect(path) if path else None
    if conn is None:
        _exec(vil, args)
    request = json.dumps({"argv": [vil, *args], "cwd": os.getcwd(), "env": dict(os.environ)})
    data = request.encode()
    try:
        socket.send_fds(conn, [_HEADER.pack(len(data))], [0, 1, 2])
        conn.sendall(data)
        answer = _read_exactly(conn, 1)
    except OSError:
        answer = b""
    if answer != b"P":  # refused, or the server went away: a fresh process
        conn.close()
        _exec(vil, args)
    pid = struct.unpack("!q", _read_exactly(conn, 8))[0]
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda s, _f: _forward(pid, s))
    tail = _read_exactly(conn, 5)
    if len(tail) == 5 and tail[:1] == b"X":
        return struct.unpack("!i", tail[1:])[0]
    print("error: vil: the stage's process ended without an exit code", file=sys.stderr)
    return 70


def _connect(path: str) -> socket.socket | None:
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        conn.connect(path)
    except OSError:
        conn.close()
        return None
    return conn


def _exec(vil: str, args: list[str]) -> NoReturn:
    os.execv(vil, [vil, *args])


def _forward(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def _read_exactly(conn: socket.socket, n: int) -> bytes:
    """``n`` bytes from ``conn``, fewer if it closes first (retrying interrupted reads)."""
    buf = b""
    while len(buf) < n:
        try:
            chunk = conn.recv(n - len(buf))
        except InterruptedError:
            continue
        if not chunk:
            break
        buf += chunk
    return buf


# ------------------------------------------------------------------------------ server
def run(command: list[str]) -> int:
    """Serve on a fresh socket while ``command`` runs; return its exit code."""
    import shutil
    import subprocess
    import tempfile

    folder = tempfile.mkdtemp(prefix="vil-forkserver-")
    path = os.path.join(folder, "socket")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)  # requests wait here while the server imports
    env = {**os.environ, SOCKET_ENV: path}
    sys.stdout.flush()
    sys.stderr.flush()
    server = os.fork()
    if server == 0:
        _serve_forever(listener, env, os.getppid())
    listener.close()
    try:  # make's jobserver descriptors are passed on (close_fds=False)
        return subprocess.call(command, env=env, close_fds=False)
    except KeyboardInterrupt:
        return 130
    finally:
        _forward(server, signal.SIGTERM)
        os.waitpid(server, 0)
        shutil.rmtree(folder, ignore_errors=True)


#: SIGTERM was received: the server is to end. The handler only sets this (and the signal
#: module writes a byte to the wake-up pipe, which ends a wait in select): an exception
#: raised from a handler can land in a weakref callback of the import system, which prints
#: and drops it, and a server stopped while it imported then never ended.
_stopping = False
#: The server's wake-up pipe (read end, write end), closed in its children.
_wake: list[int] = []


def _stop(_sig: int, _frame: object) -> None:
    global _stopping
    _stopping = True


def _serve_forever(listener: socket.socket, env: dict[str, str], parent: int) -> NoReturn:
    """The server process: import in steps, fork a child per request; never returns. The
    children are reaped here, so that their CPU time is counted in the server's and
    ``time make reproduce`` shows it."""
    code = 0
    try:
        _wake[:] = os.pipe()
        for fd in _wake:
            os.set_blocking(fd, False)
        signal.set_wakeup_fd(_wake[1])
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the children and `run` get it
        os.environ.clear()
        os.environ.update(env)
        steps, late = list(PRELOAD), list(LATE)
        forked, idle_since = 0, time.monotonic()
        while os.getppid() == parent and not _stopping:
            step = next_step(steps, late, forked, time.monotonic() - idle_since)
            if step is not None:
                _preload(step)
            timeout = 0.0 if steps else 0.05 if late else 0.5
            busy = False
            while not _stopping:
                ready = select.select([listener, _wake[0]], [], [], timeout)[0]
                if _wake[0] in ready:
                    os.read(_wake[0], 512)  # (drained; the loop sees _stopping)
                if listener not in ready:
                    break
                conn, _ = listener.accept()
                forked += _answer(conn, listener, env)
                busy, timeout = True, 0.0
            if _reap(0.0) or busy:
                idle_since = time.monotonic()
    except BaseException:
        code = 1
    _reap(2.0)
    os._exit(code)


def next_step(steps: list[str], late: list[str], forked: int, idle_s: float) -> str | None:
    """The module to import now, taken from ``steps`` (PRELOAD's left) or ``late`` (LATE's),
    or None (wait): every PRELOAD step first; a LATE one once ``forked`` children were
    forked (at least LATE_AFTER) or the server has been idle ``idle_s`` >= IDLE_S seconds."""
    if steps:
        return steps.pop(0)
    if late and (forked >= LATE_AFTER or idle_s >= IDLE_S):
        return late.pop(0)
    return None


def _reap(patience: float) -> bool:
    """Reap the children that ended; wait up to ``patience`` seconds for the others.
    True if some are still running."""
    deadline = time.monotonic() + patience
    while True:
        try:
            pid, _status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return False
        if pid == 0:
            if time.monotonic() >= deadline:
                return True
            time.sleep(0.02)


def _preload(name: str) -> None:
    import importlib

    try:
        if name == "mujoco":  # as `vil simulate` imports it: without the GLFW binding
            from vilcli.cli.simulate import _import_mujoco_headless

            _import_mujoco_headless()
        else:
            importlib.import_module(name)
    except Exception:  # a child imports what the server could not, and reports it
        pass


def _answer(conn: socket.socket, listener: socket.socket, env: dict[str, str]) -> int:
    """Read one request; refuse it (``R``) or fork the child that runs it (``P``). Returns
    the number of children forked (0 or 1)."""
    fds: list[int] = []
    try:
        head, fds, _flags, _addr = socket.recv_fds(conn, _HEADER.size, 3)
        if len(head) != _HEADER.size or len(fds) != 3:
            return 0
        request = json.loads(_read_exactly(conn, _HEADER.unpack(head)[0]))
        argv = [str(a) for a in request["argv"]]
        theirs = {str(k): str(v) for k, v in request["env"].items()}
        if not _same_environment(theirs, env):
            conn.sendall(b"R")
            return 0
        sys.stdout.flush()
        sys.stderr.flush()
        if os.fork() == 0:
            listener.close()
            _child(conn, fds, argv, str(request["cwd"]), theirs)
        return 1
    except Exception:  # a bad request: the client, seeing no answer, runs a fresh process
        return 0
    finally:
        for fd in fds:
            os.close(fd)
        conn.close()


def _same_environment(theirs: dict[str, str], ours: dict[str, str]) -> bool:
    def relevant(env: dict[str, str]) -> dict[str, str]:
        return {k: v for k, v in env.items() if k not in _IGNORED}

    return relevant(theirs) == relevant(ours)


def _child(
    conn: socket.socket, fds: list[int], argv: list[str], cwd: str, env: dict[str, str]
) -> NoReturn:
    """Become the client's ``vil`` process; exit with its code (never returns)."""
    code = 70
    try:
        os.setpgid(0, 0)  # signals come from the client, once
        signal.set_wakeup_fd(-1)
        for fd in _wake:
            os.close(fd)
        _wake.clear()
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        fds.clear()
        cast("io.TextIOWrapper", sys.stdout).reconfigure(line_buffering=os.isatty(1))
        os.chdir(cwd)
        os.environ.clear()
        os.environ.update(env)
        sys.argv = argv
        conn.sendall(b"P" + struct.pack("!q", os.getpid()))
        code = _run_vil(argv[1:])
    finally:
        _shutdown()
        try:
            conn.sendall(b"X" + struct.pack("!i", code))
        finally:
            os._exit(code)


def _run_vil(args: list[str]) -> int:
    """What the ``vil`` script does, as an exit code."""
    from vilcli.cli import _run

    try:
        return _run(args)
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or 0
        print(exc.code, file=sys.stderr)
        return 1


def _shutdown() -> None:
    """The interpreter's shutdown as for a fresh process: join the non-daemon threads, run
    the ``atexit`` functions, flush the standard streams."""
    import atexit
    import threading

    try:
        threading._shutdown()  # type: ignore[attr-defined]
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass


def main(argv: list[str]) -> int:
    if len(argv) >= 2 and argv[0] == "vil":
        return client(argv[1], argv[2:])
    if len(argv) >= 2 and argv[0] == "run" and argv[1] == "--" and argv[2:]:
        return run(argv[2:])
    print(__doc__.split("\n\n")[1], file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
