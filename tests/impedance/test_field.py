"""Variable stiffness (eq. 7-11, damping rule): values, invariants, fast path, errors."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

from tests.support.data import MID, PAPER, random_field, random_spd
from vilcli.bench.stiffness import bench_stiffness, synthetic_field
from vilcli.errors import ConfigError, InputError
from vilcli.impedance.field import StiffnessField
from vilcli.impedance.mapping import (
    BRANCH_TOL,
    StiffnessParams,
    jump_warning,
    jumps,
    rescale_sigma,
    stiffness_of_sigma,
    tanh_branch,
)

FIG3D = StiffnessParams(s_min=0.0, s_max=1.0, k0=1.0, center="midpoint")


# =========================================================================== eq. 10-11
@pytest.mark.parametrize(
    ("params", "sigma", "expected"),
    [
        # saturated branches
        (PAPER, 0.5, 300.0),
        (PAPER, 4.5, 50.0),
        (MID, -3.0, 300.0),
        (MID, 40.0, 50.0),
        # middle branch: p1 = 125, p2 = (2 * 300 / 300) (sigma - c) = 2 (sigma - c)
        (PAPER, 1.5, 175.0),  # tanh(0) = 0
        (PAPER, 1.0, 50.0 + 125.0 * (1.0 + 0.7615941559557649)),  # tanh(-1)
        (PAPER, 4.0, 50.0 + 125.0 * (1.0 - 0.9999092042625951)),  # tanh(5)
        (MID, 2.5, 175.0),
        (MID, 2.0, 270.19926949447064),
        (MID, 3.0, 79.80073050552937),
        (MID, 1.0, 50.0 + 125.0 * (1.0 + 0.9950547536867305)),  # tanh(-3)
        # Fig. 3d scale: [0, 1], p2 = 2 k0 (sigma - c) with k0 = 1
        (FIG3D, 2.5, 0.5),
        (FIG3D, 1.0, 0.5 * (1.0 + math.tanh(3.0))),
        (FIG3D, 3.5, 0.5 * (1.0 - math.tanh(2.0))),
        (FIG3D, 0.0, 1.0),
        (FIG3D, 9.0, 0.0),
    ],
)
def test_eq10_values_by_hand(params: StiffnessParams, sigma: float, expected: float) -> None:
    assert float(stiffness_of_sigma(sigma, params)) == pytest.approx(expected, rel=1e-13, abs=1e-15)


def test_eq10_vectorised_shape_and_centres() -> None:
    sig = np.linspace(0.0, 5.0, 24).reshape(2, 3, 4)
    assert stiffness_of_sigma(sig, PAPER).shape == (2, 3, 4)
    assert PAPER.c == 1.5 and MID.c == 2.5
    # the middle branch is used on the closed interval (ends inclusive)
    assert float(stiffness_of_sigma(1.0, PAPER)) == pytest.approx(float(tanh_branch(1.0, PAPER)))
    assert float(stiffness_of_sigma(4.0, PAPER)) == pytest.approx(float(tanh_branch(4.0, PAPER)))
    tiny = 10 * BRANCH_TOL * 3.0
    assert float(stiffness_of_sigma(1.0 - tiny, PAPER)) == 300.0
    assert float(stiffness_of_sigma(4.0 + tiny, PAPER)) == 50.0


params_st = st.builds(
    StiffnessParams,
    s_min=st.floats(0.0, 200.0),
    s_max=st.floats(201.0, 2000.0),
    sigma_min=st.floats(-2.0, 2.0),
    sigma_max=st.floats(2.5, 10.0),
    k0=st.floats(1e-3, 5e3),
    center=st.sampled_from(["paper", "midpoint"]),
)


@settings(max_examples=150, deadline=None)
@given(params=params_st, sig=st.lists(st.floats(-20.0, 30.0), min_size=2, max_size=50))
def test_eq10_non_increasing_and_bounded(params: StiffnessParams, sig: list[float]) -> None:
    x = np.sort(np.asarray(sig))
    s = stiffness_of_sigma(x, params)
    assert np.all(np.diff(s) <= 1e-12 * params.s_max)
    assert np.all((s >= params.s_min) & (s <= params.s_max))


def test_fig3d_scale_with_zero_s_min_works() -> None:
    s = stiffness_of_sigma(np.linspace(0.0, 5.0, 101), FIG3D)
    assert np.all(np.isfinite(s)) and s.min() == 0.0 and s.max() == 1.0


def test_normalised_params_give_the_affine_normalisation() -> None:
    sig = np.linspace(0.0, 5.0, 201)
    for p in (PAPER, MID):
        unit = stiffness_of_sigma(sig, p.normalised())
        affine = (stiffness_of_sigma(sig, p) - p.s_min) / (p.s_max - p.s_min)
        np.testing.assert_allclose(unit, affine, rtol=0, atol=1e-14)


def test_jumps_by_hand_and_warning() -> None:
    lo, hi = jumps(PAPER)
    assert lo == pytest.approx(125.0 * (1.0 - math.tanh(1.0)), rel=1e-13)  # 29.80 N/m
    assert hi == pytest.approx(125.0 * (1.0 - math.tanh(5.0)), rel=1e-13)  # 0.011 N/m
    # jumps equal |middle branch - saturated value| at each end
    assert lo == pytest.approx(300.0 - float(tanh_branch(1.0, PAPER)), rel=1e-12)
    assert hi == pytest.approx(float(tanh_branch(4.0, PAPER)) - 50.0, rel=1e-9)
    mid_lo, mid_hi = jumps(MID)
    assert mid_lo == pytest.approx(mid_hi, rel=1e-12)
    assert mid_lo == pytest.approx(125.0 * (1.0 - math.tanh(3.0)), rel=1e-13)  # 0.618 N/m
    msg = jump_warning(PAPER)
    assert msg is not None and "29.8 N/m at sigma_min" in msg and "\n" not in msg
    assert "sigma_max" not in msg  # 0.011 N/m is below 1 % of 250 N/m
    assert jump_warning(MID) is None
    # threshold is 1 % of (s_max - s_min): k0 = 229 is just above it, 231 just below
    assert jump_warning(replace(MID, k0=229.0)) is not None
    assert jump_warning(replace(MID, k0=231.0)) is None


# =========================================================================== rescaling
def test_rescaling_maps_the_raw_range_onto_the_sigma_interval() -> None:
    p = StiffnessParams(raw_lo=0.02, raw_hi=0.17)
    out = rescale_sigma([0.02, 0.17, 0.095, 0.0, 0.32], p)
    np.testing.assert_allclose(out, [1.0, 4.0, 2.5, 1.0 - 0.4, 7.0], rtol=0, atol=1e-12)
    s = stiffness_of_sigma(out, p)
    assert s[3] == p.s_max and s[4] == p.s_min  # extrapolated values saturate


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"s_min": 300.0, "s_max": 300.0}, "s_min"),
        ({"s_min": 400.0}, "s_min"),
        ({"s_min": -1.0}, ">= 0"),
        ({"s_min": -5.0, "s_max": -1.0}, ">= 0"),
        ({"s_max": 0.0, "s_min": 0.0}, "s_min"),
        ({"sigma_min": 4.0}, "sigma_min"),
        ({"sigma_min": 5.0}, "sigma_min"),
        ({"k0": 0.0}, "k0"),
        ({"k0": -3.0}, "k0"),
        ({"raw_lo": 0.3, "raw_hi": 0.3}, "degenerate"),
        ({"raw_lo": 0.5, "raw_hi": 0.1}, "degenerate"),
        ({"raw_lo": -0.1}, "raw_lo"),
        ({"k0": float("nan")}, "finite"),
        ({"s_max": float("inf")}, "finite"),
        ({"raw_hi": float("nan")}, "finite"),
        ({"sigma_max": "4"}, "number"),
        ({"center": "middle"}, "center"),
    ],
)
def test_config_errors(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        StiffnessParams(**kwargs)  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


def test_params_accept_ints_and_store_floats() -> None:
    p = StiffnessParams(s_min=50, s_max=300, k0=300, raw_lo=0, raw_hi=2)
    assert isinstance(p.s_min, float) and isinstance(p.raw_lo, float)
    assert p == StiffnessParams(raw_lo=0.0, raw_hi=2.0)


def two_d_constraints() -> StiffnessField:
    """Hand-built 2-D task: small covariances at start and end, a large one in between."""
    att = np.array([30.0, 0.0])
    mu = np.array([[-22.0, 0.0], [0.0, 1.0], [22.0, 0.0]]) - att
    cov = np.array([np.diag([16.0, 0.5]), np.diag([60.0, 45.0]), np.diag([16.0, 0.6])])
    field = StiffnessField(np.array([0.3, 0.4, 0.3]), mu, cov, att, MID)
    return field.with_raw_range(np.column_stack([np.linspace(-30, 30, 61), np.zeros(61)]))


# =========================================================================== Sigma_x
def test_sigma_x_against_an_independent_loop() -> None:
    rng = np.random.default_rng(7)
    for d, k in ((2, 3), (3, 4), (3, 1)):
        field = random_field(int(rng.integers(1 << 30)), d, k, MID)
        pts = (
            field.attractor
            + field.mu_x[0]
            + rng.normal(0.0, 2.0 * np.sqrt(field.cov_x[0, 0, 0]), (40, d))
        )
        got = field.sigma_x(pts)
        for p, x in enumerate(pts):
            dens = [
                field.priors[j]
                * multivariate_normal(field.mu_x[j] + field.attractor, field.cov_x[j]).pdf(x)
                for j in range(k)
            ]
            h = np.array(dens) / np.sum(dens)
            want = sum(h[j] ** 2 * field.cov_x[j] for j in range(k))
            np.testing.assert_allclose(got[p], want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
            np.testing.assert_allclose(field.responsibilities(x)[0], h, rtol=1e-9, atol=1e-14)


def test_far_away_responsibilities_stay_finite() -> None:
    field = random_field(3, 3, 4, MID)
    scale = float(np.sqrt(np.abs(field.cov_x).max()))
    far = field.attractor + 1e3 * scale * np.array(
        [[1.0, 0.0, 0.0], [0.0, -1.0, 0.5], [3.0, 2.0, -1.0]]
    )
    h = field.responsibilities(far)
    assert np.all(np.isfinite(h))
    np.testing.assert_allclose(h.sum(axis=1), 1.0, rtol=1e-12)
    sig = field.sigma_x(far)
    for p in range(len(far)):  # far away Sigma_x is the dominant component's covariance
        np.testing.assert_allclose(sig[p], field.cov_x[np.argmax(h[p])], rtol=1e-6)


# =========================================================================== K and D
def check_k_d(field: StiffnessField, pts: np.ndarray) -> None:
    p = field.params
    ev = field.evaluate(pts)
    tol = 1e-9 * p.s_max
    d_tol = 1e-9 * 2.0 * math.sqrt(p.s_max)
    assert np.array_equal(ev.K, ev.K.transpose(0, 2, 1))
    assert np.array_equal(ev.D, ev.D.transpose(0, 2, 1))
    k_eig = np.linalg.eigvalsh(ev.K)
    d_eig = np.linalg.eigvalsh(ev.D)
    assert np.all(k_eig >= p.s_min - tol) and np.all(k_eig <= p.s_max + tol)
    assert np.all(d_eig >= 2 * math.sqrt(p.s_min) - d_tol)
    assert np.all(d_eig <= 2 * math.sqrt(p.s_max) + d_tol)
    assert np.all(np.diff(ev.eigvals, axis=1) >= 0)
    np.testing.assert_allclose(ev.sigma, np.sqrt(ev.eigvals), rtol=1e-15)
    # D has K's eigenvectors with d_i = 2 sqrt(s_i): in K's eigenbasis D is diagonal
    kv, ke = np.linalg.eigh(ev.K)
    dk = ke.transpose(0, 2, 1) @ ev.D @ ke
    np.testing.assert_allclose(
        dk,
        np.eye(field.d) * (2 * np.sqrt(np.maximum(kv, 0)))[:, None, :],
        atol=1e-7 * math.sqrt(p.s_max),
    )
    np.testing.assert_allclose(ev.D @ ev.D, 4 * ev.K, rtol=0, atol=1e-9 * 4 * p.s_max)
    # at() agrees with evaluate() to 1e-9 relative (to s_max, resp. 2 sqrt(s_max))
    for i in range(len(pts)):
        k1, d1 = field.at(pts[i])
        assert k1.shape == d1.shape == (field.d, field.d)
        np.testing.assert_allclose(k1, ev.K[i], rtol=0, atol=tol)
        np.testing.assert_allclose(d1, ev.D[i], rtol=0, atol=d_tol)
        assert np.array_equal(k1, k1.T) and np.array_equal(d1, d1.T)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    d=st.sampled_from([2, 3]),
    k=st.integers(1, 4),
    center=st.sampled_from(["paper", "midpoint"]),
    s_min=st.sampled_from([0.0, 50.0]),
)
def test_k_and_d_spd_within_bounds_on_random_gmms(
    seed: int, d: int, k: int, center: str, s_min: float
) -> None:
    params = StiffnessParams(s_min=s_min, center=center)  # type: ignore[arg-type]
    field = random_field(seed, d, k, params)
    rng = np.random.default_rng(seed + 1)
    scale = float(np.sqrt(np.abs(field.cov_x).max()))
    near = field.attractor + field.mu_x[rng.integers(0, k, 20)] + rng.normal(0.0, scale, (20, d))
    far = field.attractor + 1e3 * scale * rng.normal(0.0, 1.0, (5, d))
    check_k_d(field, np.vstack([near, far]))


@pytest.mark.parametrize("d", [1, 4])
def test_other_dimensions_use_the_general_path(d: int) -> None:
    field = random_field(11, d, 3, MID)
    rng = np.random.default_rng(2)
    check_k_d(
        field, field.attractor + rng.normal(0.0, 1.0, (6, d)) * np.sqrt(field.cov_x[0].diagonal())
    )


def test_degenerate_covariances() -> None:
    """Isotropic and axis-symmetric Sigma (repeated eigenvalues) in both paths."""
    for cov in (np.eye(3) * 0.04, np.diag([0.01, 0.01, 0.09]), np.diag([0.01, 0.09, 0.09])):
        field = StiffnessField(
            np.ones(1),
            np.zeros((1, 3)),
            cov[None],
            np.zeros(3),
            StiffnessParams(raw_lo=0.05, raw_hi=0.4),
        )
        check_k_d(field, np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0]]))
    iso = StiffnessField(
        np.ones(1),
        np.zeros((1, 2)),
        (np.eye(2) * 0.04)[None],
        np.zeros(2),
        StiffnessParams(raw_lo=0.05, raw_hi=0.4),
    )
    k_mat, _ = iso.at(np.array([0.3, 0.1]))
    s = float(stiffness_of_sigma(rescale_sigma(0.2, iso.params), iso.params))
    np.testing.assert_allclose(k_mat, s * np.eye(2), rtol=1e-14)


def test_points_at_the_ends_of_the_raw_range_agree_in_both_paths() -> None:
    """With one component, every point sits exactly at raw_lo / raw_hi (a plateau)."""
    rng = np.random.default_rng(5)
    cov = random_spd(rng, 3, 0.1)
    for params in (PAPER, MID):
        field = StiffnessField(np.ones(1), np.zeros((1, 3)), cov[None], np.zeros(3), params)
        field = field.with_raw_range(rng.normal(0.0, 0.1, (5, 3)))
        check_k_d(field, rng.normal(0.0, 0.3, (30, 3)))


def test_stiffer_near_constrained_start_and_end_than_in_the_middle() -> None:
    field = two_d_constraints()
    start, middle, end = np.array([[-22.0, 0.0], [0.0, 1.0], [22.0, 0.0]])
    ev = field.evaluate(np.array([start, middle, end]))
    s = np.sort(ev.s, axis=1)
    assert np.all(s[0] > s[1]) and np.all(s[2] > s[1])
    assert np.trace(ev.K[0]) > 2.0 * np.trace(ev.K[1]) < np.trace(ev.K[2])
    # and the regression covariance is the other way round
    assert np.trace(ev.Sigma[1]) > 2.0 * max(np.trace(ev.Sigma[0]), np.trace(ev.Sigma[2]))
    # the stiff direction at the start is across the motion (x2), where the demos agree
    _, v = np.linalg.eigh(ev.K[0])
    assert abs(v[1, -1]) > 0.99


def test_evaluate_record_and_read_only_arrays() -> None:
    field = random_field(1, 3, 2, MID)
    ev = field.evaluate(field.attractor)  # a single (d,) point is accepted
    for name in ("Sigma", "eigvals", "eigvecs", "sigma", "sigma_rescaled", "s", "K", "D"):
        arr = getattr(ev, name)
        assert arr.shape[0] == 1 and not arr.flags.writeable
    np.testing.assert_allclose(ev.d_eig, 2 * np.sqrt(ev.s))
    e = ev.eigvecs[0]
    np.testing.assert_allclose(
        e @ np.diag(ev.eigvals[0]) @ e.T, ev.Sigma[0], atol=1e-12 * ev.eigvals.max()
    )
    np.testing.assert_allclose(ev.sigma_rescaled, rescale_sigma(ev.sigma, field.params))
    with pytest.raises(ValueError):
        field.priors[0] = 3.0


def test_pickle_round_trip() -> None:
    field = random_field(6, 3, 2, MID)
    back = pickle.loads(pickle.dumps(field))
    x = field.attractor + field.mu_x[0]
    np.testing.assert_array_equal(back.at(x)[0], field.at(x)[0])
    assert back.params == field.params


def test_raw_sigma_range_and_calibration() -> None:
    field = random_field(9, 3, 3, MID)
    rng = np.random.default_rng(0)
    demos = [field.attractor + m + rng.normal(0.0, 0.1, (30, 3)) for m in field.mu_x]
    lo, hi = field.raw_sigma_range(demos)
    sig = field.evaluate(np.vstack(demos)).sigma
    assert lo == pytest.approx(sig.min(), rel=1e-14) and hi == pytest.approx(sig.max(), rel=1e-14)
    cal = field.with_raw_range(np.vstack(demos))
    assert (cal.params.raw_lo, cal.params.raw_hi) == (lo, hi)
    r = cal.evaluate(np.vstack(demos)).sigma_rescaled
    assert r.min() == pytest.approx(1.0, abs=1e-12) and r.max() == pytest.approx(4.0, abs=1e-12)


def test_from_model_uses_the_four_attributes_and_ignores_zero_priors() -> None:
    ref = random_field(4, 2, 3, MID)
    model = SimpleNamespace(
        priors=ref.priors, mu_x=ref.mu_x, cov_x=ref.cov_x, attractor=ref.attractor, other=1
    )
    field = StiffnessField.from_model(model, ref.params)
    x = np.array([[0.3, -0.1], [2.0, 1.0]]) + ref.attractor
    np.testing.assert_array_equal(field.evaluate(x).K, ref.evaluate(x).K)
    with pytest.raises(TypeError, match="cov_x"):
        StiffnessField.from_model(SimpleNamespace(priors=1, mu_x=1, attractor=1))
    # a component with pi = 0 contributes nothing
    extra = StiffnessField(
        np.append(ref.priors, 0.0),
        np.vstack([ref.mu_x, [[0.0, 0.0]]]),
        np.concatenate([ref.cov_x, [np.eye(2) * 1e-6]]),
        ref.attractor,
        ref.params,
    )
    np.testing.assert_allclose(extra.evaluate(x).K, ref.evaluate(x).K, rtol=1e-14)
    np.testing.assert_allclose(extra.at(x[0])[0], ref.at(x[0])[0], rtol=1e-14)
    assert extra.responsibilities(x)[:, -1].tolist() == [0.0, 0.0]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"cov_x": np.array([[[1.0, 0.0], [0.0, -1.0]]])}, "positive definite"),
        ({"cov_x": np.array([[[1.0, 0.5], [0.0, 1.0]]])}, "symmetric"),
        ({"cov_x": np.ones((1, 3, 3))}, "shape"),
        ({"mu_x": np.zeros((2, 2))}, "shape"),
        ({"priors": np.array([-1.0])}, "priors"),
        ({"priors": np.array([np.nan])}, "non-finite"),
        ({"attractor": np.zeros((1, 2))}, "attractor"),
    ],
)
def test_invalid_model_arrays(change: dict[str, np.ndarray], match: str) -> None:
    arrays = {
        "priors": np.ones(1),
        "mu_x": np.zeros((1, 2)),
        "cov_x": np.eye(2)[None],
        "attractor": np.zeros(2),
    }
    arrays.update(change)
    with pytest.raises(InputError, match=match):
        StiffnessField(arrays["priors"], arrays["mu_x"], arrays["cov_x"], arrays["attractor"])


def test_invalid_points() -> None:
    field = random_field(2, 3, 2, MID)
    with pytest.raises(InputError, match=r"shape \(P, 3\)"):
        field.evaluate(np.zeros((4, 2)))
    with pytest.raises(InputError, match="non-finite"):
        field.sigma_x(np.array([[0.0, np.nan, 0.0]]))


def test_bench_runs_and_prints_the_targets_and_ratios() -> None:
    lines: list[str] = []
    res = bench_stiffness(points=3000, calls=2000, repeats=2, out=lines.append)
    names = (
        "at_d{}_us", "at_d{}_best_us", "evaluate_one_d{}_us", "kd_d{}_s", "kd_d{}_best_s",
        "kd_d{}_cpu_s", "evaluate_d{}_us_per_point", "agree_d{}",
    )  # fmt: skip
    assert set(res) == {name.format(d) for d in (2, 3) for name in names}
    assert len(lines) == 4 and all("ratio" in line and "target" in line for line in lines)
    assert all(("met" in line) != ("missed" in line) for line in lines)
    assert max(res["agree_d2"], res["agree_d3"]) <= 1e-12
    # generous bound (the target is < 2 us); catches an accidental slow path, not noise
    assert res["at_d3_us"] < 200.0
    assert synthetic_field(3, 4, 0).params.raw_lo < synthetic_field(3, 4, 0).params.raw_hi


@pytest.mark.parametrize("d", [2, 3])
def test_at_is_finite_where_an_isotropic_component_dominates(d: int) -> None:
    """Sigma_x(x) = s I + (off-diagonals of 1e-320 .. 1e-120): the one-point path used to
    divide by an underflowed p^3 (d = 3, ZeroDivisionError) or by a subnormal spread
    (d = 2, NaN); now the spread below one ulp is taken as isotropic, like ``evaluate``."""
    other = np.full((d, d), 0.2) + np.diag(np.linspace(0.5, 0.3, d))
    field = StiffnessField(
        priors=np.array([0.5, 0.5]),
        mu_x=np.vstack([np.zeros(d), np.r_[3.0, np.zeros(d - 1)]]),
        cov_x=np.array([np.eye(d), other]),
        attractor=np.zeros(d),
        params=replace(MID, raw_lo=0.5, raw_hi=2.0),
    )
    pts = np.zeros((400, d))
    pts[:, 0] = -np.linspace(5.0, 40.0, 400)  # h of the other component: 1e-30 .. 1e-300
    h = field.responsibilities(pts)[:, 1]
    assert h.max() > 1e-60 and np.any((h > 0) & (h < 1e-160))
    ev = field.evaluate(pts)
    for i, x in enumerate(pts):
        k, dm = field.at(x)
        assert np.all(np.isfinite(k)) and np.all(np.isfinite(dm)), x
        assert np.max(np.abs(k - ev.K[i])) <= 1e-12 * np.max(np.abs(ev.K[i]))
        assert np.max(np.abs(dm - ev.D[i])) <= 1e-12 * np.max(np.abs(ev.D[i]))


# =========================================================================== kd vs eigh
def _rotation(rng: np.random.Generator, d: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((d, d)))
    return q * np.sign(np.diag(r))


def _assert_kd_agrees(field: StiffnessField, pts: np.ndarray, rtol: float = 1e-12) -> None:
    """kd() and at() against evaluate() (numpy eigh): |dK| <= rtol s_max, |dD| <= rtol
    2 sqrt(s_max), and K, D exactly symmetric."""
    p = field.params
    ev = field.evaluate(pts)
    k_fast, d_fast = field.kd(pts)
    assert k_fast.shape == d_fast.shape == ev.K.shape
    assert np.array_equal(k_fast, k_fast.transpose(0, 2, 1))
    assert np.array_equal(d_fast, d_fast.transpose(0, 2, 1))
    np.testing.assert_allclose(k_fast, ev.K, rtol=0, atol=rtol * p.s_max)
    np.testing.assert_allclose(d_fast, ev.D, rtol=0, atol=rtol * 2.0 * math.sqrt(p.s_max))
    for i in range(0, len(pts), max(1, len(pts) // 7)):
        k1, d1 = field.at(pts[i])
        np.testing.assert_array_equal(k1, k_fast[i])
        np.testing.assert_array_equal(d1, d_fast[i])


@pytest.mark.parametrize("gap", [1e-6, 1e-10, 0.0])
@pytest.mark.parametrize("params", [PAPER, MID], ids=["paper", "midpoint"])
def test_kd_agrees_with_eigh_for_near_repeated_eigenvalues(
    gap: float, params: StiffnessParams
) -> None:
    """Sigma = R diag(lambda) R^T with relative eigenvalue gaps 1e-6, 1e-10 and 0.

    One component: h = 1 everywhere, so Sigma_x(x) is that Sigma exactly and only the
    eigen-decomposition and the map are compared. The raw range puts the sigmas on the
    steep middle branch of eq. 10.
    """
    rng = np.random.default_rng(int(1e3 * gap) + 7)
    base = 0.01  # sigma = 0.1 m: rescaled to 2.0 in [1, 4] (raw range 0.05 .. 0.2 m)
    prm = params.with_raw_range(0.05, 0.2)
    spectra = {
        3: [
            (base, base * (1 + gap), 2.2 * base),  # a near-repeated pair, below
            (0.5 * base, base, base * (1 + gap)),  # a near-repeated pair, above
            (base, base * (1 + gap), base * (1 + 2 * gap)),  # three nearly equal
        ],
        2: [(base, base * (1 + gap))],
    }
    for d, cases in spectra.items():
        for lam in cases:
            for _ in range(5):
                r = _rotation(rng, d)
                cov = (r * np.array(lam[:d])) @ r.T
                cov = 0.5 * (cov + cov.T)
                field = StiffnessField(np.ones(1), np.zeros((1, d)), cov[None], np.zeros(d), prm)
                _assert_kd_agrees(field, rng.normal(0.0, 0.3, (4, d)))


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("k", [1, 2, 4])
def test_kd_agrees_with_eigh_near_the_data(d: int, k: int) -> None:
    """Random fields at points within a few standard deviations of the components.

    (Far from every component the responsibilities themselves are ill-conditioned: an
    error of eps |L^-1 (x - mu)|^2 in a logit changes h by that much, in both paths.)
    """
    for seed in range(6):
        field = random_field(50 * d + 10 * k + seed, d, k, MID)
        rng = np.random.default_rng(seed)
        pick = rng.integers(0, k, 200)
        offsets = np.einsum("pij,pj->pi", np.linalg.cholesky(field.cov_x[pick]),
                            rng.normal(0.0, 2.0, (200, d)))  # fmt: skip
        _assert_kd_agrees(field, field.attractor + field.mu_x[pick] + offsets)


def test_kd_on_other_dimensions_uses_evaluate() -> None:
    field = random_field(3, 4, 2, MID)
    pts = field.attractor + np.random.default_rng(0).normal(0.0, 0.1, (5, 4))
    k_mat, d_mat = field.kd(pts)
    ev = field.evaluate(pts)
    np.testing.assert_array_equal(k_mat, ev.K)
    np.testing.assert_array_equal(d_mat, ev.D)


#: Spectra (relative to a base variance) with repeated and near-repeated eigenvalues.
_PATTERNS = {
    2: [(1.0, 1.0), (1.0, 1.0 + 1e-8), (1.0, 1.0 + 1e-12), (1.0, 3.0)],
    3: [
        (1.0, 1.0, 1.0),  # isotropic
        (1.0, 1.0, 2.5),  # two equal, below
        (0.4, 1.0, 1.0),  # two equal, above
        (1.0, 1.0 + 1e-8, 2.5),  # gaps of 1e-8 relative
        (0.4, 1.0, 1.0 + 1e-8),
        (1.0, 1.0 + 1e-8, 1.0 + 2e-8),
        (1.0, 1.0 + 1e-13, 1.0 + 3e-13),  # round-off level spread
        (0.3, 1.0, 3.0),  # well separated
    ],
}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    d=st.sampled_from([2, 3]),
    pattern=st.integers(0, 7),
    base=st.sampled_from([0.0009, 0.01, 0.09]),  # sigma 0.03, 0.1, 0.3 m: each branch
    seed=st.integers(0, 2**31 - 1),
    params=st.sampled_from([PAPER, MID]),
)
def test_kd_agrees_with_eigh_on_repeated_and_near_repeated_spectra(
    d: int, pattern: int, base: float, seed: int, params: StiffnessParams
) -> None:
    """One component with Sigma = R diag(lambda) R^T (any rotation R): isotropic, two equal
    eigenvalues, gaps of 1e-8 and 1e-13 relative; kd() and at() against numpy's eigh to
    1e-12 of s_max, for d = 2 and 3. (h = 1 everywhere: only the decomposition and the
    map of eq. 8-11 are compared.) The raw range 0.05 .. 0.2 m puts the (near-)repeated
    sigmas inside a branch of eq. 10: a pair 1e-8 apart that straddles one of its jumps
    makes K itself ill-conditioned (jump x eps / gap, in any eigen-decomposition)."""
    spectra = _PATTERNS[d]
    lam = base * np.array(spectra[pattern % len(spectra)])
    rng = np.random.default_rng(seed)
    r = _rotation(rng, d)
    cov = (r * lam) @ r.T
    cov = 0.5 * (cov + cov.T)
    prm = params.with_raw_range(0.05, 0.2)
    field = StiffnessField(np.ones(1), np.zeros((1, d)), cov[None], np.zeros(d), prm)
    _assert_kd_agrees(field, rng.normal(0.0, 0.3, (3, d)))


@pytest.mark.parametrize("d", [2, 3])
def test_kd_bytes_do_not_depend_on_the_threads(d: int) -> None:
    """kd() shares a large batch between threads; one thread over all the points (the
    compiled kernel called once) gives the same bytes."""
    from vilcli.fast.jit import kernels
    from vilcli.impedance.field import KD_MIN_BLOCK

    kern = kernels()
    if kern is None:
        pytest.skip("no compiled kernels")
    field = random_field(11 + d, d, 3, MID)
    rng = np.random.default_rng(d)
    pts = field.attractor + rng.normal(0.0, 0.5, (3 * KD_MIN_BLOCK + 5, d))
    k_many, d_many = field.kd(pts)
    k_one, d_one = np.empty_like(k_many), np.empty_like(d_many)
    kern.field_kd_block(pts, field.vector(), 0, len(pts), k_one, d_one)
    assert k_many.tobytes() == k_one.tobytes() and d_many.tobytes() == d_one.tobytes()
    k_again, d_again = field.kd(pts)
    assert k_again.tobytes() == k_many.tobytes() and d_again.tobytes() == d_many.tobytes()


@pytest.mark.parametrize("d", [2, 3])
def test_at_takes_any_form_of_one_point(d: int) -> None:
    """at() reads x as any 1-D float64 array (strided, read-only, a broadcast) or converts
    it (a list, big-endian doubles, a (1, d) row): the same K and D, bit for bit; fresh arrays
    each call; a wrong length is a ValueError, not a read past the end."""
    field = random_field(5, d, 3, MID)
    x = field.attractor + np.linspace(0.1, 0.3, d)
    k_ref, d_ref = field.at(x.copy())
    grid = np.zeros((d, 2))
    grid[:, 1] = x  # a column of a C array: stride 16 bytes
    frozen = x.copy()
    frozen.flags.writeable = False
    forms = [grid[:, 1], frozen, list(x), x.astype(">f8"),
             x[None, :], np.repeat(x, 3)[::3]]  # fmt: skip
    for form in forms:
        k1, d1 = field.at(form)
        np.testing.assert_array_equal(k1, k_ref)
        np.testing.assert_array_equal(d1, d_ref)
    same = np.full(d, 0.2)
    np.testing.assert_array_equal(field.at(np.broadcast_to(0.2, (d,)))[0], field.at(same)[0])
    k_a, _ = field.at(x)
    k_b, _ = field.at(x)
    assert k_a is not k_b and not np.shares_memory(k_a, k_b)
    with pytest.raises(ValueError):
        field.at(np.zeros(d + 1))
