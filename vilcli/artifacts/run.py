"""The ``vil.run`` artifact: one simulated run of the arm (arrays per 1 ms step).

Payload (n steps): ``t`` (n,) [s]; ``x``, ``x_ref``, ``xdot``, ``xdot_ref``, ``xddot``
(n, 3) [m, m/s, m/s^2]; ``quat`` (n, 4) x y z w; ``omega`` (n, 3) [rad/s]; ``q``,
``qdot``, ``tau``, ``tau_cmd`` (n, 7) [rad, rad/s, N m]; ``K`` (n, 3, 3) [N/m];
``f_ext`` (n, 3) [N]; ``goal`` (3,) [m]; ``q_start`` (7,) [rad]. The manifest holds the
scenario (``params.scenario``) and the summary of :func:`vilcli.sim.runner.summarize`.

The payload's members are stored, not deflated: a 22 s run is about 11 MB of float64,
which deflate shrinks by a third only, at the cost of most of a ``vil simulate``'s time
outside the loop (and of every read). Readers take either (a zip member says how it is
stored), so runs written deflated by earlier versions read the same.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

from vilcli.artifacts.store import ArraySpec, Target, read_artifact, write_artifact
from vilcli.sim.runner import SimResult
from vilcli.sim.scenario import Scenario

RUN_SPECS: dict[str, ArraySpec] = {
    "t": ArraySpec("f", ("n",)),
    "x": ArraySpec("f", ("n", 3)),
    "x_ref": ArraySpec("f", ("n", 3)),
    "xdot": ArraySpec("f", ("n", 3)),
    "xdot_ref": ArraySpec("f", ("n", 3)),
    "xddot": ArraySpec("f", ("n", 3)),
    "quat": ArraySpec("f", ("n", 4)),
    "omega": ArraySpec("f", ("n", 3)),
    "q": ArraySpec("f", ("n", 7)),
    "qdot": ArraySpec("f", ("n", 7)),
    "tau": ArraySpec("f", ("n", 7)),
    "tau_cmd": ArraySpec("f", ("n", 7)),
    "K": ArraySpec("f", ("n", 3, 3)),
    "f_ext": ArraySpec("f", ("n", 3)),
    "goal": ArraySpec("f", (3,)),
    "q_start": ArraySpec("f", (7,)),
}


def write_run(
    out: Target,
    result: SimResult,
    *,
    params: Mapping[str, Any],
    inputs: Sequence[str | os.PathLike[str]],
) -> None:
    """Write a run (every array of :class:`SimResult`, its summary) as a ``vil.run``
    (``out``: the manifest path, or the transaction that also holds its log and video)."""
    write_artifact(
        out,
        "vil.run",
        result.arrays(),
        params=params,
        summary=result.summary,
        inputs=inputs,
        compress=False,
    )


def read_run(path: str | os.PathLike[str]) -> tuple[SimResult, dict[str, Any]]:
    """Read a ``vil.run`` artifact back into a :class:`vilcli.sim.runner.SimResult`."""
    art = read_artifact(path, "vil.run", RUN_SPECS)
    scenario = Scenario.from_dict(art.params["scenario"], path)
    a = art.arrays
    result = SimResult(
        **{name: a[name] for name in SimResult.ARRAY_NAMES},  # type: ignore[arg-type]
        status=str(art.summary["status"]),
        summary=art.summary,
        scenario=scenario,
    )
    return result, art.manifest
