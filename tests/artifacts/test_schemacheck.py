"""The quick schema check never says yes where jsonschema says no, and says yes to the
valid documents the repository ships (examples, pipelines)."""

from __future__ import annotations

import copy
import random
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.support.data import REPO
from vilcli.artifacts import store
from vilcli.artifacts.schemacheck import Checker, Unsupported
from vilcli.errors import SchemaError


def _documents() -> list[tuple[Path, dict[str, Any]]]:
    files = sorted([*REPO.glob("examples/**/*.yaml"), *REPO.glob("pipelines/*.yaml")])
    docs = [(f, yaml.safe_load(f.read_text())) for f in files]
    return [(f, d) for f, d in docs if isinstance(d, dict) and "schema" in d]


def _jsonschema_valid(doc: Any, schema_id: str) -> bool:
    return not any(True for _ in store._validator(schema_id).iter_errors(doc))


def _paths(obj: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path]
    items = (
        obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    )
    for key, value in items:
        out += _paths(value, (*path, key))
    return out


VALUES: list[Any] = [None, True, False, 0, 1, -1, 1.5, -1e9, 1e9, 2.0, "", "x", [], [1, 2, 3], {}]


def test_the_shipped_documents_are_recognised_as_valid() -> None:
    docs = _documents()
    assert len(docs) >= 10
    for path, doc in docs:
        sid = f"{doc['schema']}.schema.json"
        assert _jsonschema_valid(doc, sid), path
        assert store._checker().conforms(doc, sid), path


@pytest.mark.parametrize("seed", range(4))
def test_a_mutated_document_is_never_passed_when_jsonschema_refuses_it(seed: int) -> None:
    rng = random.Random(seed)
    checked = refused = 0
    for _, doc in _documents():
        sid = f"{doc['schema']}.schema.json"
        paths = [p for p in _paths(doc) if p]
        for _ in range(40):
            bad = copy.deepcopy(doc)
            where = rng.choice(paths)
            parent = bad
            for key in where[:-1]:
                parent = parent[key]
            if isinstance(parent, dict) and rng.random() < 0.3:
                del parent[where[-1]]
            else:
                parent[where[-1]] = rng.choice(VALUES)
            quick = store._checker().conforms(bad, sid)
            valid = _jsonschema_valid(bad, sid)
            assert valid or not quick, (sid, where, parent)
            checked += 1
            refused += not valid
    assert refused > checked // 4  # the mutations do break documents


def test_json_equality_and_types_as_jsonschema() -> None:
    schemas = {
        "t": {"$id": "t", "properties": {"a": {"const": 1}, "b": {"type": "integer"}}},
        "e": {"$id": "e", "enum": [[1, "x"], {"k": False}]},
    }
    check = Checker(schemas)
    assert check.conforms({"a": 1, "b": 2.0}, "t")
    assert not check.conforms({"a": True}, "t")  # true is no 1
    assert not check.conforms({"b": 2.5}, "t")
    assert not check.conforms({"b": False}, "t")
    assert check.conforms([1, "x"], "e") and check.conforms({"k": False}, "e")
    assert not check.conforms({"k": 0}, "e")


def test_an_unknown_keyword_is_left_to_jsonschema() -> None:
    check = Checker({"u": {"$id": "u", "uniqueItems": True}})
    with pytest.raises(Unsupported, match="uniqueItems"):
        check.conforms([1, 1], "u")


def test_an_invalid_document_still_gets_jsonschema_s_message() -> None:
    with pytest.raises(SchemaError, match="version"):
        store.validate(
            {"schema": "vil.pipeline", "version": "one"}, "vil.pipeline.schema.json", None
        )


def test_another_kind_of_file_is_named_not_listed_field_by_field() -> None:
    model = yaml.safe_load((REPO / "pipelines/lasa.yaml").read_text())
    with pytest.raises(SchemaError) as exc:
        store.validate(model, "vil.scenario.schema.json", "p.yaml")
    assert str(exc.value) == "p.yaml: is a 'vil.pipeline' file, expected vil.scenario"
    with pytest.raises(SchemaError) as exc:
        store.validate({"version": 1}, "vil.pipeline.schema.json", "p.yaml")
    assert str(exc.value) == "p.yaml: is not a vil.pipeline file (no 'schema' key)"
    with pytest.raises(SchemaError) as exc:
        store.validate([1, 2], "vil.pipeline.schema.json", "p.yaml")
    assert str(exc.value) == "p.yaml: is not a vil.pipeline file (not a YAML mapping)"
    with pytest.raises(SchemaError) as exc:
        store.validate({"schema": ["x"] * 100}, "vil.pipeline.schema.json", "p.yaml")
    assert str(exc.value).startswith("p.yaml: is a ['x', 'x',")
    assert len(str(exc.value)) < 120


def test_a_schema_error_quotes_a_long_value_cut_short() -> None:
    doc = {"schema": "vil.pipeline", "version": 1, "fit": list(range(1000))}
    with pytest.raises(SchemaError) as exc:
        store.validate(doc, "vil.pipeline.schema.json", None)
    message = str(exc.value)
    assert message.startswith("fit: [0, 1, 2, 3,") and message.endswith(
        "... is not of type 'object'"
    )
    assert len(message) < 100
    scenario = {"schema": "vil.scenario", "version": 2, "name": "x" * 1000, "duration": 1.0}
    with pytest.raises(SchemaError) as exc:  # anyOf of required keys: which ones
        store.validate(scenario, "vil.scenario.schema.json", None)
    assert str(exc.value) == "(top level): needs 'start' or 'q_start'"
