"""The simulated arm: a 7-DOF KUKA LWR4+ in MuJoCo, and an independent DH model of it.

The MJCF model ships inside this package in ``robots/kuka_lwr4/`` (a MuJoCo Menagerie-style
folder: the arm ``lwr4.xml``, the ``scene.xml`` around it; its README states the
sources of every figure and each approximation). ``load_arm`` compiles it and returns an
:class:`Arm` record with the names, limits and ids the controller needs.
``dh_forward`` is a plain numpy implementation of the same DH chain, written separately
from the MJCF so that the tests can check one against the other.

Frames: the robot base frame is the MuJoCo world frame, origin at the base, z up. The
tool centre point is the site ``ee`` at the flange of link 7, its z axis the tool axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import mujoco

#: Name of the shipped model file inside ``vilcli.sim``.
#: The model folder (MuJoCo Menagerie layout): the arm's MJCF and the scene that includes it.
MODEL_DIR = ("robots", "kuka_lwr4")
ARM_FILE = "lwr4.xml"
SCENE_FILE = "scene.xml"

#: Joint names, base to flange.
JOINT_NAMES: tuple[str, ...] = ("j1", "j2", "j3", "j4", "j5", "j6", "j7")
#: Body names of the model (index = MuJoCo body id).
BODY_NAMES: tuple[str, ...] = (
    "world",
    "base",
    "link1",
    "link2",
    "link3",
    "link4",
    "link5",
    "link6",
    "link7",
)
#: The tool centre point site and the body that carries it (the end-effector body).
EE_SITE = "ee"
EE_BODY = "link7"

#: Standard DH parameters of the LWR4+ (T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)).
DH_D: tuple[float, ...] = (0.310, 0.0, 0.400, 0.0, 0.390, 0.0, 0.078)  # [m]
DH_A: tuple[float, ...] = (0.0,) * 7  # [m]
DH_ALPHA: tuple[float, ...] = (
    math.pi / 2,
    -math.pi / 2,
    -math.pi / 2,
    math.pi / 2,
    math.pi / 2,
    -math.pi / 2,
    0.0,
)  # [rad]

#: Joint ranges of the real arm, symmetric: |q_i| <= limit_i [deg].
JOINT_LIMITS_DEG: tuple[float, ...] = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0)
#: Joint torque limits of the real arm [N m].
TORQUE_LIMITS: tuple[float, ...] = (176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0)

#: Tool pointing down: rotation by pi about the base y axis, quaternion (w, x, y, z).
#: Tool x axis = -base x, tool y = base y, tool z = -base z. Of the tool-down
#: orientations, this yaw keeps joint 7 near the middle of its range over the paper's
#: workspace (q7 ~ +34 deg at x(0), ~ -14 deg at g).
TOOL_DOWN_QUAT: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 0.0)

#: A comfortable posture for the paper's workspace (x < 0, below the shoulder, tool
#: down): the arm in one plane (q3 = q5 = 0), shoulder pitched toward -x (q2 > 0), elbow
#: bent ~65 deg, wrist pitched so the tool points down. Joint 1 is set per target by
#: ``initial_guess``. Used as the IK's initial guess and null-space bias [rad].
REST_Q: tuple[float, ...] = (0.0, 1.0, 0.0, -1.15, 0.0, 1.0, 0.0)


@dataclass(frozen=True, eq=False)
class Arm:
    """The compiled arm model and the figures the controller needs.

    Attributes:
        model: the compiled ``mujoco.MjModel`` (do not mutate it during a run).
        joint_names: the 7 joint names, base to flange.
        body_names: all body names, index = body id.
        q_lower, q_upper: joint ranges, shape (7,) [rad].
        torque_limits: actuator torque limits, shape (7,) [N m] (= the motors' ctrlrange).
        site_id: id of the tool centre point site ``ee``.
        ee_body_id: id of the body carrying it (``link7``).
    """

    model: mujoco.MjModel = field(repr=False)
    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    torque_limits: np.ndarray
    site_id: int
    ee_body_id: int

    @property
    def nq(self) -> int:
        return len(self.joint_names)

    def body_id(self, name: str) -> int:
        """Body id by name; a ``ValueError`` for an unknown body."""
        return self.body_names.index(name)

    def limit_margin(self, q: np.ndarray) -> np.ndarray:
        """Distance of each joint to its nearer range limit, shape (7,) [rad]."""
        q = np.asarray(q, dtype=float)
        return np.minimum(q - self.q_lower, self.q_upper - q)


@cache
def model_files() -> dict[str, str]:
    """The MJCF texts of the shipped model folder: {file name: text} (arm and scene)."""
    folder = resources.files("vilcli.sim").joinpath(*MODEL_DIR)
    return {
        name: folder.joinpath(name).read_text(encoding="utf-8") for name in (ARM_FILE, SCENE_FILE)
    }


def load_arm() -> Arm:
    """Compile the shipped model and describe it; each call returns a fresh ``MjModel``."""
    import mujoco

    files = model_files()
    assets = {ARM_FILE: files[ARM_FILE].encode("utf-8")}
    model = mujoco.MjModel.from_xml_string(files[SCENE_FILE], assets)
    names = tuple(model.body(i).name for i in range(model.nbody))
    joints = tuple(model.joint(i).name for i in range(model.njnt))
    if joints != JOINT_NAMES or names != BODY_NAMES:  # pragma: no cover - model/code drift
        raise RuntimeError(f"model {SCENE_FILE} does not have the expected joints/bodies")
    limits = np.array([model.actuator(i).ctrlrange[1] for i in range(model.nu)], dtype=float)
    return Arm(
        model=model,
        joint_names=joints,
        body_names=names,
        q_lower=model.jnt_range[:, 0].copy(),
        q_upper=model.jnt_range[:, 1].copy(),
        torque_limits=limits,
        site_id=int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, EE_SITE)),
        ee_body_id=names.index(EE_BODY),
    )


def forward_kinematics(
    arm: Arm, q: np.ndarray, data: Any | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Tool centre point pose by MuJoCo's kinematics.

    Args:
        arm: the arm.
        q: joint angles, shape (7,) [rad].
        data: an ``MjData`` to use as scratch (its qpos is overwritten); a new one if None.

    Returns:
        position (3,) [m] and rotation matrix (3, 3) of the site ``ee`` in the base frame.
    """
    import mujoco

    d = mujoco.MjData(arm.model) if data is None else data
    d.qpos[:] = q
    mujoco.mj_kinematics(arm.model, d)
    return d.site_xpos[arm.site_id].copy(), d.site_xmat[arm.site_id].reshape(3, 3).copy()


def site_jacobian(arm: Arm, q: np.ndarray, data: Any | None = None) -> np.ndarray:
    """Jacobian of the tool centre point, rows (linear [m/rad]; angular [1]), shape (6, 7)."""
    import mujoco

    d = mujoco.MjData(arm.model) if data is None else data
    d.qpos[:] = q
    mujoco.mj_kinematics(arm.model, d)
    mujoco.mj_comPos(arm.model, d)
    jac = np.zeros((6, arm.model.nv))
    mujoco.mj_jacSite(arm.model, d, jac[:3], jac[3:], arm.site_id)
    return jac


def initial_guess(position: np.ndarray) -> np.ndarray:
    """``REST_Q`` with joint 1 turned toward a target position (3,) [m]; shape (7,) [rad].

    With q2 > 0 the arm leans toward -x at q1 = 0, so a target at azimuth theta needs
    q1 = theta - pi (wrapped to [-pi, pi)).
    """
    p = np.asarray(position, dtype=float)
    q = np.array(REST_Q, dtype=float)
    theta = math.atan2(float(p[1]), float(p[0]))
    q[0] = (theta - math.pi + math.pi) % (2 * math.pi) - math.pi
    return q


#: Shoulder pitch (|q2|), elbow (|q4|) and wrist pitch (|q6|) of the structured IK seeds [rad].
SEED_SHOULDER: tuple[float, ...] = (0.5, 1.2)
SEED_ELBOW = 1.2
SEED_WRIST = 1.0
#: Number of quasi-random IK seeds over the joint box (Sobol points, unscrambled; a power
#: of 2 keeps the sequence balanced).
SEED_SOBOL = 16
#: Fraction of each joint range the quasi-random seeds span (centred).
SEED_SOBOL_SPAN = 0.8


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


#: The Sobol sequence's dimensions 2-7: degree s, coefficients a of the primitive
#: polynomial and initial direction numbers m (Joe & Kuo 2008, ``new-joe-kuo-6.21201``,
#: the table of ``scipy.stats.qmc.Sobol``); dimension 1 is the van der Corput sequence.
_SOBOL_DIRECTIONS: tuple[tuple[int, int, tuple[int, ...]], ...] = (
    (1, 0, (1,)),
    (2, 1, (1, 3)),
    (3, 1, (1, 3, 1)),
    (3, 2, (1, 1, 1)),
    (4, 1, (1, 1, 3, 3)),
    (4, 4, (1, 3, 5, 13)),
)
_SOBOL_BITS = 30


def _sobol_directions() -> list[list[int]]:
    """Direction numbers v[dim][j] (integers scaled by 2^_SOBOL_BITS) of the 7 dimensions."""
    top = _SOBOL_BITS - 1
    table = [[1 << (top - j) for j in range(_SOBOL_BITS)]]
    for s, a, m in _SOBOL_DIRECTIONS:
        v = [m[j] << (top - j) for j in range(s)]
        for j in range(s, _SOBOL_BITS):
            x = v[j - s] ^ (v[j - s] >> s)
            for k in range(1, s):
                if (a >> (s - 1 - k)) & 1:
                    x ^= v[j - k]
            v.append(x)
        table.append(v)
    return table


@cache
def _sobol_unit(n: int) -> np.ndarray:
    """Points 1 .. n of the unscrambled 7-D Sobol sequence in [0, 1)^7, shape (n, 7) (the
    point 0 is the corner 0): the numbers of ``scipy.stats.qmc.Sobol(7, scramble=False)``
    (Gray-code order), computed here without importing scipy.stats (seconds of start-up)."""
    v = _sobol_directions()
    x = [0] * 7
    rows = []
    for i in range(n):  # point i + 1 = point i XOR v[c], c the lowest zero bit of i
        c = ((~i) & (i + 1)).bit_length() - 1
        x = [xi ^ vd[c] for xi, vd in zip(x, v, strict=True)]
        rows.append(x)
    return np.array(rows, dtype=float) / float(1 << _SOBOL_BITS)


def initial_guesses(
    position: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray
) -> list[np.ndarray]:
    """Deterministic IK seeds for a target position (3,) [m]; each shape (7,) [rad].

    In this order: ``initial_guess(position)`` (the rest posture, joint 1 toward the
    target); then the structured set over both sides of the base (joint 1 toward the
    target with the shoulder pitched toward it, or turned by pi with the pitches
    negated), two shoulder pitches (``SEED_SHOULDER``), elbow up or down (|q4| =
    ``SEED_ELBOW`` against or with the shoulder) and the wrist pitched either way
    (|q6| = ``SEED_WRIST``): 16 seeds with q3 = q5 = q7 = 0; then ``SEED_SOBOL``
    Sobol points over the centred ``SEED_SOBOL_SPAN`` of the joint box (the same for every
    target).
    """
    p = np.asarray(position, dtype=float)
    theta = math.atan2(float(p[1]), float(p[0]))
    seeds = [initial_guess(p)]
    for side in (1.0, -1.0):  # +1: q1 = theta - pi, pitches > 0 lean toward the target
        q1 = _wrap(theta - math.pi if side > 0 else theta)
        for shoulder in SEED_SHOULDER:
            for elbow in (-1.0, 1.0):  # -1: q4 against q2 (elbow up, like REST_Q)
                for wrist in (1.0, -1.0):
                    seeds.append(
                        np.array(
                            [
                                q1,
                                side * shoulder,
                                0.0,
                                side * elbow * SEED_ELBOW,
                                0.0,
                                side * wrist * SEED_WRIST,
                                0.0,
                            ]
                        )
                    )
    lo = np.asarray(q_lower, dtype=float)
    hi = np.asarray(q_upper, dtype=float)
    mid, half = (lo + hi) / 2.0, (hi - lo) / 2.0 * SEED_SOBOL_SPAN
    for u in _sobol_unit(SEED_SOBOL):
        seeds.append(mid + (2.0 * u - 1.0) * half)
    return seeds


def dh_forward(q: np.ndarray) -> np.ndarray:
    """Flange pose by the standard DH chain (``DH_D``, ``DH_A``, ``DH_ALPHA``), numpy only.

    Args:
        q: joint angles, shape (7,) [rad].

    Returns:
        homogeneous transform base -> flange, shape (4, 4) (translation in [m]).
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (7,):
        raise ValueError(f"q must have shape (7,), got {q.shape}")
    t = np.eye(4)
    for qi, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA, strict=True):
        cq, sq = math.cos(qi), math.sin(qi)
        ca, sa = math.cos(alpha), math.sin(alpha)
        link = np.array(
            [
                [cq, -sq * ca, sq * sa, a * cq],
                [sq, cq * ca, -cq * sa, a * sq],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        t = t @ link
    return t


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z), shape (3, 3)."""
    w, x, y, z = (float(v) for v in np.asarray(quat, dtype=float) / np.linalg.norm(quat))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_error(r_target: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, base frame) that turns ``r`` into ``r_target``, (3,).

    Both arguments are rotation matrices (3, 3); the result is the log map of
    ``r_target @ r.T`` [rad].
    """
    err = np.asarray(r_target) @ np.asarray(r).T
    (e00, e01, e02), (e10, e11, e12), (e20, e21, e22) = err.tolist()
    cos = ((e00 + e11) + e22 - 1.0) / 2.0  # (the trace, summed in numpy's order)
    cos = min(max(cos, -1.0), 1.0) if cos == cos else cos  # clipped (NaN stays NaN)
    axis = (e21 - e12, e02 - e20, e10 - e01)
    angle = math.acos(cos)
    s = math.sin(angle)
    if s < 1e-9:
        if cos > 0:  # no rotation: first-order formula
            return np.array([0.5 * a for a in axis])
        # angle ~ pi: axis from the symmetric part
        sym = (err + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(sym)))
        v = sym[:, k] / math.sqrt(max(sym[k, k], 1e-300))
        return angle * v
    two_s = 2.0 * s
    return np.array([angle * a / two_s for a in axis])
