"""The run log: a real short simulation written as MCAP and read back with the official
readers (mcap.reader with the ROS 2 and protobuf decoder factories)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from vilcli.sim.arm import load_arm
from vilcli.sim.runlog import LogStyle, decimation_indices, run_log_from_sim, write_run_log
from vilcli.sim.runner import SimResult, simulate
from vilcli.sim.scenario import Disturbance, Scenario
from vilcli.sim.standins import PAPER_GOAL, PAPER_START, linear_ds
from vilcli.sim.urdf import urdf_from_mjcf

START_NS = 1_712_345_678_900_000_000  # 2024-04-05T19:34:38.9Z
DURATION = 0.5
EVERY = 10
IMPULSE_AT, IMPULSE_FOR = 0.2, 0.005
GOAL = np.array(PAPER_GOAL)
HASHES = {"scenario_sha256": "1" * 64, "model_sha256": "2" * 64, "stiffness_sha256": "3" * 64}
EXPECTED = {
    "/robot_description": ("std_msgs/msg/String", "ros2msg", "cdr"),
    "/tf_static": ("tf2_msgs/msg/TFMessage", "ros2msg", "cdr"),
    "/tf": ("tf2_msgs/msg/TFMessage", "ros2msg", "cdr"),
    "/joint_states": ("sensor_msgs/msg/JointState", "ros2msg", "cdr"),
    "/ee/pose": ("foxglove.PoseInFrame", "protobuf", "protobuf"),
    "/ee/reference": ("foxglove.PoseInFrame", "protobuf", "protobuf"),
    "/stiffness": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
    "/reference_path": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
    "/external_force": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
}


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def anisotropic_stiffness(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K = R diag(50, 150, 300) R^T, R turning with x (so the ellipsoid's frame matters)."""
    r = axis_rotation(np.array([1.0, 2.0, 3.0]), 4.0 * float(x[1]))
    s = np.array([50.0, 150.0, 300.0]) * (1.0 + float(np.linalg.norm(x - GOAL)))
    return r @ np.diag(s) @ r.T, r @ np.diag(2.0 * np.sqrt(s)) @ r.T


