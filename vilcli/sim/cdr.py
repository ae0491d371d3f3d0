"""CDR encoding of the run log's ROS 2 messages, every logged step at once.

A message whose strings and sequence lengths are the same at every step (the link names
of ``/tf``, the joint names of ``/joint_states``) has the same byte layout at every step:
only the numbers change. :class:`CdrLayout` lays such a message out once (little-endian
CDR as ROS 2 writes it: the 4-byte encapsulation header ``00 01 00 00``, then each value
aligned to its size, at most 8 bytes, counted from the end of that header; a string is
its uint32 length including the terminating NUL, its UTF-8 bytes and the NUL; a sequence
its uint32 count and its elements) and :meth:`CdrLayout.encode` fills the numbers of all
m steps into an (m, size) byte array with numpy. Row i is byte for byte what an
element-by-element CDR writer produces for step i (the tests check it against
mcap-ros2-support's encoder, and read it back with its decoder).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: numpy dtypes of the value slots, by CDR type name.
_DTYPES: dict[str, np.dtype[Any]] = {
    "int32": np.dtype("<i4"),
    "uint32": np.dtype("<u4"),
    "float64": np.dtype("<f8"),
}


@dataclass
class CdrLayout:
    """The byte layout of one message: constant bytes and named value slots.

    Build it in field order with :meth:`u32` (a constant count), :meth:`string` (a
    constant string) and :meth:`value` (a number that changes per step, under a column
    name; a name used twice is written at both places).
    """

    _bytes: bytearray = field(default_factory=lambda: bytearray(b"\x00\x01\x00\x00"))
    _slots: list[tuple[str, int, np.dtype[Any]]] = field(default_factory=list)

    @property
    def size(self) -> int:
        """Bytes per message, header included."""
        return len(self._bytes)

    def _align(self, size: int) -> None:
        pad = -(len(self._bytes) - 4) % size
        self._bytes.extend(b"\x00" * pad)

    def u32(self, value: int) -> None:
        """A constant uint32 (a sequence's count)."""
        self._align(4)
        self._bytes.extend(int(value).to_bytes(4, "little"))

    def string(self, text: str) -> None:
        """A constant string."""
        data = text.encode("utf-8")
        self.u32(len(data) + 1)
        self._bytes.extend(data + b"\x00")

    def value(self, column: str, kind: str) -> None:
        """A number of type ``kind`` (int32, uint32 or float64) from column ``column``."""
        dtype = _DTYPES[kind]
        self._align(dtype.itemsize)
        self._slots.append((column, len(self._bytes), dtype))
        self._bytes.extend(b"\x00" * dtype.itemsize)

    def encode(self, m: int, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """(m, size) uint8: the message of each of m steps.

        ``columns`` maps each column name to its m values, (m,); a name given as (m, k)
        is used for the slots named ``name[0]`` .. ``name[k-1]``.
        """
        out = np.empty((m, self.size), dtype=np.uint8)
        out[:] = np.frombuffer(bytes(self._bytes), dtype=np.uint8)
        for column, offset, dtype in self._slots:
            values = _column(columns, column)
            out[:, offset : offset + dtype.itemsize] = (
                np.ascontiguousarray(values, dtype=dtype).reshape(m, 1).view(np.uint8)
            )
        return out


def _column(columns: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    if name in columns:
        return np.asarray(columns[name])
    base, _, rest = name.partition("[")
    return np.asarray(columns[base])[:, int(rest.rstrip("]"))]


def stamp_columns(stamps: np.ndarray) -> dict[str, np.ndarray]:
    """``sec`` (int32) and ``nanosec`` (uint32) columns of int64 stamps [ns]."""
    sec, nsec = np.divmod(np.asarray(stamps, dtype=np.int64), 1_000_000_000)
    if sec.size and (sec.min() < -(2**31) or sec.max() >= 2**31):
        raise ValueError("stamps beyond 2038-01-19: ROS 2 time's seconds are an int32")
    return {"sec": sec, "nanosec": nsec}


def _header(layout: CdrLayout, frame_id: str) -> None:
    """std_msgs/Header: builtin_interfaces/Time stamp (sec, nanosec), frame_id."""
    layout.value("sec", "int32")
    layout.value("nanosec", "uint32")
    layout.string(frame_id)


def tf_layout(parents: tuple[str, ...], children: tuple[str, ...]) -> CdrLayout:
    """tf2_msgs/TFMessage of len(parents) transforms: columns sec, nanosec, and per
    transform j ``t{j}`` (3: translation x y z) and ``r{j}`` (4: rotation x y z w)."""
    layout = CdrLayout()
    layout.u32(len(parents))
    for j, (parent, child) in enumerate(zip(parents, children, strict=True)):
        _header(layout, parent)
        layout.string(child)
        for k in range(3):
            layout.value(f"t{j}[{k}]", "float64")
        for k in range(4):
            layout.value(f"r{j}[{k}]", "float64")
    return layout


def joint_state_layout(names: tuple[str, ...], frame_id: str = "") -> CdrLayout:
    """sensor_msgs/JointState of the joints ``names``: columns sec, nanosec, position,
    velocity and effort (each (m, n))."""
    layout = CdrLayout()
    _header(layout, frame_id)
    layout.u32(len(names))
    for name in names:
        layout.string(name)
    for column in ("position", "velocity", "effort"):
        layout.u32(len(names))
        for k in range(len(names)):
            layout.value(f"{column}[{k}]", "float64")
    return layout
