"""The Savitzky-Golay filter along the first axis, in numpy (no scipy.signal).

``savgol(x, window, order, deriv, delta)`` gives the same numbers, bit for bit, as
``scipy.signal.savgol_filter(x, window, order, deriv=deriv, delta=delta, axis=0,
mode="interp")`` for an odd ``window`` (tested against it): the same least-squares
coefficients (LAPACK gelsd through ``numpy.linalg.lstsq``), the same sums in the same
order as ``scipy.ndimage.convolve1d`` in the interior (which folds a symmetric or
antisymmetric window), and the same scaled polynomial fits at both ends. It exists because
importing ``scipy.signal`` costs about 2 s of CPU (it parses the docstrings of hundreds of
functions), more than the whole of ``vil preprocess`` otherwise.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = float(np.finfo(np.float64).eps)


def savgol_coeffs(window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Convolution coefficients, shape (window,), of the centred filter (odd ``window``)."""
    if deriv > order:
        return np.zeros(window)
    half = window // 2
    t = np.arange(-half, window - half, dtype=np.float64)[::-1]  # reversed: convolution
    design = t ** np.arange(order + 1, dtype=np.float64).reshape(-1, 1)
    rhs = np.zeros(order + 1)
    rhs[deriv] = float(math.factorial(deriv)) / (delta**deriv)
    return np.linalg.lstsq(design, rhs, rcond=_EPS * max(design.shape))[0]


def _fold(weights: np.ndarray) -> int:
    """1 for a symmetric window, -1 for an antisymmetric one, else 0 (within eps, as
    ``scipy.ndimage`` decides whether to fold the sum)."""
    half = len(weights) // 2
    left, right = weights[half - 1 :: -1][:half], weights[half + 1 :]
    if np.all(np.abs(right - left) <= _EPS):
        return 1
    if np.all(np.abs(right + left) <= _EPS):
        return -1
    return 0


def _interior(x: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The correlation of ``x`` with ``weights`` (correlation order) at the samples whose
    whole window lies inside, shape (n - window + 1, ...)."""
    size = len(weights)
    half = size // 2
    n = x.shape[0]

    def shifted(j: int) -> np.ndarray:
        return x[half + j : n - half + j]

    fold = _fold(weights)
    if fold == 0:
        out = shifted(size - half - 1) * weights[size - 1]
        for j in range(-half, size - half - 1):
            out = out + shifted(j) * weights[half + j]
        return out
    out = shifted(0) * weights[half]
    for j in range(-half, 0):
        pair = shifted(j) + shifted(-j) if fold > 0 else shifted(j) - shifted(-j)
        out = out + pair * weights[half + j]
    return out


def _edge(segment: np.ndarray, order: int, deriv: int, delta: float, at: np.ndarray) -> np.ndarray:
    """The polynomial of degree ``order`` fitted to ``segment`` ((window, k), sample
    index as abscissa), differentiated ``deriv`` times, at the indices ``at``."""
    t = np.arange(0, segment.shape[0], dtype=segment.dtype)
    lhs = t[:, None] ** np.arange(order + 1, dtype=t.dtype)[::-1][None, :]
    scale = np.sqrt(np.sum(lhs * lhs, axis=0))
    lhs /= scale
    coef = np.linalg.lstsq(lhs, segment, rcond=t.shape[0] * _EPS)[0]
    coef = (coef.T / scale).T
    n_coef = coef.shape[0]
    if deriv > 0:
        if n_coef <= deriv:
            coef = np.zeros_like(coef[:1])
        else:
            coef = np.array(coef[:-deriv], copy=True)
            for k in range(deriv):
                coef *= np.arange(n_coef - k - 1, deriv - k - 1, -1, dtype=coef.dtype)[:, None]
    pts = at.astype(coef.dtype).reshape(-1, 1)
    values = np.zeros_like(pts)
    for row in coef:
        values = values * pts + row
    return values / (delta**deriv)


def savgol(
    x: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0
) -> np.ndarray:
    """Savitzky-Golay smoothing (``deriv`` = 0) or derivative of ``x`` along axis 0.

    Args:
        x: samples, shape (n, ...), n >= window, uniformly spaced by ``delta``.
        window: odd window length [samples]; order: polynomial degree (< window).
        deriv: derivative order; delta: sample spacing [s].
    Returns:
        shape of ``x``: the filtered samples (the derivative per ``delta**deriv``); the
        ``window // 2`` samples at each end come from a polynomial fitted to the first or
        last ``window`` samples.
    """
    x = np.asarray(x, dtype=np.float64)
    if window % 2 != 1 or window > x.shape[0] or order >= window:
        raise ValueError(f"need an odd window <= {x.shape[0]} samples above the order {order}")
    coeffs = savgol_coeffs(window, order, deriv, delta)
    n, half = x.shape[0], window // 2
    y = np.zeros_like(x)
    y[half : n - half] = _interior(x, coeffs[::-1])
    flat = x.reshape(n, -1)
    for start, lo, hi in ((0, 0, half), (n - window, n - half, n)):
        values = _edge(flat[start : start + window], order, deriv, delta, np.arange(lo, hi) - start)
        y[lo:hi] = values.reshape((hi - lo, *x.shape[1:]))
    return y
