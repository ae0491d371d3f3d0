"""Named layouts of the arrays the compiled kernels take (``vilcli.fast.kernels``).

Each layout is a ``NamedTuple`` of float64 arrays and plain numbers, which numba accepts as a
function argument and whose fields the kernels read by name (``p.mu[k, i]``). The builders
that fill them live with the records they come from (``vilcli.fast.ds.ds_params``,
``StiffnessField.packed``, ``CartesianImpedanceController.params``, ``vilcli.sim.runner``).
Arrays are C-contiguous and writeable (numba compiles one version per array type, and a
read-only array is another type).

Shapes: Ka active mixture components (prior > 0), d the position dimension (2 or 3 for the
stiffness field; any d for the DS), nv = 7 joints, ns = ``N_STATE`` = 22 state entries.

Crossing from Python into compiled code, a NamedTuple argument costs several microseconds
to type-check per call, a plain tuple of the same leaves much less; ``vilcli.fast.jit``
therefore passes the plain tuple (:func:`plain`) and the kernels' entry points rebuild the
named layout (``as_*`` in ``vilcli.fast.kernels``). Python callers never see the difference.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class DSParams(NamedTuple):
    """A learned DS f(x) = sum_k h_k(y) A_k y, y = x - x*, over its active components.

    Attributes:
        mu: (Ka, d) position means mu_k^x in the attractor frame [m].
        chol_inv: (Ka, d, d) inverse Cholesky factors L_k^-1 of Sigma_k^x (lower
            triangular, zeros above the diagonal) [1/m].
        log_weight: (Ka,) log pi_k - log det L_k - d/2 log 2 pi (the Gaussian's
            log-normaliser with its prior) [-].
        A: (Ka, d, d) the linear systems A_k = Sigma_k^{xdot x} (Sigma_k^x)^-1 [1/s].
        attractor: (d,) the target x* in the demonstrations' frame [m].
    """

    mu: np.ndarray
    chol_inv: np.ndarray
    log_weight: np.ndarray
    A: np.ndarray
    attractor: np.ndarray


class MapParams(NamedTuple):
    """The map raw sigma [m] -> stiffness eigenvalue s [N/m]: rescaling, then eq. 10-11.

    sigma = sigma_min + (sigma_raw - raw_lo) * slope (dimensionless), then s = s_max below
    ``stiff_below``, s_min above ``soft_above``, else
    clip(s_min + p1 (1 - tanh(gain (sigma - c))), s_min, s_max). See
    ``vilcli.impedance.mapping`` (``stiffness_of_sigma`` is the vectorised numpy form).

    Attributes:
        s_min, s_max: stiffness bounds [N/m].
        stiff_below: rescaled sigma where the middle branch starts (sigma_min less the
            branch tolerance) [-].
        soft_above: rescaled sigma where it ends (sigma_max plus the tolerance) [-].
        sigma_min: lower end of the rescaled interval [-].
        raw_lo: raw sigma mapped onto sigma_min [m].
        slope: d sigma / d sigma_raw [1/m].
        p1: (s_max - s_min) / 2 [N/m].
        gain: 2 k0 / s_max [-].
        c: centre of the tanh [-].
    """

    s_min: float
    s_max: float
    stiff_below: float
    soft_above: float
    sigma_min: float
    raw_lo: float
    slope: float
    p1: float
    gain: float
    c: float


class FieldParams(NamedTuple):
    """A stiffness field K(x), D(x) (paper eq. 7-11) over its active components.

    Attributes:
        mu: (Ka, d) position means in the demonstrations' frame [m].
        chol_inv: (Ka, d, d) inverse Cholesky factors L_k^-1 of Sigma_k (lower) [1/m].
        log_c: (Ka,) log pi_k - log det L_k (the 2 pi terms cancel in h_k) [-].
        cov: (Ka, d, d) the covariances Sigma_k [m^2].
        curve: the sigma -> s map.
    """

    mu: np.ndarray
    chol_inv: np.ndarray
    log_c: np.ndarray
    cov: np.ndarray
    curve: MapParams


#: The field vector: a :class:`FieldParams` as one flat float64 array, what the field's
#: kernels read (one array is the cheapest argument to pass from Python into compiled code,
#: and costs no reference counting per point). Built by :func:`field_vector`:
#:
#: - ``[FIELD_D]`` d (2.0 or 3.0), ``[FIELD_KA]`` Ka, ``[FIELD_CURVE : FIELD_CURVE + 10]``
#:   the :class:`MapParams` numbers in their order;
#: - from ``FIELD_HEAD`` on, one row per component, ``FIELD_ROW2`` (d = 2) or ``FIELD_ROW3``
#:   (d = 3) numbers: mu (d) [m], the lower triangle of L^-1 row by row (L00, L10, L11,
#:   L20, L21, L22) [1/m], log_c, the upper triangle of Sigma row by row (S00, S01, S02,
#:   S11, S12, S22) [m^2].
FIELD_D = 0
FIELD_KA = 1
FIELD_CURVE = 2
FIELD_HEAD = FIELD_CURVE + len(MapParams._fields)
FIELD_ROW2 = 2 + 3 + 1 + 3
FIELD_ROW3 = 3 + 6 + 1 + 6


def field_vector(p: FieldParams) -> np.ndarray:
    """The field vector of ``p`` (d = 2 or 3; see ``FIELD_HEAD``), a fresh writeable array."""
    ka, d = p.mu.shape
    if d not in (2, 3):
        raise ValueError(f"the field vector is for d = 2 or 3, got d = {d}")
    low, up = np.tril_indices(d), np.triu_indices(d)
    rows = np.hstack(
        [p.mu, p.chol_inv[:, low[0], low[1]], p.log_c[:, None], p.cov[:, up[0], up[1]]]
    )
    head = np.array([float(d), float(ka), *p.curve], dtype=np.float64)
    return np.concatenate([head, rows.reshape(-1)]).astype(np.float64)


class ControlParams(NamedTuple):
    """The torque law's constants (``vilcli.sim.controller``).

    Attributes:
        gn: (nv, ns) posture gains G_n: tau_0 = G_n [q; qdot; ctrl; 1] [N m per unit].
        grot: (3, 7) rotational gains G_r on [-omega; -quat] (d_r I and 2 k_r R_d P).
        mode: where K, D come from: 0 ``kd`` as given, 1 ``field`` at the measured x,
            2 ``field`` at the reference x_d.
        kd: (2, 3, 3) K [N/m] and D [N s/m] for mode 0 (rewritten by the caller per step
            when they come from a Python callable).
        field: the field vector (``FIELD_HEAD``) of the stiffness field for modes 1 and 2
            (d = 3; zero components otherwise).
    """

    gn: np.ndarray
    grot: np.ndarray
    mode: int
    kd: np.ndarray
    field: np.ndarray


class StepBuffers(NamedTuple):
    """What one control step reads and writes: views of ``MjData`` and two scratch arrays.

    Attributes:
        qpos, qvel, ctrl: (nv,) views of data.qpos [rad], data.qvel [rad/s] and
            data.ctrl [N m] (the kernel writes the commanded torques into ctrl).
        userdata: (1,) view of data.userdata (held at 1: the constant of the state row).
        sens: (16,) view of data.sensordata (layout ``vilcli.sim.controller.N_SENSOR``).
        bias: (nv,) view of data.qfrc_bias [N m].
        jac: (6, nv) scratch for the site Jacobian [linear; angular].
        xm: (6, nv) scratch for J M^-1.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    userdata: np.ndarray
    sens: np.ndarray
    bias: np.ndarray
    jac: np.ndarray
    xm: np.ndarray


