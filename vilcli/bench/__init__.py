"""Every benchmark behind one entry: ``vil bench NAME`` (``make bench`` runs ``all``).

Each benchmark is one module with one function that prints its figures and returns them:

    startup      a fresh process: --help, light stages      (:mod:`vilcli.bench.startup`)
    ingest       ingest + preprocess of the 30 LASA shapes  (:mod:`vilcli.bench.ingest`)
    stiffness    K(x), D(x): one point and 10^6 points      (:mod:`vilcli.bench.stiffness`)
    simulate     the paper's 22 s run at 1 kHz              (:mod:`vilcli.bench.simulate`)
    export       one call of the exported C header          (:mod:`vilcli.bench.export`)
    lasa         SEDS on the LASA shapes, ds-opt's protocol (:mod:`vilcli.bench.lasa`)
    sensitivity  SEDS refits after rounding-level changes   (:mod:`vilcli.bench.sensitivity`)
    sweep        sweep throughput, in-process, 1 and 2 Dask workers (:mod:`vilcli.bench.sweep`)

Benchmarks that need the bundled examples (``simulate``, ``sensitivity``) run from a
repository checkout. Figures are printed; nothing is asserted (timing belongs in
benchmarks, not in tests).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class BenchOptions:
    """Options every benchmark may use.

    Attributes:
        out: folder for tables and figures.
        jobs: worker processes (the LASA benchmark).
    """

    out: Path = Path("bench-out")
    jobs: int = 2


#: name -> (module, one-line description); the module's ``run(options)`` runs it.
BENCHMARKS: dict[str, tuple[str, str]] = {
    "startup": (
        "vilcli.bench.startup",
        "a fresh vil process (--help, ingest, preprocess) against bare import numpy",
    ),
    "ingest": ("vilcli.bench.ingest", "ingest + preprocess of the 30 LASA shapes"),
    "stiffness": ("vilcli.bench.stiffness", "K(x), D(x) at one point and at 10^6 points"),
    "simulate": ("vilcli.bench.simulate", "the paper's 22 s run at 1 kHz"),
    "export": ("vilcli.bench.export", "one call of the exported C header (f, K, D)"),
    "lasa": (
        "vilcli.bench.lasa",
        "SEDS and LPV-DS on the 26 LASA shapes, ds-opt's protocol, 10 seeds",
    ),
    "sensitivity": (
        "vilcli.bench.sensitivity",
        "SEDS refits after 1e-12 position changes, 2 BLAS threads, other OpenBLAS kernels",
    ),
    "sweep": ("vilcli.bench.sweep", "sweep throughput: simulated s per wall s, 0/1/2 workers"),
}


def run(name: str, options: BenchOptions) -> dict[str, Any]:
    """Run benchmark ``name`` (or ``all``); returns {name: its figures}."""
    names = list(BENCHMARKS) if name == "all" else [name]
    results: dict[str, Any] = {}
    for n in names:
        module = importlib.import_module(BENCHMARKS[n][0])
        print(f"== {n}")
        sub = BenchOptions(out=options.out / n if name == "all" else options.out, jobs=options.jobs)
        results[n] = module.run(sub)
    return results
