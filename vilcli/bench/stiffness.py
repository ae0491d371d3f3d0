"""``vil bench stiffness``: K(x), D(x) at one point and at 10^6 points, against numpy.

Each figure is printed with its target ("met" or "missed") and its ratio to the numpy path
measured in the same run (the batched ``numpy.linalg.eigh`` of ``StiffnessField.evaluate``,
at one point and per point), so that it keeps its meaning on another machine. Times of many
points are the best of several repetitions (with the median and the CPU time beside it: the
machine may be shared). The compiled paths are ``at`` (one point, target < 2 us) and ``kd``
(many points, target <= 0.25 s for 10^6 points in 3-D); their largest difference from the
numpy path, relative to s_max (K) and 2 sqrt(s_max) (D), is printed too.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from vilcli.impedance.field import StiffnessField
from vilcli.impedance.mapping import StiffnessParams


def synthetic_field(
    d: int = 3,
    n_components: int = 4,
    seed: int = 0,
    params: StiffnessParams | None = None,
) -> StiffnessField:
    """A random position GMM (means spread over ~[-2, 2]^d, SPD covariances) [m]."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n_components, d, d)) * 0.3
    cov = a @ a.transpose(0, 2, 1) + 0.02 * np.eye(d)
    mu = rng.uniform(-2.0, 2.0, (n_components, d))
    field = StiffnessField(
        priors=rng.uniform(0.5, 1.5, n_components),
        mu_x=mu,
        cov_x=cov,
        attractor=rng.standard_normal(d),
        params=params or StiffnessParams(center="midpoint"),
    )
    return field.with_raw_range(mu + field.attractor)


#: What the issue asks of the compiled paths: ``kd`` on 10^6 points [s], ``at`` per call [us].
KD_TARGET_S = 0.25
AT_TARGET_US = 2.0


def _call_us(fn: Callable[[], Any], calls: int, batch: int = 200) -> tuple[float, float]:
    """(median, best) cost of one call [us], timed in batches of ``batch`` calls (the best
    batch is the figure least disturbed by other work on the machine)."""
    samples = []
    for _ in range(max(calls // batch, 1)):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        samples.append((time.perf_counter() - t0) / batch)
    return float(np.median(samples)) * 1e6, float(np.min(samples)) * 1e6


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[Any, float, float, float]:
    """(last result, median wall [s], best wall [s], CPU time of the process in the best
    repetition [s]) of ``repeats`` calls."""
    walls, cpus, out = [], [], None
    for _ in range(max(repeats, 1)):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    best = int(np.argmin(walls))
    return out, float(np.median(walls)), walls[best], cpus[best]


def _verdict(value: float, target: float) -> str:
    return "met" if value <= target else "missed"


def _bench_dim(
    field: StiffnessField, rng: np.random.Generator, points: int, calls: int, repeats: int
) -> dict[str, float]:
    """The figures of one dimension (see :func:`bench_stiffness`)."""
    d = field.d
    x = rng.uniform(-2.0, 2.0, d) + field.attractor
    xs = rng.uniform(-3.0, 3.0, (points, d)) + field.attractor
    ref_n = min(points, 200_000)  # the numpy path per point, on fewer points (it is slow)
    field.at(x)  # load the compiled kernels before timing
    field.kd(xs[:10])
    at_med, at_best = _call_us(partial(field.at, x), calls)
    one_med, _ = _call_us(partial(field.evaluate, x[None, :]), max(calls // 20, 100), 20)
    (k_fast, d_fast), kd_med, kd_best, kd_cpu = _timed(partial(field.kd, xs), repeats)
    ev, _, ev_best, _ = _timed(partial(field.evaluate, xs[:ref_n]), 1)
    p = field.params
    agree = max(
        float(np.abs(k_fast[:ref_n] - ev.K).max()) / p.s_max,
        float(np.abs(d_fast[:ref_n] - ev.D).max()) / (2.0 * np.sqrt(p.s_max)),
    )
    return {
        f"at_d{d}_us": at_med,
        f"at_d{d}_best_us": at_best,
        f"evaluate_one_d{d}_us": one_med,
        f"kd_d{d}_s": kd_med,
        f"kd_d{d}_best_s": kd_best,
        f"kd_d{d}_cpu_s": kd_cpu,
        f"evaluate_d{d}_us_per_point": ev_best / ref_n * 1e6,
        f"agree_d{d}": agree,
    }


def _report(r: dict[str, float], d: int, points: int, calls: int, repeats: int) -> list[str]:
    """The printed lines of one dimension: each figure, its target, its ratio to numpy."""
    kd_best, per_ev = r[f"kd_d{d}_best_s"], r[f"evaluate_d{d}_us_per_point"]
    per_kd = kd_best / points * 1e6  # [us/point], i.e. [s] for 10^6 points
    at_med, one = r[f"at_d{d}_us"], r[f"evaluate_one_d{d}_us"]
    return [
        f"stiffness d={d} kd() on {points:,} points: {kd_best:.3f} s best of {repeats} "
        f"(median {r[f'kd_d{d}_s']:.3f} s, CPU {r[f'kd_d{d}_cpu_s']:.3f} s), "
        f"{per_kd * 1e3:.0f} ns/point; target 10^6 points <= {KD_TARGET_S} s: "
        f"{_verdict(per_kd, KD_TARGET_S)}; numpy eigh path (evaluate) "
        f"{per_ev * 1e3:.0f} ns/point, ratio {per_kd / per_ev:.3f}",
        f"stiffness d={d} at(): {at_med:.2f} us/call median of {calls} calls (best batch "
        f"{r[f'at_d{d}_best_us']:.2f} us); target < {AT_TARGET_US} us: "
        f"{_verdict(at_med, AT_TARGET_US)}; evaluate() on 1 point {one:.1f} us, ratio "
        f"{at_med / one:.3f}; kd() vs evaluate() largest difference "
        f"{r[f'agree_d{d}']:.1e} of s_max",
    ]


def bench_stiffness(
    points: int = 1_000_000,
    calls: int = 100_000,
    dims: Sequence[int] = (2, 3),
    n_components: int = 4,
    seed: int = 0,
    repeats: int = 5,
    out: Callable[[str], None] = print,
) -> dict[str, float]:
    """Print and return the cost of ``at``, ``kd`` and ``evaluate`` and their agreement.

    Each figure is printed with its target and its ratio to the numpy path
    (``evaluate``: batched ``numpy.linalg.eigh``) measured in the same run. Returns, for
    each d in ``dims``: ``at_d{d}_us`` (median us per call on one point) and
    ``at_d{d}_best_us`` (its best batch), ``evaluate_one_d{d}_us`` (numpy, one point),
    ``kd_d{d}_s``, ``kd_d{d}_best_s`` and ``kd_d{d}_cpu_s`` (median and best wall time of
    ``repeats`` calls on ``points`` points [s], the process's CPU time in the best),
    ``evaluate_d{d}_us_per_point`` (numpy, on up to 200,000 of the points) and
    ``agree_d{d}`` (largest difference kd - evaluate, relative to s_max for K and to
    2 sqrt(s_max) for D).
    """
    rng = np.random.default_rng(seed)
    results: dict[str, float] = {}
    for d in dims:
        r = _bench_dim(synthetic_field(d, n_components, seed), rng, points, calls, repeats)
        results.update(r)
        for line in _report(r, d, points, calls, repeats):
            out(line)
    return results


def run(options: object) -> dict[str, float]:
    """``vil bench stiffness``."""
    return bench_stiffness()
