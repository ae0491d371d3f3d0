"""Preprocessing: derivatives of analytic curves, resampling, trimming, dedup, errors."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vilcli.artifacts.demoset import read_demoset, write_demoset
from vilcli.data.demoset import DemoSet
from vilcli.data.preprocess import PreprocessConfig, preprocess, slerp
from vilcli.errors import ConfigError, InputError


def _one(t: np.ndarray, x: np.ndarray) -> DemoSet:
    return DemoSet.from_demos([t], [x.reshape(len(t), -1)])


@settings(max_examples=25, deadline=None)
@given(
    amp=st.floats(0.1, 10.0),
    freq=st.floats(0.2, 2.0),
    phase=st.floats(0.0, 6.0),
    method=st.sampled_from(["central", "savgol"]),
)
def test_derivative_of_sine(amp: float, freq: float, phase: float, method: str) -> None:
    """d/dt A sin(wt + p): error within the truncation bound h^2 |x'''| / 3 (one-sided ends).

    For A sin(wt), |x'''| <= A w^3; so the bound relative to the peak speed A w is h^2 w^2 / 3.
    """
    t = np.linspace(0.0, 3.0, 601)  # 200 Hz
    w = 2 * np.pi * freq
    x = np.column_stack([amp * np.sin(w * t + phase), amp * np.cos(w * t + phase)])
    out = preprocess(_one(t, x), PreprocessConfig(differentiate=method)).demos
    true = np.column_stack([amp * w * np.cos(w * t + phase), -amp * w * np.sin(w * t + phase)])
    assert out.xdot is not None
    err = np.abs(out.xdot[:-1] - true[:-1]).max()
    h = t[1] - t[0]
    assert err <= (h**2 * w**2 / 3 + 1e-9) * amp * w
    np.testing.assert_array_equal(out.xdot[-1], 0.0)  # zero at the target


@settings(max_examples=25, deadline=None)
@given(coeffs=st.lists(st.floats(-5, 5), min_size=3, max_size=3), n=st.integers(20, 200))
def test_derivative_of_quadratic_is_exact(coeffs: list[float], n: int) -> None:
    """Second-order central differences and a cubic Savitzky-Golay are exact on quadratics."""
    t = np.linspace(0.0, 2.0, n)
    c0, c1, c2 = coeffs
    x = c0 + c1 * t + c2 * t**2
    v = c1 + 2 * c2 * t
    for method in ("central", "savgol"):
        out = preprocess(_one(t, x), PreprocessConfig(differentiate=method)).demos
        assert out.xdot is not None
        np.testing.assert_allclose(out.xdot[:-1, 0], v[:-1], atol=1e-8 * (1 + np.abs(coeffs).max()))


def test_central_on_nonuniform_time() -> None:
    t = np.sort(np.random.default_rng(1).uniform(0, 1, 200))
    t = np.unique(t)
    out = preprocess(_one(t, t**2), PreprocessConfig(differentiate="central")).demos
    assert out.xdot is not None
    np.testing.assert_allclose(out.xdot[:-1, 0], 2 * t[:-1], atol=1e-8)


def test_savgol_refuses_nonuniform_time() -> None:
    t = np.array([0.0, 0.1, 0.3, 0.35, 0.5, 0.9, 1.0, 1.2, 1.3, 1.5])
    with pytest.raises(InputError, match="needs uniformly sampled time"):
        preprocess(_one(t, t), PreprocessConfig(differentiate="savgol"))


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(3, 300),
    samples=st.integers(2, 400),
    seed=st.integers(0, 2**16),
)
def test_resampling_preserves_end_points(n: int, samples: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.001, 0.1, n))
    x = rng.normal(size=(n, 3))
    out = preprocess(_one(t, x), PreprocessConfig(samples=samples)).demos
    assert out.n_samples == samples
    np.testing.assert_allclose(out.x[0], x[0], atol=1e-12)
    np.testing.assert_allclose(out.x[-1], x[-1], atol=1e-12)
    assert out.t[0] == 0.0
    assert out.t[-1] == pytest.approx(t[-1] - t[0], abs=1e-12)


def test_resample_to_dt() -> None:
    t = np.linspace(0, 1.0, 37)
    out = preprocess(_one(t, t), PreprocessConfig(dt=0.01)).demos
    assert out.n_samples == 101
    np.testing.assert_allclose(np.diff(out.t), 0.01, atol=1e-12)


@pytest.mark.parametrize("kind", ["random", "smooth", "nearly-constant", "repeated"])
def test_slerp_matches_scipy_signs_included(kind: str) -> None:
    """Our numpy slerp against scipy.spatial.transform.Slerp: the same quaternions (not only
    the same rotations) within rounding, with sign flips and unnormalised input, at the
    samples' own times (the end of the interval before each) and between them."""
    from scipy.spatial.transform import Rotation, Slerp

    rng = np.random.default_rng(7)
    for _ in range(40):
        m = int(rng.integers(2, 25))
        t = np.cumsum(rng.uniform(0.01, 1.0, m))
        if kind == "random":
            q = rng.normal(size=(m, 4))
        else:
            scale = 1e-10 if kind == "nearly-constant" else 0.05
            rv = np.cumsum(rng.normal(scale=scale, size=(m, 3)), axis=0)
            q = Rotation.from_rotvec(rv).as_quat() * rng.choice([-1.0, 1.0], size=(m, 1))
            q *= rng.uniform(0.5, 2.0, size=(m, 1))
            if kind == "repeated":  # the same orientation twice: no rotation to interpolate
                q[1::2] = q[0::2][: len(q[1::2])]
        t_new = np.concatenate([np.linspace(t[0], t[-1], 61), t])
        want = Slerp(t, Rotation.from_quat(q))(t_new).as_quat()
        np.testing.assert_allclose(slerp(t, q, t_new), want, rtol=0, atol=4e-15)


