"""One sweep point in a worker: ``run_point``, an adapter over ``vilcli.sim.runner.simulate``.

Everything a point needs that does not change between points is loaded once per process
and kept, keyed by the model's payload sha256: the DS model and its one-point velocity
function, the MuJoCo arm, the numba kernels (loaded by the first run), the stiffness
fields (per eq. 10-11 parameter set, up to ``FIELD_CACHE``) and the runs without
disturbances (up to ``CALM_CACHE``, shared by the points that differ only in their
disturbances). A worker process of a Dask cluster thus pays the loading once, on its first
point, and every point ships only the small :class:`ModelBundle` (the model's arrays,
a few kB) with its scenario: nothing depends on a shared file system.

``run_point`` returns plain values only (JSON-safe): the run's status, its summary (with
the ``response`` of each disturbance when the undisturbed run is added, as ``vil simulate``
writes it), the sha256 of its arrays (:func:`arrays_sha256`) and the simulated seconds.
A point whose scenario cannot run (a ``VilError``, e.g. an unreachable start) gives a row
with status ``failed`` and the message; any other exception is a bug and propagates.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vilcli.errors import VilError

if TYPE_CHECKING:
    from vilcli.ds.model import DSModel
    from vilcli.impedance.source import SourceSpec, Stiffness
    from vilcli.sim.arm import Arm
    from vilcli.sim.runner import SimResult
    from vilcli.sim.scenario import Scenario

#: Stiffness fields kept per model (one per eq. 10-11 parameter set).
FIELD_CACHE = 64
#: Undisturbed runs kept per model.
CALM_CACHE = 4


@dataclass(frozen=True, eq=False)
class ModelBundle:
    """The model a sweep drives, as shipped to workers (small: the GMM's arrays).

    Attributes:
        model_sha256: payload sha256 of the vil.model artifact (the cache key).
        arrays: its payload arrays (``DSModel.to_arrays()``).
        units, frame: its length unit and frame.
        sources: the sweep's stiffness artifacts by name, as
            :class:`~vilcli.impedance.source.SourceSpec` (K(x) paper or across, or K(t)
            with its knots); sources_sha256: their payload sha256 (cache keys). Without
            them a point's parameters build the paper's K(x).
    """

    model_sha256: str
    arrays: dict[str, np.ndarray]
    units: str = "m"
    frame: str = "world"
    sources: dict[str, SourceSpec] = field(default_factory=dict)
    sources_sha256: dict[str, str] = field(default_factory=dict)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> ModelBundle:
        """Read a vil.model artifact; it must be 3-D and in metres (the simulator's units).

        Raises:
            InputError, SchemaError: a bad model, or one not 3-D in metres (naming the file).
        """
        from vilcli.artifacts.model import read_arm_model

        model, art = read_arm_model(path)
        arrays = {k: np.array(v) for k, v in model.to_arrays().items()}
        return cls(art.payload_sha256, arrays, model.units, model.frame)

    def model(self) -> DSModel:
        from vilcli.ds.model import DSModel

        return DSModel.from_arrays(self.arrays, units=self.units, frame=self.frame)


@dataclass(eq=False)
class _Loaded:
    """What one process keeps for one model."""

    model: DSModel
    velocity: Any
    arm: Arm
    fields: OrderedDict[str, Stiffness] = field(default_factory=OrderedDict)
    calm: OrderedDict[str, SimResult] = field(default_factory=OrderedDict)

    def stiffness(
        self, bundle: ModelBundle, source: str | None, params: Mapping[str, Any]
    ) -> tuple[Stiffness, str]:
        """The stiffness of a point (its artifact ``source`` of the bundle, or the paper's
        K(x) without one) with eq. 10-11 ``params``; and its cache key."""
        from vilcli.impedance.field import StiffnessField
        from vilcli.impedance.mapping import StiffnessParams
        from vilcli.study.points import canonical_json

        spec = None if source is None else bundle.sources.get(source)
        sha = None if source is None else bundle.sources_sha256.get(source)
        key = canonical_json({"params": dict(params), "source": source, "sha256": sha})
        if key in self.fields:
            self.fields.move_to_end(key)
            return self.fields[key], key
        if spec is None:
            built: Stiffness = StiffnessField.from_model(self.model, StiffnessParams(**params))
        else:
            built = spec.build(self.model, params)
        self.fields[key] = built
        while len(self.fields) > FIELD_CACHE:
            self.fields.popitem(last=False)
        return built, key


_LOADED: dict[str, _Loaded] = {}
_BY_PATH: dict[tuple[str, int, int], ModelBundle] = {}
#: Models loaded by this process (for tests and diagnostics).
LOAD_COUNT = [0]


def _context(bundle: ModelBundle) -> tuple[_Loaded, bool]:
    ctx = _LOADED.get(bundle.model_sha256)
    if ctx is not None:
        return ctx, False
    from vilcli.fast.ds import velocity_function
    from vilcli.sim.arm import load_arm

    model = bundle.model()
    ctx = _Loaded(model=model, velocity=velocity_function(model), arm=load_arm())
    _LOADED[bundle.model_sha256] = ctx
    LOAD_COUNT[0] += 1
    return ctx, True


def _bundle(source: ModelBundle | str | os.PathLike[str]) -> ModelBundle:
    if isinstance(source, ModelBundle):
        return source
    p = Path(source).resolve()
    st = p.stat()
    key = (p.as_posix(), st.st_mtime_ns, st.st_size)
    if key not in _BY_PATH:
        _BY_PATH[key] = ModelBundle.from_file(p)
    return _BY_PATH[key]


def arrays_sha256(arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 of named arrays: for each name in sorted order, its name, dtype, shape and
    C-order bytes. Identifies a run's content; it is not the sha256 of a vil.run NPZ
    payload (which hashes the compressed zip and costs more than the simulation)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def run_point(
    source: ModelBundle | str | os.PathLike[str],
    stiffness: Mapping[str, Any] | None,
    scenario: Mapping[str, Any],
    *,
    response: bool = True,
    stiffness_source: str | None = None,
) -> dict[str, Any]:
    """Simulate one point of a sweep.

    Args:
        source: the model: a :class:`ModelBundle` or the path of a vil.model manifest.
        stiffness: the eq. 10-11 parameters of the field (``StiffnessParams`` fields,
            raw range included), or None for scenarios in constant stiffness mode.
        scenario: the scenario's YAML form (``Scenario.to_dict()``).
        response: when the scenario has disturbances, also run it without them and add
            each disturbance's ``response`` (``vilcli.run_io.impulse_response``).
        stiffness_source: the name of the point's stiffness artifact in the bundle's
            ``sources`` (None: the paper's K(x) from ``stiffness``).

    Returns:
        ``{"status": "ok" | "diverged" | "failed", "error": message or None, "summary":
        the run summary (plain values) or None, "run_sha256": :func:`arrays_sha256` of
        the run's arrays or None, "sim_s": seconds simulated by this call [s] (the
        undisturbed run counts only when it was not cached), "loaded": whether this call
        loaded the model in this process}``.
    """
    from vilcli.artifacts.store import to_plain
    from vilcli.impedance.source import position_function
    from vilcli.sim.response import impulse_response
    from vilcli.sim.runner import simulate
    from vilcli.sim.scenario import Scenario

    bundle = _bundle(source)
    ctx, fresh = _context(bundle)
    try:
        sc = Scenario.from_dict(scenario)
        stiff_fn, key = None, None
        if stiffness is not None:
            built, key = ctx.stiffness(bundle, stiffness_source, stiffness)
            stiff_fn = position_function(built)
        result = simulate(ctx.velocity, stiff_fn, sc, goal=ctx.model.attractor, arm=ctx.arm)
        sim_s = len(result.t) * sc.dt
        summary = to_plain(result.summary)
        if response and sc.disturbances and result.status == "ok":
            calm, ran = _calm_run(ctx, sc, key, stiff_fn)
            sim_s += len(calm.t) * sc.dt if ran else 0.0
            for entry, resp in zip(
                summary["disturbances"], impulse_response(result, calm), strict=True
            ):
                entry["response"] = to_plain(resp)
    except VilError as exc:
        return {
            "status": "failed",
            "error": str(exc),
            "summary": None,
            "run_sha256": None,
            "sim_s": 0.0,
            "loaded": fresh,
        }
    return {
        "status": result.status,
        "error": None,
        "summary": summary,
        "run_sha256": arrays_sha256(result.arrays()),
        "sim_s": sim_s,
        "loaded": fresh,
    }


def _calm_run(
    ctx: _Loaded, sc: Scenario, stiffness_key: str | None, stiff_fn: Any
) -> tuple[SimResult, bool]:
    from vilcli.sim.runner import simulate
    from vilcli.study.points import undisturbed_key

    key = undisturbed_key(sc.to_dict(), None if stiffness_key is None else {"k": stiffness_key})
    if key in ctx.calm:
        ctx.calm.move_to_end(key)
        return ctx.calm[key], False
    calm_sc = dataclasses.replace(sc, disturbances=())
    calm = simulate(ctx.velocity, stiff_fn, calm_sc, goal=ctx.model.attractor, arm=ctx.arm)
    ctx.calm[key] = calm
    while len(ctx.calm) > CALM_CACHE:
        ctx.calm.popitem(last=False)
    return calm, True


def warm_worker() -> int:
    """Pay a process's one-off start-up (mujoco import, numba kernels) now; returns its pid."""
    import mujoco  # noqa: F401

    from vilcli.fast.jit import warm_up

    warm_up()
    return os.getpid()


def run_task(bundle: ModelBundle, task: Mapping[str, Any]) -> dict[str, Any]:
    """``run_point`` for one task of an executor, with diagnostics (``diag``: worker
    address and name or ``local``, pid, wall time [s]); the task is ``{"id", "scenario",
    "stiffness", "response"}`` and optionally ``"source"`` (the stiffness artifact's name)."""
    t0 = time.perf_counter()
    out = run_point(
        bundle,
        task["stiffness"],
        task["scenario"],
        response=task["response"],
        stiffness_source=task.get("source"),
    )
    out["id"] = task["id"]
    address, name = _worker_id()
    out["diag"] = {
        "worker": address,
        "worker_name": name,
        "pid": os.getpid(),
        "wall_s": time.perf_counter() - t0,
    }
    return out


def _worker_id() -> tuple[str, str]:
    """(address, name) of the Dask worker running this, or ("local", "local")."""
    if "distributed" not in sys.modules:  # not in a Dask worker; do not import it
        return "local", "local"
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:  # not inside a Dask worker
        return "local", "local"
    return str(worker.address), str(worker.name)