class StepScratch(NamedTuple):
    """Work arrays of one control step, so that the compiled loop allocates nothing.

    (An allocation in a kernel also makes numba import its array implementation when
    the kernel is loaded from the cache: a few hundredths of a second per process.)

    Attributes:
        kd: (2, 3, 3) K [N/m] and D [N s/m] of the step.
        tau0: (nv,) the posture torque tau_0 [N m].
        y: (6,) J M^-1 tau_0; z: (6,) Lambda J M^-1 tau_0; wz: (6,) W - z.
        lam: (6, 6) J M^-1 J^T, then its Cholesky factor.
    """

    kd: np.ndarray
    tau0: np.ndarray
    y: np.ndarray
    z: np.ndarray
    wz: np.ndarray
    lam: np.ndarray


class DSWork(NamedTuple):
    """Work arrays of the DS's Euler integration: y (d,) = x - x* [m], w (Ka,)."""

    y: np.ndarray
    w: np.ndarray


class RunLog(NamedTuple):
    """The per-step rows of a run (row i: control step i).

    Attributes:
        states: (n + 1, ns) [q; qdot; ctrl; 1] before each step; row i + 1's ctrl holds
            the torques commanded at step i.
        ref: (n, 13) the reference rows [x_d [m]; xdot_d [m/s]; 0 (7)].
        k: (n, 3, 3) the stiffness used [N/m].
        sens: (n, 16) data.sensordata after each step.
    """

    states: np.ndarray
    ref: np.ndarray
    k: np.ndarray
    sens: np.ndarray


