"""The nonlinear plant: 6-DOF body, 14 magnets in their coils' fields, gravity, stops, back-EMF.

Each magnet k sits at P_k = p + R p_k (base frame). Relative to its coil (centre c_k, axis n_k)
its axial offset is s = (P_k - c_k) . n_k and its radial vector r = (P_k - c_k) - s n_k. The force
per ampere is the gradient of Lambda(s, r) = pol [F(s) - |r|^2 f'(s) / 4] (see ``magnetics``):
G_k = pol [(f - |r|^2 f''/4) n_k - (f'/2) r]; with current i_k the force is i_k G_k at the magnet
centre (the paper's assumptions: magnet aligned with its coil axis, no alignment torque). Under
voltage drive (the paper's amplifiers) the coil current is i_k = V_k/R_k - (G_k . v_k)/R_k, the
back-EMF by reciprocity (Eq. 13); under an ideal current drive i_k is the command.
Mechanical stops (docs/physics.md section 3): one-sided stiff, damped contacts at +-1.5 mm on x, y, z and
at +-1.5 deg on roll, pitch, yaw, with friction on the z stop (regularised Coulomb). The body
rests on the z stop with the coils off.

The physics are compiled functions over the constants ``PlantK`` and the 13-float state
(``rigid_body``): ``refresh`` (pose-dependent force per ampere of every coil), ``wrench`` (the
forces and torques of the currents, back-EMF and stops), ``step`` (drift-kick-drift). The
``Plant`` object owns the state, its time and its scratch arrays, as dm_control's Physics does:
``step(currents_a, dt_s)`` advances by a fixed step, ``DivergenceError`` on a non-finite or
impossible state. The plant node, the offline closed loop and the benchmark call the same
functions.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from maglev_description import hall as hall_chain
from maglev_description import kinematics
from maglev_description.compiled import Bound
from maglev_description.hall import HallArray
from maglev_description.machine import DEFAULT, G0, Machine
from maglev_sim import magnetics, rigid_body
from maglev_sim.rigid_body import DivergenceError

DRIVES = ("voltage", "current")

#: Why ``step`` stopped (0: it did not).
DONE, OFF_TABLE, DIVERGED = 0, 1, 2

#: The plant's constants (``Plant.consts``): per coil (14 rows) the magnet in the body frame,
#: the coil centre and axis (base frame), winding polarity (times the force scale), the force table's grid origin and
#: step, interval count and cubic coefficients (c3..c0 per interval), 1/R; the body's mass and
#: inertia, its weight (0 without gravity), voltage drive, the stops (on, limits, stiffness and
#: damping), the divergence limits; the Hall sensors' magnets and directions.
PlantK = namedtuple("PlantK", (
    "magnet_body", "centre", "axis", "polarity", "s0", "step", "n_intervals", "coef", "inv_r",
    "mass", "inertia", "weight", "voltage_drive", "stops", "stop_lim", "stop_rlim", "stop_k",
    "stop_d", "stop_kr", "stop_dr", "stop_mu", "stop_slip", "stop_r", "div_m", "div_rad", "sensor_body", "sensor_dir"))

#: The scratch arrays of the physics (``Plant.work``): rotation (9), force and torque per
#: ampere per coil (14 x 6), axial offset and squared radial offset per coil (14 x 2), the
#: currents that flowed at the last force evaluation (14), the wrench (6).
PlantWork = namedtuple("PlantWork", ("rot", "geo", "offsets", "currents", "wrench"))


@njit(cache=True)
def refresh(x, pk, rot, geo, offsets):
    """The pose-dependent quantities, once per substep: per coil the force per ampere G (base
    frame) and the torque per ampere (R p_k) x G about the centre of mass (into geo), axial and
    squared radial offsets (into offsets). False if a magnet left its coil's force table."""
    kinematics.rotation_from_quaternion(x[3], x[4], x[5], x[6], rot)
    px, py, pz = x[0], x[1], x[2]
    for k in range(pk.magnet_body.shape[0]):
        nx, ny, nz = pk.axis[k, 0], pk.axis[k, 1], pk.axis[k, 2]
        ax, ay, az = kinematics.rotate(rot, pk.magnet_body[k, 0], pk.magnet_body[k, 1],
                                       pk.magnet_body[k, 2])
        dx, dy, dz = ax + px - pk.centre[k, 0], ay + py - pk.centre[k, 1], az + pz - pk.centre[k, 2]
        s = dx * nx + dy * ny + dz * nz
        rx, ry, rz = dx - s * nx, dy - s * ny, dz - s * nz
        r2 = rx * rx + ry * ry + rz * rz
        h = pk.step[k]
        u = (s - pk.s0[k]) / h
        if not (u > -1.0 and u < pk.n_intervals[k]):  # int(u) truncates toward zero
            return False
        j = int(u)
        t = (u - j) * h
        c0, c1, c2, c3 = pk.coef[k, j, 0], pk.coef[k, j, 1], pk.coef[k, j, 2], pk.coef[k, j, 3]
        f = ((c0 * t + c1) * t + c2) * t + c3
        f1 = (3.0 * c0 * t + 2.0 * c1) * t + c2
        f2 = 6.0 * c0 * t + 2.0 * c1
        pol = pk.polarity[k]
        a = pol * (f - 0.25 * r2 * f2)
        b = -0.5 * pol * f1
        gx, gy, gz = a * nx + b * rx, a * ny + b * ry, a * nz + b * rz
        geo[k, 0], geo[k, 1], geo[k, 2] = gx, gy, gz
        geo[k, 3], geo[k, 4], geo[k, 5] = ay * gz - az * gy, az * gx - ax * gz, ax * gy - ay * gx
        offsets[k, 0], offsets[k, 1] = s, r2
    return True


