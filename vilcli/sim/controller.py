"""Cartesian impedance control of the tool centre point (paper eq. 12-13), with null space.

Torque law, evaluated once per control step on the state after ``mj_step1``::

    tau = J^T W + N^T tau_0 + n(q, qdot)

    W      = [ K (x_d - x) + D (xdot_d - xdot) ;      translation, eq. 13   [N]
               k_r e_o - d_r omega             ]      orientation hold      [N m]
    tau_0  = k_n (q_0 - q) - d_n qdot                  posture + joint damping
    N^T    = I - J^T Lambda J M^-1,  Lambda = (J M^-1 J^T)^-1    (dynamically consistent)
    n      = MuJoCo's qfrc_bias (gravity, Coriolis, centrifugal)

J is the 6x7 site Jacobian of ``ee``; omega the angular velocity; e_o the orientation error
(base frame) from the current to the desired (initial) orientation, taken as the
quaternion error e_o = -2 R_d vec(q_d^-1 q) (Caccavale, Natale, Siciliano & Villani,
"Six-DOF impedance control based on angle/axis representations", 1999): it equals the
rotation vector theta * axis up to a factor 2 sin(theta/2)/theta (> 0.9987 below 10 deg),
and it is linear in the measured quaternion, which keeps the per-step work small. K, D come from a
stiffness callable evaluated at the current position x (or at x_d). The null-space
torque N^T tau_0 produces no acceleration of the tool (J M^-1 N^T = 0), so the posture
term keeps the redundant elbow from drifting without disturbing the Cartesian behaviour.

Default gains (``ImpedanceGains``) and why:
- rotational stiffness k_r = 40 N m/rad: the paper gives none. The tool's apparent
  rotational inertia on this model is 0.009-0.07 kg m^2, so 40 N m/rad gives 4-11 Hz,
  stiff enough to hold the tool within a fraction of a degree against the small coupling
  torques of the motion and the impulse, soft enough to be far from the 1 kHz limit.
- rotational damping d_r = 2 N m s/rad: between 0.6 and 1.7 times critical
  (2 sqrt(k_r I) = 1.2-3.3 N m s/rad) over those inertias.
- posture stiffness k_n = 10 N m/rad and joint damping d_n = 1 N m s/rad: the self-motion
  has an inertia of ~0.07-0.08 kg m^2, giving ~2 Hz at a damping ratio ~0.6; weak enough
  that the posture term never competes for torque with the task.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from vilcli.fast import kernels as src
from vilcli.fast.jit import kernels, load
from vilcli.fast.layouts import (
    FIELD_D,
    FIELD_HEAD,
    FIELD_KA,
    ControlParams,
    StepBuffers,
    StepScratch,
    plain,
)
from vilcli.impedance.field import StiffnessField
from vilcli.sim.arm import Arm

#: x (3,) [m] -> xdot (3,) [m/s]
DSVelocity = Callable[[np.ndarray], np.ndarray]
#: x (3,) [m] -> (K (3, 3) [N/m], D (3, 3) [N s/m])
StiffnessFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: torque(state, ref, k_out, tau_out), see ``CartesianImpedanceController``
TorqueFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]

#: Layout of ``data.sensordata`` in the shipped model (base frame): position (3) [m],
#: linear velocity (3) [m/s], angular velocity (3) [rad/s], orientation quaternion
#: w x y z (4), linear acceleration incl. MuJoCo's -gravity offset (3) [m/s^2].
SENSOR_POS = slice(0, 3)
SENSOR_VEL = slice(3, 6)
SENSOR_OMEGA = slice(6, 9)
SENSOR_QUAT = slice(9, 13)
SENSOR_ACC = slice(13, 16)
N_SENSOR = 16
#: Length of a reference row: [x_d (3) [m], xdot_d (3) [m/s], 0 (7)] (matches the first
#: 13 sensor values [x; xdot; omega; quat]).
N_REF = 13

#: Length of a state row: [q (7), qdot (7), ctrl (7), 1] (``mj_getState`` with
#: QPOS | QVEL | CTRL | USERDATA; the model's userdata[0] is held at 1).
N_STATE = 22


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains of the orientation hold and the null-space posture term (see module doc).

    Attributes:
        rot_stiffness: k_r [N m/rad]; rot_damping: d_r [N m s/rad].
        null_stiffness: k_n [N m/rad]; null_damping: d_n [N m s/rad] (every joint).
    """

    rot_stiffness: float = 40.0
    rot_damping: float = 2.0
    null_stiffness: float = 10.0
    null_damping: float = 1.0


