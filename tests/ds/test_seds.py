"""SEDS: parametrisation, analytic gradients, initialisation and the top-level fit."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

from vilcli.artifacts.store import npz_bytes
from vilcli.data.demoset import DemoSet
from vilcli.ds.fit import DEFAULT_RELATIVE_MARGIN, FitConfig, FitResult, bic_subset, fit
from vilcli.ds.gmr import gmr
from vilcli.ds.model import DSModel
from vilcli.ds.newton import newton_decrement, solve_subproblem, trust_region_newton
from vilcli.ds.seds import (
    METHODS,
    Layout,
    Problem,
    SEDSParams,
    TrainingData,
    decode,
    encode,
    likelihood_objective,
    mse_objective,
    objective_function,
    project_stable,
    stable_regression,
    to_params,
)
from vilcli.errors import ConfigError, InputError


def make_demos(seed: int, n_demos: int = 3, n: int = 40, d: int = 2, scale: float = 1.0) -> DemoSet:
    """Smooth curves from random starts that end at a common target with zero velocity.

    x(s) = x* + (1 - s)^2 (x0 - x*) + s (1 - s)^2 w, s = t / T; xdot analytic.
    """
    rng = np.random.default_rng(seed)
    target = rng.uniform(-1.0, 1.0, d) * scale
    duration = 2.0
    s = np.linspace(0.0, 1.0, n)
    ts, xs, vs = [], [], []
    for _ in range(n_demos):
        start = target + rng.uniform(-1.0, 1.0, d) * scale
        w = rng.normal(size=d) * scale
        x = target + ((1 - s) ** 2)[:, None] * (start - target) + (s * (1 - s) ** 2)[:, None] * w
        dxds = (
            -2 * (1 - s)[:, None] * (start - target) + ((1 - s) ** 2 - 2 * s * (1 - s))[:, None] * w
        )
        ts.append(s * duration)
        xs.append(x)
        vs.append(dxds / duration)
    return DemoSet.from_demos(ts, xs, xdots=vs, units="m")


def random_theta(layout: Layout, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=layout.size) * 0.5


def finite_difference(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]], theta: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    g = np.zeros_like(theta)
    for i in range(len(theta)):
        e = np.zeros_like(theta)
        e[i] = h
        g[i] = (fun(theta + e)[0] - fun(theta - e)[0]) / (2 * h)
    return g


# --------------------------------------------------------------------------- gradients
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("d", [2, 3])
def test_analytic_gradient_matches_finite_differences(method: str, d: int) -> None:
    rng = np.random.default_rng(d)
    layout = Layout(k=3, d=d, margin=0.05, reg=1e-4, with_c=method == "seds-likelihood")
    data = TrainingData(rng.normal(size=(60, d)), rng.normal(size=(60, d)))
    fun = objective_function(method, layout, data)
    for seed in range(2):
        theta = random_theta(layout, seed)
        _, grad = fun(theta)
        num = finite_difference(fun, theta)
        np.testing.assert_allclose(grad, num, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(num).max()))


def _joint(params: SEDSParams) -> tuple[np.ndarray, np.ndarray]:
    a, cx, cc = params.a, params.cov_x, params.cov_c
    mu_v = np.einsum("kij,kj->ki", a, params.mu_x)
    cvx = a @ cx
    cvv = a @ cx @ a.transpose(0, 2, 1) + cc
    top = np.concatenate([cx, cvx.transpose(0, 2, 1)], axis=2)
    bottom = np.concatenate([cvx, cvv], axis=2)
    return np.hstack([params.mu_x, mu_v]), np.concatenate([top, bottom], axis=1)


def test_likelihood_equals_joint_gaussian_mixture() -> None:
    rng = np.random.default_rng(0)
    layout = Layout(k=3, d=2, margin=0.1, reg=1e-3, with_c=True)
    data = TrainingData(rng.normal(size=(50, 2)), rng.normal(size=(50, 2)))
    theta = random_theta(layout, 4)
    params = to_params(theta, layout)
    means, covs = _joint(params)
    z = np.hstack([data.x, data.v])
    dens = sum(
        params.priors[k] * multivariate_normal(means[k], covs[k]).pdf(z) for k in range(layout.k)
    )
    value, _ = likelihood_objective(theta, layout, data)
    assert value == pytest.approx(-float(np.mean(np.log(dens))), rel=1e-9)


def test_mse_equals_gmr_velocity_error() -> None:
    rng = np.random.default_rng(1)
    layout = Layout(k=3, d=2, margin=0.1, reg=1e-3, with_c=False)
    data = TrainingData(rng.normal(size=(50, 2)), rng.normal(size=(50, 2)))
    theta = random_theta(layout, 5)
    params = to_params(theta, layout, cov_c=np.tile(np.eye(2), (3, 1, 1)))
    means, covs = _joint(params)
    pred = gmr(params.priors, means, covs, data.x, [0, 1], [2, 3]).mean
    value, _ = mse_objective(theta, layout, data)
    assert value == pytest.approx(float(np.mean(np.sum((pred - data.v) ** 2, axis=1))), rel=1e-9)


# --------------------------------------------------------------------------- parametrisation
@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    d=st.sampled_from([2, 3]),
    margin=st.floats(1e-3, 2.0),
    spread=st.floats(0.1, 5.0),
)
def test_every_parameter_vector_is_feasible(
    seed: int, d: int, margin: float, spread: float
) -> None:
    layout = Layout(k=4, d=d, margin=margin, reg=1e-6, with_c=True)
    theta = np.random.default_rng(seed).normal(size=layout.size) * spread
    p = to_params(theta, layout)
    lam = np.linalg.eigvalsh(p.a + p.a.transpose(0, 2, 1))
    assert np.all(lam <= -2.0 * margin * (1 - 1e-12) + 1e-12)
    assert np.all(np.linalg.eigvalsh(p.cov_x) > 0) and np.all(np.linalg.eigvalsh(p.cov_c) > 0)
    assert np.all(p.priors >= 0) and p.priors.sum() == pytest.approx(1.0, abs=1e-12)


def test_encode_inverts_decode() -> None:
    layout = Layout(k=3, d=3, margin=0.2, reg=1e-6, with_c=True)
    p = to_params(random_theta(layout, 9), layout)
    q = to_params(encode(p, layout), layout)
    for name in ("priors", "mu_x", "cov_x", "a", "cov_c"):
        np.testing.assert_allclose(getattr(q, name), getattr(p, name), rtol=1e-8, atol=1e-10)
    dec = decode(encode(p, layout), layout)
    np.testing.assert_allclose(dec.a, p.a, atol=1e-10)


def test_encode_clips_infeasible_input_onto_the_constraint_set() -> None:
    layout = Layout(k=1, d=2, margin=0.5, reg=1e-6, with_c=True)
    unstable = SEDSParams(
        priors=np.ones(1),
        mu_x=np.zeros((1, 2)),
        cov_x=np.eye(2)[None],
        a=np.array([[[1.0, 2.0], [0.0, -3.0]]]),
        cov_c=np.eye(2)[None],
    )
    a = to_params(encode(unstable, layout), layout).a
    assert np.linalg.eigvalsh(a + a.transpose(0, 2, 1)).max() <= -1.0 + 1e-12
    np.testing.assert_allclose(a, project_stable(unstable.a, 0.5), atol=1e-10)


def test_project_stable() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(5, 3, 3)) * 3
    p = project_stable(a, 0.1)
    assert np.linalg.eigvalsh(p + p.transpose(0, 2, 1)).max() <= -0.2 + 1e-12
    np.testing.assert_allclose(project_stable(p, 0.1), p, atol=1e-12)  # idempotent
    # skew part untouched
    np.testing.assert_allclose(p - p.transpose(0, 2, 1), a - a.transpose(0, 2, 1), atol=1e-12)


def test_stable_regression_lmi() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(200, 2))
    a_true = np.array([[[0.5, 1.0], [-1.0, -2.0]]])  # symmetric part not negative definite
    v = x @ a_true[0].T + 0.01 * rng.normal(size=x.shape)
    xx = (x.T @ x / len(x))[None]
    xv = (x.T @ v / len(x))[None]
    a, how = stable_regression(xx, xv, 0.05)
    assert how == "barrier"
    assert np.linalg.eigvalsh(a + a.transpose(0, 2, 1)).max() < -0.1  # strictly feasible

    def cost(m: np.ndarray) -> float:
        return float(np.trace(m @ xx[0] @ m.T) - 2 * np.trace(m @ xv[0]))

    a_ls = np.linalg.solve(xx[0], xv[0]).T
    assert cost(a[0]) <= cost(project_stable(a_ls[None], 0.05)[0]) + 1e-6
    # optimal: no feasible point nearby does better (random feasible directions)
    rng2 = np.random.default_rng(5)
    for _ in range(200):
        cand = project_stable(a + 1e-3 * rng2.normal(size=a.shape), 0.05)
        assert cost(a[0]) <= cost(cand[0]) + 1e-12
    # a feasible least-squares solution is returned (almost) unchanged
    stable_true = np.array([[[-1.0, 1.0], [-1.0, -2.0]]])
    v2 = x @ stable_true[0].T
    a2, _ = stable_regression(xx, (x.T @ v2 / len(x))[None], 0.05)
    np.testing.assert_allclose(a2, stable_true, atol=1e-4)


# --------------------------------------------------------------------------- fit
def _check_model(model: DSModel, demos: DemoSet, seed: int) -> None:
    assert model.max_sym_eig() < 0
    for arr in model.to_arrays().values():
        assert np.all(np.isfinite(arr))
    assert np.all(np.linalg.eigvalsh(model.covariances) > 0)
    model.check()
    lo, hi = demos.x.min(axis=0), demos.x.max(axis=0)
    centre, half = (lo + hi) / 2, np.maximum(hi - lo, 1e-3)  # a box twice the data's extent
    starts = centre + np.random.default_rng(seed).uniform(-1, 1, (8, demos.dim)) * half
    roll = model.rollout(starts, dt=0.01, tol=1e-2 * float(half.max()), max_time=200.0)
    assert roll.converged.all(), roll.final_error


@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(
    seed=st.integers(0, 10_000),
    d=st.sampled_from([2, 3]),
    method=st.sampled_from(METHODS),
    scale=st.sampled_from([1e-2, 1.0, 40.0]),
)
def test_fitted_models_are_stable(seed: int, d: int, method: str, scale: float) -> None:
    demos = make_demos(seed, d=d, scale=scale)
    res = fit(demos, FitConfig(method=method, components="auto", max_components=3, max_iter=80))  # type: ignore[arg-type]
    assert isinstance(res, FitResult)
    assert 1 <= res.n_components <= 3 and res.bic is not None and len(res.bic) == 3
    assert res.max_sym_eig <= -2.0 * res.stability_margin * (1 - 1e-6)
    _check_model(res.model, demos, seed)


def test_fit_is_deterministic() -> None:
    demos = make_demos(3, n_demos=3, n=50)
    for method in METHODS:
        cfg = FitConfig(method=method, components=3, max_iter=60)  # type: ignore[arg-type]
        digests = {
            hashlib.sha256(npz_bytes(fit(demos, cfg).model.to_arrays())).hexdigest()
            for _ in range(2)
        }
        assert len(digests) == 1


def test_fit_reports_and_respects_the_margin() -> None:
    demos = make_demos(5)
    res = fit(demos, FitConfig(components=2, max_iter=1, stability_margin=0.3))
    assert res.iterations == 1 and res.hit_iteration_limit and not res.converged
    assert res.stability_margin == 0.3
    assert res.max_sym_eig <= -0.6 * (1 - 1e-9)
    res2 = fit(demos, FitConfig(components=2, max_iter=2000, tol=1e-9))
    assert not res2.hit_iteration_limit and res2.iterations < 2000
    assert res2.objective <= res2.initial_objective
    assert res2.bic is None and res2.n_components == 2
    assert res2.velocity_rmse > 0 and 0 <= res2.edot <= 2
    assert res2.init_solver == "barrier"
    summary = res2.summary()
    assert summary["K"] == 2 and summary["max_sym_eig"] < 0


def test_normalisation_makes_fits_unit_free() -> None:
    # a power-of-two change of units is exact in floating point: the fit must be too
    demos = make_demos(6)
    c = 1024.0
    assert demos.xdot is not None
    scaled = replace(demos, x=demos.x * c, xdot=demos.xdot * c)
    cfg = FitConfig(components=2, max_iter=50)
    a = fit(demos, cfg).model
    b = fit(scaled, cfg).model
    np.testing.assert_array_equal(b.A, a.A)
    np.testing.assert_array_equal(b.means, a.means * c)
    np.testing.assert_array_equal(b.covariances, a.covariances * c * c)
    np.testing.assert_array_equal(b.priors, a.priors)


def test_fit_learns_a_linear_system() -> None:
    # demonstrations of xdot = A x: a K=1 SEDS fit recovers A
    a_true = np.array([[-1.0, 2.0], [-2.0, -1.5]])
    ts, xs, vs = [], [], []
    for start in ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.5]):
        t = np.arange(0, 16, 0.02)  # long enough that the end points are at the target
        x = np.empty((len(t), 2))
        x[0] = start
        for i in range(1, len(t)):
            x[i] = x[i - 1] + 0.02 * a_true @ x[i - 1]
        ts.append(t)
        xs.append(x)
        vs.append(x @ a_true.T)
    demos = DemoSet.from_demos(ts, xs, xdots=vs)
    for method in METHODS:
        res = fit(demos, FitConfig(method=method, components=1, max_iter=500))  # type: ignore[arg-type]
        np.testing.assert_allclose(res.model.A[0], a_true, atol=2e-3)
        assert res.velocity_rmse < 1e-2


def test_bad_input() -> None:
    demos = make_demos(0)
    with pytest.raises(InputError, match="no velocities"):
        fit(replace(demos, xdot=None))
    few = DemoSet.from_demos(
        [np.arange(3.0)], [np.arange(6.0).reshape(3, 2)], xdots=[np.ones((3, 2))]
    )
    with pytest.raises(InputError, match="components"):
        fit(few, FitConfig(components=few.n_samples + 1))
    bad = demos.x.copy()
    bad[3, 1] = np.inf
    with pytest.raises(InputError, match="non-finite"):
        fit(replace(demos, x=bad))
    one = DemoSet.from_demos([np.zeros(1)], [np.ones((1, 2))], xdots=[np.ones((1, 2))])
    with pytest.raises(InputError, match="at least 2 samples"):
        fit(one)
    still = DemoSet.from_demos([np.arange(3.0)], [np.ones((3, 2))], xdots=[np.zeros((3, 2))])
    with pytest.raises(InputError):
        fit(still)
    for kwargs in (
        {"method": "sgd"},
        {"components": 0},
        {"components": "many"},
        {"stability_margin": -1.0},
        {"reg_covar": 0.0},
        {"max_iter": 0},
        {"relative_margin": 0.0},
        {"bic_samples": 1},
        {"bic_samples": -1},
        {"likelihood_weight": -0.1},
        {"likelihood_weight": float("nan")},
    ):
        with pytest.raises(ConfigError) as err:
            FitConfig(**kwargs)
        assert err.value.field == next(iter(kwargs)), kwargs  # named by its field


def test_the_default_margin_depends_on_the_objective() -> None:
    assert FitConfig().margin_fraction() == DEFAULT_RELATIVE_MARGIN["seds-likelihood"] == 0.1
    assert FitConfig(method="seds-mse").margin_fraction() == DEFAULT_RELATIVE_MARGIN["seds-mse"]
    assert FitConfig(method="seds-mse", relative_margin=0.3).margin_fraction() == 0.3
    demos = make_demos(16, n_demos=2, n=30)
    a = fit(demos, FitConfig(method="seds-mse", components=1, max_iter=1))
    b = fit(demos, FitConfig(method="seds-mse", components=1, max_iter=1, relative_margin=0.1))
    assert a.stability_margin == pytest.approx(0.2 * b.stability_margin, rel=1e-12)


def test_importing_the_package_stays_light() -> None:
    code = (
        "import sys, vilcli, vilcli.ds.fit, vilcli.ds.model, vilcli.ds.metrics; "
        "bad = [m for m in ('scipy', 'cvxpy', 'matplotlib') if m in sys.modules]; "
        "assert not bad, bad; "
        "from vilcli.ds.fit import fit, FitConfig, FitResult; from vilcli.ds.model import DSModel; "
        "assert callable(fit) and DSModel.__name__ == 'DSModel'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_seds_fit_runs_without_scipy() -> None:
    """A SEDS fit needs numpy alone: importing scipy.optimize cost a fresh `vil fit` 0.75 s
    (it was imported only to limit a BLAS the fit never calls)."""
    code = (
        "import sys, numpy as np; from vilcli.data.demoset import DemoSet; "
        "from vilcli.ds.fit import fit, FitConfig; "
        "t = np.linspace(0, 1, 40); x = np.stack([1 - t, (1 - t) ** 2], axis=1); "
        "xd = np.gradient(x, t, axis=0); "
        "d = DemoSet(t=t, x=x, xdot=xd, starts=np.array([0, 40]), units='m', frame='world', "
        "names=('a',)); "
        "r = fit(d, FitConfig(method='seds-mse', components=1)); assert r.converged; "
        "r = fit(d, FitConfig(method='seds-likelihood', components=1)); assert r.converged; "
        "bad = [m for m in sys.modules if m == 'scipy' or m.startswith('scipy.')]; "
        "assert not bad, bad[:5]"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --------------------------------------------------------------------------- Hessians
def _fd_hessian(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]], theta: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    n = len(theta)
    hess = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        hess[:, i] = (fun(theta + e)[1] - fun(theta - e)[1]) / (2 * h)
    return 0.5 * (hess + hess.T)


@pytest.mark.parametrize(
    ("method", "weight", "d"),
    [
        ("seds-likelihood", 0.0, 2),
        ("seds-likelihood", 0.0, 3),
        ("seds-mse", 0.0, 2),
        ("seds-mse", 0.0, 3),
        ("seds-mse", 0.3, 2),
        ("seds-mse", 0.3, 3),
    ],
)
def test_problem_gradient_and_hessian_match_finite_differences(
    method: str, weight: float, d: int
) -> None:
    # the objective plus the gauge penalty and the (here strong) interior barrier; the
    # Hessian's data-free part is itself a central difference (relative step 1e-5)
    rng = np.random.default_rng(10 + d)
    with_c = method == "seds-likelihood" or weight > 0
    layout = Layout(k=3, d=d, margin=0.05, reg=1e-3, with_c=with_c)
    data = TrainingData(rng.normal(size=(70, d)), rng.normal(size=(70, d)))
    problem = Problem(method, layout, data, weight, barrier_weight=0.05)
    for seed in range(2):
        theta = random_theta(layout, seed)
        _, grad = problem(theta)
        num = finite_difference(problem, theta)
        np.testing.assert_allclose(grad, num, rtol=1e-5, atol=1e-7 * max(1.0, np.abs(num).max()))
        hess = problem.hessian(theta)
        ref = _fd_hessian(problem, theta)
        np.testing.assert_allclose(hess, ref, rtol=0, atol=1e-6 * np.abs(ref).max())


def test_newton_solves_a_nonconvex_problem_to_rounding() -> None:
    # Rosenbrock (2-D: a single minimum at (1, 1)) from a start where the Hessian is
    # indefinite
    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        f = float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))
        g = np.zeros_like(x)
        g[:-1] = -400.0 * x[:-1] * (x[1:] - x[:-1] ** 2) - 2.0 * (1.0 - x[:-1])
        g[1:] += 200.0 * (x[1:] - x[:-1] ** 2)
        return f, g

    def hess(x: np.ndarray) -> np.ndarray:
        n = len(x)
        h = np.zeros((n, n))
        for i in range(n - 1):
            h[i, i] += 1200.0 * x[i] ** 2 - 400.0 * x[i + 1] + 2.0
            h[i, i + 1] = h[i + 1, i] = -400.0 * x[i]
            h[i + 1, i + 1] += 200.0
        return h

    x0 = np.array([0.0, 1.0])
    assert np.linalg.eigvalsh(hess(x0)).min() < 0
    res = trust_region_newton(fun, hess, x0, max_iter=200, gtol=1e-12)
    assert res.converged and res.iterations < 200
    np.testing.assert_allclose(res.x, 1.0, atol=1e-10)
    again = trust_region_newton(fun, hess, x0, max_iter=200, gtol=1e-12)
    assert again.x.tobytes() == res.x.tobytes() and again.iterations == res.iterations
    short = trust_region_newton(fun, hess, x0, max_iter=3)
    assert short.iterations == 3 and not short.converged


def test_trust_region_step_follows_negative_curvature() -> None:
    # a saddle with the gradient orthogonal to the negative direction: the hard case
    lam = np.array([-2.0, 1.0, 3.0])
    vec = np.eye(3)
    g = np.array([0.0, 1.0, -1.0])
    s, newton = solve_subproblem(lam, vec, g, 2.0)
    assert not newton
    assert np.linalg.norm(s) == pytest.approx(2.0, rel=1e-9)
    assert abs(s[0]) > 1.0  # moved along the negative-curvature direction
    model = g @ s + 0.5 * s @ (lam * s)
    assert model < g @ (-g / 4) + 0.5 * (-g / 4) @ (lam * (-g / 4))  # beats a gradient step
    # convex and inside the region: the Newton step
    s2, newton2 = solve_subproblem(np.array([1.0, 2.0]), np.eye(2), np.array([0.5, -1.0]), 10.0)
    assert newton2
    np.testing.assert_allclose(s2, [-0.5, 0.5])


def test_newton_stops_at_rounding_where_the_hessian_is_singular() -> None:
    # a stiff direction whose gradient cannot go below ~1.3e-7 (x0^2 - 2 is at least
    # 4.4e-16 in floating point) and two directions that are flat at the optimum
    # (r^4, like the factor B_k of a SEDS A_k that loses rank): the Hessian is singular
    # to rounding, so no Newton step is interior; before the flat-direction test the
    # trust region shrank until it collapsed (on each of these starts)
    c = 1e8

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        r2, e = x[1] ** 2 + x[2] ** 2, x[0] * x[0] - 2.0
        g = np.array([2.0 * c * x[0] * e, 4.0 * r2 * x[1], 4.0 * r2 * x[2]])
        return 10.0 + 0.5 * c * e * e + r2 * r2, g

    def hess(x: np.ndarray) -> np.ndarray:
        r2, e = x[1] ** 2 + x[2] ** 2, x[0] * x[0] - 2.0
        h = np.zeros((3, 3))
        h[0, 0] = c * (4.0 * x[0] * x[0] + 2.0 * e)
        h[1:, 1:] = 4.0 * r2 * np.eye(2) + 8.0 * np.outer(x[1:], x[1:])
        return h

    for x0 in ([1.2, 0.3, -0.2], [1.5, 1.0, 0.5], [1.1, -0.7, 0.2]):
        res = trust_region_newton(fun, hess, np.array(x0), max_iter=500)
        assert res.converged, res.message
        assert res.message == "predicted decrease below rounding"
        assert abs(res.x[0] - np.sqrt(2.0)) <= 4e-16
        assert np.hypot(res.x[1], res.x[2]) < 1e-3  # f - f* = r^4 < 1e-12: rounding level
        assert np.abs(res.grad[0]) > 1e-9  # stopped by rounding, not by the gradient test


def test_newton_decrement_floors_flat_curvature_and_refuses_real_negative_curvature() -> None:
    vec = np.eye(3)
    g = np.array([1e-8, 1e-3, 2.0])
    # eigenvalues within 1e-10 of the largest count as 1e-10 * 1e4 = 1e-6
    dec = newton_decrement(np.array([-1e-7, 1e-9, 1e4]), vec, g)
    assert dec == pytest.approx(0.5 * (1e-16 / 1e-6 + 1e-6 / 1e-6 + 4.0 / 1e4), rel=1e-12)
    assert newton_decrement(np.array([-1e-5, 1.0, 1e4]), vec, g) == np.inf


# --------------------------------------------------------------------------- well-determined fits
def _field_change(a: DSModel, b: DSModel, x: np.ndarray) -> float:
    va, vb = a.velocity(x), b.velocity(x)
    return float(np.max(np.abs(va - vb)) / np.max(np.abs(va)))


@pytest.mark.parametrize("method", METHODS)
def test_perturbing_the_positions_by_1e12_moves_the_fit_by_less_than_1e6(method: str) -> None:
    demos = make_demos(11, n_demos=3, n=40)
    cfg = FitConfig(method=method, components=3)  # type: ignore[arg-type]
    ref = fit(demos, cfg)
    assert ref.converged and ref.hessian_min_eig > 0 and ref.gradient_max < 1e-6
    rng = np.random.default_rng(0)
    for _ in range(2):
        x = demos.x * (1.0 + 1e-12 * rng.uniform(-1.0, 1.0, demos.x.shape))
        res = fit(replace(demos, x=x), cfg)
        assert _field_change(ref.model, res.model, demos.x) < 1e-6
        np.testing.assert_allclose(res.model.cov_x, ref.model.cov_x, rtol=1e-6, atol=0)


def test_the_old_stopping_rule_is_gone() -> None:
    # the fit converges on its gradient (not on a slow decrease), well within max_iter
    demos = make_demos(12, n_demos=3, n=50)
    for method in METHODS:
        res = fit(demos, FitConfig(method=method, components=2))  # type: ignore[arg-type]
        assert res.converged and not res.hit_iteration_limit
        assert res.iterations < FitConfig().max_iter // 2
        assert res.message in ("gradient below gtol", "predicted decrease below rounding")


def test_the_mse_objective_alone_has_a_gauge_the_likelihood_term_removes() -> None:
    # adding one quadratic form to every component's log-density leaves the MSE unchanged
    rng = np.random.default_rng(3)
    layout = Layout(k=3, d=2, margin=0.1, reg=1e-3, with_c=False)
    data = TrainingData(rng.normal(size=(60, 2)), rng.normal(size=(60, 2)))
    theta = random_theta(layout, 1)
    p = to_params(theta, layout, cov_c=np.tile(np.eye(2), (3, 1, 1)))
    q = np.array([[0.3, 0.1], [0.1, 0.2]])  # added precision
    prec = np.linalg.inv(p.cov_x) + q
    cov2 = np.linalg.inv(prec)
    mu2 = np.einsum("kij,kjl,kl->ki", cov2, np.linalg.inv(p.cov_x), p.mu_x)

    # priors absorb the change of the normalising constants
    def log_const(mu: np.ndarray, cov: np.ndarray) -> np.ndarray:
        pr = np.linalg.inv(cov)
        return -0.5 * np.einsum("ki,kij,kj->k", mu, pr, mu) - 0.5 * np.log(np.linalg.det(cov))

    logw = np.log(p.priors) + log_const(p.mu_x, p.cov_x) - log_const(mu2, cov2)
    pri2 = np.exp(logw - logw.max())
    p2 = SEDSParams(pri2 / pri2.sum(), mu2, cov2, p.a, p.cov_c)
    theta2 = encode(p2, layout)
    assert np.linalg.norm(theta2 - theta) > 0.1
    assert mse_objective(theta2, layout, data)[0] == pytest.approx(
        mse_objective(theta, layout, data)[0], rel=1e-10
    )
    lay_c = Layout(k=3, d=2, margin=0.1, reg=1e-3, with_c=True)
    a = encode(p, lay_c)
    b = encode(p2, lay_c)
    assert (
        abs(likelihood_objective(a, lay_c, data)[0] - likelihood_objective(b, lay_c, data)[0])
        > 1e-3
    )


def test_blas_threads_do_not_change_the_fit() -> None:
    from vilcli.ds._blas import blas_threads, current_threads

    demos = make_demos(13, n_demos=3, n=60)
    cfg = FitConfig(components=2)
    one = fit(demos, cfg)
    with blas_threads(2):
        assert max(current_threads()) == 2  # numpy's and scipy's (SCS bundles its own)
        two = fit(demos, cfg)
    assert _field_change(one.model, two.model, demos.x) < 1e-9


def test_k_at_the_upper_bound_is_flagged() -> None:
    demos = make_demos(14, n_demos=4, n=60)
    res = fit(demos, FitConfig(components="auto", max_components=1))
    assert res.n_components == 1 and not res.components_at_bound  # K = 1 is no choice
    res2 = fit(demos, FitConfig(components="auto", max_components=2, bic_samples=0))
    if res2.n_components == 2:
        assert res2.components_at_bound and any("largest K tried" in w for w in res2.warnings)
    else:
        assert not res2.components_at_bound


def test_bic_runs_on_a_fixed_number_of_samples_per_demonstration() -> None:
    demos = make_demos(15, n_demos=3, n=40)
    idx = bic_subset(demos, 10)
    assert len(idx) == 30
    for sl in demos.slices():
        inside = idx[(idx >= sl.start) & (idx < sl.stop)]
        assert len(inside) == 10 and inside[0] == sl.start and inside[-1] == sl.stop - 1
    assert len(bic_subset(demos, 0)) == demos.n_samples
    # the BIC choice does not depend on the sampling rate: every sample twice (twice the
    # rate, the same curves) gives the same K
    ts, xs, vs = [], [], []
    for sl in demos.slices():
        t = demos.t[sl]
        tt = np.sort(np.concatenate([t, 0.5 * (t[:-1] + t[1:])]))
        ts.append(tt)
        assert demos.xdot is not None
        xs.append(np.stack([np.interp(tt, t, demos.x[sl][:, j]) for j in range(2)], axis=1))
        vs.append(np.stack([np.interp(tt, t, demos.xdot[sl][:, j]) for j in range(2)], axis=1))
    dense = DemoSet.from_demos(ts, xs, xdots=vs)
    cfg = FitConfig(components="auto", max_components=5, max_iter=1)
    assert fit(dense, cfg).n_components == fit(demos, cfg).n_components
