"""A trust-region Newton method with an exact Hessian (small dense problems).

Minimises a smooth f: R^n -> R given its value and gradient, and its Hessian, for n up to
a few hundred. Each iteration solves the trust-region subproblem

    min_s  g^T s + s^T H s / 2   s.t.  |s| <= radius

exactly from the eigendecomposition of the Hessian (Moré & Sorensen 1983, with the "hard
case"), so negative curvature is followed rather than ignored: a saddle point of the
parametrisation is left along its descent direction. The trust region is a plain ball:
the SEDS parameters live in normalised units where that works better than Moré's
diagonal scaling (measured on LASA: 20-50 % fewer iterations); ``scale=True`` uses
``|D s| <= radius`` with ``D_i = max over iterations of sqrt(|H_ii|)`` instead.

A step is accepted when the actual decrease is at least 1e-4 of the predicted one; the
radius is halved/quartered or doubled by the usual ratio test.

Stopping rule (never on the function value alone):

- ``gtol``: the largest gradient entry is at most ``gtol`` (``converged``);
- rounding: the model's predicted decrease of a step inside the trust region from a
  positive definite Hessian (a full Newton step) is below ``rtol (1 + |f|)``, i.e. no
  further decrease is resolvable in floating point; the step is taken and the method stops
  (``converged``; the point is then within one Newton step of rounding level). The same
  holds where the Hessian is singular to rounding (eigenvalues within ``FLAT_CURVATURE`` of
  its largest, of either sign: e.g. the factor B_k of ``A_k + A_k^T = -2 (B_k B_k^T + m I)``
  at an optimum where ``B_k`` loses rank turns freely without changing A_k) and the Newton
  decrement with those eigenvalues floored (:func:`newton_decrement`) is below the rounding
  level, and a step whose predicted decrease is below it was rejected: a smaller step
  predicts even less, so the trust region would only shrink until it collapsed; the method
  stops at the current point (``converged``);
- ``max_iter`` iterations (not converged), or a radius that fell below ``1e-14 (1 + |D x|)``
  (not converged: the model does not predict the function).

Deterministic: the same inputs give the same iterates (no randomness, no threading).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

FunGrad = Callable[[np.ndarray], tuple[float, np.ndarray]]
Hessian = Callable[[np.ndarray], np.ndarray]

#: Relative floor of the scaling D (relative to its largest entry).
_SCALE_FLOOR = 1e-8


@dataclass(frozen=True, eq=False)
class NewtonResult:
    """Outcome of :func:`trust_region_newton`.

    Attributes:
        x: the final point (n,).
        fun: f(x); grad: its gradient (n,).
        iterations: iterations (subproblems solved); evaluations: f evaluations;
            hessians: Hessian evaluations.
        converged: stopped by the gradient or the rounding test.
        message: why it stopped.
        min_eig: smallest eigenvalue of the last Hessian (``D^-1 H D^-1`` if scaled).
        max_eig: its largest eigenvalue.
    """

    x: np.ndarray
    fun: float
    grad: np.ndarray
    iterations: int
    evaluations: int
    hessians: int
    converged: bool
    message: str
    min_eig: float
    max_eig: float


def solve_subproblem(
    lam: np.ndarray, vec: np.ndarray, g: np.ndarray, radius: float
) -> tuple[np.ndarray, bool]:
    """Exact solution of ``min g^T s + s^T H s / 2, |s| <= radius`` for ``H = V diag(lam) V^T``.

    Args:
        lam: (n,) eigenvalues, ascending; vec: (n, n) eigenvectors (columns).
        g: (n,) gradient.
        radius: trust-region radius (> 0).

    Returns:
        (step s (n,), whether it is the interior Newton step of a positive definite H).
    """
    gv = vec.T @ g
    lmin = float(lam[0])
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    if lmin > 1e-12 * scale:
        z = -gv / lam
        if float(np.linalg.norm(z)) <= radius:
            return vec @ z, True
    # boundary solution: mu > max(0, -lmin) with |z(mu)| = radius
    lo = max(0.0, -lmin)
    norm_g = float(np.linalg.norm(gv))

    def z_of(mu: float) -> np.ndarray:
        return -gv / (lam + mu)

    # hard case: |z(lo+)| < radius with g (numerically) orthogonal to the lowest eigenspace
    low = lam <= lmin + 1e-12 * scale
    g_low = float(np.linalg.norm(gv[low]))
    if g_low <= 1e-12 * max(norm_g, 1e-300):
        rest = ~low
        z = np.zeros_like(gv)
        z[rest] = -gv[rest] / (lam[rest] - lmin) if lo > 0 else -gv[rest] / lam[rest]
        nz = float(np.linalg.norm(z))
        if nz <= radius:
            tau = np.sqrt(max(radius * radius - nz * nz, 0.0))
            j = int(np.flatnonzero(low)[0])
            sign = -1.0 if gv[j] > 0 else 1.0
            z[j] += sign * tau
            return vec @ z, False
    # |z(mu)| decreases in mu: bracket then safeguarded Newton on 1/|z| - 1/radius
    mu_lo = lo
    mu_hi = lo + norm_g / radius + scale
    mu = lo + max(norm_g / radius - lmin, 0.0) * 0.5 + 1e-12 * scale
    mu = min(max(mu, mu_lo + 1e-15 * scale), mu_hi)
    for _ in range(100):
        z = z_of(mu)
        nz = float(np.linalg.norm(z))
        if abs(nz - radius) <= 1e-10 * radius:
            break
        if nz > radius:
            mu_lo = mu
        else:
            mu_hi = mu
        # d|z|/dmu = -sum z_i^2 / (lam_i + mu) / |z|
        dn = -float(np.sum(z * z / (lam + mu))) / nz
        phi = 1.0 / nz - 1.0 / radius
        dphi = -dn / (nz * nz)
        cand = mu - phi / dphi if dphi != 0 else 0.5 * (mu_lo + mu_hi)
        mu = cand if mu_lo < cand < mu_hi else 0.5 * (mu_lo + mu_hi)
    return vec @ z_of(mu), False


#: Eigenvalues of the (scaled) Hessian within this fraction of its largest one are
#: treated as zero by :func:`newton_decrement`: the exact Hessian is accurate to about
#: 1e-13 of its norm, so a smaller eigenvalue (of either sign) is rounding, not curvature.
FLAT_CURVATURE = 1e-10


def newton_decrement(lam: np.ndarray, vec: np.ndarray, g: np.ndarray) -> float:
    """The decrease a Newton step could give, ``g^T H^+ g / 2``, where eigenvalues below
    ``FLAT_CURVATURE`` times the largest count as that floor; ``inf`` if H has a negative
    eigenvalue beyond the floor (real negative curvature: no bound on the decrease).

    Args:
        lam: (n,) ascending eigenvalues of H; vec: (n, n) its eigenvectors; g: (n,) gradient.
    """
    tau = FLAT_CURVATURE * max(float(np.max(np.abs(lam))), 1e-300)
    if float(lam[0]) < -tau:
        return float("inf")
    gv = vec.T @ g
    return 0.5 * float(np.sum(gv * gv / np.maximum(lam, tau)))


@dataclass
class _State:
    """The iterate of :func:`trust_region_newton`: x (n,), f(x), its gradient (n,), the
    trust-region radius, evaluations so far, and the stop flag and message."""

    x: np.ndarray
    f: float
    g: np.ndarray
    radius: float
    evaluations: int
    converged: bool = False
    stopped: bool = False
    message: str = "iteration limit"


def _trust_region_step(
    fun: FunGrad,
    st: _State,
    hs: np.ndarray,
    eig: tuple[np.ndarray, np.ndarray],
    d: np.ndarray,
    *,
    rtol: float,
    max_radius: float,
) -> None:
    """One accepted step (or a stop) from ``st``; updates ``st`` in place.

    ``hs`` (n, n) is the scaled Hessian ``D^-1 H D^-1``, ``eig`` its ascending eigenvalues (n,) and
    eigenvectors (n, n), ``d`` (n,) the scaling D.
    """
    lam, vec = eig
    gs = st.g / d
    noise = rtol * (1.0 + abs(st.f))
    flat = newton_decrement(lam, vec, gs) <= noise
    while True:
        step, newton = solve_subproblem(lam, vec, gs, st.radius)
        s = step / d
        pred = -float(gs @ step + 0.5 * step @ (hs @ step))
        xn = st.x + s
        fn, gn = fun(xn)
        st.evaluations += 1
        snorm = float(np.linalg.norm(step))
        if newton and pred <= noise:
            # no decrease left to resolve: take the Newton step unless it made f worse
            # by more than rounding, then stop
            if np.isfinite(fn) and fn <= st.f + 10.0 * noise:
                st.x, st.f, st.g = xn, fn, gn
            st.converged = st.stopped = True
            st.message = "predicted decrease below rounding"
            return
        actual = st.f - fn if np.isfinite(fn) else -np.inf
        ratio = actual / pred if pred > 0 else -np.inf
        if flat and pred <= noise and ratio < 1e-4:
            # a Hessian singular to rounding, a step the model cannot resolve, and rounding
            # rejected it: a smaller step resolves less, so stop here
            st.converged = st.stopped = True
            st.message = "predicted decrease below rounding"
            return
        if ratio < 0.25:
            st.radius = 0.25 * snorm
        elif ratio > 0.75 and snorm >= 0.99 * st.radius:
            st.radius = min(2.0 * st.radius, max_radius)
        if ratio >= 1e-4:
            st.x, st.f, st.g = xn, fn, gn
            return
        if st.radius <= 1e-14 * (1.0 + float(np.linalg.norm(d * st.x))):
            st.stopped = True
            st.message = "trust region collapsed"
            return


def trust_region_newton(
    fun: FunGrad,
    hess: Hessian,
    x0: np.ndarray,
    *,
    max_iter: int = 200,
    gtol: float = 1e-9,
    rtol: float = 1e-15,
    radius: float = 0.3,
    max_radius: float = 1e3,
    scale: bool = False,
) -> NewtonResult:
    """Minimise ``fun`` from ``x0`` (see the module docstring).

    Args:
        fun: x -> (f(x), gradient (n,)); +inf (any gradient) marks points outside the domain.
        hess: x -> Hessian (n, n), symmetric.
        x0: start (n,), with finite f.
        max_iter: iteration limit.
        gtol: gradient test (largest entry).
        rtol: rounding test (relative predicted decrease).
        radius: initial trust-region radius.
        max_radius: largest radius.
        scale: use Moré's diagonal scaling of the trust region.

    Raises:
        ValueError: f(x0) is not finite.
    """
    x = np.array(x0, dtype=np.float64)
    f, g = fun(x)
    if not np.isfinite(f):
        raise ValueError("the objective is not finite at the start")
    st = _State(x=x, f=f, g=g, radius=radius, evaluations=1)
    h = hess(x)
    n_hess = 1
    diag = np.sqrt(np.abs(np.diag(h)))
    lam = np.zeros(1)
    it = 0
    while True:
        if float(np.max(np.abs(st.g), initial=0.0)) <= gtol:
            st.converged, st.message = True, "gradient below gtol"
            break
        if it >= max_iter:
            break
        it += 1
        if scale:
            diag = np.maximum(diag, np.sqrt(np.abs(np.diag(h))))
            d = np.maximum(diag, _SCALE_FLOOR * max(float(diag.max()), 1e-300))
        else:
            d = np.ones_like(st.x)
        hs = h / d[:, None] / d[None, :]
        lam, vec = np.linalg.eigh(0.5 * (hs + hs.T))
        _trust_region_step(fun, st, hs, (lam, vec), d, rtol=rtol, max_radius=max_radius)
        if st.stopped:
            break
        h = hess(st.x)
        n_hess += 1
        if not np.all(np.isfinite(h)):
            st.message = "non-finite Hessian"
            break
    return NewtonResult(
        x=st.x,
        fun=float(st.f),
        grad=st.g,
        iterations=it,
        evaluations=st.evaluations,
        hessians=n_hess,
        converged=st.converged,
        message=st.message,
        min_eig=float(lam[0]),
        max_eig=float(lam[-1]),
    )
