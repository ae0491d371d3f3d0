"""The ``seds-likelihood`` objective, its gradient and Hessian from residuals.

:func:`vilcli.ds.seds.likelihood_objective` writes each component's joint log-density as
``phi(z) . c_k`` in quadratic features of ``z = [x; xdot]``. That is fast, but the
coefficients hold ``A^T P_c A`` and cancel to the small residual ``r = xdot - A x``: where a
component fits its samples almost exactly (``Sigma^c`` at its floor eps, ``|A|`` large;
e.g. LASA WShape, K = 10: ``|A| ~ 230``, ``P_c ~ 1e6``, coefficients ~5e10) the objective
carries rounding errors of ~1e-10 and the natural-coordinate Hessian
(:mod:`vilcli.ds.seds_hessian`) errors of ~0.1, against the barrier-controlled curvature
of ~1e-6 that makes the optimum isolated: it shows a spurious negative eigenvalue, the
trust region collapses, and where the fit stops depends on rounding.

Here every quantity is formed from the residuals ``e = x - mu_k`` and ``r = xdot - A_k x``
and their weighted moments, never from expanded quadratic forms:

    q_ki = log pi_k - (e^T P_x e + r^T P_c r) / 2 - (log det Sigma^x + log det Sigma^c) / 2
           - d log(2 pi),         J = -(1/M) sum_i lse_k q_ki.

Hessian: with gamma the responsibilities and ``a_i = sum_k gamma_ki grad q_ki``,

    M H = sum_i a_i a_i^T - sum_{i,k} gamma_ki (grad q_ki grad q_ki^T + hess q_ki).

The per-sample gradients ``grad q_ki`` are analytic (logits: ``e_k - pi``; component k's own
coordinates: below). ``sum_i gamma_ki hess q_ki`` is the Hessian of a weighted Gaussian
log-likelihood in component k's own coordinates: analytic for the logits, and for the
rest central differences of its gradient as a function of the parameters with the weighted
moments of the residuals *at theta* held fixed and moved exactly (``e' = e - dmu``,
``r' = r - dA x``), so the differences see no cancellation and no data.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vilcli.ds.gauss import LOG_2PI, softmax_cols
from vilcli.ds.seds import (
    Layout,
    TrainingData,
    _a_grads,
    _Decoded,
    _log_priors,
    _mat_grad_to_tri,
    _strict_index,
    _tri_index,
    decode,
)
from vilcli.ds.seds_hessian import _from_local, local_index, perturbed_copies


@dataclass(frozen=True, eq=False)
class _Residuals:
    """Residuals of every sample under every component, one sample per column (K, d, M):
    ``e = x - mu``, ``r = xdot - A x``, ``pe = P_x e``, ``pr = P_c r``; log-densities q
    (K, M)."""

    e: np.ndarray
    r: np.ndarray
    pe: np.ndarray
    pr: np.ndarray
    q: np.ndarray


def residuals(dec: _Decoded, data: TrainingData) -> _Residuals:
    """The residuals and log-densities of the data under decoded parameters (with C)."""
    assert dec.prec_c is not None and dec.logdet_c is not None
    xt = data.xt  # (d, M)
    d = xt.shape[0]
    e = xt[None, :, :] - dec.mu[:, :, None]
    r = data.vt[None, :, :] - np.matmul(dec.a, xt)
    pe = np.matmul(dec.prec_x, e)
    pr = np.matmul(dec.prec_c, r)
    quad = np.einsum("kam,kam->km", e, pe) + np.einsum("kam,kam->km", r, pr)
    const = _log_priors(dec.priors) - 0.5 * (dec.logdet_x + dec.logdet_c + 2 * d * LOG_2PI)
    return _Residuals(e, r, pe, pr, const[:, None] - 0.5 * quad)


def _own_grads(
    dec: _Decoded,
    s0: np.ndarray,
    s_pe: np.ndarray,
    s_pepe: np.ndarray,
    s_prx: np.ndarray,
    s_prpr: np.ndarray,
) -> np.ndarray:
    """Gradient of ``sum_i w_ki q_ki`` w.r.t. each component's own coordinates (K, n_loc)
    (order mu | L | B | S | C) from the weighted moments ``s0 = sum w``, ``sum w P_x e``,
    ``sum w P_x e e^T P_x``, ``sum w P_c r x^T``, ``sum w P_c r r^T P_c``."""
    assert dec.c is not None and dec.prec_c is not None
    k = s0.shape[0]
    g_covx = 0.5 * (s_pepe - s0[:, None, None] * dec.prec_x)
    g_l = _mat_grad_to_tri(2.0 * np.matmul(g_covx, dec.lx), dec.lx, log_diag=True)
    g_b, g_s = _a_grads(dec, s_prx)
    g_covc = 0.5 * (s_prpr - s0[:, None, None] * dec.prec_c)
    g_c = _mat_grad_to_tri(2.0 * np.matmul(g_covc, dec.c), dec.c, log_diag=True)
    return np.hstack([s_pe, g_l, g_b, g_s.reshape(k, -1), g_c])


def _wsum(w: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(K, d, d) ``sum_i w_ki u_ki v_ki^T`` for weights w (K, M) and u, v (K or 1, d, M)."""
    return np.matmul(u * w[:, None, :], np.swapaxes(v, 1, 2))


