"""Scenario files (schema ``vil.scenario``): where the arm starts, gains, disturbances.

Version 2 writes the orientation as a quaternion x y z w (scalar last), like every other
vil file; version 1 files (w x y z) are still read, and converted.
"""

from __future__ import annotations

import os

from vilcli.artifacts.store import check_kind, load_yaml, validate
from vilcli.errors import ConfigError
from vilcli.sim.scenario import SCHEMA_VERSION, Scenario


def read_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read, version-check and validate a scenario file.

    Raises:
        InputError: missing or unreadable file, invalid YAML.
        ConfigError: a newer version, or a value the scenario cannot take (naming the key).
        SchemaError: not a scenario file (another kind, or no ``schema`` field), or the
            file does not match ``vil.scenario.schema.json``.
    """
    doc = load_yaml(path, "scenario file")
    check_kind(doc, "vil.scenario", path)
    version = doc.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ConfigError("version: must be a positive integer", path)
    if version > SCHEMA_VERSION:
        raise ConfigError(
            f"scenario version {version} is newer than this vilcli reads ({SCHEMA_VERSION})",
            path,
        )
    validate(doc, "vil.scenario.schema.json", path)
    return Scenario.from_dict(doc, path)
