"""Attitude kinematics of the positioner, once for the whole project (docs/physics.md, Eq. 14/15).

Conventions: the rotation R takes body coordinates to base coordinates; Euler angles are Z-Y-X
(Craig): R = Rz(yaw) Ry(pitch) Rx(roll), the paper's psi = roll, phi = pitch, theta = yaw
(Eq. 15 is its small-angle form; the printed Eq. 14 row 1 is not a rotation, erratum 10).
Quaternions are (w, x, y, z) everywhere inside the project; ROS messages carry (x, y, z, w),
converted only at the message boundary (maglev_ros.cdr). Rotation matrices are 9 floats, row
major. Every function is compiled (numba) and runs as plain Python under NUMBA_DISABLE_JIT=1.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def rotation_from_quaternion(w, x, y, z, r):
    """R (row major, into r[0:9]) of the unit quaternion (w, x, y, z)."""
    r[0] = 1 - 2 * (y * y + z * z)
    r[1] = 2 * (x * y - w * z)
    r[2] = 2 * (x * z + w * y)
    r[3] = 2 * (x * y + w * z)
    r[4] = 1 - 2 * (x * x + z * z)
    r[5] = 2 * (y * z - w * x)
    r[6] = 2 * (x * z - w * y)
    r[7] = 2 * (y * z + w * x)
    r[8] = 1 - 2 * (x * x + y * y)


@njit(cache=True)
def rotate(r, bx, by, bz):
    """R b for R row major (9 floats) and b = (bx, by, bz), each row summed left to right."""
    return (r[0] * bx + r[1] * by + r[2] * bz, r[3] * bx + r[4] * by + r[5] * bz,
            r[6] * bx + r[7] * by + r[8] * bz)


@njit(cache=True)
def rotation_from_rpy(roll, pitch, yaw, r):
    """R = Rz(yaw) Ry(pitch) Rx(roll) into r[0:9]; returns (cos pitch, sin pitch, cos yaw,
    sin yaw, sin pitch sin roll, sin pitch cos roll), which the derivatives reuse."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    spr, spc = sp * sr, sp * cr
    r[0], r[1], r[2] = cy * cp, cy * spr - sy * cr, cy * spc + sy * sr
    r[3], r[4], r[5] = sy * cp, sy * spr + cy * cr, sy * spc - cy * sr
    r[6], r[7], r[8] = -sp, cp * sr, cp * cr
    return cp, sp, cy, sy, spr, spc


@njit(cache=True)
def rotation_derivatives(r, cp, sp, cy, sy, spr, spc, d_roll, d_pitch, d_yaw):
    """dR/droll, dR/dpitch, dR/dyaw (row major, into the three arrays) at the R in r and the
    trigonometric values ``rotation_from_rpy`` returned for it."""
    d_roll[0], d_roll[1], d_roll[2] = 0.0, r[2], -r[1]
    d_roll[3], d_roll[4], d_roll[5] = 0.0, r[5], -r[4]
    d_roll[6], d_roll[7], d_roll[8] = 0.0, r[8], -r[7]
    d_pitch[0], d_pitch[1], d_pitch[2] = -cy * sp, cy * r[7], cy * r[8]
    d_pitch[3], d_pitch[4], d_pitch[5] = -sy * sp, sy * r[7], sy * r[8]
    d_pitch[6], d_pitch[7], d_pitch[8] = -cp, -spr, -spc
    d_yaw[0], d_yaw[1], d_yaw[2] = -r[3], -r[4], -r[5]
    d_yaw[3], d_yaw[4], d_yaw[5] = r[0], r[1], r[2]
    d_yaw[6], d_yaw[7], d_yaw[8] = 0.0, 0.0, 0.0


@njit(cache=True)
def rpy_from_rotation(r):
    """Z-Y-X Euler angles (roll, pitch, yaw) of R (row major); pitch in [-pi/2, pi/2]."""
    pitch = math.asin(max(-1.0, min(1.0, -r[6])))
    return math.atan2(r[7], r[8]), pitch, math.atan2(r[3], r[0])


@njit(cache=True)
def quaternion_from_rpy(roll, pitch, yaw):
    """The unit quaternion (w, x, y, z) of Z-Y-X Euler angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


@njit(cache=True)
def rpy_from_quaternion(w, x, y, z):
    """Z-Y-X Euler angles (roll, pitch, yaw) of the unit quaternion (w, x, y, z)."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


@njit(cache=True)
def quaternion_multiply(aw, ax, ay, az, bw, bx, by, bz):
    """The Hamilton product a b of quaternions (w, x, y, z)."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@njit(cache=True)
def quaternion_from_rotvec(rx, ry, rz):
    """The unit quaternion (w, x, y, z) of the rotation vector (rx, ry, rz) [rad]."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-8:  # series to O(angle^4): exact in double precision here
        s = 0.5 - angle * angle / 48.0
        return 1.0 - angle * angle / 8.0, s * rx, s * ry, s * rz
    s = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), s * rx, s * ry, s * rz


# --- for callers that want arrays ---------------------------------------------------------------

def rotation_matrix_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) as a 3 x 3 array."""
    r = np.empty(9)
    rotation_from_rpy(float(roll), float(pitch), float(yaw), r)
    return r.reshape(3, 3)


def rotation_matrix_from_quaternion(q) -> np.ndarray:
    """R of the unit quaternion q = (w, x, y, z) as a 3 x 3 array."""
    r = np.empty(9)
    rotation_from_quaternion(float(q[0]), float(q[1]), float(q[2]), float(q[3]), r)
    return r.reshape(3, 3)


def rpy_from_matrix(rot) -> tuple:
    """Z-Y-X Euler angles (roll, pitch, yaw) of a rotation (3 x 3 or 9 floats)."""
    return rpy_from_rotation(np.ascontiguousarray(rot, dtype=float).reshape(9))