def damping_from_stiffness(k: np.ndarray) -> np.ndarray:
    """Damping with K's eigenvectors and eigenvalues d_i = 2 sqrt(s_i) (paper, Sec. 2.3).

    Args:
        k: stiffness, shape (3, 3) [N/m]; its symmetric part is used.

    Returns:
        D, shape (3, 3) [N s/m]. Negative eigenvalues of K (not a valid stiffness) get
        zero damping.
    """
    k = np.asarray(k, dtype=float)
    s, e = np.linalg.eigh(0.5 * (k + k.T))
    return (e * (2.0 * np.sqrt(np.maximum(s, 0.0)))) @ e.T


class ConstantStiffness:
    """A stiffness callable returning a constant K and D = damping_from_stiffness(K).

    Args:
        k: a (3, 3) matrix, a (3,) diagonal or a scalar (isotropic) [N/m].

    Attributes:
        k: K (3, 3) [N/m]; d: D (3, 3) [N s/m] (read-only). Calling it at any x (3,)
        returns (k, d); the controller reads them once instead of calling it per step.
    """

    __slots__ = ("d", "k")

    def __init__(self, k: np.ndarray | float) -> None:
        arr = np.asarray(k, dtype=float)
        if arr.ndim == 0:
            mat = float(arr) * np.eye(3)
        elif arr.shape == (3,):
            mat = np.diag(arr)
        elif arr.shape == (3, 3):
            mat = arr.copy()
        else:
            raise ValueError(f"stiffness must be a scalar, (3,) or (3, 3), got shape {arr.shape}")
        damp = damping_from_stiffness(mat)
        mat.setflags(write=False)
        damp.setflags(write=False)
        self.k = mat
        self.d = damp

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.k, self.d


def constant_stiffness(k: np.ndarray | float) -> StiffnessFn:
    """A stiffness callable returning a constant K and D = damping_from_stiffness(K).

    Args:
        k: a (3, 3) matrix, a (3,) diagonal or a scalar (isotropic) [N/m].
    """
    return ConstantStiffness(k)


def state_signature() -> int:
    """``mj_getState`` signature of the controller's state rows (see ``N_STATE``)."""
    import mujoco

    st = mujoco.mjtState
    return (
        int(st.mjSTATE_QPOS)
        | int(st.mjSTATE_QVEL)
        | int(st.mjSTATE_CTRL)
        | int(st.mjSTATE_USERDATA)
    )


def state_row(model: Any, data: Any) -> np.ndarray:
    """The state row [q; qdot; ctrl; 1] of ``data``, shape (N_STATE,) (userdata[0] set to 1)."""
    import mujoco

    data.userdata[0] = 1.0
    row = np.zeros(N_STATE)
    mujoco.mj_getState(model, data, row, state_signature())
    return row


