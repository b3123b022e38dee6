"""Messages of the 1 kHz path as CDR bytes, and their checks.

rclpy converts every message between Python objects and C structs field by field, which costs
a 1 kHz loop more than its numerics (``maglev bench`` compares the two rings). The loop's own
arrays and poses are written and read as their CDR bytes instead (``publish(bytes)``,
``raw=True`` subscriptions). The bytes are what ``rclpy.serialization.serialize_message`` gives
(the same length and bytes; the alignment padding, which rclpy leaves uninitialised, is zero
here: tests/unit/test_cdr.py), so nothing changes on the wire: any ROS tool sees ordinary
messages. Orientation leaves the project's (w, x, y, z) order here, at the message boundary, as
ROS's (x, y, z, w).
"""

from __future__ import annotations

import math
import struct
import sys
from typing import Optional

import numpy as np
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from maglev_description import kinematics
from maglev_ros.contract import FRAME_ID

def array_msg(values, label: str) -> Float64MultiArray:
    """Float64MultiArray of ``values`` with one labelled dimension."""
    msg = Float64MultiArray()
    data = [float(v) for v in values]
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(data), stride=len(data))]
    msg.data = data
    return msg

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
_U32 = {True: struct.Struct("<I"), False: struct.Struct(">I")}


def _byte_order(raw: bytes, what: str) -> str:
    """The struct byte order ("<" or ">") of the CDR bytes of a ``what``, from their
    encapsulation header (plain CDR, little or big endian); ValueError for any other header or
    too few bytes."""
    if len(raw) < 4:
        raise ValueError(f"not a {what}: {len(raw)} bytes, too few for a CDR header")
    if raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError(f"not a {what}: unknown CDR encapsulation {bytes(raw[:2]).hex()}")
    return "<" if raw[1] == 1 else ">"


def _pad(offset: int, align: int) -> int:
    """Padding before a field at ``offset`` (from the start, encapsulation included): CDR aligns
    relative to the end of the 4-byte encapsulation header."""
    return -(offset - 4) % align


def cdr_string(text: str) -> bytes:
    """A little-endian CDR string (length with the NUL, bytes, NUL), as it appears at a 4-aligned
    offset of a message."""
    data = text.encode() + b"\x00"
    return struct.pack("<I", len(data)) + data


class ArrayMessage:
    """A Float64MultiArray with one labelled dimension, for 1 kHz publishing: ``encode`` gives
    its CDR bytes (publish those)."""

    def __init__(self, label: str, size: int):
        self.size = size
        head = _CDR_LE + struct.pack("<I", 1)  # one dimension
        head += cdr_string(label)
        head += b"\x00" * _pad(len(head), 4) + struct.pack("<III", size, size, 0)  # data_offset 0
        head += struct.pack("<I", size)
        head += b"\x00" * _pad(len(head), 8)
        self._head = head
        self._pack = struct.Struct(f"<{size}d").pack
        self._unpack = struct.Struct(f"<{size}d").unpack_from

    @property
    def head(self) -> np.ndarray:
        """The bytes before the values (uint8, a copy), for compiled code
        (``maglev_ros.cdr_compiled``)."""
        return np.frombuffer(self._head, dtype=np.uint8).copy()

    def matches(self, raw: bytes) -> bool:
        """Whether ``raw`` has exactly this message's layout (its values unread)."""
        return len(raw) == len(self._head) + 8 * self.size and raw.startswith(self._head)

    def buffer(self) -> np.ndarray:
        """A message's bytes to fill (uint8): the head, then zeros where the values go."""
        buf = np.zeros(len(self._head) + 8 * self.size, dtype=np.uint8)
        buf[:len(self._head)] = self.head
        return buf

    def encode(self, values) -> bytes:
        """The CDR bytes of the message with ``values`` (exactly ``size`` of them)."""
        return self._head + self._pack(*values)

    def values(self, raw: bytes) -> tuple:
        """The values of a CDR Float64MultiArray (``decode_array``'s); when ``raw`` has exactly
        this message's layout (label, size, little endian), read at the known offset."""
        if self.matches(raw):
            return self._unpack(raw, len(self._head))
        return decode_array(raw)[1]


def decode_array(raw: bytes):
    """(label of the first dimension or "", values) of a CDR Float64MultiArray; ValueError for
    bytes that are not one (truncated, unknown encapsulation)."""
    little = _byte_order(raw, "Float64MultiArray") == "<"
    try:
        u32 = _U32[little].unpack_from
        o = 4
        (ndim,) = u32(raw, o)
        o += 4
        label = ""
        for k in range(ndim):
            (n,) = u32(raw, o)
            if k == 0:
                label = raw[o + 4:o + 3 + n].decode(errors="replace")
            o += 4 + n
            o += _pad(o, 4) + 8  # size, stride
            if o > len(raw):
                raise ValueError("truncated layout")
        o += 4  # data_offset
        (count,) = u32(raw, o)
        o += 4
        o += _pad(o, 8)
        if o + 8 * count > len(raw):
            raise ValueError(f"truncated data ({count} values announced)")
        return label, struct.unpack_from(f"{'<' if little else '>'}{count}d", raw, o)
    except (struct.error, IndexError) as err:
        raise ValueError(f"not a Float64MultiArray: {err}") from None


