"""LASA benchmark in the field's own terms: ``vil bench lasa --out DIR``.

ds-opt's protocol (Figueroa & Billard, CoRL 2018), whose results file holds the published
SEDS figures: the 26 single-pattern shapes (no Multi_Models), every 2nd sample,
demonstrations 1-4 train and 5-7 test, velocities from the file, no scaling, 10
repetitions (EM seeds 0-9), K by EM + BIC up to 15, both objectives. Every fitted model is
rolled out from every demonstration start (explicit Euler, dt = 0.01 s) until within 1 mm
of the target or 60 s. Two velocity RMSEs, side by side: ``rmse_dsopt`` (mean
|e_i| / sqrt(d), the published figures' definition) and ``rmse_rms`` (sqrt(mean |e_i|^2),
``vil evaluate``'s). Published figures per shape:
``vilcli/bench/reference/lasa-published-seds.csv`` (source in that folder's README). A
plain implementation (scipy SLSQP, numerical gradients, same data, parametrisation and
start) is timed on a few shapes. Outputs in DIR: ``lasa.csv`` (one row per fit),
``lasa.md`` (summary and per-shape tables beside the published ones); with the ``all7``
protocol also fits on all 7 demonstrations and ``lasa_<method>.png`` (streamlines).

No SEDS model (V = |x - x*|^2) can have a velocity smaller than 0 along the outward radial
direction, so ``sqrt(mean(max(0, x.xdot/|x|)^2))`` over the training samples is a lower
bound of its training ``rmse_rms``; the benchmark reports that bound per shape.
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vilcli.bench import BenchOptions
from vilcli.bench.progress import Progress

if TYPE_CHECKING:
    from vilcli.data.demoset import DemoSet
    from vilcli.ds.fit import FitConfig
    from vilcli.ds.model import DSModel

#: The benchmark's methods: the two SEDS objectives and LPV-DS with a learned (pqlf) or the
#: identity (qlf) Lyapunov matrix (``vil fit --method lpvds --lyapunov ...``).
SEDS_METHODS: tuple[str, ...] = ("seds-likelihood", "seds-mse")
LASA_METHODS: tuple[str, ...] = (*SEDS_METHODS, "lpvds-pqlf", "lpvds-qlf")
LASA_STEP = 2
LASA_TRAIN = (0, 1, 2, 3)
LASA_TEST = (4, 5, 6)
LASA_TOL_MM = 1.0
LASA_DT = 0.01
LASA_MAX_TIME = 60.0
#: Repetitions of the ds-opt protocol: the EM seeds.
LASA_SEEDS: tuple[int, ...] = tuple(range(10))
#: K by EM + BIC up to this bound (ds-opt's protocol).
LASA_MAX_COMPONENTS = 15
#: Shapes on which the plain SLSQP baseline is timed.
LASA_PLAIN_SHAPES: tuple[str, ...] = ("Angle", "Sine", "Worm")
#: Published SEDS figures per shape (ds-opt; see vilcli/bench/reference/README.md).
PUBLISHED_CSV = Path(__file__).resolve().parent / "reference" / "lasa-published-seds.csv"


def published_seds() -> dict[str, dict[str, float]]:
    """Published SEDS figures per LASA shape: K_mean, rmse_train, rmse_test (ds-opt's
    definition, mm/s), edot_train, edot_test, ..."""
    with PUBLISHED_CSV.open(encoding="utf-8") as fh:
        return {
            row["shape"]: {k: float(v) for k, v in row.items() if k != "shape"}
            for row in csv.DictReader(fh)
        }


def lasa_single_pattern(names: Sequence[str]) -> list[str]:
    """The shapes of ds-opt's protocol: all but Multi_Models_*."""
    return [n for n in names if not n.startswith("Multi_Models")]