def quat_matrix(q: Any) -> np.ndarray:
    """Rotation of a quaternion with fields x y z w (a decoded message)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def vec(v: Any) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


@pytest.fixture(scope="module")
def run() -> SimResult:
    scenario = Scenario(
        start=PAPER_START,
        duration=DURATION,
        disturbances=(Disturbance(start=IMPULSE_AT, duration=IMPULSE_FOR, force=(20.0, 0, 0)),),
        name="runlog-test",
    )
    return simulate(linear_ds(GOAL), anisotropic_stiffness, scenario, goal=GOAL)


@pytest.fixture(scope="module")
def written(run: SimResult, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    log = run_log_from_sim(run, start_time_ns=START_NS, **HASHES, every=EVERY)
    path = tmp_path_factory.mktemp("runlog") / "run.mcap"
    counts = write_run_log(path, log)
    return {"log": log, "path": path, "counts": counts, **read_back(path)}


def read_back(path: Path) -> dict[str, Any]:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
    from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

    messages: dict[str, list[tuple[Any, Any]]] = {}
    with path.open("rb") as fh:
        reader = make_reader(
            fh, decoder_factories=[Ros2Decoders(), ProtobufDecoders()], validate_crcs=True
        )
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            messages.setdefault(channel.topic, []).append((message, decoded))
    return {"summary": summary, "metadata": metadata, "messages": messages}


def test_every_channel_with_its_schema_and_count(written: dict[str, Any]) -> None:
    summary = written["summary"]
    steps = len(decimation_indices(round(DURATION / 0.001), EVERY))
    assert steps == 51  # 100 Hz over 0.5 s, plus the last step
    got = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas[ch.schema_id]
        got[ch.topic] = (schema.name, schema.encoding, ch.message_encoding)
        assert summary.statistics.channel_message_counts[cid] == written["counts"][ch.topic]
    assert got == EXPECTED
    once = {"/robot_description", "/tf_static", "/reference_path"}
    want = {t: 1 if t in once else steps for t in EXPECTED}
    want["/external_force"] = 2  # the arrow at 0.2 s, its deletion at 0.205 s
    assert written["counts"] == want
    assert {t: len(v) for t, v in written["messages"].items()} == want


def test_stamps_share_one_time_base_from_the_start_time(written: dict[str, Any]) -> None:
    end = START_NS + round((round(DURATION / 0.001) - 1) * 1e6)
    for topic, rows in written["messages"].items():
        for message, decoded in rows:
            assert START_NS <= message.log_time <= end, topic
            assert message.publish_time == message.log_time
            stamp = header_stamp(topic, decoded)
            if stamp is not None:
                assert stamp == message.log_time, topic
        assert rows[0][0].log_time == (
            START_NS + round(IMPULSE_AT * 1e9) if topic == "/external_force" else START_NS
        )
    assert written["summary"].statistics.message_start_time == START_NS


def header_stamp(topic: str, msg: Any) -> int | None:
    if topic in ("/tf", "/tf_static"):
        stamps = {(t.header.stamp.sec, t.header.stamp.nanosec) for t in msg.transforms}
        assert len(stamps) == 1
        sec, nsec = stamps.pop()
        return sec * 1_000_000_000 + nsec
    if topic == "/joint_states":
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    if topic in ("/ee/pose", "/ee/reference"):
        return msg.timestamp.seconds * 1_000_000_000 + msg.timestamp.nanos
    if topic in ("/stiffness", "/reference_path", "/external_force"):
        items = [*msg.entities, *msg.deletions]
        stamps = {e.timestamp.seconds * 1_000_000_000 + e.timestamp.nanos for e in items}
        assert len(stamps) == 1
        return stamps.pop()
    return None


def test_the_tf_tree_poses_every_link_as_mujoco_does(
    run: SimResult, written: dict[str, Any]
) -> None:
    arm = load_arm()
    model = arm.model
    data = mujoco.MjData(model)
    (static,) = [d for _, d in written["messages"]["/tf_static"]]
    fixed = {(t.header.frame_id, t.child_frame_id): t.transform for t in static.transforms}
    assert set(fixed) == {("world", "base"), ("link7", "ee")}
    idx = decimation_indices(len(run.t), EVERY)
    links = [f"link{i}" for i in range(1, 8)]
    for k, (_, msg) in zip(idx, written["messages"]["/tf"], strict=True):
        assert [t.child_frame_id for t in msg.transforms] == links  # every moving link
        pose = {"world": np.eye(4)}
        edges = {(t.header.frame_id, t.child_frame_id): t.transform for t in msg.transforms}
        edges.update(fixed)
        for parent, child in [
            ("world", "base"),
            *zip(["base", *links[:-1]], links, strict=True),
            ("link7", "ee"),
        ]:
            tr = edges[(parent, child)]
            t = np.eye(4)
            t[:3, :3], t[:3, 3] = quat_matrix(tr.rotation), vec(tr.translation)
            pose[child] = pose[parent] @ t
        data.qpos[:] = run.q[k]
        mujoco.mj_kinematics(model, data)
        for b, name in enumerate(arm.body_names):
            np.testing.assert_allclose(pose[name][:3, 3], data.xpos[b], atol=1e-9)
            np.testing.assert_allclose(pose[name][:3, :3], data.xmat[b].reshape(3, 3), atol=1e-9)
        np.testing.assert_allclose(pose["ee"][:3, 3], run.x[k], atol=1e-9)


def test_robot_description_joint_states_and_poses(run: SimResult, written: dict[str, Any]) -> None:
    msgs = written["messages"]
    (desc,) = [d for _, d in msgs["/robot_description"]]
    assert desc.data == urdf_from_mjcf(load_arm().model)
    idx = decimation_indices(len(run.t), EVERY)
    joints = [d for _, d in msgs["/joint_states"]]
    assert all(list(j.name) == [f"j{i}" for i in range(1, 8)] for j in joints)
    np.testing.assert_array_equal([j.position for j in joints], run.q[idx])
    np.testing.assert_array_equal([j.velocity for j in joints], run.qdot[idx])
    np.testing.assert_array_equal([j.effort for j in joints], run.tau[idx])
    poses = [d for _, d in msgs["/ee/pose"]]
    assert {p.frame_id for p in poses} == {"world"}
    np.testing.assert_array_equal([vec(p.pose.position) for p in poses], run.x[idx])
    quats = [
        [p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w]
        for p in poses
    ]
    np.testing.assert_array_equal(quats, run.quat[idx])
    refs = [d for _, d in msgs["/ee/reference"]]
    np.testing.assert_array_equal([vec(p.pose.position) for p in refs], run.x_ref[idx])
    (path,) = [d for _, d in msgs["/reference_path"]]
    (entity,) = path.entities
    assert entity.frame_id == "world" and entity.lines[0].type == 0  # LINE_STRIP
    np.testing.assert_array_equal([vec(p) for p in entity.lines[0].points], run.x_ref[idx])
    np.testing.assert_array_equal(vec(entity.spheres[0].pose.position), GOAL)


def test_the_ellipsoids_are_k_and_d_along_their_eigenvectors(
    run: SimResult, written: dict[str, Any]
) -> None:
    style = LogStyle()
    idx = decimation_indices(len(run.t), EVERY)
    k_all = run.K[idx]
    lo = min(np.linalg.eigvalsh(k)[0] for k in k_all)
    hi = max(np.linalg.eigvalsh(k)[-1] for k in k_all)
    colours = []
    for k, (_, msg) in zip(idx, written["messages"]["/stiffness"], strict=True):
        ents = {e.id: e for e in msg.entities}
        assert set(ents) == {"stiffness", "damping"}
        s, e = np.linalg.eigh(run.K[k])
        d_want = e @ np.diag(2.0 * np.sqrt(s)) @ e.T  # the paper's damping rule
        for name, want, size, centre in (
            ("stiffness", run.K[k], style.k_size, run.x[k]),
            ("damping", d_want, style.d_size, run.x[k] + np.array(style.d_offset)),
        ):
            (sphere,) = ents[name].spheres
            r = quat_matrix(sphere.pose.orientation)
            assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)
            axes = vec(sphere.size) / size  # diameters back to eigenvalues
            np.testing.assert_allclose(np.sort(axes), np.linalg.eigvalsh(want), rtol=1e-12)
            np.testing.assert_allclose(
                r @ np.diag(axes) @ r.T, want, rtol=0, atol=1e-9 * want.max()
            )
            np.testing.assert_allclose(vec(sphere.pose.position), centre, atol=1e-15)
        colours.append((np.linalg.eigvalsh(run.K[k])[0], ents["stiffness"].spheres[0].color))
    # colour by the smallest eigenvalue: the most compliant step is the darkest
    u = [(lam - lo) / (hi - lo) for lam, _ in colours]
    darkest = min(range(len(colours)), key=lambda i: colours[i][1].r + colours[i][1].g)
    assert u[darkest] == min(u)
    brightest = max(range(len(colours)), key=lambda i: colours[i][1].g)
    assert u[brightest] == max(u)


def test_the_impulse_is_an_arrow_while_it_acts(run: SimResult, written: dict[str, Any]) -> None:
    (on, msg_on), (off, msg_off) = written["messages"]["/external_force"]
    assert on.log_time == START_NS + round(IMPULSE_AT * 1e9)
    assert off.log_time == START_NS + round((IMPULSE_AT + IMPULSE_FOR) * 1e9)
    (entity,) = msg_on.entities
    (arrow,) = entity.arrows
    direction = quat_matrix(arrow.pose.orientation)[:, 0]  # an arrow points along its +x
    np.testing.assert_allclose(direction, [1.0, 0.0, 0.0], atol=1e-12)
    length = arrow.shaft_length + arrow.head_length
    assert length == pytest.approx(20.0 * LogStyle().force_length, rel=1e-12)
    # it ends at link7's centre of mass, where MuJoCo applies the force
    arm = load_arm()
    data = mujoco.MjData(arm.model)
    data.qpos[:] = run.q[round(IMPULSE_AT / 0.001)]
    mujoco.mj_kinematics(arm.model, data)
    tip = vec(arrow.pose.position) + length * direction
    np.testing.assert_allclose(tip, data.xipos[arm.body_id("link7")], atol=1e-12)
    assert not msg_off.entities
    assert [(d.type, d.id) for d in msg_off.deletions] == [(0, entity.id)]  # MATCHING_ID


def test_metadata_records(written: dict[str, Any]) -> None:
    meta = written["metadata"]
    assert set(meta) == {"vil.run", "vil.visualisation"}
    rec = meta["vil.run"]
    for key, value in HASHES.items():
        assert rec[key] == value
    assert rec["scenario"] == "runlog-test" and rec["status"] == "ok"
    assert rec["start_time_ns"] == str(START_NS) and rec["every"] == str(EVERY)
    assert set(meta["vil.visualisation"]) == {
        "stiffness_ellipsoid",
        "stiffness_colour",
        "damping_ellipsoid",
        "force_arrow",
    }


def test_same_run_same_bytes(run: SimResult, written: dict[str, Any], tmp_path: Path) -> None:
    again = run_log_from_sim(run, start_time_ns=START_NS, **HASHES, every=EVERY)
    write_run_log(tmp_path / "again.mcap", again)
    assert (tmp_path / "again.mcap").read_bytes() == written["path"].read_bytes()
    later = run_log_from_sim(run, start_time_ns=START_NS + 1, **HASHES, every=EVERY)
    write_run_log(tmp_path / "later.mcap", later)
    assert (tmp_path / "later.mcap").read_bytes() != written["path"].read_bytes()


def test_a_log_with_wrong_shapes_is_refused(written: dict[str, Any]) -> None:
    import dataclasses

    log = written["log"]
    with pytest.raises(ValueError, match=r"RunLog.K must have shape \(51, 3, 3\)"):
        dataclasses.replace(log, K=log.K[:-1])


def test_importing_the_modules_loads_no_heavy_library() -> None:
    import subprocess
    import sys

    code = (
        "import sys, vilcli.sim.runlog, vilcli.sim.urdf, vilcli.sim.scene, vilcli.sim.video; "
        "heavy = ('mujoco', 'mcap', 'mcap_ros2', 'mcap_protobuf', 'foxglove_schemas_protobuf', "
        "'imageio_ffmpeg', 'scipy'); bad = [m for m in heavy if m in sys.modules]; "
        "print(bad); sys.exit(bool(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_refilled_messages_are_those_built_afresh(written: dict[str, Any]) -> None:
    """The per-step Foxglove messages (one object refilled per step) serialise as the same
    messages built afresh at every step, a non-finite step included."""
    import dataclasses

    from vilcli.sim import runlog

    log = written["log"]
    k = log.K.copy()
    k[7] = np.nan  # a step whose ellipsoids are deleted
    log = dataclasses.replace(log, K=k, D=np.where(np.isnan(k), k, log.D))
    stamps = runlog.stamps_ns(log.t, log.start_time_ns)
    ok = np.all(np.isfinite(log.K), axis=(1, 2))
    shapes = runlog._ellipsoids(log, ok)
    got = list(runlog._visual_steps(log, stamps))
    for i, stamp in enumerate(stamps.tolist()):
        fresh = (
            runlog._pose_in_frame(stamp, log.root_frame, log.x[i], log.quat[i]),
            runlog._pose_in_frame(stamp, log.root_frame, log.x_ref[i], log.quat_ref),
            runlog._impedance_update(log, shapes if ok[i] else (), i, stamp),
        )
        assert got[i] == tuple(m.SerializeToString(deterministic=True) for m in fresh)
