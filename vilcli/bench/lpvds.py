"""LASA benchmark of LPV-DS under ds-opt's protocol: ``python -m vilcli.bench.lpvds``.

Protocol (Figueroa & Billard's ds-opt): the 26 single-pattern LASA shapes (all but
``Multi_Models_*``), every 2nd sample, demonstrations 1-4 train and 5-7 test, the file's
velocities, no scaling, ``--seeds`` repetitions (default 0-9). Methods:

- ``lpvds-qlf``, ``lpvds-pqlf``: :func:`vilcli.ds.lpvds.fit_lpvds` (default config,
  ``lyapunov`` set, ``seed`` the repetition).
- ``seds-mse``: vil's SEDS through :func:`vilcli.learn.fit` with
  ``FitConfig(method="seds-mse", seed=...)`` (``--seds-seeds``, default 0-2: it is slower).

Metrics per fit (mm, mm/s, s):

- ``rmse_dsopt``: ``mean_i |e_i| / sqrt(d)`` over samples (ds-opt's definition; the one the
  published figures and the targets use), ``rmse_rms``: ``sqrt(mean_i |e_i|^2)`` (vil's
  :func:`vilcli.metrics.velocity_rmse`), with ``e_i = f(x_i) - xdot_i``; train and test.
- ``edot``: :func:`vilcli.metrics.edot` (mean ``|1 - cos|``, zero-speed samples skipped).
- ``converged``: rollouts from all 7 demonstration starts (train and test), explicit Euler,
  dt = 0.01 s, that come within 1 mm of the attractor within 60 s.
- ``fit_s`` (wall) and ``fit_cpu_s`` (process CPU) of the fit alone, each worker warmed up
  first (cvxpy's import is a one-time cost, reported once as ``cold_import_s``).
- ``deterministic`` (LPV-DS, seed 0 only): a second fit gives byte-identical arrays.
- the certificate (max eigenvalue of ``A_k^T P + P A_k``, or of ``A_k + A_k^T`` for SEDS).

Outputs in ``--out``: ``lpvds.csv`` (one row per shape, method and seed), ``lpvds.md``
(summary and per-shape tables, mean and spread over seeds, beside the published SEDS
figures when ``--published`` names ds-opt's per-shape CSV), and ``lyapunov_<method>.png``
(level sets of V over the streamlines of each shape's seed-0 model).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

STEP = 2
TRAIN = (0, 1, 2, 3)
TEST = (4, 5, 6)
TOL_MM = 1.0
DT = 0.01
MAX_TIME = 60.0
METHODS: tuple[str, ...] = ("lpvds-qlf", "lpvds-pqlf", "seds-mse")
#: Published test means over the 26 shapes (ds-opt's definition) for context.
PUBLISHED_MEANS: dict[str, dict[str, float]] = {
    "SEDS": {"train_rmse": 3.58, "test_rmse": 6.34, "train_edot": 0.066, "test_edot": 0.099},
    "EM-GMM LPV-DS QLF": {"test_rmse": 6.64, "test_edot": 0.106},
    "EM-GMM LPV-DS P-QLF": {"test_rmse": 6.52, "test_edot": 0.079},
    "PC-GMM LPV-DS QLF": {"test_rmse": 5.79, "test_edot": 0.097},
    "PC-GMM LPV-DS P-QLF": {"test_rmse": 5.19, "test_edot": 0.062},
}
TARGETS: dict[str, float] = {
    "test_rmse_dsopt": 4.7,
    "test_edot": 0.056,
    "train_rmse_dsopt": 3.0,
    "median_fit_s": 1.0,
}


@dataclass(frozen=True)
class Row:
    """One fit of one shape (units mm, mm/s, s); metrics are NaN when ``error`` is set."""

    shape: str
    method: str
    seed: int
    K: int
    train_rmse_dsopt: float
    test_rmse_dsopt: float
    train_rmse_rms: float
    test_rmse_rms: float
    train_edot: float
    test_edot: float
    converged: int
    rollouts: int
    max_final_distance: float
    fit_s: float
    fit_cpu_s: float
    max_lyapunov_eig: float
    certified: bool
    repaired: int
    solver: str
    p_condition: float
    lyapunov_bound_rms: float
    deterministic: bool | None
    error: str


def rmse_dsopt(pred: np.ndarray, true: np.ndarray) -> float:
    """ds-opt's RMSE: ``mean_i |pred_i - true_i| / sqrt(d)`` over samples (M, d)."""
    e = np.asarray(pred, dtype=np.float64) - np.asarray(true, dtype=np.float64)
    return float(np.mean(np.linalg.norm(e, axis=1)) / np.sqrt(e.shape[1]))


