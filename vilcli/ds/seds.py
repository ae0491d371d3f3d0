"""SEDS: stable estimator of dynamical systems (Khansari-Zadeh & Billard 2011).

The learner works in *normalised units* (positions and velocities each divided by one
positive scalar, attractor at the origin; see :mod:`vilcli.ds.fit`) and parametrises the
feasible set of SEDS exactly, so every parameter vector is a stable model:

    priors      pi = softmax(w)                                     w (K,)
    means       mu_k^x free                                         (K, d)
    Sigma_k^x   = L_k L_k^T + eps I     L_k lower, log-diagonal     (K, d(d+1)/2)
    A_k         = -(B_k B_k^T + m I) + (S_k - S_k^T)                 B_k lower (K, d(d+1)/2)
                                                                    S_k strictly lower
    Sigma_k^c   = C_k C_k^T + eps I     C_k lower, log-diagonal     (conditional covariance)

so ``A_k + A_k^T = -2 (B_k B_k^T + m I) <= -2 m I`` exactly. The joint Gaussian over
``[x; xdot]`` is then ``mu^xdot = A mu^x``, ``Sigma^{xdot x} = A Sigma^x``,
``Sigma^xdot = A Sigma^x A^T + Sigma^c`` (``b_k = 0``: the equilibrium is the origin), and
its density factorises as ``N(x | mu^x, Sigma^x) N(xdot | A x, Sigma^c)``. ``eps`` is the
covariance floor (``reg_covar``); every SPD matrix >= eps I is reachable.

Objectives (both normalised by the sample count M, gradients derived by hand):

- ``seds-likelihood``: ``J = -(1/M) sum_i log sum_k pi_k N(x_i|.) N(xdot_i|A_k x_i, Sigma^c_k)``
- ``seds-mse``: ``J = (1/M) sum_i |f(x_i) - xdot_i|^2`` with ``f`` the GMR field, plus
  ``lambda`` times the likelihood (``likelihood_weight``, see :class:`Problem`): the MSE alone
  does not determine the position GMM (it sees it only through the responsibilities) nor
  ``Sigma^c``; with ``lambda = 0`` ``Sigma^c`` stays at its initial value.

What is minimised (:class:`Problem`) adds a gauge penalty on the logits and a small interior
barrier on the priors and covariance factors, so that the optimum is an isolated point
(why: :mod:`vilcli.ds.seds_hessian` and the fit's docstring). For ``seds-likelihood`` the
problem evaluates the objective, gradient and Hessian from residuals
(:mod:`vilcli.ds.seds_residual`): the quadratic-feature form below loses up to ten digits
where a component fits its samples exactly, too many for the barrier's curvature; the
feature form stays in use for the likelihood term of ``seds-mse`` (weight 0.1, where it was
measured accurate enough; :func:`likelihood_objective` is also the reference in tests).

The optimiser is a trust-region Newton method with the exact Hessian
(:func:`optimise`). The initial point comes from an EM fit on ``[x; xdot]``:
its priors, position means and covariances, and per component a responsibility-weighted
least-squares ``A_k`` (``xdot ~ A_k x``) under the LMI ``A_k + A_k^T <= -2 m I``, solved
by a small log-det barrier method (:func:`stable_regression`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache, cached_property
from typing import Literal

import numpy as np

from vilcli.ds.gauss import LOG_2PI, softmax_cols
from vilcli.errors import SolverError

Objective = Literal["seds-likelihood", "seds-mse"]
METHODS: tuple[str, ...] = ("seds-likelihood", "seds-mse")


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True, eq=False)
class SEDSParams:
    """SEDS parameters in normalised units (attractor at the origin).

    Attributes:
        priors: (K,) mixing weights.
        mu_x: (K, d) position means.
        cov_x: (K, d, d) position covariances (SPD).
        a: (K, d, d) system matrices, ``a + a^T <= -2 margin I``.
        cov_c: (K, d, d) conditional velocity covariances (SPD).
    """

    priors: np.ndarray
    mu_x: np.ndarray
    cov_x: np.ndarray
    a: np.ndarray
    cov_c: np.ndarray

    @property
    def n_components(self) -> int:
        return int(self.priors.shape[0])

    @property
    def dim(self) -> int:
        return int(self.mu_x.shape[1])


@dataclass(frozen=True)
class Layout:
    """Where each parameter block sits in the flat vector theta.

    Order: logits (K) | means (K d) | L (K t) | B (K t) | S (K s) | [C (K t)], with
    t = d (d + 1) / 2 lower-triangular entries (row-major, ``numpy.tril_indices``) and
    s = d (d - 1) / 2 strictly-lower ones.
    """

    k: int
    d: int
    margin: float
    reg: float
    with_c: bool

    @property
    def n_tri(self) -> int:
        return self.d * (self.d + 1) // 2

    @property
    def n_strict(self) -> int:
        return self.d * (self.d - 1) // 2

    @property
    def sizes(self) -> tuple[int, ...]:
        k, t = self.k, self.n_tri
        base = (k, k * self.d, k * t, k * t, k * self.n_strict)
        return (*base, k * t) if self.with_c else base

    @property
    def size(self) -> int:
        return int(sum(self.sizes))

    def split(self, theta: np.ndarray) -> list[np.ndarray]:
        """The parameter blocks of theta, as views."""
        out, start = [], 0
        for n in self.sizes:
            out.append(theta[start : start + n])
            start += n
        return out


@cache
def _tri_index(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, is-diagonal) of the lower-triangular entries of a d x d matrix."""
    rows, cols = np.tril_indices(d)
    return rows, cols, rows == cols