def read_raw_array(raw: bytes, n: int, what: str, max_abs: Optional[float] = None,
                   layout: Optional[ArrayMessage] = None) -> list:
    """The n values of a CDR Float64MultiArray as floats, checked like :func:`read_array`;
    ``layout``: the message the publisher is expected to send (read fast when it does)."""
    try:
        vals = decode_array(raw)[1] if layout is None else layout.values(raw)
    except ValueError as err:
        raise ValueError(f"{what}: {err}") from None
    if len(vals) != n:
        raise ValueError(f"{what}: {len(vals)} values, expected {n}")
    limit = sys.float_info.max if max_abs is None else max_abs  # inf is refused either way
    # the sum is finite only if every value is (or all are finite and it overflowed: the loop
    # below then finds none to refuse)
    if math.isfinite(sum(vals)) and max(map(abs, vals), default=0.0) <= limit:
        return list(vals)
    for k, v in enumerate(vals):
        if not -limit <= v <= limit:  # NaN fails every comparison
            if not math.isfinite(v):
                raise ValueError(f"{what}: non-finite value at index {k}")
            raise ValueError(f"{what}: value {v:g} at index {k} beyond +-{max_abs:g}")
    return list(vals)


_CLOCK = struct.Struct("<4siI")
_CDR_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian, no options


def encode_clock(ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``ns`` nanoseconds as CDR bytes (what serialize_message writes):
    the lockstep plant publishes one per step."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return _CLOCK.pack(_CDR_HEADER, sec, nsec)


class PoseEncoder:
    """CDR bytes of a PoseStamped (frame ``frame_id``) from [x, y, z, roll, pitch, yaw] and a
    stamp, for 1 kHz publishing."""

    def __init__(self, frame_id: str = FRAME_ID):
        frame = cdr_string(frame_id)  # at offset 12, after the stamp
        self._frame = frame + b"\x00" * _pad(12 + len(frame), 8)
        self._stamp = struct.Struct("<iI").pack
        self._pose = struct.Struct("<7d").pack

    def encode(self, pose6, sec: int, nanosec: int) -> bytes:
        qw, qx, qy, qz = kinematics.quaternion_from_rpy(pose6[3], pose6[4], pose6[5])
        return (_CDR_LE + self._stamp(sec, nanosec) + self._frame
                + self._pose(pose6[0], pose6[1], pose6[2], qx, qy, qz, qw))


def read_array(msg: Float64MultiArray, n: int, what: str,
               max_abs: Optional[float] = None) -> np.ndarray:
    """The n values of ``msg`` as floats; ValueError (saying why) for a wrong length, a non-finite
    value or one beyond ``max_abs``."""
    data = msg.data
    if len(data) != n:
        raise ValueError(f"{what}: {len(data)} values, expected {n}")
    a = np.array(data, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: non-finite value at index {int(np.argmin(np.isfinite(a)))}")
    if max_abs is not None and np.abs(a).max() > max_abs:
        k = int(np.argmax(np.abs(a)))
        raise ValueError(f"{what}: value {a[k]:g} at index {k} beyond +-{max_abs:g}")
    return a


def pose_msg(pose6, stamp, frame_id: str = FRAME_ID) -> PoseStamped:
    """PoseStamped of [x, y, z, roll, pitch, yaw] relative to nominal."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    p = msg.pose.position
    p.x, p.y, p.z = float(pose6[0]), float(pose6[1]), float(pose6[2])
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = kinematics.quaternion_from_rpy(float(pose6[3]), float(pose6[4]),
                                                         float(pose6[5]))
    return msg


def read_pose(msg: PoseStamped) -> np.ndarray:
    """[x, y, z, roll, pitch, yaw] of a PoseStamped; ValueError for non-finite values or an
    orientation that is not a unit quaternion (|q| off 1 by more than 1e-3)."""
    p, o = msg.pose.position, msg.pose.orientation
    return _pose6((p.x, p.y, p.z, o.x, o.y, o.z, o.w))


def read_raw_stamp(raw: bytes) -> int:
    """The header stamp [ns] of a CDR message that begins with a std_msgs/Header (PoseStamped,
    Clock's time too), read from the bytes; ValueError for bytes too short to hold one or
    with an unknown encapsulation."""
    e = _byte_order(raw, "message with a header")
    try:
        sec, nsec = struct.unpack_from(e + "iI", raw, 4)
    except struct.error as err:
        raise ValueError(f"no header stamp: {err}") from None
    return sec * 1_000_000_000 + nsec


def read_raw_pose(raw: bytes) -> np.ndarray:
    """[x, y, z, roll, pitch, yaw] of a CDR PoseStamped, read from the bytes (no message object:
    a recorder's tap takes thousands a second; its stamp: :func:`read_raw_stamp`), checked as
    :func:`read_pose`; ValueError for bytes that are not one."""
    e = _byte_order(raw, "PoseStamped")
    try:
        (n,) = struct.unpack_from(e + "I", raw, 12)
        o = 16 + n
        o += _pad(o, 8)
        if n < 1 or o + 56 > len(raw):
            raise ValueError(f"{len(raw)} bytes, too few for a frame_id of {n} with a pose")
        vals = struct.unpack_from(e + "7d", raw, o)
    except struct.error as err:
        raise ValueError(f"not a PoseStamped: {err}") from None
    return _pose6(vals)


def _pose6(vals) -> np.ndarray:
    """[x, y, z, roll, pitch, yaw] of (x, y, z, qx, qy, qz, qw), checked as :func:`read_pose`."""
    if not all(math.isfinite(v) for v in vals):
        raise ValueError("pose: non-finite value")
    x, y, z, qx, qy, qz, qw = vals
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"pose: orientation is not a unit quaternion (|q| = {norm:g})")
    return np.array((x, y, z) + kinematics.rpy_from_quaternion(
        qw / norm, qx / norm, qy / norm, qz / norm))