@njit(cache=True)
def contact(q, rate, lim, stiffness, damping):
    """The push of a one-sided stop beyond +-lim on coordinate q moving at rate (0 inside; it
    only pushes, no sticking), signed like q."""
    pen = abs(q) - lim
    if pen > 0:
        sg = 1.0 if q > 0 else -1.0
        return sg * max(stiffness * pen + damping * rate * sg, 0.0)
    return 0.0


@njit(cache=True)
def wrench(x, pk, rot, geo, cmd, dist, currents, out):
    """Force (base frame, out[0:3]) and torque (body frame, out[3:6]) of the currents ``cmd``
    [A] (under voltage drive less the back-EMF (G . v)/R, reciprocity: Eq. 13; the currents that
    flow go into ``currents``), the external disturbance ``dist`` (force [N] and torque [N m] at
    the centre of mass, both in the base frame), the weight and the stops (rotation vector
    2 sign(w) (x, y, z) of the quaternion, small angles)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (rot[0], rot[1], rot[2], rot[3], rot[4],
                                                   rot[5], rot[6], rot[7], rot[8])
    vx, vy, vz = x[7], x[8], x[9]
    bx, by, bz = x[10], x[11], x[12]
    wx = r00 * bx + r01 * by + r02 * bz  # angular velocity in the base frame
    wy = r10 * bx + r11 * by + r12 * bz
    wz = r20 * bx + r21 * by + r22 * bz
    fx, fy, fz = dist[0], dist[1], dist[2] - pk.weight
    tx, ty, tz = dist[3], dist[4], dist[5]
    for k in range(geo.shape[0]):
        gx, gy, gz, gtx, gty, gtz = geo[k, 0], geo[k, 1], geo[k, 2], geo[k, 3], geo[k, 4], geo[k, 5]
        i = cmd[k]
        if pk.voltage_drive:
            i -= (gx * vx + gy * vy + gz * vz + gtx * wx + gty * wy + gtz * wz) * pk.inv_r[k]
        currents[k] = i
        fx += i * gx
        fy += i * gy
        fz += i * gz
        tx += i * gtx
        ty += i * gty
        tz += i * gtz
    if pk.stops:
        sign_w = 2.0 if x[3] >= 0 else -2.0
        fx -= contact(x[0], x[7], pk.stop_lim, pk.stop_k, pk.stop_d)
        fy -= contact(x[1], x[8], pk.stop_lim, pk.stop_k, pk.stop_d)
        normal = contact(x[2], x[9], pk.stop_lim, pk.stop_k, pk.stop_d)
        fz -= normal
        if normal != 0.0:  # friction on the z stop against sliding and yawing
            push = pk.stop_mu * abs(normal)
            fx -= push * math.tanh(vx / pk.stop_slip)
            fy -= push * math.tanh(vy / pk.stop_slip)
            tz -= push * pk.stop_r * math.tanh(wz * pk.stop_r / pk.stop_slip)
        tx -= contact(sign_w * x[4], wx, pk.stop_rlim, pk.stop_kr, pk.stop_dr)
        ty -= contact(sign_w * x[5], wy, pk.stop_rlim, pk.stop_kr, pk.stop_dr)
        tz -= contact(sign_w * x[6], wz, pk.stop_rlim, pk.stop_kr, pk.stop_dr)
    out[0], out[1], out[2] = fx, fy, fz
    out[3] = r00 * tx + r10 * ty + r20 * tz  # R^T tau
    out[4] = r01 * tx + r11 * ty + r21 * tz
    out[5] = r02 * tx + r12 * ty + r22 * tz


@njit(cache=True)
def diverged(x, pk):
    """True if the state is non-finite or beyond the divergence limits."""
    for v in x:
        if not math.isfinite(v):
            return True
    if abs(x[0]) > pk.div_m or abs(x[1]) > pk.div_m or abs(x[2]) > pk.div_m:
        return True
    return 2.0 * max(abs(x[4]), abs(x[5]), abs(x[6])) > pk.div_rad


@njit(cache=True)
def step(x, pk, cmd, dist, n_sub, h, rot, geo, offsets, currents, wr):
    """``n_sub`` drift-kick-drift substeps of h [s] with the currents ``cmd`` [A] and the
    disturbance ``dist`` (``wrench``) held (zero-order hold): half drift, the forces at the
    mid-step pose, kick, half drift. Returns DONE, OFF_TABLE (a magnet left its force table) or
    DIVERGED."""
    for _ in range(n_sub):
        rigid_body.drift(x, 0.5 * h)
        if not refresh(x, pk, rot, geo, offsets):
            return OFF_TABLE
        wrench(x, pk, rot, geo, cmd, dist, currents, wr)
        rigid_body.kick(x, h, pk.mass, pk.inertia, wr)
        rigid_body.drift(x, 0.5 * h)
        if diverged(x, pk):
            return DIVERGED
    return DONE


@njit(cache=True)
def derivatives(x, pk, cmd, dist, rot, geo, offsets, currents, wr, dx):
    """The plant as f(x, u): dx/dt at state x with the currents ``cmd`` [A] and the
    disturbance ``dist`` (``wrench``) (the quaternion normalised for the forces only), on the
    step's own force code. False if a magnet is off its force table."""
    qw, qx, qy, qz = x[3], x[4], x[5], x[6]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    xn = x.copy()
    xn[3], xn[4], xn[5], xn[6] = qw * n, qx * n, qy * n, qz * n
    if not refresh(xn, pk, rot, geo, offsets):
        return False
    wrench(xn, pk, rot, geo, cmd, dist, currents, wr)
    rigid_body.derivatives(x, pk.mass, pk.inertia, wr, dx)
    return True


