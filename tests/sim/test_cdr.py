"""The run log's CDR encoder against mcap-ros2-support's encoder (byte for byte) and its
decoder (the one its MCAP reader uses)."""

from __future__ import annotations

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from vilcli.sim.cdr import joint_state_layout, stamp_columns, tf_layout
from vilcli.sim.runlog import ROS2_MSGDEFS

STAMPS = np.array([0, 1, 10**9 + 5, 1_415_782_800 * 10**9 + 123, (2**31 - 1) * 10**9 + 999_999_999])


def _time(ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, "nanosec": nsec}


def _reference(name: str) -> object:
    return serialize_dynamic(name, ROS2_MSGDEFS[name])[name]


def test_tf_messages_are_the_reference_encoders_bytes() -> None:
    rng = np.random.default_rng(0)
    parents, children = ("world", "link1", "lnk"), ("link1", "lnk", "a_longer_child")
    m = len(STAMPS)
    tr, rot = rng.normal(size=(m, 3, 3)), rng.normal(size=(m, 3, 4))
    tr[0, 0, 0], rot[1, 2, 3] = np.nan, -0.0
    cols = stamp_columns(STAMPS)
    for j in range(3):
        cols[f"t{j}"], cols[f"r{j}"] = tr[:, j], rot[:, j]
    rows = tf_layout(parents, children).encode(m, cols)
    encode = _reference("tf2_msgs/msg/TFMessage")
    for i in range(m):
        msg = {
            "transforms": [
                {
                    "header": {"stamp": _time(STAMPS[i]), "frame_id": p},
                    "child_frame_id": c,
                    "transform": {
                        "translation": dict(zip("xyz", map(float, tr[i, j]), strict=True)),
                        "rotation": dict(zip("xyzw", map(float, rot[i, j]), strict=True)),
                    },
                }
                for j, (p, c) in enumerate(zip(parents, children, strict=True))
            ]
        }
        assert rows[i].tobytes() == encode(msg)  # type: ignore[operator]


def test_joint_states_decode_with_the_official_decoder() -> None:
    rng = np.random.default_rng(1)
    names = tuple(f"joint_{k}" for k in range(1, 8))
    m = len(STAMPS)
    q, qd, tau = rng.normal(size=(m, 7)), rng.normal(size=(m, 7)), rng.normal(size=(m, 7))
    cols = dict(stamp_columns(STAMPS), position=q, velocity=qd, effort=tau)
    rows = joint_state_layout(names).encode(m, cols)
    encode = _reference("sensor_msgs/msg/JointState")
    name = "sensor_msgs/msg/JointState"
    decode = generate_dynamic(name, ROS2_MSGDEFS[name])[name]
    for i in range(m):
        msg = {
            "header": {"stamp": _time(STAMPS[i]), "frame_id": ""},
            "name": list(names),
            "position": q[i].tolist(),
            "velocity": qd[i].tolist(),
            "effort": tau[i].tolist(),
        }
        assert rows[i].tobytes() == encode(msg)  # type: ignore[operator]
        back = decode(rows[i].tobytes())
        assert list(back.name) == list(names)
        assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == STAMPS[i]
        np.testing.assert_array_equal(back.position, q[i])
        np.testing.assert_array_equal(back.effort, tau[i])


def test_stamps_beyond_ros_time_are_refused() -> None:
    with pytest.raises(ValueError, match="2038"):
        stamp_columns(np.array([2**31 * 10**9]))
