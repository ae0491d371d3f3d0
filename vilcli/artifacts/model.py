"""Reading and writing the ``vil.model`` artifact (the contract outside tools rely on).

Payload, in the frame where the attractor is the origin (K components, dimension d):

- ``priors``      (K,)          mixing weights, on the simplex
- ``means``       (K, 2d)       [mu^x; mu^xdot]  [units; units/s]
- ``covariances`` (K, 2d, 2d)   joint covariances of [x; xdot]
- ``attractor``   (d,)          the target x* in the demonstrations' frame [units]
- ``A``           (K, d, d)     Sigma^{xdot x} (Sigma^x)^-1  [1/s]

The velocity at x (demonstrations' frame) is f(x) = sum_k h_k(x - x*) A_k (x - x*).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from vilcli.artifacts.store import ArraySpec, Target, read_artifact, write_artifact
from vilcli.errors import SchemaError

if TYPE_CHECKING:
    from vilcli.artifacts.store import Artifact
    from vilcli.ds.model import DSModel

MODEL_SPECS: dict[str, ArraySpec] = {
    "priors": ArraySpec("f", ("K",)),
    "means": ArraySpec("f", ("K", "D2")),
    "covariances": ArraySpec("f", ("K", "D2", "D2")),
    "attractor": ArraySpec("f", ("d",)),
    "A": ArraySpec("f", ("K", "d", "d")),
    "P": ArraySpec("f", ("d", "d"), optional=True),
}


def write_model(
    out: Target,
    model: DSModel,
    *,
    params: Mapping[str, Any],
    summary: Mapping[str, Any],
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> None:
    """Check the model (stable, finite, SPD) and write it; an invalid model is never written."""
    model.check()
    summ = {"family": model.family, "units": model.units, "frame": model.frame, **dict(summary)}
    write_artifact(out, "vil.model", model.to_arrays(), params=params, summary=summ, inputs=inputs)


def read_model(path: str | os.PathLike[str]) -> tuple[DSModel, Artifact]:
    """Read a ``vil.model`` artifact; returns the checked model and the raw artifact."""
    from vilcli.ds.model import DSModel
    from vilcli.errors import InputError, SolverError

    art = read_artifact(path, "vil.model", MODEL_SPECS)
    a = art.arrays
    summ = art.summary
    family = str(summ.get("family", "seds"))
    d = a["attractor"].shape[0]
    cols = 2 * d if family == "seds" else d
    if a["means"].shape[1] != cols:
        raise SchemaError(
            f"{family} model means have {a['means'].shape[1]} columns, expected {cols}", path
        )
    try:
        model = DSModel.from_arrays(
            a,
            family=family,  # type: ignore[arg-type]  # the schema's enum
            units=str(summ.get("units", "m")),
            frame=str(summ.get("frame", "world")),
        ).check()
    except (InputError, SolverError) as exc:
        raise SchemaError(exc.message, path) from None
    return model, art


def read_arm_model(path: str | os.PathLike[str]) -> tuple[DSModel, Artifact]:
    """:func:`read_model` for the simulated arm: the model must be 3-D and in metres.

    Raises:
        InputError: a model of another dimension or length unit (naming the file).
    """
    from vilcli.errors import InputError

    model, art = read_model(path)
    if model.d != 3:
        raise InputError(
            f"the simulator needs a 3-D model in metres; this one is {model.d}-D", path
        )
    if model.units != "m":
        raise InputError(
            f"the simulator needs a 3-D model in metres; this one is in {model.units!r} "
            "(vil ingest records --units and does not convert: fit demonstrations in m)",
            path,
        )
    return model, art
