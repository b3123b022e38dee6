"""The offline closed loop, compiled: ``ClosedLoop``'s cycle, many cycles per call (numba).

``offline.ClosedLoop.run`` calls ``run_cycles`` for the stretch of cycles it can take: the plant
(``maglev_sim.plant``: 14 coils in their spline force tables, back-EMF, stops, the DKD step of
``rigid_body``), the Hall chain with its seeded noise (``maglev_description.hall``: the noise is
drawn beforehand from the plant's own generator, so the stream is the same), the pose solve
(``maglev_control.estimation``, the square Gauss-Newton solver of six sensors), the six I-PD
loops (``maglev_control.pid``) with the sequences of ``maglev_control.controller``, the
allocation i = D u with its saturation policy (Eq. 65-71, ``maglev_control.allocation``) and the
amplifier bank (``maglev_driver.amplifier``: clamp, slew-limited current loop, heating).

It is a twin of those Python modules, which stay the reference (the ROS nodes run them): every
expression here is written in the same order as there, so the compiled loop reproduces the
Python loop to rounding (``tests/closed_loop/test_offline_kernel.py`` compares the two over a
levitation and a step). A cycle the twin does not cover (an invalid or unconverged estimate, a
magnet off its force table, a diverging state, an amplifier over-temperature) is not committed:
``run_cycles`` stops before it and returns its reason, and the Python loop runs that cycle (and
raises or handles what it finds).

Units as in the modules it mirrors: m, rad, s, A, V. State layout of the body (13 floats):
position [0:3], quaternion w, x, y, z [3:7], velocity [7:10], body rate [10:13].
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

#: Mode codes (``controller.Mode`` in this order).
IDLE, LEVITATING, HOLDING, LANDING, RELEASING = range(5)
MODE_NAMES = ("idle", "levitating", "holding", "landing", "releasing")

#: Why ``run_cycles`` stopped (index into ``STOP_REASONS``).
DONE, STOPPED_IDLE, INVALID_ESTIMATE, OFF_TABLE, DIVERGED, OVER_TEMPERATURE = range(6)
STOP_REASONS = ("done", "idle", "invalid estimate", "magnet off its force table",
                "diverged", "amplifier over-temperature")

#: Plant constants (``Plant``); per coil arrays of 14 rows.
PlantK = namedtuple("PlantK", (
    "magnet_body", "centre", "axis", "polarity", "s0", "step", "n_intervals", "coef", "inv_r",
    "mass", "inertia", "weight", "voltage_drive", "stops", "stop_lim", "stop_rlim", "stop_k",
    "stop_d", "stop_kr", "stop_dr", "n_sub", "h_sub", "div_m", "div_rad",
    "sensor_body", "sensor_dir", "d0", "min_gap"))
#: Hall chain constants (``HallChainModel``) and its inverse table.
HallK = namedtuple("HallK", (
    "r2", "length", "k", "off", "kr2", "raw_lo", "raw_hi", "rail", "v_min", "v_max",
    "gap_min", "gap_max", "n_newton", "v_nodes", "d_nodes"))
#: The six-sensor Gauss-Newton solver (``estimation._Plan.arrays``), thr and iterations.
EstimatorK = namedtuple("EstimatorK", (
    "lin0", "m_pinv", "t_eq", "uc", "e", "f", "pc", "s_pinv", "thr", "max_iterations"))
#: Allocation (``Allocator``).
AllocK = namedtuple("AllocK", ("d", "effort_limits", "current_limit", "lev", "sr", "sp"))
#: Amplifier bank (``SimulatedAmplifierBank``) for the loop's fixed dt.
AmpK = namedtuple("AmpK", (
    "limit", "omega", "slew", "linear_error", "decay", "thermal_decay", "thermal_gain",
    "max_rise", "driving", "dt"))
#: Controller (``Controller``): feed-forward, sequence timing and ends, set-point, PID gains.
#: pid rows: kp, ki, kd, tau, beta, gamma, output_min, output_max, antiwindup code, 1/Tt.
CtrlK = namedtuple("CtrlK", (
    "ff", "levitate_s", "land_s", "release_s", "seq_from", "seq_to", "setpoint", "pid"))

#: PID state columns: integral term, filter state, previous r and y, fresh, last output,
#: saturated, last P, I, D.
PID_STATE = ("i", "v", "r_prev", "y_prev", "fresh", "u", "saturated", "p_last", "i_last",
             "d_last")
#: Controller scalars: mode, sequence time, consecutive invalid estimates, iterations of the last
#: solve, loop time, the largest |command| and |delivered current| so far.
CTRL_SCALARS = ("mode", "seq_t", "invalid", "iterations", "time_s", "max_cmd", "max_del")


# --- plant ------------------------------------------------------------------------------------

@njit(cache=True)
def _rotation(x, rot):
    """Row-major rotation body -> base of the quaternion x[3:7] (``rigid_body.rotation_tuple``)."""
    w, qx, qy, qz = x[3], x[4], x[5], x[6]
    rot[0] = 1 - 2 * (qy * qy + qz * qz)
    rot[1] = 2 * (qx * qy - w * qz)
    rot[2] = 2 * (qx * qz + w * qy)
    rot[3] = 2 * (qx * qy + w * qz)
    rot[4] = 1 - 2 * (qx * qx + qz * qz)
    rot[5] = 2 * (qy * qz - w * qx)
    rot[6] = 2 * (qx * qz - w * qy)
    rot[7] = 2 * (qy * qz + w * qx)
    rot[8] = 1 - 2 * (qx * qx + qy * qy)


@njit(cache=True)
def _rotate(rot, bx, by, bz):
    """rot (row-major) times the vector b, each row summed left to right."""
    return (rot[0] * bx + rot[1] * by + rot[2] * bz, rot[3] * bx + rot[4] * by + rot[5] * bz,
            rot[6] * bx + rot[7] * by + rot[8] * bz)


@njit(cache=True)
def _drift(x, h):
    """``rigid_body.drift``: position and exact rotation at constant velocities over h [s]."""
    x[0] += h * x[7]
    x[1] += h * x[8]
    x[2] += h * x[9]
    rx, ry, rz = h * x[10], h * x[11], h * x[12]
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-8:
        s = 0.5 - angle * angle / 48.0
        bw = 1.0 - angle * angle / 8.0
    else:
        s = math.sin(0.5 * angle) / angle
        bw = math.cos(0.5 * angle)
    bx, by, bz = s * rx, s * ry, s * rz
    aw, ax, ay, az = x[3], x[4], x[5], x[6]
    qw = aw * bw - ax * bx - ay * by - az * bz
    qx = aw * bx + ax * bw + ay * bz - az * by
    qy = aw * by - ax * bz + ay * bw + az * bx
    qz = aw * bz + ax * by - ay * bx + az * bw
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    x[3], x[4], x[5], x[6] = qw * n, qx * n, qy * n, qz * n


@njit(cache=True)
def _refresh(x, p, rot, geo, offsets):
    """``Plant._refresh``: per coil the force and torque per ampere at the pose; False if a
    magnet left its coil's force table."""
    _rotation(x, rot)
    px, py, pz = x[0], x[1], x[2]
    for k in range(p.magnet_body.shape[0]):
        nx, ny, nz = p.axis[k, 0], p.axis[k, 1], p.axis[k, 2]
        ax, ay, az = _rotate(rot, p.magnet_body[k, 0], p.magnet_body[k, 1], p.magnet_body[k, 2])
        dx, dy, dz = ax + px - p.centre[k, 0], ay + py - p.centre[k, 1], az + pz - p.centre[k, 2]
        s = dx * nx + dy * ny + dz * nz
        rx, ry, rz = dx - s * nx, dy - s * ny, dz - s * nz
        r2 = rx * rx + ry * ry + rz * rz
        h = p.step[k]
        u = (s - p.s0[k]) / h
        if not (u > -1.0 and u < p.n_intervals[k]):  # int(u) truncates toward zero
            return False
        j = int(u)
        t = (u - j) * h
        c0, c1, c2, c3 = p.coef[k, j, 0], p.coef[k, j, 1], p.coef[k, j, 2], p.coef[k, j, 3]
        f = ((c0 * t + c1) * t + c2) * t + c3
        f1 = (3.0 * c0 * t + 2.0 * c1) * t + c2
        f2 = 6.0 * c0 * t + 2.0 * c1
        pol = p.polarity[k]
        a = pol * (f - 0.25 * r2 * f2)
        b = -0.5 * pol * f1
        gx, gy, gz = a * nx + b * rx, a * ny + b * ry, a * nz + b * rz
        geo[k, 0], geo[k, 1], geo[k, 2] = gx, gy, gz
        geo[k, 3], geo[k, 4], geo[k, 5] = ay * gz - az * gy, az * gx - ax * gz, ax * gy - ay * gx
        offsets[k, 0], offsets[k, 1] = s, r2
    return True


