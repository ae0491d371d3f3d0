"""``vil export --format json``: schema-valid, every array with shape and unit, exact round trip."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from tests.export.conftest import Case
from vilcli.errors import SchemaError
from vilcli.export.c import export_c
from vilcli.export.json import dumps, export_json, load_json, validate_json


def _arrays(doc: dict) -> dict[str, dict]:
    out = {f"velocity/arrays/{k}": v for k, v in doc["velocity"]["arrays"].items()}
    out |= {f"velocity/derived/{k}": v for k, v in doc["velocity"]["derived"].items()}
    if doc["stiffness"] is not None:
        out |= {f"stiffness/components/{k}": v for k, v in doc["stiffness"]["components"].items()}
    return out


def test_document_is_valid_and_describes_every_array(case: Case) -> None:
    doc = export_json(case.model, case.field, case.meta)
    validate_json(doc)
    d, k = case.field.d, case.field.n_components
    assert (doc["dim"], doc["components"], doc["family"]) == (
        d, k, "lpvds" if case.name.startswith("lpvds") else "seds"
    )  # fmt: skip
    shapes = {"priors": [k], "mu_x": [k, d], "cov_x": [k, d, d], "A": [k, d, d], "attractor": [d]}
    for name, shape in shapes.items():
        assert doc["velocity"]["arrays"][name]["shape"] == shape
    assert ("P" in doc["velocity"]["arrays"]) == case.name.startswith("lpvds")
    for name, entry in _arrays(doc).items():
        assert list(np.shape(entry["data"])) == entry["shape"], name
        assert entry["unit"] and entry["description"], name
    u = case.meta.units
    assert doc["velocity"]["arrays"]["cov_x"]["unit"] == f"{u}^2"
    assert doc["velocity"]["arrays"]["A"]["unit"] == "1/s"
    params = doc["stiffness"]["params"]
    assert params["s_max"] == {"value": case.field.params.s_max, "unit": "N/m"}
    assert params["raw_lo"] == {"value": case.field.params.raw_lo, "unit": u}
    assert doc["units"] == {
        "length": u, "velocity": f"{u}/s", "time": "s", "stiffness": "N/m", "damping": "N s/m"
    }  # fmt: skip
    if case.meta.model_sha256:
        assert doc["sources"]["model"]["payload_sha256"] == case.meta.model_sha256


def test_round_trip_is_exact(case: Case) -> None:
    doc = export_json(case.model, case.field, case.meta)
    text = dumps(doc)
    back = json.loads(text)
    assert back == doc
    model, field, meta = load_json(back)
    assert field is not None
    for name in ("priors", "mu_x", "cov_x", "A", "attractor"):
        a, b = np.asarray(getattr(case.model, name)), getattr(model, name)
        assert np.array_equal(a.view(np.int64), b.view(np.int64)), name
    assert field.params == case.field.params
    x = case.points.x[:300]
    k1, k2 = case.field.evaluate(x).K, field.evaluate(x).K
    assert np.array_equal(k1, k2)
    # the same header from the file as from the library objects, byte for byte
    assert export_c(model, field, meta) == export_c(case.model, case.field, case.meta)
    assert dumps(export_json(model, field, meta)) == text


def test_velocity_only_document(case: Case) -> None:
    doc = export_json(case.model, None, case.meta)
    assert doc["stiffness"] is None
    model, field, _ = load_json(json.loads(dumps(doc)))
    assert field is None and model.family == doc["family"]


def test_tampered_documents_are_refused(case: Case) -> None:
    doc = export_json(case.model, case.field, case.meta)

    def broken(edit: Callable[[dict[str, Any]], object]) -> dict[str, Any]:
        d = copy.deepcopy(doc)
        edit(d)
        return d

    cases = {
        "derived": lambda d: d["velocity"]["derived"]["log_weight"]["data"].__setitem__(0, 1.5),
        "shape": lambda d: d["velocity"]["arrays"]["priors"].__setitem__("shape", [99]),
        "'A' is a required property": lambda d: d["velocity"]["arrays"].pop("A"),
        "not valid": lambda d: d["velocity"]["arrays"]["A"].__setitem__("data", "x"),
        "is a 'vil.model' file, expected vil.export": lambda d: d.__setitem__(
            "schema", "vil.model"
        ),
        "components": lambda d: d["stiffness"]["components"]["cov"]["data"][0][0].__setitem__(
            0, 7.0
        ),
        "not stable": lambda d: d["velocity"]["arrays"]["A"].__setitem__(
            "data", (-np.array(d["velocity"]["arrays"]["A"]["data"])).tolist()
        ),
    }
    for msg, edit in cases.items():
        with pytest.raises(SchemaError, match=msg) as info:
            load_json(broken(edit), "task.json")
        assert str(info.value).startswith("task.json: ") and "\n" not in str(info.value)
