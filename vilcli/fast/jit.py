"""numba-compiled versions of :mod:`vilcli.fast.kernels`, loaded on first use.

``kernels()`` returns the compiled entry points, or None when numba cannot be imported or
``VIL_NO_JIT`` is set to a non-empty value other than ``0``; callers then run the same
kernels as Python. numba is imported here only, and only when a fast path is first used
(``vil --help`` and the learning stages never import it).

Compiled code reaches MuJoCo through :func:`mj_link`: the addresses of the ``mjModel`` and
``mjData`` structs and of four C functions of the ``libmujoco`` the bindings load
(``mj_step1``, ``mj_step2``, ``mj_jacSite``, ``mj_solveM``), called directly from the
simulation loop (:func:`vilcli.fast.kernels.sim_steps`), so that a whole block of steps is
one call from Python; and the address of ``mjData.ncon`` (the loop returns after a step
with contacts), found from the header's layout and confirmed on a scratch ``MjData``
(:func:`ncon_offset`). A MuJoCo fatal error inside that loop cannot become a Python
exception (it ends the process); the loop only steps a model the bindings compiled.

Cache: the kernels are compiled with ``cache=True``; the machine code is stored in
``vilcli/fast/__pycache__`` (numba falls back to a per-user folder when that is not
writable, ``NUMBA_CACHE_DIR`` overrides both). numba keys it on ``kernels.py``'s source;
a stamp beside it (the hash of this module and the layouts) empties it when the
compilation set up here changes.
:func:`load` fetches one entry point's machine code for given arguments; from the cache it
skips numba's compiler registries (which only compiling needs), the largest part of
numba's start-up; on a cache miss it compiles as usual.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from vilcli.fast.layouts import MjLink

#: Environment variable that disables the compiled path (any value but "" or "0").
NO_JIT_ENV = "VIL_NO_JIT"


class Kernels(NamedTuple):
    """The compiled entry points of :mod:`vilcli.fast.kernels` (same signatures)."""

    ds_velocity_at: Callable[..., None]
    ds_euler: Callable[..., None]
    field_kd_at: Callable[..., None]
    field_kd_block: Callable[..., None]
    impedance_torque_at: Callable[..., None]
    sim_steps: Callable[..., int]


def jit_disabled() -> bool:
    """True when ``VIL_NO_JIT`` asks for the pure-Python path."""
    return os.environ.get(NO_JIT_ENV, "") not in ("", "0")


def kernels() -> Kernels | None:
    """The compiled kernels, or None (no numba, or disabled by ``VIL_NO_JIT``)."""
    if jit_disabled():
        return None
    return _compiled()


def warm_up() -> Kernels | None:
    """Load (or compile) the kernels the simulation and the one-point paths use, for the
    argument types they pass; returns :func:`kernels` (None if there are none).

    Each entry point is otherwise loaded at its first use (:func:`load`); this pays that
    cost up front, e.g. in a sweep worker before its clock starts. Cheap after the first
    call in a process.
    """
    k = kernels()
    if k is not None:
        _warm(k)
    return k


@functools.cache
def _warm(k: Kernels) -> None:
    import numpy as np

    from vilcli.fast import layouts as lay

    def z(*shape: int) -> np.ndarray:
        return np.zeros(shape)

    ds = lay.plain(lay.DSParams(z(1, 3), z(1, 3, 3), z(1), z(1, 3, 3), z(3)))
    load(k.ds_velocity_at, z(3), ds, z(3))
    load(k.ds_euler, z(3), 0.001, ds, lay.plain(lay.DSWork(z(3), z(1))), z(1, 6))
    field = z(lay.FIELD_HEAD + lay.FIELD_ROW3)
    load(k.field_kd_at, z(6)[::2], field, z(3, 3), z(3, 3))  # (x: layout "A", as at() passes)
    link = lay.MjLink(0, 0, 0, 0, 0, 0, 0, 0)
    buf = lay.StepBuffers(z(7), z(7), z(7), z(1), z(16), z(7), z(6, 7), z(6, 7))
    ctl = lay.ControlParams(z(7, 22), z(3, 7), 0, z(2, 3, 3), field)
    scratch = lay.StepScratch(z(2, 3, 3), z(7), z(6), z(6), z(6), z(6, 6))
    log = lay.RunLog(z(2, 22), z(1, 13), z(1, 3, 3), z(1, 16))
    warnings = np.zeros((8, 2), dtype=np.int32)[:, 1]  # (data.warning.number: strided)
    ints = np.zeros(4, dtype=np.int64)
    checks = lay.LoopChecks(z(7), warnings, ints, 100, 200, ints[:3].copy(), ints[:2].copy())
    args = tuple(lay.plain(a) for a in (link, buf, ctl, scratch, log, checks))
    load(k.sim_steps, *args, (0, 0, 0), False)


#: helpers compiled into the entry points (LLVM inlines them). Not ``inline="always"``:
#: numba's IR inliner miscompiled callers here whose variables share the callee's names.
_HELPERS = (
    "as_ds", "as_control", "weights", "ds_velocity", "curve_of", "stiffness_of_raw",
    "s_and_g", "logit3", "sigma3", "logit2", "sigma2", "kd2", "isolated_eig3", "eigvec3",
    "kd3", "pair3", "secant3", "secant_sum", "chunk3", "put_sym2", "put_sym3", "field_kd",
    "chol_factor", "chol_solve", "step_stiffness", "null_space_z", "impedance_torque", "state_row",
    "control_step", "check_step", "end_block",
)  # fmt: skip


@functools.cache
def _compiled() -> Kernels | None:
    try:
        import numba
        from numba.extending import register_jitable
    except ImportError:
        return None
    from vilcli.fast import kernels as src

    for name in _HELPERS:
        register_jitable(getattr(src, name))
    _register_mujoco_calls(src)
    _register_unowned(src)
    jit = numba.njit(cache=True)
    entries = Kernels(
        ds_velocity_at=jit(src.ds_velocity_at),
        ds_euler=jit(src.ds_euler),
        field_kd_at=jit(src.field_kd_at),
        field_kd_block=numba.njit(cache=True, nogil=True)(src.field_kd_block),
        impedance_torque_at=jit(src.impedance_torque_at),
        sim_steps=jit(src.sim_steps),
    )
    _drop_stale_cache(entries)
    return entries


def _drop_stale_cache(entries: Kernels) -> None:
    """Empty the kernels' cache when this module or the layouts changed since it was made.

    numba keys its cache on the source of ``kernels.py`` only; the intrinsics, overloads
    and inlining chosen here change the machine code too. A stamp file beside the cache
    holds the hash of both files.
    """
    from vilcli.fast import layouts

    try:
        dispatchers: tuple[Any, ...] = tuple(entries)
        folders = {Path(e._cache.cache_path) for e in dispatchers}
        digest = hashlib.sha256()
        for module in (__file__, layouts.__file__):
            digest.update(Path(module).read_bytes())
        for folder in folders:
            stamp = folder / "vilcli-jit.stamp"
            if stamp.is_file() and stamp.read_text() == digest.hexdigest():
                continue
            for e in dispatchers:
                if Path(e._cache.cache_path) == folder:
                    e._cache.flush()
            stamp.write_text(digest.hexdigest())
    except (AttributeError, OSError):  # numba's internals moved, or a read-only cache
        pass


def _register_unowned(src: Any) -> None:
    """``kernels.unowned``: the array's view with a null owner (``meminfo``), so that
    passing it to a function LLVM did not inline costs no atomic reference count."""
    from numba.core import types
    from numba.extending import intrinsic, overload

    @intrinsic
    def view_without_owner(typingctx, arr):
        if not isinstance(arr, types.Array):
            return None

        def codegen(context, builder, signature, args):
            ty = signature.args[0]
            ary = context.make_array(ty)(context, builder, value=args[0])
            out = context.make_array(ty)(context, builder)
            context.populate_array(
                out, data=ary.data, shape=ary.shape, strides=ary.strides,
                itemsize=ary.itemsize, meminfo=None, parent=None,
            )  # fmt: skip
            return out._getvalue()

        return arr(arr), codegen

    @overload(src.unowned)
    def _unowned(a: Any) -> Any:
        def impl(a: Any) -> Any:
            return view_without_owner(a)  # type: ignore[call-arg]

        return impl


# --------------------------------------------------------------------------- MuJoCo calls
def _intrinsics() -> tuple[Any, Any, Any]:
    """numba intrinsics calling a C function at an address, (m, d) and (m, d, p, q, n), and
    reading a C int at an address."""
    from llvmlite import ir
    from numba.core import types
    from numba.extending import intrinsic

    vp = ir.IntType(8).as_pointer()
    dp = ir.DoubleType().as_pointer()

    def call(builder: Any, args: Any, params: list[Any]) -> None:
        fnty = ir.FunctionType(ir.VoidType(), params)
        f = builder.inttoptr(args[0], fnty.as_pointer())
        cargs = [
            builder.inttoptr(a, t) if t.is_pointer else builder.trunc(a, t)  # (a C int)
            for a, t in zip(args[1:], params, strict=True)
        ]
        builder.call(f, cargs)

    @intrinsic
    def call_md(typingctx, fn, m, d):
        """void fn(const mjModel*, mjData*) at address fn."""

        def codegen(context, builder, signature, args):
            call(builder, args, [vp, vp])
            return context.get_dummy_value()

        return types.void(fn, m, d), codegen

    @intrinsic
    def call_mdppi(typingctx, fn, m, d, p, q, n):
        """void fn(const mjModel*, mjData*, mjtNum* p, mjtNum* q, int n) at address fn."""

        def codegen(context, builder, signature, args):
            call(builder, args, [vp, vp, dp, dp, ir.IntType(32)])
            return context.get_dummy_value()

        return types.void(fn, m, d, p, q, n), codegen

    @intrinsic
    def read_int(typingctx, addr):
        """The C int at address addr, as an int64."""

        def codegen(context, builder, signature, args):
            ptr = builder.inttoptr(args[0], ir.IntType(32).as_pointer())
            return builder.sext(builder.load(ptr), ir.IntType(64))

        return types.int64(addr), codegen

    return call_md, call_mdppi, read_int


def _register_mujoco_calls(src: Any) -> None:
    """Compiled versions of ``kernels.mj_*``: direct calls through :class:`MjLink` addresses.

    (An overload's implementation must have its typing function's exact signature.)
    """
    call_md, call_mdppi, read_int = _intrinsics()
    _register_steps(src, call_md)
    _register_matrix_calls(src, call_mdppi)
    _register_ncon(src, read_int)


def _register_steps(src: Any, call_md: Any) -> None:
    """``mj_step1`` and ``mj_step2``: ``void f(const mjModel*, mjData*)``."""
    from numba.extending import overload

    @overload(src.mj_step1)
    def _step1(mj: Any) -> Any:
        def impl(mj: Any) -> Any:
            call_md(mj.step1, mj.model, mj.data)

        return impl

    @overload(src.mj_step2)
    def _step2(mj: Any) -> Any:
        def impl(mj: Any) -> Any:
            call_md(mj.step2, mj.model, mj.data)

        return impl


def _register_matrix_calls(src: Any, call_mdppi: Any) -> None:
    """``mj_jacSite`` and ``mj_solveM``: ``void f(const mjModel*, mjData*, ptr, ptr, int)``."""
    from numba.extending import overload

    @overload(src.mj_jac_site)
    def _jac_site(mj: Any, jac: Any) -> Any:
        def impl(mj: Any, jac: Any) -> Any:
            p = jac.ctypes.data  # jacp: rows 0-2, jacr: rows 3-5 (3 nv doubles further)
            call_mdppi(mj.jac_site, mj.model, mj.data, p, p + 24 * jac.shape[1], mj.site)

        return impl

    @overload(src.mj_solve_m)
    def _solve_m(mj: Any, x: Any, y: Any) -> Any:
        def impl(mj: Any, x: Any, y: Any) -> Any:
            call_mdppi(mj.solve_m, mj.model, mj.data, x.ctypes.data, y.ctypes.data, x.shape[0])

        return impl


def _register_ncon(src: Any, read_int: Any) -> None:
    """``mj_ncon``: ``data->ncon`` read at its checked address (0 when unconfirmed)."""
    from numba.extending import overload

    @overload(src.mj_ncon)
    def _ncon(mj: Any) -> Any:
        def impl(mj: Any) -> Any:
            if mj.ncon == 0:
                return 0
            return read_int(mj.ncon)

        return impl


@functools.cache
def _libmujoco() -> ctypes.CDLL | None:
    """The ``libmujoco`` the bindings use (beside them in the wheel), or None."""
    import mujoco

    folder = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        for path in sorted(folder.glob(pattern)):
            try:
                lib = ctypes.CDLL(str(path))
            except OSError:
                continue
            lib.mj_versionString.restype = ctypes.c_char_p
            if lib.mj_versionString().decode() == mujoco.mj_versionString():
                return lib
    return None


@functools.cache
def ncon_offset() -> int | None:
    """Byte offset of ``ncon`` in ``mjData`` for the loaded MuJoCo, or None if unconfirmed.

    ``mjdata.h`` puts ``int ncon`` right after ``mjTimerStat timer[mjNTIMER]``; the offset
    is taken from the bindings' view of ``timer`` and accepted only if writing three
    values to ``data.ncon`` of a scratch ``MjData`` reads them back there.
    """
    import mujoco

    data = mujoco.MjData(mujoco.MjModel.from_xml_string("<mujoco/>"))
    try:
        timer = data.timer.duration
        offset = int(timer.ctypes.data + timer.strides[0] * timer.shape[0] - data._address)
        for value in (0x2B3C4D5E, 12345, 0):
            data.ncon = value
            if ctypes.c_int.from_address(data._address + offset).value != value:
                return None
    except (AttributeError, TypeError, ValueError):  # the bindings changed: unconfirmed
        return None
    finally:
        data.ncon = 0
    return offset


def mj_link(model: Any, data: Any, site: int, compiled: bool) -> MjLink | None:
    """How the kernels reach MuJoCo (see :class:`vilcli.fast.layouts.MjLink`).

    compiled: C addresses for :func:`kernels`' code (None if libmujoco is not found; the
    ``ncon`` field 0 if :func:`ncon_offset` is None); otherwise the bindings' objects,
    for the kernels run as Python.
    """
    import mujoco

    if not compiled:
        return MjLink(
            model, data, mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_jacSite, mujoco.mj_solveM,
            int(site), 0,
        )  # fmt: skip
    lib = _libmujoco()
    if lib is None:
        return None

    def address(name: str) -> int:
        return int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value or 0)

    offset = ncon_offset()
    ncon = 0 if offset is None else int(data._address) + offset
    return MjLink(
        int(model._address), int(data._address), address("mj_step1"), address("mj_step2"),
        address("mj_jacSite"), address("mj_solveM"), int(site), ncon,
    )  # fmt: skip


# --------------------------------------------------------------------------- loading
#: ids of the dispatchers :func:`load` has seen (they live as long as the process)
_LOADED: set[int] = set()


def load(entry: Any, *args: Any) -> Any:
    """``entry`` (a :class:`Kernels` dispatcher) with its code for these arguments loaded.

    From the cache when it is there, without initialising numba's compiler (a few tenths
    of a second saved per process); otherwise compiled (and cached) as numba always does.
    Calling ``entry`` directly works too; this only makes the first call cheaper. After
    the first call for an entry it returns at once (other argument types then go through
    numba's ordinary dispatch).
    """
    if id(entry) in _LOADED or not hasattr(entry, "overloads"):  # (or a Python function)
        return entry
    from numba import typeof
    from numba.core.typing.typeof import Purpose

    _LOADED.add(id(entry))
    sig = tuple(typeof(a, Purpose.argument) for a in args)
    if sig in entry.overloads:
        return entry
    try:
        from numba.core.compiler_lock import global_compiler_lock

        with global_compiler_lock, _light_refresh():
            cres = entry._cache.load_overload(sig, entry.targetctx)
            if cres is not None:  # as Dispatcher.compile does on a cache hit
                entry._cache_hits[sig] += 1
                ctx = entry.targetctx
                ctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
                entry.add_overload(cres)
                return entry
    except Exception:  # numba's internals moved: its ordinary path below still works
        pass
    entry.compile(sig)  # a cache miss: compile (and cache) as usual
    return entry


def entry_point(entry: Any, *args: Any) -> Any:
    """The machine code of ``entry`` for the types of ``args``, as its Python wrapper.

    Calling it skips numba's dispatch (finding the types of the arguments and the matching
    compilation: about 0.3 us of a one-point call), and so checks nothing: the caller must
    pass arrays of exactly the dtypes, dimensions and layouts of ``args`` (their values and
    sizes may differ). ``entry`` itself (loaded, :func:`load`) when that wrapper cannot be
    found, or when ``entry`` is the Python function.
    """
    fn = load(entry, *args)
    try:
        from numba import typeof
        from numba.core.typing.typeof import Purpose

        sig = tuple(typeof(a, Purpose.argument) for a in args)
        return fn.overloads[sig].entry_point
    except (AttributeError, KeyError, ImportError):
        return fn


@contextlib.contextmanager
def _light_refresh() -> Iterator[None]:
    """While loading cached machine code, initialise numba's runtime but not its compiler.

    ``load_overload`` refreshes the target and typing contexts, which imports and installs
    every implementation registry (needed to compile, not to run compiled code).
    """
    from numba.core import cpu
    from numba.core.runtime import rtsys
    from numba.core.typing import context

    load_registries = cpu.CPUContext.load_additional_registries
    typing_refresh = context.BaseContext.refresh

    def runtime_only(self: Any) -> None:
        rtsys.initialize(self)

    cpu.CPUContext.load_additional_registries = runtime_only  # type: ignore[method-assign]
    context.BaseContext.refresh = lambda self: None  # type: ignore[method-assign]
    try:
        yield
    finally:
        cpu.CPUContext.load_additional_registries = load_registries  # type: ignore[method-assign]
        context.BaseContext.refresh = typing_refresh  # type: ignore[method-assign]
