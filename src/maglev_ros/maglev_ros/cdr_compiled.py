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

import numpy as np
from numba import njit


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
