"""Quaternion products for arrays of unit quaternions, numpy only (no scipy.spatial).

Quaternions here are w x y z (MuJoCo's order); callers holding x y z w (ROS, Foxglove,
the demonstrations) reorder their columns.
"""

from __future__ import annotations

import numpy as np


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton products a b of quaternions (..., 4), w x y z, term by term as
    MuJoCo's ``mju_mulQuat`` (so that the bits agree with MuJoCo's)."""
    a0, a1, a2, a3 = (a[..., i] for i in range(4))
    b0, b1, b2, b3 = (b[..., i] for i in range(4))
    return np.stack(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ],
        axis=-1,
    )
