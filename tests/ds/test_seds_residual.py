"""The seds-likelihood objective, gradient and Hessian from residuals (vilcli.ds.seds_residual)."""

from __future__ import annotations

import numpy as np
import pytest

from vilcli.ds.seds import (
    BARRIER_WEIGHT,
    Layout,
    Problem,
    SEDSParams,
    TrainingData,
    encode,
    likelihood_objective,
)
from vilcli.ds.seds_hessian import likelihood_hessian
from vilcli.ds.seds_residual import likelihood_hessian_residual, likelihood_objective_residual


def _fd_hessian(problem: Problem, theta: np.ndarray, rel: float) -> np.ndarray:
    n = len(theta)
    hess = np.zeros((n, n))
    for i in range(n):
        h = rel * max(1.0, abs(theta[i]))
        e = np.zeros(n)
        e[i] = h
        hess[:, i] = (problem(theta + e)[1] - problem(theta - e)[1]) / (2 * h)
    return 0.5 * (hess + hess.T)


@pytest.mark.parametrize("d", [2, 3])
def test_residual_form_equals_the_feature_form_on_a_generic_point(d: int) -> None:
    rng = np.random.default_rng(20 + d)
    layout = Layout(k=3, d=d, margin=0.05, reg=1e-3, with_c=True)
    data = TrainingData(rng.normal(size=(80, d)), rng.normal(size=(80, d)))
    theta = rng.normal(size=layout.size) * 0.5
    f1, g1 = likelihood_objective(theta, layout, data)
    f2, g2 = likelihood_objective_residual(theta, layout, data)
    assert f2 == pytest.approx(f1, rel=1e-12)
    np.testing.assert_allclose(g2, g1, rtol=0, atol=1e-10 * np.abs(g1).max())
    h1 = likelihood_hessian(theta, layout, data)
    h2 = likelihood_hessian_residual(theta, layout, data)
    np.testing.assert_allclose(h2, h1, rtol=0, atol=1e-7 * np.abs(h1).max())


def _near_exact_component() -> tuple[Layout, TrainingData, np.ndarray]:
    """Two components; the first owns 6 samples that lie on a line and on xdot = A x with
    |A| ~ 230, its covariances at the floor 1e-6 (as LASA WShape's K = 10 fit has)."""
    rng = np.random.default_rng(3)
    a0 = np.array([[-1.0, -14.0], [-14.0, -232.0]])
    mu0 = np.array([-1.96, 0.12])
    along = np.array([0.999, -0.045])
    x0 = mu0 + np.outer(np.linspace(-0.08, 0.08, 6), along)
    v0 = x0 @ a0.T + 1e-7 * rng.normal(size=x0.shape)
    x1 = rng.normal(size=(120, 2))
    v1 = -x1 + 0.3 * rng.normal(size=x1.shape)
    data = TrainingData(np.vstack([x0, x1]), np.vstack([v0, v1]))
    eye = np.eye(2)
    params = SEDSParams(
        priors=np.array([0.05, 0.95]),
        mu_x=np.vstack([mu0, np.zeros(2)]),
        cov_x=np.stack([1e-6 * eye + 2e-3 * np.outer(along, along), eye]),
        a=np.stack([a0, -eye]),
        cov_c=np.stack([(1e-6 + 3e-9) * eye, 0.1 * eye]),
    )
    layout = Layout(k=2, d=2, margin=0.05, reg=1e-6, with_c=True)
    return layout, data, encode(params, layout)


def test_residual_hessian_is_accurate_where_a_component_fits_its_samples_exactly() -> None:
    layout, data, theta = _near_exact_component()
    problem = Problem("seds-likelihood", layout, data, barrier_weight=BARRIER_WEIGHT)
    hess = problem.hessian(theta)
    ref = _fd_hessian(problem, theta, 1e-6)  # differences of the residual-form gradient
    lam, ref_lam = np.linalg.eigvalsh(hess), np.linalg.eigvalsh(ref)
    # the small (barrier-controlled) eigenvalues are resolved, not swamped by rounding
    np.testing.assert_allclose(lam[:4], ref_lam[:4], rtol=1e-3)
    np.testing.assert_allclose(hess, ref, rtol=0, atol=1e-6 * np.abs(ref).max())