@cache
def _strict_index(d: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the strictly-lower entries of a d x d matrix."""
    rows, cols = np.tril_indices(d, -1)
    return rows, cols


def _tri_to_mat(vals: np.ndarray, d: int, log_diag: bool) -> np.ndarray:
    """(K, t) lower-triangular entries -> (K, d, d); diagonal entries exponentiated if asked."""
    rows, cols, diag = _tri_index(d)
    v = vals.copy()
    if log_diag:
        v[:, diag] = np.exp(v[:, diag])
    out = np.zeros((vals.shape[0], d, d))
    out[:, rows, cols] = v
    return out


def _mat_grad_to_tri(grad: np.ndarray, mat: np.ndarray, log_diag: bool) -> np.ndarray:
    """Gradient w.r.t. a lower-triangular matrix (K, d, d) -> w.r.t. its (K, t) entries."""
    d = grad.shape[1]
    rows, cols, diag = _tri_index(d)
    g = grad[:, rows, cols].copy()
    if log_diag:
        g[:, diag] = g[:, diag] * mat[:, rows[diag], cols[diag]]
    return g


def _strict_to_mat(vals: np.ndarray, d: int) -> np.ndarray:
    rows, cols = _strict_index(d)
    out = np.zeros((vals.shape[0], d, d))
    out[:, rows, cols] = vals
    return out


@dataclass(frozen=True, eq=False)
class _Decoded:
    """Matrices of one parameter vector and what the objectives need of them."""

    priors: np.ndarray
    mu: np.ndarray
    lx: np.ndarray
    b: np.ndarray
    a: np.ndarray
    cov_x: np.ndarray
    prec_x: np.ndarray  # (K, d, d) Sigma_x^-1
    rinv_x: np.ndarray  # (K, d, d) inverse Cholesky factor of Sigma_x
    logdet_x: np.ndarray
    c: np.ndarray | None
    cov_c: np.ndarray | None
    prec_c: np.ndarray | None
    rinv_c: np.ndarray | None
    logdet_c: np.ndarray | None


def _chol_parts(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(inverse Cholesky factor, precision, log-determinant) of SPD matrices (K, d, d).

    The precision is formed from the inverse of the (triangular) Cholesky factor,
    ``Sigma^-1 = R^-T R^-1``, never by inverting Sigma itself.
    """
    r = np.linalg.cholesky(cov)
    rinv = np.tril(np.linalg.inv(r))
    prec = np.matmul(rinv.transpose(0, 2, 1), rinv)
    logdet = 2.0 * np.sum(np.log(np.diagonal(r, axis1=1, axis2=2)), axis=1)
    return rinv, prec, logdet


def decode(theta: np.ndarray, layout: Layout) -> _Decoded:
    """Build the matrices of a parameter vector (see the module docstring).

    The factors L (and C) are decoded and Cholesky-factored in one stacked batch.
    """
    k, d = layout.k, layout.d
    parts = layout.split(theta)
    w, mu, lx_v, b_v, s_v = parts[:5]
    eye = np.eye(d)[None]
    ew = np.exp(w - np.max(w))
    priors = ew / ew.sum()
    mu = mu.reshape(k, d)
    b = _tri_to_mat(b_v.reshape(k, -1), d, log_diag=False)
    s = _strict_to_mat(s_v.reshape(k, -1), d)
    a = -(np.matmul(b, b.transpose(0, 2, 1)) + layout.margin * eye) + (s - s.transpose(0, 2, 1))
    tri = lx_v.reshape(k, -1)
    if layout.with_c:
        tri = np.vstack([tri, parts[5].reshape(k, -1)])
    fac = _tri_to_mat(tri, d, log_diag=True)  # (K or 2K, d, d): L_k then C_k
    cov = np.matmul(fac, fac.transpose(0, 2, 1)) + layout.reg * eye
    rinv, prec, logdet = _chol_parts(cov)
    c = cov_c = prec_c = rinv_c = logdet_c = None
    if layout.with_c:
        c, cov_c, prec_c, rinv_c, logdet_c = fac[k:], cov[k:], prec[k:], rinv[k:], logdet[k:]
    return _Decoded(
        priors,
        mu,
        fac[:k],
        b,
        a,
        cov[:k],
        prec[:k],
        rinv[:k],
        logdet[:k],
        c,
        cov_c,
        prec_c,
        rinv_c,
        logdet_c,
    )


def to_params(theta: np.ndarray, layout: Layout, cov_c: np.ndarray | None = None) -> SEDSParams:
    """The SEDS parameters of theta (``cov_c`` supplies the conditional covariance when the
    layout does not carry it, as for ``seds-mse``)."""
    dec = decode(theta, layout)
    cc = dec.cov_c if dec.cov_c is not None else cov_c
    if cc is None:
        raise ValueError("cov_c is needed for a layout without C")
    return SEDSParams(dec.priors, dec.mu, dec.cov_x, dec.a, cc)


def _clip_psd(mat: np.ndarray, floor: float) -> np.ndarray:
    """Symmetric matrices (K, d, d) with eigenvalues clipped from below at ``floor``."""
    sym = 0.5 * (mat + np.swapaxes(mat, 1, 2))
    lam, vec = np.linalg.eigh(sym)
    lam = np.maximum(lam, floor)
    return np.matmul(vec * lam[:, None, :], np.swapaxes(vec, 1, 2))


def _lower_factor(psd: np.ndarray) -> np.ndarray:
    """A lower-triangular F with F F^T = psd for PSD (possibly singular) matrices (K, d, d).

    From the eigen-square-root G = V diag(sqrt(lambda)): G^T = Q R gives G G^T = R^T R, and
    R^T is lower triangular.
    """
    sym = 0.5 * (psd + np.swapaxes(psd, 1, 2))
    lam, vec = np.linalg.eigh(sym)
    g = vec * np.sqrt(np.maximum(lam, 0.0))[:, None, :]
    _, r = np.linalg.qr(np.swapaxes(g, 1, 2))
    return np.swapaxes(r, 1, 2)


def encode(params: SEDSParams, layout: Layout) -> np.ndarray:
    """The parameter vector of (approximately) feasible parameters; the inverse of decode.

    Infeasible input is mapped to the nearest feasible point in the sense that the
    symmetric part of ``A`` is clipped to ``<= -margin I`` and covariances to ``>= eps I``
    (with a tiny floor above eps so that log-diagonals stay finite).
    """
    k, d = layout.k, layout.d
    rows, cols, diag = _tri_index(d)
    eye = np.eye(d)[None]
    w = np.log(np.maximum(params.priors, 1e-300))
    w = w - w.mean()

    def chol_entries(cov: np.ndarray) -> np.ndarray:
        scale = max(float(np.max(np.abs(cov))), layout.reg, 1e-300)
        inner = _clip_psd(cov - layout.reg * eye, 1e-9 * scale)
        lmat = np.linalg.cholesky(inner)
        v = lmat[:, rows, cols].copy()
        v[:, diag] = np.log(v[:, diag])
        return v

    sym = 0.5 * (params.a + np.swapaxes(params.a, 1, 2))
    skew = 0.5 * (params.a - np.swapaxes(params.a, 1, 2))
    bb = _clip_psd(-sym - layout.margin * eye, 0.0)
    b = _lower_factor(bb)
    srows, scols = _strict_index(d)
    parts = [
        w,
        params.mu_x.reshape(-1),
        chol_entries(params.cov_x).reshape(-1),
        b[:, rows, cols].reshape(-1),
        skew[:, srows, scols].reshape(-1),
    ]
    if layout.with_c:
        parts.append(chol_entries(params.cov_c).reshape(-1))
    theta = np.concatenate(parts)
    assert theta.shape == (layout.size,), (theta.shape, layout.size, k)
    return theta


# --------------------------------------------------------------------------- objectives
#
# Both objectives need log-densities q_ki of every sample i under every component k. A
# Gaussian log-density is linear in the sufficient statistics of the sample, so with the
# quadratic features phi(z) = [z_a z_b (a <= b), z_a, 1] of z = [x; xdot] (or of x alone):
#
#     q_ki = phi(z_i) . c_k              (one (M, F) @ (F, K) product for all k and i)
#
# and, for any weights W_ki = dJ/dq_ki, the weighted moments sum_i W_ki {1, z_i, z_i z_i^T}
# needed by the gradient are phi^T W (one (F, M) @ (M, K) product). All remaining work is
# on (K, d, d) arrays. In normalised units the cancellation in x^T P x - 2 mu^T P x + ...
# costs a few digits at most (|x| ~ 1, covariances >= reg_covar).


@cache
def _feature_index(dim: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, is-off-diagonal) of the quadratic features of a dim-vector."""
    rows, cols = np.triu_indices(dim)
    return rows, cols, rows != cols


def quadratic_features(z: np.ndarray) -> np.ndarray:
    """(M, F) features [z_a z_b (a <= b, row-major), z_a, 1] of samples z (M, D)."""
    rows, cols, _ = _feature_index(z.shape[1])
    return np.hstack([z[:, rows] * z[:, cols], z, np.ones((z.shape[0], 1))])


def _coefficients(quad: np.ndarray, lin: np.ndarray, const: np.ndarray) -> np.ndarray:
    """(F, K) coefficients of ``-z^T Q z / 2 + lin^T z + const`` per component.

    Args:
        quad: (K, D, D) symmetric Q.
        lin: (K, D).
        const: (K,).
    """
    rows, cols, off = _feature_index(quad.shape[1])
    cq = -0.5 * quad[:, rows, cols] * np.where(off, 2.0, 1.0)[None, :]
    return np.hstack([cq, lin, const[:, None]]).T


@dataclass(frozen=True, eq=False)
class _Moments:
    """Weighted moments sum_i W_ki {1, z_i, z_i z_i^T}: (K,), (K, D), (K, D, D)."""

    s0: np.ndarray
    s1: np.ndarray
    s2: np.ndarray


def _moments(phi: np.ndarray, w: np.ndarray, dim: int) -> _Moments:
    """Moments of weights w (K, M) from features phi (M, F) of D = dim vectors."""
    return _moments_from((w @ phi).T, dim)


def _moments_from(mom: np.ndarray, dim: int) -> _Moments:
    """The moments (s0, s1, s2) held in a (F, K) array in feature order.

    ``mom[f, k] = sum_i W_ki phi_f(z_i)`` is also ``dJ/dc_fk`` for the coefficients c of
    :func:`_coefficients` (``q_ki = phi(z_i) . c_k``), so the chain functions below take
    either.
    """
    rows, cols, _ = _feature_index(dim)
    nq = len(rows)
    s2 = np.zeros((mom.shape[1], dim, dim))
    s2[:, rows, cols] = mom[:nq].T
    s2[:, cols, rows] = mom[:nq].T
    return _Moments(s0=mom[-1], s1=mom[nq : nq + dim].T, s2=s2)


@dataclass(frozen=True, eq=False)
class TrainingData:
    """Normalised training samples: positions ``x`` (M, d), velocities ``v`` (M, d)."""

    x: np.ndarray
    v: np.ndarray

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    @cached_property
    def vt(self) -> np.ndarray:
        """(d, M) contiguous velocities."""
        return np.ascontiguousarray(self.v.T)

    @cached_property
    def xt(self) -> np.ndarray:
        """(d, M) contiguous positions."""
        return np.ascontiguousarray(self.x.T)

    @cached_property
    def phi_xt(self) -> np.ndarray:
        """(F, M) quadratic features of the positions, one sample per column (contiguous)."""
        return np.ascontiguousarray(quadratic_features(self.x).T)

    @cached_property
    def phi_joint_t(self) -> np.ndarray:
        """(F, M) quadratic features of [x; xdot], one sample per column (contiguous)."""
        return np.ascontiguousarray(quadratic_features(np.hstack([self.x, self.v])).T)


def _quad_form(p: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """(K,) mu_k^T P_k mu_k."""
    return np.einsum("ki,kij,kj->k", mu, p, mu)


def _position_coefficients(dec: _Decoded) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Q, lin, const) of ``log pi_k + log N(x | mu_k, Sigma_k^x)`` as a quadratic in x."""
    d = dec.mu.shape[1]
    pmu = np.einsum("kij,kj->ki", dec.prec_x, dec.mu)
    const = (
        _log_priors(dec.priors)
        - 0.5 * np.einsum("ki,ki->k", dec.mu, pmu)
        - 0.5 * (dec.logdet_x + d * LOG_2PI)
    )
    return dec.prec_x, pmu, const


def _position_grads(dec: _Decoded, mom: _Moments) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gradients w.r.t. (logits, means, L entries) from the position moments of
    W_ki = dJ/dq_ki, where ``q_ki = log pi_k + log N(x_i | mu_k, Sigma_k^x) + (terms free of
    these parameters)``.

    With e = x - mu: d log N / d mu = Sigma^-1 e and d log N / d Sigma = (Sigma^-1 e e^T
    Sigma^-1 - Sigma^-1) / 2, d/dL = 2 (d/dSigma) L for Sigma = L L^T + eps I, and
    d log pi_k / d w_j = delta_kj - pi_j.
    """
    mu, nw = dec.mu, mom.s0
    g_w = nw - dec.priors * nw.sum()
    ew = mom.s1 - nw[:, None] * mu  # sum W e
    sw = (
        mom.s2
        - mom.s1[:, :, None] * mu[:, None, :]
        - mu[:, :, None] * mom.s1[:, None, :]
        + nw[:, None, None] * mu[:, :, None] * mu[:, None, :]
    )  # sum W e e^T
    g_mu = np.einsum("kij,kj->ki", dec.prec_x, ew)
    g_cov = 0.5 * (dec.prec_x @ sw @ dec.prec_x) - 0.5 * nw[:, None, None] * dec.prec_x
    g_l = 2.0 * np.matmul(g_cov, dec.lx)
    return g_w, g_mu, _mat_grad_to_tri(g_l, dec.lx, log_diag=True)


def _a_grads(dec: _Decoded, g_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chain dJ/dA (K, d, d) to the B entries and the S entries."""
    d = g_a.shape[1]
    g_b = -np.matmul(g_a + np.swapaxes(g_a, 1, 2), dec.b)
    g_s = g_a - np.swapaxes(g_a, 1, 2)
    srows, scols = _strict_index(d)
    return _mat_grad_to_tri(g_b, dec.b, log_diag=False), g_s[:, srows, scols]


def _log_priors(priors: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(priors)


def joint_coefficients(dec: _Decoded) -> np.ndarray:
    """(F, K) coefficients c of ``q_k(z) = phi(z) . c_k``, the log of
    ``pi_k N(x | mu_k, Sigma_k^x) N(xdot | A_k x, Sigma_k^c)`` as a quadratic in z = [x; xdot].

    The precision of the exponent is [[P_x + A^T P_c A, -A^T P_c], [-P_c A, P_c]] and its
    linear term [P_x mu; 0].
    """
    assert dec.prec_c is not None and dec.logdet_c is not None
    k, d = dec.mu.shape
    p_x, lin_x, const = _position_coefficients(dec)
    a, p_c = dec.a, dec.prec_c
    at_pc = np.matmul(np.swapaxes(a, 1, 2), p_c)  # A^T P_c
    quad = np.empty((k, 2 * d, 2 * d))
    quad[:, :d, :d] = p_x + np.matmul(at_pc, a)
    quad[:, :d, d:] = -at_pc
    quad[:, d:, :d] = -np.swapaxes(at_pc, 1, 2)
    quad[:, d:, d:] = p_c
    lin = np.hstack([lin_x, np.zeros((k, d))])
    const = const - 0.5 * (dec.logdet_c + d * LOG_2PI)
    return _coefficients(quad, lin, const)


def position_coefficients(dec: _Decoded) -> np.ndarray:
    """(F, K) coefficients of ``log pi_k + log N(x | mu_k, Sigma_k^x)`` in the features of x."""
    return _coefficients(*_position_coefficients(dec))


def likelihood_chain(dec: _Decoded, g_c: np.ndarray) -> np.ndarray:
    """The gradient w.r.t. theta of ``J(c(theta))`` given ``g_c = dJ/dc`` (F, K) for the
    coefficients c of :func:`joint_coefficients` (no data needed: the data enter through
    g_c alone).

    With W = dJ/dq and ``r = xdot - A x``: dJ/dA_k = sum_i W_ki (Sigma^c)^-1 r x^T, and
    dJ/dSigma^c as for Sigma^x with r in place of e.
    """
    assert dec.prec_c is not None and dec.c is not None
    d = dec.mu.shape[1]
    mom = _moments_from(g_c, 2 * d)
    a, p_c = dec.a, dec.prec_c
    xx, vx, vv = mom.s2[:, :d, :d], mom.s2[:, d:, :d], mom.s2[:, d:, d:]
    g_w, g_mu, g_l = _position_grads(dec, _Moments(mom.s0, mom.s1[:, :d], xx))
    s_rx = vx - np.matmul(a, xx)  # sum W r x^T
    # sum W r r^T = VV - A XV - VX A^T + A XX A^T
    s_rr = vv - np.matmul(a, np.swapaxes(vx, 1, 2)) - np.matmul(s_rx, np.swapaxes(a, 1, 2))
    g_a = np.matmul(p_c, s_rx)
    g_b, g_s = _a_grads(dec, g_a)
    g_covc = 0.5 * (p_c @ s_rr @ p_c) - 0.5 * mom.s0[:, None, None] * p_c
    g_c2 = _mat_grad_to_tri(2.0 * np.matmul(g_covc, dec.c), dec.c, log_diag=True)
    return np.concatenate([g_w, g_mu.ravel(), g_l.ravel(), g_b.ravel(), g_s.ravel(), g_c2.ravel()])


def likelihood_objective(
    theta: np.ndarray, layout: Layout, data: TrainingData
) -> tuple[float, np.ndarray]:
    """``seds-likelihood``: mean negative log-likelihood of ``[x; xdot]`` and its gradient.

    ``q_ki = log pi_k + log N(x_i | mu_k, Sigma_k^x) + log N(xdot_i | A_k x_i, Sigma_k^c)``
    (:func:`joint_coefficients`), ``J = -(1/M) sum_i logsumexp_k q_ki``, so
    ``dJ/dq_ki = -gamma_ki / M`` and ``dJ/dc_k = sum_i dJ/dq_ki phi(z_i)``.
    """
    dec = decode(theta, layout)
    phi_t = data.phi_joint_t  # (F, M)
    gamma, lse = softmax_cols(joint_coefficients(dec).T @ phi_t)  # (K, M)
    value = -float(np.mean(lse))
    g_c = (phi_t @ gamma.T) * (-1.0 / data.n)
    return value, likelihood_chain(dec, g_c)


def mse_chain(dec: _Decoded, g_cx: np.ndarray, g_a: np.ndarray) -> np.ndarray:
    """The gradient w.r.t. theta (layout without C) of ``J(c^x(theta), A(theta))`` given
    ``g_cx = dJ/dc^x`` (F_x, K) for the position coefficients of
    :func:`position_coefficients` and ``g_a = dJ/dA`` (K, d, d)."""
    d = dec.mu.shape[1]
    g_w, g_mu, g_l = _position_grads(dec, _moments_from(g_cx, d))
    g_b, g_s = _a_grads(dec, g_a)
    return np.concatenate([g_w, g_mu.ravel(), g_l.ravel(), g_b.ravel(), g_s.ravel()])


def mse_terms(
    dec: _Decoded, data: TrainingData
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``seds-mse`` value and its natural-coordinate gradients.

    Works on (rows, M) arrays (one sample per column), so every product runs along the
    long, contiguous sample axis.

    Returns:
        (J, dJ/dc^x (F_x, K), dJ/dA (K, d, d), h (K, M) responsibilities,
        f (d, M) field, one sample per column).
    """
    m, d, k = data.n, dec.mu.shape[1], dec.mu.shape[0]
    xt = data.xt  # (d, M)
    a_flat = dec.a.reshape(k, d * d)
    h, _ = softmax_cols(position_coefficients(dec).T @ data.phi_xt)  # (K, M)
    # f_i = sum_k h_ki A_k x_i = sum_{a,b} (A_ab^T h)_i x_ib
    ha = (a_flat.T @ h).reshape(d, d, m)
    f = np.einsum("abm,bm->am", ha, xt)
    err = f - data.vt
    value = float(np.einsum("am,am->", err, err) / m)
    g = (2.0 / m) * err  # (d, M)
    # g_i^T y_ki = sum_ab g_ia A_kab x_ib
    gx = (g[:, None, :] * xt[None, :, :]).reshape(d * d, m)  # (d d, M)
    gy = a_flat @ gx  # (K, M)
    gf = np.einsum("am,am->m", g, f)
    rho = h * (gy - gf[None, :])  # (K, M) = dJ/dq
    g_cx = data.phi_xt @ rho.T  # (F_x, K)
    g_a = (h @ gx.T).reshape(k, d, d)
    return value, g_cx, g_a, h, f


def mse_objective(
    theta: np.ndarray, layout: Layout, data: TrainingData
) -> tuple[float, np.ndarray]:
    """``seds-mse``: mean squared velocity error of the GMR field and its gradient.

    With h_ki the position responsibilities, y_ki = A_k x_i, f_i = sum_k h_ki y_ki and
    g_i = 2 (f_i - xdot_i) / M: dJ/dA_k = sum_i h_ki g_i x_i^T and
    dJ/dq_ki = h_ki g_i^T (y_ki - f_i) for ``q_ki = log pi_k + log N(x_i | .)``.
    ``theta`` may carry C (a likelihood layout): the MSE does not depend on it.
    """
    lay = layout if not layout.with_c else replace(layout, with_c=False)
    th = theta[: lay.size]
    dec = decode(th, lay)
    value, g_cx, g_a, _, _ = mse_terms(dec, data)
    grad = mse_chain(dec, g_cx, g_a)
    if layout.with_c:
        grad = np.concatenate([grad, np.zeros(layout.size - lay.size)])
    return value, grad


def objective_function(
    method: str, layout: Layout, data: TrainingData
) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
    """theta -> (value, gradient) for ``method``; non-finite values become +inf."""
    base = likelihood_objective if method == "seds-likelihood" else mse_objective

    def fun(theta: np.ndarray) -> tuple[float, np.ndarray]:
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            try:
                val, grad = base(theta, layout, data)
            except np.linalg.LinAlgError:
                return float("inf"), np.zeros_like(theta)
        if not (np.isfinite(val) and np.all(np.isfinite(grad))):
            return float("inf"), np.zeros_like(theta)
        return val, grad

    return fun


# --------------------------------------------------------------------------- initialisation
def stable_regression(xx: np.ndarray, xv: np.ndarray, margin: float) -> tuple[np.ndarray, str]:
    """Per component, ``argmin_A tr(A XX A^T) - 2 tr(A XV)`` s.t. ``A + A^T <= -2 margin I``.

    That is the weighted least-squares fit of ``xdot ~ A x`` with second moments
    ``XX = sum_i w_i x_i x_i^T`` and ``XV = sum_i w_i x_i xdot_i^T`` (both (K, d, d)). A small
    convex problem per component (d^2 unknowns), solved by a log-det barrier method
    (:func:`_stable_regression_barrier`: damped Newton steps on ``f(A) - t log det S(A)``,
    ``S = -(A + A^T) - 2 margin I``, t shrinking 30-fold to 1e-13 of its start); the answer
    is strictly feasible (``S > 0``) and within rounding of the constrained optimum.

    Returns:
        (A (K, d, d), how it was solved: ``"barrier"`` when every centring converged,
        ``"barrier (not converged)"`` otherwise; either way strictly feasible).
    """
    d = xx.shape[1]
    eye = np.eye(d)
    # ridge so that an (almost) empty component still has a well-posed problem
    ridge = 1e-9 * np.maximum(np.trace(xx, axis1=1, axis2=2) / d, 1.0)
    xx = 0.5 * (xx + np.swapaxes(xx, 1, 2)) + ridge[:, None, None] * eye
    a, converged = _stable_regression_barrier(xx, xv, margin)
    return a, "barrier" if converged else "barrier (not converged)"


def project_stable(a: np.ndarray, margin: float) -> np.ndarray:
    """Frobenius projection of (K, d, d) matrices onto ``{A : A + A^T <= -2 margin I}``:
    clip the eigenvalues of the symmetric part at ``-margin``, keep the skew part."""
    sym = 0.5 * (a + np.swapaxes(a, 1, 2))
    skew = 0.5 * (a - np.swapaxes(a, 1, 2))
    lam, vec = np.linalg.eigh(sym)
    lam = np.minimum(lam, -margin)
    return np.matmul(vec * lam[:, None, :], np.swapaxes(vec, 1, 2)) + skew


#: Barrier method of :func:`stable_regression`: the barrier weight starts at
#: ``IP_T0 * tr(XX) / d`` and is divided by ``IP_SHRINK`` after each centring until below
#: ``IP_T_END`` times its start; a centring stops when the Newton decrement is below
#: ``IP_NEWTON_TOL`` times the barrier weight (or at the rounding level of the barrier
#: function), or after ``IP_NEWTON_MAX`` steps.
IP_T0 = 0.1
IP_SHRINK = 30.0
IP_T_END = 1e-13
IP_NEWTON_TOL = 1e-6
IP_NEWTON_MAX = 50


def _barrier_value(
    a: np.ndarray, xx: np.ndarray, xv: np.ndarray, margin: float, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(phi (K,), slack S (K, d, d)) of ``phi = f(A) - t log det S``,
    ``S = -(A + A^T) - 2 margin I``; phi is +inf where S is not positive definite."""
    d = a.shape[1]
    slack = -(a + np.swapaxes(a, 1, 2)) - 2.0 * margin * np.eye(d)[None]
    f = np.einsum("kij,kjl,kil->k", a, xx, a) - 2.0 * np.einsum("kij,kji->k", a, xv)
    lam = np.linalg.eigvalsh(slack)
    ok = lam[:, 0] > 0
    logdet = np.sum(np.log(np.where(ok[:, None], lam, 1.0)), axis=1)
    return np.where(ok, f - t * logdet, np.inf), slack


def _barrier_newton_step(
    a: np.ndarray, xx: np.ndarray, xv: np.ndarray, slack: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(Newton direction (K, d, d), decrement (K,)) of the barrier function at A.

    Gradient ``2 (A XX - XV^T) + 2 t S^-1``; Hessian ``dA -> 2 dA XX + 2 t S^-1 (dA + dA^T)
    S^-1``, assembled on the d^2 unit matrices (row-major vec A).
    """
    k, d, _ = a.shape
    n = d * d
    sinv = np.linalg.inv(slack)
    grad = 2.0 * (np.matmul(a, xx) - np.swapaxes(xv, 1, 2)) + 2.0 * t[:, None, None] * sinv
    basis = np.eye(n).reshape(n, d, d)  # E_j
    sym = basis + np.swapaxes(basis, 1, 2)
    h_f = 2.0 * np.einsum("jab,kbc->kjac", basis, xx)  # 2 E_j XX
    h_b = 2.0 * t[:, None, None, None] * np.einsum("kab,jbc,kcd->kjad", sinv, sym, sinv)
    hess = (h_f + h_b).reshape(k, n, n)  # row j: vec of H[E_j]
    hess = 0.5 * (hess + np.swapaxes(hess, 1, 2))
    tr = np.trace(hess, axis1=1, axis2=2) / n
    hess = hess + 1e-15 * tr[:, None, None] * np.eye(n)[None]
    g = grad.reshape(k, n)
    step = -np.linalg.solve(hess, g[:, :, None])[:, :, 0]
    return step.reshape(k, d, d), -np.einsum("kn,kn->k", g, step)


def _stable_regression_barrier(
    xx: np.ndarray, xv: np.ndarray, margin: float
) -> tuple[np.ndarray, bool]:
    """A log-det barrier method (damped Newton, vectorised over components) for
    :func:`stable_regression`; returns (A strictly feasible (K, d, d), every centring
    converged). Deterministic."""
    d = xx.shape[1]
    a_ls = np.swapaxes(np.linalg.solve(xx, xv), 1, 2)  # XX A^T = XV
    a = project_stable(a_ls, margin + 1.0)  # strictly inside: S >= 2 I
    t0 = IP_T0 * np.trace(xx, axis1=1, axis2=2) / d
    t = t0.copy()
    converged = True
    while True:
        phi, slack = _barrier_value(a, xx, xv, margin, t)
        for _ in range(IP_NEWTON_MAX):
            step, dec = _barrier_newton_step(a, xx, xv, slack, t)
            floor = 1e-14 * (1.0 + np.abs(phi))  # rounding level of phi
            active = dec > np.maximum(IP_NEWTON_TOL * t, floor)
            if not np.any(active):
                break
            alpha = np.where(active, 1.0, 0.0)
            for _ in range(60):  # backtracking: feasible and an Armijo decrease
                cand = a + alpha[:, None, None] * step
                phi_c, slack_c = _barrier_value(cand, xx, xv, margin, t)
                bad = active & ~(phi_c <= phi - 0.25 * alpha * dec + floor)
                if not np.any(bad):
                    break
                alpha = np.where(bad, 0.5 * alpha, alpha)
            keep = active & (phi_c <= phi + floor)
            a = np.where(keep[:, None, None], cand, a)
            phi = np.where(keep, phi_c, phi)
            slack = np.where(keep[:, None, None], slack_c, slack)
        else:
            converged = False
        if np.all(t <= IP_T_END * t0):
            return a, converged
        t = t / IP_SHRINK


def initial_params(
    data: TrainingData,
    priors: np.ndarray,
    means: np.ndarray,
    covariances: np.ndarray,
    resp: np.ndarray,
    margin: float,
    reg: float,
) -> tuple[SEDSParams, str]:
    """Feasible SEDS parameters from an EM fit of ``[x; xdot]``.

    Args:
        data: normalised training samples.
        priors, means, covariances: the EM GMM over ``[x; xdot]`` ((K,), (K, 2d), (K, 2d, 2d)).
        resp: (M, K) its responsibilities on the training samples.
        margin: stability margin m (normalised units).
        reg: covariance floor eps.

    Returns:
        (parameters, how the A_k regression was solved).
    """
    d = data.x.shape[1]
    x, v = data.x, data.v
    nk = resp.sum(axis=0) + 1e-12
    wx = x.T[None, :, :] * resp.T[:, None, :]  # (K, d, M)
    xx = np.matmul(wx, x[None, :, :]) / nk[:, None, None]
    xv = np.matmul(wx, v[None, :, :]) / nk[:, None, None]
    a, how = stable_regression(xx, xv, margin)
    r = v.T[None, :, :] - np.matmul(a, x.T[None, :, :])  # (K, d, M)
    wr = r * resp.T[:, None, :]
    cov_c = np.matmul(wr, np.swapaxes(r, 1, 2)) / nk[:, None, None] + reg * np.eye(d)
    params = SEDSParams(
        priors=np.asarray(priors, dtype=np.float64),
        mu_x=np.asarray(means[:, :d], dtype=np.float64),
        cov_x=np.asarray(covariances[:, :d, :d], dtype=np.float64),
        a=a,
        cov_c=cov_c,
    )
    return params, how


# --------------------------------------------------------------------------- optimisation
@dataclass(frozen=True, eq=False)
class SEDSFit:
    """Outcome of :func:`optimise`.

    Attributes:
        params: the optimised parameters (normalised units, feasible by construction).
        objective: final value of the chosen objective (NLL or MSE, normalised units).
        objective_regularised: final value of what was minimised (:class:`Problem`).
        initial_objective: the chosen objective at the initial point.
        iterations: Newton iterations; evaluations: objective evaluations; hessians:
            Hessian evaluations.
        converged: stopped by the gradient or the rounding test (see
            :mod:`vilcli.ds.newton`).
        hit_iteration_limit: it stopped at ``max_iter``.
        message: why it stopped.
        gradient_max: largest entry of the final gradient (normalised units).
        min_eig, max_eig: extreme eigenvalues of the final scaled Hessian (> 0: a strict,
            isolated minimum).
    """

    params: SEDSParams
    objective: float
    objective_regularised: float
    initial_objective: float
    iterations: int
    evaluations: int
    hessians: int
    converged: bool
    hit_iteration_limit: bool
    message: str
    gradient_max: float
    min_eig: float
    max_eig: float


def optimise(
    method: str,
    init: SEDSParams,
    data: TrainingData,
    *,
    margin: float,
    reg: float,
    likelihood_weight: float = 0.0,
    max_iter: int = 500,
    tol: float = 1e-12,
    gtol: float = 1e-9,
) -> SEDSFit:
    """Minimise a SEDS objective over the exact parametrisation of the feasible set.

    A trust-region Newton method with the exact Hessian (:mod:`vilcli.ds.newton`,
    :mod:`vilcli.ds.seds_hessian`) from the initial point, on the regularised
    :class:`Problem`. It stops on the gradient or when no decrease is left to resolve,
    never on a slow decrease of the objective.

    Args:
        method: ``"seds-likelihood"`` or ``"seds-mse"``.
        init: feasible initial parameters (normalised units).
        data: normalised training samples.
        margin: stability margin m: ``A_k + A_k^T <= -2 m I`` (normalised units).
        reg: covariance floor eps.
        likelihood_weight: lambda of the likelihood term of ``seds-mse`` (0: pure MSE).
        max_iter: Newton iteration limit.
        tol: rounding test: stop after a full Newton step that predicts a decrease below
            ``tol (1 + |J|)``.
        gtol: gradient test (largest entry, normalised units).

    Raises:
        SolverError: the objective is not finite at the initial point, or the optimiser
            failed outright.
    """
    from vilcli.ds.newton import trust_region_newton

    if method not in METHODS:
        raise ValueError(f"unknown SEDS objective {method!r}")
    weight = likelihood_weight if method == "seds-mse" else 0.0
    with_c = method == "seds-likelihood" or weight > 0
    layout = Layout(init.n_components, init.dim, margin, reg, with_c)
    problem = Problem(method, layout, data, weight)
    theta0 = encode(init, layout)
    f0, _ = problem(theta0)
    if not np.isfinite(f0):
        raise SolverError(f"the {method} objective is not finite at the initial point")
    try:
        res = trust_region_newton(
            problem, problem.hessian, theta0, max_iter=max_iter, gtol=gtol, rtol=tol
        )
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"the Newton method failed on the {method} objective: {exc}") from None
    if not np.isfinite(res.fun):
        raise SolverError(f"the optimiser ended at a non-finite {method} objective")
    params = to_params(res.x, layout, cov_c=init.cov_c)
    return SEDSFit(
        params=params,
        objective=float(problem.primary(res.x)),
        objective_regularised=float(res.fun),
        initial_objective=float(problem.primary(theta0)),
        iterations=res.iterations,
        evaluations=res.evaluations,
        hessians=res.hessians,
        converged=res.converged,
        hit_iteration_limit=(not res.converged) and res.iterations >= max_iter,
        message=res.message,
        gradient_max=float(np.max(np.abs(res.grad), initial=0.0)),
        min_eig=res.min_eig,
        max_eig=res.max_eig,
    )


# --------------------------------------------------------------------------- the problem
#: Weight of the softmax gauge penalty ``(sum_k w_k)^2 / 2``: the priors are invariant to a
#: common shift of the logits, which would leave a flat direction in the Hessian; the
#: penalty pins ``sum_k w_k = 0`` and changes nothing else (its gradient is zero there).
GAUGE_WEIGHT = 1.0

#: Weight rho of the interior barrier (per sample, normalised units)
#: ``-rho (sum_k log pi_k + sum_{k,i} log(l_kii^2 / (l_kii^2 + eps)))`` over the diagonal
#: entries l_kii of every factor L_k (and C_k). Where the data want a covariance below its
#: floor (``Sigma = L L^T + eps I`` with ``L L^T -> 0``, e.g. demonstrations that end on one
#: line) or a prior at zero, the objective is flat as a log-diagonal of L (or a logit) goes
#: to -inf, and no optimiser converges there; the barrier puts the optimum at a finite point,
#: ``l^2 ~ 2 rho eps M / n_k`` along such a direction (about 2e-5 eps for a component with
#: 10 % of the data), and vanishes for ``l^2 >> eps`` (it never rewards a wide covariance);
#: it moves a well-determined covariance by a relative ``~2 rho M eps / (n_k l^2)``.
BARRIER_WEIGHT = 1e-6


@dataclass(frozen=True, eq=False)
class Problem:
    """The function the optimiser minimises: a SEDS objective, its regularisers, Hessian.

    ``seds-likelihood``: ``J = NLL + gauge``. ``seds-mse``: ``J = MSE + lambda NLL + gauge``
    with ``lambda = likelihood_weight`` (the layout then carries C). The pure MSE
    (``lambda = 0``) is invariant to adding one quadratic form to every component's
    log-density (a (d (d + 3) / 2 + 1)-dimensional continuum of optima) and leaves the
    system matrix of a component with no data free; the likelihood term removes both.

    Attributes:
        method: ``"seds-likelihood"`` or ``"seds-mse"``.
        layout: parameter layout (with C for the likelihood and for a weighted mse).
        data: normalised training samples.
        likelihood_weight: lambda (seds-mse only).
    """

    method: str
    layout: Layout
    data: TrainingData
    likelihood_weight: float = 0.0
    barrier_weight: float = BARRIER_WEIGHT

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown SEDS objective {self.method!r}")
        want_c = self.method == "seds-likelihood" or self.likelihood_weight > 0
        if self.layout.with_c != want_c:
            raise ValueError("the layout must carry C exactly when the likelihood is used")

    def _raw(self, theta: np.ndarray) -> tuple[float, float, np.ndarray]:
        """(primary objective, total, gradient of the total)."""
        k = self.layout.k
        if self.method == "seds-likelihood":
            from vilcli.ds.seds_residual import likelihood_objective_residual

            primary, grad = likelihood_objective_residual(theta, self.layout, self.data)
            total = primary
        else:
            primary, grad = mse_objective(theta, self.layout, self.data)
            total = primary
            if self.likelihood_weight > 0:
                v2, g2 = likelihood_objective(theta, self.layout, self.data)
                total = primary + self.likelihood_weight * v2
                grad = grad + self.likelihood_weight * g2
        sw = float(np.sum(theta[:k]))
        total += 0.5 * GAUGE_WEIGHT * sw * sw
        grad = grad.copy()
        grad[:k] += GAUGE_WEIGHT * sw
        rho = self.barrier_weight
        if rho > 0:
            w = theta[:k]
            ew = np.exp(w - np.max(w))
            lse = float(np.max(w) + np.log(ew.sum()))
            priors = ew / ew.sum()
            total += -rho * (float(np.sum(w)) - k * lse)
            grad[:k] += -rho * (1.0 - k * priors)
            diag = self._log_diagonal_index()
            value, g_u, _ = _floor_barrier(theta[diag], self.layout.reg)
            total += rho * value
            grad[diag] += rho * g_u
        return primary, total, grad

    def _log_diagonal_index(self) -> np.ndarray:
        """Flat indices of the log-diagonal entries of every L_k (and C_k)."""
        lay = self.layout
        _, _, diag = _tri_index(lay.d)
        offsets = np.concatenate([[0], np.cumsum(lay.sizes)])
        blocks = [2, 5] if lay.with_c else [2]
        out = [
            offsets[b] + lay.n_tri * np.arange(lay.k)[:, None] + np.flatnonzero(diag)[None, :]
            for b in blocks
        ]
        return np.concatenate([o.ravel() for o in out]).astype(np.int64)

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """theta -> (total, gradient); non-finite values become +inf."""
        with np.errstate(over="ignore", invalid="ignore", under="ignore", divide="ignore"):
            try:
                _, val, grad = self._raw(theta)
            except np.linalg.LinAlgError:
                return float("inf"), np.zeros_like(theta)
        if not (np.isfinite(val) and np.all(np.isfinite(grad))):
            return float("inf"), np.zeros_like(theta)
        return val, grad

    def primary(self, theta: np.ndarray) -> float:
        """The objective the user chose (NLL or MSE), without regularisers."""
        with np.errstate(over="ignore", invalid="ignore", under="ignore", divide="ignore"):
            return self._raw(theta)[0]

    def hessian(self, theta: np.ndarray) -> np.ndarray:
        """(n, n) Hessian of the total (see :mod:`vilcli.ds.seds_hessian`)."""
        from vilcli.ds.seds_hessian import composite_hessian, mse_hessian
        from vilcli.ds.seds_residual import likelihood_hessian_residual

        k = self.layout.k
        with np.errstate(over="ignore", invalid="ignore", under="ignore", divide="ignore"):
            if self.method == "seds-likelihood":
                hess = likelihood_hessian_residual(theta, self.layout, self.data)
            elif self.likelihood_weight > 0:
                hess = composite_hessian(theta, self.layout, self.data, self.likelihood_weight)
            else:
                hess = mse_hessian(theta, self.layout, self.data)
            hess[:k, :k] += GAUGE_WEIGHT
            rho = self.barrier_weight
            if rho > 0:
                w = theta[:k]
                ew = np.exp(w - np.max(w))
                priors = ew / ew.sum()
                hess[:k, :k] += rho * k * (np.diag(priors) - np.outer(priors, priors))
                diag = self._log_diagonal_index()
                hess[diag, diag] += rho * _floor_barrier(theta[diag], self.layout.reg)[2]
        return hess


def _floor_barrier(u: np.ndarray, eps: float) -> tuple[float, np.ndarray, np.ndarray]:
    """``sum_i -log(e^{2 u_i} / (e^{2 u_i} + eps))`` of log-diagonal entries u, its gradient
    and its (diagonal) second derivative; evaluated without overflow."""
    # -log(l2 / (l2 + eps)) = log(1 + eps e^{-2u}) = softplus(log eps - 2u)
    z = np.log(eps) - 2.0 * u
    value = float(np.sum(np.logaddexp(0.0, z)))
    sig = np.exp(-np.logaddexp(0.0, -z))  # sigmoid(z) = eps / (l2 + eps)
    return value, -2.0 * sig, 4.0 * sig * (1.0 - sig)