# --------------------------------------------------------------------------- LASA
@dataclass(frozen=True)
class LasaRow:
    """One fit of one LASA shape (units mm, mm/s, s).

    ``rmse_dsopt_*`` = mean over samples of |e_i| / sqrt(d) (ds-opt's definition, as the
    published table); ``rmse_rms_*`` = sqrt(mean |e_i|^2) (``vil evaluate``'s).
    """

    shape: str
    method: str
    protocol: str  # "split" (train 1-4, test 5-7) or "all7"
    seed: int
    K: int
    components_at_bound: bool
    n_train: int
    rmse_dsopt_train: float
    rmse_dsopt_test: float | None
    rmse_rms_train: float
    rmse_rms_test: float | None
    edot_train: float
    edot_test: float | None
    rmse_rms_lower_bound: float
    n_converged: int
    n_rollouts: int
    max_final_distance: float
    max_time_to_converge: float | None
    fit_time_s: float
    iterations: int
    optimiser_converged: bool
    hit_iteration_limit: bool
    max_sym_eig: float
    stability_margin: float


def subsample(demos: DemoSet, step: int) -> DemoSet:
    """Every ``step``-th sample of each demonstration (first sample kept)."""
    from vilcli.data.demoset import DemoSet

    parts = [np.arange(s.start, s.stop, step) for s in demos.slices()]
    idx = np.concatenate(parts)
    lengths = [len(p) for p in parts]
    assert demos.xdot is not None
    return DemoSet(
        t=demos.t[idx],
        x=demos.x[idx],
        xdot=demos.xdot[idx],
        starts=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        units=demos.units,
        frame=demos.frame,
        names=demos.names,
    )


def radial_rmse_bound(demos: DemoSet) -> float:
    """Lower bound of any SEDS model's velocity RMSE (rms definition) on ``demos``
    [units/s].

    ``x^T f(x) < 0`` for every SEDS model (A_k + A_k^T < 0), so the error at a sample moving
    away from the target is at least its outward radial speed.
    """
    assert demos.xdot is not None
    y = demos.x - demos.attractor()[None, :]
    n = np.linalg.norm(y, axis=1)
    radial = np.zeros(len(n))
    ok = n > 0
    radial[ok] = np.sum(y[ok] * demos.xdot[ok], axis=1) / n[ok]
    return float(np.sqrt(np.mean(np.maximum(radial, 0.0) ** 2)))


def lasa_config(method: str, seed: int, overrides: dict[str, Any] | None = None) -> FitConfig:
    """The FitConfig of the benchmark: the library defaults (K by EM + BIC up to 15, the
    default margin), the seed, and any overrides."""
    from vilcli.ds.fit import FitConfig

    if method.startswith("lpvds-"):  # LPV-DS keeps its own K bound (30, its arc clustering)
        lpv: dict[str, Any] = {"lyapunov": method.removeprefix("lpvds-")}
        lpv.update(overrides or {})
        return FitConfig(method="lpvds", seed=seed, **lpv)
    kw: dict[str, Any] = {"max_components": LASA_MAX_COMPONENTS}
    kw.update(overrides or {})
    return FitConfig(method=method, seed=seed, **kw)  # type: ignore[arg-type]


