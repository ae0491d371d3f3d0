"""Write a simulated run as an MCAP log that Foxglove shows as a moving robot.

One file, one ``mcap.writer.Writer``; ROS 2 messages are CDR-encoded for every logged step
at once (:mod:`vilcli.sim.cdr`: the bytes of mcap-ros2-support's encoder, tested), Foxglove
messages are the ``foxglove_schemas_protobuf`` classes (one object per topic refilled at
every step, serialised as one built afresh) with the schemas
``mcap_protobuf.schema.register_schema`` writes. The numbers behind the messages (link
poses, damping, ellipsoid frames) are computed for every logged step at once. Only
published schemas are used:

=================== =========================== =================================================
topic               schema (encoding)           content
=================== =========================== =================================================
/robot_description  std_msgs/msg/String (cdr)   the URDF of the arm (``vilcli.sim.urdf``), once
/tf_static          tf2_msgs/msg/TFMessage      the fixed joints (world->base, link7->ee), once
/tf                 tf2_msgs/msg/TFMessage      every moving link: parent->child per logged step
/joint_states       sensor_msgs/msg/JointState  q [rad], qdot [rad/s], applied tau [N m]
/ee/pose            foxglove.PoseInFrame (pb)   the tool centre point in the root frame
/ee/reference       foxglove.PoseInFrame (pb)   the reference x_d(t), with the held orientation
/stiffness          foxglove.SceneUpdate (pb)   the K and D ellipsoids with their eigenvalues
/reference_path     foxglove.SceneUpdate (pb)   the whole reference path (line strip) and the
                                                goal, once
/external_force     foxglove.SceneUpdate (pb)   an arrow per disturbance while it acts, deleted
                                                when it stops
=================== =========================== =================================================

Why URDF + TF rather than SceneUpdate entities per link: it is how ROS describes a robot
(robot_state_publisher's topics), so the same log works in Foxglove (3D panel, a URDF layer
from the ``/robot_description`` topic, posed by ``/tf``) and in ROS tools; the geometry is
written once instead of with every step; and the link frames are named TF frames that the
other channels can refer to. The URDF is written with primitive shapes, so no mesh file is
needed.

Ellipsoids (``LogStyle``): a ``SpherePrimitive`` whose size (its diameter along each axis
of its pose) is ``eigenvalue x k_size`` along the matrix's eigenvectors; its orientation is
the eigenvector matrix made a proper rotation (det +1). The stiffness ellipsoid sits at the
tool, coloured by its smallest eigenvalue on the viridis map over ``RunLog.stiffness_range``
(the run's smallest to largest eigenvalue over every step);
the damping ellipsoid sits ``d_offset`` beside it, in a fixed colour. Each carries a text
with its eigenvalues. The force arrow ends at the centre of mass of the pushed body (where
MuJoCo applies ``xfrc_applied``), length ``|f| x force_length``.

Every stamp (header stamps and log times alike) is ``start_time_ns + round(t * 1e9)``, one
time base for every channel. Static messages are written at the start time, on topics of
their own (a viewer that seeks shows the last message of each topic). MCAP metadata
``vil.run`` holds the scenario, model and stiffness sha256 and the run's labels;
``vil.visualisation`` the scales above. The same ``RunLog`` gives the same bytes.
"""

from __future__ import annotations

import functools
import io
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from vilcli.artifacts.store import atomic_write_bytes
from vilcli.data.quaternion import mul as quat_mul
from vilcli.sim.cdr import CdrLayout, joint_state_layout, stamp_columns, tf_layout
from vilcli.sim.scene import (
    eigenvalue_range,
    ellipsoid_frames,
    matrices_to_quats_xyzw,
    unit_interval,
    viridis,
    x_axis_to,
)

if TYPE_CHECKING:
    from vilcli.sim.arm import Arm
    from vilcli.sim.runner import SimResult
    from vilcli.sim.urdf import TreeJoint

#: Log every 10th step by default: 100 Hz from the 1 kHz simulation.
DEFAULT_EVERY = 10

_TIME_DEF = "int32 sec\nuint32 nanosec\n"
_HEADER_DEF = "builtin_interfaces/Time stamp\nstring frame_id\n"
_VECTOR_DEF = "float64 x\nfloat64 y\nfloat64 z\n"
_QUATERNION_DEF = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_SEP = "=" * 80 + "\n"


def _msgdef(top: str, *deps: tuple[str, str]) -> str:
    return top + "".join(f"{_SEP}MSG: {name}\n{text}" for name, text in deps)


