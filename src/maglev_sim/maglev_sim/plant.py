"""The nonlinear plant: 6-DOF body, 14 magnets in their coils' fields, gravity, stops, back-EMF.

Each magnet k sits at P_k = p + R p_k (base frame). Relative to its coil (centre c_k, axis n_k)
its axial offset is s = (P_k - c_k) . n_k and its radial vector r = (P_k - c_k) - s n_k. The force
per ampere is the gradient of Lambda(s, r) = pol [F(s) - |r|^2 f'(s) / 4] (see ``magnetics``):
G_k = pol [(f - |r|^2 f''/4) n_k - (f'/2) r]; with current i_k the force is i_k G_k at the magnet
centre (the paper's assumptions: magnet aligned with its coil axis, no alignment torque). Under
voltage drive (the paper's amplifiers) the coil current is i_k = V_k/R_k - (G_k . v_k)/R_k, the
back-EMF by reciprocity (Eq. 13); under an ideal current drive i_k is the command.
Mechanical stops (DESIGN.md section 3): one-sided stiff, damped contacts at +-1.5 mm on x, y, z and
at +-1.5 deg on roll, pitch, yaw. The body rests on the z stop with the coils off.

API in the style of dm_control: the Plant owns its state and time, ``step(currents_a, dt_s)``
advances by a fixed step, ``DivergenceError`` on a non-finite or impossible state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from maglev_description.hall import HallArray
from maglev_description.machine import DEFAULT, G0, Machine
from maglev_sim import magnetics
from maglev_sim.rigid_body import (DivergenceError, RigidBodyState, quaternion_from_rpy,
                                   rotation_tuple, step_dkd)

DRIVES = ("voltage", "current")


@dataclass(frozen=True)
class PlantConfig:
    """Switches of the nonlinear plant.

    field_model: "coaxial" (accurate) or "layered" (the paper's layered dipole).
    drive: "voltage" (the paper's: back-EMF damping) or "current" (ideal current amplifier).
    max_substep_s: the integrator step; ``step(dt)`` takes ceil(dt / max_substep_s) substeps.
    stops: model the mechanical end stops. gravity: include the weight.
    divergence_limit_m / _rad: beyond these the state is impossible (the stops hold at 1.5 mm).
    noise / seed: Gaussian Hall-sensor noise (DESIGN.md section 5) and its seed.
    """

    field_model: str = "coaxial"
    drive: str = "voltage"
    max_substep_s: float = 1e-3
    stops: bool = True
    gravity: bool = True
    divergence_limit_m: float = 5e-3
    divergence_limit_rad: float = 0.1
    noise: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if self.field_model not in magnetics.MODELS:
            raise ValueError(f"field_model = {self.field_model!r} is invalid: "
                             f"allowed {magnetics.MODELS}")
        if self.drive not in DRIVES:
            raise ValueError(f"drive = {self.drive!r} is invalid: allowed {DRIVES}")
        for name in ("max_substep_s", "divergence_limit_m", "divergence_limit_rad"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r} is invalid: must be a finite number > 0")


class Plant:
    """Nonlinear 6-DOF plant of the micro-positioner; see the module docstring."""

    def __init__(self, machine: Machine = DEFAULT, config: PlantConfig = PlantConfig()):
        self.machine, self.config = machine, config
        coils = machine.coils
        self._tables = [magnetics.force_table(machine.solenoid(c), machine.magnet(c),
                                              config.field_model) for c in coils]
        # Per coil, as Python floats for the hot path: magnet in the body frame, coil centre,
        # axis, polarity, spline grid origin and step, interval count, coefficients (c3..c0).
        self._coils = tuple(
            (tuple(c.magnet_body_m), tuple(c.centre_m), tuple(c.axis), float(c.polarity),
             float(t.offsets_m[0]), float(t.offsets_m[1] - t.offsets_m[0]),
             len(t.offsets_m) - 1, [tuple(row) for row in t.spline.c.T.tolist()])
            for c, t in zip(coils, self._tables))
        self._inv_r = tuple(1.0 / machine.solenoid(c).resistance_ohm for c in coils)
        self._mass = machine.body.mass_kg
        self._inertia = tuple(machine.body.inertia_diag)
        self._weight = self._mass * G0 if config.gravity else 0.0
        self._voltage_drive = config.drive == "voltage"
        self.hall = HallArray(machine.sensors, machine.hall, seed=config.seed, noise=config.noise)
        self._sensors = tuple((tuple(s.magnet_body_m), tuple(s.direction))
                              for s in machine.sensors)
        self.trim_current_a = magnetics.hover_trim_current_a(machine, config.field_model)
        self._cmd: Tuple[float, ...] = (0.0,) * len(coils)
        self._currents: Tuple[float, ...] = (0.0,) * len(coils)
        self.state = RigidBodyState()
        self.time_s = 0.0
        self.reset()

    # --- set-up ---------------------------------------------------------------------------
    @property
    def n_coils(self) -> int:
        return len(self.machine.coils)

    def trim_currents(self) -> np.ndarray:
        """Hover trim: the levitating coils carry the weight at q = 0, the others 0 [A]."""
        return np.array(self.machine.trim_currents(self.trim_current_a))

    def resting_pose(self) -> np.ndarray:
        """Pose of the body resting on the z stop, coils off (weight on the contact spring)."""
        st = self.machine.stops
        sink = self._weight / st.stiffness_n_per_m if self.config.stops else 0.0
        return np.array((0.0, 0.0, -st.translation_m - sink, 0.0, 0.0, 0.0))

    def reset(self, pose=None, velocity=None) -> None:
        """Set the state: ``pose`` [x, y, z, roll, pitch, yaw] (default: resting on the stops),
        ``velocity`` [vx, vy, vz, wx, wy, wz] (base-frame linear, body-frame angular; default 0)."""
        q = self.resting_pose() if pose is None else _vector("pose", pose, 6)
        v = np.zeros(6) if velocity is None else _vector("velocity", velocity, 6)
        q, v = q.tolist(), v.tolist()
        self.state = RigidBodyState(q[:3], list(quaternion_from_rpy(*q[3:])), v[:3], v[3:])
        self.time_s = 0.0
        self._cmd = self._currents = (0.0,) * self.n_coils
        self._refresh(self.state)

    # --- stepping -------------------------------------------------------------------------
    def step(self, currents_a, dt_s: float) -> None:
        """Advance by dt_s [s] with the 14 currents [A] held (amplifier command, zero-order hold):
        under voltage drive the amplifier voltage is R i and back-EMF subtracts."""
        i = _fast_vector("currents_a", currents_a, self.n_coils)
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s = {dt_s!r} is invalid: must be a finite number > 0")
        self._cmd = i
        n = max(1, math.ceil(dt_s / self.config.max_substep_s - 1e-9))
        h = dt_s / n
        for _ in range(n):
            step_dkd(self.state, h, self._mass, self._inertia, self._wrench, self._refresh)
            self._check()
        self.time_s += dt_s

    def _refresh(self, state: RigidBodyState) -> None:
        """Pose-dependent quantities, once per substep: per coil the force per ampere G (base
        frame) and the torque per ampere (R p_k) x G about the centre of mass."""
        self._rot = rot = rotation_tuple(state.quaternion)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
        px, py, pz = state.position_m
        geo, offsets = [], []
        for (bx, by, bz), (cx, cy, cz), (nx, ny, nz), pol, s0, h, nint, coef in self._coils:
            ax = r00 * bx + r01 * by + r02 * bz
            ay = r10 * bx + r11 * by + r12 * bz
            az = r20 * bx + r21 * by + r22 * bz
            dx, dy, dz = ax + px - cx, ay + py - cy, az + pz - cz
            s = dx * nx + dy * ny + dz * nz
            rx, ry, rz = dx - s * nx, dy - s * ny, dz - s * nz
            r2 = rx * rx + ry * ry + rz * rz
            u = (s - s0) / h
            j = int(u)
            if not 0 <= j < nint:
                raise DivergenceError(f"a magnet left its coil's force table (offset {s} m)")
            t = (u - j) * h
            c0, c1, c2, c3 = coef[j]
            f = ((c0 * t + c1) * t + c2) * t + c3
            f1 = (3.0 * c0 * t + 2.0 * c1) * t + c2
            f2 = 6.0 * c0 * t + 2.0 * c1
            a = pol * (f - 0.25 * r2 * f2)
            b = -0.5 * pol * f1
            gx, gy, gz = a * nx + b * rx, a * ny + b * ry, a * nz + b * rz
            geo.append((gx, gy, gz, ay * gz - az * gy, az * gx - ax * gz, ax * gy - ay * gx))
            offsets.append((s, r2))
        self._geo, self._offsets = geo, offsets

    def _wrench(self, state: RigidBodyState):
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._rot
        vx, vy, vz = state.velocity_m_s
        bx, by, bz = state.omega_body_rad_s
        wx = r00 * bx + r01 * by + r02 * bz  # angular velocity in the base frame
        wy = r10 * bx + r11 * by + r12 * bz
        wz = r20 * bx + r21 * by + r22 * bz
        fx = fy = tx = ty = tz = 0.0
        fz = -self._weight
        currents = []
        voltage = self._voltage_drive
        for (gx, gy, gz, gtx, gty, gtz), i, inv_r in zip(self._geo, self._cmd, self._inv_r):
            if voltage:  # back-EMF (G . v_magnet) / R, reciprocity (Eq. 13)
                i -= (gx * vx + gy * vy + gz * vz + gtx * wx + gty * wy + gtz * wz) * inv_r
            currents.append(i)
            fx += i * gx
            fy += i * gy
            fz += i * gz
            tx += i * gtx
            ty += i * gty
            tz += i * gtz
        self._currents = currents
        if self.config.stops:
            fx, fy, fz, tx, ty, tz = self._stops(state, (wx, wy, wz), fx, fy, fz, tx, ty, tz)
        # torque to the body frame: R^T tau
        return ((fx, fy, fz), (r00 * tx + r10 * ty + r20 * tz, r01 * tx + r11 * ty + r21 * tz,
                               r02 * tx + r12 * ty + r22 * tz))

    def _stops(self, state, w_base, fx, fy, fz, tx, ty, tz):
        """One-sided spring-damper contacts; they only push (no sticking)."""
        st = self.machine.stops
        lim, rlim = st.translation_m, st.rotation_rad
        p, v = state.position_m, state.velocity_m_s
        q = state.quaternion
        sign_w = 2.0 if q[0] >= 0 else -2.0
        rv = (sign_w * q[1], sign_w * q[2], sign_w * q[3])  # rotation vector (small angle)
        f = [fx, fy, fz]
        t = [tx, ty, tz]
        for k in range(3):
            pen = abs(p[k]) - lim
            if pen > 0:
                sg = 1.0 if p[k] > 0 else -1.0
                f[k] -= sg * max(st.stiffness_n_per_m * pen + st.damping_ns_per_m * v[k] * sg, 0.0)
            pen = abs(rv[k]) - rlim
            if pen > 0:
                sg = 1.0 if rv[k] > 0 else -1.0
                t[k] -= sg * max(st.rot_stiffness_nm_per_rad * pen
                                 + st.rot_damping_nms_per_rad * w_base[k] * sg, 0.0)
        return f[0], f[1], f[2], t[0], t[1], t[2]

    def _check(self) -> None:
        st = self.state
        if not math.isfinite(math.fsum((*st.position_m, *st.quaternion, *st.velocity_m_s,
                                        *st.omega_body_rad_s))):
            raise DivergenceError(f"non-finite state at t = {self.time_s:.6f} s")
        lim = self.config.divergence_limit_m
        x, y, z = st.position_m
        if abs(x) > lim or abs(y) > lim or abs(z) > lim:
            raise DivergenceError(f"position {st.position_m} m beyond +-{lim} m "
                                  f"at t = {self.time_s:.6f} s")
        rlim = self.config.divergence_limit_rad
        _, qx, qy, qz = st.quaternion
        if 2.0 * max(abs(qx), abs(qy), abs(qz)) > rlim:
            raise DivergenceError(f"attitude {st.quaternion} beyond +-{rlim} rad "
                                  f"at t = {self.time_s:.6f} s")

    # --- outputs --------------------------------------------------------------------------
    def pose(self) -> np.ndarray:
        """[x, y, z, roll, pitch, yaw] relative to nominal (m, rad; Z-Y-X Euler angles)."""
        return self.state.pose()

    def velocity(self) -> np.ndarray:
        """[vx, vy, vz] (base frame, m/s) and [wx, wy, wz] (body frame, rad/s)."""
        return np.array((*self.state.velocity_m_s, *self.state.omega_body_rad_s))

    @property
    def coil_currents_a(self) -> np.ndarray:
        """Currents that flowed in the coils at the last force evaluation [A] (after back-EMF)."""
        return np.array(self._currents)

    def force_per_amp(self) -> np.ndarray:
        """(14, 6): force [N/A] and torque about the CoM [N m/A] per ampere of each coil at the
        present pose, base frame."""
        self._refresh(self.state)
        return np.array(self._geo)

    def sensor_gaps_m(self) -> np.ndarray:
        """Gap of each Hall sensor to its position magnet [m]: g = d0 - s . (P - P0) (section 5)."""
        rot = np.array(rotation_tuple(self.state.quaternion)).reshape(3, 3)
        return sensor_gaps_m(self.machine, self.state.position_m, rot)

    def hall_voltages(self) -> np.ndarray:
        """Amplified Hall outputs [V] at the present pose, with the configured seeded noise."""
        return np.array(self.hall_voltages_list())

    def hall_voltages_list(self) -> list:
        """``hall_voltages`` on Python floats (the plant node's 1 kHz path): the same gaps as
        ``sensor_gaps_m``, the same noise stream."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_tuple(self.state.quaternion)
        px, py, pz = self.state.position_m
        d0 = self.machine.hall.nominal_gap_m
        gaps = []
        for (bx, by, bz), (sx, sy, sz) in self._sensors:
            dx = r00 * bx + r01 * by + r02 * bz + px - bx
            dy = r10 * bx + r11 * by + r12 * bz + py - by
            dz = r20 * bx + r21 * by + r22 * bz + pz - bz
            gaps.append(max(d0 - (sx * dx + sy * dy + sz * dz), MIN_GAP_M))
        return self.hall.measure_list(gaps)

    def energy_j(self) -> float:
        """Total mechanical energy for constant currents [J]: kinetic + gravity - sum i Lambda +
        stop springs (conservative parts only; for tests of the integrator)."""
        st = self.state
        self._refresh(st)
        e = st.kinetic_energy_j(self._mass, self._inertia) + self._weight * st.position_m[2]
        for tab, i, pol, (s, r2) in zip(self._tables, self._cmd,
                                        (c[3] for c in self._coils), self._offsets):
            lam = pol * (float(tab.spline.antiderivative()(s)) - 0.25 * r2 * float(tab(s, 1)))
            e -= i * lam
        if self.config.stops:
            stp = self.machine.stops
            for c in st.position_m:
                e += 0.5 * stp.stiffness_n_per_m * max(abs(c) - stp.translation_m, 0.0) ** 2
            for c in st.quaternion[1:]:
                e += 0.5 * stp.rot_stiffness_nm_per_rad * max(2 * abs(c) - stp.rotation_rad,
                                                              0.0) ** 2
        return e


def sensor_gaps_m(machine: Machine, position_m, rotation: np.ndarray) -> np.ndarray:
    """Gap of each Hall sensor [m] for the body at ``position_m`` with ``rotation`` (3x3, body to
    base): g = d0 - s . (p + R b - b), b the sensor magnet on the body (DESIGN.md section 5)."""
    body = np.array([s.magnet_body_m for s in machine.sensors])
    direction = np.array([s.direction for s in machine.sensors])
    disp = body @ rotation.T + np.asarray(position_m, dtype=float) - body
    return machine.hall.nominal_gap_m - np.einsum("ij,ij->i", disp, direction)


#: A gap closed to below this (only possible far beyond the operating range, in the corners of
#: the stops) reads as this gap: the output is on its rail there anyway [m].
MIN_GAP_M = 1e-4


def hall_voltages(hall: HallArray, gaps_m: np.ndarray) -> np.ndarray:
    """Hall outputs [V] of the gaps (gaps below MIN_GAP_M read as MIN_GAP_M)."""
    return hall.measure(np.maximum(gaps_m, MIN_GAP_M))


def _fast_vector(name: str, value, n: int) -> Tuple[float, ...]:
    """``value`` as n finite floats (cheap check for the hot path), else ValueError."""
    try:
        vals = tuple(value.tolist() if isinstance(value, np.ndarray) else map(float, value))
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is invalid: must be {n} finite numbers") from None
    if len(vals) != n:
        raise ValueError(f"{name} has {len(vals)} elements: must have {n}")
    if not math.isfinite(math.fsum(vals)):  # NaN and +-inf propagate
        raise ValueError(f"{name} = {list(vals)} is invalid: must be finite")
    return vals


def _vector(name: str, value, n: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is invalid: must be {n} finite numbers") from None
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}: must be ({n},)")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} = {a.tolist()} is invalid: must be finite")
    return a.copy()


__all__ = ["Plant", "PlantConfig", "DivergenceError", "DRIVES"]