def _lasa_one(
    shape: str, method: str, protocol: str, seed: int, overrides: dict[str, Any] | None
) -> tuple[LasaRow, DSModel | None]:
    from vilcli.data.lasa import load_lasa
    from vilcli.ds.fit import fit
    from vilcli.ds.metrics import edot, velocity_rmse, velocity_rmse_dsopt

    demos = subsample(load_lasa(shape), LASA_STEP)
    train_idx = list(LASA_TRAIN) if protocol == "split" else list(range(demos.n_demos))
    test_idx = list(LASA_TEST) if protocol == "split" else []
    train = demos.subset(train_idx)
    t0 = time.perf_counter()
    res = fit(train, lasa_config(method, seed, overrides))
    elapsed = time.perf_counter() - t0
    model = res.model
    # one rollout from every demonstration start (train and test)
    roll = model.rollout(demos.start_points(), dt=LASA_DT, tol=LASA_TOL_MM, max_time=LASA_MAX_TIME)
    assert train.xdot is not None
    pred_train = model.velocity(train.x)
    test_d = test_r = test_e = None
    if test_idx:
        test = demos.subset(test_idx)
        assert test.xdot is not None
        pred_test = model.velocity(test.x)
        test_d = velocity_rmse_dsopt(pred_test, test.xdot)
        test_r = velocity_rmse(pred_test, test.xdot)
        test_e = edot(pred_test, test.xdot)
    ttc = roll.time_to_converge[np.isfinite(roll.time_to_converge)]
    row = LasaRow(
        shape=shape,
        method=method,
        protocol=protocol,
        seed=seed,
        K=res.n_components,
        components_at_bound=res.components_at_bound,
        n_train=train.n_samples,
        rmse_dsopt_train=velocity_rmse_dsopt(pred_train, train.xdot),
        rmse_dsopt_test=test_d,
        rmse_rms_train=velocity_rmse(pred_train, train.xdot),
        rmse_rms_test=test_r,
        edot_train=edot(pred_train, train.xdot),
        edot_test=test_e,
        rmse_rms_lower_bound=radial_rmse_bound(train),
        n_converged=int(np.sum(roll.converged)),
        n_rollouts=roll.n_rollouts,
        max_final_distance=float(np.max(roll.final_error)),
        max_time_to_converge=float(np.max(ttc)) if len(ttc) else None,
        fit_time_s=elapsed,
        iterations=res.iterations,
        optimiser_converged=res.converged,
        hit_iteration_limit=res.hit_iteration_limit,
        max_sym_eig=res.max_sym_eig,
        stability_margin=res.stability_margin,
    )
    return row, (model if protocol == "all7" else None)


def _lasa_task(
    task: tuple[str, str, str, int, dict[str, Any] | None],
) -> tuple[LasaRow, DSModel | None]:
    from vilcli.fast.alloc import keep_freed_memory

    keep_freed_memory()  # a spawned worker does not run the CLI's set-up
    return _lasa_one(*task)


def _figure_task(job: tuple[Path, list[str], dict[str, DSModel], str]) -> None:
    write_lasa_figure(*job)


def _mean(values: Sequence[float | None]) -> float:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else float("nan")


def _std(values: Sequence[float | None]) -> float:
    vals = [v for v in values if v is not None]
    return float(np.std(vals)) if len(vals) > 1 else 0.0


#: Figures aggregated by the LASA summary: LasaRow field -> published CSV column.
_LASA_METRICS: dict[str, str | None] = {
    "rmse_dsopt_train": "rmse_train",
    "rmse_dsopt_test": "rmse_test",
    "rmse_rms_train": None,
    "rmse_rms_test": None,
    "edot_train": "edot_train",
    "edot_test": "edot_test",
    "K": "K_mean",
    "fit_time_s": None,
}


def lasa_per_shape(rows: Sequence[LasaRow]) -> list[dict[str, Any]]:
    """Per (method, protocol, shape): the mean and spread (std over seeds) of each figure."""
    out = []
    keys = dict.fromkeys((r.method, r.protocol, r.shape) for r in rows)
    for method, protocol, shape in keys:
        sel = [r for r in rows if (r.method, r.protocol, r.shape) == (method, protocol, shape)]
        entry: dict[str, Any] = {
            "method": method,
            "protocol": protocol,
            "shape": shape,
            "seeds": len(sel),
        }
        for name in _LASA_METRICS:
            vals = [getattr(r, name) for r in sel]
            entry[name] = _mean(vals)
            entry[name + "_sd"] = _std(vals)
        entry["converged_rollouts"] = sum(r.n_converged for r in sel)
        entry["rollouts"] = sum(r.n_rollouts for r in sel)
        entry["optimiser_converged"] = sum(r.optimiser_converged for r in sel)
        entry["at_bound"] = sum(r.components_at_bound for r in sel)
        entry["rmse_rms_lower_bound"] = _mean([r.rmse_rms_lower_bound for r in sel])
        out.append(entry)
    return out


