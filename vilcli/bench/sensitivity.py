"""Sensitivity of the SEDS fit to rounding-level changes: ``vil bench sensitivity``.

A fit must be a well-conditioned function of its data (:mod:`vilcli.ds.fit`): a relative
1e-12 perturbation of the training positions, 2 BLAS threads instead of 1, or another
OpenBLAS kernel family (``OPENBLAS_CORETYPE`` forced in a subprocess, emulating another
CPU) must not move the model by more than :data:`SENSITIVITY_TARGET` (1e-4, relative).
Cases: the two paper pipelines (their ingest, preprocess and fit sections; K = 3 and 2)
and LASA shapes (every 2nd sample, demonstrations 1-4, K by BIC), both objectives.

Measured per refit against the reference fit of the same case and objective: the largest
change of the velocity field on the training positions relative to its largest value,
and the largest relative change of the stiffness eigenvalues along the reference model's
rollouts from every demonstration start (the ``vil stiffness`` mapping, its rescaling
range fixed on the case's demonstrations). Outputs in ``--out``: ``sensitivity.csv`` (one
row per refit) and ``sensitivity.md``.

Run a subset with ``python -m vilcli.bench.sensitivity --shapes Angle Sshape --coretypes
Haswell Nehalem`` (the same module is the subprocess of each forced kernel, ``--child``).
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vilcli.bench import BenchOptions
from vilcli.bench.lasa import LASA_STEP, LASA_TRAIN, SEDS_METHODS, subsample
from vilcli.bench.progress import Progress

if TYPE_CHECKING:
    from vilcli.data.demoset import DemoSet
    from vilcli.ds.fit import FitResult
    from vilcli.ds.model import DSModel
    from vilcli.impedance.learn import StiffnessConfig

#: The repository checkout (``pipelines/`` and ``examples/``).
ROOT = Path(__file__).resolve().parents[2]
#: LASA shapes: a sharp corner (Angle), a closed curve (CShape), a self-approaching loop
#: (Leaf_1), an S (Sshape) and a multi-turn W (WShape).
SENSITIVITY_SHAPES: tuple[str, ...] = ("Angle", "CShape", "Leaf_1", "Sshape", "WShape")
#: OpenBLAS kernel families forced in subprocesses (this machine picks its own at run
#: time; these emulate AVX2, SSE4.2 and SSE3 CPUs).
SENSITIVITY_CORETYPES: tuple[str, ...] = ("Haswell", "Nehalem", "Prescott")
#: Relative perturbation of the training positions.
SENSITIVITY_PERTURBATION = 1e-12
#: Seeds of the position perturbations (one refit each).
SENSITIVITY_SEEDS: tuple[int, ...] = (1, 2)
#: Target: largest relative change of the field and of the stiffness eigenvalues.
SENSITIVITY_TARGET = 1e-4
#: Stiffness section for the LASA shapes (mm): the constraints pipeline's, 1 mm tolerance.
LASA_STIFFNESS: dict[str, Any] = {
    "s_min": 50.0,
    "s_max": 300.0,
    "sigma_min": 1.0,
    "sigma_max": 4.0,
    "k0": 300.0,
    "center": "midpoint",
    "tol": 1.0,
}
#: The paper pipelines: case name -> pipeline file under ``pipelines/``.
PIPELINES: dict[str, str] = {
    "constraints": "paper-constraints.yaml",
    "point-to-point": "paper-point-to-point.yaml",
}


@dataclass(frozen=True, eq=False)
class SensitivityCase:
    """One training set of the benchmark.

    Attributes:
        name: ``"constraints"``, ``"point-to-point"`` or ``"lasa:<shape>"``.
        demos: the training demonstrations (after the pipeline's preprocessing).
        fit: FitConfig fields of the case (the pipeline's fit section, without the method).
        stiffness: the stiffness stage's parameters (the pipeline's stiffness section).
    """

    name: str
    demos: DemoSet
    fit: dict[str, Any]
    stiffness: StiffnessConfig


@dataclass(frozen=True)
class SensitivityRow:
    """One refit compared with the reference fit of the same case and method (changes are
    relative, dimensionless; time in s)."""

    case: str
    method: str
    K: int
    perturbation: str
    iterations: int
    reference_iterations: int
    converged: bool
    field_change: float
    stiffness_change: float
    fit_time_s: float

    @property
    def ok(self) -> bool:
        return max(self.field_change, self.stiffness_change) <= SENSITIVITY_TARGET


@dataclass(frozen=True, eq=False)
class _Reference:
    """The reference fit of a case: its model, the rollout points (P, d), the stiffness
    eigenvalues there (P, d) and its iteration count."""

    model: DSModel
    points: np.ndarray
    eigs: np.ndarray
    iterations: int


def pipeline_demos(pipeline: Path) -> tuple[DemoSet, dict[str, Any], dict[str, Any]]:
    """Ingest and preprocess a pipeline's sources with its sections.

    Relative source paths are taken from the repository root (the folder holding
    ``pipelines/``). Returns (demos, fit section, stiffness section).
    """
    from vilcli.config import build, stage_section
    from vilcli.data.preprocess import PreprocessConfig, preprocess
    from vilcli.data.sources import IngestConfig, ingest

    root = pipeline.resolve().parent.parent
    ing = stage_section(pipeline, "ingest")
    ing["sources"] = [
        s if s.startswith("lasa:") or Path(s).is_absolute() else str(root / s)
        for s in ing.get("sources", [])
    ]
    demos = ingest(build(IngestConfig, ing, {}, pipeline)).demos
    pre = build(PreprocessConfig, stage_section(pipeline, "preprocess"), {}, pipeline)
    return (
        preprocess(demos, pre).demos,
        stage_section(pipeline, "fit"),
        stage_section(pipeline, "stiffness"),
    )


def sensitivity_cases(shapes: Sequence[str] = SENSITIVITY_SHAPES) -> list[SensitivityCase]:
    """The two paper pipelines (K = 3 and K = 2, as their fit sections say) and the LASA
    shapes (every 2nd sample, demonstrations 1-4, the default K choice)."""
    from vilcli.config import build
    from vilcli.data.lasa import load_lasa
    from vilcli.impedance.learn import StiffnessConfig

    cases = []
    for name, file in PIPELINES.items():
        demos, fit_sec, stiff_sec = pipeline_demos(ROOT / "pipelines" / file)
        fit_sec = {k: v for k, v in fit_sec.items() if k != "method"}
        cases.append(SensitivityCase(name, demos, fit_sec, build(StiffnessConfig, stiff_sec, {})))
    for shape in shapes:
        demos = subsample(load_lasa(shape), LASA_STEP).subset(list(LASA_TRAIN))
        stiff = build(StiffnessConfig, LASA_STIFFNESS, {})
        cases.append(SensitivityCase(f"lasa:{shape}", demos, {}, stiff))
    return cases


def perturb_positions(demos: DemoSet, rel: float, seed: int) -> DemoSet:
    """The demonstrations with every position coordinate multiplied by ``1 + rel u``,
    ``u ~ U(-1, 1)`` (seeded); velocities unchanged."""
    rng = np.random.default_rng(seed)
    return replace(demos, x=demos.x * (1.0 + rel * rng.uniform(-1.0, 1.0, demos.x.shape)))


def _fit_case(case: SensitivityCase, method: str, demos: DemoSet | None = None) -> FitResult:
    from vilcli.ds.fit import FitConfig, fit

    cfg = FitConfig(method=method, **case.fit)  # type: ignore[arg-type]
    return fit(demos if demos is not None else case.demos, cfg)


def _stiffness_eigs(model: DSModel, case: SensitivityCase, points: np.ndarray) -> np.ndarray:
    """(P, d) stiffness eigenvalues [N/m] of the model's field at points (P, d), with the
    rescaling range fixed on the case's demonstrations (as ``vil stiffness`` does)."""
    from vilcli.impedance.field import StiffnessField

    cfg = case.stiffness
    field0 = StiffnessField.from_model(model, cfg.params())
    lo, hi = field0.raw_sigma_range(case.demos.x)
    return np.linalg.eigvalsh(field0.with_params(cfg.params(lo, hi)).evaluate(points).K)


def _reference(case: SensitivityCase, method: str) -> _Reference:
    res = _fit_case(case, method)
    cfg = case.stiffness
    roll = res.model.rollout(
        case.demos.start_points(), dt=cfg.dt, tol=cfg.tol, max_time=cfg.max_time
    )
    eigs = _stiffness_eigs(res.model, case, roll.x)
    return _Reference(res.model, roll.x, eigs, res.iterations)


def _changes(case: SensitivityCase, ref: _Reference, model: DSModel) -> tuple[float, float]:
    """(field change, stiffness change) of ``model`` against the reference, relative."""
    v0 = ref.model.velocity(case.demos.x)
    v1 = model.velocity(case.demos.x)
    field = float(np.max(np.abs(v1 - v0)) / max(float(np.max(np.abs(v0))), 1e-300))
    eigs = _stiffness_eigs(model, case, ref.points)
    stiff = float(np.max(np.abs(eigs - ref.eigs) / np.abs(ref.eigs)))
    return field, stiff


def _refits(
    case: SensitivityCase,
    method: str,
    ref: _Reference,
    seeds: Sequence[int],
    threads: bool,
    bar: Progress,
) -> list[SensitivityRow]:
    """The in-process refits: perturbed positions (one per seed) and 2 BLAS threads."""
    from vilcli.ds._blas import blas_threads

    variants: list[tuple[str, DemoSet | None]] = [
        (
            f"positions 1e-12 (seed {seed})",
            perturb_positions(case.demos, SENSITIVITY_PERTURBATION, seed),
        )
        for seed in seeds
    ]
    if threads:
        variants.append(("2 BLAS threads", None))
    rows = []
    for label, demos in variants:
        t0 = time.perf_counter()
        if demos is None:
            with blas_threads(2):
                res = _fit_case(case, method)
        else:
            res = _fit_case(case, method, demos)
        elapsed = time.perf_counter() - t0
        field, stiff = _changes(case, ref, res.model)
        rows.append(
            SensitivityRow(
                case.name,
                method,
                res.n_components,
                label,
                res.iterations,
                ref.iterations,
                res.converged,
                field,
                stiff,
                elapsed,
            )
        )
        bar.advance(f"{case.name} {method} {label}")
    return rows


def _sensitivity_child(out: Path, shapes: Sequence[str], methods: Sequence[str]) -> None:
    """Subprocess side: the reference fits of every case under this process's BLAS kernels,
    saved as model arrays (``case|method|name`` keys) and the kernel names."""
    from vilcli.ds._blas import corenames

    arrays: dict[str, np.ndarray] = {}
    for case in sensitivity_cases(shapes):
        for method in methods:
            t0 = time.perf_counter()
            res = _fit_case(case, method)
            key = f"{case.name}|{method}|"
            m = res.model
            arrays[key + "priors"] = m.priors
            arrays[key + "means"] = m.means
            arrays[key + "covariances"] = m.covariances
            arrays[key + "attractor"] = m.attractor
            arrays[key + "iterations"] = np.array(res.iterations)
            arrays[key + "converged"] = np.array(res.converged)
            arrays[key + "time"] = np.array(time.perf_counter() - t0)
    arrays["corenames"] = np.array(corenames())
    np.savez(out, **arrays)  # type: ignore[arg-type]


def _run_child(
    core: str, path: Path, shapes: Sequence[str], methods: Sequence[str]
) -> dict[str, np.ndarray]:
    """The child's arrays for ``OPENBLAS_CORETYPE=core``."""
    env = dict(os.environ, OPENBLAS_CORETYPE=core)
    cmd = [sys.executable, "-m", "vilcli.bench.sensitivity", "--child", str(path)]
    cmd += ["--shapes", *shapes, "--methods", *methods]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"the OPENBLAS_CORETYPE={core} subprocess failed: {tail[0]}")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _coretype_rows(
    cases: Sequence[SensitivityCase],
    methods: Sequence[str],
    refs: dict[tuple[str, str], _Reference],
    core: str,
    z: dict[str, np.ndarray],
) -> list[SensitivityRow]:
    """Rows of one forced kernel: each child fit against the in-process reference."""
    from vilcli.ds.model import DSModel

    got = ",".join(sorted({str(c) for c in z["corenames"]}))
    rows = []
    for case in cases:
        for method in methods:
            key = f"{case.name}|{method}|"
            model = DSModel(
                priors=z[key + "priors"],
                means=z[key + "means"],
                covariances=z[key + "covariances"],
                attractor=z[key + "attractor"],
                family="seds",
            )
            ref = refs[(case.name, method)]
            field, stiff = _changes(case, ref, model)
            rows.append(
                SensitivityRow(
                    case.name,
                    method,
                    model.K,
                    f"OPENBLAS_CORETYPE={core} (got {got})",
                    int(z[key + "iterations"]),
                    ref.iterations,
                    bool(z[key + "converged"]),
                    field,
                    stiff,
                    float(z[key + "time"]),
                )
            )
    return rows


