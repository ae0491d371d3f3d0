"""A quick yes-or-don't-know check of a document against our JSON Schemas.

Every stage reads and writes several manifests; importing ``jsonschema`` (with
``referencing``, ``attrs`` and ``rpds``) and building its validators costs about 0.15 s of
a stage that otherwise takes 0.5 s. Our schemas use a small part of JSON Schema 2020-12,
so :func:`conforms` checks a document with that part only and answers True only when the
document is valid: the same type predicates as ``jsonschema``'s draft 2020-12 checker,
``enum``/``const`` equality that never counts ``true`` as ``1``, ``pattern`` by
``re.search``. A keyword outside that part raises :class:`Unsupported`; any failure or
doubt means the caller asks ``jsonschema`` itself, which gives the error message (so the
messages users see are unchanged).
"""

from __future__ import annotations

import numbers
import re
from collections.abc import Callable, Mapping
from functools import cache
from typing import Any

#: Keywords that only annotate (no effect on validity).
_ANNOTATIONS = frozenset(
    {"$schema", "$id", "$defs", "$comment", "title", "description", "default", "examples"}
)


class Unsupported(Exception):
    """The schema uses a keyword this checker does not know: ask ``jsonschema``."""


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, numbers.Number)


def _is_integer(v: Any) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, float):
        return v.is_integer()
    return isinstance(v, int)


_TYPES: dict[str, Callable[[Any], bool]] = {
    "array": lambda v: isinstance(v, list),
    "boolean": lambda v: isinstance(v, bool),
    "integer": _is_integer,
    "null": lambda v: v is None,
    "number": _is_number,
    "object": lambda v: isinstance(v, dict),
    "string": lambda v: isinstance(v, str),
}


def _equal(a: Any, b: Any) -> bool:
    """JSON equality, stricter than jsonschema's where they could differ (bools are
    only equal to bools; containers element by element)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return isinstance(a, bool) and isinstance(b, bool) and a == b
    if isinstance(a, str) or isinstance(b, str):
        return isinstance(a, str) and isinstance(b, str) and a == b
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if _is_number(a) and _is_number(b):
        return bool(a == b)
    return a is None and b is None


@cache
def _regex(pattern: str) -> re.Pattern[str]:
    return re.compile(pattern)


class Checker:
    """Checks documents against a set of schemas (``$id`` -> schema document)."""

    def __init__(self, schemas: Mapping[str, Any]) -> None:
        self._schemas = dict(schemas)

    def conforms(self, document: Any, schema_id: str) -> bool:
        """True when ``document`` is valid against schema ``schema_id``; False when it is
        not (or this checker cannot tell); :class:`Unsupported` for unknown keywords."""
        root = self._schemas.get(schema_id)
        if root is None:
            raise Unsupported(schema_id)
        return self._valid(document, root, root)

    def _resolve(self, ref: str, root: Any) -> tuple[Any, Any]:
        doc_id, _, pointer = ref.partition("#")
        target_root = root if not doc_id else self._schemas.get(doc_id)
        if target_root is None:
            raise Unsupported(ref)
        node = target_root
        for part in [p for p in pointer.split("/") if p]:
            key = part.replace("~1", "/").replace("~0", "~")
            if not isinstance(node, dict) or key not in node:
                raise Unsupported(ref)
            node = node[key]
        return node, target_root

    def _valid(self, v: Any, schema: Any, root: Any) -> bool:
        if schema is True:
            return True
        if schema is False:
            return False
        if not isinstance(schema, dict):
            raise Unsupported(repr(schema))
        if "$id" in schema and schema is not root:
            raise Unsupported("$id below the top of a schema")
        for key, arg in schema.items():
            if key in _ANNOTATIONS:
                continue
            check = _KEYWORDS.get(key)
            if check is None:
                raise Unsupported(key)
            if not check(self, v, arg, schema, root):
                return False
        return True


def _type(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    names = [arg] if isinstance(arg, str) else arg
    for name in names:
        if name not in _TYPES:
            raise Unsupported(f"type {name!r}")
    return any(_TYPES[name](v) for name in names)


def _ref(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    target, target_root = c._resolve(arg, root)
    return c._valid(v, target, target_root)


def _properties(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    if not isinstance(v, dict):
        return True
    return all(c._valid(v[k], sub, root) for k, sub in arg.items() if k in v)


def _pattern_properties(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    if not isinstance(v, dict):
        return True
    return all(
        c._valid(val, sub, root)
        for pat, sub in arg.items()
        for k, val in v.items()
        if _regex(pat).search(k)
    )


def _additional(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    if not isinstance(v, dict):
        return True
    known = schema.get("properties", {})
    patterns = [_regex(p) for p in schema.get("patternProperties", {})]
    extra = [k for k in v if k not in known and not any(p.search(k) for p in patterns)]
    return all(c._valid(v[k], arg, root) for k in extra)


def _property_names(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return not isinstance(v, dict) or all(c._valid(k, arg, root) for k in v)


def _required(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return not isinstance(v, dict) or all(k in v for k in arg)


def _items(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    if not isinstance(v, list):
        return True
    skip = len(schema.get("prefixItems", ()))
    return all(c._valid(item, arg, root) for item in v[skip:])


def _prefix_items(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    if not isinstance(v, list):
        return True
    return all(c._valid(item, sub, root) for item, sub in zip(v, arg, strict=False))


def _all_of(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return all(c._valid(v, sub, root) for sub in arg)


def _any_of(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return any([c._valid(v, sub, root) for sub in arg])  # every branch: Unsupported shows


def _one_of(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return sum(c._valid(v, sub, root) for sub in arg) == 1


def _not(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return not c._valid(v, arg, root)


def _enum(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return any(_equal(v, item) for item in arg)


def _const(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return _equal(v, arg)


def _bound(test: Callable[[Any, Any], bool], kind: Callable[[Any], bool]) -> Callable[..., bool]:
    def check(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
        return not kind(v) or bool(test(v, arg))

    return check


def _pattern(c: Checker, v: Any, arg: Any, schema: Any, root: Any) -> bool:
    return not isinstance(v, str) or _regex(arg).search(v) is not None


_KEYWORDS: dict[str, Callable[..., bool]] = {
    "type": _type,
    "$ref": _ref,
    "properties": _properties,
    "patternProperties": _pattern_properties,
    "additionalProperties": _additional,
    "propertyNames": _property_names,
    "required": _required,
    "items": _items,
    "prefixItems": _prefix_items,
    "allOf": _all_of,
    "anyOf": _any_of,
    "oneOf": _one_of,
    "not": _not,
    "enum": _enum,
    "const": _const,
    "pattern": _pattern,
    "minimum": _bound(lambda v, a: v >= a, _is_number),
    "maximum": _bound(lambda v, a: v <= a, _is_number),
    "exclusiveMinimum": _bound(lambda v, a: v > a, _is_number),
    "exclusiveMaximum": _bound(lambda v, a: v < a, _is_number),
    "minItems": _bound(lambda v, a: len(v) >= a, lambda v: isinstance(v, list)),
    "maxItems": _bound(lambda v, a: len(v) <= a, lambda v: isinstance(v, list)),
    "minLength": _bound(lambda v, a: len(v) >= a, lambda v: isinstance(v, str)),
    "maxLength": _bound(lambda v, a: len(v) <= a, lambda v: isinstance(v, str)),
    "minProperties": _bound(lambda v, a: len(v) >= a, lambda v: isinstance(v, dict)),
    "maxProperties": _bound(lambda v, a: len(v) <= a, lambda v: isinstance(v, dict)),
}