def lasa_summary(rows: Sequence[LasaRow]) -> list[dict[str, Any]]:
    """Per (method, protocol): means over the single-pattern shapes (of the per-shape means
    over seeds) and the spread over seeds (std over seeds of the all-shape mean)."""
    out = []
    for method in dict.fromkeys(r.method for r in rows):
        for protocol in dict.fromkeys(r.protocol for r in rows):
            sel = [
                r
                for r in rows
                if r.method == method
                and r.protocol == protocol
                and not r.shape.startswith("Multi_Models")
            ]
            if not sel:
                continue
            shapes = lasa_per_shape(sel)
            entry: dict[str, Any] = {
                "method": method,
                "protocol": protocol,
                "n_shapes": len(shapes),
                "n_fits": len(sel),
            }
            seeds = sorted({r.seed for r in sel})
            for name in _LASA_METRICS:
                entry[name] = _mean([s[name] for s in shapes])
                per_seed = [_mean([getattr(r, name) for r in sel if r.seed == sd]) for sd in seeds]
                entry[name + "_sd"] = _std(per_seed)
            entry["rmse_rms_lower_bound"] = _mean([s["rmse_rms_lower_bound"] for s in shapes])
            entry["converged_rollouts"] = sum(r.n_converged for r in sel)
            entry["rollouts"] = sum(r.n_rollouts for r in sel)
            entry["max_final_distance"] = max(r.max_final_distance for r in sel)
            entry["optimiser_converged"] = sum(r.optimiser_converged for r in sel)
            entry["hit_iteration_limit"] = sum(r.hit_iteration_limit for r in sel)
            entry["at_bound"] = sum(r.components_at_bound for r in sel)
            times = [r.fit_time_s for r in sel]
            entry["median_fit_time_s"] = float(np.median(times))
            entry["max_fit_time_s"] = float(np.max(times))
            entry["total_fit_time_s"] = float(np.sum(times))
            out.append(entry)
    return out