#: ROS 2 message definitions (with their dependencies) of the CDR channels.
ROS2_MSGDEFS: dict[str, str] = {
    "std_msgs/msg/String": "string data\n",
    "tf2_msgs/msg/TFMessage": _msgdef(
        "geometry_msgs/TransformStamped[] transforms\n",
        (
            "geometry_msgs/TransformStamped",
            "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
        ),
        ("std_msgs/Header", _HEADER_DEF),
        ("builtin_interfaces/Time", _TIME_DEF),
        ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation\n"),
        ("geometry_msgs/Vector3", _VECTOR_DEF),
        ("geometry_msgs/Quaternion", _QUATERNION_DEF),
    ),
    "sensor_msgs/msg/JointState": _msgdef(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n",
        ("std_msgs/Header", _HEADER_DEF),
        ("builtin_interfaces/Time", _TIME_DEF),
    ),
}

#: topic -> (schema name, message encoding), in the order the channels are registered.
CHANNELS: dict[str, tuple[str, str]] = {
    "/robot_description": ("std_msgs/msg/String", "cdr"),
    "/tf_static": ("tf2_msgs/msg/TFMessage", "cdr"),
    "/tf": ("tf2_msgs/msg/TFMessage", "cdr"),
    "/joint_states": ("sensor_msgs/msg/JointState", "cdr"),
    "/ee/pose": ("foxglove.PoseInFrame", "protobuf"),
    "/ee/reference": ("foxglove.PoseInFrame", "protobuf"),
    "/stiffness": ("foxglove.SceneUpdate", "protobuf"),
    "/reference_path": ("foxglove.SceneUpdate", "protobuf"),
    "/external_force": ("foxglove.SceneUpdate", "protobuf"),
}


@dataclass(frozen=True)
class LogStyle:
    """How the log draws the impedance and the forces (see the module doc).

    Attributes:
        k_size: ellipsoid diameter per stiffness eigenvalue [m per N/m] (300 N/m -> 0.3 m).
        d_size: ellipsoid diameter per damping eigenvalue [m per N s/m].
        d_offset: the damping ellipsoid's centre relative to the tool, root frame [m].
        force_length: arrow length per newton [m/N] (20 N -> 0.2 m).
        alpha: opacity of the ellipsoids.
    """

    k_size: float = 1e-3
    d_size: float = 1e-2
    d_offset: tuple[float, float, float] = (-0.4, 0.0, 0.0)
    force_length: float = 0.01
    alpha: float = 0.45


@dataclass(frozen=True)
class StaticTransform:
    """A fixed transform: ``child`` in ``parent``, translation [m], rotation x y z w."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class RunLog:
    """What the run log holds, already decimated (m logged steps, L moving links).

    Attributes:
        t: (m,) time since the start of the run [s].
        start_time_ns: stamp of t = 0 [ns since the Unix epoch].
        robot_description: URDF text of the arm.
        static_tf: the fixed joints, written once on /tf_static.
        tf_parents, tf_children: (L,) frame names of the moving links' transforms.
        tf_translation: (m, L, 3) child origin in the parent frame [m].
        tf_rotation: (m, L, 4) child orientation in the parent frame, x y z w.
        joint_names: (n,) joint names; q (m, n) [rad], qdot (m, n) [rad/s], tau (m, n) [N m].
        x: (m, 3) tool centre point [m]; quat: (m, 4) its orientation x y z w.
        x_ref: (m, 3) reference position [m]; quat_ref: (4,) reference (held) orientation.
        K: (m, 3, 3) stiffness [N/m]; D: (m, 3, 3) damping [N s/m].
        goal: (3,) the attractor [m].
        force_t: (e,) times of force updates [s]; force_id: (e,) which disturbance;
            force: (e, 3) its force [N] (all zero: it stopped, the arrow is deleted);
            force_at: (e, 3) where it acts [m].
        stiffness_range: the smallest and largest eigenvalue of the colour scale [N/m].
        metadata: the ``vil.run`` metadata record (string values).
        root_frame: the fixed frame of poses and scene entities; ee_frame: the tool frame.
        style: scales and colours.
    """

    t: np.ndarray
    start_time_ns: int
    robot_description: str
    static_tf: tuple[StaticTransform, ...]
    tf_parents: tuple[str, ...]
    tf_children: tuple[str, ...]
    tf_translation: np.ndarray
    tf_rotation: np.ndarray
    joint_names: tuple[str, ...]
    q: np.ndarray
    qdot: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    quat: np.ndarray
    x_ref: np.ndarray
    quat_ref: np.ndarray
    K: np.ndarray
    D: np.ndarray
    goal: np.ndarray
    force_t: np.ndarray
    force_id: np.ndarray
    force: np.ndarray
    force_at: np.ndarray
    stiffness_range: tuple[float, float]
    metadata: Mapping[str, str] = field(default_factory=dict)
    root_frame: str = "world"
    ee_frame: str = "ee"
    style: LogStyle = field(default_factory=LogStyle)

    def __post_init__(self) -> None:
        m, n, links = len(self.t), len(self.joint_names), len(self.tf_children)
        shapes = {
            "t": (m,),
            "tf_translation": (m, links, 3),
            "tf_rotation": (m, links, 4),
            "q": (m, n),
            "qdot": (m, n),
            "tau": (m, n),
            "x": (m, 3),
            "quat": (m, 4),
            "x_ref": (m, 3),
            "quat_ref": (4,),
            "K": (m, 3, 3),
            "D": (m, 3, 3),
            "goal": (3,),
            "force_t": (len(self.force_t),),
            "force_id": (len(self.force_t),),
            "force": (len(self.force_t), 3),
            "force_at": (len(self.force_t), 3),
        }
        for name, want in shapes.items():
            got = np.shape(getattr(self, name))
            if got != want:
                raise ValueError(f"RunLog.{name} must have shape {want}, got {got}")
        if m == 0:
            raise ValueError("RunLog.t is empty")
        if len(self.tf_parents) != links:
            raise ValueError("RunLog.tf_parents and tf_children differ in length")


# --------------------------------------------------------------------------- building
def decimation_indices(m: int, every: int) -> np.ndarray:
    """(k,) indices 0, every, 2 every, ... of m samples, plus the last one."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    idx = np.arange(0, m, every)
    if m and idx[-1] != m - 1:
        idx = np.append(idx, m - 1)
    return idx


