"""Variable stiffness from the variability of the demonstrations (paper Sec. 2.2, eq. 7-11).

At a position x (demonstrations' frame, [m] or whatever length unit the demonstrations use):

    Sigma_x(x) = sum_k h_k(x)^2 Sigma_k^x                                   (eq. 7)
    Sigma_x    = E diag(lambda_i) E^T,    sigma_i = sqrt(lambda_i)          (eq. 8)
    K(x)       = E diag(s_i) E^T,         s_i = s(rescale(sigma_i))         (eq. 9-11)
    D(x)       = E diag(2 sqrt(s_i)) E^T  (critical damping for unit mass)

``h_k`` are the GMM responsibilities on positions (eq. 5), computed with log-sum-exp so
they stay finite far from the data (the nearest component, in the Mahalanobis sense,
takes over). The raw standard deviations ``sigma_i`` [length unit] are mapped linearly
from ``[raw_lo, raw_hi]`` (fixed at learning time, usually the smallest and largest
sigma_i over the demonstration points) onto ``[sigma_min, sigma_max]`` (dimensionless)
before eq. 10, so K(x) is a fixed function of x.

Evaluation paths, all giving the same K and D (to 1e-12 relative, tested):

- :meth:`StiffnessField.evaluate`: many points at once in numpy, batched
  ``numpy.linalg.eigh``; returns every intermediate (Sigma_x, eigen-decomposition, sigmas,
  s, K, D). The reference path, and what the learning stage stores.
- :meth:`StiffnessField.kd`: K and D only at many points, for d = 2 and d = 3, with the
  compiled kernel ``vilcli.fast.kernels.field_kd_block`` (closed-form symmetric
  eigen-decomposition, in threads over blocks of points; the same arithmetic per point
  whatever the blocks, so the same bytes with any number of threads), some ten times
  faster than ``evaluate``.
- :meth:`StiffnessField.at`: one point, for a controller's inner loop: the same kernel
  (``field_kd_at``), called through its compiled wrapper (a microsecond or two from
  Python). The simulation runs it inside its compiled loop on :meth:`StiffnessField.vector`
  (the field as one flat array, ``vilcli.fast.layouts.field_vector``).

``vil bench stiffness`` prints the three. Without numba (or with ``VIL_NO_JIT=1``) ``at``
and ``kd`` run the same kernels as Python, slowly.

The eigenvalues of K lie in [s_min, s_max] and those of D in [2 sqrt(s_min), 2 sqrt(s_max)]
(up to round-off of the orthonormal eigenvectors, ~1e-15 relative); K and D are exactly
symmetric. With s_min = 0 (allowed, as in the paper's Fig. 3d) K is only semi-definite.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from vilcli.errors import InputError
from vilcli.fast import kernels as src
from vilcli.fast.jit import entry_point, kernels, load
from vilcli.fast.layouts import FieldParams, f64, field_vector
from vilcli.impedance.mapping import (
    StiffnessParams,
    rescale_sigma,
    stiffness_constants,
    stiffness_of_sigma,
)

__all__ = ["GMMLike", "StiffnessEval", "StiffnessField", "map_sigma", "stiffness_matrices"]

#: :meth:`StiffnessField.kd` shares its points between threads from this many points on.
KD_MIN_BLOCK = 20_000


# =========================================================================== field
class GMMLike(Protocol):
    """Anything carrying the position part of a GMM (e.g. ``vilcli.ds.model.DSModel``)."""

    @property
    def priors(self) -> Any: ...  # (K,)

    @property
    def mu_x(self) -> Any: ...  # (K, d), attractor frame

    @property
    def cov_x(self) -> Any: ...  # (K, d, d)

    @property
    def attractor(self) -> Any: ...  # (d,), demonstrations' frame


@dataclass(frozen=True, eq=False)
class StiffnessEval:
    """Everything eq. 7-11 computes at P points (arrays read-only).

    Attributes:
        Sigma: (P, d, d) Sigma_x(x) [length unit^2] (eq. 7).
        eigvals: (P, d) its eigenvalues lambda_i, ascending [length unit^2].
        eigvecs: (P, d, d) its unit eigenvectors, as columns (``eigvecs[p][:, i]``).
        sigma: (P, d) raw standard deviations sqrt(lambda_i) [length unit].
        sigma_rescaled: (P, d) sigma after the linear rescaling (dimensionless).
        s: (P, d) stiffness eigenvalues [N/m] (non-increasing along axis 1).
        K: (P, d, d) stiffness matrices E S E^T [N/m], symmetric.
        D: (P, d, d) damping matrices E diag(2 sqrt(s)) E^T [N s/m], symmetric.
    """

    Sigma: np.ndarray
    eigvals: np.ndarray
    eigvecs: np.ndarray
    sigma: np.ndarray
    sigma_rescaled: np.ndarray
    s: np.ndarray
    K: np.ndarray
    D: np.ndarray

    @property
    def d_eig(self) -> np.ndarray:
        """(P, d) damping eigenvalues 2 sqrt(s_i) [N s/m]."""
        return 2.0 * np.sqrt(self.s)


def _check_shapes(priors: np.ndarray, mu: np.ndarray, cov: np.ndarray, att: np.ndarray) -> None:
    """InputError unless priors (K,), mu (K, d), cov (K, d, d), attractor (d,)."""
    if priors.ndim != 1 or priors.size == 0:
        raise InputError(f"GMM priors must have shape (K,), got {priors.shape}")
    k, d = priors.size, att.size
    if att.ndim != 1 or d == 0:
        raise InputError(f"attractor must have shape (d,), got {att.shape}")
    if mu.shape != (k, d):
        raise InputError(f"GMM mu_x must have shape {(k, d)}, got {mu.shape}")
    if cov.shape != (k, d, d):
        raise InputError(f"GMM cov_x must have shape {(k, d, d)}, got {cov.shape}")


def _checked_covariances(
    priors: np.ndarray, mu: np.ndarray, cov: np.ndarray, att: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(symmetrised cov, its Cholesky factors); InputError for bad values."""
    for name, arr in (("priors", priors), ("mu_x", mu), ("cov_x", cov), ("attractor", att)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"GMM {name} contains non-finite values")
    if np.any(priors < 0) or priors.sum() <= 0:
        raise InputError("GMM priors must be >= 0 with a positive sum")
    scale = np.abs(cov).max(axis=(1, 2), initial=0.0)
    asym = np.abs(cov - cov.transpose(0, 2, 1)).max(axis=(1, 2), initial=0.0)
    if np.any(asym > 1e-8 * np.maximum(scale, 1e-300)):
        raise InputError("GMM cov_x is not symmetric")
    cov = 0.5 * (cov + cov.transpose(0, 2, 1))
    chol = np.empty_like(cov)
    for i in range(cov.shape[0]):
        try:
            chol[i] = np.linalg.cholesky(cov[i])
        except np.linalg.LinAlgError:
            raise InputError(f"GMM cov_x[{i}] is not positive definite") from None
    return cov, chol


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def map_sigma(sigma_mat: Any, params: StiffnessParams) -> StiffnessEval:
    """Eq. 8-11 and the damping rule on given covariances: Sigma -> K, D (vectorised).

    The one place the mapping from a variability to a stiffness is applied: the
    state-dependent field (:meth:`StiffnessField.evaluate`), the time-indexed baseline
    (``vilcli.impedance.time_indexed``) and the across-motion variant
    (``vilcli.impedance.variability``) all call it, so their stiffnesses are comparable by
    construction.

    Args:
        sigma_mat: (P, d, d) symmetric positive semi-definite covariances [length unit^2].
        params: the stiffness parameters (including the rescaling range).

    Returns:
        A :class:`StiffnessEval` (``Sigma`` is ``sigma_mat`` as float64).
    """
    sig_mat = np.array(sigma_mat, dtype=np.float64)
    if sig_mat.ndim != 3 or sig_mat.shape[1] != sig_mat.shape[2]:
        raise InputError(f"covariances must have shape (P, d, d), got {sig_mat.shape}")
    lam, vec = np.linalg.eigh(sig_mat)
    sig = np.sqrt(np.maximum(lam, 0.0))
    sig_r = rescale_sigma(sig, params)
    s = stiffness_of_sigma(sig_r, params)
    k_mat, d_mat = stiffness_matrices(vec, s)
    arrays = (sig_mat, lam, vec, sig, sig_r, s, k_mat, d_mat)
    return StiffnessEval(*(_readonly(a) for a in arrays))