def test_resample_interpolates_orientation_on_the_shortest_arc() -> None:
    t = np.array([0.0, 1.0])
    half = np.sqrt(0.5)
    q = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -half, -half]])  # 90 deg about z, as -q
    out = preprocess(
        DemoSet.from_demos([t], [np.zeros((2, 3))], quats=[q]), PreprocessConfig(samples=3)
    ).demos
    mid = out.quat[1]
    np.testing.assert_allclose(np.abs(mid), [0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)],
                               atol=1e-15)  # fmt: skip
    assert mid[2] * mid[3] > 0  # +45 deg about z, not the long way round


def test_a_zero_quaternion_is_an_input_error_not_nan() -> None:
    t = np.linspace(0.0, 1.0, 5)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))
    q[3] = 0.0
    demos = DemoSet.from_demos([t], [np.zeros((5, 3))], quats=[q], names=["rec7"])
    with pytest.raises(
        InputError,
        match=r"demonstration 0 \(rec7\): the orientation of "
        r"sample 3 is \[0.0, 0.0, 0.0, 0.0\] \(x y z w\), not a rotation",
    ):
        preprocess(demos, PreprocessConfig(samples=9))
    with pytest.raises(ValueError, match="zero-length"):
        slerp(t, q, t)
    with pytest.raises(ValueError, match="within the sample times"):
        slerp(t, np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)), np.array([1.5]))


def test_smoothing_reduces_noise() -> None:
    t = np.linspace(0, 2, 401)
    clean = np.sin(t)
    noisy = clean + np.random.default_rng(0).normal(0, 0.01, t.size)
    out = preprocess(_one(t, noisy), PreprocessConfig(smooth_window=21)).demos
    assert np.std(out.x[:, 0] - clean) < 0.5 * np.std(noisy - clean)