def _split(shape: str) -> tuple[Any, Any, Any]:
    from vilcli.bench.lasa import subsample
    from vilcli.data.lasa import load_lasa

    demos = subsample(load_lasa(shape), STEP)
    return demos, demos.subset(list(TRAIN)), demos.subset(list(TEST))


def _warm_up() -> float:
    """Import the solvers and fit a tiny model once; returns the import time [s]."""
    t0 = time.perf_counter()
    import cvxpy  # noqa: F401
    import scipy.optimize  # noqa: F401

    elapsed = time.perf_counter() - t0
    from vilcli.ds.lpvds import fit_lpvds

    t = np.linspace(0.0, 1.0, 40)
    x = np.stack([np.cos(3 * t) * (1 - t), np.sin(3 * t) * (1 - t)], axis=1)
    fit_lpvds(x, np.gradient(x, t, axis=0), np.array([0, 40]), np.zeros(2))
    return elapsed


_WARM: list[float] = []


def run_one(shape: str, method: str, seed: int) -> tuple[Row, Any]:
    """Fit and evaluate one (shape, method, seed); returns the row and, for LPV-DS seed 0,
    the fitted model (for the figure). Never raises for a failed fit: see ``Row.error``."""
    from vilcli.ds.metrics import edot, velocity_rmse

    if not _WARM:
        _WARM.append(_warm_up())
    demos, tr, te = _split(shape)
    nan = float("nan")
    keep = None
    try:
        c0, w0 = time.process_time(), time.perf_counter()
        if method.startswith("lpvds"):
            from vilcli.ds.lpvds import LPVDSConfig, fit_lpvds, rollout

            cfg = LPVDSConfig(lyapunov=method.removeprefix("lpvds-"), seed=seed)  # type: ignore[arg-type]
            fit = fit_lpvds(tr.x, tr.xdot, tr.starts, tr.attractor(), cfg)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            velocity = fit.velocity
            roll = rollout(fit, demos.start_points(), dt=DT, tol=TOL_MM, max_time=MAX_TIME)
            conv, final = roll.converged, roll.final_error
            k, lam, certified = fit.K, fit.certificate.max_eig, fit.certificate.exact
            repaired, solver = fit.certificate.repaired, fit.solver
            pe = np.linalg.eigvalsh(fit.P)
            p_cond, bound = float(pe[-1] / pe[0]), fit.p_bound
            deterministic = None
            if seed == 0:
                again = fit_lpvds(tr.x, tr.xdot, tr.starts, tr.attractor(), cfg).to_arrays()
                deterministic = all(
                    again[n].tobytes() == a.tobytes() for n, a in fit.to_arrays().items()
                )
                keep = fit
        else:
            from vilcli.ds.fit import FitConfig
            from vilcli.ds.fit import fit as seds_fit

            res = seds_fit(tr, FitConfig(method="seds-mse", seed=seed))
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            model = res.model
            velocity = model.velocity
            r = model.rollout(demos.start_points(), dt=DT, tol=TOL_MM, max_time=MAX_TIME)
            conv, final = r.converged, r.final_error
            k, lam, certified, repaired, solver = res.n_components, res.max_sym_eig, True, 0, "-"
            p_cond, bound, deterministic = 1.0, nan, None
        ptr, pte = velocity(tr.x), velocity(te.x)
        row = Row(
            shape=shape,
            method=method,
            seed=seed,
            K=int(k),
            train_rmse_dsopt=rmse_dsopt(ptr, tr.xdot),
            test_rmse_dsopt=rmse_dsopt(pte, te.xdot),
            train_rmse_rms=velocity_rmse(ptr, tr.xdot),
            test_rmse_rms=velocity_rmse(pte, te.xdot),
            train_edot=edot(ptr, tr.xdot),
            test_edot=edot(pte, te.xdot),
            converged=int(np.sum(conv)),
            rollouts=len(conv),
            max_final_distance=float(np.max(final)),
            fit_s=float(wall),
            fit_cpu_s=float(cpu),
            max_lyapunov_eig=float(lam),
            certified=bool(certified),
            repaired=int(repaired),
            solver=solver,
            p_condition=p_cond,
            lyapunov_bound_rms=float(bound),
            deterministic=deterministic,
            error="",
        )
    except Exception as exc:  # recorded, counted and reported: the benchmark goes on
        row = _failed_row(shape, method, seed, f"{type(exc).__name__}: {exc}")
    return row, keep


