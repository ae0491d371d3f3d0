"""The compiled kernels: one implementation of each calculation of the fast paths.

Every function here is plain Python written in the subset numba compiles (float scalars,
loops, array indexing, NamedTuples, ``math``, small numpy scratch arrays); this module never
imports numba. :mod:`vilcli.fast.jit` compiles it (``numba.njit(cache=True)``); with
``VIL_NO_JIT=1`` (or without numba) the same functions run as Python on the same arrays,
slowly but with the same arithmetic. They are:

- the learned DS at one point and its explicit Euler integration (any d):
  :func:`ds_velocity_at`, :func:`ds_euler`;
- the stiffness field's K(x), D(x) at one point and at many (d = 2 and 3, closed-form
  eigen-decomposition; the many-point kernel runs without the GIL, for threads):
  :func:`field_kd_at`, :func:`field_kd_block`;
- the impedance controller's torque (:func:`impedance_torque`) and the simulation loop
  around it (:func:`sim_steps`: ``mj_step1``, the torque, ``mj_step2``, the logs and the
  divergence checks; it returns to the caller after a step with contacts).

The entry points (the functions named above) take the layouts of :mod:`vilcli.fast.layouts`,
as those NamedTuples or as their plain tuples (cheaper to pass into numba), and rebuild the
named form with the ``as_*`` helpers; the stiffness field is one flat array (the field
vector, ``vilcli.fast.layouts.field_vector``). Everything else is a helper compiled into
the entry points (LLVM inlines the small ones).

The numpy batch paths (``DSModel.velocity``, ``StiffnessField.evaluate`` with
``numpy.linalg.eigh``) compute the same formulae vectorised; the tests check the kernels
against them (1e-12 relative) and the compiled kernels against these same functions run
as Python.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vilcli.fast.layouts import (
    FIELD_CURVE,
    FIELD_D,
    FIELD_HEAD,
    FIELD_KA,
    FIELD_ROW2,
    FIELD_ROW3,
    ControlParams,
    DSParams,
    DSWork,
    LoopChecks,
    MapParams,
    MjLink,
    RunLog,
    StepBuffers,
    StepScratch,
)

#: Sigma_x(x) is taken as isotropic when the spread of its eigenvalues is at most this
#: fraction of their mean (one unit in the last place): below it the spread is round-off,
#: and the closed-form formulae would divide by underflowed or subnormal numbers (an
#: exactly isotropic component that dominates a point leaves off-diagonals ~1e-120).
ISO_TOL = 2.0**-52

#: A mixture component whose log-weight is this far below the largest one adds nothing to
#: Sigma_x(x) in the field's kernels: its w < 1e-130 is below the round-off of the sum of
#: the w (>= 1), and w^2 Sigma_k < 1e-260 Sigma_k is far below that of Sigma_x's entries.
#: (exp of arguments below about -708 takes libm's slow path and underflows to subnormals,
#: whose arithmetic is slower still: skipping them halved the cost of eq. 7 far from the
#: data.)
LOG_W_FLOOR = -300.0

#: mju_cholFactor's minimum diagonal, used for Lambda^-1 = J M^-1 J^T (6x6).
CHOL_MINDIAG = 1e-12


# =========================================================================== layouts
def as_ds(t: Any) -> DSParams:
    """A :class:`DSParams` from itself or its plain tuple."""
    return DSParams(*t)


def as_control(t: Any) -> ControlParams:
    """A :class:`ControlParams` from itself or its plain tuple."""
    return ControlParams(t[0], t[1], t[2], t[3], t[4])


# =========================================================================== Gaussians
def weights(y: Any, mu: Any, chol_inv: Any, log_w: Any, w: Any) -> float:
    """w[k] = exp(logit_k - max logit) (log-sum-exp); returns their sum (>= 1).

    logit_k = log_w[k] - |L_k^-1 (y - mu_k)|^2 / 2, the log-responsibility before
    normalising (L^-1 lower triangular).
    """
    n = log_w.shape[0]
    d = y.shape[0]
    top = -math.inf
    for k in range(n):
        q = 0.0
        for i in range(d):
            z = 0.0
            for j in range(i + 1):
                z += chol_inv[k, i, j] * (y[j] - mu[k, j])
            q += z * z
        lg = log_w[k] - 0.5 * q
        w[k] = lg
        if lg > top:
            top = lg
    total = 0.0
    for k in range(n):
        w[k] = math.exp(w[k] - top)
        total += w[k]
    return total


# =========================================================================== the DS
def ds_velocity(y: Any, p: DSParams, w: Any, out: Any) -> None:
    """out = f = sum_k h_k(y) A_k y at y = x - x* (d,) [m] -> [m/s]; w: (Ka,) scratch."""
    inv = 1.0 / weights(y, p.mu, p.chol_inv, p.log_weight, w)
    a = p.A  # (fields read once: each read of a NamedTuple's array is reference-counted)
    d = y.shape[0]
    for i in range(d):
        out[i] = 0.0
    for k in range(a.shape[0]):
        h = w[k] * inv
        for i in range(d):
            acc = 0.0
            for j in range(d):
                acc += a[k, i, j] * y[j]
            out[i] += h * acc


def ds_velocity_at(x: Any, params: Any, out: Any) -> None:
    """Entry: out (d,) = f(x) [m/s] at one position x (d,) [m] (demonstrations' frame).

    params: a :class:`DSParams` (or its plain tuple).
    """
    p = as_ds(params)
    y = np.empty(x.shape[0])
    att = p.attractor
    for i in range(x.shape[0]):
        y[i] = x[i] - att[i]
    ds_velocity(y, p, np.empty(p.log_weight.shape[0]), out)


def ds_euler(x0: Any, dt: float, params: Any, work: Any, out: Any) -> None:
    """Entry: explicit Euler of the DS from x0; rows [x_d,i (d) [m], xdot_d,i (d) [m/s]].

    x_d,0 = x0, xdot_d,i = f(x_d,i), x_d,i+1 = x_d,i + dt xdot_d,i: the same arithmetic as
    :func:`ds_velocity_at` called n times. Allocates nothing.

    Args:
        x0: start (d,) [m]; dt: step [s]; params: a :class:`DSParams` (or plain tuple).
        work: a :class:`DSWork` (or plain tuple) of scratch arrays.
        out: (n, 2d) receives the n rows.
    """
    p = as_ds(params)
    y, w = DSWork(*work)
    att = p.attractor
    d = x0.shape[0]
    for i in range(d):
        out[0, i] = x0[i]
    for r in range(out.shape[0]):
        for i in range(d):
            y[i] = out[r, i] - att[i]
        ds_velocity(y, p, w, out[r, d:])
        if r + 1 < out.shape[0]:
            for i in range(d):
                out[r + 1, i] = out[r, i] + dt * out[r, d + i]


# =========================================================================== stiffness
# The field's kernels read its flat vector (``vilcli.fast.layouts.field_vector``): the
# header [d, Ka, the MapParams numbers], then one row per component. Everything per point
# works on float scalars and tuples of them: no array is made or sliced per point, and the
# entry points pass the vector on as an unowned view (:func:`unowned`), so that the helpers
# LLVM does not inline cost no reference counting (an atomic on a count the threads share).
def unowned(a: Any) -> Any:
    """``a`` itself (compiled: a view without an owner, whose passing costs no reference
    counting; valid while ``a`` is, i.e. within the call that made it)."""
    return a


def curve_of(fv: Any) -> MapParams:
    """The sigma -> s map of a field vector (its header's MapParams numbers)."""
    o = FIELD_CURVE
    return MapParams(
        fv[o], fv[o + 1], fv[o + 2], fv[o + 3], fv[o + 4],
        fv[o + 5], fv[o + 6], fv[o + 7], fv[o + 8], fv[o + 9],
    )  # fmt: skip


def stiffness_of_raw(sig_raw: float, m: MapParams) -> float:
    """s(rescale(sigma_raw)) [N/m] (eq. 10-11 after the rescaling) of one raw sigma [m]."""
    sig = m.sigma_min + (sig_raw - m.raw_lo) * m.slope
    if sig < m.stiff_below:
        return m.s_max
    if sig > m.soft_above:
        return m.s_min
    # 1 - tanh(u) = 2 / (1 + exp(2 u)): one exp instead of tanh (twice its cost), and
    # without the cancellation of 1 - tanh(u) for large u
    s = m.s_min + m.p1 * (2.0 / (1.0 + math.exp(2.0 * m.gain * (sig - m.c))))
    if s > m.s_max:
        return m.s_max
    if s < m.s_min:
        return m.s_min
    return s


def s_and_g(lam: float, m: MapParams) -> tuple[float, float]:
    """(s, 2 sqrt(s)) of a Sigma eigenvalue lam [m^2] (negative round-off -> 0)."""
    root = 0.0
    if lam > 0.0:
        root = math.sqrt(lam)
    s = stiffness_of_raw(root, m)
    return s, 2.0 * math.sqrt(s)


def logit3(x0: float, x1: float, x2: float, fv: Any, o: int) -> float:
    """log pi_k - log det L_k - |L_k^-1 (x - mu_k)|^2 / 2 of the 3-D row at fv[o:]."""
    y0 = x0 - fv[o]
    y1 = x1 - fv[o + 1]
    y2 = x2 - fv[o + 2]
    z0 = fv[o + 3] * y0
    z1 = fv[o + 4] * y0 + fv[o + 5] * y1
    z2 = fv[o + 6] * y0 + fv[o + 7] * y1 + fv[o + 8] * y2
    return fv[o + 9] - 0.5 * (z0 * z0 + z1 * z1 + z2 * z2)


def sigma3(x0: float, x1: float, x2: float, fv: Any) -> tuple[float, ...]:
    """Sigma_x(x) = sum_k h_k(x)^2 Sigma_k (eq. 7) [m^2] at x (3-D) [m], as its upper
    triangle (s00, s01, s02, s11, s12, s22).

    h_k by log-sum-exp: a first pass finds the largest logit, a second recomputes each
    (the same numbers) and adds exp(logit - top) and its square; a component below
    ``LOG_W_FLOOR`` adds nothing (its w < 1e-130 does not change the sum of the w, its
    w^2 Sigma_k is below 1e-260 Sigma_k; and exp of an underflowing argument is slow).
    """
    ka = int(fv[FIELD_KA])
    top = -math.inf
    for k in range(ka):
        lg = logit3(x0, x1, x2, fv, FIELD_HEAD + FIELD_ROW3 * k)
        if lg > top:
            top = lg
    tot = 0.0
    s00 = s01 = s02 = s11 = s12 = s22 = 0.0
    for k in range(ka):
        o = FIELD_HEAD + FIELD_ROW3 * k
        t = logit3(x0, x1, x2, fv, o) - top
        if t > LOG_W_FLOOR:
            w = 1.0 if t == 0.0 else math.exp(t)  # (the largest: exp(0) = 1 exactly)
            tot += w
            w2 = w * w
            s00 += w2 * fv[o + 10]
            s01 += w2 * fv[o + 11]
            s02 += w2 * fv[o + 12]
            s11 += w2 * fv[o + 13]
            s12 += w2 * fv[o + 14]
            s22 += w2 * fv[o + 15]
    inv = 1.0 / (tot * tot)
    return (s00 * inv, s01 * inv, s02 * inv, s11 * inv, s12 * inv, s22 * inv)


def sigma2(x0: float, x1: float, fv: Any) -> tuple[float, float, float]:
    """Sigma_x(x) (eq. 7) at x (2-D) as (s00, s01, s11); as :func:`sigma3`."""
    ka = int(fv[FIELD_KA])
    top = -math.inf
    for k in range(ka):
        lg = logit2(x0, x1, fv, FIELD_HEAD + FIELD_ROW2 * k)
        if lg > top:
            top = lg
    tot = 0.0
    s00 = s01 = s11 = 0.0
    for k in range(ka):
        o = FIELD_HEAD + FIELD_ROW2 * k
        t = logit2(x0, x1, fv, o) - top
        if t > LOG_W_FLOOR:
            w = 1.0 if t == 0.0 else math.exp(t)  # (the largest: exp(0) = 1 exactly)
            tot += w
            w2 = w * w
            s00 += w2 * fv[o + 6]
            s01 += w2 * fv[o + 7]
            s11 += w2 * fv[o + 8]
    inv = 1.0 / (tot * tot)
    return (s00 * inv, s01 * inv, s11 * inv)


def logit2(x0: float, x1: float, fv: Any, o: int) -> float:
    """The logit of :func:`logit3` for the 2-D row at fv[o:]."""
    y0 = x0 - fv[o]
    y1 = x1 - fv[o + 1]
    z0 = fv[o + 2] * y0
    z1 = fv[o + 3] * y0 + fv[o + 4] * y1
    return fv[o + 5] - 0.5 * (z0 * z0 + z1 * z1)


def kd2(sig: Any, m: MapParams) -> tuple[Any, Any]:
    """K, D of a 2x2 Sigma (s00, s01, s11), each as (x00, x01, x11).

    Eigenvalues mid +- hypot((a - c) / 2, b), then a secant:
    K = s_b I + q (Sigma - lam_b I), q = (s_a - s_b) / (lam_a - lam_b) (0 when the two
    eigenvalues coincide to round-off, ``ISO_TOL``): exact at both eigenvalues, exactly
    symmetric.
    """
    a, b, c = sig
    mid = 0.5 * (a + c)
    h = math.hypot(0.5 * (a - c), b)
    lam_a = mid + h
    lam_b = mid - h
    s_a, g_a = s_and_g(lam_a, m)
    s_b, g_b = s_and_g(lam_b, m)
    qs = qg = 0.0
    if h > ISO_TOL * mid:  # else isotropic to round-off (and 0.5 / h may overflow)
        ih = 0.5 / h
        qs = (s_a - s_b) * ih
        qg = (g_a - g_b) * ih
    al = s_b - qs * lam_b
    ag = g_b - qg * lam_b
    return (al + qs * a, qs * b, al + qs * c), (ag + qg * a, qg * b, ag + qg * c)


def isolated_eig3(sig: Any) -> tuple[float, float, float]:
    """(lam_iso, spread, trace) of a symmetric 3x3 (s00, s01, s02, s11, s12, s22): the
    eigenvalue best separated from the other two (its gap is at least half the spread).

    Trigonometric formula: lambda = q + 2 p cos(phi + 2 pi j / 3), phi = acos(r) / 3; the
    largest (j = 0) is the isolated one when r >= 0, the smallest (j = 1) when r < 0
    (the difference of the two gaps is 6 p cos(phi + pi / 3)), so one cosine of
    acos(|r|) / 3 gives it. spread <= 0 means Sigma is isotropic to round-off (the
    square root of the spread at most ``ISO_TOL`` times the mean eigenvalue; lam_iso is
    then the mean).
    """
    a, d, e, b, f, c = sig
    tr = a + b + c
    q = tr / 3.0
    aq = a - q
    bq = b - q
    cq = c - q
    ff = f * f
    pp = (aq * aq + bq * bq + cq * cq + 2.0 * (d * d + e * e + ff)) / 6.0
    pr = math.sqrt(pp)
    if pr <= ISO_TOL * q:  # isotropic to round-off (pp * pr may underflow to 0)
        return q, 0.0, tr
    det = aq * (bq * cq - ff) - d * (d * cq - f * e) + e * (d * f - bq * e)
    r = 0.5 * det / (pp * pr)
    u = min(abs(r), 1.0)
    step = 2.0 * pr * math.cos(math.acos(u) / 3.0)
    if r >= 0.0:
        return q + step, pp, tr
    return q - step, pp, tr


def eigvec3(sig: Any, lam: float) -> tuple[float, float, float]:
    """Unit eigenvector of a symmetric 3x3 (upper triangle) for its isolated eigenvalue.

    The column of adj(Sigma - lam I) = mu_a mu_b v v' with the largest diagonal entry
    (the largest cross product of two rows of Sigma - lam I).
    """
    s00, d, e, s11, f, s22 = sig
    r00 = s00 - lam
    r11 = s11 - lam
    r22 = s22 - lam
    j00 = r11 * r22 - f * f
    j11 = r00 * r22 - e * e
    j22 = r00 * r11 - d * d
    a00 = abs(j00)
    a11 = abs(j11)
    a22 = abs(j22)
    if a00 >= a11 and a00 >= a22:
        v0, v1, v2 = j00, e * f - d * r22, d * f - e * r11
    elif a11 >= a22:
        v0, v1, v2 = e * f - d * r22, j11, d * e - r00 * f
    else:
        v0, v1, v2 = d * f - e * r11, d * e - r00 * f, j22
    nn = v0 * v0 + v1 * v1 + v2 * v2
    if nn > 0.0:
        nn = 1.0 / math.sqrt(nn)
        return v0 * nn, v1 * nn, v2 * nn
    return 1.0, 0.0, 0.0  # round-off level spread: any direction will do


def kd3(sig: Any, m: MapParams) -> tuple[Any, Any]:
    """K, D of a 3x3 Sigma (upper triangle), each as its upper triangle, with one
    eigenvector and a secant on the other pair.

    1. the isolated eigenvalue (:func:`isolated_eig3`) and its unit eigenvector v
       (:func:`eigvec3`), lambda_v = v' Sigma v;
    2. the other pair from N = Sigma - t/2 I - (lambda_v - t/2) v v', t = tr - lambda_v:
       lambda_a,b = t/2 +- h with h = ||N||_F / sqrt(2) (no cancellation) (:func:`pair3`);
    3. on the pair's plane f = s(rescale(sqrt(.))) is replaced by its secant through
       (lambda_b, s_b), (lambda_a, s_a), exact at both eigenvalues (:func:`secant3`).

    Well conditioned for near-repeated eigenvalues (the secant absorbs errors in the pair
    to second order); K and D are exactly symmetric. :func:`chunk3` runs the same steps,
    each over a chunk of points.
    """
    iso, spread, tr = isolated_eig3(sig)
    lam_v, mid, h, vv = pair3(sig, iso, spread, tr)
    s_v, g_v = s_and_g(lam_v, m)
    s_a, g_a = s_and_g(mid + h, m)
    s_b, g_b = s_and_g(mid - h, m)
    return secant3(sig, vv, lam_v, mid, h, (s_v, g_v, s_a, g_a, s_b, g_b))


def pair3(sig: Any, iso: float, spread: float, tr: float) -> tuple[float, float, float, Any]:
    """(lambda_v, mid, h, v v') of :func:`kd3` from :func:`isolated_eig3`'s numbers.

    Isotropic to round-off (spread <= 0): lambda_v = mid = iso, h = 0 and v v' = 0, so
    that :func:`secant3` gives s(iso) I.
    """
    if spread <= 0.0:
        return iso, iso, 0.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    a, d, e, b, f, c = sig
    v0, v1, v2 = eigvec3(sig, iso)
    vv = (v0 * v0, v0 * v1, v0 * v2, v1 * v1, v1 * v2, v2 * v2)
    p00, p01, p02, p11, p12, p22 = vv
    lam_v = a * p00 + b * p11 + c * p22 + 2.0 * (d * p01 + e * p02 + f * p12)
    mid = 0.5 * (tr - lam_v)
    dv = lam_v - mid
    n00 = a - mid - dv * p00
    n11 = b - mid - dv * p11
    n22 = c - mid - dv * p22
    n01 = d - dv * p01
    n02 = e - dv * p02
    n12 = f - dv * p12
    h = math.sqrt(0.5 * (n00 * n00 + n11 * n11 + n22 * n22) + n01 * n01 + n02 * n02 + n12 * n12)
    return lam_v, mid, h, vv


def secant3(sig: Any, vv: Any, lam_v: float, mid: float, h: float, sg: Any) -> tuple[Any, Any]:
    """K = s_b I + (s_v - s_b) v v' + q (Sigma - lambda_b I - (lambda_v - lambda_b) v v').

    q = (s_a - s_b) / (lambda_a - lambda_b) (0 when the pair is degenerate), lambda_a,b =
    mid +- h; D likewise with 2 sqrt(s). sig and vv: upper triangles of Sigma and v v';
    sg: (s_v, g_v, s_a, g_a, s_b, g_b), s_* = s(lambda_*), g_* = 2 sqrt(s_*). Returns
    those of K and D.
    """
    s_v, g_v, s_a, g_a, s_b, g_b = sg
    lam_b = mid - h
    qs = qg = 0.0
    if h > 0.0:
        ih = 0.5 / h
        qs = (s_a - s_b) * ih
        qg = (g_a - g_b) * ih
    k_mat = secant_sum(sig, vv, s_b - qs * lam_b, s_v - s_b - qs * (lam_v - lam_b), qs)
    d_mat = secant_sum(sig, vv, g_b - qg * lam_b, g_v - g_b - qg * (lam_v - lam_b), qg)
    return k_mat, d_mat


def secant_sum(sig: Any, vv: Any, al: float, be: float, q: float) -> tuple[float, ...]:
    """al I + be v v' + q Sigma, upper triangles in and out."""
    s00, s01, s02, s11, s12, s22 = sig
    p00, p01, p02, p11, p12, p22 = vv
    return (
        al + be * p00 + q * s00, be * p01 + q * s01, be * p02 + q * s02,
        al + be * p11 + q * s11, be * p12 + q * s12, al + be * p22 + q * s22,
    )  # fmt: skip


def put_sym2(out: Any, tri: Any) -> None:
    """out (2, 2) = the symmetric matrix of upper triangle tri (x00, x01, x11)."""
    out[0, 0] = tri[0]
    out[0, 1] = out[1, 0] = tri[1]
    out[1, 1] = tri[2]


def put_sym3(out: Any, tri: Any) -> None:
    """out (3, 3) = the symmetric matrix of upper triangle tri (x00, x01, x02, x11, ...)."""
    out[0, 0] = tri[0]
    out[0, 1] = out[1, 0] = tri[1]
    out[0, 2] = out[2, 0] = tri[2]
    out[1, 1] = tri[3]
    out[1, 2] = out[2, 1] = tri[4]
    out[2, 2] = tri[5]


def field_kd(x: Any, fv: Any, m: MapParams, k_out: Any, d_out: Any) -> None:
    """K(x) [N/m] and D(x) [N s/m] (d, d) at one position x (>= d entries) [m], d = 2 or 3.

    fv: the field vector (d is its header's), m: :func:`curve_of` it.
    """
    if fv[FIELD_D] == 2.0:
        k2, d2 = kd2(sigma2(x[0], x[1], fv), m)
        put_sym2(k_out, k2)
        put_sym2(d_out, d2)
    else:
        k3, d3 = kd3(sigma3(x[0], x[1], x[2], fv), m)
        put_sym3(k_out, k3)
        put_sym3(d_out, d3)


def field_kd_at(x: Any, field: Any, k_out: Any, d_out: Any) -> None:
    """Entry: K(x), D(x) (d, d) at one position x (d,) [m]; field: the field vector."""
    if x.shape[0] != int(field[FIELD_D]):
        raise ValueError("x does not have the field's dimension")
    fv = unowned(field)
    field_kd(unowned(x), fv, curve_of(fv), unowned(k_out), unowned(d_out))


#: Points per chunk of :func:`field_kd_block` (d = 3; its scratch rows are this long).
KD_CHUNK = 64
#: Scratch rows of :func:`chunk3`: Sigma (6), lambda_v, mid, h, v v' (6), s and g (6).
KD_ROWS = 6 + 3 + 6 + 6


def field_kd_block(xs: Any, field: Any, first: int, end: int, k_out: Any, d_out: Any) -> None:
    """Entry: K, D (P, d, d) at the points first .. end - 1 of xs (P, d) [m].

    The same arithmetic per point as :func:`field_kd_at`, whatever the block (d = 3 in
    chunks, :func:`chunk3`). Compiled without the GIL, so that threads can share the
    points.
    """
    if xs.shape[1] != int(field[FIELD_D]):
        raise ValueError("xs does not have the field's dimension")
    fv = unowned(field)
    m = curve_of(fv)
    pts, ks, ds = unowned(xs), unowned(k_out), unowned(d_out)
    if fv[FIELD_D] == 2.0:
        for p in range(first, end):
            field_kd(pts[p], fv, m, ks[p], ds[p])
        return
    sc = unowned(np.empty((KD_ROWS, KD_CHUNK)))
    for c0 in range(first, end, KD_CHUNK):
        chunk3(pts, c0, min(KD_CHUNK, end - c0), fv, m, sc, ks, ds)


def chunk3(pts: Any, c0: int, n: int, fv: Any, m: MapParams, sc: Any, ks: Any, ds: Any) -> None:
    """K, D at the points c0 .. c0 + n - 1: each step of :func:`kd3` (after
    :func:`sigma3`) over the n points before the next (the same numbers as point by
    point), so that the points' independent work overlaps in the processor."""
    for i in range(n):
        x = pts[c0 + i]
        sig = sigma3(x[0], x[1], x[2], fv)
        for r in range(6):
            sc[r, i] = sig[r]
    for i in range(n):
        sig = (sc[0, i], sc[1, i], sc[2, i], sc[3, i], sc[4, i], sc[5, i])
        iso, spread, tr = isolated_eig3(sig)
        lam_v, mid, h, vv = pair3(sig, iso, spread, tr)
        sc[6, i] = lam_v
        sc[7, i] = mid
        sc[8, i] = h
        for r in range(6):
            sc[9 + r, i] = vv[r]
    for i in range(n):
        s_v, g_v = s_and_g(sc[6, i], m)
        s_a, g_a = s_and_g(sc[7, i] + sc[8, i], m)
        s_b, g_b = s_and_g(sc[7, i] - sc[8, i], m)
        sc[15, i], sc[16, i], sc[17, i] = s_v, g_v, s_a
        sc[18, i], sc[19, i], sc[20, i] = g_a, s_b, g_b
    for i in range(n):
        sig = (sc[0, i], sc[1, i], sc[2, i], sc[3, i], sc[4, i], sc[5, i])
        vv = (sc[9, i], sc[10, i], sc[11, i], sc[12, i], sc[13, i], sc[14, i])
        sg = (sc[15, i], sc[16, i], sc[17, i], sc[18, i], sc[19, i], sc[20, i])
        k3, d3 = secant3(sig, vv, sc[6, i], sc[7, i], sc[8, i], sg)
        put_sym3(ks[c0 + i], k3)
        put_sym3(ds[c0 + i], d3)


# =========================================================================== controller
def chol_factor(mat: Any, mindiag: float) -> None:
    """In-place lower Cholesky factor of a symmetric (n, n) matrix, as ``mju_cholFactor``.

    Pivots below ``mindiag`` are raised to it (so a rank-deficient J M^-1 J^T still gives
    a finite factor). Only the lower triangle is read and written.
    """
    n = mat.shape[0]
    for j in range(n):
        t = mat[j, j]
        for k in range(j):
            t -= mat[j, k] * mat[j, k]
        if t < mindiag:
            t = mindiag
        ljj = math.sqrt(t)
        mat[j, j] = ljj
        inv = 1.0 / ljj
        for i in range(j + 1, n):
            t = mat[i, j]
            for k in range(j):
                t -= mat[i, k] * mat[j, k]
            mat[i, j] = t * inv


def chol_solve(low: Any, b: Any, out: Any) -> None:
    """out = (L L^T)^-1 b for the factor of :func:`chol_factor`; b (n,), out (n,)."""
    n = low.shape[0]
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= low[i, k] * out[k]
        out[i] = t / low[i, i]
    for i in range(n - 1, -1, -1):
        t = out[i]
        for k in range(i + 1, n):
            t -= low[k, i] * out[k]
        out[i] = t / low[i, i]


def step_stiffness(sens: Any, ref: Any, ctl: ControlParams, s: StepScratch) -> None:
    """s.kd = K, D of this step: ``ctl.kd`` (mode 0) or the field at x (1) / x_d (2)."""
    kd = s.kd
    if ctl.mode == 0:
        given = ctl.kd
        for i in range(3):
            for j in range(3):
                kd[0, i, j] = given[0, i, j]
                kd[1, i, j] = given[1, i, j]
        return
    fv = ctl.field
    field_kd(ref if ctl.mode == 2 else sens, fv, curve_of(fv), kd[0], kd[1])


def null_space_z(buf: StepBuffers, s: StepScratch) -> None:
    """s.z = Lambda J M^-1 tau_0, Lambda = (J M^-1 J^T)^-1, from buf.jac, buf.xm, s.tau0."""
    xm, jac, tau0, y, lam = buf.xm, buf.jac, s.tau0, s.y, s.lam
    nv = tau0.shape[0]
    for r in range(6):
        t = 0.0
        for j in range(nv):
            t += xm[r, j] * tau0[j]
        y[r] = t
    for r in range(6):  # lower triangle of J M^-1 J^T, then its Cholesky factor
        for c in range(r + 1):
            t = 0.0
            for j in range(nv):
                t += xm[r, j] * jac[c, j]
            lam[r, c] = t
    chol_factor(lam, CHOL_MINDIAG)
    chol_solve(lam, y, s.z)


def impedance_torque(
    buf: StepBuffers,
    state: Any,
    ref: Any,
    ctl: ControlParams,
    s: StepScratch,
    k_out: Any,
    tau_out: Any,
) -> None:
    """The torque law of ``vilcli.sim.controller`` from MuJoCo's per-step quantities.

    tau = J^T (W - z) + tau_0 + n with W = [K e + D edot; G_r [-omega; -quat]],
    tau_0 = G_n [q; qdot; ctrl; 1] and z = Lambda J M^-1 tau_0, Lambda = (J M^-1 J^T)^-1
    (so J^T (-z) + tau_0 = N^T tau_0, the dynamically consistent null-space torque).

    Args:
        buf: buf.jac (6, nv) site Jacobian, buf.xm (6, nv) J M^-1, buf.bias (nv,)
            qfrc_bias [N m], buf.sens sensors [x [m]; xdot [m/s]; omega [rad/s]; quat; ...].
        state: (ns,) [q; qdot; ctrl; 1]; ref: (>= 13,) [x_d [m]; xdot_d [m/s]; 0 (7)].
        ctl: the gains and the stiffness source; s: scratch arrays.
        k_out: (3, 3) receives the K used; tau_out: (nv,) the commanded torques [N m].
    """
    sens, bias, jac = buf.sens, buf.bias, buf.jac
    gn, grot = ctl.gn, ctl.grot
    kv, tau0, z, wz = s.kd, s.tau0, s.z, s.wz
    nv = bias.shape[0]
    step_stiffness(sens, ref, ctl, s)
    for i in range(3):
        for j in range(3):
            k_out[i, j] = kv[0, i, j]
    for i in range(nv):  # tau_0 = G_n [q; qdot; ctrl; 1]
        t = 0.0
        for j in range(state.shape[0]):
            t += gn[i, j] * state[j]
        tau0[i] = t
    null_space_z(buf, s)
    for i in range(3):  # wz = W - z, then tau = J^T wz + tau_0 + n
        t = -z[i]
        for j in range(3):
            t += kv[0, i, j] * (ref[j] - sens[j]) + kv[1, i, j] * (ref[3 + j] - sens[3 + j])
        wz[i] = t
        t = -z[3 + i]
        for j in range(7):
            t += grot[i, j] * (ref[6 + j] - sens[6 + j])
        wz[3 + i] = t
    for j in range(nv):
        t = tau0[j] + bias[j]
        for r in range(6):
            t += jac[r, j] * wz[r]
        tau_out[j] = t


def impedance_torque_at(
    buf: Any, state: Any, ref: Any, ctl: Any, scratch: Any, k_out: Any, tau_out: Any
) -> None:
    """Entry: :func:`impedance_torque` from the layouts or their plain tuples."""
    s = StepScratch(*scratch)
    impedance_torque(StepBuffers(*buf), state, ref, as_control(ctl), s, k_out, tau_out)


# =========================================================================== simulation
def mj_step1(mj: MjLink) -> None:
    """``mj_step1(m, d)`` (compiled: a direct call of MuJoCo's C function)."""
    mj.step1(mj.model, mj.data)


def mj_step2(mj: MjLink) -> None:
    """``mj_step2(m, d)``."""
    mj.step2(mj.model, mj.data)


def mj_jac_site(mj: MjLink, jac: Any) -> None:
    """``mj_jacSite(m, d, jac[0:3], jac[3:6], site)``: jac (6, nv) [linear; angular]."""
    mj.jac_site(mj.model, mj.data, jac[0:3], jac[3:6], mj.site)


def mj_solve_m(mj: MjLink, x: Any, y: Any) -> None:
    """``mj_solveM(m, d, x, y)``: x (n, nv) = y M^-1 row by row."""
    mj.solve_m(mj.model, mj.data, x, y)


def mj_ncon(mj: MjLink) -> int:
    """``data.ncon``: the contacts MuJoCo found in this step's ``mj_step1`` (compiled: read
    at the address ``mj.ncon``, 0 when that is unknown)."""
    return int(mj.data.ncon)


def state_row(buf: StepBuffers, row: Any) -> None:
    """row = [qpos; qvel; ctrl; userdata] (what ``mj_getState`` writes for these four)."""
    qpos, qvel, ctrl, user = buf.qpos, buf.qvel, buf.ctrl, buf.userdata
    nq, nv, nu = qpos.shape[0], qvel.shape[0], ctrl.shape[0]
    for i in range(nq):
        row[i] = qpos[i]
    for i in range(nv):
        row[nq + i] = qvel[i]
    for i in range(nu):
        row[nq + nv + i] = ctrl[i]
    for i in range(user.shape[0]):
        row[nq + nv + nu + i] = user[i]


def control_step(
    mj: MjLink, buf: StepBuffers, ctl: ControlParams, s: StepScratch, log: RunLog, i: int
) -> None:
    """Step i after ``mj_step1``: log the state, J and J M^-1, the torque, ``mj_step2``."""
    row = log.states[i]
    state_row(buf, row)
    mj_jac_site(mj, buf.jac)
    mj_solve_m(mj, buf.xm, buf.jac)  # each row of J solved with M: xm = J M^-1
    impedance_torque(buf, row, log.ref[i], ctl, s, log.k[i], buf.ctrl)
    mj_step2(mj)
    sens, logged = buf.sens, log.sens
    for j in range(sens.shape[0]):
        logged[i, j] = sens[j]


def check_step(buf: StepBuffers, row: Any, k: LoopChecks) -> None:
    """Step's share of its block's checks: row (the state before it) [q; qdot] and the
    torques it commanded (buf.ctrl) finite, and the saturation run (any joint beyond its
    limit) counted."""
    ctrl, lim, st = buf.ctrl, k.limits, k.state
    nv = ctrl.shape[0]
    for j in range(2 * nv):
        if not math.isfinite(row[j]):
            st[1] = 1
    sat = False
    for j in range(nv):
        t = ctrl[j]
        if not math.isfinite(t):
            st[1] = 1
        if abs(t) > lim[j]:
            sat = True
    if sat:
        st[0] += 1
        if st[0] > k.sat_limit:
            st[2] = 1
    else:
        st[0] = 0


def end_block(buf: StepBuffers, log: RunLog, k: LoopChecks, e: int) -> bool:
    """The end of a block at step e: row e's ctrl set (the torques of step e - 1), the
    verdict into k.out (see :class:`LoopChecks`); True if the block diverged."""
    ctrl, states, st, out, warn = buf.ctrl, log.states, k.state, k.out, k.warnings
    nv = ctrl.shape[0]
    for j in range(nv):
        states[e, 2 * nv + j] = ctrl[j]
    reason = 0
    if st[1] != 0:
        reason = 1
    elif st[2] != 0:
        reason = 2
    else:
        for w in k.bad:
            if warn[w] > 0:
                reason = 3
                break
    st[1] = 0
    st[2] = 0
    out[0] = reason
    out[1] = e
    return reason != 0


def sim_steps(
    mj: Any, buf: Any, ctl: Any, scratch: Any, log: Any, checks: Any, span: Any, stepped: bool
) -> int:
    """Entry: control steps span[0] .. span[1] - 1 of a run (layouts or their plain tuples).

    Each step is ``mj_step1``, :func:`control_step` (state row, Jacobian, J M^-1, torque
    into data.ctrl, ``mj_step2``, sensor row) and :func:`check_step`; a block of checks
    ends at each multiple of ``checks.every`` and at span[2] (:func:`end_block`).
    ``stepped``: the caller has already run ``mj_step1`` of step span[0] (to evaluate a
    Python stiffness callable in between). Stops after a block that diverged or after a
    step in which MuJoCo found contacts (``data.ncon`` > 0), so that the caller can
    record them, and returns that step (``checks.out`` says whether the block diverged);
    returns -1 when it ran every step. Allocates nothing.
    """
    link = MjLink(*mj)
    b = StepBuffers(*buf)
    c = as_control(ctl)
    s = StepScratch(*scratch)
    g = RunLog(*log)
    k = LoopChecks(*checks)
    first, end, last = span[0], span[1], span[2]
    every = k.every
    for i in range(first, end):
        if i > first or not stepped:
            mj_step1(link)
        control_step(link, b, c, s, g, i)
        check_step(b, g.states[i], k)
        e = i + 1
        if (e == last or e % every == 0) and end_block(b, g, k, e):
            return i
        if mj_ncon(link) > 0:
            return i
    return -1
