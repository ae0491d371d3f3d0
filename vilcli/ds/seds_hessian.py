"""Hessians of the SEDS objectives with respect to the parameter vector theta.

Both objectives of :mod:`vilcli.ds.seds` are ``J(theta) = F(eta(theta))`` where ``eta``
are per-component *natural coordinates* in which the data enter linearly or nearly so:

- ``seds-likelihood``: ``eta_k = c_k``, the coefficients of the joint log-density
  ``q_k(z) = phi(z) . c_k`` in the quadratic features of ``z = [x; xdot]``
  (:func:`vilcli.ds.seds.joint_coefficients`);
- ``seds-mse``: ``eta_k = [c^x_k, vec A_k]``, the position log-density coefficients and the
  system matrix.

Then, exactly,

    H = T^T (d^2F / d eta^2) T + sum_j (dF / d eta_j) (d^2 eta_j / d theta^2),   T = d eta / d theta

The data part ``d^2F / d eta^2`` is analytic (formulas below) and costs one pass over the
M samples. ``eta_k`` depends on the logits ``w`` (through ``log pi_k`` in its constant
term, handled analytically) and on component k's own block of theta only, so ``T`` and the
second term are block diagonal over components; both are found by central differences of
data-free maps (the natural coordinates and the chain rule of the gradient, with
``dF/deta`` held fixed), perturbing the same local coordinate of every component at once:
2 (d + 3t + s) evaluations of (K, d, d)-sized code per Hessian, independent of M. Their
truncation error (relative step 1e-5) is about 1e-10 relative, which a Newton iteration
does not notice: its fixed point is set by the analytic gradient alone.

Data Hessians in natural coordinates (all objectives are means over the M samples):

- likelihood, ``J = -(1/M) sum_i lse_k(q_ik)``, ``gamma`` the responsibilities:
  ``d^2J / dc_k dc_l = (1/M) sum_i (gamma_ik gamma_il - delta_kl gamma_ik) phi_i phi_i^T``;
- mse, ``J = (1/M) sum_i |r_i|^2``, ``r_i = f_i - xdot_i``, ``f_i = sum_k h_ik A_k x_i``,
  ``y_ik = A_k x_i``: the Gauss-Newton part ``(2/M) sum_i R_i^T R_i`` with
  ``df_i/dA_k[a, b] = h_ik x_ib e_a`` and ``df_i/dc^x_k = h_ik (y_ik - f_i) phi_i^T``, plus the
  residual part ``(2/M) sum_i sum_a r_ia d^2 f_ia`` with, for ``e_ik = r_i . (y_ik - f_i)``,
  ``(c_k, c_l): [delta_kl h_ik e_ik - h_ik h_il (e_ik + e_il)] phi_i phi_i^T`` and
  ``(A_k[a, b], c_l): r_ia h_ik (delta_kl - h_il) x_ib phi_i^T``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import lru_cache

import numpy as np

from vilcli.ds.gauss import softmax_cols
from vilcli.ds.seds import (
    Layout,
    TrainingData,
    _Decoded,
    decode,
    joint_coefficients,
    likelihood_chain,
    mse_chain,
    mse_terms,
    position_coefficients,
)

#: Relative step of the central differences of the data-free maps.
FD_STEP = 1e-5

NaturalMap = Callable[[_Decoded], np.ndarray]  # dec -> (K, N) natural coordinates
ChainMap = Callable[[_Decoded, np.ndarray], np.ndarray]  # (dec, dF/deta (K, N)) -> grad


def local_index(layout: Layout) -> np.ndarray:
    """(K, n_loc) flat theta indices of each component's own coordinates (all blocks but the
    logits), in block order mu | L | B | S | [C] (cached per (K, d, C): read-only)."""
    return _local_index(layout.k, layout.d, layout.with_c)


@lru_cache(maxsize=64)
def _local_index(k: int, d: int, with_c: bool) -> np.ndarray:
    layout = Layout(k, d, 0.0, 0.0, with_c)
    sizes = layout.sizes
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    cols = []
    for b in range(1, len(sizes)):
        per = sizes[b] // k
        base = offsets[b] + per * np.arange(k)[:, None] + np.arange(per)[None, :]
        cols.append(base)
    out = np.hstack(cols).astype(np.int64)
    out.flags.writeable = False
    return out


def _to_local(theta: np.ndarray, layout: Layout) -> np.ndarray:
    """(K, n_loc) each component's own coordinates (see :func:`local_index`)."""
    return theta[local_index(layout)]