@njit(cache=True)
def sense(x, pk, hk, noise, rot, gaps, volts):
    """The Hall voltages [V] at the state x (into volts) with the noise row ``noise``."""
    kinematics.rotation_from_quaternion(x[3], x[4], x[5], x[6], rot)
    hall_chain.sense(x[0], x[1], x[2], rot, pk.sensor_body, pk.sensor_dir, hk, noise, gaps,
                     volts)


def constants(machine: Machine, config: "PlantConfig") -> PlantK:
    """The compiled functions' constants for ``machine`` with ``config``."""
    coils = machine.coils
    tables = [magnetics.force_table(machine.solenoid(c), machine.magnet(c), config.field_model)
              for c in coils]
    n_int = [len(t.offsets_m) - 1 for t in tables]
    coef = np.zeros((len(coils), max(n_int), 4))
    for k, t in enumerate(tables):
        coef[k, :n_int[k]] = t.spline.c.T
    st = machine.stops
    arr = lambda rows: np.array(rows, dtype=float)  # noqa: E731
    return PlantK(
        arr([c.magnet_body_m for c in coils]), arr([c.centre_m for c in coils]),
        arr([c.axis for c in coils]),
        arr([c.polarity for c in coils]) * (arr(config.force_scale) if config.force_scale
                                            else 1.0),
        arr([t.offsets_m[0] for t in tables]),
        arr([t.offsets_m[1] - t.offsets_m[0] for t in tables]), np.array(n_int, dtype=np.int64),
        coef, arr([1.0 / machine.solenoid(c).resistance_ohm for c in coils]),
        float(machine.body.mass_kg), arr(machine.body.inertia_diag),
        float(machine.body.mass_kg * G0) if config.gravity else 0.0,
        config.drive == "voltage", bool(config.stops), float(st.translation_m),
        float(st.rotation_rad), float(st.stiffness_n_per_m), float(st.damping_ns_per_m),
        float(st.rot_stiffness_nm_per_rad), float(st.rot_damping_nms_per_rad),
        float(st.friction_coefficient), float(st.slip_speed_m_per_s), float(st.friction_radius_m),
        float(config.divergence_limit_m), float(config.divergence_limit_rad),
        arr([s.magnet_body_m for s in machine.sensors]),
        arr([s.direction for s in machine.sensors]))