def stiffness_matrices(vec: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K = E diag(s) E^T and D = E diag(2 sqrt(s)) E^T, exactly symmetric.

    Args:
        vec: (P, d, d) orthonormal eigenvectors as columns.
        s: (P, d) stiffness eigenvalues [N/m], >= 0.

    Returns:
        K (P, d, d) [N/m], D (P, d, d) [N s/m].
    """
    dd = 2.0 * np.sqrt(s)
    vt = vec.transpose(0, 2, 1)
    k_mat = (vec * s[:, None, :]) @ vt
    d_mat = (vec * dd[:, None, :]) @ vt
    k_mat = 0.5 * (k_mat + k_mat.transpose(0, 2, 1))
    d_mat = 0.5 * (d_mat + d_mat.transpose(0, 2, 1))
    return k_mat, d_mat


@dataclass(frozen=True, eq=False)
class StiffnessField:
    """K(x) and D(x) of a position GMM: a fixed function of the position.

    Attributes:
        priors: (K,) mixing weights pi_k >= 0 (normalisation does not matter).
        mu_x: (K, d) position means in the attractor frame (attractor at the origin).
        cov_x: (K, d, d) position covariances, SPD [length unit^2] (symmetrised here).
        attractor: (d,) the target in the demonstrations' frame; x maps to x - attractor.
        params: eq. 10-11 and rescaling parameters.

    Positions given to the methods are in the demonstrations' frame. Invalid arrays raise
    :class:`vilcli.errors.InputError`. Components with pi_k = 0 are ignored.
    """

    priors: np.ndarray
    mu_x: np.ndarray
    cov_x: np.ndarray
    attractor: np.ndarray
    params: StiffnessParams = field(default_factory=StiffnessParams)
    _pre: dict[str, Any] = field(init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        priors = np.array(self.priors, dtype=np.float64)
        mu = np.array(self.mu_x, dtype=np.float64)
        cov = np.array(self.cov_x, dtype=np.float64)
        att = np.array(self.attractor, dtype=np.float64)
        _check_shapes(priors, mu, cov, att)
        if not isinstance(self.params, StiffnessParams):
            raise TypeError(f"params must be a StiffnessParams, got {type(self.params).__name__}")
        cov, chol = _checked_covariances(priors, mu, cov, att)
        d = att.size
        for name, arr in (("priors", priors), ("mu_x", mu), ("cov_x", cov), ("attractor", att)):
            object.__setattr__(self, name, _readonly(arr))

        active = np.flatnonzero(priors > 0)
        linv = np.linalg.inv(chol[active])  # lower triangular
        linv = np.tril(linv)
        logc = np.log(priors[active]) - np.log(np.diagonal(chol[active], axis1=1, axis2=2)).sum(1)
        pre = {
            "mu": mu[active] + att,  # means in the demonstrations' frame
            "linv": linv,  # (Ka, d, d): ||linv (x - mu)||^2 is the Mahalanobis distance
            "logc": logc,  # (Ka,) log pi_k - log det(L_k); the 2 pi term cancels
            "cov_flat": cov[active].reshape(active.size, d * d),
        }
        object.__setattr__(self, "_pre", pre)
        pre["vector"] = field_vector(self.packed()) if d in (2, 3) else None
        # `at` is looked up in the instance first: the first call puts the compiled path
        # there, so that a call is one Python call into it (the method below is its docs)
        object.__setattr__(self, "at", self._first_at)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle by the defining arrays (the precomputed closures are rebuilt)."""
        args = (self.priors, self.mu_x, self.cov_x, self.attractor, self.params)
        return (type(self), args)

    @classmethod
    def from_model(cls, model: GMMLike, params: StiffnessParams | None = None) -> StiffnessField:
        """Build from any object with ``priors``, ``mu_x``, ``cov_x`` and ``attractor``."""
        missing = [a for a in ("priors", "mu_x", "cov_x", "attractor") if not hasattr(model, a)]
        if missing:
            raise TypeError(f"{type(model).__name__} has no attribute(s) {', '.join(missing)}")
        return cls(
            priors=np.asarray(model.priors),
            mu_x=np.asarray(model.mu_x),
            cov_x=np.asarray(model.cov_x),
            attractor=np.asarray(model.attractor),
            params=StiffnessParams() if params is None else params,
        )

    def with_params(self, params: StiffnessParams) -> StiffnessField:
        """The same GMM with other stiffness parameters."""
        return StiffnessField(self.priors, self.mu_x, self.cov_x, self.attractor, params)

    def with_raw_range(self, points: Any) -> StiffnessField:
        """The same field with raw_lo/raw_hi fixed from ``points`` (see :meth:`raw_sigma_range`)."""
        lo, hi = self.raw_sigma_range(points)
        return self.with_params(self.params.with_raw_range(lo, hi))

    # ------------------------------------------------------------------ properties
    @property
    def d(self) -> int:
        """Position dimension."""
        return int(self.attractor.size)

    @property
    def n_components(self) -> int:
        """Number of GMM components K (including any with pi_k = 0)."""
        return int(self.priors.size)

    # ------------------------------------------------------------------ vectorised
    def _points(self, x: Any) -> np.ndarray:
        if isinstance(x, list | tuple) and x and np.ndim(x[0]) == 2:
            x = np.vstack([np.asarray(a, dtype=np.float64) for a in x])
        pts = np.asarray(x, dtype=np.float64)
        if pts.ndim == 1:
            pts = pts[None, :]
        if pts.ndim != 2 or pts.shape[1] != self.d:
            raise InputError(f"positions must have shape (P, {self.d}), got {np.shape(x)}")
        if not np.all(np.isfinite(pts)):
            raise InputError("positions contain non-finite values")
        return pts

    def responsibilities(self, x: Any) -> np.ndarray:
        """h_k(x) of eq. 5 at positions x (P, d) [demonstrations' frame] -> (P, K).

        Log-sum-exp: finite and summing to 1 at any finite x. Components with pi_k = 0
        get h_k = 0.
        """
        pts = self._points(x)
        out = np.zeros((pts.shape[0], self.n_components))
        out[:, self.priors > 0] = self._h_active(pts)
        return out

    def _h_active(self, pts: np.ndarray) -> np.ndarray:
        pre = self._pre
        mu, linv, logc = pre["mu"], pre["linv"], pre["logc"]
        logits = np.empty((pts.shape[0], logc.size))
        for k in range(logc.size):
            z = (pts - mu[k]) @ linv[k].T  # (P, d): whitened offsets
            logits[:, k] = logc[k] - 0.5 * np.einsum("pi,pi->p", z, z)
        logits -= logits.max(axis=1, keepdims=True)
        w = np.exp(logits)
        w /= w.sum(axis=1, keepdims=True)
        return w

    def sigma_x(self, x: Any) -> np.ndarray:
        """Sigma_x(x) = sum_k h_k(x)^2 Sigma_k^x (eq. 7).

        Args:
            x: positions, shape (P, d) (or (d,)), demonstrations' frame [length unit].

        Returns:
            (P, d, d) symmetric positive definite matrices [length unit^2].
        """
        pts = self._points(x)
        h = self._h_active(pts)
        d = self.d
        return ((h * h) @ self._pre["cov_flat"]).reshape(pts.shape[0], d, d)

    def evaluate(self, x: Any) -> StiffnessEval:
        """Stiffness and damping at many positions (eq. 7-11 and the damping rule).

        Args:
            x: positions, shape (P, d) (or (d,)), demonstrations' frame [length unit].

        Returns:
            A :class:`StiffnessEval` with every intermediate. 10^6 points in 3-D take
            a few seconds (most of it in the batched ``numpy.linalg.eigh``); :meth:`kd`
            gives K and D alone much faster.
        """
        return map_sigma(self.sigma_x(x), self.params)

    def raw_sigma_range(self, points: Any) -> tuple[float, float]:
        """(smallest, largest) raw sigma_i [length unit] over ``points``.

        Args:
            points: (P, d) positions (or a list of (M_n, d) demonstrations), demonstrations'
                frame. Used at learning time to fix ``raw_lo``/``raw_hi``.
        """
        lam = np.linalg.eigvalsh(self.sigma_x(points))
        sig = np.sqrt(np.maximum(lam, 0.0))
        return float(sig.min()), float(sig.max())

    def kd(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """K(x) [N/m] and D(x) [N s/m], each (P, d, d), at many positions (d = 2 or 3).

        The compiled kernel of :meth:`at`, in threads over blocks of points; agrees with
        :meth:`evaluate` to 1e-12 relative. Other dimensions go through :meth:`evaluate`.

        Args:
            x: positions, shape (P, d) (or (d,)), demonstrations' frame [length unit].
        """
        pts = np.ascontiguousarray(self._points(x))
        if self.d not in (2, 3):
            ev = self.evaluate(pts)
            return ev.K.copy(), ev.D.copy()
        shape = (pts.shape[0], self.d, self.d)
        k_out, d_out = np.empty(shape), np.empty(shape)
        fp = self._pre["vector"]
        kern = kernels()
        if kern is None:
            src.field_kd_block(pts, fp, 0, len(pts), k_out, d_out)
            return k_out, d_out
        fn = load(kern.field_kd_block, pts, fp, 0, 0, k_out, d_out)
        n = len(pts)
        workers = min(os.cpu_count() or 1, -(-n // KD_MIN_BLOCK))
        if workers <= 1:
            fn(pts, fp, 0, n, k_out, d_out)
            return k_out, d_out
        cuts = np.linspace(0, n, 4 * workers + 1).astype(int).tolist()
        with ThreadPoolExecutor(workers) as pool:  # the kernel runs without the GIL
            jobs = [
                pool.submit(fn, pts, fp, a, b, k_out, d_out) for a, b in itertools.pairwise(cuts)
            ]
            for job in jobs:
                job.result()
        return k_out, d_out

    # ------------------------------------------------------------------ one point
    def at(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """K(x) [N/m] and D(x) [N s/m], each (d, d), at ONE position x (d,).

        x is in the demonstrations' frame. Meant for a controller's inner loop: no input
        validation; d = 2 and 3 use the compiled kernel ``field_kd_at`` (chosen at the
        first call: numba's, or the same kernel as Python with ``VIL_NO_JIT=1``), other
        dimensions go through :meth:`evaluate`. Agrees with :meth:`evaluate` to 1e-12.
        """
        return self._first_at(x)  # (reached only without the instance's own `at`)

    def _first_at(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        fast = self._make_at()
        object.__setattr__(self, "at", fast)
        return fast(x)

    def _make_at(self) -> Callable[[Any], tuple[np.ndarray, np.ndarray]]:
        d = self.d
        asarray, empty = np.asarray, np.empty
        if d not in (2, 3):

            def at_general(x: Any) -> tuple[np.ndarray, np.ndarray]:
                ev = self.evaluate(asarray(x, dtype=np.float64).reshape(1, d))
                return ev.K[0].copy(), ev.D[0].copy()

            return at_general
        kern = kernels()
        fp = self._pre["vector"]
        shape = (d, d)
        if kern is None:
            fn: Callable[..., None] = src.field_kd_at
        else:  # the compiled wrapper itself: at() passes exactly its argument types, x as
            # any 1-D float64 array (numba's layout "A": strided or not), so that checking
            # x costs its type, dtype and ndim only
            x_any = np.zeros(2 * d)[::2]
            fn = entry_point(kern.field_kd_at, x_any, fp, empty(shape), empty(shape))
        ndarray, f8 = np.ndarray, np.dtype(np.float64)

        def at(x: Any) -> tuple[np.ndarray, np.ndarray]:
            if type(x) is not ndarray or x.dtype is not f8 or x.ndim != 1:
                x = np.asarray(x, dtype=f8).reshape(d)  # (a list, another dtype, (1, d))
            k_out = empty(shape)
            d_out = empty(shape)
            fn(x, fp, k_out, d_out)  # (raises ValueError unless x.shape == (d,))
            return k_out, d_out

        return at

    def vector(self) -> np.ndarray:
        """The field as the kernels' flat vector (``vilcli.fast.layouts.field_vector`` of
        :meth:`packed`), d = 2 or 3; a fresh writeable array."""
        if self.d not in (2, 3):
            raise ValueError(f"the field vector is for d = 2 or 3, got d = {self.d}")
        return self._pre["vector"].copy()

    def packed(self) -> FieldParams:
        """The field in the kernels' layout (:class:`vilcli.fast.layouts.FieldParams`).

        The active components (pi_k > 0) with their means in the demonstrations' frame,
        inverse Cholesky factors, log pi_k - log det L_k and covariances, and the map
        sigma -> s of :attr:`params` (:func:`vilcli.impedance.mapping.stiffness_constants`).
        Fresh writeable arrays.
        """
        pre = self._pre
        d = self.d
        return FieldParams(
            mu=f64(pre["mu"]),
            chol_inv=f64(pre["linv"]),
            log_c=f64(pre["logc"]),
            cov=f64(pre["cov_flat"].reshape(-1, d, d)),
            curve=stiffness_constants(self.params),
        )
