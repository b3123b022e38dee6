"""The 6-DOF rigid body: its state, Newton-Euler velocity update and exact drift (compiled).

State ``x`` (13 floats, never Euler angles): position p [0:3] and velocity v [7:10] of the
centre of mass in the base frame [m, m/s], attitude quaternion (w, x, y, z) body -> base [3:7],
angular velocity omega in the body frame [10:13] [rad/s]. The paper's Euler angles (Eq. 14-15;
Z-Y-X, Craig, maglev_description.kinematics) are an output only (``pose``).

The plant's step (``maglev_sim.plant.step``) is the drift-kick-drift (position Verlet / Stormer)
splitting of these two: second order, symplectic for position-dependent forces, one force
evaluation per step; the rotation drift is exact for a constant body rate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maglev_description import kinematics

#: Slices of the state vector.
POSITION, QUATERNION, VELOCITY, OMEGA = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13)
STATE_SIZE = 13


class DivergenceError(RuntimeError):
    """The simulation left the physically possible region or produced a non-finite state."""


def state(pose=None, velocity=None) -> np.ndarray:
    """The state at ``pose`` [x, y, z, roll, pitch, yaw] (default 0) with ``velocity``
    [vx, vy, vz, wx, wy, wz] (base-frame linear, body-frame angular; default 0)."""
    p = np.zeros(6) if pose is None else np.asarray(pose, dtype=float)
    v = np.zeros(6) if velocity is None else np.asarray(velocity, dtype=float)
    x = np.zeros(STATE_SIZE)
    x[POSITION] = p[:3]
    x[QUATERNION] = kinematics.quaternion_from_rpy(float(p[3]), float(p[4]), float(p[5]))
    x[VELOCITY] = v[:3]
    x[OMEGA] = v[3:]
    return x


@njit(cache=True)
def drift(x, h):
    """Position and attitude over h [s] at constant velocities (the rotation exact)."""
    x[0] += h * x[7]
    x[1] += h * x[8]
    x[2] += h * x[9]
    bw, bx, by, bz = kinematics.quaternion_from_rotvec(h * x[10], h * x[11], h * x[12])
    qw, qx, qy, qz = kinematics.quaternion_multiply(x[3], x[4], x[5], x[6], bw, bx, by, bz)
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    x[3], x[4], x[5], x[6] = qw * n, qx * n, qy * n, qz * n


@njit(cache=True)
def kick(x, h, mass, inertia, wrench):
    """Velocities over h [s] under ``wrench`` (force in the base frame [0:3] [N], torque in the
    body frame [3:6] [N m]): v += h F/m, omega += h I^-1 (tau - omega x I omega) (Euler)."""
    k = h / mass
    x[7] += k * wrench[0]
    x[8] += k * wrench[1]
    x[9] += k * wrench[2]
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    wx, wy, wz = x[10], x[11], x[12]
    x[10] += h * (wrench[3] - (iz - iy) * wy * wz) / ix
    x[11] += h * (wrench[4] - (ix - iz) * wz * wx) / iy
    x[12] += h * (wrench[5] - (iy - ix) * wx * wy) / iz


@njit(cache=True)
def pose(x, rot, out):
    """[x, y, z, roll, pitch, yaw] (m, rad; Z-Y-X Euler angles) into out; rot: scratch (9)."""
    kinematics.rotation_from_quaternion(x[3], x[4], x[5], x[6], rot)
    out[0], out[1], out[2] = x[0], x[1], x[2]
    out[3], out[4], out[5] = kinematics.rpy_from_rotation(rot)


@njit(cache=True)
def kinetic_energy(x, mass, inertia):
    """Translational plus rotational kinetic energy [J]."""
    return (0.5 * mass * (x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
            + 0.5 * (inertia[0] * x[10] * x[10] + inertia[1] * x[11] * x[11]
                     + inertia[2] * x[12] * x[12]))


@njit(cache=True)
def derivatives(x, mass, inertia, wrench, dx):
    """dx/dt of the state x under ``wrench`` (force base frame [0:3], torque body frame
    [3:6]): the continuous equations drift and kick integrate (q' = q (x) (0, omega) / 2, Euler's
    equations), for a general-purpose integrator."""
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    wx, wy, wz = x[10], x[11], x[12]
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    dx[0], dx[1], dx[2] = x[7], x[8], x[9]
    dx[3] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dx[4] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[5] = 0.5 * (qw * wy - qx * wz + qz * wx)
    dx[6] = 0.5 * (qw * wz + qx * wy - qy * wx)
    dx[7], dx[8], dx[9] = wrench[0] / mass, wrench[1] / mass, wrench[2] / mass
    dx[10] = (wrench[3] - (iz - iy) * wy * wz) / ix
    dx[11] = (wrench[4] - (ix - iz) * wz * wx) / iy
    dx[12] = (wrench[5] - (iy - ix) * wx * wy) / iz