def substeps(dt_s: float, max_substep_s: float):
    """(n, h): the substeps of a step of dt_s [s] no longer than max_substep_s."""
    n = max(1, math.ceil(dt_s / max_substep_s - 1e-9))
    return n, dt_s / n


@dataclass(frozen=True)
class PlantConfig:
    """Switches of the nonlinear plant.

    field_model: "coaxial" (accurate) or "layered" (the paper's layered dipole).
    drive: "voltage" (the paper's: back-EMF damping) or "current" (ideal current amplifier).
    max_substep_s: the integrator step; ``step(dt)`` takes ceil(dt / max_substep_s) substeps.
    stops: model the mechanical end stops. gravity: include the weight.
    divergence_limit_m / _rad: beyond these the state is impossible (the stops hold at 1.5 mm).
    noise / seed: Gaussian Hall-sensor noise (docs/physics.md section 5) and its seed.
    force_scale: per coil (COIL_NAMES order), a factor on its force per ampere and its back-EMF
    (a coil whose turns or magnet differ from its type's; empty: all 1).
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
    force_scale: tuple = ()

    def __post_init__(self) -> None:
        fs = self.force_scale
        if not (isinstance(fs, tuple) and (not fs or len(fs) == 14) and all(
                isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in fs)):
            raise ValueError(f"force_scale = {fs!r} is invalid: must be () or 14 finite "
                             "numbers > 0")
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
    """Nonlinear 6-DOF plant of the micro-positioner; see the module docstring.

    ``x`` is the state (``rigid_body``'s layout), ``consts`` the constants and ``work`` the
    scratch arrays the compiled functions take; ``hall`` the sensor array with its seeded noise
    stream, ``time_s`` the simulated time.
    """

    def __init__(self, machine: Machine = DEFAULT, config: PlantConfig = PlantConfig()):
        self.machine, self.config = machine, config
        n = len(machine.coils)
        self.consts = constants(machine, config)
        self._tables = [magnetics.force_table(machine.solenoid(c), machine.magnet(c),
                                              config.field_model) for c in machine.coils]
        self.work = PlantWork(np.zeros(9), np.zeros((n, 6)), np.zeros((n, 2)), np.zeros(n),
                              np.zeros(6))
        self.hall = HallArray(machine.sensors, machine.hall, seed=config.seed, noise=config.noise)
        self._hk = self.hall.model.consts
        self._gaps = np.zeros(len(machine.sensors))
        self.trim_current_a = magnetics.hover_trim_current_a(machine, config.field_model)
        self._cmd = np.zeros(n)
        #: the external disturbance (force [N], torque [N m] at the centre of mass, base frame)
        self.disturbance = np.zeros(6)
        # the compiled sensing, called without numba's per-call dispatch (which types its
        # records in Python: the step's arguments it types faster than this would check them)
        self._sense = Bound(sense)
        self.x = rigid_body.state()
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
        sink = self.consts.weight / st.stiffness_n_per_m if self.config.stops else 0.0
        return np.array((0.0, 0.0, -st.translation_m - sink, 0.0, 0.0, 0.0))

    def reset(self, pose=None, velocity=None) -> None:
        """Set the state: ``pose`` [x, y, z, roll, pitch, yaw] (default: resting on the stops),
        ``velocity`` [vx, vy, vz, wx, wy, wz] (base-frame linear, body-frame angular; default 0)."""
        q = self.resting_pose() if pose is None else _vector("pose", pose, 6)
        v = np.zeros(6) if velocity is None else _vector("velocity", velocity, 6)
        self.x[:] = rigid_body.state(q, v)
        self.time_s = 0.0
        self._cmd[:] = 0.0
        self.work.currents[:] = 0.0
        self._refresh()

    def _refresh(self) -> None:
        w = self.work
        if not refresh(self.x, self.consts, w.rot, w.geo, w.offsets):
            raise DivergenceError(f"a magnet left its coil's force table at t = "
                                  f"{self.time_s:.6f} s")

    def set_disturbance(self, force_n=(0.0, 0.0, 0.0), torque_nm=(0.0, 0.0, 0.0)) -> None:
        """The external force [N] and torque [N m] on the body from now on, at its centre of
        mass, in the base frame (a payload of mass m placed on the body: force (0, 0, -m g)).
        ValueError (nothing changes) unless each is three finite numbers."""
        f = _vector("disturbance.force", force_n, 3)
        t = _vector("disturbance.torque", torque_nm, 3)
        self.disturbance[:3] = f
        self.disturbance[3:] = t

    # --- stepping -------------------------------------------------------------------------
    def step(self, currents_a, dt_s: float) -> None:
        """Advance by dt_s [s] with the 14 currents [A] held (amplifier command, zero-order hold):
        under voltage drive the amplifier voltage is R i and back-EMF subtracts."""
        cmd = _currents(currents_a, self.n_coils)
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s = {dt_s!r} is invalid: must be a finite number > 0")
        self._cmd[:] = cmd
        n, h = substeps(dt_s, self.config.max_substep_s)
        w = self.work
        code = step(self.x, self.consts, self._cmd, self.disturbance, n, h, w.rot, w.geo,
                    w.offsets, w.currents, w.wrench)
        if code != DONE:
            raise self.divergence(code)
        self.time_s += dt_s

    def divergence(self, code: int) -> DivergenceError:
        """The error for a ``step`` that stopped with ``code``."""
        x = self.x
        if code == OFF_TABLE:
            return DivergenceError(f"a magnet left its coil's force table at "
                                   f"t = {self.time_s:.6f} s (position {x[0:3].tolist()} m)")
        if not np.all(np.isfinite(x)):
            return DivergenceError(f"non-finite state at t = {self.time_s:.6f} s")
        return DivergenceError(f"state beyond +-{self.config.divergence_limit_m} m or "
                               f"+-{self.config.divergence_limit_rad} rad at t = "
                               f"{self.time_s:.6f} s (position {x[0:3].tolist()} m, quaternion "
                               f"{x[3:7].tolist()})")

    # --- outputs --------------------------------------------------------------------------
    def pose(self) -> np.ndarray:
        """[x, y, z, roll, pitch, yaw] relative to nominal (m, rad; Z-Y-X Euler angles)."""
        out = np.empty(6)
        rigid_body.pose(self.x, np.empty(9), out)
        return out

    def velocity(self) -> np.ndarray:
        """[vx, vy, vz] (base frame, m/s) and [wx, wy, wz] (body frame, rad/s)."""
        return np.concatenate((self.x[rigid_body.VELOCITY], self.x[rigid_body.OMEGA]))

    @property
    def coil_currents_a(self) -> np.ndarray:
        """Currents that flowed in the coils at the last force evaluation [A] (after back-EMF)."""
        return self.work.currents.copy()

    def force_per_amp(self) -> np.ndarray:
        """(14, 6): force [N/A] and torque about the CoM [N m/A] per ampere of each coil at the
        present pose, base frame."""
        self._refresh()
        return self.work.geo.copy()

    def sensor_gaps_m(self) -> np.ndarray:
        """Gap of each Hall sensor to its position magnet [m]: g = d0 - s . (P - P0) (section 5)."""
        rot = np.empty(9)
        x = self.x
        kinematics.rotation_from_quaternion(x[3], x[4], x[5], x[6], rot)
        out = np.empty(len(self.machine.sensors))
        hall_chain.sensor_gaps(x[0], x[1], x[2], rot, self.consts.sensor_body,
                               self.consts.sensor_dir, self.machine.hall.nominal_gap_m, out)
        return out

    def hall_voltages(self) -> np.ndarray:
        """Amplified Hall outputs [V] at the present pose, with the configured seeded noise
        (gaps below hall.MIN_GAP_M read as MIN_GAP_M)."""
        volts = np.empty(len(self.machine.sensors))
        self._sense(self.x, self.consts, self._hk, self.hall.noise_v(), np.empty(9), self._gaps, volts)
        return volts

    def kinetic_energy_j(self) -> float:
        return rigid_body.kinetic_energy(self.x, self.consts.mass, self.consts.inertia)

    def energy_j(self) -> float:
        """Total mechanical energy for constant currents [J]: kinetic + gravity - sum i Lambda +
        stop springs (conservative parts only; for tests of the integrator)."""
        self._refresh()
        x = self.x
        e = self.kinetic_energy_j() + self.consts.weight * x[2]
        pol = self.consts.polarity
        for k, (tab, i) in enumerate(zip(self._tables, self._cmd)):
            s, r2 = self.work.offsets[k]
            lam = pol[k] * (float(tab.spline.antiderivative()(s)) - 0.25 * r2 * float(tab(s, 1)))
            e -= i * lam
        if self.config.stops:
            stp = self.machine.stops
            for c in x[0:3]:
                e += 0.5 * stp.stiffness_n_per_m * max(abs(c) - stp.translation_m, 0.0) ** 2
            for c in x[4:7]:
                e += 0.5 * stp.rot_stiffness_nm_per_rad * max(2 * abs(c) - stp.rotation_rad,
                                                              0.0) ** 2
        return e


def _currents(value, n: int) -> np.ndarray:
    """``value`` as n finite currents [A] (cheap check for the hot path), else ValueError."""
    try:
        vals = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"currents_a = {value!r} is invalid: must be {n} finite numbers") \
            from None
    if vals.shape != (n,):
        raise ValueError(f"currents_a has {vals.size} elements: must have {n}")
    if not math.isfinite(vals.sum()):  # NaN and +-inf propagate
        raise ValueError(f"currents_a = {vals.tolist()} is invalid: must be finite")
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


__all__ = ["Plant", "PlantConfig", "PlantK", "DivergenceError", "DRIVES", "step", "sense",
           "refresh", "wrench", "constants", "substeps"]


def warm() -> None:
    """Compile (or load from numba's cache) what the plant node calls, before it joins the
    graph: a plant, its step and its Hall chain (``make venv`` fills the cache)."""
    p = Plant(config=PlantConfig(noise=True))
    p.hall_voltages()
    p.step(p.trim_currents(), 1e-3)
    p.pose()