def likelihood_objective_residual(
    theta: np.ndarray, layout: Layout, data: TrainingData
) -> tuple[float, np.ndarray]:
    """``seds-likelihood``: the mean negative log-likelihood and its gradient (n,), from
    residuals (same value as :func:`vilcli.ds.seds.likelihood_objective` up to its
    rounding)."""
    dec = decode(theta, layout)
    res = residuals(dec, data)
    gamma, lse = softmax_cols(res.q)
    w = gamma * (-1.0 / data.n)  # dJ/dq
    s0 = w.sum(axis=1)
    g_w = s0 - dec.priors * s0.sum()
    own = _own_grads(
        dec,
        s0,
        np.einsum("km,kam->ka", w, res.pe),
        _wsum(w, res.pe, res.pe),
        _wsum(w, res.pr, data.xt[None]),
        _wsum(w, res.pr, res.pr),
    )
    return -float(np.mean(lse)), np.concatenate([g_w, _from_local_blocks(own, layout)])


def _from_local_blocks(own: np.ndarray, layout: Layout) -> np.ndarray:
    """Flat theta order (without the logits) of per-component coordinates (K, n_loc)."""
    return _from_local(np.zeros(0), own, replace(layout, k=own.shape[0]))


def _outer_tri(u: np.ndarray, w: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Entries (rows, cols) of the per-sample outer products ``u w^T`` of (K, d, M) arrays:
    (K, t, M)."""
    return u[:, rows, :] * w[:, cols, :]


def _factor_rows(
    p: np.ndarray,
    fac: np.ndarray,
    prec: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    diag: np.ndarray,
) -> np.ndarray:
    """Per-sample ``(p p^T - P) F`` at the lower-triangular entries, log-diagonal scaled:
    the gradient of q w.r.t. the entries of a factor F (``Sigma = F F^T + eps I``) for
    ``p = P e`` (K, d, M); (K, t, M)."""
    pf = np.matmul(np.swapaxes(fac, 1, 2), p)  # F^T p_i: (K, d, M)
    out = _outer_tri(p, pf, rows, cols) - np.matmul(prec, fac)[:, rows, cols, None]
    out[:, diag, :] *= fac[:, rows[diag], cols[diag], None]
    return out


def sample_gradients(dec: _Decoded, res: _Residuals, xt: np.ndarray) -> np.ndarray:
    """(K, n_loc, M) gradients of q_ki w.r.t. component k's own coordinates, for positions
    xt (d, M).

    ``dq/dmu = P_x e``, ``dq/dL = (P_x e e^T P_x - P_x) L``, ``dq/dA = P_c r x^T`` (chained to
    B and S as :func:`vilcli.ds.seds._a_grads`), ``dq/dC = (P_c r r^T P_c - P_c) C``; every
    outer product formed at the entries needed only.
    """
    assert dec.c is not None and dec.prec_c is not None
    d = xt.shape[0]
    rows, cols, diag = _tri_index(d)
    srows, scols = _strict_index(d)
    g_l = _factor_rows(res.pe, dec.lx, dec.prec_x, rows, cols, diag)
    g_c = _factor_rows(res.pr, dec.c, dec.prec_c, rows, cols, diag)
    # -(G + G^T) B with G = pr x^T: -(pr (x^T B) + x (pr^T B))
    bt = np.swapaxes(dec.b, 1, 2)
    xb = np.matmul(bt, xt)  # B^T x_i: (K, d, M)
    prb = np.matmul(bt, res.pr)
    g_b = -(_outer_tri(res.pr, xb, rows, cols) + _outer_tri(xt[None], prb, rows, cols))
    g_s = res.pr[:, srows, :] * xt[None, scols, :] - res.pr[:, scols, :] * xt[None, srows, :]
    return np.concatenate([res.pe, g_l, g_b, g_s, g_c], axis=1)


@dataclass(frozen=True, eq=False)
class _Moments:
    """Weighted moments of the residuals at theta (weights gamma (K, M)): ``s0 = sum g``
    (K,), ``se = sum g e`` (K, d), ``see = sum g e e^T``, ``sxx = sum g x x^T``,
    ``srx = sum g r x^T``, ``srr = sum g r r^T`` (K, d, d)."""

    s0: np.ndarray
    se: np.ndarray
    see: np.ndarray
    sxx: np.ndarray
    srx: np.ndarray
    srr: np.ndarray

    def tile(self, n: int) -> _Moments:
        """The moments of n stacked copies of the components (n K, ...)."""
        return _Moments(
            *(
                np.tile(a, (n,) + (1,) * (a.ndim - 1))
                for a in (self.s0, self.se, self.see, self.sxx, self.srx, self.srr)
            )
        )


def _moments(res: _Residuals, gamma: np.ndarray, xt: np.ndarray) -> _Moments:
    x1 = xt[None]  # (1, d, M)
    return _Moments(
        s0=gamma.sum(axis=1),
        se=np.einsum("km,kam->ka", gamma, res.e),
        see=_wsum(gamma, res.e, res.e),
        sxx=_wsum(gamma, x1, x1),
        srx=_wsum(gamma, res.r, x1),
        srr=_wsum(gamma, res.r, res.r),
    )


def _moved_grads(dec: _Decoded, mom: _Moments, dmu: np.ndarray, da: np.ndarray) -> np.ndarray:
    """:func:`_own_grads` of parameters ``dec`` whose means and system matrices differ by
    ``dmu`` (K, d) and ``da`` (K, d, d) from those the moments ``mom`` were taken at:
    ``e' = e - dmu``, ``r' = r - dA x`` moved exactly."""
    assert dec.prec_c is not None
    t = np.swapaxes
    s0 = mom.s0
    se = mom.se - s0[:, None] * dmu
    see = (
        mom.see
        - mom.se[:, :, None] * dmu[:, None, :]
        - dmu[:, :, None] * mom.se[:, None, :]
        + s0[:, None, None] * dmu[:, :, None] * dmu[:, None, :]
    )
    srx = mom.srx - np.matmul(da, mom.sxx)
    srr = (
        mom.srr
        - np.matmul(da, t(mom.srx, 1, 2))
        - np.matmul(mom.srx, t(da, 1, 2))
        + np.matmul(np.matmul(da, mom.sxx), t(da, 1, 2))
    )
    px, pc = dec.prec_x, dec.prec_c
    return _own_grads(
        dec,
        s0,
        np.einsum("kab,kb->ka", px, se),
        np.matmul(np.matmul(px, see), px),
        np.matmul(pc, srx),
        np.matmul(np.matmul(pc, srr), pc),
    )


def _own_hessians(theta: np.ndarray, layout: Layout, dec: _Decoded, mom: _Moments) -> np.ndarray:
    """(K, n_loc, n_loc) ``sum_i gamma_ki hess q_ki`` in each component's own coordinates:
    central differences of :func:`_moved_grads`, all 2 n_loc perturbed copies of every
    component in one call (as :func:`vilcli.ds.seds_hessian.chain_terms`)."""
    k = layout.k
    n_loc = local_index(layout).shape[1]
    pert, _, step = perturbed_copies(theta, layout)
    dmu = pert.mu - np.tile(dec.mu, (2 * n_loc, 1))
    da = pert.a - np.tile(dec.a, (2 * n_loc, 1, 1))
    grads = _moved_grads(pert, mom.tile(2 * n_loc), dmu, da).reshape(2 * n_loc, k, n_loc)
    dgrad = (grads[0::2] - grads[1::2]) / (2.0 * step.T[:, :, None])  # (j, K, i)
    out = np.transpose(dgrad, (1, 2, 0))
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def likelihood_hessian_residual(
    theta: np.ndarray, layout: Layout, data: TrainingData
) -> np.ndarray:
    """(n, n) Hessian of :func:`likelihood_objective_residual` (module docstring)."""
    dec = decode(theta, layout)
    res = residuals(dec, data)
    gamma, _ = softmax_cols(res.q)
    m, k, n = data.n, layout.k, layout.size
    pri = dec.priors
    grads = sample_gradients(dec, res, data.xt)  # (K, n_loc, M)
    idx = local_index(layout)
    weighted = gamma[:, None, :] * grads
    amat = np.empty((n, m))  # a_i as columns
    amat[:k] = gamma - pri[:, None]
    for c in range(k):
        amat[idx[c]] = weighted[c]
    hess = amat @ amat.T
    tot = gamma.sum(axis=1)
    hess[:k, :k] -= np.diag(tot) - np.outer(tot, pri) - np.outer(pri, tot) + m * np.outer(pri, pri)
    hess[:k, :k] += m * (np.diag(pri) - np.outer(pri, pri))
    own = _own_hessians(theta, layout, dec, _moments(res, gamma, data.xt))
    summed = weighted.sum(axis=2)  # (K, n_loc)
    for c in range(k):
        blk = np.ix_(idx[c], idx[c])
        hess[blk] -= weighted[c] @ grads[c].T + own[c]
        coef = -pri.copy()
        coef[c] += 1.0
        cross = np.outer(coef, summed[c])
        hess[:k, idx[c]] -= cross
        hess[idx[c], :k] -= cross.T
    hess /= m
    return 0.5 * (hess + hess.T)
