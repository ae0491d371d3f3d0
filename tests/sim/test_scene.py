"""The markers' geometry: ellipsoid frames, quaternions, arrow rotations, colours."""

from __future__ import annotations

import numpy as np
import pytest

from vilcli.sim.scene import (
    eigenvalue_range,
    ellipsoid_frame,
    matrix_to_quat_xyzw,
    unit_interval,
    viridis,
    x_axis_to,
)


def quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_matrix_to_quaternion_round_trip() -> None:
    rng = np.random.default_rng(0)
    for q in [*rng.normal(size=(500, 4)), [0, 0, 0, 1.0], [1.0, 0, 0, 0], [0, 1.0, 0, 0]]:
        q = np.asarray(q, dtype=float) / np.linalg.norm(q)
        got = matrix_to_quat_xyzw(quat_matrix(q))
        assert got[3] >= 0 and np.linalg.norm(got) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(quat_matrix(got), quat_matrix(q), atol=1e-12)


def test_ellipsoid_frame_is_a_proper_rotation_of_the_eigenvectors() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        a = rng.normal(size=(3, 3))
        k = a @ a.T + 0.1 * np.eye(3)
        s, r = ellipsoid_frame(k + 1e-3 * rng.normal(size=(3, 3)))  # not symmetric: symmetrised
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.all(np.diff(s) >= 0)
        s2, r2 = ellipsoid_frame(k)
        np.testing.assert_allclose(r2 @ np.diag(s2) @ r2.T, k, atol=1e-10 * np.abs(k).max())
        assert np.array_equal(ellipsoid_frame(k)[1], r2)  # the same matrix, the same frame


def test_x_axis_to_points_the_arrow() -> None:
    rng = np.random.default_rng(2)
    for d in [*rng.normal(size=(200, 3)), [-1.0, 0, 0], [1.0, 0, 0], [0, 0, -2.0]]:
        d = np.asarray(d, dtype=float)
        q = x_axis_to(d)
        np.testing.assert_allclose(quat_matrix(q)[:, 0], d / np.linalg.norm(d), atol=1e-12)


def test_colour_scale() -> None:
    assert viridis(0.0) == pytest.approx((0.267, 0.005, 0.329))
    assert viridis(1.0) == pytest.approx((0.993, 0.906, 0.144))
    assert viridis(2.0) == viridis(1.0) and viridis(-1.0) == viridis(0.0)
    assert viridis(float("nan")) == (0.5, 0.5, 0.5)
    assert unit_interval(175.0, 50.0, 300.0) == 0.5
    assert unit_interval(7.0, 3.0, 3.0) == 0.5
    k = np.stack([np.diag([50.0, 100.0, 300.0]), np.diag([80.0, 90.0, 310.0])])
    assert eigenvalue_range(k) == (50.0, 310.0)
    k[0, 0, 0] = np.nan
    assert eigenvalue_range(k) == (80.0, 310.0)
    assert eigenvalue_range(k[:0]) == (0.0, 1.0)


def test_batched_frames_and_quaternions_are_the_single_ones_bit_for_bit() -> None:
    from vilcli.sim.scene import ellipsoid_frames, matrices_to_quats_xyzw

    rng = np.random.default_rng(3)
    rot = np.linalg.qr(rng.normal(size=(400, 3, 3)))[0]
    rot *= np.sign(np.linalg.det(rot))[:, None, None]  # proper rotations, all four branches
    mats = (rot * rng.uniform(50.0, 300.0, size=(400, 1, 3))) @ np.swapaxes(rot, 1, 2)
    mats[:5] = np.diag([80.0, 80.0, 200.0])  # repeated eigenvalues
    s, v = ellipsoid_frames(mats)
    quats = matrices_to_quats_xyzw(rot)
    for i in range(len(mats)):
        s1, v1 = ellipsoid_frame(mats[i])
        np.testing.assert_array_equal(s[i], s1)
        np.testing.assert_array_equal(v[i], v1)
        np.testing.assert_array_equal(quats[i], matrix_to_quat_xyzw(rot[i]))
