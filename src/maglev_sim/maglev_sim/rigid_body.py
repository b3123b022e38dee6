"""6-DOF rigid body: quaternion attitude, Newton-Euler equations, a fixed-step integrator.

State (never Euler angles): position p and velocity v of the centre of mass in the base frame
[m, m/s], attitude quaternion (w, x, y, z) body -> base, angular velocity omega in the body
frame [rad/s]. The paper's Euler angles (Eq. 14-15; Z-Y-X, Craig) are an output only:
``rpy_from_rotation`` and ``rotation_from_rpy``.

``step_dkd`` is the drift-kick-drift (position Verlet / Stormer) splitting: second order,
symplectic for position-dependent forces, one force evaluation per step; the rotation drift is
exact for a constant body rate. Velocity-dependent forces (back-EMF, contact damping) are
taken at the current velocity at each kick. The hot path works on Python floats: for 3-vectors
that is several times faster than numpy (see ``bench``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, List, Sequence, Tuple

import numpy as np

Vec3 = Tuple[float, float, float]


class DivergenceError(RuntimeError):
    """The simulation left the physically possible region or produced a non-finite state."""


def rotation_tuple(q: Sequence[float]) -> Tuple[float, ...]:
    """Row-major 3x3 rotation matrix body -> base (9 floats) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def rotation_from_quaternion(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix body -> base of a unit quaternion (w, x, y, z)."""
    return np.array(rotation_tuple(q)).reshape(3, 3)


def quaternion_multiply(a: Sequence[float], b: Sequence[float]) -> Tuple[float, ...]:
    """Hamilton product a * b of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quaternion_from_rotvec(rx: float, ry: float, rz: float) -> Tuple[float, ...]:
    """Unit quaternion of the rotation vector (rx, ry, rz) [rad] (axis times angle)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-8:  # series to O(angle^4): exact in double precision here
        s = 0.5 - angle * angle / 48.0
        return (1.0 - angle * angle / 8.0, s * rx, s * ry, s * rz)
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), s * rx, s * ry, s * rz)


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): Z-Y-X Euler angles (Craig; Eq. 15 in small-angle form)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
                     (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
                     (-sp, cp * sr, cp * cr)))


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> Tuple[float, ...]:
    """Unit quaternion (w, x, y, z) of Z-Y-X Euler angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def rpy_from_rotation(rot) -> Tuple[float, float, float]:
    """Z-Y-X Euler angles (roll, pitch, yaw) [rad] of a rotation matrix (3x3 or 9 floats)."""
    r = np.asarray(rot, dtype=float).reshape(9)
    pitch = math.asin(max(-1.0, min(1.0, -r[6])))
    return (math.atan2(r[7], r[8]), pitch, math.atan2(r[3], r[0]))


@dataclass
class RigidBodyState:
    """Mutable state of the body (lists of floats); see the module docstring for frames."""

    position_m: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    quaternion: List[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    velocity_m_s: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    omega_body_rad_s: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def copy(self) -> "RigidBodyState":
        return RigidBodyState(list(self.position_m), list(self.quaternion),
                              list(self.velocity_m_s), list(self.omega_body_rad_s))

    def pose(self) -> np.ndarray:
        """[x, y, z, roll, pitch, yaw] (m, rad), Euler angles Z-Y-X."""
        return np.array((*self.position_m, *rpy_from_rotation(rotation_tuple(self.quaternion))))

    def kinetic_energy_j(self, mass_kg: float, inertia: Sequence[float]) -> float:
        v, w = self.velocity_m_s, self.omega_body_rad_s
        return 0.5 * mass_kg * sum(c * c for c in v) + 0.5 * sum(
            i * c * c for i, c in zip(inertia, w))

    def is_finite(self) -> bool:
        return all(math.isfinite(c) for c in (*self.position_m, *self.quaternion,
                                              *self.velocity_m_s, *self.omega_body_rad_s))


#: wrench(state) -> (force in the base frame [N], torque in the body frame [N m])
WrenchFn = Callable[[RigidBodyState], Tuple[Vec3, Vec3]]


def kick(state: RigidBodyState, force: Vec3, torque_body: Vec3, h: float, mass: float,
         inertia: Vec3) -> None:
    """Velocity update over h [s]: v += h F/m; omega += h I^-1 (tau - omega x I omega) (Euler)."""
    v = state.velocity_m_s
    k = h / mass
    v[0] += k * force[0]
    v[1] += k * force[1]
    v[2] += k * force[2]
    w = state.omega_body_rad_s
    ix, iy, iz = inertia
    wx, wy, wz = w
    w[0] += h * (torque_body[0] - (iz - iy) * wy * wz) / ix
    w[1] += h * (torque_body[1] - (ix - iz) * wz * wx) / iy
    w[2] += h * (torque_body[2] - (iy - ix) * wx * wy) / iz


def drift(state: RigidBodyState, h: float) -> None:
    """Position and attitude update over h [s] at constant velocities (exact rotation)."""
    p, v = state.position_m, state.velocity_m_s
    p[0] += h * v[0]
    p[1] += h * v[1]
    p[2] += h * v[2]
    w = state.omega_body_rad_s
    q = quaternion_multiply(state.quaternion, quaternion_from_rotvec(h * w[0], h * w[1],
                                                                     h * w[2]))
    n = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    state.quaternion = [q[0] * n, q[1] * n, q[2] * n, q[3] * n]


def step_dkd(state: RigidBodyState, h: float, mass: float, inertia: Vec3,
             wrench: WrenchFn, moved: Callable[[RigidBodyState], None]) -> None:
    """One drift-kick-drift (position Verlet) step of h [s]: half drift, ``moved(state)`` so the
    caller refreshes its pose-dependent quantities, one kick with ``wrench`` at the mid-step
    pose, half drift. Second order and symplectic; one force evaluation per step, taken at the
    middle of the step, where a zero-order-held input acts on average."""
    drift(state, 0.5 * h)
    moved(state)
    f, t = wrench(state)
    kick(state, f, t, h, mass, inertia)
    drift(state, 0.5 * h)
