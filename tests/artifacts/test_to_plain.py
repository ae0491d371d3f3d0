"""to_plain: what a manifest's YAML holds for numpy and Python values."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from vilcli.artifacts.store import dump_yaml, to_plain


class _Float(float):
    pass


def test_numpy_values_become_plain_python() -> None:
    rec = np.array((1, 2.0), dtype=[("a", "i4"), ("b", "f8")])
    obj = np.empty((), dtype=object)
    obj[()] = {"k": np.float64(1.0)}
    value = {
        "arr": np.arange(3),
        "f32": np.float32(1.5),
        "bool": np.bool_(True),
        "int": np.int64(4),
        "nan": float("nan"),
        "inf": np.float64("inf"),
        "nested": (1, np.array([[1.0, np.nan]])),
        "zero_d": np.array(2.5),
        "record": rec,
        "object": obj,
        "sub": _Float(0.25),
        "str": np.str_("x"),
        "path": Path("a/b"),
        3: True,
    }
    out = to_plain(value)
    assert out == {
        "arr": [0, 1, 2],
        "f32": 1.5,
        "bool": True,
        "int": 4,
        "nan": "nan",
        "inf": "inf",
        "nested": [1, [[1.0, "nan"]]],
        "zero_d": 2.5,
        "record": [1, 2.0],
        "object": {"k": 1.0},
        "sub": 0.25,
        "str": "x",
        "path": "a/b",
        "3": True,
    }
    kinds = {k: type(v) for k, v in out.items()}
    assert kinds["f32"] is float and kinds["int"] is int and kinds["bool"] is bool
    assert kinds["sub"] is float and kinds["str"] is str
    assert type(out["object"]["k"]) is float
    assert yaml.safe_load(dump_yaml(value))["record"] == [1, 2.0]  # the safe dumper writes it


def test_without_numpy_plain_values_pass_unchanged() -> None:
    code = (
        "import sys, math; from vilcli.artifacts.store import to_plain, dump_yaml; "
        "assert 'numpy' not in sys.modules; "
        "v = {'a': (1, 2.5, float('inf')), 'b': True, 'c': 'x', 'd': None}; "
        "assert to_plain(v) == {'a': [1, 2.5, 'inf'], 'b': True, 'c': 'x', 'd': None}; "
        "dump_yaml(v); assert 'numpy' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_number_numpy_cannot_make_plain_stays_as_it_is() -> None:
    v = np.clongdouble(1 + 2j)
    assert to_plain(v) is v  # (no endless conversion; YAML then refuses it, as before)
    assert math.isfinite(to_plain(np.longdouble(1.5)))