def bench_sensitivity(
    out: Path | None = None,
    *,
    shapes: Sequence[str] = SENSITIVITY_SHAPES,
    methods: Sequence[str] = SEDS_METHODS,
    coretypes: Sequence[str] = SENSITIVITY_CORETYPES,
    seeds: Sequence[int] = SENSITIVITY_SEEDS,
    threads: bool = True,
) -> list[SensitivityRow]:
    """Refit every case after each perturbation and print the largest relative changes
    (module docstring). Writes ``sensitivity.csv`` and ``sensitivity.md`` into ``out``
    when given.

    Raises:
        RuntimeError: a forced-kernel subprocess failed.
    """
    from vilcli.ds._blas import corenames

    t_start = time.perf_counter()
    cases = sensitivity_cases(shapes)
    per_case = 1 + len(seeds) + (1 if threads else 0)
    rows: list[SensitivityRow] = []
    refs: dict[tuple[str, str], _Reference] = {}
    with Progress(len(cases) * len(methods) * per_case + len(coretypes), "sensitivity") as bar:
        for case in cases:
            for method in methods:
                ref = refs[(case.name, method)] = _reference(case, method)
                bar.advance(f"{case.name} {method} reference")
                rows += _refits(case, method, ref, seeds, threads, bar)
        native = ",".join(sorted(set(corenames()))) or "unknown"
        with tempfile.TemporaryDirectory() as tmp:
            for core in coretypes:
                z = _run_child(core, Path(tmp) / f"{core}.npz", shapes, methods)
                rows += _coretype_rows(cases, methods, refs, core, z)
                bar.advance(f"OPENBLAS_CORETYPE={core}")
    wall = time.perf_counter() - t_start
    print("\n".join(_sensitivity_lines(rows, native, wall)))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        _write_sensitivity(out, rows, native, wall)
    return rows