@njit(cache=True)
def _contact(q, rate, lim, stiffness, damping):
    """The push of one one-sided stop beyond +-lim on coordinate q moving at rate (0 inside;
    it only pushes, no sticking), signed like q: what ``Plant._stops`` subtracts."""
    pen = abs(q) - lim
    if pen > 0:
        sg = 1.0 if q > 0 else -1.0
        return sg * max(stiffness * pen + damping * rate * sg, 0.0)
    return 0.0


@njit(cache=True)
def _wrench(x, p, rot, geo, cmd, currents, out):
    """``Plant._wrench`` (with ``_stops``): force (base frame) and torque (body frame) into out."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (rot[0], rot[1], rot[2], rot[3], rot[4],
                                                   rot[5], rot[6], rot[7], rot[8])
    vx, vy, vz = x[7], x[8], x[9]
    bx, by, bz = x[10], x[11], x[12]
    wx = r00 * bx + r01 * by + r02 * bz
    wy = r10 * bx + r11 * by + r12 * bz
    wz = r20 * bx + r21 * by + r22 * bz
    fx = fy = tx = ty = tz = 0.0
    fz = -p.weight
    for k in range(geo.shape[0]):
        gx, gy, gz, gtx, gty, gtz = geo[k, 0], geo[k, 1], geo[k, 2], geo[k, 3], geo[k, 4], geo[k, 5]
        i = cmd[k]
        if p.voltage_drive:
            i -= (gx * vx + gy * vy + gz * vz + gtx * wx + gty * wy + gtz * wz) * p.inv_r[k]
        currents[k] = i
        fx += i * gx
        fy += i * gy
        fz += i * gz
        tx += i * gtx
        ty += i * gty
        tz += i * gtz
    if p.stops:  # Plant._stops: rotation vector 2 sign(w) (x, y, z) of the quaternion
        sign_w = 2.0 if x[3] >= 0 else -2.0
        fx -= _contact(x[0], x[7], p.stop_lim, p.stop_k, p.stop_d)
        fy -= _contact(x[1], x[8], p.stop_lim, p.stop_k, p.stop_d)
        fz -= _contact(x[2], x[9], p.stop_lim, p.stop_k, p.stop_d)
        tx -= _contact(sign_w * x[4], wx, p.stop_rlim, p.stop_kr, p.stop_dr)
        ty -= _contact(sign_w * x[5], wy, p.stop_rlim, p.stop_kr, p.stop_dr)
        tz -= _contact(sign_w * x[6], wz, p.stop_rlim, p.stop_kr, p.stop_dr)
    out[0], out[1], out[2] = fx, fy, fz
    out[3] = r00 * tx + r10 * ty + r20 * tz
    out[4] = r01 * tx + r11 * ty + r21 * tz
    out[5] = r02 * tx + r12 * ty + r22 * tz


@njit(cache=True)
def _plant_step(x, p, cmd, rot, geo, offsets, currents, wr):
    """``Plant.step``: n_sub DKD substeps with the currents held; a reason code (DONE if fine)."""
    h = p.h_sub
    for _ in range(p.n_sub):
        _drift(x, 0.5 * h)
        if not _refresh(x, p, rot, geo, offsets):
            return OFF_TABLE
        _wrench(x, p, rot, geo, cmd, currents, wr)
        k = h / p.mass  # kick (rigid_body.kick)
        x[7] += k * wr[0]
        x[8] += k * wr[1]
        x[9] += k * wr[2]
        ix, iy, iz = p.inertia[0], p.inertia[1], p.inertia[2]
        wx, wy, wz = x[10], x[11], x[12]
        x[10] += h * (wr[3] - (iz - iy) * wy * wz) / ix
        x[11] += h * (wr[4] - (ix - iz) * wz * wx) / iy
        x[12] += h * (wr[5] - (iy - ix) * wx * wy) / iz
        _drift(x, 0.5 * h)
        for v in x:  # Plant._check
            if not math.isfinite(v):
                return DIVERGED
        if abs(x[0]) > p.div_m or abs(x[1]) > p.div_m or abs(x[2]) > p.div_m:
            return DIVERGED
        if 2.0 * max(abs(x[4]), abs(x[5]), abs(x[6])) > p.div_rad:
            return DIVERGED
    return DONE


@njit(cache=True)
def plant_steps(n, x, p, cmds, rot, geo, offsets, currents, wr):
    """n plant steps from x, the currents cycling through the rows of cmds, x restored after
    every len(cmds) steps (the benchmark's loop: the step's cost without Python's dispatch)."""
    x0 = x.copy()
    for k in range(n):
        j = k % cmds.shape[0]
        if j == 0:
            x[:] = x0
        _plant_step(x, p, cmds[j], rot, geo, offsets, currents, wr)


@njit(cache=True)
def body_pose(x, rot, out):
    """``RigidBodyState.pose``: position and Z-Y-X Euler angles."""
    _rotation(x, rot)
    out[0], out[1], out[2] = x[0], x[1], x[2]
    out[4] = math.asin(max(-1.0, min(1.0, -rot[6])))
    out[3] = math.atan2(rot[7], rot[8])
    out[5] = math.atan2(rot[3], rot[0])


# --- Hall chain and pose solve -----------------------------------------------------------------

@njit(cache=True)
def _hall_voltages(x, p, hk, noise, rot, volts):
    """``Plant.hall_voltages_list``: sensor gaps at the pose, the chain, the noise row."""
    _rotation(x, rot)
    px, py, pz = x[0], x[1], x[2]
    for j in range(p.sensor_body.shape[0]):
        bx, by, bz = p.sensor_body[j, 0], p.sensor_body[j, 1], p.sensor_body[j, 2]
        sx, sy, sz = p.sensor_dir[j, 0], p.sensor_dir[j, 1], p.sensor_dir[j, 2]
        ax, ay, az = _rotate(rot, bx, by, bz)
        dx = ax + px - bx
        dy = ay + py - by
        dz = az + pz - bz
        d = max(p.d0 - (sx * dx + sy * dy + sz * dz), p.min_gap)
        # HallChainModel.volts_list
        s0 = math.sqrt(hk.r2 + d * d)
        e = d + hk.length
        s1 = math.sqrt(hk.r2 + e * e)
        v = hk.off + hk.k * (hk.r2 / (s0 * (s0 + d)) - hk.r2 / (s1 * (s1 + e)))
        v = min(max(v, hk.raw_lo), hk.raw_hi)
        v += noise[j]
        volts[j] = min(max(v, -hk.rail), hk.rail)


@njit(cache=True)
def _gaps(hk, volts, gaps):
    """``HallChainModel.gap_list`` (hk: the estimator's chain); False if any sample is
    invalid."""
    vn, dn = hk.v_nodes, hk.d_nodes
    r2, length, kr2, off = hk.r2, hk.length, hk.kr2, hk.off
    for n in range(volts.shape[0]):
        v = volts[n]
        if not (hk.v_min <= v <= hk.v_max):
            return False
        j = min(max(np.searchsorted(vn, v, side="right") - 1, 0), vn.shape[0] - 2)
        v0, v1 = vn[j], vn[j + 1]
        d = dn[j] + (dn[j + 1] - dn[j]) * ((v - v0) / (v1 - v0) if v1 != v0 else 0.0)
        a = (off - v) / kr2
        for _ in range(hk.n_newton):
            e = d + length
            q0 = d * d + r2
            q1 = e * e + r2
            s0 = math.sqrt(q0)
            s1 = math.sqrt(q1)
            c0 = s0 * (s0 + d)
            c1 = s1 * (s1 + e)
            q0 *= s0
            q1 *= s1
            d = min(max(d - (a + (c1 - c0) / (c0 * c1)) * (q0 * q1) / (q0 - q1), hk.gap_min),
                    hk.gap_max)
        gaps[n] = d
    return True


@njit(cache=True)
def _dot(row, vals):
    """Sum of row[j] vals[j] over the nonzero row entries, left to right (``estimation._lin``)."""
    acc = 0.0
    for j in range(row.shape[0]):
        if row[j] != 0.0:
            acc += row[j] * vals[j]
    return acc


@njit(cache=True)
def _rpy_rotation(t0, t1, t2, r):
    """R = Rz(t2) Ry(t1) Rx(t0) into r (row-major), as ``estimation._rotation_lines``; returns
    the cosines and sines the pitch derivative needs."""
    cr, sr, cp, sp = math.cos(t0), math.sin(t0), math.cos(t1), math.sin(t1)
    cy, sy = math.cos(t2), math.sin(t2)
    spr, spc = sp * sr, sp * cr
    r[0], r[1], r[2] = cy * cp, cy * spr - sy * cr, cy * spc + sy * sr
    r[3], r[4], r[5] = sy * cp, sy * spr + cy * cr, sy * spc - cy * sr
    r[6], r[7], r[8] = -sp, cp * sr, cp * cr
    return cp, sp, cy, sy, spr, spc


@njit(cache=True)
def _solve(ek, g, pose):
    """The generated square solver of ``estimation._compile_solver`` (six sensors): Newton on
    the three angle equations, then the translation. Returns (iterations, converged)."""
    t0 = -ek.lin0[3] + _dot(ek.m_pinv[3], g)
    t1 = -ek.lin0[4] + _dot(ek.m_pinv[4], g)
    t2 = -ek.lin0[5] + _dot(ek.m_pinv[5], g)
    a = np.empty(3)
    for k in range(3):
        a[k] = ek.uc[k] - _dot(ek.t_eq[k], g)
    r = np.empty(9)
    dp = np.empty(9)
    h = np.empty(3)
    jr = np.empty(3)
    jp = np.empty(3)
    jy = np.empty(3)
    converged = False
    it = 0
    for it in range(1, ek.max_iterations + 1):
        cp, sp, cy, sy, spr, spc = _rpy_rotation(t0, t1, t2, r)
        dp[0], dp[1], dp[2] = -cy * sp, cy * r[7], cy * r[8]
        dp[3], dp[4], dp[5] = -sy * sp, sy * r[7], sy * r[8]
        dp[6], dp[7], dp[8] = -cp, -spr, -spc
        for k in range(3):
            fr = 0.0
            vr = 0.0
            vp = 0.0
            vy = 0.0
            for i in range(9):
                ci = ek.e[k, i]
                if ci == 0.0:
                    continue
                row, col = i // 3, i % 3
                fr += ci * r[i]
                vp += ci * dp[i]
                if col == 1:
                    vr += ci * r[3 * row + 2]
                elif col == 2:
                    vr += -ci * r[3 * row + 1]
                if row == 0:
                    vy += -ci * r[3 + col]
                elif row == 1:
                    vy += ci * r[col]
            h[k] = a[k] - fr
            jr[k], jp[k], jy[k] = vr, vp, vy
        c00 = jp[1] * jy[2] - jy[1] * jp[2]
        c01 = jy[1] * jr[2] - jr[1] * jy[2]
        c02 = jr[1] * jp[2] - jp[1] * jr[2]
        det = jr[0] * c00 + jp[0] * c01 + jy[0] * c02
        if not (det > 0.0 or det < 0.0):
            break
        b0 = (c00 * h[0] + (jy[0] * jp[2] - jp[0] * jy[2]) * h[1]
              + (jp[0] * jy[1] - jy[0] * jp[1]) * h[2]) / det
        b1 = (c01 * h[0] + (jr[0] * jy[2] - jy[0] * jr[2]) * h[1]
              + (jy[0] * jr[1] - jr[0] * jy[1]) * h[2]) / det
        b2 = (c02 * h[0] + (jp[0] * jr[2] - jr[0] * jp[2]) * h[1]
              + (jr[0] * jp[1] - jp[0] * jr[1]) * h[2]) / det
        d2 = b0 * b0 + b1 * b1 + b2 * b2
        if not d2 < 1.0:
            break
        t0 += b0
        t1 += b1
        t2 += b2
        if d2 <= ek.thr:
            converged = True
            break
    _rpy_rotation(t0, t1, t2, r)
    for i in range(3):
        pose[i] = ek.pc[i] - _dot(ek.s_pinv[i], g) - _dot(ek.f[i], r)
    pose[3], pose[4], pose[5] = t0, t1, t2
    return it, converged


# --- controller, allocation, amplifiers -------------------------------------------------------

@njit(cache=True)
def _pid_update(par, st, r, y, dt):
    """``Pid.update`` with no feed-forward (the controller adds it outside)."""
    if st[4] != 0.0:  # fresh: no derivative kick
        st[4] = 0.0
        v = st[1]
    else:
        v = (par[3] * st[1] + par[5] * (r - st[2]) - (y - st[3])) / (par[3] + dt)
        st[1] = v
    st[2] = r
    st[3] = y
    p = par[0] * (par[4] * r - y)
    i = st[0]
    d = par[2] * v
    u_unsat = p + i + d + 0.0
    if u_unsat > par[7]:
        u = par[7]
        saturated = True
    elif u_unsat < par[6]:
        u = par[6]
        saturated = True
    else:
        u = u_unsat
        saturated = False
    e = r - y
    aw = par[8]
    if aw == 1.0:
        if not saturated or (e < 0.0 if u_unsat > u else e > 0.0):
            st[0] = i + par[1] * e * dt
    elif aw == 2.0:
        g = dt * par[9]
        st[0] = i + par[1] * e * dt + (g if g < 1.0 else 1.0) * (u - u_unsat)
    else:
        st[0] = i + par[1] * e * dt
    st[5] = u
    st[6] = 1.0 if saturated else 0.0
    st[7], st[8], st[9] = p, i, d
    return u


@njit(cache=True)
def _pid_reset(st):
    st[:] = 0.0
    st[4] = 1.0


@njit(cache=True)
def _allocate(ak, efforts, u, currents):
    """``Allocator.allocate``: the saturation policy, then i = D u (clipped for rounding)."""
    u[:] = efforts
    for ax in (0, 1, 5, 2):
        lim = ak.effort_limits[ax]
        if abs(u[ax]) > lim:
            u[ax] = math.copysign(lim, u[ax])
    scale = 1.0
    lim = ak.current_limit
    cz = u[2] / 4.0
    for n in range(ak.sr.shape[0]):
        d = (ak.sr[n] * u[3] + ak.sp[n] * u[4]) / 4.0
        if d > 0 and cz + d > lim:
            scale = min(scale, (lim - cz) / d)
        elif d < 0 and cz + d < -lim:
            scale = min(scale, (-lim - cz) / d)
    if scale < 1.0:
        scale = max(scale, 0.0)
        for ax in (3, 4):
            if u[ax] != 0.0:
                u[ax] *= scale
    for k in range(ak.d.shape[0]):
        v = _dot(ak.d[k], u)
        currents[k] = lim if v > lim else (-lim if v < -lim else v)


@njit(cache=True)
def _amplifiers(mk, command, current, rise, dt):
    """``SimulatedAmplifierBank.advance`` for the accepted command; False on over-temperature."""
    n = current.shape[0]
    if mk.driving:
        linear = True
        for k in range(n):
            if abs(command[k] - current[k]) > mk.linear_error:
                linear = False
        for k in range(n):
            e = command[k] - current[k]
            if linear:
                current[k] = command[k] - e * mk.decay
            else:
                ae = abs(e)
                s = np.sign(e)
                t_ramp = max(ae - mk.linear_error, 0.0) / mk.slew
                if dt < t_ramp:
                    current[k] = current[k] + s * (mk.slew * dt)
                else:
                    current[k] = command[k] - s * min(ae, mk.linear_error) * np.exp(
                        -mk.omega * max(dt - t_ramp, 0.0))
            current[k] = max(min(current[k], mk.limit[k]), -mk.limit[k])
    hot = False
    for k in range(n):
        rise[k] = rise[k] * mk.thermal_decay + current[k] * current[k] * mk.thermal_gain[k]
        if rise[k] > mk.max_rise:
            hot = True
    return not hot


@njit(cache=True)
def _smoothstep(s):
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@njit(cache=True)
def _control(ck, ak, cs, pid_st, reference, efforts, release_from, pose, dt, applied, currents):
    """``Controller.update`` after a valid estimate: modes, six I-PD loops, allocation."""
    mode = int(cs[0])
    if mode == IDLE:
        efforts[:] = 0.0
        applied[:] = 0.0
        currents[:] = 0.0
        return
    if mode == RELEASING:
        cs[1] += dt
        s = 1.0 - min(cs[1] / ck.release_s, 1.0)
        for k in range(6):
            efforts[k] = release_from[k] * s
        if s <= 0.0:
            cs[0] = IDLE
            for k in range(6):
                _pid_reset(pid_st[k])
    else:
        cs[2] = 0.0
        if mode == LEVITATING or mode == LANDING:  # Controller._advance_reference
            dur = ck.levitate_s if mode == LEVITATING else ck.land_s
            cs[1] += dt
            s = _smoothstep(cs[1] / dur)
            for k in range(6):
                reference[k] = ck.seq_from[k] + (ck.seq_to[k] - ck.seq_from[k]) * s
            if cs[1] >= dur:
                if mode == LEVITATING:
                    cs[0] = HOLDING
                    reference[:] = ck.setpoint
                else:  # Controller._release
                    cs[0] = RELEASING
                    cs[1] = 0.0
                    release_from[:] = efforts
        for k in range(6):
            efforts[k] = ck.ff[k] + _pid_update(ck.pid[k], pid_st[k], reference[k], pose[k], dt)
    _allocate(ak, efforts, applied, currents)


# --- the loop ---------------------------------------------------------------------------------

@njit(cache=True)
def sense(x, pk, hk, mk, noise_row, pending, amp_written, amp_command, amp_current, amp_rise,
          rot, volts):
    """The first half of a cycle: the Hall voltages at the pose (before the step), the pending
    command written to the amplifiers and the bank advanced by the period. A reason code."""
    _hall_voltages(x, pk, hk, noise_row, rot, volts)
    amp_written[:] = pending
    for k in range(pending.shape[0]):  # amplifiers.write: the clamp
        amp_command[k] = max(min(pending[k], mk.limit[k]), -mk.limit[k])
    if not _amplifiers(mk, amp_command, amp_current, amp_rise, mk.dt):
        return OVER_TEMPERATURE
    return DONE


@njit(cache=True)
def estimate(hk_inverse, ek, volts, gaps, pose, cs):
    """``PoseEstimator.estimate`` of the sample (six sensors, nonlinear); INVALID_ESTIMATE if a
    sample is unusable or the solve did not converge."""
    if not _gaps(hk_inverse, volts, gaps):
        return INVALID_ESTIMATE
    it, ok = _solve(ek, gaps, pose)
    cs[3] = it
    return DONE if ok else INVALID_ESTIMATE


@njit(cache=True)
def control(ck, ak, cs, pid_st, reference, efforts, release_from, pose, dt, applied, currents):
    """The rest of ``Controller.update`` after a valid estimate (see ``_control``)."""
    _control(ck, ak, cs, pid_st, reference, efforts, release_from, pose, dt, applied, currents)


@njit(cache=True)
def rhs(y, pk, cmd, rot, geo, offsets, currents, wr, dy):
    """The continuous equations of motion for a general-purpose integrator (the benchmark's
    solve_ivp): y = the 13 state floats (quaternion normalised for the forces only), the same
    force code as the DKD step; dy = dy/dt. False if a magnet is off its force table."""
    qw, qx, qy, qz = y[3], y[4], y[5], y[6]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    x = y.copy()
    x[3], x[4], x[5], x[6] = qw * n, qx * n, qy * n, qz * n
    if not _refresh(x, pk, rot, geo, offsets):
        return False
    _wrench(x, pk, rot, geo, cmd, currents, wr)
    wx, wy, wz = y[10], y[11], y[12]
    ix, iy, iz = pk.inertia[0], pk.inertia[1], pk.inertia[2]
    dy[0], dy[1], dy[2] = y[7], y[8], y[9]
    dy[3] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dy[4] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dy[5] = 0.5 * (qw * wy - qx * wz + qz * wx)
    dy[6] = 0.5 * (qw * wz + qx * wy - qy * wx)
    dy[7], dy[8], dy[9] = wr[0] / pk.mass, wr[1] / pk.mass, wr[2] / pk.mass
    dy[10] = (wr[3] - (iz - iy) * wy * wz) / ix
    dy[11] = (wr[4] - (ix - iz) * wz * wx) / iy
    dy[12] = (wr[5] - (iy - ix) * wx * wy) / iz
    return True


@njit(cache=True)
def run_cycles(n, dt, stop_on_idle, pk, hk, hk_inverse, ek, ak, mk, ck, x, amp_written,
               amp_command, amp_current, amp_rise, cs, pid_st, reference, efforts, release_from,
               pending, noise,
               rec_t, rec_truth, rec_estimate, rec_reference, rec_command, rec_delivered,
               rec_efforts, rec_mode, last_gaps, last_rot, last_geo, last_offsets,
               last_currents):
    """Up to n cycles of ``ClosedLoop.cycle`` (noise row k for cycle k), recording each; every
    state array is updated in place (hk: the plant's Hall chain, hk_inverse: the estimator's).
    Returns (cycles done, reason code): a cycle that would leave what this twin covers is rolled
    back and reported; with ``stop_on_idle`` the run ends after the cycle that reaches
    ``idle``."""
    n_coils = pending.shape[0]
    volts = np.empty(6)
    gaps = np.empty(6)
    pose = np.empty(6)
    truth = np.empty(6)
    applied = np.empty(6)
    currents = np.empty(n_coils)
    wr = np.empty(6)
    rot = np.empty(9)
    # What a cycle changes before its last point of return (sense, the plant step, the
    # estimate): saved for the rollback; the controller state changes only after it
    x0, wr0, cmd0, cur0, rise0 = (x.copy(), amp_written.copy(), amp_command.copy(),
                                  amp_current.copy(), amp_rise.copy())
    rot0, geo0, off0, lc0 = (last_rot.copy(), last_geo.copy(), last_offsets.copy(),
                             last_currents.copy())
    for c in range(n):
        x0[:] = x
        wr0[:] = amp_written
        cmd0[:] = amp_command
        cur0[:] = amp_current
        rise0[:] = amp_rise
        rot0[:] = last_rot
        geo0[:] = last_geo
        off0[:] = last_offsets
        lc0[:] = last_currents
        iterations = cs[3]
        reason = sense(x, pk, hk, mk, noise[c], pending, amp_written, amp_command, amp_current,
                       amp_rise, rot, volts)
        if reason == DONE:
            reason = _plant_step(x, pk, amp_current, last_rot, last_geo, last_offsets,
                                 last_currents, wr)
        if reason == DONE:
            reason = estimate(hk_inverse, ek, volts, gaps, pose, cs)
        if reason != DONE:
            x[:] = x0
            amp_written[:] = wr0
            amp_command[:] = cmd0
            amp_current[:] = cur0
            amp_rise[:] = rise0
            last_rot[:] = rot0
            last_geo[:] = geo0
            last_offsets[:] = off0
            last_currents[:] = lc0
            cs[3] = iterations
            return c, reason
        last_gaps[:] = gaps
        control(ck, ak, cs, pid_st, reference, efforts, release_from, pose, dt, applied,
                currents)
        pending[:] = currents
        cs[4] += dt
        m = 0.0
        for v in currents:
            m = max(m, abs(v))
        cs[5] = max(cs[5], m)
        m = 0.0
        for v in amp_current:
            m = max(m, abs(v))
        cs[6] = max(cs[6], m)
        body_pose(x, rot, truth)
        rec_t[c] = cs[4]
        rec_truth[c] = truth
        rec_estimate[c] = pose
        rec_reference[c] = reference
        rec_command[c] = currents
        rec_delivered[c] = amp_current
        rec_efforts[c] = applied
        rec_mode[c] = int(cs[0])
        if stop_on_idle and int(cs[0]) == IDLE:
            return c + 1, STOPPED_IDLE
    return n, DONE