def _from_local(w: np.ndarray, local: np.ndarray, layout: Layout) -> np.ndarray:
    """The theta of logits w (K,) and per-component coordinates local (K, n_loc)."""
    k = layout.k
    parts, start = [w], 0
    for size in layout.sizes[1:]:
        per = size // k
        parts.append(local[:, start : start + per].ravel())
        start += per
    return np.concatenate(parts)


def perturbed_copies(theta: np.ndarray, layout: Layout) -> tuple[_Decoded, Layout, np.ndarray]:
    """Every component's own coordinates moved by +-step, one at a time, as ONE decoded
    parameter set of 2 n_loc K components (copy 2j has +step on coordinate j, copy 2j + 1
    has -step; the logits are not perturbed): (decoded copies, their layout, step (K, n_loc)).
    """
    k = layout.k
    idx = local_index(layout)
    n_loc = idx.shape[1]
    local = theta[idx]
    step = FD_STEP * np.maximum(1.0, np.abs(local))  # (K, n_loc)
    copies = np.repeat(local[None], 2 * n_loc, axis=0)  # (2 n_loc, K, n_loc)
    jj = np.arange(n_loc)
    copies[2 * jj, :, jj] += step.T
    copies[2 * jj + 1, :, jj] -= step.T
    big = replace(layout, k=2 * n_loc * k)
    w_big = np.tile(theta[:k], 2 * n_loc)
    return decode(_from_local(w_big, copies.reshape(-1, n_loc), big), big), big, step


def chain_terms(
    theta: np.ndarray,
    layout: Layout,
    natural: NaturalMap,
    chain: ChainMap,
    g_eta: np.ndarray,
    const_index: int | tuple[int, ...],
) -> tuple[np.ndarray, np.ndarray]:
    """``T = d eta / d theta`` (K N, n) and ``sum_j g_eta_j d^2 eta_j / d theta^2`` (n, n).

    All 2 n_loc perturbed parameter sets are evaluated in one call of the (component-wise)
    maps, as one parameter set of 2 n_loc K components: the logits, which couple the
    components through the softmax, are not perturbed (their part is analytic), and the
    copies' priors cancel in the differences.

    Args:
        theta: parameter vector (n,).
        layout: its layout.
        natural: the natural-coordinate map, (K, N) per decoded parameter set.
        chain: ``(dec, g) -> T(theta)^T g``, the gradient's chain rule.
        g_eta: (K, N) ``dF/deta`` at theta, held fixed.
        const_index: the natural coordinate(s) that carry ``log pi_k`` (additively).
    """
    k, n = layout.k, layout.size
    idx = local_index(layout)  # (K, n_loc)
    n_loc = idx.shape[1]
    n_nat = g_eta.shape[1]
    dec, big, step = perturbed_copies(theta, layout)
    nat = natural(dec).reshape(2 * n_loc, k, n_nat)
    grad = chain(dec, np.tile(g_eta, (2 * n_loc, 1)))
    g_loc = _to_local(grad, big).reshape(2 * n_loc, k, n_loc)
    inv2h = 1.0 / (2.0 * step)  # (K, n_loc)
    dnat = (nat[0::2] - nat[1::2]) * inv2h.T[:, :, None]  # (n_loc j, K, N)
    dgrad = (g_loc[0::2] - g_loc[1::2]) * inv2h.T[:, :, None]  # (n_loc j, K, n_loc i)
    t_mat = np.zeros((k, n_nat, n))
    h1 = np.zeros((n, n))
    for c in range(k):
        t_mat[c][:, idx[c]] = dnat[:, c, :].T
        h1[np.ix_(idx[c], idx[c])] = dgrad[:, c, :].T
    # the logits: eta_k's constant term holds log pi_k = w_k - lse(w)
    w = theta[:k]
    ew = np.exp(w - np.max(w))
    priors = ew / ew.sum()
    consts = (const_index,) if isinstance(const_index, int) else const_index
    for ci in consts:
        t_mat[:, ci, :k] = np.eye(k) - priors[None, :]
    s0 = float(np.sum(g_eta[:, list(consts)]))
    h1[:k, :k] = -s0 * (np.diag(priors) - np.outer(priors, priors))
    h1 = 0.5 * (h1 + h1.T)
    return t_mat.reshape(k * n_nat, n), h1


# --------------------------------------------------------------------------- likelihood
def _lik_natural(dec: _Decoded) -> np.ndarray:
    return joint_coefficients(dec).T


def _lik_chain(dec: _Decoded, g: np.ndarray) -> np.ndarray:
    return likelihood_chain(dec, g.T)