def format_figure(v: Any, digits: int = 3) -> str:
    """A table cell: ``-`` for None and non-finite floats, yes/no for booleans, floats with
    ``digits`` decimals (shared by the LASA and LPV-DS benchmark tables)."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "-" if not np.isfinite(v) else f"{v:.{digits}f}"
    return str(v)


_fmt = format_figure


def _pm(entry: dict[str, Any], name: str, digits: int = 2) -> str:
    return f"{_fmt(entry[name], digits)} ± {_fmt(entry[name + '_sd'], digits)}"


def write_lasa_csv(path: Path, rows: Sequence[LasaRow]) -> None:
    write_rows_csv(path, rows, LasaRow)


def write_rows_csv(path: Path, rows: Sequence[Any], row_type: type) -> None:
    """One CSV line per dataclass row, the fields of ``row_type`` as the header; None is
    an empty cell (shared by the LASA and LPV-DS benchmarks)."""
    names = [f.name for f in fields(row_type)]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(names)
        for r in rows:
            d = asdict(r)
            w.writerow(["" if d[n] is None else d[n] for n in names])


@dataclass(frozen=True)
class PlainTiming:
    """The plain SLSQP baseline against the library's fit on one shape (seds-mse, seed 0,
    the same K, data, parametrisation and initial point)."""

    shape: str
    K: int
    ours_s: float
    plain_s: float
    ours_objective: float
    plain_objective: float
    plain_iterations: int
    plain_success: bool

    @property
    def ratio(self) -> float:
        return self.plain_s / self.ours_s


def plain_slsqp_fit(
    demos: DemoSet, cfg: FitConfig, max_iter: int = 1000
) -> tuple[float, int, bool]:
    """A plain implementation of the same fit: scipy SLSQP with numerical gradients (2-point
    finite differences) on the same regularised objective, parametrisation (feasible by
    construction, so no explicit constraints) and initial point as :func:`vilcli.ds.fit.fit`.

    Returns:
        (the chosen objective at the end (normalised units), iterations, SLSQP's success).
    """
    from scipy.optimize import minimize

    from vilcli.ds._blas import single_threaded_blas
    from vilcli.ds.fit import prepare
    from vilcli.ds.seds import Layout, Problem, encode

    with single_threaded_blas():
        prep = prepare(demos, cfg)
        weight = cfg.likelihood_weight if cfg.method == "seds-mse" else 0.0
        with_c = cfg.method == "seds-likelihood" or weight > 0
        init = prep.init
        layout = Layout(init.n_components, init.dim, prep.margin_n, cfg.covar_floor(), with_c)
        problem = Problem(cfg.method, layout, prep.data, weight)

        def value(theta: np.ndarray) -> float:
            return problem(theta)[0]

        res = minimize(
            value,
            encode(init, layout),
            method="SLSQP",
            options={"maxiter": max_iter, "ftol": 1e-12},
        )
    return float(problem.primary(res.x)), int(res.nit), bool(res.success)


def time_plain(shapes: Sequence[str]) -> list[PlainTiming]:
    """Time the library's seds-mse fit and the plain SLSQP fit (same K) on each shape."""
    from dataclasses import replace

    from vilcli.data.lasa import load_lasa
    from vilcli.ds.fit import fit

    out = []
    for shape in shapes:
        train = subsample(load_lasa(shape), LASA_STEP).subset(list(LASA_TRAIN))
        cfg = lasa_config("seds-mse", 0)
        t0 = time.perf_counter()
        res = fit(train, cfg)
        ours = time.perf_counter() - t0
        fixed = replace(cfg, components=res.n_components)
        t0 = time.perf_counter()
        obj, nit, ok = plain_slsqp_fit(train, fixed)
        plain = time.perf_counter() - t0
        out.append(
            PlainTiming(
                shape, res.n_components, ours, plain, res.objective_normalised, obj, nit, ok
            )
        )
    return out


def _summary_lines(
    rows: Sequence[LasaRow],
    summary: Sequence[dict[str, Any]],
    pub: dict[str, dict[str, float]],
    wall_s: float,
    jobs: int,
    cpu_s: float | None = None,
) -> list[str]:
    """The protocol, the definitions and the summary table (beside the published means)."""
    pm = {k: float(np.mean([v[k] for v in pub.values()])) for k in next(iter(pub.values()))}
    seeds = sorted({r.seed for r in rows})
    lines = [
        "# LASA benchmark (SEDS), ds-opt's protocol",
        "",
        f"Protocol (Figueroa & Billard 2018, ds-opt): the 26 single-pattern shapes; every "
        f"{LASA_STEP}nd sample; `split` = demonstrations 1-4 train, 5-7 test; velocities from "
        f"the file, no scaling; {len(seeds)} repetitions (seeds {seeds[0]}-{seeds[-1]}); K by "
        f"EM + BIC up to {LASA_MAX_COMPONENTS} (`vilcli.ds.fit`'s choice); the library's "
        "default stability margin (the protocol has none; a SEDS model needs some). "
        f"Rollouts from every demonstration start, Euler dt = {LASA_DT} s, converged = within "
        f"{LASA_TOL_MM} mm of the target before {LASA_MAX_TIME:.0f} s.",
        "",
        "Two velocity RMSEs, not interchangeable: **rmse_dsopt** = mean over samples of "
        "|e_i| / sqrt(d) (ds-opt's definition, the one of the published figures); "
        "**rmse_rms** = sqrt(mean over samples of |e_i|^2) (`vil evaluate`'s). Both in mm/s. "
        "edot = mean |1 - cos| (the same in both). `±`: standard deviation over seeds (per "
        "shape: of the shape's figure; in the summary: of the 26-shape mean).",
        "",
        f"Wall time of the whole benchmark: {wall_s:.1f} s with {jobs} process(es)"
        + (f"; CPU time {cpu_s:.1f} s (all processes)." if cpu_s is not None else "."),
        "",
        "## Summary (26 shapes)",
        "",
        "| method | rmse_dsopt train | rmse_dsopt test | rmse_rms train | rmse_rms test | "
        "edot train | edot test | mean K | K at bound | converged rollouts | optimiser "
        "converged | median fit [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| published SEDS | {pm['rmse_train']:.2f} | {pm['rmse_test']:.2f} | | | "
        f"{pm['edot_train']:.3f} | {pm['edot_test']:.3f} | {pm['K_mean']:.1f} | | | | |",
    ]
    for s in summary:
        lines.append(
            f"| {s['method']} ({s['protocol']}) | {_pm(s, 'rmse_dsopt_train')} | "
            f"{_pm(s, 'rmse_dsopt_test')} | {_pm(s, 'rmse_rms_train')} | "
            f"{_pm(s, 'rmse_rms_test')} | {_pm(s, 'edot_train', 3)} | "
            f"{_pm(s, 'edot_test', 3)} | {_pm(s, 'K', 1)} | {s['at_bound']}/{s['n_fits']} | "
            f"{s['converged_rollouts']}/{s['rollouts']} | "
            f"{s['optimiser_converged']}/{s['n_fits']} | {_fmt(s['median_fit_time_s'], 2)} |"
        )
    return lines


def _plain_lines(plain: Sequence[PlainTiming]) -> list[str]:
    """The table of the plain SLSQP baseline (none without timings)."""
    if not plain:
        return []
    lines = [
        "",
        "## Speed against a plain implementation",
        "",
        "seds-mse, seed 0, the same K, data, parametrisation and initial point; plain = "
        "scipy SLSQP with numerical (2-point) gradients. Objectives in normalised units.",
        "",
        "| shape | K | ours [s] | plain [s] | plain / ours | our objective | plain objective "
        "| plain iterations (success) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t in plain:
        lines.append(
            f"| {t.shape} | {t.K} | {t.ours_s:.2f} | {t.plain_s:.2f} | {t.ratio:.1f} | "
            f"{t.ours_objective:.6f} | {t.plain_objective:.6f} | {t.plain_iterations} "
            f"({'yes' if t.plain_success else 'no'}) |"
        )
    return lines


def _per_shape_lines(
    rows: Sequence[LasaRow], entry: dict[str, Any], pub: dict[str, dict[str, float]]
) -> list[str]:
    """The per-shape table of one (method, protocol) summary entry, published in brackets."""
    method, protocol = entry["method"], entry["protocol"]
    per = [e for e in lasa_per_shape(rows) if e["method"] == method and e["protocol"] == protocol]
    lines = [
        "",
        f"## {method}, {protocol}: per shape (published SEDS in brackets)",
        "",
        "| shape | K | rmse_dsopt train | rmse_dsopt test | rmse_rms train | rmse_rms test | "
        "edot train | edot test | rms bound | fit [s] | rollouts | optimiser |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in per:
        ref = pub.get(e["shape"])

        def br(col: str, digits: int, ref: dict[str, float] | None = ref) -> str:
            return f" ({ref[col]:.{digits}f})" if ref else ""

        lines.append(
            f"| {e['shape']} | {_pm(e, 'K', 1)}{br('K_mean', 1)} | "
            f"{_pm(e, 'rmse_dsopt_train')}{br('rmse_train', 2)} | "
            f"{_pm(e, 'rmse_dsopt_test')}{br('rmse_test', 2)} | "
            f"{_pm(e, 'rmse_rms_train')} | {_pm(e, 'rmse_rms_test')} | "
            f"{_pm(e, 'edot_train', 3)}{br('edot_train', 3)} | "
            f"{_pm(e, 'edot_test', 3)}{br('edot_test', 3)} | "
            f"{_fmt(e['rmse_rms_lower_bound'], 2)} | {_fmt(e['fit_time_s'], 2)} | "
            f"{e['converged_rollouts']}/{e['rollouts']} | "
            f"{e['optimiser_converged']}/{e['seeds']} |"
        )
    return lines


def write_lasa_markdown(
    path: Path,
    rows: Sequence[LasaRow],
    summary: Sequence[dict[str, Any]],
    wall_s: float,
    plain: Sequence[PlainTiming] = (),
    jobs: int = 1,
    cpu_s: float | None = None,
) -> None:
    """``lasa.md``: protocol, summary, plain baseline, one per-shape table per summary row."""
    pub = published_seds()
    lines = _summary_lines(rows, summary, pub, wall_s, jobs, cpu_s) + _plain_lines(plain)
    for entry in summary:
        lines += _per_shape_lines(rows, entry, pub)
    lines += [
        "",
        "rms bound: the rmse_rms no SEDS model can beat (outward radial speed of the training "
        "samples, see `vilcli.bench.lasa.radial_rmse_bound`).",
        "",
    ]
    path.write_text("\n".join(lines), encoding="utf-8")


def write_lasa_figure(
    path: Path, shapes: Sequence[str], models: dict[str, DSModel], method: str
) -> None:
    """All shapes in a grid: demonstrations and the streamlines of each all-7 model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vilcli.data.lasa import load_lasa
    from vilcli.plots.ds import PlaneStyle, draw_plane

    ncol = 6
    nrow = int(np.ceil(len(shapes) / ncol))
    fig, axs = plt.subplots(nrow, ncol, figsize=(3.0 * ncol, 3.0 * nrow), squeeze=False)
    for ax in axs.ravel()[len(shapes) :]:
        ax.set_axis_off()
    for ax, shape in zip(axs.ravel(), shapes, strict=False):
        demos = subsample(load_lasa(shape), LASA_STEP)
        draw_plane(
            ax,
            models[shape],
            demos,
            style=PlaneStyle(
                grid=40,
                density=0.6,
                ellipses=False,
                legend=False,
                labels=False,
                demo_style={"color": "C3", "lw": 1.0},
            ),
        )
        ax.set_title(f"{shape} (K={models[shape].K})", fontsize="small")
        ax.tick_params(labelsize="x-small")
    fig.suptitle(
        f"LASA: demonstrations (red) and {method} streamlines (grey), all 7 demos, axes in mm",
        fontsize="medium",
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


LasaTask = tuple[str, str, str, int, dict[str, Any] | None]
FigureJob = tuple[Path, list[str], dict[str, "DSModel"], str]


def _run_tasks(tasks: Sequence[LasaTask], jobs: int) -> list[tuple[LasaRow, DSModel | None]]:
    """Every (shape, method, protocol, seed, overrides) fit, in ``jobs`` processes."""
    results: list[tuple[LasaRow, DSModel | None] | None] = [None] * len(tasks)
    with Progress(len(tasks), "LASA fits") as bar:
        if jobs > 1:
            import concurrent.futures as cf
            import multiprocessing as mp

            os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
            os.environ.setdefault("OMP_NUM_THREADS", "1")
            with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
                futures = {pool.submit(_lasa_task, t): i for i, t in enumerate(tasks)}
                for fut in cf.as_completed(futures):
                    i = futures[fut]
                    results[i] = fut.result()
                    t = tasks[i]
                    bar.advance(f"{t[0]} {t[1]} seed {t[3]}")
        else:
            for i, t in enumerate(tasks):
                results[i] = _lasa_task(t)
                bar.advance(f"{t[0]} {t[1]} seed {t[3]}")
    return [r for r in results if r is not None]


def _figure_jobs(
    out: Path,
    tasks: Sequence[LasaTask],
    results: Sequence[tuple[LasaRow, DSModel | None]],
    names: list[str],
    methods: Sequence[str],
) -> list[FigureJob]:
    """One streamline figure per method of the all-7 models."""
    jobs_out = []
    for method in methods:
        models = {t[0]: m for t, (_, m) in zip(tasks, results, strict=True) if t[1] == method and m}
        jobs_out.append((out / f"lasa_{method}.png", names, models, method))
    return jobs_out


def _print_lasa(
    n_shapes: int,
    n_fits: int,
    wall: float,
    jobs: int,
    summary: Sequence[dict[str, Any]],
    plain: Sequence[PlainTiming],
    cpu: float | None = None,
) -> None:
    pub = published_seds()
    pm = {k: float(np.mean([v[k] for v in pub.values()])) for k in next(iter(pub.values()))}
    print(
        f"LASA benchmark: {n_shapes} shapes, {n_fits} fits, wall time {wall:.1f} s "
        f"with {jobs} process(es)" + (f", CPU time {cpu:.1f} s" if cpu is not None else "")
    )
    print(
        f"published SEDS ({len(pub)} shapes): rmse_dsopt train {pm['rmse_train']:.2f} / test "
        f"{pm['rmse_test']:.2f} mm/s, edot {pm['edot_train']:.3f} / {pm['edot_test']:.3f}, "
        f"mean K {pm['K_mean']:.1f}"
    )
    for s in summary:
        print(
            f"{s['method']:>16} {s['protocol']:>5}: rmse_dsopt train {_pm(s, 'rmse_dsopt_train')}"
            f" / test {_pm(s, 'rmse_dsopt_test')} mm/s; rmse_rms train "
            f"{_pm(s, 'rmse_rms_train')} / test {_pm(s, 'rmse_rms_test')} mm/s; edot "
            f"{_fmt(s['edot_train'])} / {_fmt(s['edot_test'])}; mean K {s['K']:.1f} "
            f"(at bound {s['at_bound']}/{s['n_fits']}); rollouts converged "
            f"{s['converged_rollouts']}/{s['rollouts']}; optimiser converged "
            f"{s['optimiser_converged']}/{s['n_fits']}; fit time median "
            f"{s['median_fit_time_s']:.2f} s, max {s['max_fit_time_s']:.2f} s"
        )
    _print_lasa_plain(plain)


def _print_lasa_plain(plain: Sequence[PlainTiming]) -> None:
    for pt in plain:
        print(
            f"plain SLSQP (numerical gradients) on {pt.shape}, K={pt.K}: {pt.plain_s:.2f} s vs "
            f"{pt.ours_s:.2f} s ({pt.ratio:.1f}x); objective {pt.plain_objective:.6f} vs "
            f"{pt.ours_objective:.6f}",
            flush=True,
        )


def _cpu_seconds() -> float:
    """CPU time [s] of this process and of its finished children (the worker processes)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def bench_lasa(
    out: Path,
    *,
    methods: Sequence[str] = LASA_METHODS,
    shapes: Sequence[str] | None = None,
    seeds: Sequence[int] = LASA_SEEDS,
    protocols: Sequence[str] = ("split",),
    jobs: int = 1,
    overrides: dict[str, Any] | None = None,
    figure: bool = True,
    plain_shapes: Sequence[str] = LASA_PLAIN_SHAPES,
) -> list[dict[str, Any]]:
    """Run the LASA benchmark into folder ``out``; return the summary rows (also printed).

    Args:
        out: output folder (``lasa.csv``, ``lasa.md``, figures).
        methods: SEDS objectives.
        shapes: shapes (default: the 26 single-pattern ones).
        seeds: repetitions (EM seeds).
        protocols: ``"split"`` (train 1-4, test 5-7) and/or ``"all7"`` (train on all 7;
            a streamline figure per method when ``figure``).
        jobs: worker processes.
        overrides: FitConfig fields to change (e.g. ``{"relative_margin": 0.1}``).
        figure: draw the all-7 figure.
        plain_shapes: shapes on which the plain SLSQP baseline is timed (empty: skip).
    """
    from vilcli.data.lasa import lasa_names

    t_start = time.perf_counter()
    cpu_start = _cpu_seconds()
    out.mkdir(parents=True, exist_ok=True)
    names = list(shapes) if shapes else lasa_single_pattern(lasa_names())
    tasks: list[LasaTask] = [
        (s, m, p, sd, overrides)
        for s in names
        for m in methods
        for p in protocols
        for sd in (seeds if p == "split" else seeds[:1])
    ]
    results = _run_tasks(tasks, jobs)
    if figure and "all7" in protocols:
        for job in _figure_jobs(out, tasks, results, names, methods):
            _figure_task(job)
    wall = time.perf_counter() - t_start
    cpu = _cpu_seconds() - cpu_start
    rows = [r for r, _ in results]
    write_lasa_csv(out / "lasa.csv", rows)  # before the (slow) plain baseline
    summary = lasa_summary(rows)
    _print_lasa(len(names), len(tasks), wall, jobs, summary, [], cpu)
    plain = time_plain(plain_shapes) if plain_shapes else []
    _print_lasa_plain(plain)
    write_lasa_markdown(out / "lasa.md", rows, summary, wall, plain, jobs, cpu)
    print(f"wrote {out / 'lasa.csv'}, {out / 'lasa.md'}")
    return summary


def run(options: BenchOptions) -> list[dict[str, Any]]:
    """``vil bench lasa``: the ds-opt protocol (26 shapes, 10 seeds, both objectives)."""
    return bench_lasa(options.out, jobs=options.jobs)