def test_trim_removes_rest_phases() -> None:
    t = np.linspace(0, 3, 301)
    x = np.clip(t - 1.0, 0.0, 1.0)  # rests 1 s, moves 1 s at 1 unit/s, rests 1 s
    res = preprocess(_one(t, x), PreprocessConfig(trim_speed=0.1))
    d = res.demos
    assert d.x[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert d.x[-1, 0] == pytest.approx(1.0, abs=1e-12)
    # the speed is a 0.2 s windowed slope: the kinks blur by up to 0.1 s, plus one sample
    assert 1.0 < d.t[-1] <= 1.2 + 0.021
    ((lead, trail),) = res.summary["samples_trimmed"]
    assert lead + trail == res.summary["samples_trimmed_total"] == 301 - d.n_samples
    assert lead == pytest.approx(trail, abs=1)
    with pytest.raises(InputError, match="never moves faster"):
        preprocess(_one(t, x), PreprocessConfig(trim_speed=10.0))


def test_dedup_counts_and_errors() -> None:
    t = np.array([0.0, 0.1, 0.1, 0.2, 0.3, 0.3, 0.4])
    x = np.arange(7.0)
    res = preprocess(_one(t, x), PreprocessConfig())
    assert res.summary["duplicates_dropped"] == 2
    np.testing.assert_array_equal(res.demos.x[:, 0], [0, 1, 3, 4, 6])
    with pytest.raises(InputError, match="time repeats at sample 2"):
        preprocess(_one(t, x), PreprocessConfig(dedup=False))
    t2 = np.array([0.0, 0.1, 0.05, 0.2])
    with pytest.raises(InputError, match=r"demonstration 0 .*time goes backwards at sample 2"):
        preprocess(_one(t2, t2), PreprocessConfig())


def test_end_spread_warning() -> None:
    t = np.linspace(0, 1, 10)
    d = DemoSet.from_demos([t, t], [np.column_stack([t, t]), np.column_stack([t, t + 0.2])])
    res = preprocess(d, PreprocessConfig(max_end_spread=0.05))
    assert len(res.warnings) == 1 and "end points spread 0.1" in res.warnings[0]
    assert preprocess(d, PreprocessConfig(max_end_spread=0.2)).warnings == ()


def test_config_errors() -> None:
    with pytest.raises(ConfigError, match="either dt or samples"):
        PreprocessConfig(dt=0.01, samples=10)
    with pytest.raises(ConfigError, match="odd number"):
        PreprocessConfig(smooth_window=4)
    with pytest.raises(ConfigError, match="differentiate must be one of"):
        PreprocessConfig(differentiate="spline")


def test_lasa_unchanged_without_steps(tmp_path: Path, run_vil: Callable) -> None:
    pytest.importorskip("scipy.io")
    r = run_vil("ingest", "lasa:Sshape", "-o", tmp_path / "demos.yaml")
    assert r.code == 0, r.err
    r = run_vil("preprocess", tmp_path / "demos.yaml", "-o", tmp_path / "train.yaml")
    assert r.code == 0, r.err
    raw, out = read_demoset(tmp_path / "demos.yaml"), read_demoset(tmp_path / "train.yaml")
    assert raw.n_demos == out.n_demos == 7
    np.testing.assert_array_equal(raw.x, out.x)
    np.testing.assert_array_equal(raw.t, out.t)
    assert raw.xdot is not None and out.xdot is not None
    np.testing.assert_array_equal(raw.xdot, out.xdot)


def test_cli_options_and_config(tmp_path: Path, run_vil: Callable) -> None:
    t = np.linspace(0, 1, 50)
    write_demoset(tmp_path / "d.yaml", _one(t, np.column_stack([t, t])), params={})
    cfg = tmp_path / "pipe.yaml"
    cfg.write_text("schema: vil.pipeline\nversion: 1\npreprocess:\n  samples: 20\n")
    r = run_vil("preprocess", tmp_path / "d.yaml", "-c", cfg, "-o", tmp_path / "a.yaml")
    assert r.code == 0, r.err
    assert read_demoset(tmp_path / "a.yaml").n_samples == 20
    r = run_vil(
        "preprocess", tmp_path / "d.yaml", "-c", cfg, "--samples", "30", "-o", tmp_path / "b.yaml"
    )
    assert r.code == 0 and read_demoset(tmp_path / "b.yaml").n_samples == 30
    cfg.write_text("schema: vil.pipeline\nversion: 1\npreprocess:\n  sample: 20\n")
    r = run_vil("preprocess", tmp_path / "d.yaml", "-c", cfg, "-o", tmp_path / "c.yaml")
    assert r.code != 0 and r.err.startswith(f"error: {cfg}: preprocess: Additional properties")
