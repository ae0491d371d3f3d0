"""The vil.run artifact: its payload is stored (not deflated), and a deflated one (as
earlier versions wrote) reads back the same."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from vilcli.artifacts.run import read_run, write_run
from vilcli.artifacts.store import write_artifact
from vilcli.sim.runner import SimResult, simulate
from vilcli.sim.scenario import Scenario
from vilcli.sim.standins import PAPER_GOAL, PAPER_START, linear_ds


@pytest.fixture(scope="module")
def result() -> SimResult:
    scenario = Scenario(
        start=PAPER_START,
        duration=0.05,
        stiffness_mode="constant",
        constant_stiffness=((300.0, 0.0, 0.0), (0.0, 300.0, 0.0), (0.0, 0.0, 300.0)),
        name="run-artifact-test",
    )
    goal = np.array(PAPER_GOAL)
    return simulate(linear_ds(goal), None, scenario, goal=goal)


def test_the_payload_is_stored_and_reads_back(result: SimResult, tmp_path: Path) -> None:
    out = tmp_path / "run.yaml"
    write_run(out, result, params={"scenario": result.scenario.to_dict()}, inputs=[])
    with zipfile.ZipFile(out.with_suffix(".npz")) as zf:
        infos = zf.infolist()
    assert len(infos) == len(SimResult.ARRAY_NAMES)
    assert {i.compress_type for i in infos} == {zipfile.ZIP_STORED}
    back, _ = read_run(out)
    for name in SimResult.ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name))
    assert back.summary == result.summary


def test_a_deflated_payload_reads_back_the_same(result: SimResult, tmp_path: Path) -> None:
    stored, deflated = tmp_path / "stored.yaml", tmp_path / "deflated.yaml"
    params = {"scenario": result.scenario.to_dict()}
    write_run(stored, result, params=params, inputs=[])
    write_artifact(
        deflated, "vil.run", result.arrays(), params=params, summary=result.summary, inputs=[]
    )
    with zipfile.ZipFile(deflated.with_suffix(".npz")) as zf:
        assert {i.compress_type for i in zf.infolist()} == {zipfile.ZIP_DEFLATED}
    a, _ = read_run(stored)
    b, _ = read_run(deflated)
    for name in SimResult.ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.summary == b.summary and a.status == b.status


def test_same_run_same_bytes(result: SimResult, tmp_path: Path) -> None:
    params = {"scenario": result.scenario.to_dict()}
    for name in ("a.yaml", "b.yaml"):
        write_run(tmp_path / name, result, params=params, inputs=[])
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