def _sensitivity_lines(rows: Sequence[SensitivityRow], native: str, wall: float) -> list[str]:
    lines = [
        f"Sensitivity of the fit (this machine's OpenBLAS kernels: {native}); target "
        f"<= {SENSITIVITY_TARGET:g} relative; wall time {wall:.0f} s",
        "",
        "| case | method | K | perturbation | iterations (ref) | field change | "
        "stiffness change | fit [s] | ok |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.case} | {r.method} | {r.K} | {r.perturbation} | {r.iterations} "
            f"({r.reference_iterations}){'' if r.converged else ' NOT CONVERGED'} | "
            f"{r.field_change:.2e} | {r.stiffness_change:.2e} | {r.fit_time_s:.2f} | "
            f"{'yes' if r.ok else 'NO'} |"
        )
    worst_f = max((r.field_change for r in rows), default=0.0)
    worst_s = max((r.stiffness_change for r in rows), default=0.0)
    n_bad = sum(not r.ok for r in rows)
    lines += [
        "",
        f"Largest field change {worst_f:.2e}, largest stiffness change {worst_s:.2e}; "
        f"{len(rows) - n_bad}/{len(rows)} refits within the target.",
    ]
    return lines


def _write_sensitivity(out: Path, rows: Sequence[SensitivityRow], native: str, wall: float) -> None:
    names = [f.name for f in fields(SensitivityRow)]
    with (out / "sensitivity.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([*names, "ok"])
        for r in rows:
            d = asdict(r)
            w.writerow([*(d[n] for n in names), r.ok])
    text = "# Sensitivity of the SEDS fit\n\n" + "\n".join(_sensitivity_lines(rows, native, wall))
    (out / "sensitivity.md").write_text(text + "\n", encoding="utf-8")


def run(options: BenchOptions) -> list[SensitivityRow]:
    """``vil bench sensitivity``: every case, both objectives, every perturbation."""
    return bench_sensitivity(options.out)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m vilcli.bench.sensitivity``: a subset of cases, objectives or kernels."""
    p = argparse.ArgumentParser(prog="python -m vilcli.bench.sensitivity", description=__doc__)
    p.add_argument("--out", default="bench-out/sensitivity", help="output folder")
    p.add_argument("--shapes", nargs="*", default=list(SENSITIVITY_SHAPES), help="LASA shapes")
    p.add_argument("--methods", nargs="+", default=list(SEDS_METHODS), choices=SEDS_METHODS)
    p.add_argument("--coretypes", nargs="*", default=list(SENSITIVITY_CORETYPES))
    p.add_argument("--no-threads", action="store_true", help="skip the 2-thread refit")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        from vilcli.fast.alloc import keep_freed_memory

        keep_freed_memory()  # as in the CLI: the child times its fits
        _sensitivity_child(Path(args.child), args.shapes, args.methods)
        return 0
    bench_sensitivity(
        Path(args.out),
        shapes=args.shapes,
        methods=args.methods,
        coretypes=args.coretypes,
        threads=not args.no_threads,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