def run_log_from_sim(
    result: SimResult,
    *,
    start_time_ns: int,
    scenario_sha256: str,
    model_sha256: str,
    stiffness_sha256: str | None,
    arm: Arm | None = None,
    every: int = DEFAULT_EVERY,
) -> RunLog:
    """The run log of a simulated run.

    Args:
        result: the run (``vilcli.sim.runner.simulate``).
        start_time_ns: stamp of t = 0 [ns since the Unix epoch].
        scenario_sha256, model_sha256, stiffness_sha256: hashes of the inputs (None: no
            stiffness artifact, e.g. constant stiffness), for the metadata.
        arm: the arm the run was simulated on (a fresh one by default).
        every: log every ``every``-th step (and the last one).

    Returns:
        the record; D is the paper's rule E diag(2 sqrt(s_i)) E^T of each logged K (the
        controller's ``damping_from_stiffness``), link transforms by MuJoCo's kinematics.
    """
    from vilcli.sim.arm import load_arm
    from vilcli.sim.urdf import kinematic_tree, urdf_from_mjcf

    arm = load_arm() if arm is None else arm
    idx = decimation_indices(len(result.t), every)
    tree = kinematic_tree(arm.model)
    moving = [tj for tj in tree if tj.joint_id is not None]
    tr, rot = _link_transforms(arm, moving, np.asarray(result.q)[idx])
    k_log = np.asarray(result.K)[idx]
    forces = _force_samples(result, arm, idx)
    xyzw = np.asarray(result.quat, dtype=float)  # SimResult.quat is x y z w
    hashes = {"scenario": scenario_sha256, "model": model_sha256, "stiffness": stiffness_sha256}
    return RunLog(
        t=np.asarray(result.t)[idx],
        start_time_ns=int(start_time_ns),
        robot_description=urdf_from_mjcf(arm.model),
        static_tf=tuple(
            StaticTransform(tj.parent, tj.child, tj.xyz, _xyzw(tj.quat))
            for tj in tree
            if tj.joint_id is None
        ),
        tf_parents=tuple(tj.parent for tj in moving),
        tf_children=tuple(tj.child for tj in moving),
        tf_translation=tr,
        tf_rotation=rot,
        joint_names=tuple(arm.joint_names),
        q=np.asarray(result.q)[idx],
        qdot=np.asarray(result.qdot)[idx],
        tau=np.asarray(result.tau)[idx],
        x=np.asarray(result.x)[idx],
        quat=xyzw[idx],
        x_ref=np.asarray(result.x_ref)[idx],
        quat_ref=xyzw[0].copy(),
        K=k_log,
        D=_damping(k_log),
        goal=np.asarray(result.goal, dtype=float),
        force_t=forces[0],
        force_id=forces[1],
        force=forces[2],
        force_at=forces[3],
        stiffness_range=eigenvalue_range(np.asarray(result.K)),
        metadata=_run_metadata(result, hashes, every, len(idx), int(start_time_ns)),
    )