def likelihood_natural_hessian(
    c: np.ndarray, phi_t: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Value, gradient (K, F) and Hessian (K F, K F) of ``-(1/M) sum_i lse_k(phi_i . c_k)``
    in the coefficients c (F, K); phi_t (F, M) the features, one sample per column.

    Every product runs over the long sample axis of contiguous (rows, M) arrays: one
    ``U U^T`` with ``U[(k, f), i] = gamma_ik phi_if`` and one ``U Phi^T`` for the diagonal
    blocks.
    """
    f, m = phi_t.shape
    k = c.shape[1]
    gamma, lse = softmax_cols(c.T @ phi_t)  # (K, M)
    grad = -(gamma @ phi_t.T) / m  # (K, F)
    u = (gamma[:, None, :] * phi_t[None, :, :]).reshape(k * f, m)
    hess = u @ u.T
    diag = (u @ phi_t.T).reshape(k, f, f)
    idx = np.arange(k)
    hess.reshape(k, f, k, f)[idx, :, idx, :] -= diag
    hess /= m
    return -float(np.mean(lse)), grad, 0.5 * (hess + hess.T)


def likelihood_hessian(theta: np.ndarray, layout: Layout, data: TrainingData) -> np.ndarray:
    """(n, n) Hessian of :func:`vilcli.ds.seds.likelihood_objective` at theta."""
    dec = decode(theta, layout)
    c = joint_coefficients(dec)
    _, g_eta, h_eta = likelihood_natural_hessian(c, data.phi_joint_t)
    t_mat, h1 = chain_terms(theta, layout, _lik_natural, _lik_chain, g_eta, c.shape[0] - 1)
    hess = t_mat.T @ h_eta @ t_mat + h1
    return 0.5 * (hess + hess.T)


# --------------------------------------------------------------------------- mse
def _mse_natural(dec: _Decoded) -> np.ndarray:
    k, d = dec.mu.shape
    return np.hstack([position_coefficients(dec).T, dec.a.reshape(k, d * d)])


def _mse_chain_of(n_fx: int) -> ChainMap:
    def chain(dec: _Decoded, g: np.ndarray) -> np.ndarray:
        k, d = dec.mu.shape
        return mse_chain(dec, g[:, :n_fx].T, g[:, n_fx:].reshape(k, d, d))

    return chain


def mse_natural_hessian(dec: _Decoded, data: TrainingData) -> tuple[float, np.ndarray, np.ndarray]:
    """Value, gradient (K, N) and Hessian (K N, K N) of the mean squared velocity error in the
    natural coordinates ``[c^x_k (F_x), vec A_k (d^2, row-major)]`` (module docstring).

    Every product runs over the samples on contiguous (rows, M) arrays, with
    ``X[(k, b), i] = h_ik x_ib``, ``W_a[(k, f), i] = h_ik dy_ika phi_if`` (``dy_ik = y_ik - f_i``),
    ``P[(k, f), i] = h_ik phi_if``, ``Q[(k, f), i] = h_ik e_ik phi_if`` and
    ``Z[(k, a b), i] = h_ik r_ia x_ib``. Gauss-Newton: ``(c, c) = sum_a W_a W_a^T``,
    ``(A_k[a, .], A_l[a', .]) = delta_aa' X X^T``, ``(A[a, .], c) = X W_a^T``; residual part:
    ``(c_k, c_l) = delta_kl (Q Phi^T)_k - (Q P^T + P Q^T)``, ``(A_k, c_l) = delta_kl (Z Phi^T)_k
    - Z P^T``.
    """
    value, g_cx, g_a, h, ft = mse_terms(dec, data)  # ft: the field (d, M)
    xt, phi = data.xt, data.phi_xt  # (d, M), (F_x, M)
    d, m = xt.shape
    k = h.shape[0]
    fx = phi.shape[0]
    dd = d * d
    grad = np.hstack([g_cx.T, g_a.reshape(k, dd)])
    dy = (dec.a.reshape(k * d, d) @ xt).reshape(k, d, m) - ft[None]  # (K, d, M)
    r = ft - data.vt  # (d, M)
    hd = h[:, None, :] * dy  # (K, d, M)
    w = (hd[:, None, :, :] * phi[None, :, None, :]).reshape(k * fx, d * m)  # [W_1 | ... | W_d]
    xm = (h[:, None, :] * xt[None]).reshape(k * d, m)  # X
    h_cc = w @ w.T
    xx = (xm @ xm.T).reshape(k, d, k, d)
    h_ac = np.empty((k, d, d, k * fx))  # (A_k[a, b], c)
    for a in range(d):
        h_ac[:, a] = (xm @ w[:, a * m : (a + 1) * m].T).reshape(k, d, k * fx)
    e = np.einsum("kam,am->km", dy, r)
    left = np.empty((k * fx + k * dd, m))
    right = np.empty((k * fx + fx, m))
    left[: k * fx] = ((h * e)[:, None, :] * phi[None]).reshape(k * fx, m)  # Q
    left[k * fx :] = (h[:, None, :] * (r[:, None, :] * xt[None]).reshape(dd, m)[None]).reshape(
        k * dd, m
    )  # Z
    right[: k * fx] = (h[:, None, :] * phi[None]).reshape(k * fx, m)  # P
    right[k * fx :] = phi
    prod = left @ right.T  # (K F_x + K d^2, K F_x + F_x)
    idx = np.arange(k)
    qp = prod[: k * fx, : k * fx]
    h_cc -= qp + qp.T
    h_cc.reshape(k, fx, k, fx)[idx, :, idx, :] += prod[: k * fx, k * fx :].reshape(k, fx, fx)
    ac = h_ac.reshape(k, dd, k, fx) - prod[k * fx :, : k * fx].reshape(k, dd, k, fx)
    ac[idx, :, idx, :] += prod[k * fx :, k * fx :].reshape(k, dd, fx)
    nn = fx + dd
    hess = np.zeros((k, nn, k, nn))
    hess[:, :fx, :, :fx] = h_cc.reshape(k, fx, k, fx)
    h_aa = hess[:, fx:, :, fx:].reshape(k, d, d, k, d, d)  # a view
    for a in range(d):
        h_aa[:, a, :, :, a, :] = xx
    hess[:, fx:, :, :fx] = ac
    hess[:, :fx, :, fx:] = np.transpose(ac, (2, 3, 0, 1))
    hess = hess.reshape(k * nn, k * nn) * (2.0 / m)
    return value, grad, 0.5 * (hess + hess.T)


def mse_hessian(theta: np.ndarray, layout: Layout, data: TrainingData) -> np.ndarray:
    """(n, n) Hessian of :func:`vilcli.ds.seds.mse_objective` at theta (a layout with C
    gets zero rows and columns for C)."""
    lay = replace(layout, with_c=False) if layout.with_c else layout
    th = theta[: lay.size]
    dec = decode(th, lay)
    _, g_eta, h_eta = mse_natural_hessian(dec, data)
    fx = g_eta.shape[1] - dec.mu.shape[1] ** 2
    t_mat, h1 = chain_terms(th, lay, _mse_natural, _mse_chain_of(fx), g_eta, fx - 1)
    small = t_mat.T @ h_eta @ t_mat + h1
    hess = np.zeros((layout.size, layout.size))
    hess[: lay.size, : lay.size] = 0.5 * (small + small.T)
    return hess


# --------------------------------------------------------------------------- mse + likelihood
def composite_hessian(
    theta: np.ndarray, layout: Layout, data: TrainingData, weight: float
) -> np.ndarray:
    """(n, n) Hessian of ``mse + weight * likelihood`` (a layout with C), with one set of
    perturbed parameter sets for both terms: the natural coordinates of the two are stacked
    per component and the chain rules added, which are linear in ``dF/deta``."""
    if not layout.with_c:
        raise ValueError("the composite objective needs a layout with C")
    dec = decode(theta, layout)
    _, g_m, h_m = mse_natural_hessian(dec, data)
    c = joint_coefficients(dec)
    _, g_l, h_l = likelihood_natural_hessian(c, data.phi_joint_t)
    k, d = dec.mu.shape
    nm, nl = g_m.shape[1], g_l.shape[1]
    fx = nm - d * d
    mse_chain_fn = _mse_chain_of(fx)
    n_tri = layout.n_tri

    def natural(dd: _Decoded) -> np.ndarray:
        return np.hstack([_mse_natural(dd), _lik_natural(dd)])

    def chain(dd: _Decoded, g: np.ndarray) -> np.ndarray:
        g_mse = mse_chain_fn(dd, g[:, :nm])
        pad = np.zeros(dd.mu.shape[0] * n_tri)  # the MSE does not depend on C
        return np.concatenate([g_mse, pad]) + _lik_chain(dd, g[:, nm:])

    g_eta = np.hstack([g_m, weight * g_l])
    t_mat, h1 = chain_terms(theta, layout, natural, chain, g_eta, (fx - 1, nm + nl - 1))
    # natural Hessian: block diagonal over the two terms, in the stacked per-component order
    n_nat = nm + nl
    h_nat = np.zeros((k, n_nat, k, n_nat))
    h_nat[:, :nm, :, :nm] = h_m.reshape(k, nm, k, nm)
    h_nat[:, nm:, :, nm:] = weight * h_l.reshape(k, nl, k, nl)
    h_nat2 = h_nat.reshape(k * n_nat, k * n_nat)
    hess = t_mat.T @ h_nat2 @ t_mat + h1
    return 0.5 * (hess + hess.T)
