"""Artifacts: a YAML manifest plus an NPZ payload (and side files), written as one
transaction and read only after every hash checks.

Every stage of vil writes ``NAME.yaml`` (small, human readable) and ``NAME.npz`` (its
arrays), and some stages side files (an MCAP log, a video). The manifest holds::

    schema: vil.<kind>        # what this is
    version: <int>            # layout version of that kind
    vilcli_version: <str>
    inputs: [{path, sha256}]  # what it was made from
    params: {...}             # every parameter that made it, defaults included
    payload: {file, sha256}   # the NPZ beside it
    files: [{path, sha256}]   # side files that belong to it (paths relative to its folder)
    summary: {...}            # kind-specific figures
    ...                       # kind-specific blocks (e.g. ``stiffness``)
    manifest_sha256: <hex>    # sha256 of the canonical JSON of every other field

Writing (:func:`artifact_transaction`, :func:`write_artifact`): output locations are
checked before any work (:func:`check_output_path`), one writer at a time holds an
advisory lock per output (``.NAME.lock`` beside it), every file is written to a
temporary name in its target folder (``.NAME.XXXXXXXX.tmp``) and fsync'd, then the old
manifest is removed, side files and payload are renamed into place and the manifest
comes LAST (a command's figures, :class:`FigureStage`, are moved in with the side files).
A failure before the renames (a full disk, a crash, an exception) leaves the
previous output as it was and no temporary file; a kill in the middle of the renames
leaves no manifest (the artifact is absent, and ``make`` rebuilds it); the next writer of
the same output removes the temporaries a killed run left. Writes are byte-reproducible
(no wall-clock time, no pid, fixed zip timestamps).

Reading (:func:`read_artifact`, :func:`read_manifest_verified`): the manifest is read
with size, alias and node limits, validated against ``schemas/``, its self-hash checked;
another kind, a newer or older layout version, a payload or side file that is missing or
whose hash does not match are refused (one-line :class:`SchemaError`). Payload members'
declared sizes and array headers are checked against the limits and the expected shapes
before anything is decompressed. Files are hashed in a streaming way.

Limits (see the README, "Failure behaviour"): :data:`CONFIG_MAX_BYTES`,
:data:`MANIFEST_MAX_BYTES`, :data:`YAML_MAX_NODES`, :data:`NPZ_MAX_BYTES`,
:data:`NPZ_MAX_MEMBERS`, :data:`CSV_MAX_BYTES`, :data:`LOCK_TIMEOUT_S`.

Test-only hook: ``VIL_TEST_DELAY_AT=<point>`` (with ``VIL_TEST_DELAY_S``, default 30)
makes a write print ``vil-test: at <point>`` on stderr and sleep at that point, so tests
can kill a real writer there. Points: ``payload-half`` (half the payload temp written),
``before-rename`` (every temporary written, nothing renamed), ``after-unlink`` (old
manifest removed), ``after-side`` (side files renamed), ``after-payload`` (payload
renamed, manifest not yet). Never set it outside tests.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import io
import json
import math
import os
import re
import shutil
import stat
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from vilcli import __version__
from vilcli.artifacts.schemacheck import Checker, Unsupported
from vilcli.errors import InputError, OutputError, SchemaError, WriteError

if TYPE_CHECKING:  # numpy is imported where arrays are read or written: the YAML side
    import numpy as np  # (tools/stamp.py, a pipeline's sections) runs without it

#: The layout version of each artifact kind this vilcli writes (and the newest it reads).
#: Version 2 added ``files`` and ``manifest_sha256``.
KIND_VERSIONS: dict[str, int] = {
    "vil.demoset": 2,
    "vil.trajectories": 2,
    "vil.model": 2,
    "vil.metrics": 2,
    "vil.stiffness": 2,
    "vil.run": 2,
    "vil.sweep": 2,
}
#: The oldest layout version this vilcli reads (older manifests carry no integrity hashes).
MIN_KIND_VERSION = 2

# --------------------------------------------------------------------------- limits
#: Largest config-like YAML file (pipeline, scenario, rosbag2 metadata.yaml) [bytes].
CONFIG_MAX_BYTES = 1 << 20
#: Largest artifact manifest [bytes] (vil's own are a few kB).
MANIFEST_MAX_BYTES = 4 << 20
#: Most YAML nodes in one document, counted with every alias expanded.
YAML_MAX_NODES = 100_000
#: Most YAML nodes in a manifest (manifests never hold aliases).
MANIFEST_MAX_NODES = 1_000_000
#: Largest payload, total declared uncompressed size of its members [bytes].
NPZ_MAX_BYTES = 1 << 30
#: Most arrays in one payload.
NPZ_MAX_MEMBERS = 256
#: Largest CSV file of demonstrations [bytes] (parsing takes about ten times as much memory).
CSV_MAX_BYTES = 256 << 20
#: How long a writer waits for another writer of the same output [s]
#: (``VIL_LOCK_TIMEOUT`` overrides it).
LOCK_TIMEOUT_S = 10.0

_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
_HASH_BLOCK = 1 << 20


# --------------------------------------------------------------------------- schemas
def schema_dir() -> Path:
    """The folder holding the JSON Schemas (repo ``schemas/`` or the wheel's copy)."""
    package = Path(__file__).resolve().parents[1]  # vilcli/
    for candidate in (package / "_schemas", package.parent / "schemas"):
        if candidate.is_dir():
            return candidate
    raise SchemaError("cannot find the JSON Schema folder of this vilcli installation")


@cache
def _schemas() -> dict[str, Any]:
    """Every JSON Schema of the folder, by ``$id``."""
    docs = {}
    for path in sorted(schema_dir().glob("*.schema.json")):
        contents = json.loads(path.read_text(encoding="utf-8"))
        docs[contents["$id"]] = contents
    return docs


@cache
def _checker() -> Checker:
    return Checker(_schemas())


@cache
def _registry() -> Any:
    from referencing import Registry, Resource

    resources = [(sid, Resource.from_contents(doc)) for sid, doc in _schemas().items()]
    return Registry().with_resources(resources)


@cache
def _validator(schema_id: str) -> Any:
    from jsonschema import Draft202012Validator

    registry = _registry()
    try:
        schema = registry.contents(schema_id)
    except Exception as exc:  # referencing raises its own unresolvable errors
        raise SchemaError(f"no JSON Schema with id {schema_id!r}") from exc
    return Draft202012Validator(schema, registry=registry)


def validate(document: Any, schema_id: str, path: str | os.PathLike[str] | None) -> None:
    """Validate ``document`` against the schema ``schema_id``; raise a one-line SchemaError.

    A valid document is recognised without importing ``jsonschema``
    (:mod:`vilcli.artifacts.schemacheck`); ``jsonschema`` judges the rest and words the error.
    """
    with contextlib.suppress(Unsupported):
        if _checker().conforms(document, schema_id):
            return
    kind = _schema_kind(schema_id)
    if kind is not None:  # another kind of file: say so rather than list its fields
        check_kind(document, kind, path)
    errors = sorted(_validator(schema_id).iter_errors(document), key=lambda e: list(e.path))
    if errors:
        err = errors[0]
        where = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        raise SchemaError(f"{where}: {_schema_message(err)}", path)


#: Longest rendering of a value in a schema error message (longer ones end in "...").
INSTANCE_MAX_CHARS = 60


def short_repr(value: Any, limit: int = INSTANCE_MAX_CHARS) -> str:
    """``repr(value)``, cut to ``limit`` characters (ending in "...") when longer."""
    shown = repr(value)
    return shown if len(shown) <= limit else shown[: max(limit - 3, 0)] + "..."


def _schema_message(err: Any) -> str:
    """jsonschema's message for ``err``, with the value it quotes cut short, and "needs
    'start' or 'q_start'" for an ``anyOf`` of required keys (instead of quoting the
    whole document as "not valid under any of the given schemas")."""
    subs = list(err.context or ())
    if err.validator == "anyOf" and subs and all(e.validator == "required" for e in subs):
        inst = err.instance if isinstance(err.instance, dict) else {}
        missing = [k for e in subs for k in e.validator_value if k not in inst]
        if missing:
            return "needs " + " or ".join(repr(k) for k in missing)
    message = str(err.message)
    shown = repr(err.instance)
    if len(shown) > INSTANCE_MAX_CHARS:  # never the whole document in the message
        message = message.replace(shown, short_repr(err.instance))
    return message


def check_kind(document: Any, kind: str, path: str | os.PathLike[str] | None) -> None:
    """Check that a YAML document is a mapping whose ``schema`` field is ``kind``.

    Raises:
        SchemaError: not a mapping, no ``schema`` field, or another kind of file (named:
            "is a 'vil.model' file, expected vil.scenario").
    """
    if not isinstance(document, dict):
        raise SchemaError(f"is not a {kind} file (not a YAML mapping)", path)
    if "schema" not in document:
        raise SchemaError(f"is not a {kind} file (no 'schema' key)", path)
    found = document["schema"]
    if not (isinstance(found, str) and found == kind):
        raise SchemaError(f"is a {short_repr(found)} file, expected {kind}", path)


def _schema_kind(schema_id: str) -> str | None:
    """The kind a schema requires of its documents (its ``schema`` property's ``const``)."""
    schema = _schemas().get(schema_id)
    prop = ((schema or {}).get("properties") or {}).get("schema")
    kind = prop.get("const") if isinstance(prop, dict) else None
    return kind if isinstance(kind, str) else None


# --------------------------------------------------------------------------- arrays
@dataclass(frozen=True)
class ArraySpec:
    """Expected dtype kind and shape of one payload array.

    ``shape`` entries are ints (fixed) or names (bound on first use, e.g. ``"M"``); a
    name ending in ``+1`` must equal that name's value plus one. ``dtype`` is a numpy
    kind letter: ``f`` float, ``i`` integer, ``b`` bool, ``U`` string.
    """

    dtype: str
    shape: tuple[int | str, ...]
    optional: bool = False


@dataclass(frozen=True)
class ArrayHeader:
    """What an ``.npy`` header declares (dtype and shape), read before its data."""

    dtype: np.dtype[Any]
    shape: tuple[int, ...]

    @property
    def ndim(self) -> int:
        return len(self.shape)


def check_arrays(
    arrays: Mapping[str, np.ndarray | ArrayHeader],
    specs: Mapping[str, ArraySpec],
    path: str | os.PathLike[str] | None,
    bound: Mapping[str, int] | None = None,
) -> dict[str, int]:
    """Check arrays (or their headers) against specs; return the bound symbolic dimensions."""
    dims: dict[str, int] = dict(bound or {})
    for name, spec in specs.items():
        if name not in arrays:
            if spec.optional:
                continue
            raise SchemaError(f"payload is missing the array {name!r}", path)
        arr = arrays[name]
        _check_dtype(name, arr.dtype, spec, path)
        if arr.ndim != len(spec.shape):
            raise SchemaError(
                f"payload array {name!r} has shape {tuple(arr.shape)}, expected "
                f"{len(spec.shape)} dimensions {spec.shape}",
                path,
            )
        for axis, (want, got) in enumerate(zip(spec.shape, arr.shape, strict=True)):
            if isinstance(want, int):
                ok = got == want
            elif want.endswith("+1"):
                base = want[:-2]
                ok = (dims.setdefault(base, got - 1) + 1) == got
            else:
                ok = dims.setdefault(want, got) == got
            if not ok:
                raise SchemaError(
                    f"payload array {name!r} has shape {tuple(arr.shape)}; axis {axis} should "
                    f"be {want} = {_dim_value(want, dims)}",
                    path,
                )
    return dims


def _check_dtype(
    name: str, dtype: np.dtype[Any], spec: ArraySpec, path: str | os.PathLike[str] | None
) -> None:
    if dtype.kind != spec.dtype and not (spec.dtype == "i" and dtype.kind == "u"):
        raise SchemaError(
            f"payload array {name!r} has dtype {dtype}, expected kind {spec.dtype!r}", path
        )
    if spec.dtype == "f" and dtype.itemsize < 4:  # float16: 3 significant digits
        raise SchemaError(
            f"payload array {name!r} has dtype {dtype}, too coarse for vil's numbers "
            "(float32 or float64 needed)",
            path,
        )


def _dim_value(want: int | str, dims: Mapping[str, int]) -> int | str:
    if isinstance(want, int):
        return want
    if want.endswith("+1"):
        return dims.get(want[:-2], -1) + 1
    return dims.get(want, want)


def npz_bytes(arrays: Mapping[str, np.ndarray], *, compress: bool = True) -> bytes:
    """Serialise arrays as an NPZ (zip of .npy) with fixed timestamps: same arrays, same bytes.

    ``compress``: deflate the members (default); False stores them as they are (for large
    payloads of floats, where deflate costs much time for little size, e.g. a run's).
    """
    import numpy as np

    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name in sorted(arrays):
            arr = np.ascontiguousarray(arrays[name])
            if arr.dtype.kind == "O":
                raise TypeError(f"array {name!r} has object dtype; not allowed in a payload")
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def _size_text(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.4g} {unit}"
    return f"{n} bytes"


def _npz_headers(
    zf: zipfile.ZipFile, label: str, path: Path, max_bytes: int
) -> dict[str, tuple[zipfile.ZipInfo, ArrayHeader]]:
    """Every member's zip entry and ``.npy`` header, checked before any data is inflated."""
    infos = zf.infolist()
    if len(infos) > NPZ_MAX_MEMBERS:
        raise SchemaError(
            f"payload {label} has {len(infos)} members, more than the limit {NPZ_MAX_MEMBERS}",
            path,
        )
    total = sum(i.file_size for i in infos)
    if total > max_bytes:
        raise SchemaError(
            f"payload {label} declares {_size_text(total)} uncompressed, more than the "
            f"{_size_text(max_bytes)} limit",
            path,
        )
    import numpy as np

    out: dict[str, tuple[zipfile.ZipInfo, ArrayHeader]] = {}
    for info in infos:
        if not info.filename.endswith(".npy") or "/" in info.filename:
            raise SchemaError(f"payload {label} has an unexpected member {info.filename!r}", path)
        name = info.filename[:-4]
        if name in out:
            raise SchemaError(f"payload {label} holds the array {name!r} twice", path)
        with zf.open(info) as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            else:
                raise ValueError(f"unsupported .npy format version {version}")
            header_len = fh.tell()
        if dtype.hasobject:
            raise SchemaError(f"payload array {name!r} has object dtype (refused)", path)
        nbytes = math.prod(int(s) for s in shape) * int(dtype.itemsize)
        if header_len + nbytes != info.file_size:
            raise SchemaError(
                f"payload array {name!r}: its header declares shape {tuple(shape)} "
                f"({_size_text(nbytes)}) but the zip entry {_size_text(info.file_size)}",
                path,
            )
        out[name] = (info, ArrayHeader(dtype=dtype, shape=tuple(int(s) for s in shape)))
    return out


def load_npz(
    fh: IO[bytes],
    path: str | os.PathLike[str],
    specs: Mapping[str, ArraySpec] | None = None,
    *,
    label: str = "",
    max_bytes: int = NPZ_MAX_BYTES,
) -> dict[str, np.ndarray]:
    """Read the arrays of an NPZ from an open binary file, with bounded memory.

    The zip directory's declared sizes are checked against ``max_bytes`` and every
    ``.npy`` header (dtype, shape) against the declared size and ``specs`` before any
    array is inflated; inflating is bounded by the declared size (zipfile stops there and
    checks the CRC). No pickles.

    Raises:
        SchemaError: naming ``path``.
    """
    import numpy as np

    p = Path(path)
    label = label or p.name
    try:
        with zipfile.ZipFile(fh) as zf:
            headers = _npz_headers(zf, label, p, max_bytes)
            if specs is not None:
                check_arrays({k: h for k, (_, h) in headers.items()}, specs, p)
            arrays = {}
            for name, (info, _) in headers.items():
                with zf.open(info) as member:
                    arrays[name] = np.lib.format.read_array(member, allow_pickle=False)
    except SchemaError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as exc:
        why = " ".join(str(exc).split())[:200]
        raise SchemaError(f"payload {label} is not a readable NPZ ({why})", p) from None
    return arrays


# --------------------------------------------------------------------------- hashing
def _sha256_fh(fh: IO[bytes]) -> str:
    h = hashlib.sha256()
    while chunk := fh.read(_HASH_BLOCK):
        h.update(chunk)
    return h.hexdigest()


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file's bytes (a folder: of its files' names and bytes, sorted).

    Streams the bytes (1 MiB blocks), so memory does not grow with the file.
    """
    p = Path(path)
    if p.is_dir():
        h = hashlib.sha256()
        for f in sorted(q for q in p.rglob("*") if q.is_file()):
            h.update(f.relative_to(p).as_posix().encode())
            h.update(b"\0")
            with f.open("rb") as fh:
                h.update(bytes.fromhex(_sha256_fh(fh)))
        return h.hexdigest()
    with p.open("rb") as fh:
        return _sha256_fh(fh)


def with_payloads(*manifests: str | os.PathLike[str]) -> list[Path]:
    """Each artifact manifest followed by its payload (``NAME.yaml``, ``NAME.npz``): the
    ``inputs`` of an artifact made from them."""
    return [q for m in manifests for q in (Path(m), Path(m).with_suffix(".npz"))]


def input_record(path: str | os.PathLike[str]) -> dict[str, str]:
    """``{path, sha256}`` of one input, path as given (posix separators)."""
    return {"path": Path(path).as_posix(), "sha256": sha256_file(path)}


# --------------------------------------------------------------------------- yaml
#: YAML 1.2 floats with an exponent and no dot (``1e-3``, ``-2E+3``), which YAML 1.1
#: (PyYAML) reads as strings; dotted ones (``.5``, ``+1.0e-6``) it already reads.
_FLOAT_EXP = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")
_FLOAT_TAG = "tag:yaml.org,2002:float"
_TIMESTAMP_TAG = "tag:yaml.org,2002:timestamp"


class YamlLimitError(ValueError):
    """A YAML document over a size, node or alias limit."""


@cache
def _loader_class() -> type:
    """SafeLoader (libyaml's when available) with YAML 1.2 floats and no implicit dates."""
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    resolvers = {
        k: [(tag, rx) for tag, rx in v if tag != _TIMESTAMP_TAG]
        for k, v in base.yaml_implicit_resolvers.items()
    }
    cls: Any = type("VilLoader", (base,), {"yaml_implicit_resolvers": resolvers})
    cls.add_implicit_resolver(_FLOAT_TAG, _FLOAT_EXP, list("-+0123456789."))
    return cls


@cache
def _dumper_class() -> type:
    """SafeDumper that quotes every string :func:`load_yaml` would read as a number."""
    import yaml

    cls: Any = type("VilDumper", (yaml.SafeDumper,), {})
    cls.add_implicit_resolver(_FLOAT_TAG, _FLOAT_EXP, list("-+0123456789."))
    return cls


def _node_children(node: Any) -> list[Any]:
    import yaml

    if isinstance(node, yaml.MappingNode):
        return [x for pair in node.value for x in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_nodes(root: Any, max_nodes: int, allow_aliases: bool) -> None:
    """Count the nodes of a composed document with every alias expanded, without
    expanding anything; refuse recursive aliases, and any alias when not allowed."""
    sizes: dict[int, int] = {}
    visiting: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, post = stack.pop()
        key = id(node)
        if post:
            visiting.discard(key)
            total = 1 + sum(sizes[id(c)] for c in _node_children(node))
            if total > max_nodes:
                raise YamlLimitError(
                    f"expands to more than {max_nodes} nodes (aliases included); refused"
                )
            sizes[key] = total
            continue
        if key in sizes:
            if not allow_aliases:
                raise YamlLimitError("uses YAML aliases (*name), which are not allowed here")
            continue
        if key in visiting:
            raise YamlLimitError("holds a recursive YAML alias; refused")
        visiting.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _node_children(node))


def parse_yaml(text: str, *, max_nodes: int = YAML_MAX_NODES, allow_aliases: bool = True) -> Any:
    """Parse one YAML document with vil's loader (safe, YAML 1.2 floats, bounded).

    Raises:
        YamlLimitError: over ``max_nodes`` (aliases expanded), a recursive alias, or any
            alias when ``allow_aliases`` is False.
        yaml.YAMLError: not YAML.
    """
    loader = _loader_class()(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_nodes(node, max_nodes, allow_aliases)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def _from_numpy(value: Any) -> Any:
    """A numpy array as a (nested) list, a numpy scalar as the Python value it holds (bool,
    int, float, str, ...); any other value as it is (the same object)."""
    numpy = sys.modules.get("numpy")  # not imported: there are no numpy values to convert
    if numpy is None:
        return value
    if isinstance(value, numpy.ndarray):
        return value.tolist()
    if isinstance(value, numpy.floating):
        return float(value)  # (item() would keep a longdouble)
    if isinstance(value, numpy.generic):
        item = value.item()
        return value if isinstance(item, numpy.generic) else item  # (clongdouble stays)
    return value


def to_plain(value: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and Paths to plain YAML-safe Python values."""
    if isinstance(value, Mapping):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_plain(v) for v in value]
    plain = _from_numpy(value)
    if plain is not value:  # its lists, tuples, dicts (structured or object arrays) too
        return to_plain(plain)
    if isinstance(value, bool):
        return bool(value)
    if isinstance(value, float):
        f = float(value)  # (a subclass of float: a plain one)
        return f if math.isfinite(f) else str(f)
    if isinstance(value, str):
        return str(value)
    if isinstance(value, os.PathLike):
        return Path(value).as_posix()
    return value


def dump_yaml(document: Any) -> str:
    import yaml

    return yaml.dump(
        to_plain(document),
        Dumper=_dumper_class(),
        sort_keys=False,
        default_flow_style=None,
        width=100,
        allow_unicode=False,
    )


def load_yaml(
    path: str | os.PathLike[str],
    what: str = "YAML file",
    *,
    max_bytes: int = CONFIG_MAX_BYTES,
    max_nodes: int = YAML_MAX_NODES,
    allow_aliases: bool = True,
) -> Any:
    """Read a YAML file with limits; every problem is a one-line InputError naming it.

    ``1e-3``-style numbers are floats (YAML 1.2); dates stay strings; no tags that run
    code. Refused: a file over ``max_bytes``, a document over ``max_nodes`` nodes counted
    with aliases expanded (alias bombs fail in milliseconds), recursive aliases, and any
    alias when ``allow_aliases`` is False.
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} not found" if not p.exists() else "is not a file", p)
    try:
        with p.open("rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read the {what} ({exc.strerror})", p) from None
    if len(raw) > max_bytes:
        raise InputError(f"{what} is larger than the {_size_text(max_bytes)} limit", p)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"is not a text {what}", p) from None
    try:
        return parse_yaml(text, max_nodes=max_nodes, allow_aliases=allow_aliases)
    except YamlLimitError as exc:
        raise InputError(f"{what} {exc}", p) from None
    except RecursionError:
        raise InputError(f"{what} is nested too deeply", p) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise InputError(f"is not valid YAML{where}", p) from None


def canonical_sha256(document: Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON of ``document`` (sorted keys, no spaces, UTF-8).

    Raises:
        ValueError: the document holds something JSON cannot express exactly (NaN,
            infinities, non-string keys, dates, bytes).
    """
    try:
        text = json.dumps(
            document, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
        )
    except TypeError as exc:
        raise ValueError(str(exc)) from None
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def manifest_hash(doc: Mapping[str, Any]) -> str:
    """The ``manifest_sha256`` of a manifest: over every field but itself."""
    return canonical_sha256({k: v for k, v in doc.items() if k != "manifest_sha256"})


# --------------------------------------------------------------------------- outputs
def _abs(path: str | os.PathLike[str]) -> Path:
    """Absolute, normalised path (symlinks not resolved): the identity of an output."""
    return Path(os.path.abspath(os.fspath(path)))


def _temp_pattern(name: str) -> re.Pattern[str]:
    return re.compile(r"\." + re.escape(name) + r"\.[a-z0-9_]{8}\.tmp\Z")


def _probe_folder(folder: Path, target: Path) -> None:
    """Create and remove a temporary file in ``folder``: the only sure test of writing."""
    try:
        read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        read_only = False
    if read_only:
        raise OutputError(
            f"output folder {folder.as_posix()!r} is on a read-only file system", target
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {folder.as_posix()!r} is not writable", target)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        if exc.errno == errno.EROFS:
            raise OutputError(
                f"output folder {folder.as_posix()!r} is on a read-only file system", target
            ) from None
        if exc.errno == errno.ENOSPC:
            raise OutputError(f"no space left in {folder.as_posix()!r}", target) from None
        raise OutputError(
            f"output folder {folder.as_posix()!r} is not writable ({exc.strerror})", target
        ) from None
    os.close(fd)
    os.unlink(name)


def _owned_dirs(manifest: Path) -> set[Path]:
    """Side folders the manifest now at ``manifest`` lists (its previous output's)."""
    if not manifest.is_file():
        return set()
    try:
        doc = load_yaml(
            manifest,
            max_bytes=MANIFEST_MAX_BYTES,
            max_nodes=MANIFEST_MAX_NODES,
            allow_aliases=False,
        )
    except InputError:
        return set()
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, list):
        return set()
    return {
        _abs(manifest.parent / str(f["path"]))
        for f in files
        if isinstance(f, dict) and isinstance(f.get("path"), str)
    }


def check_outputs(
    files: Iterable[str | os.PathLike[str]],
    *,
    dirs: Iterable[str | os.PathLike[str]] = (),
    inputs: Iterable[str | os.PathLike[str]] = (),
    owned_dirs: Iterable[str | os.PathLike[str]] = (),
) -> None:
    """Check output locations before any work is done.

    Each output's folder must exist and be writable (``os.access`` and a real probe file,
    which catches read-only mounts even for root); a file output must not be an existing
    folder or special file, a folder output not an existing file nor a non-empty folder
    other than one in ``owned_dirs`` (this output's previous version); no output may be
    an input, be inside an input folder, or be named twice.

    Raises:
        OutputError: naming the output at fault (exit code 2).
    """
    wanted = [(_abs(f), Path(f), "file") for f in files] + [(_abs(d), Path(d), "dir") for d in dirs]
    owned = {_abs(d) for d in owned_dirs}
    srcs = [Path(s) for s in inputs]
    src_resolved = {s.resolve() for s in srcs}
    src_dirs = [s.resolve() for s in srcs if s.is_dir()]
    seen: set[Path] = set()
    probed: set[Path] = set()
    for key, given, kind in wanted:
        if key in seen:
            raise OutputError("output is named twice (each output needs its own path)", given)
        seen.add(key)
        parent = given.parent
        if not parent.is_dir():
            raise OutputError(f"output folder {parent.as_posix()!r} does not exist", given)
        if os.path.lexists(given):
            _check_existing(given, kind, replaceable=key in owned)
        _check_not_input(given, src_resolved, src_dirs)
        folder = parent.resolve()
        if folder not in probed:
            _probe_folder(folder, given)
            probed.add(folder)


def _check_existing(given: Path, kind: str, *, replaceable: bool) -> None:
    """Check an output ``given`` that already exists (possibly as a dangling link).

    ``kind`` is ``"file"`` or ``"dir"``; ``replaceable`` says a non-empty folder there is
    this output's previous version (listed in ``owned_dirs``) and may be replaced.

    Raises:
        OutputError: the existing entry is of the wrong kind or a non-empty foreign folder.
    """
    st = os.stat(given) if given.exists() else os.lstat(given)
    if kind == "file" and stat.S_ISDIR(st.st_mode):
        raise OutputError("output path is a folder", given)
    if kind == "dir" and stat.S_ISREG(st.st_mode):
        raise OutputError("output path is a file (a folder is written here)", given)
    if not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
        raise OutputError("output path exists and is not a regular file", given)
    if kind == "dir" and not replaceable and any(given.iterdir()):
        raise OutputError(
            "output folder exists and is not empty; remove it or choose another name",
            given,
        )


def _check_not_input(given: Path, src_resolved: set[Path], src_dirs: list[Path]) -> None:
    """Check that output ``given`` is neither an input nor inside an input folder.

    ``src_resolved`` holds every input's resolved path, ``src_dirs`` the resolved input
    folders.

    Raises:
        OutputError: the output would overwrite an input or be written inside one.
    """
    resolved = given.resolve()
    if resolved in src_resolved:
        raise OutputError("output would overwrite an input", given)
    if any(resolved.is_relative_to(d) for d in src_dirs):
        raise OutputError("output would be written inside an input folder", given)


def _artifact_inputs(inputs: Iterable[Any]) -> list[Path]:
    """The paths among ``inputs`` (and, for manifests, their payload beside them)."""
    out: list[Path] = []
    for src in inputs:
        if isinstance(src, Mapping):
            continue
        s = Path(src)
        out.append(s)
        if s.suffix in (".yaml", ".yml"):
            out.append(s.with_suffix(".npz"))
    return out


def check_output_path(
    out: str | os.PathLike[str],
    inputs: Iterable[str | os.PathLike[str]],
    *,
    side_files: Iterable[str | os.PathLike[str]] = (),
    side_dirs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Validate an artifact's output locations before any work: the manifest (suffix),
    its ``.npz`` and every side file and folder (see :func:`check_outputs`).

    Raises:
        OutputError: naming the output at fault (exit code 2).
    """
    p = Path(out)
    if p.suffix not in (".yaml", ".yml"):
        raise OutputError("output manifest must end in .yaml or .yml", p)
    twin = p.with_suffix(".yml" if p.suffix == ".yaml" else ".yaml")
    if twin.exists():  # NAME.yaml and NAME.yml would share NAME.npz
        raise OutputError(
            f"{twin.name} beside it owns the same payload {p.with_suffix('.npz').name}; "
            "choose another name or remove it",
            p,
        )
    check_outputs(
        [p, p.with_suffix(".npz"), *side_files],
        dirs=list(side_dirs),
        inputs=_artifact_inputs(inputs),
        owned_dirs=_owned_dirs(p),
    )
    return p


def check_plots_folder(path: str | os.PathLike[str] | None) -> Path | None:
    """Check a folder for figures before any work (it is created when the figures are
    moved into place, so a failed run leaves no empty folder); None when figures are off.

    Raises:
        OutputError: it is a file, its parent folder does not exist, or the folder that
            would hold the figures (or the figures folder) is not writable (exit code 2).
    """
    if path is None:
        return None
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError("the figures folder is a file, not a folder", p)
    if not p.exists() and not p.parent.is_dir():
        raise OutputError(f"parent folder {p.parent.as_posix()!r} does not exist", p)
    for folder in dict.fromkeys([p.parent, *([p] if p.is_dir() else [])]):
        _probe_folder(folder.resolve(), p)
    return p


class FigureStage:
    """The figures of one command, drawn into a temporary folder and moved into the
    figures folder together when the command's transaction commits (before its manifest).

    Figures are not part of an artifact (no manifest lists them: deleting one does not
    invalidate a model), but they are written with it: a failure before the commit leaves
    the figures folder as it was (not even created), never half of the new figures beside
    the old ones. The temporary folder ``.FOLDER.OWNER.XXXXXXXX.tmp`` sits beside the
    figures folder; ``OWNER`` (the output's stem, or ``--prefix``) names the lock
    ``.FOLDER.OWNER.lock`` held with the transaction's, so two commands that would write
    the same figures take turns, and a killed command's temporary folder is removed by the
    next one.
    """

    def __init__(self, folder: str | os.PathLike[str], owner: str) -> None:
        self.folder = Path(folder)
        a = _abs(folder)
        #: the pseudo-output the lock and the temporary folder are named after
        self.key = a.parent / f"{a.name}.{owner}"
        self._temp: Path | None = None

    def dir(self) -> Path:
        """The temporary folder to draw into (created on first use)."""
        if self._temp is None:
            self._temp = Path(
                tempfile.mkdtemp(prefix=f".{self.key.name}.", suffix=".tmp", dir=self.key.parent)
            )
        return self._temp

    @contextlib.contextmanager
    def drawing(self) -> Iterator[Path]:
        """:meth:`dir`, with a write error while drawing (a full disk) naming the figure's
        final path instead of its temporary one."""
        folder = self.dir()
        try:
            yield folder
        except WriteError as exc:
            if exc.path is not None and Path(exc.path).parent == folder:
                exc.path = os.fspath(self.folder / Path(exc.path).name)
            raise

    def final(self, drawn: Iterable[str | os.PathLike[str]]) -> tuple[Path, ...]:
        """Where figures drawn into :meth:`dir` will be once committed."""
        return tuple(self.folder / Path(f).name for f in drawn)

    def _files(self) -> list[Path]:
        if self._temp is None or not self._temp.is_dir():
            return []
        return sorted(q for q in self._temp.iterdir() if q.is_file() and q.name[:1] != ".")

    def check(self) -> None:
        """Before anything is renamed: no figure may replace a folder."""
        for f in self._files():
            target = self.folder / f.name
            if target.is_dir() and not target.is_symlink():
                raise OutputError("figure path is a folder", target)

    def move_into_place(self) -> list[Path]:
        """Move every drawn figure into the figures folder (creating it); returns them."""
        files = self._files()
        if files:
            for f in files:
                with f.open("rb+") as fh:
                    os.fsync(fh.fileno())
            self.folder.mkdir(exist_ok=True)
            for f in files:
                os.replace(f, self.folder / f.name)
            _fsync_dir(self.folder)
        self.abort()
        return [self.folder / f.name for f in files]

    def abort(self) -> None:
        if self._temp is not None:
            shutil.rmtree(self._temp, ignore_errors=True)
            self._temp = None


def remove_stale_temps(target: str | os.PathLike[str]) -> list[Path]:
    """Remove ``.NAME.XXXXXXXX.tmp`` files and folders a killed writer of ``target`` left.

    Call it only while holding the output's lock (:func:`artifact_transaction` does).
    Returns what was removed.
    """
    t = Path(target)
    pattern = _temp_pattern(t.name)
    removed = []
    try:
        entries = list(os.scandir(t.parent))
    except OSError:
        return []
    for entry in entries:
        if pattern.match(entry.name):
            p = Path(entry.path)
            with contextlib.suppress(OSError):
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(p)
                else:
                    p.unlink()
                removed.append(p)
    return removed


# --------------------------------------------------------------------------- locking
_HELD: dict[Path, int] = {}  # lock file -> fd, held by this process


def lock_path(target: str | os.PathLike[str]) -> Path:
    """The advisory lock file of an output: ``.NAME.lock`` beside it."""
    t = _abs(target)
    return t.parent / f".{t.name}.lock"


def _lock_timeout(timeout: float | None) -> float:
    if timeout is not None:
        return timeout
    env = os.environ.get("VIL_LOCK_TIMEOUT")
    if env:
        try:
            return max(0.0, float(env))
        except ValueError:
            pass
    return LOCK_TIMEOUT_S


def _acquire(target: Path, timeout: float) -> tuple[Path, int]:
    """Take the exclusive flock of ``target``'s lock file, waiting up to ``timeout`` s."""
    lp = lock_path(target)
    if lp in _HELD:
        raise RuntimeError(f"{target} is already being written by this process")
    deadline = time.monotonic() + timeout
    delay = 0.02
    while True:
        try:
            fd = os.open(lp, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise OutputError(
                f"cannot create the lock file {lp.name} ({exc.strerror})", target
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise OutputError(f"cannot lock {lp.name} ({exc.strerror})", target) from None
            if time.monotonic() >= deadline:
                raise WriteError(
                    f"another vil process is writing this output (lock {lp.name} held for "
                    f"more than {timeout:g} s); wait for it to finish or choose another "
                    "output (VIL_LOCK_TIMEOUT sets the wait)",
                    target,
                ) from None
            time.sleep(delay)
            delay = min(delay * 2, 0.25)
            continue
        # the holder before us may have removed the file after we opened it: the lock
        # is only ours if the path still names the inode we locked
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lp))
        except FileNotFoundError:
            same = False
        if same:
            _HELD[lp] = fd
            return lp, fd
        os.close(fd)


def _release(lp: Path, fd: int) -> None:
    _HELD.pop(lp, None)
    with contextlib.suppress(OSError):
        os.unlink(lp)
    os.close(fd)


@contextlib.contextmanager
def output_lock(
    targets: Iterable[str | os.PathLike[str]], timeout: float | None = None
) -> Iterator[None]:
    """Hold the advisory locks of several outputs (taken in a fixed order: no deadlock)."""
    wait = _lock_timeout(timeout)
    held: list[tuple[Path, int]] = []
    try:
        for t in sorted({_abs(t) for t in targets}):
            held.append(_acquire(t, wait))
        yield
    finally:
        for lp, fd in reversed(held):
            _release(lp, fd)


# --------------------------------------------------------------------------- writing
def _test_delay(point: str) -> None:
    """Test-only hook (``VIL_TEST_DELAY_AT``): announce the point and sleep there."""
    if os.environ.get("VIL_TEST_DELAY_AT") == point:
        print(f"vil-test: at {point}", file=sys.stderr, flush=True)
        time.sleep(float(os.environ.get("VIL_TEST_DELAY_S", "30")))


def _write_error(exc: OSError, target: Path) -> WriteError:
    why = exc.strerror or type(exc).__name__
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        why = "no space left on the device"
    return WriteError(
        f"cannot write ({why}); nothing was written and the previous output is intact", target
    )


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_tree(path: Path) -> None:
    if path.is_dir():
        for q in sorted(path.rglob("*")):
            if q.is_file():
                with q.open("rb+") as fh:
                    os.fsync(fh.fileno())
        _fsync_dir(path)
    elif path.is_file():
        with path.open("rb+") as fh:
            os.fsync(fh.fileno())


def _write_temp(target: Path, data: bytes, hook: str | None = None) -> Path:
    """Write ``data`` to a new ``.NAME.XXXXXXXX.tmp`` beside ``target``, fsync'd."""
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            if hook is not None:
                half = len(data) // 2
                fh.write(data[:half])
                fh.flush()
                _test_delay(hook)
                fh.write(data[half:])
            else:
                fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def atomic_write_bytes(target: str | os.PathLike[str], data: bytes) -> None:
    """Write a whole file atomically (temp file in the same folder, fsync, rename).

    Raises:
        WriteError: the write failed (e.g. disk full); no temporary file is left and the
            previous file, if any, is intact.
    """
    t = Path(target)
    try:
        tmp = _write_temp(t, data)
    except OSError as exc:
        raise _write_error(exc, t) from None
    try:
        os.replace(tmp, t)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _write_error(exc, t) from None


Producer = Callable[[Path], object]


@dataclass
class _Staged:
    target: Path  # as given
    inner: Path  # the written file or folder (named like the target)
    temp: Path  # what to remove on abort (a temp file, or the temp folder holding inner)
    kind: str


class OutputTransaction:
    """Files written to temporary names, renamed into place together on commit.

    Made by :func:`output_transaction` (plain files) or :func:`artifact_transaction`.
    """

    def __init__(
        self, declared: Mapping[Path, tuple[Path, str]], figures: FigureStage | None = None
    ) -> None:
        self._declared = dict(declared)  # abs path -> (path as given, "file" | "dir")
        self._staged: dict[Path, _Staged] = {}
        self._temps: list[Path] = []
        self.committed = False
        #: the command's figures (None without a figures folder), moved in on commit
        self.figures = figures

    def add_file(self, target: str | os.PathLike[str], data: bytes | Producer) -> Path:
        """Stage one declared output: ``data`` is its bytes, or a callable that writes it
        at the path it is given (a file, or a folder for a declared folder output; the
        path has the target's own name, so suffix-driven writers work).

        Raises:
            WriteError: the write failed (disk full, ...): everything staged is removed.
        """
        key = _abs(target)
        if key not in self._declared:
            raise ValueError(f"{target} was not declared as an output of this transaction")
        given, kind = self._declared[key]
        if key in self._staged:
            raise ValueError(f"{target} was already written in this transaction")
        try:
            if isinstance(data, bytes | bytearray | memoryview):
                if kind != "file":
                    raise ValueError(f"{target} is a folder output; give a producer")
                tmp = _write_temp(given, bytes(data))
                self._temps.append(tmp)
                staged = _Staged(given, tmp, tmp, kind)
            else:
                tdir = Path(
                    tempfile.mkdtemp(prefix=f".{given.name}.", suffix=".tmp", dir=given.parent)
                )
                self._temps.append(tdir)
                inner = tdir / given.name
                data(inner)
                ok = inner.is_dir() if kind == "dir" else inner.is_file()
                if not ok:
                    raise RuntimeError(f"the writer of {target} did not write a {kind} there")
                _fsync_tree(inner)
                staged = _Staged(given, inner, tdir, kind)
        except OSError as exc:
            self.abort()
            raise _write_error(exc, given) from None
        self._staged[key] = staged
        return given

    def abort(self) -> None:
        """Remove everything staged (nothing was renamed into place)."""
        for tmp in self._temps:
            with contextlib.suppress(OSError):
                if tmp.is_dir() and not tmp.is_symlink():
                    shutil.rmtree(tmp)
                else:
                    tmp.unlink(missing_ok=True)
        self._temps.clear()
        self._staged.clear()
        if self.figures is not None:
            self.figures.abort()

    def _rename_staged(self) -> None:
        folders = set()
        for st in self._staged.values():
            target = st.target
            if st.kind == "dir" and target.is_dir():
                old = Path(
                    tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
                )
                os.rename(target, old)  # onto the empty temp folder
                os.rename(st.inner, target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(st.inner, target)
            if st.temp != st.inner:
                with contextlib.suppress(OSError):
                    st.temp.rmdir()
            folders.add(_abs(target).parent)
        for f in folders:
            _fsync_dir(f)

    def commit_files(self) -> list[Path]:
        """Rename every staged output into place; returns their paths."""
        if self.committed:
            raise RuntimeError("transaction already committed")
        if self.figures is not None:
            self.figures.check()
        _test_delay("before-rename")
        try:
            self._rename_staged()
            if self.figures is not None:
                self.figures.move_into_place()
        except OSError as exc:
            raise WriteError(f"cannot rename into place ({exc.strerror})") from None
        self.committed = True
        self._temps.clear()
        return [st.target for st in self._staged.values()]

    def _side_records(self, folder: Path) -> list[dict[str, str]]:
        records = []
        for key, st in self._staged.items():
            rel = os.path.relpath(key, _abs(folder))
            records.append({"path": Path(rel).as_posix(), "sha256": sha256_file(st.inner)})
        return records


class ArtifactTransaction(OutputTransaction):
    """An artifact being written: side files via :meth:`add_file`, then :meth:`commit`."""

    def __init__(
        self,
        out: Path,
        declared: Mapping[Path, tuple[Path, str]],
        figures: FigureStage | None = None,
    ) -> None:
        super().__init__(declared, figures)
        self.out = out
        self.payload = out.with_suffix(".npz")

    def commit(
        self,
        kind: str,
        arrays: Mapping[str, np.ndarray],
        *,
        params: Mapping[str, Any],
        summary: Mapping[str, Any],
        inputs: Sequence[str | os.PathLike[str] | Mapping[str, str]] = (),
        extra: Mapping[str, Any] | None = None,
        compress: bool = True,
    ) -> Path:
        """Write the payload and the manifest (which lists every side file written so
        far, with its sha256) and rename everything into place, manifest last
        (``compress``: as :func:`npz_bytes`).

        The manifest is validated against the kind's schema before anything is renamed;
        a side file that was declared but not written is simply not part of the artifact.
        Returns the manifest path.

        Raises:
            SchemaError: the manifest does not match its schema (nothing is written).
            WriteError: writing failed (disk full, ...): nothing was renamed into place.
        """
        if self.committed:
            raise RuntimeError("transaction already committed")
        data = npz_bytes(arrays, compress=compress)
        manifest = self._manifest(kind, data, params, summary, inputs, extra)
        text = self._checked_manifest_text(kind, manifest)
        tmp_npz, tmp_yaml = self._write_temps(data, text)
        if self.figures is not None:
            self.figures.check()
        _test_delay("before-rename")
        self._rename_into_place(tmp_npz, tmp_yaml)
        self.committed = True
        self._temps.clear()
        return self.out

    def _manifest(
        self,
        kind: str,
        data: bytes,
        params: Mapping[str, Any],
        summary: Mapping[str, Any],
        inputs: Sequence[str | os.PathLike[str] | Mapping[str, str]],
        extra: Mapping[str, Any] | None,
    ) -> dict[str, Any]:
        """The manifest of ``kind`` for payload bytes ``data``, as plain JSON values
        (without its ``manifest_sha256``)."""
        manifest: dict[str, Any] = {
            "schema": kind,
            "version": KIND_VERSIONS[kind],
            "vilcli_version": __version__,
            "inputs": [dict(i) if isinstance(i, Mapping) else input_record(i) for i in inputs],
            "params": to_plain(dict(params)),
            "payload": {"file": self.payload.name, "sha256": hashlib.sha256(data).hexdigest()},
            "files": self._side_records(self.out.parent),
            "summary": to_plain(dict(summary)),
        }
        if extra:
            manifest.update(to_plain(dict(extra)))
        out: dict[str, Any] = json.loads(json.dumps(manifest))
        return out

    def _checked_manifest_text(self, kind: str, manifest: dict[str, Any]) -> str:
        """Hash ``manifest`` (adds ``manifest_sha256``), validate it against the kind's
        schema and return its YAML text, checked to read back to the same hash.

        Raises:
            SchemaError: the manifest cannot be hashed or does not match its schema.
        """
        out_p = self.out
        try:
            manifest["manifest_sha256"] = manifest_hash(manifest)
        except ValueError as exc:
            raise SchemaError(f"manifest cannot be hashed ({exc})", out_p) from None
        validate(manifest, f"{kind}.schema.json", out_p)
        text = dump_yaml(manifest)
        back = parse_yaml(text, max_nodes=MANIFEST_MAX_NODES, allow_aliases=False)
        if manifest_hash(back) != manifest["manifest_sha256"]:  # a YAML round-trip bug
            raise RuntimeError(f"manifest of {out_p} does not read back as written")
        return text

    def _write_temps(self, data: bytes, text: str) -> tuple[Path, Path]:
        """Write the payload bytes and the manifest text to temp files beside their
        targets; returns (payload temp, manifest temp).

        Raises:
            WriteError: writing failed (the transaction is aborted).
        """
        try:
            tmp_npz = _write_temp(self.payload, data, hook="payload-half")
            self._temps.append(tmp_npz)
            tmp_yaml = _write_temp(self.out, text.encode("utf-8"))
            self._temps.append(tmp_yaml)
        except OSError as exc:
            self.abort()
            raise _write_error(exc, self.out) from None
        return tmp_npz, tmp_yaml

    def _rename_into_place(self, tmp_npz: Path, tmp_yaml: Path) -> None:
        """Remove the old manifest, then rename the side files, the figures, the payload
        and the manifest (last) into place.

        Raises:
            WriteError: a rename failed (the transaction is aborted).
        """
        out_p = self.out
        try:
            # no manifest while the files change: a kill from here on leaves the artifact
            # absent (readers and make see no output), never an old manifest over new files
            if os.path.lexists(out_p):
                os.unlink(out_p)
                _fsync_dir(out_p.parent)
            _test_delay("after-unlink")
            self._rename_staged()
            if self.figures is not None:
                self.figures.move_into_place()
            _test_delay("after-side")
            os.replace(tmp_npz, self.payload)
            _test_delay("after-payload")
            _fsync_dir(out_p.parent)
            os.replace(tmp_yaml, out_p)
            _fsync_dir(out_p.parent)
        except OSError as exc:
            self.abort()
            raise WriteError(
                f"cannot rename the new output into place ({exc.strerror}); the artifact "
                "is incomplete, rerun the command",
                out_p,
            ) from None


def _declare(
    files: Iterable[str | os.PathLike[str]], dirs: Iterable[str | os.PathLike[str]]
) -> dict[Path, tuple[Path, str]]:
    out = {_abs(f): (Path(f), "file") for f in files}
    out.update({_abs(d): (Path(d), "dir") for d in dirs})
    return out


def _figure_stage(folder: str | os.PathLike[str] | None, owner: str) -> FigureStage | None:
    p = check_plots_folder(folder)
    return None if p is None else FigureStage(p, owner)


@contextlib.contextmanager
def output_transaction(
    files: Iterable[str | os.PathLike[str]],
    *,
    dirs: Iterable[str | os.PathLike[str]] = (),
    inputs: Iterable[str | os.PathLike[str]] = (),
    figures: str | os.PathLike[str] | None = None,
    figure_owner: str = "figures",
    lock_timeout: float | None = None,
) -> Iterator[OutputTransaction]:
    """Write several plain outputs (e.g. a report's .md and .html) all or nothing.

    Checks the locations (:func:`check_outputs`, :func:`check_plots_folder`), locks every
    output, removes stale temporaries of a killed run; the body stages files with
    ``tx.add_file`` (and draws figures into ``tx.figures.dir()``, see
    :class:`FigureStage`, named after ``figure_owner``) and calls ``tx.commit_files()``.
    An exception (or no commit) removes everything staged.
    """
    files, dirs = list(files), list(dirs)
    check_outputs(files, dirs=dirs, inputs=inputs)
    stage = _figure_stage(figures, figure_owner)
    declared = _declare(files, dirs)
    with output_lock([*declared, *([stage.key] if stage else [])], lock_timeout):
        for given, _ in declared.values():
            remove_stale_temps(given)
        if stage is not None:
            remove_stale_temps(stage.key)
        tx = OutputTransaction(declared, stage)
        try:
            yield tx
        finally:
            if not tx.committed:
                tx.abort()


@contextlib.contextmanager
def artifact_transaction(
    out: str | os.PathLike[str],
    *,
    inputs: Iterable[str | os.PathLike[str] | Mapping[str, str]] = (),
    side_files: Iterable[str | os.PathLike[str]] = (),
    side_dirs: Iterable[str | os.PathLike[str]] = (),
    figures: str | os.PathLike[str] | None = None,
    lock_timeout: float | None = None,
) -> Iterator[ArtifactTransaction]:
    """Write one artifact (manifest, payload and side files) as a transaction.

    On entry, before any work: every output location is checked
    (:func:`check_output_path`), the outputs' advisory locks are taken (a second writer
    waits up to ``lock_timeout`` s, default :data:`LOCK_TIMEOUT_S` or
    ``VIL_LOCK_TIMEOUT``, then fails with a WriteError) and temporaries left by a killed
    writer of the same outputs are removed. Open it at the start of a command and keep it
    open while computing::

        with artifact_transaction(out, inputs=[model], side_files=[mcap]) as tx:
            result = compute(...)
            tx.add_file(mcap, lambda tmp: write_mcap(tmp, result))
            tx.commit("vil.run", result.arrays(), params=..., summary=..., inputs=[model])

    With ``figures`` (a folder), the command's figures are drawn into
    ``tx.figures.dir()`` and moved into that folder by the commit, before the manifest
    (:class:`FigureStage`, named after the output's stem).

    An exception inside (or leaving without commit) removes everything staged and
    leaves the previous output as it was.
    """
    p = Path(out)
    side_files, side_dirs = list(side_files), list(side_dirs)
    check_output_path(p, _artifact_inputs(inputs), side_files=side_files, side_dirs=side_dirs)
    stage = _figure_stage(figures, p.stem)
    declared = _declare(side_files, side_dirs)
    extra = [stage.key] if stage is not None else []
    with output_lock([p, *side_files, *side_dirs, *extra], lock_timeout):
        for t in (p, p.with_suffix(".npz"), *side_files, *side_dirs, *extra):
            remove_stale_temps(t)
        tx = ArtifactTransaction(p, declared, stage)
        try:
            yield tx
        finally:
            if not tx.committed:
                tx.abort()


#: Where an artifact writer writes: a manifest path (a one-shot transaction), or an open
#: :class:`ArtifactTransaction` (the caller opened it before the work, with side files).
Target = str | os.PathLike[str] | ArtifactTransaction


def write_artifact(
    out: Target,
    kind: str,
    arrays: Mapping[str, np.ndarray],
    *,
    params: Mapping[str, Any],
    summary: Mapping[str, Any],
    inputs: Sequence[str | os.PathLike[str] | Mapping[str, str]] = (),
    extra: Mapping[str, Any] | None = None,
    lock_timeout: float | None = None,
    compress: bool = True,
) -> Path:
    """Write an artifact (manifest and NPZ payload, manifest last) as one transaction.

    ``out`` is the manifest path (a one-shot :func:`artifact_transaction`: checks, lock,
    stale temporaries, commit) or a transaction already open, which this commits. The
    manifest is validated against the kind's schema before anything touches disk.
    ``compress``: deflate the payload's members (:func:`npz_bytes`). Returns the manifest
    path.
    """
    kw: dict[str, Any] = {
        "params": params, "summary": summary, "inputs": inputs, "extra": extra,
        "compress": compress,
    }  # fmt: skip
    if isinstance(out, ArtifactTransaction):
        return out.commit(kind, arrays, **kw)
    with artifact_transaction(out, inputs=inputs, lock_timeout=lock_timeout) as tx:
        return tx.commit(kind, arrays, **kw)


# --------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Artifact:
    """A manifest and its payload arrays, as read and checked from disk."""

    path: Path
    manifest: dict[str, Any]
    arrays: dict[str, np.ndarray] = field(repr=False)

    @property
    def kind(self) -> str:
        return str(self.manifest["schema"])

    @property
    def params(self) -> dict[str, Any]:
        return dict(self.manifest.get("params") or {})

    @property
    def summary(self) -> dict[str, Any]:
        return dict(self.manifest.get("summary") or {})

    @property
    def payload_sha256(self) -> str:
        return str(self.manifest["payload"]["sha256"])


def _read_manifest_doc(p: Path, kinds: str | Sequence[str]) -> dict[str, Any]:
    """Read a manifest: limits, kind, version, schema and self-hash (no other file)."""
    wanted = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    doc = load_yaml(
        p,
        "artifact manifest",
        max_bytes=MANIFEST_MAX_BYTES,
        max_nodes=MANIFEST_MAX_NODES,
        allow_aliases=False,
    )
    if not isinstance(doc, dict) or "schema" not in doc:
        raise SchemaError("is not a vil artifact manifest (no 'schema' key)", p)
    kind = doc.get("schema")
    if kind not in wanted:
        raise SchemaError(f"is a {kind!r} artifact, expected {' or '.join(wanted)}", p)
    version = doc.get("version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise SchemaError("manifest has no integer 'version'", p)
    newest = KIND_VERSIONS[str(kind)]
    if version > newest:
        raise SchemaError(
            f"{kind} version {version} is newer than this vilcli reads ({newest}); upgrade vilcli",
            p,
        )
    if version < MIN_KIND_VERSION:
        raise SchemaError(
            f"{kind} version {version} was written by an older vilcli without integrity "
            f"hashes (this one reads {MIN_KIND_VERSION}..{newest}); rerun the stage that "
            "made it",
            p,
        )
    validate(doc, f"{kind}.schema.json", p)
    try:
        ok = manifest_hash(doc) == doc["manifest_sha256"]
    except ValueError:
        ok = False
    if not ok:
        raise SchemaError(
            "manifest was changed after it was written (its manifest_sha256 does not match "
            "its content); rerun the stage that made it",
            p,
        )
    return doc


def _verify_side_files(p: Path, doc: Mapping[str, Any]) -> None:
    for entry in doc.get("files") or []:
        rel = str(entry["path"])
        side = p.parent / rel
        if not side.exists():
            raise SchemaError(
                f"side file {rel} listed in the manifest is missing; the artifact is "
                "incomplete (rerun the stage that made it)",
                p,
            )
        if sha256_file(side) != entry["sha256"]:
            raise SchemaError(
                f"side file {rel} does not match the manifest's sha256; the artifact is "
                "inconsistent (rerun the stage that made it)",
                p,
            )


def _payload_path(p: Path, doc: Mapping[str, Any]) -> Path:
    payload = p.parent / str(doc["payload"]["file"])
    if not payload.is_file():
        raise SchemaError(f"payload {payload.name} is missing", p)
    return payload


def _check_payload_hash(fh: IO[bytes], payload: Path, p: Path, doc: Mapping[str, Any]) -> None:
    size = os.fstat(fh.fileno()).st_size
    if size > NPZ_MAX_BYTES:
        raise SchemaError(
            f"payload {payload.name} is {_size_text(size)}, more than the "
            f"{_size_text(NPZ_MAX_BYTES)} limit",
            p,
        )
    if _sha256_fh(fh) != doc["payload"]["sha256"]:
        raise SchemaError(f"payload {payload.name} does not match the manifest's sha256", p)


def read_manifest_verified(
    path: str | os.PathLike[str], kinds: str | Sequence[str]
) -> dict[str, Any]:
    """Read a manifest of one of ``kinds`` and verify every file it covers.

    For readers that need only the manifest (e.g. the report): the manifest's limits,
    kind, version, schema and self-hash, then the payload's sha256 and every side
    file's, all streamed (the payload is not decompressed).

    Raises:
        SchemaError: (or InputError for unreadable YAML) naming the manifest.
    """
    p = Path(path)
    doc = _read_manifest_doc(p, kinds)
    payload = _payload_path(p, doc)
    with payload.open("rb") as fh:
        _check_payload_hash(fh, payload, p, doc)
    _verify_side_files(p, doc)
    return doc


#: Old name of :func:`read_manifest_verified` (it verifies the payload too).
read_manifest = read_manifest_verified


def read_artifact(
    path: str | os.PathLike[str],
    kinds: str | Sequence[str],
    specs: Mapping[str, ArraySpec] | None = None,
) -> Artifact:
    """Read a manifest and its payload after checking every hash; check the arrays.

    The payload is hashed and read through one open file (a rename in between cannot
    swap it), its declared sizes and array headers are checked against the limits and
    ``specs`` before anything is decompressed.
    """
    p = Path(path)
    doc = _read_manifest_doc(p, kinds)
    _verify_side_files(p, doc)
    payload = _payload_path(p, doc)
    with payload.open("rb") as fh:
        _check_payload_hash(fh, payload, p, doc)
        fh.seek(0)
        arrays = load_npz(fh, p, specs, label=payload.name)
    if specs is not None:
        check_arrays(arrays, specs, p)
    return Artifact(path=p, manifest=doc, arrays=arrays)