def _damping(k: np.ndarray) -> np.ndarray:
    """D of each finite K of ``k`` (m, 3, 3) by the controller's rule (a non-finite K is
    kept as it is): ``vilcli.sim.controller.damping_from_stiffness`` for all at once."""
    d = np.array(k, dtype=float)
    ok = np.all(np.isfinite(d), axis=(1, 2))
    s, e = np.linalg.eigh(0.5 * (d[ok] + np.swapaxes(d[ok], 1, 2)))
    d[ok] = (e * (2.0 * np.sqrt(np.maximum(s, 0.0)))[:, None, :]) @ np.swapaxes(e, 1, 2)
    return d


def _link_transforms(
    arm: Arm, moving: list[TreeJoint], q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each moving link's pose in its parent: (m, L, 3) [m] and (m, L, 4) x y z w.

    MuJoCo's kinematics per posture, then for all postures at once: the translation
    R_p^T (p_c - p_p) and the rotation q_p^-1 q_c (MuJoCo's ``mju_mulQuat`` arithmetic),
    its sign fixed (w >= 0) so that the same pose always gives the same bytes.
    """
    import mujoco

    model = arm.model
    data = mujoco.MjData(model)
    parents, children = [], []
    for tj in moving:
        assert tj.body_id is not None
        parents.append(int(model.body_parentid[tj.body_id]))
        children.append(tj.body_id)
    m = len(q)
    xpos = np.empty((m, model.nbody, 3))
    xmat = np.empty((m, model.nbody, 3, 3))
    xquat = np.empty((m, model.nbody, 4))
    for k, qk in enumerate(q):
        data.qpos[:] = qk
        mujoco.mj_kinematics(model, data)
        xpos[k], xquat[k] = data.xpos, data.xquat
        xmat[k] = data.xmat.reshape(-1, 3, 3)
    d = xpos[:, children] - xpos[:, parents]  # (m, L, 3)
    r = xmat[:, parents]  # (m, L, 3, 3)
    tr = np.stack([(r[..., 0, i] * d[..., 0] + r[..., 1, i] * d[..., 1]) + r[..., 2, i] * d[..., 2]
                   for i in range(3)], axis=-1)  # fmt: skip
    rel = quat_mul(xquat[:, parents] * np.array([1.0, -1.0, -1.0, -1.0]), xquat[:, children])
    rel[rel[..., 0] < 0] *= -1.0
    return tr, rel[..., [1, 2, 3, 0]]


def _run_metadata(
    result: SimResult, hashes: Mapping[str, str | None], every: int, steps: int, start_ns: int
) -> dict[str, str]:
    from vilcli import __version__

    scenario = result.scenario
    return {
        "scenario": scenario.name,
        "scenario_sha256": hashes["scenario"] or "none",
        "model_sha256": hashes["model"] or "none",
        "stiffness_sha256": hashes["stiffness"] or "none",
        "stiffness_mode": scenario.stiffness_mode,
        "status": result.status,
        "dt_s": repr(float(scenario.dt)),
        "every": str(every),
        "steps_logged": str(steps),
        "start_time_ns": str(start_ns),
        "vilcli_version": __version__,
    }


def _xyzw(wxyz: Any) -> tuple[float, float, float, float]:
    w, x, y, z = (float(v) for v in wxyz)
    return (x, y, z, w)


def _force_samples(
    result: SimResult, arm: Arm, idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(times [s], disturbance index, force (e, 3) [N], application point (e, 3) [m]).

    Per disturbance with a non-zero force: a sample at its first step, one at every logged
    step while it acts, and a zero-force sample (delete the arrow) at the step it stops
    (if the run got there). The steps are the runner's: round(start / dt) to that plus
    max(1, round(duration / dt)).
    """
    import mujoco

    data = mujoco.MjData(arm.model)
    n, dt = len(result.t), result.scenario.dt
    rows: list[tuple[float, int, np.ndarray, np.ndarray]] = []
    for k, dist in enumerate(result.scenario.disturbances):
        force = np.asarray(dist.force, dtype=float)
        if not np.any(force != 0.0):
            continue
        s0 = round(dist.start / dt)
        s1 = s0 + max(1, round(dist.duration / dt))
        body = arm.body_id(dist.body)
        steps = [s0, *(int(i) for i in idx if s0 < i < s1)]
        for s in steps:
            if s >= n:
                break
            data.qpos[:] = result.q[s]
            mujoco.mj_kinematics(arm.model, data)
            rows.append((float(result.t[s]), k, force, data.xipos[body].copy()))
        if s1 < n:
            rows.append((float(result.t[s1]), k, np.zeros(3), np.zeros(3)))
    rows.sort(key=lambda r: (r[0], r[1]))
    e = len(rows)
    return (
        np.array([r[0] for r in rows], dtype=float).reshape(e),
        np.array([r[1] for r in rows], dtype=np.int64).reshape(e),
        np.array([r[2] for r in rows], dtype=float).reshape(e, 3),
        np.array([r[3] for r in rows], dtype=float).reshape(e, 3),
    )


# --------------------------------------------------------------------------- writing
def stamps_ns(t: np.ndarray, start_ns: int) -> np.ndarray:
    """(m,) int64 stamps ``start_ns + round(t * 1e9)`` of times ``t`` (m,) [s]."""
    ta = np.asarray(t, dtype=np.float64)
    if not np.all(np.isfinite(ta)):
        raise ValueError("times must be finite")
    return np.rint(ta * 1e9).astype(np.int64) + np.int64(start_ns)


class _Out:
    """The MCAP writer with the channels registered, per-channel sequences and counts."""

    def __init__(self, writer: Any) -> None:
        from mcap_protobuf.schema import register_schema

        self.writer = writer
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for topic, (name, encoding) in CHANNELS.items():
            if name not in schemas:
                if encoding == "cdr":
                    text = ROS2_MSGDEFS[name]
                    schemas[name] = writer.register_schema(name, "ros2msg", text.encode())
                else:
                    schemas[name] = register_schema(writer, _message_class(name))
            self.channels[topic] = writer.register_channel(topic, encoding, schemas[name])
            self.counts[topic] = 0

    def put(self, topic: str, stamp: int, data: bytes) -> None:
        """One message of ``topic`` (its encoded bytes) at ``stamp`` [ns]."""
        seq = self.counts[topic]
        self.writer.add_message(self.channels[topic], stamp, data, stamp, sequence=seq)
        self.counts[topic] = seq + 1


def write_run_log(path: str | os.PathLike[str], run: RunLog) -> dict[str, int]:
    """Write ``run`` as an MCAP file (replaced atomically); returns topic -> message count.

    The ROS 2 messages of every step are encoded at once (:mod:`vilcli.sim.cdr`), the
    Foxglove ones from numbers computed for every step at once (:func:`_visual_steps`).
    """
    from mcap.writer import CompressionType, Writer

    from vilcli import __version__

    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
    writer.start(profile="", library=f"vilcli/{__version__}")
    out = _Out(writer)
    writer.add_metadata("vil.run", {k: str(v) for k, v in run.metadata.items()})
    writer.add_metadata("vil.visualisation", _style_metadata(run))
    stamps = stamps_ns(run.t, run.start_time_ns)
    t0 = int(run.start_time_ns)
    out.put("/robot_description", t0, _string_cdr(run.robot_description))
    out.put("/tf_static", t0, _static_tf_cdr(run.static_tf, t0))
    out.put("/reference_path", t0, _pb_bytes(_reference_path(run, t0)))
    tf, joints = _step_cdr(run, stamps)
    visuals = _visual_steps(run, stamps)
    force_stamps = stamps_ns(run.force_t, run.start_time_ns).tolist()
    e = 0
    for i, stamp in enumerate(stamps.tolist()):
        while e < len(force_stamps) and force_stamps[e] <= stamp:
            out.put("/external_force", force_stamps[e], _pb_bytes(_force_update(run, e)))
            e += 1
        out.put("/tf", stamp, tf[i].tobytes())
        out.put("/joint_states", stamp, joints[i].tobytes())
        for topic, data in zip(_VISUAL_TOPICS, next(visuals), strict=True):
            out.put(topic, stamp, data)
    for k in range(e, len(force_stamps)):  # after the last logged step (none normally)
        out.put("/external_force", force_stamps[k], _pb_bytes(_force_update(run, k)))
    writer.finish()
    atomic_write_bytes(path, buf.getvalue())
    return dict(out.counts)


def _pb_bytes(message: Any) -> bytes:
    data: bytes = message.SerializeToString(deterministic=True)
    return data


def _string_cdr(text: str) -> bytes:
    """std_msgs/String ``text``, CDR."""
    layout = CdrLayout()
    layout.string(text)
    return layout.encode(1, {})[0].tobytes()


def _static_tf_cdr(static: tuple[StaticTransform, ...], stamp: int) -> bytes:
    """tf2_msgs/TFMessage of the fixed transforms at ``stamp`` [ns], CDR."""
    layout = tf_layout(tuple(s.parent for s in static), tuple(s.child for s in static))
    cols = stamp_columns(np.array([stamp], dtype=np.int64))
    for j, s in enumerate(static):
        cols[f"t{j}"] = np.array([s.translation], dtype=float)
        cols[f"r{j}"] = np.array([s.rotation], dtype=float)
    return layout.encode(1, cols)[0].tobytes()


def _step_cdr(run: RunLog, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The /tf and /joint_states messages of every logged step: (m, size) bytes each."""
    m = len(stamps)
    cols = stamp_columns(stamps)
    tf_cols = dict(cols)
    for j in range(len(run.tf_children)):
        tf_cols[f"t{j}"] = run.tf_translation[:, j]
        tf_cols[f"r{j}"] = run.tf_rotation[:, j]
    tf = tf_layout(run.tf_parents, run.tf_children).encode(m, tf_cols)
    js_cols = dict(cols, position=run.q, velocity=run.qdot, effort=run.tau)
    joints = joint_state_layout(run.joint_names).encode(m, js_cols)
    return tf, joints


#: The Foxglove topics written at every logged step, in this order.
_VISUAL_TOPICS = ("/ee/pose", "/ee/reference", "/stiffness")


def _style_metadata(run: RunLog) -> dict[str, str]:
    st = run.style
    lo, hi = run.stiffness_range
    return {
        "stiffness_ellipsoid": (
            f"/stiffness entity 'stiffness': diameter along each eigenvector of K = "
            f"eigenvalue x {st.k_size!r} m/(N/m), at the tool"
        ),
        "stiffness_colour": (
            f"viridis of the smallest eigenvalue of K over [{lo!r}, {hi!r}] N/m "
            "(dark: compliant, yellow: stiff)"
        ),
        "damping_ellipsoid": (
            f"/stiffness entity 'damping': diameter = eigenvalue of D x {st.d_size!r} "
            f"m/(N s/m), offset {list(st.d_offset)} m from the tool"
        ),
        "force_arrow": (
            f"/external_force: arrow ending at the pushed body's centre of mass, "
            f"length = |f| x {st.force_length!r} m/N"
        ),
    }


# --------------------------------------------------------------------------- Foxglove
def _message_class(name: str) -> Any:
    """The foxglove_schemas_protobuf class of a schema name (``foxglove.SceneUpdate``)."""
    import importlib

    short = name.removeprefix("foxglove.")
    module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    return getattr(module, short)


@functools.cache
def _pb() -> Any:
    """The Foxglove protobuf classes used here, as one namespace."""
    from types import SimpleNamespace

    from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.Point3_pb2 import Point3
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
    from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
    from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
    from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from google.protobuf.timestamp_pb2 import Timestamp

    return SimpleNamespace(**{c.__name__: c for c in (
        ArrowPrimitive, Color, LinePrimitive, Point3, Pose, PoseInFrame, Quaternion,
        SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive, TextPrimitive,
        Vector3, Timestamp,
    )})  # fmt: skip


def _stamp(ns: int) -> Any:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return _pb().Timestamp(seconds=sec, nanos=nsec)


def _pose(position: Any, quat_xyzw: Any) -> Any:
    pb = _pb()
    p, q = [float(v) for v in position], [float(v) for v in quat_xyzw]
    return pb.Pose(
        position=pb.Vector3(x=p[0], y=p[1], z=p[2]),
        orientation=pb.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def _color(rgb: Any, alpha: float = 1.0) -> Any:
    return _pb().Color(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))


def _pose_in_frame(stamp: int, frame: str, x: Any, quat_xyzw: Any) -> Any:
    return _pb().PoseInFrame(timestamp=_stamp(stamp), frame_id=frame, pose=_pose(x, quat_xyzw))


def _label(text: str, position: Any) -> Any:
    pb = _pb()
    return pb.TextPrimitive(
        pose=_pose(position, (0.0, 0.0, 0.0, 1.0)),
        billboard=True,
        font_size=14.0,
        scale_invariant=True,
        color=_color((1.0, 1.0, 1.0)),
        text=text,
    )


@dataclass(frozen=True)
class _Ellipsoid:
    """One ellipsoid entity at every logged step (m steps), as plain Python numbers.

    Attributes:
        name: the entity id; center, top: (m, 3) [m] its centre and its label's position;
        size: (m, 3) [m] its diameters; quat: (m, 4) x y z w; rgb: (m, 3); text: (m,).
    """

    name: str
    center: list[list[float]]
    top: list[list[float]]
    size: list[list[float]]
    quat: list[list[float]]
    rgb: list[tuple[float, float, float]]
    text: list[str]


def _ellipsoids(run: RunLog, ok: np.ndarray) -> tuple[_Ellipsoid, _Ellipsoid]:
    """The K ellipsoid at the tool and the D ellipsoid beside it (``LogStyle``), at the
    steps ``ok`` (m,) (the others get NaN numbers and are not drawn)."""
    st = run.style
    out = []
    for name, mats, size, offset, unit in (
        ("stiffness", run.K, st.k_size, (0.0, 0.0, 0.0), "N/m"),
        ("damping", run.D, st.d_size, st.d_offset, "N s/m"),
    ):
        s = np.full((len(ok), 3), np.nan)
        rot = np.full((len(ok), 3, 3), np.nan)
        s[ok], rot[ok] = ellipsoid_frames(mats[ok])
        center = run.x + np.asarray(offset) if name == "damping" else run.x
        top = center + np.column_stack(
            [np.zeros(len(ok)), np.zeros(len(ok)), 0.5 * size * np.maximum(s[:, -1], 0.0) + 0.04]
        )
        if name == "stiffness":
            rgb = [viridis(unit_interval(v, *run.stiffness_range)) for v in s[:, 0].tolist()]
        else:
            rgb = [(0.55, 0.6, 0.7)] * len(ok)
        head = f"{name[0].upper()} [{unit}]: "
        quat = np.full((len(ok), 4), np.nan)
        quat[ok] = matrices_to_quats_xyzw(rot[ok])
        out.append(
            _Ellipsoid(
                name=name,
                center=center.tolist(),
                top=top.tolist(),
                size=(np.maximum(s, 0.0) * size).tolist(),
                quat=quat.tolist(),
                rgb=rgb,
                text=[head + " / ".join(f"{v:.1f}" for v in row) for row in s.tolist()],
            )
        )
    return out[0], out[1]


def _visual_steps(run: RunLog, stamps: np.ndarray) -> Iterator[tuple[bytes, bytes, bytes]]:
    """Per logged step, the encoded /ee/pose, /ee/reference and /stiffness messages.

    Each is one message object refilled at every step (``_Refill``): every field it has is
    set at every step, so it serialises as a message built afresh (:func:`_pose_in_frame`,
    :func:`_impedance_update`) would, four times faster. A step with a non-finite K, D
    or x deletes the ellipsoids instead."""
    x, quat, x_ref = run.x.tolist(), run.quat.tolist(), run.x_ref.tolist()
    quat_ref = [float(v) for v in run.quat_ref]
    ok = np.all(np.isfinite(run.K), axis=(1, 2)) & np.all(np.isfinite(run.D), axis=(1, 2))
    ok &= np.all(np.isfinite(run.x), axis=1)
    shapes = _ellipsoids(run, ok)
    refill = _Refill(run, shapes)
    for i, (stamp, drawn) in enumerate(zip(stamps.tolist(), ok.tolist(), strict=True)):
        sec, nsec = divmod(stamp, 1_000_000_000)
        yield (
            refill.pose(sec, nsec, x[i], quat[i]),
            refill.pose(sec, nsec, x_ref[i], quat_ref),
            refill.impedance(sec, nsec, i)
            if drawn
            else _pb_bytes(_impedance_update(run, (), i, stamp)),
        )


class _Refill:
    """A foxglove.PoseInFrame and the /stiffness foxglove.SceneUpdate, refilled per step."""

    def __init__(self, run: RunLog, shapes: tuple[_Ellipsoid, ...]) -> None:
        pb = _pb()
        self._pose = pb.PoseInFrame(frame_id=run.root_frame)
        self._shapes = shapes
        self._update = pb.SceneUpdate()
        for e in shapes:
            entity = self._update.entities.add(frame_id=run.root_frame, id=e.name)
            entity.spheres.add().color.a = float(run.style.alpha)
            label = entity.texts.add()
            label.CopyFrom(_label("", (0.0, 0.0, 0.0)))

    @staticmethod
    def _set(msg: Any, names: str, values: Any) -> None:
        for name, value in zip(names, values, strict=True):
            setattr(msg, name, value)

    def pose(self, sec: int, nsec: int, x: list[float], quat: list[float]) -> bytes:
        """The PoseInFrame at a stamp (sec, nsec) of position x [m] and orientation x y z w."""
        m = self._pose
        m.timestamp.seconds, m.timestamp.nanos = sec, nsec
        self._set(m.pose.position, "xyz", x)
        self._set(m.pose.orientation, "xyzw", quat)
        return _pb_bytes(m)

    def impedance(self, sec: int, nsec: int, i: int) -> bytes:
        """The ellipsoids of step i at the stamp (sec, nsec) (as :func:`_impedance_update`)."""
        for entity, e in zip(self._update.entities, self._shapes, strict=True):
            entity.timestamp.seconds, entity.timestamp.nanos = sec, nsec
            sphere, label = entity.spheres[0], entity.texts[0]
            self._set(sphere.pose.position, "xyz", e.center[i])
            self._set(sphere.pose.orientation, "xyzw", e.quat[i])
            self._set(sphere.size, "xyz", e.size[i])
            self._set(sphere.color, "rgb", e.rgb[i])
            self._set(label.pose.position, "xyz", e.top[i])
            label.text = e.text[i]
        return _pb_bytes(self._update)


def _impedance_update(run: RunLog, shapes: tuple[_Ellipsoid, ...], i: int, stamp: int) -> Any:
    """The ellipsoids ``shapes`` at step i with their eigenvalues; none: delete them all (a
    non-finite step)."""
    pb = _pb()
    if not shapes:
        return pb.SceneUpdate(
            deletions=[pb.SceneEntityDeletion(timestamp=_stamp(stamp), type=1)]  # ALL
        )
    alpha = run.style.alpha
    entities = []
    for e in shapes:
        size = e.size[i]
        sphere = pb.SpherePrimitive(
            pose=_pose(e.center[i], e.quat[i]),
            size=pb.Vector3(x=size[0], y=size[1], z=size[2]),
            color=_color(e.rgb[i], alpha),
        )
        entities.append(
            pb.SceneEntity(
                timestamp=_stamp(stamp),
                frame_id=run.root_frame,
                id=e.name,
                spheres=[sphere],
                texts=[_label(e.text[i], e.top[i])],
            )
        )
    return pb.SceneUpdate(entities=entities)


def _reference_path(run: RunLog, stamp: int) -> Any:
    """The reference path as a line strip and the goal as a small sphere."""
    pb = _pb()
    finite = run.x_ref[np.all(np.isfinite(run.x_ref), axis=1)]
    line = pb.LinePrimitive(
        type=0,  # LINE_STRIP
        pose=_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
        thickness=3.0,
        scale_invariant=True,
        points=[pb.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in finite],
        color=_color((0.15, 0.35, 0.95)),
    )
    goal = pb.SpherePrimitive(
        pose=_pose(run.goal, (0.0, 0.0, 0.0, 1.0)),
        size=pb.Vector3(x=0.03, y=0.03, z=0.03),
        color=_color((0.1, 0.8, 0.2)),
    )
    entity = pb.SceneEntity(
        timestamp=_stamp(stamp),
        frame_id=run.root_frame,
        id="reference_path",
        lines=[line],
        spheres=[goal],
    )
    return pb.SceneUpdate(entities=[entity])


def _force_update(run: RunLog, e: int) -> Any:
    """The arrow of force sample ``e`` (ending where it acts), or its deletion."""
    pb = _pb()
    stamp = int(stamps_ns(run.force_t[e : e + 1], run.start_time_ns)[0])
    ident = f"force{int(run.force_id[e])}"
    f = run.force[e]
    mag = float(np.linalg.norm(f))
    if mag == 0.0:
        deletion = pb.SceneEntityDeletion(timestamp=_stamp(stamp), type=0, id=ident)  # MATCHING_ID
        return pb.SceneUpdate(deletions=[deletion])
    length = mag * run.style.force_length
    tail = run.force_at[e] - length * f / mag
    arrow = pb.ArrowPrimitive(
        pose=_pose(tail, x_axis_to(f)),
        shaft_length=0.75 * length,
        shaft_diameter=0.012,
        head_length=0.25 * length,
        head_diameter=0.03,
        color=_color((0.9, 0.1, 0.1)),
    )
    text = _label(f"{mag:.1f} N", tail + np.array([0.0, 0.0, 0.05]))
    entity = pb.SceneEntity(
        timestamp=_stamp(stamp), frame_id=run.root_frame, id=ident, arrows=[arrow], texts=[text]
    )
    return pb.SceneUpdate(entities=[entity])