def _quat_conj(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = (float(v) for v in quat)
    return np.array([w, -x, -y, -z])


def _quat_vec_rows(p: np.ndarray) -> np.ndarray:
    """Rows 1..3 of the left-multiplication matrix of p: vec(p * q) = result @ q, (3, 4)."""
    w, x, y, z = (float(v) for v in p)
    return np.array([[x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


class CartesianImpedanceController:
    """The torque law above, with every buffer preallocated (called at 1 kHz).

    Args:
        arm: the arm; ``data``: its ``MjData`` (read after ``mj_step1``).
        stiffness: x (3,) [m] -> (K, D), see ``StiffnessFn``. It receives a read-only
            view of the current (or desired) position, valid during the call only.
        gains: orientation and null-space gains.
        q_rest: posture target q_0, shape (7,) [rad] (normally the initial configuration).
        quat_desired: orientation to hold, unit quaternion (w, x, y, z).
        evaluate_at: ``"current"`` evaluates K, D at the measured x, ``"desired"`` at x_d.

    ``torque(state, ref, k_out, tau_out)`` is the per-step function:

    - state: [q; qdot; ctrl; 1], shape (22,) [rad, rad/s, N m, 1] (see ``N_STATE``).
    - ref: [x_d; xdot_d; 0 (7)], shape (13,) [m, m/s].
    - k_out: receives the stiffness used, shape (3, 3) [N/m].
    - tau_out: receives the commanded joint torques (unclipped), shape (7,) [N m].

    In stacked form (rows 3-5 of G19 are the kernel's rotational gains G_r),

        e19 = [x_d - x; xdot_d - xdot; -omega; -q; z]        q: measured quaternion
        G19 = [[K, D, 0, 0, -I, 0], [0, 0, d_r I, 2 k_r R_d P, 0, -I]]
        v   = [G19 e19; tau_0] = [W - z; tau_0],  tau_0 = Gn [q; qdot; ctrl; 1]
        tau = [J; I]^T v + n = J^T (W - z) + tau_0 + n

    with P (3x4) the vector rows of the left-multiplication matrix of q_d^-1 (so
    vec(q_d^-1 q) = P q) and z = Lambda J M^-1 tau_0 (so J^T (-z) + tau_0 = N^T tau_0).
    The first 13 entries of e19 are [x_d; xdot_d; 0 (7)] minus the sensor block
    [x; xdot; omega; q].

    The law is computed by ``vilcli.fast.kernels.impedance_torque`` (compiled by numba, or
    as Python with ``VIL_NO_JIT=1``), which also evaluates K(x), D(x) when ``stiffness`` is
    the ``at`` of a 3-D ``StiffnessField`` and reads a :class:`ConstantStiffness` once;
    any other callable is called per step. :meth:`params` gives the kernel's constants
    (the simulation's compiled loop takes them); ``torque`` adds the two MuJoCo calls
    (``mj_jacSite``, ``mj_solveM``) for one step from Python.
    """

    def __init__(
        self,
        arm: Arm,
        data: Any,
        stiffness: StiffnessFn,
        gains: ImpedanceGains,
        *,
        q_rest: np.ndarray,
        quat_desired: np.ndarray,
        evaluate_at: Literal["current", "desired"] = "current",
    ) -> None:
        import mujoco

        if evaluate_at not in ("current", "desired"):
            raise ValueError(f"evaluate_at must be 'current' or 'desired', not {evaluate_at!r}")
        nv = arm.model.nv
        self.arm = arm
        self.model = arm.model
        self.data = data
        self.stiffness = stiffness
        self.gains = gains
        self.evaluate_at = evaluate_at
        q_rest = np.asarray(q_rest, dtype=float)
        quat_d = np.array(quat_desired, dtype=float)
        self.quat_desired = quat_d / np.linalg.norm(quat_d)
        self.q_rest = q_rest.copy()
        rot_d = np.zeros(9)
        mujoco.mju_quat2Mat(rot_d, self.quat_desired)
        g = np.zeros((6, 19))
        g[3:6, 6:9] = gains.rot_damping * np.eye(3)
        g[3:6, 9:13] = (
            2.0
            * gains.rot_stiffness
            * rot_d.reshape(3, 3)
            @ _quat_vec_rows(_quat_conj(self.quat_desired))
        )
        g[:, 13:19] = -np.eye(6)
        self._g = g
        self._gn = np.hstack(
            [
                -gains.null_stiffness * np.eye(nv),
                -gains.null_damping * np.eye(nv),
                np.zeros((nv, nv)),
                (gains.null_stiffness * q_rest)[:, None],
            ]
        )
        self._params = self._make_params()
        self.torque: TorqueFn = self._make_torque()

    @property
    def python_stiffness(self) -> StiffnessFn | None:
        """The stiffness callable to call per step (None: the kernel evaluates K, D)."""
        if self._params.mode != 0 or isinstance(self.stiffness, ConstantStiffness):
            return None
        return self.stiffness

    def params(self) -> ControlParams:
        """The kernel's constants: gains and the stiffness source (mode, kd, field).

        For a Python stiffness callable (:attr:`python_stiffness`) the caller writes K, D
        into ``params().kd`` before each step.
        """
        return self._params

    def _make_params(self) -> ControlParams:
        field = _field_vector(self.stiffness)
        kd = np.zeros((2, 3, 3))
        if field[FIELD_KA] > 0:
            mode = 1 if self.evaluate_at == "current" else 2
        else:
            mode = 0
            if isinstance(self.stiffness, ConstantStiffness):
                kd[0], kd[1] = self.stiffness.k, self.stiffness.d
        return ControlParams(
            gn=np.ascontiguousarray(self._gn),
            grot=np.ascontiguousarray(self._g[3:6, 6:13]),
            mode=mode,
            kd=kd,
            field=field,
        )

    def step_buffers(self) -> StepBuffers:
        """Views of ``data`` and fresh scratch arrays for :func:`vilcli.fast.kernels.sim_steps`."""
        d, nv = self.data, self.model.nv
        return StepBuffers(
            qpos=d.qpos,
            qvel=d.qvel,
            ctrl=d.ctrl,
            userdata=d.userdata,
            sens=d.sensordata,
            bias=d.qfrc_bias,
            jac=np.zeros((6, nv)),
            xm=np.zeros((6, nv)),
        )

    def step_scratch(self) -> StepScratch:
        """Fresh work arrays for one control step (see ``StepScratch``)."""
        nv = self.model.nv
        return StepScratch(
            kd=np.zeros((2, 3, 3)),
            tau0=np.zeros(nv),
            y=np.zeros(6),
            z=np.zeros(6),
            wz=np.zeros(6),
            lam=np.zeros((6, 6)),
        )

    def _make_torque(self) -> TorqueFn:
        """``torque`` as two MuJoCo calls (J, J M^-1) and one kernel call."""
        import mujoco

        m, d = self.model, self.data
        site = self.arm.site_id
        buf = self.step_buffers()
        jac, xm = buf.jac, buf.xm
        jacp, jacr = jac[0:3], jac[3:6]
        kd = self._params.kd
        kern = kernels()
        bufs, ctl, work = buf, self._params, self.step_scratch()
        fn: Any = src.impedance_torque_at
        if kern is not None:
            bufs, ctl, work = plain(bufs), plain(ctl), plain(work)
            fn = kern.impedance_torque_at
        jac_site, solve_m = mujoco.mj_jacSite, mujoco.mj_solveM
        stiff = self.python_stiffness
        x = d.sensordata[SENSOR_POS]
        x.flags.writeable = False
        at_current = self.evaluate_at == "current"

        def torque(
            state: np.ndarray, ref: np.ndarray, k_out: np.ndarray, tau_out: np.ndarray
        ) -> None:
            if stiff is not None:
                kd[0], kd[1] = stiff(x if at_current else ref[0:3])
            jac_site(m, d, jacp, jacr, site)
            solve_m(m, d, xm, jac)  # each row of J solved with M: xm = J M^-1
            args = (bufs, state, ref, ctl, work, k_out, tau_out)
            load(fn, *args)(*args)

        return torque


def _field_vector(stiffness: StiffnessFn) -> np.ndarray:
    """The field vector (``vilcli.fast.layouts.FIELD_HEAD``) of ``stiffness`` when it is a
    3-D field's ``at``, else one of zero components (the kernel then takes K, D as given,
    ``ControlParams.kd``)."""
    owner = getattr(stiffness, "__self__", None)
    if isinstance(owner, StiffnessField) and owner.d == 3 and stiffness == owner.at:
        return owner.vector()
    empty = np.zeros(FIELD_HEAD)
    empty[FIELD_D] = 3.0
    return empty
