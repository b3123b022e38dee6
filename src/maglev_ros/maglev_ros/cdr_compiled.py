"""The 1 kHz path's fixed-layout arrays read and written inside compiled code.

A node's compiled cycle takes a message's CDR bytes (``numpy.frombuffer(raw, numpy.uint8)``)
and writes its answer's into a buffer, so that the values never pass through Python floats.
The layouts are ``maglev_ros.cdr.ArrayMessage``'s: a fixed head (encapsulation, the labelled
dimension, the count, the alignment padding), then the float64 values, little endian. The head
ends 4 bytes past a multiple of 8, so the values are copied byte by byte, never read through a
float64 view of the message's (unaligned) memory. The values' bytes are copied as they are: the
host is little endian, as the layouts (x86-64, arm64; rclpy writes little endian). No rclpy.
"""

from __future__ import annotations

import struct

import numpy as np
from numba import njit

from maglev_description import kinematics

_STAMP = struct.Struct("<iI")


@njit(cache=True)
def read_values(raw, head, limit, out):
    """Copy the float64 values of the message ``raw`` (uint8) into ``out`` (float64, the count
    its layout has); True if ``raw`` is the layout (exactly ``head`` then ``out.size`` values)
    and every value lies in [-limit, limit] (NaN does not). On False ``out`` holds nothing
    usable."""
    n, h = out.shape[0], head.shape[0]
    if raw.shape[0] != h + 8 * n:
        return False
    for i in range(h):
        if raw[i] != head[i]:
            return False
    dst = out.view(np.uint8)
    for i in range(8 * n):
        dst[i] = raw[h + i]
    for i in range(n):
        v = out[i]
        if not (-limit <= v <= limit):
            return False
    return True


@njit(cache=True)
def write_values(values, buf):
    """Write the float64 ``values`` as the last ``8 * values.size`` bytes of ``buf`` (uint8: a
    message's head, then room for the values)."""
    src = values.view(np.uint8)
    o = buf.shape[0] - src.shape[0]
    for i in range(src.shape[0]):
        buf[o + i] = src[i]


@njit(cache=True)
def write_pose(pose6, scratch, buf):
    """[x, y, z, roll, pitch, yaw] as a PoseStamped's position and the quaternion (x, y, z, w)
    of its Z-Y-X angles into the last 56 bytes of ``buf`` (``scratch``: 7 float64)."""
    qw, qx, qy, qz = kinematics.quaternion_from_rpy(pose6[3], pose6[4], pose6[5])
    scratch[0], scratch[1], scratch[2] = pose6[0], pose6[1], pose6[2]
    scratch[3], scratch[4], scratch[5], scratch[6] = qx, qy, qz, qw
    write_values(scratch, buf)


def stamped(buf: np.ndarray, sec: int, nanosec: int) -> bytes:
    """The bytes of the message in ``buf`` (uint8, a std_msgs/Header first: PoseStamped) with
    the stamp ``sec``, ``nanosec``."""
    _STAMP.pack_into(buf, 4, sec, nanosec)
    return buf.tobytes()