def _failed_row(shape: str, method: str, seed: int, error: str) -> Row:
    vals: dict[str, Any] = {}
    for f in fields(Row):
        vals[f.name] = {"int": 0, "float": float("nan"), "bool": False, "str": "-"}.get(
            str(f.type), None
        )
    vals.update(shape=shape, method=method, seed=seed, rollouts=7, error=error)
    return Row(**vals)


def _task(args: tuple[str, str, int]) -> tuple[Row, Any]:
    from vilcli.fast.alloc import keep_freed_memory

    keep_freed_memory()  # a spawned worker does not run the CLI's set-up
    return run_one(*args)


def _cold_import() -> float:
    return _WARM[0] if _WARM else _warm_up()


# --------------------------------------------------------------------------- aggregation
def _mean(vals: Sequence[float]) -> float:
    arr = np.asarray([v for v in vals if np.isfinite(v)], dtype=np.float64)
    return float(arr.mean()) if len(arr) else float("nan")


METRICS = (
    "train_rmse_dsopt",
    "test_rmse_dsopt",
    "train_rmse_rms",
    "test_rmse_rms",
    "train_edot",
    "test_edot",
    "K",
)


def summarise(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """Per method: means over shapes (of each shape's mean over seeds), the spread over
    seeds (std of the per-seed 26-shape means), counts, fit times and misses."""
    out = []
    for method in dict.fromkeys(r.method for r in rows):
        sel = [r for r in rows if r.method == method]
        ok = [r for r in sel if not r.error]
        shapes = list(dict.fromkeys(r.shape for r in sel))
        seeds = sorted({r.seed for r in sel})
        s: dict[str, Any] = {"method": method, "shapes": len(shapes), "seeds": len(seeds)}
        for m in METRICS:
            per_shape = [
                _mean([float(getattr(r, m)) for r in ok if r.shape == sh]) for sh in shapes
            ]
            per_seed = [_mean([float(getattr(r, m)) for r in ok if r.seed == sd]) for sd in seeds]
            s[m] = _mean(per_shape)
            s[m + "_seed_std"] = float(np.std(per_seed)) if len(per_seed) > 1 else 0.0
        per_shape_fit = [
            float(np.median([r.fit_s for r in ok if r.shape == sh] or [np.nan])) for sh in shapes
        ]
        per_shape_cpu = [
            float(np.median([r.fit_cpu_s for r in ok if r.shape == sh] or [np.nan]))
            for sh in shapes
        ]
        s["median_fit_s"] = float(np.nanmedian(per_shape_fit)) if per_shape_fit else float("nan")
        s["median_fit_cpu_s"] = (
            float(np.nanmedian(per_shape_cpu)) if per_shape_cpu else float("nan")
        )
        s["max_fit_s"] = float(max((r.fit_s for r in ok), default=float("nan")))
        s["fits"] = len(sel)
        s["failed_fits"] = len(sel) - len(ok)
        s["uncertified"] = sum(not r.certified for r in ok)
        s["repaired_fits"] = sum(r.repaired > 0 for r in ok)
        s["converged"] = sum(r.converged for r in sel)
        s["rollouts"] = sum(r.rollouts for r in sel)
        det = [r.deterministic for r in ok if r.deterministic is not None]
        s["deterministic"] = f"{sum(det)}/{len(det)}" if det else "-"
        s["max_lyapunov_eig"] = float(max((r.max_lyapunov_eig for r in ok), default=np.nan))
        out.append(s)
    return out


def read_published(path: Path | None) -> dict[str, dict[str, float]]:
    """ds-opt's per-shape SEDS figures (columns shape, rmse_train, rmse_test, edot_train,
    edot_test, K_mean), or {} without a file."""
    if path is None or not path.is_file():
        return {}
    with path.open(encoding="utf-8") as fh:
        return {
            row["shape"]: {k: float(v) for k, v in row.items() if k not in ("shape",) and v}
            for row in csv.DictReader(fh)
        }


# --------------------------------------------------------------------------- output
def _f(v: Any, digits: int = 2) -> str:
    from vilcli.bench.lasa import format_figure

    return format_figure(v, digits)


def _pm(mean: float, std: float, digits: int) -> str:
    return f"{_f(mean, digits)} ± {_f(std, digits)}"


def read_csv(path: Path) -> list[Row]:
    """Rows written by :func:`write_csv`."""
    out = []
    with path.open(encoding="utf-8") as fh:
        for rec in csv.DictReader(fh):
            vals: dict[str, Any] = {}
            for f in fields(Row):
                text = rec[f.name]
                if f.type == "int":
                    vals[f.name] = int(text)
                elif f.type == "float":
                    vals[f.name] = float(text)
                elif f.type == "bool":
                    vals[f.name] = text == "True"
                elif f.type == "bool | None":
                    vals[f.name] = None if text == "" else text == "True"
                else:
                    vals[f.name] = text
            out.append(Row(**vals))
    return out


def write_csv(path: Path, rows: Sequence[Row]) -> None:
    from vilcli.bench.lasa import write_rows_csv

    write_rows_csv(path, rows, Row)


def _misses(rows: Sequence[Row], method: str) -> list[str]:
    """Per shape, which per-shape figures exceed the (mean) targets, and failures."""
    out = []
    for sh in dict.fromkeys(r.shape for r in rows if r.method == method):
        sel = [r for r in rows if r.method == method and r.shape == sh]
        ok = [r for r in sel if not r.error]
        bits = []
        for m in ("test_rmse_dsopt", "test_edot", "train_rmse_dsopt"):
            v = _mean([float(getattr(r, m)) for r in ok])
            if v > TARGETS[m]:
                bits.append(f"{m} {_f(v, 3 if 'edot' in m else 2)} > {TARGETS[m]}")
        conv, n = sum(r.converged for r in sel), sum(r.rollouts for r in sel)
        if conv < n:
            bits.append(f"converged {conv}/{n}")
        if len(ok) < len(sel):
            bits.append(
                f"{len(sel) - len(ok)} failed fits: {next(r.error for r in sel if r.error)}"
            )
        if bits:
            out.append(f"- {sh}: " + "; ".join(bits))
    return out


def _md_header(wall: float, cold: float) -> list[str]:
    """The title and the protocol paragraph; ``wall`` and ``cold`` in seconds."""
    return [
        "# LASA benchmark of LPV-DS (ds-opt's protocol)",
        "",
        f"26 single-pattern shapes, every {STEP}nd sample, demonstrations 1-4 train / 5-7 "
        "test, the file's velocities, no scaling. `rmse_dsopt` = mean_i |e_i| / sqrt(d) "
        "(ds-opt's definition, the one of the published figures and the targets); "
        "`rmse_rms` = sqrt(mean_i |e_i|^2); edot = mean |1 - cos| (vilcli.metrics). "
        f"Rollouts from all 7 starts, Euler dt = {DT} s, within {TOL_MM} mm before "
        f"{MAX_TIME:.0f} s. Means over shapes of the per-shape mean over seeds; ± is the "
        "standard deviation over seeds of the 26-shape mean. Fit times: per shape the "
        "median over seeds, then the median over shapes (wall and CPU; the machine is "
        "shared, so wall times are noisy).",
        "",
        f"Wall time of the benchmark {_f(wall, 0)} s; one-time import of cvxpy/scipy in a "
        f"fresh process {_f(cold)} s (not in the fit times).",
        "",
    ]


def _md_summary(summary: Sequence[dict[str, Any]]) -> list[str]:
    """The summary table (one row per method of :func:`summarise`, then the published
    means) and the targets paragraph."""
    lines = [
        "## Summary",
        "",
        "| method | seeds | train rmse_dsopt | test rmse_dsopt | train edot | test edot | "
        "train rmse_rms | test rmse_rms | mean K | converged | median fit [s] wall / CPU | "
        "failed | uncertified | repaired | deterministic |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        lines.append(
            f"| {s['method']} | {s['seeds']} | "
            f"{_pm(s['train_rmse_dsopt'], s['train_rmse_dsopt_seed_std'], 2)} | "
            f"{_pm(s['test_rmse_dsopt'], s['test_rmse_dsopt_seed_std'], 2)} | "
            f"{_pm(s['train_edot'], s['train_edot_seed_std'], 4)} | "
            f"{_pm(s['test_edot'], s['test_edot_seed_std'], 4)} | "
            f"{_f(s['train_rmse_rms'])} | {_f(s['test_rmse_rms'])} | {_f(s['K'], 1)} | "
            f"{s['converged']}/{s['rollouts']} | {_f(s['median_fit_s'])} / "
            f"{_f(s['median_fit_cpu_s'])} | {s['failed_fits']}/{s['fits']} | "
            f"{s['uncertified']} | {s['repaired_fits']} | {s['deterministic']} |"
        )
    for name, p in PUBLISHED_MEANS.items():
        lines.append(
            f"| published {name} | | {_f(p.get('train_rmse'))} | {_f(p.get('test_rmse'))} | "
            f"{_f(p.get('train_edot'), 3)} | {_f(p.get('test_edot'), 3)} | | | | | | | | | |"
        )
    lines += [
        "",
        f"Targets (ds-opt's definition): test rmse_dsopt <= {TARGETS['test_rmse_dsopt']}, "
        f"test edot <= {TARGETS['test_edot']}, train rmse_dsopt <= "
        f"{TARGETS['train_rmse_dsopt']}, every rollout converged, median fit <= "
        f"{TARGETS['median_fit_s']} s.",
        "",
    ]
    return lines


def _md_shape_row(
    rows: Sequence[Row], method: str, shape: str, published: dict[str, dict[str, float]]
) -> str:
    """One shape's row of a method's per-shape table: means over the seeds whose fit
    succeeded (± their standard deviation), rollouts over all seeds (mm, mm/s, s)."""
    sel = [r for r in rows if r.method == method and r.shape == shape and not r.error]
    allr = [r for r in rows if r.method == method and r.shape == shape]

    def col(m: str) -> tuple[float, float]:
        vals = np.array([float(getattr(r, m)) for r in sel])
        return (float(vals.mean()), float(vals.std())) if len(vals) else (np.nan, 0.0)

    pub = published.get(shape, {})
    return (
        f"| {shape} | {_f(col('K')[0], 1)} | {_pm(*col('train_rmse_dsopt'), 2)} | "
        f"{_pm(*col('test_rmse_dsopt'), 2)} | {_f(col('train_edot')[0], 3)} | "
        f"{_f(col('test_edot')[0], 3)} | {_f(col('train_rmse_rms')[0])} | "
        f"{_f(col('test_rmse_rms')[0])} | {_f(col('lyapunov_bound_rms')[0])} | "
        f"{sum(r.converged for r in allr)}/{sum(r.rollouts for r in allr)} | "
        f"{_f(float(np.median([r.fit_s for r in sel])) if sel else np.nan)} | "
        f"{_f(col('p_condition')[0], 1)} | "
        f"{_f(pub.get('rmse_test'))} / {_f(pub.get('edot_test'), 3)} |"
    )


def _md_method(
    rows: Sequence[Row], method: str, published: dict[str, dict[str, float]]
) -> list[str]:
    """A method's section: its per-shape table and the shapes that miss the targets."""
    lines = [f"## {method}: per shape", ""]
    lines += [
        "| shape | K | train rmse_dsopt | test rmse_dsopt | train edot | test edot | "
        "train rmse_rms | test rmse_rms | Lyapunov bound (<= train rmse_rms) | converged | "
        "fit [s] | P cond | published SEDS test rmse / edot |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sh in dict.fromkeys(r.shape for r in rows if r.method == method):
        lines.append(_md_shape_row(rows, method, sh, published))
    misses = _misses(rows, method)
    lines += [
        "",
        f"Shapes whose own figures are above the target values ({method}; the targets "
        "are for the means over the 26 shapes):",
        "",
    ]
    lines += misses or ["- none"]
    lines += [""]
    return lines


def _md_published(published: dict[str, dict[str, float]]) -> list[str]:
    """The means over shapes of the published SEDS figures (none without them)."""
    if not published:
        return []
    pm = {
        m: _mean([p[m] for p in published.values() if m in p])
        for m in ("rmse_train", "rmse_test", "edot_train", "edot_test")
    }
    return [
        f"Published SEDS per-shape means from the given CSV: train {_f(pm['rmse_train'])} / "
        f"test {_f(pm['rmse_test'])}, edot {_f(pm['edot_train'], 3)} / "
        f"{_f(pm['edot_test'], 3)}.",
        "",
    ]


def write_markdown(
    path: Path,
    rows: Sequence[Row],
    summary: Sequence[dict[str, Any]],
    published: dict[str, dict[str, float]],
    wall: float,
    cold: float,
) -> None:
    """Write ``lpvds.md``: the header, the summary, one section per method of
    ``summary``, the published means and the failed fits (``wall``, ``cold`` in s)."""
    lines = _md_header(wall, cold) + _md_summary(summary)
    for s in summary:
        lines += _md_method(rows, s["method"], published)
    lines += _md_published(published)
    errors = [f"- {r.shape} {r.method} seed {r.seed}: {r.error}" for r in rows if r.error]
    if errors:
        lines += ["## Failed fits", "", *errors, ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def write_figures(out: Path, models: dict[tuple[str, str], Any]) -> list[Path]:
    """One grid PNG per LPV-DS method of the seed-0 models (level sets of V)."""
    from vilcli.plots.lyapunov import plot_lyapunov_grid

    paths = []
    for method in dict.fromkeys(m for _, m in models):
        panels = []
        for (shape, m), fit in models.items():
            if m != method:
                continue
            _, tr, _ = _split(shape)
            panels.append((f"{shape} (K={fit.K})", fit, tr.x, tr.starts, tr.xdot))
        path = out / f"lyapunov_{method}.png"
        plot_lyapunov_grid(
            panels,
            path,
            title=f"{method}, seed 0: level sets of V = (x - x*)^T P (x - x*) (blue), "
            "streamlines (grey), training demos (black), samples moving against V (red); mm",
        )
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- driver
def _parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def bench(
    out: Path,
    *,
    shapes: Sequence[str] | None = None,
    methods: Sequence[str] = METHODS,
    seeds: Sequence[int] = tuple(range(10)),
    seds_seeds: Sequence[int] = (0, 1, 2),
    jobs: int = 1,
    published: Path | None = None,
    figure: bool = True,
) -> list[dict[str, Any]]:
    """Run the benchmark into ``out``; return (and print) the summary rows."""
    from vilcli.data.lasa import lasa_names

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    names = list(shapes) if shapes else [n for n in lasa_names() if not n.startswith("Multi")]
    tasks = [
        (sh, m, sd)
        for sh in names
        for m in methods
        for sd in (seds_seeds if m == "seds-mse" else seeds)
    ]
    if jobs > 1:
        import concurrent.futures as cf
        import multiprocessing as mp

        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
            results = list(pool.map(_task, tasks, chunksize=1))
            cold = pool.submit(_cold_import).result()
    else:
        results = [_task(t) for t in tasks]
        cold = _cold_import()
    rows = [r for r, _ in results]
    models = {(r.shape, r.method): f for r, f in results if f is not None}
    write_csv(out / "lpvds.csv", rows)
    summary = summarise(rows)
    pub = read_published(published)
    if figure and models:
        write_figures(out, models)
    wall = time.perf_counter() - t0
    write_markdown(out / "lpvds.md", rows, summary, pub, wall, cold)
    print(f"LPV-DS LASA benchmark: {len(names)} shapes, {len(tasks)} fits, wall {wall:.0f} s")
    for s in summary:
        print(
            f"{s['method']:>11} ({s['seeds']} seeds): rmse_dsopt train "
            f"{_pm(s['train_rmse_dsopt'], s['train_rmse_dsopt_seed_std'], 2)} / test "
            f"{_pm(s['test_rmse_dsopt'], s['test_rmse_dsopt_seed_std'], 2)} mm/s, edot "
            f"{_f(s['train_edot'], 4)} / {_f(s['test_edot'], 4)}, rmse_rms "
            f"{_f(s['train_rmse_rms'])} / {_f(s['test_rmse_rms'])}, K {_f(s['K'], 1)}, "
            f"converged {s['converged']}/{s['rollouts']}, median fit {_f(s['median_fit_s'])} s "
            f"(CPU {_f(s['median_fit_cpu_s'])}), failed {s['failed_fits']}/{s['fits']}, "
            f"uncertified {s['uncertified']}, deterministic {s['deterministic']}"
        )
    for name, p in PUBLISHED_MEANS.items():
        print(f"  published {name}: test {p['test_rmse']} mm/s, edot {p['test_edot']}")
    print(f"wrote {out / 'lpvds.csv'}, {out / 'lpvds.md'}")
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m vilcli.bench.lpvds", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", default="bench-out/lpvds", help="output folder")
    parser.add_argument("--shapes", nargs="+", default=None, help="subset of shapes")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--seeds", default="0-9", help="LPV-DS seeds, e.g. 0-9 or 0,3")
    parser.add_argument("--seds-seeds", default="0-2", help="seds-mse seeds")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--published", default=None, help="ds-opt's per-shape SEDS CSV")
    parser.add_argument("--no-figure", action="store_true", help="skip the PNGs")
    parser.add_argument(
        "--report-only", action="store_true", help="re-render lpvds.md from --out/lpvds.csv"
    )
    args = parser.parse_args(argv)
    from vilcli.errors import VilError

    if args.report_only:
        out = Path(args.out)
        rows = read_csv(out / "lpvds.csv")
        pub = read_published(Path(args.published) if args.published else None)
        write_markdown(out / "lpvds.md", rows, summarise(rows), pub, float("nan"), float("nan"))
        print(f"wrote {out / 'lpvds.md'}")
        return 0
    try:
        bench(
            Path(args.out),
            shapes=args.shapes,
            methods=args.methods,
            seeds=_parse_seeds(args.seeds),
            seds_seeds=_parse_seeds(args.seds_seeds),
            jobs=args.jobs,
            published=Path(args.published) if args.published else None,
            figure=not args.no_figure,
        )
    except VilError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