class LoopChecks(NamedTuple):
    """The divergence checks of the simulation loop's blocks (``vilcli.sim.runner``).

    A block ends at each multiple of ``every`` and at the end of the span the caller asks
    for (a disturbance event, a progress report, the run's end). A block has diverged
    when an entry of a state row [q; qdot] or of the commanded torques is not finite, when
    some joint torque was beyond its limit for more than ``sat_limit`` consecutive steps
    (the run carried over from block to block), or when MuJoCo's warning counters of a bad
    state are not zero at its end.

    Attributes:
        limits: (nv,) torque limits [N m].
        warnings: (nw,) view of data.warning.number (int32, strided).
        bad: (nb,) int64 indices of the warnings that mean a bad state.
        every: block length [steps]; sat_limit: longest saturated run tolerated [steps].
        state: (3,) int64: the saturation run so far, and whether this block had a
            non-finite entry (1) or a run beyond sat_limit (1).
        out: (2,) int64: at the end of the last block, why it diverged (0 it did not,
            1 non-finite, 2 saturation, 3 bad state) and the step it ended at.
    """

    limits: np.ndarray
    warnings: np.ndarray
    bad: np.ndarray
    every: int
    sat_limit: int
    state: np.ndarray
    out: np.ndarray


class MjLink(NamedTuple):
    """How the kernels reach MuJoCo: the model, the data and four functions.

    Compiled, every field is an int: the addresses of the ``mjModel``/``mjData`` structs
    and of the C functions ``mj_step1``, ``mj_step2``, ``mj_jacSite``, ``mj_solveM`` (see
    ``vilcli.fast.jit.mj_link``), the site id, and the address of ``data.ncon`` (0 when it
    could not be confirmed: the kernel then sees no contacts). In Python they are the
    ``MjModel``, the ``MjData``, the bindings' functions, the site id and 0 (the kernel
    as Python reads ``data.ncon``).
    """

    model: Any
    data: Any
    step1: Any
    step2: Any
    jac_site: Any
    solve_m: Any
    site: int
    ncon: int


def plain(value: Any) -> Any:
    """A layout as nested plain tuples (same leaves), the cheap form to pass to numba."""
    if isinstance(value, tuple):
        return tuple(plain(v) for v in value)
    return value


def f64(a: Any) -> np.ndarray:
    """A C-contiguous, writeable float64 copy of ``a`` (the array type the kernels take)."""
    return np.array(a, dtype=np.float64, order="C", copy=True)
