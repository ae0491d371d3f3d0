"""Geometry of the run's visual markers, shared by the run log and the video renderer.

Pure numpy: the ellipsoid of a symmetric matrix (its eigenvalues along its eigenvectors,
the eigenvector matrix made a proper rotation), the rotation that points an arrow, the
viridis colour of a value in [0, 1], and the eigenvalue range of a run's stiffness (the
colour scale).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: The viridis colour map at 0, 1/4, 1/2, 3/4, 1 (RGB).
_VIRIDIS = np.array(
    [
        [0.267, 0.005, 0.329],
        [0.230, 0.322, 0.546],
        [0.128, 0.567, 0.551],
        [0.369, 0.789, 0.383],
        [0.993, 0.906, 0.144],
    ]
)


def ellipsoid_frame(mat: Any) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (3,) ascending and a rotation (3, 3) whose columns are the eigenvectors.

    ``mat`` (3, 3) is symmetrised first; the last column is flipped if needed so that the
    rotation is proper (det = +1), and each column's sign is fixed (largest component
    positive) so the same matrix always gives the same frame. Then
    ``rotation @ diag(eigenvalues) @ rotation.T`` is the symmetric part of ``mat``.
    """
    m = np.asarray(mat, dtype=float)
    s, v = np.linalg.eigh(0.5 * (m + m.T))
    for j in range(3):
        if v[int(np.argmax(np.abs(v[:, j]))), j] < 0:
            v[:, j] = -v[:, j]
    if np.linalg.det(v) < 0:
        v[:, 2] = -v[:, 2]
    return s, v


def ellipsoid_frames(mats: Any) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ellipsoid_frame` of each matrix of ``mats`` (m, 3, 3), in one pass: the
    eigenvalues (m, 3) and the rotations (m, 3, 3), the same numbers (the same LAPACK
    routine per matrix, the same sign rules)."""
    m = np.asarray(mats, dtype=float).reshape(-1, 3, 3)
    s, v = np.linalg.eigh(0.5 * (m + np.swapaxes(m, 1, 2)))
    rows = np.arange(len(v))
    for j in range(3):
        col = v[:, :, j]
        flip = col[rows, np.argmax(np.abs(col), axis=1)] < 0
        col[flip] = -col[flip]
    if len(v):
        v[np.linalg.det(v) < 0, :, 2] *= -1.0
    return s, v


def matrices_to_quats_xyzw(r: Any) -> np.ndarray:
    """:func:`matrix_to_quat_xyzw` of each rotation of ``r`` (m, 3, 3): (m, 4), x y z w."""
    m = np.asarray(r, dtype=float).reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.diagonal(m, axis1=1, axis2=2)
    branch = np.argmax(np.column_stack([tr, diag]), axis=1)
    q = np.zeros((len(m), 4))
    rows = branch == 0
    if rows.any():
        mk = m[rows]
        w = 0.5 * np.sqrt(np.maximum(1.0 + tr[rows], 0.0))
        f = 0.25 / w
        q[rows, 0] = (mk[:, 2, 1] - mk[:, 1, 2]) * f
        q[rows, 1] = (mk[:, 0, 2] - mk[:, 2, 0]) * f
        q[rows, 2] = (mk[:, 1, 0] - mk[:, 0, 1]) * f
        q[rows, 3] = w
    for i in range(3):
        rows = branch == i + 1
        if not rows.any():
            continue
        j, h = (i + 1) % 3, (i + 2) % 3
        mk = m[rows]
        a = 0.5 * np.sqrt(np.maximum(1.0 + mk[:, i, i] - mk[:, j, j] - mk[:, h, h], 0.0))
        f = 0.25 / a
        q[rows, i] = a
        q[rows, j] = (mk[:, j, i] + mk[:, i, j]) * f
        q[rows, h] = (mk[:, h, i] + mk[:, i, h]) * f
        q[rows, 3] = (mk[:, h, j] - mk[:, j, h]) * f
    q /= _norm4(q)[:, None]
    q[q[:, 3] < 0] *= -1.0
    return q


def _norm4(q: np.ndarray) -> np.ndarray:
    """|q| of quaternions (..., 4), summed in a fixed order (the same bits on any machine,
    one quaternion or many)."""
    sq = q * q
    return np.sqrt(((sq[..., 0] + sq[..., 1]) + sq[..., 2]) + sq[..., 3])


def matrix_to_quat_xyzw(r: Any) -> np.ndarray:
    """Unit quaternion x y z w (w >= 0) of a rotation matrix (3, 3) (Shepperd's method)."""
    m = np.asarray(r, dtype=float)
    tr = float(np.trace(m))
    cands = [tr, float(m[0, 0]), float(m[1, 1]), float(m[2, 2])]
    k = int(np.argmax(cands))
    if k == 0:
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        f = 0.25 / w
        q = np.array([(m[2, 1] - m[1, 2]) * f, (m[0, 2] - m[2, 0]) * f, (m[1, 0] - m[0, 1]) * f, w])
    else:
        i = k - 1
        j, h = (i + 1) % 3, (i + 2) % 3
        a = 0.5 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[h, h], 0.0))
        f = 0.25 / a
        q = np.zeros(4)
        q[i] = a
        q[j] = (m[j, i] + m[i, j]) * f
        q[h] = (m[h, i] + m[i, h]) * f
        q[3] = (m[h, j] - m[j, h]) * f
    q /= _norm4(q)
    return -q if q[3] < 0 else q


def x_axis_to(direction: Any) -> np.ndarray:
    """Quaternion x y z w of the shortest rotation taking +x to ``direction`` (3,)."""
    u = np.asarray(direction, dtype=float)
    u = u / np.linalg.norm(u)
    w = 1.0 + float(u[0])
    if w < 1e-12:  # opposite to +x: half a turn about z
        return np.array([0.0, 0.0, 1.0, 0.0])
    q = np.array([0.0, 0.0 - float(u[2]), float(u[1]) + 0.0, w])  # (x cross u, 1 + x . u)
    return q / np.linalg.norm(q)


def viridis(u: float) -> tuple[float, float, float]:
    """RGB of the viridis map at ``u`` in [0, 1] (clipped; grey for NaN), linear between
    5 anchors."""
    if not math.isfinite(u):
        return (0.5, 0.5, 0.5)
    s = min(max(u, 0.0), 1.0) * (len(_VIRIDIS) - 1)
    k = min(int(s), len(_VIRIDIS) - 2)
    c = _VIRIDIS[k] + (s - k) * (_VIRIDIS[k + 1] - _VIRIDIS[k])
    return (float(c[0]), float(c[1]), float(c[2]))


def unit_interval(value: float, lo: float, hi: float) -> float:
    """``value`` mapped to [0, 1] over [lo, hi] (0.5 when the range is empty)."""
    if not hi > lo:
        return 0.5
    return min(max((value - lo) / (hi - lo), 0.0), 1.0)


def eigenvalue_range(k: np.ndarray) -> tuple[float, float]:
    """(smallest, largest) eigenvalue of the finite matrices of ``k`` (m, 3, 3); (0, 1) if none.

    The colour scale of the stiffness ellipsoid (the run log and the video use the same).
    """
    k = np.asarray(k, dtype=float).reshape(-1, 3, 3)
    k = k[np.all(np.isfinite(k), axis=(1, 2))]
    if len(k) == 0:
        return (0.0, 1.0)
    eig = np.linalg.eigvalsh(0.5 * (k + np.swapaxes(k, 1, 2)))
    return (float(eig[:, 0].min()), float(eig[:, -1].max()))
