"""The numpy Savitzky-Golay filter gives scipy.signal's numbers bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_coeffs as scipy_coeffs
from scipy.signal import savgol_filter

from vilcli.data.savgol import savgol, savgol_coeffs


@pytest.mark.parametrize("seed", range(40))
def test_same_bits_as_scipy_signal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    window = int(rng.choice([3, 5, 7, 9, 11, 15, 21, 31]))
    order = int(rng.integers(1, min(4, window - 1) + 1))
    deriv = int(rng.integers(0, order + 2))  # deriv > order: zeros, as scipy
    delta = float(rng.uniform(1e-3, 0.1))
    n, d = int(rng.integers(window, 300)), int(rng.integers(1, 4))
    x = np.cumsum(rng.normal(size=(n, d)), axis=0) * 10 ** rng.uniform(-3, 1)
    want = savgol_filter(x, window, order, deriv=deriv, delta=delta, axis=0, mode="interp")
    assert np.array_equal(savgol(x, window, order, deriv, delta), want)
    assert np.array_equal(
        savgol_coeffs(window, order, deriv, delta), scipy_coeffs(window, order, deriv, delta)
    )


def test_one_dimensional_and_window_equal_to_length() -> None:
    x = np.sin(np.linspace(0.0, 3.0, 9))
    want = savgol_filter(x, 9, 2, deriv=1, delta=0.1, mode="interp")
    assert np.array_equal(savgol(x, 9, 2, 1, 0.1), want)


def test_a_polynomial_is_reproduced_with_its_derivative() -> None:
    t = np.linspace(0.0, 1.0, 51)
    x = 1.0 - 2.0 * t + 3.0 * t**2
    h = float(t[1] - t[0])
    np.testing.assert_allclose(savgol(x, 7, 2), x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(savgol(x, 7, 2, deriv=1, delta=h), -2.0 + 6.0 * t, atol=1e-10)


@pytest.mark.parametrize(("window", "order", "n"), [(4, 2, 10), (7, 7, 10), (9, 2, 8)])
def test_bad_windows_are_refused(window: int, order: int, n: int) -> None:
    with pytest.raises(ValueError, match="odd window"):
        savgol(np.zeros(n), window, order)
