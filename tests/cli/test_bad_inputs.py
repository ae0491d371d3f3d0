"""Hostile input over every subcommand (issue 11): a table of bad options, files and
outputs per subcommand.

Every case first writes a good output of the subcommand (the "old output"), then runs the
bad command on the same ``-o`` and asserts: one ``error:`` line naming the option or file
at fault, the exit code (1 bad input, 2 bad option value or output, never 70), no
traceback, no warning lines (numpy's RuntimeWarnings included), and the folder exactly as
before: old outputs byte-identical, no new file, no temporary or lock file, no new folder.

The classes of the issue: 1 internal errors where a message belongs, 2 output problems,
3 multi-file outputs, 4 races, 5 paths that escape, 6 unverified bytes, 7 resource bombs,
8 accepted nonsense, 9 YAML 1.1 numbers, 10 messages that blame the wrong file. Faults on
the file system are real: a read-only and a full tmpfs (mounted when running as root,
skipped with the reason otherwise), ``kill -9`` of real ``vil fit`` and ``vil simulate``
processes (under a real ``make`` for the freshness of its targets), two real concurrent
writers.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from tests.support.data import (
    REPO,
    arc,
    demos_2d,
    demos_3d,
    error_line,
    ok,
    vil,
    write_csv,
    write_demos,
)
from vilcli.artifacts.model import read_model
from vilcli.artifacts.store import (
    dump_yaml,
    load_npz,
    manifest_hash,
    npz_bytes,
    parse_yaml,
    read_manifest_verified,
)
from vilcli.data.demoset import DemoSet

# =========================================================================== helpers
SCENARIO: dict[str, Any] = {
    "schema": "vil.scenario",
    "version": 2,
    "start": [-0.56, -0.42, 0.22],
    "duration": 0.2,
    "stiffness": {"mode": "constant", "diagonal": [300.0, 300.0, 300.0]},
    "disturbances": [{"start": 0.1, "duration": 0.005, "force": [20.0, 0.0, 0.0]}],
}

ALIAS_BOMB = "schema: vil.pipeline\nversion: 1\na0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n" for i in range(1, 9)
)


def _yaml(path: Path, doc: dict[str, Any] | str) -> Path:
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return path


def _copy_artifact(src: Path, dst: Path) -> Path:
    """A copy of an artifact under another name (its manifest names the new payload)."""
    shutil.copyfile(src.with_suffix(".npz"), dst.with_suffix(".npz"))
    doc = parse_yaml(src.read_text())
    doc["payload"]["file"] = dst.with_suffix(".npz").name
    doc["manifest_sha256"] = manifest_hash(doc)
    dst.write_text(dump_yaml(doc))
    return dst


def _resign(manifest: Path, change: Callable[[dict[str, np.ndarray]], None]) -> Path:
    """Change the payload arrays of an artifact and sign it again (payload and manifest
    hashes), as a hostile user who knows the format would."""
    doc = parse_yaml(manifest.read_text())
    payload = manifest.with_suffix(".npz")
    with payload.open("rb") as fh:
        arrays = load_npz(fh, payload)
    change(arrays)
    data = npz_bytes(arrays)
    payload.write_bytes(data)
    doc["payload"]["sha256"] = hashlib.sha256(data).hexdigest()
    doc["manifest_sha256"] = manifest_hash(doc)
    manifest.write_text(dump_yaml(doc))
    return manifest


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every file (bytes) and folder (None) under ``folder``, dotfiles included."""
    return {
        p.relative_to(folder).as_posix(): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


def _dotfiles(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*"))


def _three_samples(path: Path) -> Path:
    """Three samples whose velocities point anywhere. Fitted with ``{pipe_no_stop}`` (no
    rounding test, no gradient test: ``tol = gtol = 0``), the Newton method cannot stop by
    converging, and once its iterate is at rounding level its quadratic model no longer
    predicts the objective, so the trust region collapses. That outcome is structural:
    it held in 360 of 360 fits (both objectives, draws 0-5, each also with its positions
    perturbed by 1e-12 five times, under this CPU's kernel and OPENBLAS_CORETYPE Haswell,
    Nehalem, Prescott and Sandybridge; checked). With the default tolerances such a fit
    converges or not depending on rounding, so no test relies on that."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal((3, 2))
    x[-1] = 0.0
    v = rng.standard_normal((3, 2))
    v[-1] = 0.0
    return write_demos(path, DemoSet.from_demos([0.1 * np.arange(3)], [x], xdots=[v]))


def _in_millimetres(model_path: Path, out: Path) -> Path:
    """The same model recorded in mm (as `vil ingest --units mm` records it)."""
    import dataclasses

    from vilcli.artifacts.model import read_model, write_model

    model, art = read_model(model_path)
    summary = {k: v for k, v in art.summary.items() if k not in ("family", "units", "frame")}
    write_model(out, dataclasses.replace(model, units="mm"), params={}, summary=summary)
    return out


def _rosbag_escaping(folder: Path) -> Path:
    from tests.support.mcap_writers import write_pose_stamped_rosbag2

    t = np.linspace(0.0, 1.0, 30)
    x = np.column_stack([t, t**2, 0.1 + 0 * t])
    bag = write_pose_stamped_rosbag2(folder / "bag", t, x, None, n_files=1)
    shutil.copyfile(bag / "bag_0.mcap", folder / "outside.mcap")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["relative_file_paths"] = ["../outside.mcap"]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return bag


# =========================================================================== the world
#: The good command of each subcommand: it writes the old outputs into its work folder.
GOOD: dict[str, list[str]] = {
    "ingest": ["ingest", "{csv}", "-o", "{out}"],
    "preprocess": ["preprocess", "{raw}", "-o", "{out}"],
    "fit": ["fit", "{train}", "-k", "2", "-o", "{out}", "--plots", "{plots}"],
    "rollout": ["rollout", "{model}", "--demos", "{train}", "-o", "{out}"],
    "evaluate": ["evaluate", "{model}", "{train}", "-o", "{out}"],
    "stiffness": ["stiffness", "{model}", "--demos", "{train}", "--grid", "20", "-o", "{out}",
                  "--plots", "{plots}"],
    "simulate": ["simulate", "{sim_model}", "--scenario", "{scn}", "-o", "{out}", "--mcap",
                 "{mcap}", "--plots", "{plots}"],
    "compare": ["compare", "{run}", "--plots", "{plots}"],
    "export": ["export", "{model}", "--format", "json", "-o", "{json}"],
    "sweep": ["sweep", "{spec}", "-o", "{out}", "--workers", "0", "--plots", "{plots}"],
    "report": [],  # the old report is written by hand (a real one needs both experiments)
    "bench": [],
}  # fmt: skip


def _names(world: dict[str, Path], work: Path) -> dict[str, str]:
    return {
        **{k: str(v) for k, v in world.items()},
        "work": str(work),
        "out": str(work / "out.yaml"),
        "plots": str(work / "plots"),
        "mcap": str(work / "out.mcap"),
        "json": str(work / "out.json"),
        "md": str(work / "REPORT.md"),
    }


def _fill(args: list[str], names: dict[str, str]) -> list[str]:
    return [a.format(**names) for a in args]


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Inputs (good and hostile) and the old outputs of every subcommand."""
    from vilcli.bench.sweep import write_demo_model

    d = tmp_path_factory.mktemp("bad-inputs")
    w: dict[str, Path] = {
        "csv": write_csv(d / "a.csv", "t,x,y", arc(40)),
        "csv2": write_csv(d / "b.csv", "t,x,y", arc(40, phase=0.05)),
        "train": write_demos(d / "train.yaml", demos_2d()),
        "train3": write_demos(d / "train3.yaml", demos_3d()),
        "three": _three_samples(d / "three.yaml"),
    }
    (d / "commas.csv").write_text(",,,\n,,,\n , ,\n")
    w["commas"] = d / "commas.csv"
    ok(vil("ingest", w["csv"], w["csv2"], "-o", d / "raw.yaml"))
    w["raw"] = d / "raw.yaml"
    w["raw_yml"] = d / "raw.yml"  # (never written: raw.yaml owns raw.npz)
    ok(vil("fit", w["train"], "-k", "2", "-o", d / "model.yaml"))
    w["model"] = d / "model.yaml"
    (d / "sim").mkdir()
    w["sim_model"], w["sim_stiffness"] = write_demo_model(d / "sim")
    w["scn"] = _yaml(d / "scn.yaml", SCENARIO)
    w["mm_model"] = _in_millimetres(w["sim_model"], d / "mm-model.yaml")
    ok(vil("simulate", w["sim_model"], "--scenario", w["scn"], "-o", d / "run.yaml"))
    w["run"] = d / "run.yaml"
    _hostile_files(d, w)
    _old_outputs(d, w)
    return w


def _hostile_files(d: Path, w: dict[str, Path]) -> None:
    def half(a: dict[str, np.ndarray]) -> None:
        a["x"] = a["x"].astype(np.float16)

    def nan_x(a: dict[str, np.ndarray]) -> None:
        a["x"][5, 0] = np.nan

    w["f16"] = _resign(_copy_artifact(w["train"], d / "f16.yaml"), half)
    w["nanrun"] = _resign(_copy_artifact(w["run"], d / "nanrun.yaml"), nan_x)
    trunc = _copy_artifact(w["run"], d / "truncrun.yaml").with_suffix(".npz")
    trunc.write_bytes(trunc.read_bytes()[:-1000])
    w["truncrun"] = d / "truncrun.yaml"
    edited = _copy_artifact(w["sim_stiffness"], d / "edited.yaml")
    edited.write_text(edited.read_text().replace("s_max: 300.0", "s_max: 1000000000.0"))
    assert "s_max: 1000000000.0" in edited.read_text()
    w["edited"] = edited
    w["bomb"] = _yaml(d / "bomb.yaml", ALIAS_BOMB)
    w["scn_bomb"] = _yaml(d / "scn-bomb.yaml", ALIAS_BOMB.replace("vil.pipeline", "vil.scenario"))
    w["no_start"] = _yaml(d / "no-start.yaml", {k: v for k, v in SCENARIO.items() if k != "start"})
    diag = {"mode": "constant", "diagonal": [-300.0, -300.0, -300.0]}
    w["neg_k"] = _yaml(d / "neg-k.yaml", {**SCENARIO, "stiffness": diag})
    big = {"mode": "constant", "diagonal": [1e9, 1e9, 1e9]}
    w["big_k"] = _yaml(d / "big-k.yaml", {**SCENARIO, "stiffness": big})
    skew = {"mode": "constant", "matrix": [[300, 100, 0], [0, 300, 0], [0, 0, 300]]}
    w["skew_k"] = _yaml(d / "skew-k.yaml", {**SCENARIO, "stiffness": skew})
    for name, section in (
        ("pipe_gap", "ingest:\n  split_gap: .nan\n"),
        ("pipe_samples", "preprocess:\n  samples: 1.5\n"),
        ("pipe_seed", "fit:\n  seed: 5000000000\n"),
        ("pipe_no_stop", "fit:\n  tol: 0\n  gtol: 0\n"),
    ):
        w[name] = _yaml(d / f"{name}.yaml", f"schema: vil.pipeline\nversion: 1\n{section}")
    w["bag"] = _rosbag_escaping(d)
    w["spec"] = _yaml(
        d / "spec.yaml",
        {
            "schema": "vil.sweep-spec",
            "version": 1,
            "name": "t",
            "model": str(w["sim_model"]),
            "stiffness": str(w["sim_stiffness"]),
            "scenario": {**SCENARIO, "duration": 0.15},
            "axes": {"impulse.magnitude": [5.0, 10.0]},
        },
    )
    w["spec_bomb"] = _yaml(d / "spec-bomb.yaml", ALIAS_BOMB.replace("pipeline", "sweep-spec"))


def _old_outputs(d: Path, w: dict[str, Path]) -> None:
    """``old/CMD/``: the outputs of each subcommand's good command."""
    for cmd, args in GOOD.items():
        work = d / "old" / cmd
        work.mkdir(parents=True)
        if args:
            ok(vil(*_fill(args, _names(w, work))))
        if cmd == "report":
            (work / "REPORT.md").write_text("# an old report\n")
            (work / "REPORT.html").write_text("<p>an old report</p>\n")
        w[f"old_{cmd}"] = work


def _work(world: dict[str, Path], cmd: str, tmp_path: Path) -> Path:
    work = tmp_path / "work"
    shutil.copytree(world[f"old_{cmd}"], work)
    return work


# =========================================================================== the table
@dataclass(frozen=True)
class Case:
    """One bad command: its class in the issue, arguments (``{name}`` placeholders), exit
    code, the option or file the error must name (None: none), and part of the message."""

    cls: int
    name: str
    args: tuple[str, ...]
    code: int
    where: str | None
    message: str
    setup: Callable[[Path, dict[str, Path]], Any] | None = None

    @property
    def cmd(self) -> str:
        return self.args[0]

    @property
    def id(self) -> str:
        return f"{self.cmd}-c{self.cls}-{self.name}"


def _folder_at(name: str) -> Callable[[Path, dict[str, Path]], Any]:
    return lambda work, world: (work / name).mkdir(parents=True)


def _file_at(name: str) -> Callable[[Path, dict[str, Path]], Any]:
    return lambda work, world: (work / name).write_bytes(b"not yours")


def _model_copy(work: Path, world: dict[str, Path]) -> None:
    _copy_artifact(world["model"], work / "m.yaml")


C = Case
CASES = [
    # ---------------------------------------------------------------- ingest
    C(1, "only-commas", ("ingest", "{commas}", "-o", "{out}"), 1, "{commas}",
      "holds no header and no data"),
    C(1, "no-sources", ("ingest", "-o", "{out}"), 2, "SOURCES", "no sources given"),
    C(2, "not-yaml", ("ingest", "{csv}", "-o", "{work}/out.txt"), 2, "{work}/out.txt",
      "output manifest must end in .yaml or .yml"),
    C(2, "output-is-input", ("ingest", "{work}/out.yaml", "-o", "{out}"), 2, "{out}",
      "output would overwrite an input"),
    C(2, "yml-beside-yaml", ("ingest", "{csv}", "-o", "{raw_yml}"), 2, "{raw_yml}",
      "raw.yaml beside it owns the same payload raw.npz; choose another name or remove it"),
    C(8, "time-unit", ("ingest", "{csv}", "--time-unit", "h", "-o", "{out}"), 2,
      "--time-unit", "time_unit must be one of auto, s, ms, us, ns, not 'h'"),
    C(8, "split-gap-0", ("ingest", "{csv}", "--split-gap", "0", "-o", "{out}"), 2,
      "--split-gap", "split_gap must be a number > 0 s, not 0.0"),
    C(8, "split-gap-nan", ("ingest", "{csv}", "--split-gap", "nan", "-o", "{out}"), 2,
      "--split-gap", "split_gap must be a finite number, not nan"),
    C(8, "one-column", ("ingest", "{csv}", "--columns", "t", "-o", "{out}"), 2, "--columns",
      "columns must name a time column and at least one position column"),
    C(8, "column-twice", ("ingest", "{csv}", "--columns", "t,x,x", "-o", "{out}"), 2,
      "--columns", "columns names 'x' twice"),
    C(8, "units-empty", ("ingest", "{csv}", "--units", "", "-o", "{out}"), 2, "--units",
      "units must be a short unit name"),
    C(8, "nan-in-the-pipeline", ("ingest", "{csv}", "-c", "{pipe_gap}", "-o", "{out}"), 1,
      "{pipe_gap}", "split_gap must be a finite number, not nan"),
    C(5, "rosbag2-path-escapes", ("ingest", "{bag}", "-o", "{out}"), 1, "{bag}/metadata.yaml",
      "leaves the folder ('..')"),
    C(7, "alias-bomb-pipeline", ("ingest", "-c", "{bomb}", "-o", "{out}"), 1, "{bomb}",
      "expands to more than 100000 nodes"),
    # ---------------------------------------------------------------- preprocess
    C(1, "dt-1e-12", ("preprocess", "{raw}", "--dt", "1e-12", "-o", "{out}"), 2, "--dt",
      "would resample demonstration"),
    C(1, "samples-1e8", ("preprocess", "{raw}", "--samples", "100000000", "-o", "{out}"), 2,
      "--samples", "samples must be an integer in [2, 1000000], not 100000000"),
    C(8, "samples-1", ("preprocess", "{raw}", "--samples", "1", "-o", "{out}"), 2,
      "--samples", "samples must be an integer in [2, 1000000], not 1"),
    C(8, "dt-and-samples", ("preprocess", "{raw}", "--dt", "0.1", "--samples", "9", "-o",
                            "{out}"), 2, "--dt, --samples", "give either dt or samples"),
    C(8, "savgol-window-longer-than-data",
      ("preprocess", "{raw}", "--differentiate", "savgol", "--diff-window", "41", "-o",
       "{out}"), 2, "--diff-window", "diff_window 41 is longer than demonstration"),
    C(8, "savgol-order-above-window",
      ("preprocess", "{raw}", "--differentiate", "savgol", "--diff-window", "5",
       "--smooth-order", "7", "-o", "{out}"), 2, "--smooth-order",
      "smooth_order 7 must be below diff_window 5"),
    C(8, "smoothing-window-even", ("preprocess", "{raw}", "--smooth-window", "4", "-o",
                                   "{out}"), 2, "--smooth-window", "must be an odd number"),
    C(8, "max-end-spread-nan", ("preprocess", "{raw}", "--max-end-spread", "nan", "-o",
                                "{out}"), 2, "--max-end-spread", "must be a finite number"),
    C(8, "trim-speed-negative", ("preprocess", "{raw}", "--trim-speed", "-1", "-o", "{out}"),
      2, "--trim-speed", "trim_speed must be a number >= 0, not -1.0"),
    C(8, "differentiate-unknown", ("preprocess", "{raw}", "--differentiate", "magic", "-o",
                                   "{out}"), 2, "--differentiate", "differentiate must be one of"),
    C(8, "float16-payload", ("preprocess", "{f16}", "-o", "{out}"), 1, "{f16}",
      "payload array 'x' has dtype float16, too coarse"),
    C(8, "bad-value-in-the-pipeline", ("preprocess", "{raw}", "-c", "{pipe_samples}", "-o",
                                       "{out}"), 1, "{pipe_samples}", "samples"),
    # ---------------------------------------------------------------- fit
    C(1, "seed-negative", ("fit", "{train}", "--seed", "-1", "-o", "{out}"), 2, "--seed",
      "seed must be an integer in [0, 4294967295], not -1"),
    C(8, "reg-covar-1e300", ("fit", "{train}", "--reg-covar", "1e300", "-o", "{out}"), 2,
      "--reg-covar", "reg_covar must be a number in [1e-12, 0.1], not 1e+300"),
    C(8, "stability-margin-1e9", ("fit", "{train}", "-k", "1", "--stability-margin", "1e9",
                                  "-o", "{out}"), 2, "--stability-margin",
      "times the data's rate"),
    C(8, "optimiser-failed", ("fit", "{three}", "-k", "1", "-c", "{pipe_no_stop}", "-o",
                              "{out}"), 1, "{three}",
      "iterations (trust region collapsed); nothing was written"),
    C(8, "components-65", ("fit", "{train}", "-k", "65", "-o", "{out}"), 2, "--components",
      "components must be an integer in [1, 64]"),
    C(8, "max-components-1000", ("fit", "{train}", "--max-components", "1000", "-o",
                                 "{out}"), 2, "--max-components", "max_components must be"),
    C(8, "tol-nan", ("fit", "{train}", "--tol", "nan", "-o", "{out}"), 2, "--tol",
      "tol must be a finite number, not nan"),
    C(8, "max-iter-huge", ("fit", "{train}", "--max-iter", "10000000", "-o", "{out}"), 2,
      "--max-iter", "max_iter must be an integer in [1, 100000]"),
    C(8, "seed-in-the-pipeline", ("fit", "{train}", "-c", "{pipe_seed}", "-o", "{out}"), 1,
      "{pipe_seed}", "seed must be an integer in [0, 4294967295], not 5000000000"),
    C(7, "alias-bomb-pipeline", ("fit", "{train}", "-c", "{bomb}", "-o", "{out}"), 1,
      "{bomb}", "expands to more than 100000 nodes"),
    C(10, "scenario-as-pipeline", ("fit", "{train}", "-c", "{scn}", "-o", "{out}"), 1,
      "{scn}", "is a 'vil.scenario' file, expected vil.pipeline"),
    C(2, "plots-is-a-file", ("fit", "{train}", "-o", "{out}", "--plots", "{csv}"), 2,
      "{csv}", "the figures folder is a file"),
    C(10, "bad-input-leaves-no-new-plots-folder",
      ("fit", "{raw}", "-o", "{out}", "--plots", "{work}/new-plots"), 1, "{raw}",
      "no velocities"),
    C(2, "npz-is-a-folder", ("fit", "{train}", "-o", "{work}/new.yaml"), 2,
      "{work}/new.npz", "output path is a folder", _folder_at("new.npz")),
    # ---------------------------------------------------------------- rollout
    C(10, "start-1e308", ("rollout", "{model}", "--start", "1e308,1e308", "-o", "{out}"), 2,
      "--start 1e308,1e308", "the model's velocity is not finite there"),
    C(8, "start-wrong-dimension", ("rollout", "{model}", "--start", "1,2,3", "-o", "{out}"),
      2, "--start 1,2,3", "must be 2 numbers (the model is 2-D), not 3"),
    C(8, "euler-diverges", ("rollout", "{model}", "--start", "-10,1", "--dt", "50",
                            "--max-time", "5000", "-o", "{out}"), 2, "--dt",
      "moved away from the target"),
    C(7, "steps-1e9", ("rollout", "{model}", "--start", "-10,1", "--max-time", "1e7", "-o",
                       "{out}"), 2, "--max-time", "steps is more than the limit"),
    C(7, "states-over-budget", ("rollout", "{model}", "--demos", "{train}", "--max-time",
                                "90000", "-o", "{out}"), 2, "--max-time", "could hold"),
    C(8, "integrator-unknown", ("rollout", "{model}", "--start", "-10,1", "--integrator",
                                "rk5", "-o", "{out}"), 2, "--integrator", "integrator must be"),
    C(8, "no-start", ("rollout", "{model}", "-o", "{out}"), 2, None,
      "give --start points or --demos"),
    C(10, "demos-of-another-dimension", ("rollout", "{model}", "--demos", "{train3}", "-o",
                                         "{out}"), 1, "{train3}",
      "demonstrations are 3-D, the model is 2-D"),
    # ---------------------------------------------------------------- evaluate
    C(1, "demos-index-2-0", ("evaluate", "{model}", "{train}", "--demos-index", "2-0", "-o",
                             "{out}"), 2, "--demos-index", "the range '2-0' is empty"),
    C(7, "demos-index-huge", ("evaluate", "{model}", "{train}", "--demos-index",
                              "0-999999999", "-o", "{out}"), 2, "--demos-index",
      "larger than the limit"),
    C(8, "demos-index-out-of-range", ("evaluate", "{model}", "{train}", "--demos-index", "7",
                                      "-o", "{out}"), 1, "{train}",
      "demonstration 7 is out of range 0..2"),
    C(10, "model-2d-demos-3d", ("evaluate", "{model}", "{train3}", "-o", "{out}"), 1,
      "{train3}", "demonstrations are 3-D, the model is 2-D"),
    C(8, "dt-0", ("evaluate", "{model}", "{train}", "--dt", "0", "-o", "{out}"), 2, "--dt",
      "dt must be a number > 0 s"),
    C(8, "dt-longer-than-horizon", ("evaluate", "{model}", "{train}", "--dt", "100", "-o",
                                    "{out}"), 2, "--dt", "is longer than max_time"),
    # ---------------------------------------------------------------- stiffness
    C(8, "s-min-negative", ("stiffness", "{model}", "--demos", "{train}", "--s-min", "-1",
                            "-o", "{out}"), 2, "--s-min", "s_min must be a number in [0, 50000]"),
    C(8, "s-max-1e9", ("stiffness", "{model}", "--demos", "{train}", "--s-max", "1e9", "-o",
                       "{out}"), 2, "--s-max", "s_max must be a number in (0, 50000] N/m"),
    C(8, "s-min-above-s-max", ("stiffness", "{model}", "--demos", "{train}", "--s-min",
                               "400", "-o", "{out}"), 2, "--s-min", "must be smaller than"),
    C(7, "grid-5000", ("stiffness", "{model}", "--demos", "{train}", "--grid", "5000", "-o",
                       "{out}"), 2, "--grid", "grid must be an integer in [2, 500]"),
    C(8, "k0-negative", ("stiffness", "{model}", "--demos", "{train}", "--k0", "-1", "-o",
                         "{out}"), 2, "--k0", "k0 must be a number > 0 N/m"),
    C(8, "center-unknown", ("stiffness", "{model}", "--demos", "{train}", "--center", "x",
                            "-o", "{out}"), 2, "--center", "center must be 'paper' or"),
    C(8, "euler-diverges", ("stiffness", "{model}", "--demos", "{train}", "--dt", "50",
                            "--max-time", "5000", "-o", "{out}", "--plots", "{plots}"), 2,
      "--dt", "the rollout from demonstration 0 of"),
    C(10, "demos-3d-with-plots", ("stiffness", "{model}", "--demos", "{train3}", "-o", "{out}",
                                  "--plots", "{plots}"), 1, "{train3}", "3-D but the model"),
    # ---------------------------------------------------------------- simulate
    C(8, "negative-stiffness", ("simulate", "{sim_model}", "--scenario", "{neg_k}", "-o",
                                "{out}", "--mcap", "{mcap}"), 1, "{neg_k}",
      "stiffness: must be positive definite"),
    C(8, "stiffness-1e9", ("simulate", "{sim_model}", "--scenario", "{big_k}", "-o", "{out}",
                           "--mcap", "{mcap}"), 1, "{big_k}", "is above the limit 50000 N/m"),
    C(8, "stiffness-not-symmetric", ("simulate", "{sim_model}", "--scenario", "{skew_k}",
                                     "-o", "{out}"), 1, "{skew_k}", "must be symmetric"),
    C(8, "model-in-mm", ("simulate", "{mm_model}", "--scenario", "{scn}", "-o", "{out}"), 1,
      "{mm_model}", "needs a 3-D model in metres; this one is in 'mm'"),
    C(10, "model-as-scenario", ("simulate", "{sim_model}", "--scenario", "{sim_model}", "-o",
                                "{out}"), 1, "{sim_model}",
      "is a 'vil.model' file, expected vil.scenario"),
    C(8, "scenario-without-start", ("simulate", "{sim_model}", "--scenario", "{no_start}",
                                    "-o", "{out}"), 1, "{no_start}",
      "(top level): needs 'start' or 'q_start'"),
    C(7, "alias-bomb-scenario", ("simulate", "{sim_model}", "--scenario", "{scn_bomb}", "-o",
                                 "{out}", "--mcap", "{mcap}"), 1, "{scn_bomb}",
      "expands to more than 100000 nodes"),
    C(6, "edited-stiffness-manifest", ("simulate", "{sim_model}", "--stiffness", "{edited}",
                                       "--scenario", "{scn}", "-o", "{out}", "--mcap",
                                       "{mcap}"), 1, "{edited}",
      "manifest was changed after it was written"),
    C(8, "duration-0", ("simulate", "{sim_model}", "--scenario", "{scn}", "--duration", "0",
                        "-o", "{out}", "--mcap", "{mcap}"), 2, "--duration", "must be > 0 s"),
    C(7, "duration-1e9", ("simulate", "{sim_model}", "--scenario", "{scn}", "--duration",
                          "1e9", "-o", "{out}"), 2, "--duration", "more than 10 million steps"),
    C(3, "mcap-is-a-folder", ("simulate", "{sim_model}", "--scenario", "{scn}", "-o", "{out}",
                              "--mcap", "{work}/dir.mcap"), 2, "{work}/dir.mcap",
      "output path is a folder", _folder_at("dir.mcap")),
    C(3, "video-is-a-file", ("simulate", "{sim_model}", "--scenario", "{scn}", "-o", "{out}",
                             "--mcap", "{mcap}", "--video", "{work}/frames"), 2,
      "{work}/frames", "output path is a file (a folder is written here)", _file_at("frames")),
    C(8, "video-format-unknown", ("simulate", "{sim_model}", "--scenario", "{scn}", "-o",
                                  "{out}", "--video", "{work}/v.avi"), 2, "--video",
      "format '.avi' not supported (use .mp4, .gif or a folder)"),
    C(2, "npz-is-a-folder", ("simulate", "{sim_model}", "--scenario", "{scn}", "-o",
                             "{work}/new.yaml"), 2, "{work}/new.npz", "output path is a folder",
      _folder_at("new.npz")),
    C(8, "start-time-year-9999", ("simulate", "{sim_model}", "--scenario", "{scn}", "-o",
                                  "{out}", "--start-time", "9999-01-01T00:00:00Z"), 2,
      "--start-time", "after"),
    C(8, "video-size-tiny", ("simulate", "{sim_model}", "--scenario", "{scn}", "-o", "{out}",
                             "--video-size", "8x8"), 2, "--video-size", "16..4096"),
    # ---------------------------------------------------------------- compare
    C(1, "nan-in-an-ok-run", ("compare", "{nanrun}", "--plots", "{plots}"), 1, "{nanrun}",
      "run has a non-finite x at step 5 although its status is ok"),
    C(5, "prefix-escapes", ("compare", "{run}", "--plots", "{plots}", "--prefix",
                            "../../../escape"), 2, "--prefix", "must be a plain name part"),
    C(5, "prefix-hidden", ("compare", "{run}", "--plots", "{plots}", "--prefix", ".x"), 2,
      "--prefix", "must not contain '..' or start with '.'"),
    C(6, "truncated-run-payload", ("compare", "{truncrun}", "--plots", "{plots}"), 1,
      "{truncrun}", "does not match the manifest's sha256"),
    C(2, "plots-is-a-file", ("compare", "{run}", "--plots", "{csv}"), 2, "{csv}",
      "the figures folder is a file"),
    # ---------------------------------------------------------------- report
    C(2, "not-markdown", ("report", "--constraints", "{work}", "--point-to-point", "{work}",
                          "-o", "{work}/REPORT.txt"), 2, "{work}/REPORT.txt",
      "the report must end in .md"),
    C(2, "output-folder-missing", ("report", "-o", "{work}/nope/REPORT.md"), 2,
      "{work}/nope/REPORT.md", "output folder"),
    C(1, "experiment-missing", ("report", "--constraints", "{work}/nope", "--point-to-point",
                                "{work}", "-o", "{md}"), 1, "{work}/nope",
      "experiment folder not found"),
    C(2, "html-is-a-folder", ("report", "--constraints", "{work}/nope", "-o",
                              "{work}/new.md"), 2, "{work}/new.html", "output path is a folder",
      _folder_at("new.html")),
    # ---------------------------------------------------------------- export
    C(2, "output-is-the-model", ("export", "{work}/m.yaml", "--format", "json", "-o",
                                 "{work}/m.npz"), 2, "{work}/m.npz",
      "output would overwrite an input", _model_copy),
    C(2, "output-is-a-folder", ("export", "{model}", "--format", "c", "-o", "{work}/h"), 2,
      "{work}/h", "output path is a folder", _folder_at("h")),
    C(2, "output-folder-missing", ("export", "{model}", "--format", "c", "-o",
                                   "{work}/nope/m.h"), 2, "{work}/nope/m.h", "does not exist"),
    C(8, "format-unknown", ("export", "{model}", "--format", "cpp", "-o", "{json}"), 2, None,
      "'cpp' is not one of"),
    # ---------------------------------------------------------------- sweep
    C(8, "workers-negative", ("sweep", "{spec}", "-o", "{out}", "--workers", "-1"), 2,
      "--workers", "must be 0..256 worker processes"),
    C(8, "workers-and-scheduler", ("sweep", "{spec}", "-o", "{out}", "--workers", "1",
                                   "--scheduler", "tcp://x:1"), 2, "--workers, --scheduler",
      "give one of them"),
    C(7, "alias-bomb-spec", ("sweep", "{spec_bomb}", "-o", "{out}", "--workers", "0"), 1,
      "{spec_bomb}", "expands to more than 100000 nodes"),
    C(8, "figure-unknown", ("sweep", "{spec}", "-o", "{out}", "--workers", "0", "--plots",
                            "{plots}", "--figures", "no_such_figure"), 2, "--figures",
      "unknown sweep figure 'no_such_figure'"),
    # ---------------------------------------------------------------- bench
    C(8, "unknown-benchmark", ("bench", "nope"), 2, None, "unknown benchmark 'nope'"),
]  # fmt: skip


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_refused_cleanly(case: Case, world: dict[str, Path], tmp_path: Path) -> None:
    work = _work(world, case.cmd, tmp_path)
    if case.setup is not None:
        case.setup(work, world)
    before = _snapshot(work)
    names = _names(world, work)
    r = vil(*_fill(list(case.args), names))
    where = None if case.where is None else case.where.format(**names)
    msg = error_line(r, where)  # one line, last, no traceback, not exit 70
    assert r.code == case.code, r.err
    assert case.message in msg, msg
    assert "Warning" not in r.err and "warning:" not in r.err, r.err
    assert len(r.err.strip().splitlines()[-1]) < 800
    assert _snapshot(work) == before  # old outputs intact; no temp, lock or new file


# =========================================================================== 3: figure sets
def test_a_figure_that_cannot_be_written_leaves_the_old_artifact_and_figures(
    world: dict[str, Path], tmp_path: Path
) -> None:
    """One of the six figures of ``vil stiffness`` is in the way (a folder): found after the
    work, before anything is renamed, so neither half of the new figures nor the new
    artifact replaces the old ones."""
    work = _work(world, "stiffness", tmp_path)
    blocker = work / "plots" / "out-fig2b-motion-sigma.png"
    blocker.unlink()
    blocker.mkdir()
    before = _snapshot(work)
    args = _fill(GOOD["stiffness"], _names(world, work))
    r = vil(*args, "--s-max", "250")  # a different artifact
    assert r.code == 2
    assert error_line(r, blocker) == "figure path is a folder"
    assert _snapshot(work) == before


def test_keep_unconverged_writes_the_failed_fit_with_a_warning(
    world: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "m.yaml"
    args = ("-k", "1", "-c", world["pipe_no_stop"], "--keep-unconverged", "-o", out)
    r = ok(vil("fit", world["three"], *args))
    assert f"warning: {out}: the optimiser failed (trust region collapsed)" in r.err
    s = read_manifest_verified(out, "vil.model")["summary"]
    assert s["converged"] is False and s["hit_iteration_limit"] is False


# =========================================================================== 9: YAML 1.2
def test_exponent_floats_in_a_pipeline_and_a_scenario(
    world: dict[str, Path], tmp_path: Path
) -> None:
    pipe = _yaml(
        tmp_path / "p.yaml",
        "schema: vil.pipeline\nversion: 1\nfit:\n  reg_covar: 1e-4\n  tol: 1e-7\n  components: 2\n",
    )
    ok(vil("fit", world["train"], "-c", pipe, "-o", tmp_path / "m.yaml"))
    params = read_manifest_verified(tmp_path / "m.yaml", "vil.model")["params"]
    assert (params["reg_covar"], params["tol"]) == (1e-4, 1e-7)
    text = yaml.safe_dump(SCENARIO, sort_keys=False).replace("duration: 0.2", "duration: 1e-1")
    text = text.replace("- 300.0", "- 3e2")
    assert "1e-1" in text and "3e2" in text
    scn = _yaml(tmp_path / "s.yaml", text)
    ok(vil("simulate", world["sim_model"], "--scenario", scn, "-o", tmp_path / "r.yaml"))
    p = read_manifest_verified(tmp_path / "r.yaml", "vil.run")["params"]["scenario"]
    assert p["duration"] == 0.1 and p["stiffness"]["matrix"][0][0] == 300.0


# =========================================================================== 2: real faults
def _mount_tmpfs(where: Path, options: str) -> None:
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root (CI runs as root)")
    where.mkdir(exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")


@pytest.fixture
def mounts() -> Iterator[list[Path]]:
    mounted: list[Path] = []
    yield mounted
    for m in reversed(mounted):
        subprocess.run(["umount", str(m)], capture_output=True)
        if os.path.ismount(m):
            subprocess.run(["umount", "-l", str(m)], capture_output=True)


@pytest.mark.parametrize("cmd", ["fit", "simulate"])
def test_read_only_output_folder_is_refused_before_any_work(
    cmd: str, world: dict[str, Path], tmp_path: Path, mounts: list[Path]
) -> None:
    work = tmp_path / "ro"
    _mount_tmpfs(work, "size=4m")
    mounts.append(work)
    shutil.copytree(world[f"old_{cmd}"], work, dirs_exist_ok=True)
    subprocess.run(["mount", "-o", "remount,ro", str(work)], check=True)
    before = _snapshot(work)
    t0 = time.monotonic()
    r = vil(*_fill(GOOD[cmd], _names(world, work)))
    msg = error_line(r, work / "out.yaml")
    assert r.code == 2 and "is on a read-only file system" in msg, msg
    assert "fitting" not in r.err and "simulating" not in r.err  # refused before the work
    assert time.monotonic() - t0 < 60
    assert _snapshot(work) == before


def test_full_disk_is_a_clean_error_and_keeps_the_old_outputs(
    world: dict[str, Path], tmp_path: Path, mounts: list[Path]
) -> None:
    work = tmp_path / "full"
    _mount_tmpfs(work, "size=1m")
    mounts.append(work)
    shutil.copytree(world["old_fit"], work, dirs_exist_ok=True)
    with (work / ".filler").open("wb", buffering=0) as fh:  # fill it to the last block
        try:
            while True:
                fh.write(b"\0" * 4096)
        except OSError:
            pass
    before = _snapshot(work)
    r = vil(*_fill(GOOD["fit"], _names(world, work)), "--seed", "1")
    msg = error_line(r, work / "plots" / "out-field.png")  # the first file that did not fit
    assert r.code == 1 and "no space left on the device" in msg, r.err
    assert "nothing was written and the previous output is intact" in msg
    assert _snapshot(work) == before


# =========================================================================== 3: kill -9
def _env(**extra: str) -> dict[str, str]:
    e = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg", **extra)
    for k in ("VIL_TEST_DELAY_AT", "VIL_TEST_DELAY_S"):
        if k not in extra:
            e.pop(k, None)
    return e


def _vil_cmd() -> str:
    return f"{sys.executable} -c 'from vilcli.cli import main; main()'"


def _wait_for(proc: subprocess.Popen[str], marker: str, timeout: float = 120.0) -> None:
    assert proc.stderr is not None
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if marker in line:
            return
    os.killpg(proc.pid, signal.SIGKILL)
    raise AssertionError(f"never reached {marker!r}: {''.join(seen)}")


_MAKEFILE = textwrap.dedent(
    """\
    FIT := model.yaml model.npz plots/model-field.png
    all: $(FIT)
    $(FIT) &: train.yaml
    \t$(VIL) fit train.yaml -k 2 -o model.yaml --plots plots
    """
)


def _make(work: Path, *args: str, **env: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        ["make", "-C", str(work), f"VIL={_vil_cmd()}", *args],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env=_env(**env),
        start_new_session=True,  # its own process group: kill -9 takes make and vil
    )


def _up_to_date(work: Path) -> bool:
    return _make(work, "-q").wait(60) == 0


@pytest.mark.parametrize(
    ("point", "old_survives"),
    [("payload-half", True), ("after-side", False), ("after-payload", False)],
)
def test_kill_9_of_vil_fit_under_make(
    point: str, old_survives: bool, world: dict[str, Path], tmp_path: Path
) -> None:
    """``make`` runs ``vil fit --plots``; ``kill -9`` of make and vil at a moment of the
    write. Then: the old model and figure are intact (before the renames) or the model is
    absent (after them), make sees what it must rebuild, the rerun removes the temporaries
    the killed run left, and make is up to date again."""
    if shutil.which("make") is None:
        pytest.skip("GNU make is not installed")
    work = tmp_path / "w"
    work.mkdir()
    _copy_artifact(world["train"], work / "train.yaml")
    (work / "Makefile").write_text(_MAKEFILE)
    assert _make(work).wait(120) == 0
    assert _up_to_date(work)
    old = _snapshot(work)
    past = time.time() - 100
    for target in ("model.yaml", "model.npz", "plots/model-field.png"):
        os.utime(work / target, (past, past))  # older than the input: make reruns the fit
    proc = _make(work, VIL_TEST_DELAY_AT=point, VIL_TEST_DELAY_S="60")
    _wait_for(proc, f"vil-test: at {point}")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)
    assert any(n.endswith(".tmp") for n in _dotfiles(work))  # what the kill left
    if old_survives:  # byte for byte, beside the temporaries
        assert {k: v for k, v in _snapshot(work).items() if not k.startswith(".")} == old
        read_model(work / "model.yaml")
    else:
        assert not (work / "model.yaml").exists()  # the artifact is absent: never stale
    assert not _up_to_date(work)  # the input is newer, or a target is missing
    rerun = _make(work)
    assert rerun.wait(120) == 0, rerun.stderr.read() if rerun.stderr else ""
    assert _up_to_date(work)
    assert _dotfiles(work) == []  # the stale temporaries (and locks) are gone
    read_model(work / "model.yaml")
    assert (work / "plots" / "model-field.png").stat().st_size > 10_000


def test_kill_9_of_vil_simulate_after_the_log_is_in_place(
    world: dict[str, Path], tmp_path: Path
) -> None:
    """Killed after its MCAP log was renamed into place, before the manifest: the run is
    absent (no old manifest over a new log); the next run of the same output cleans up."""
    work = _work(world, "simulate", tmp_path)
    args = _fill(GOOD["simulate"], _names(world, work))
    proc = subprocess.Popen(
        [sys.executable, "-c", "from vilcli.cli import main; main()", *args[:-2]],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env=_env(VIL_TEST_DELAY_AT="after-side", VIL_TEST_DELAY_S="60"),
        start_new_session=True,
    )
    _wait_for(proc, "vil-test: at after-side")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)
    assert not (work / "out.yaml").exists() and (work / "out.mcap").exists()
    r = vil("compare", work / "out.yaml", "--plots", work / "cmp")
    assert "artifact manifest not found" in error_line(r, work / "out.yaml")
    ok(vil(*args))
    assert _dotfiles(work) == []
    read_manifest_verified(work / "out.yaml", "vil.run")  # log and payload match it


# =========================================================================== 4: races
def test_two_concurrent_fits_of_one_output(world: dict[str, Path], tmp_path: Path) -> None:
    """Real processes: a second writer of the same output waits for the lock (or gives up
    with a clear message); the artifact left is one writer's, whole and consistent."""
    out = tmp_path / "m.yaml"

    def fit(seed: int, **env: str) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [sys.executable, "-c", "from vilcli.cli import main; main()", "fit",
             str(world["train"]), "-k", "2", "--seed", str(seed), "-o", str(out)],
            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=_env(**env),
        )  # fmt: skip

    holder = fit(1, VIL_TEST_DELAY_AT="before-rename", VIL_TEST_DELAY_S="5")
    _wait_for(holder, "vil-test: at before-rename")
    impatient = fit(2, VIL_LOCK_TIMEOUT="0.5")
    _, err = impatient.communicate(timeout=120)
    assert impatient.returncode == 1
    assert err.strip().splitlines()[-1] == (
        f"error: {out}: another vil process is writing this output (lock .m.yaml.lock held "
        "for more than 0.5 s); wait for it to finish or choose another output "
        "(VIL_LOCK_TIMEOUT sets the wait)"
    )
    assert "fitting" not in err  # it gave up before reading anything
    patient = fit(3, VIL_LOCK_TIMEOUT="120")
    assert holder.wait(120) == 0
    assert patient.wait(120) == 0
    doc = read_manifest_verified(out, "vil.model")  # payload hash matches the NPZ beside it
    assert doc["params"]["seed"] == 3
    assert _dotfiles(tmp_path) == []
