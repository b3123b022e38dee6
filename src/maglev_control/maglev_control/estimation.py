"""Pose estimation: Hall voltages -> the manipulator's pose (docs/physics.md section 5).

Every control cycle (1 kHz) the controller turns the n >= 6 published Hall voltages into the pose
q = [x, y, z, roll, pitch, yaw] [m, rad] relative to nominal, in two stages:

1. Voltage -> gap, per sensor, by the exact inverse of the sensor chain
   (``maglev_description.hall.HallChainModel.gap``, not the slope at the nominal gap). Samples
   that are non-finite, on a rail (or the raw Hall output's supply limit) or beyond the largest
   gap the chain covers are flagged invalid and never used.

2. Gaps -> pose. The forward model is the plant's (``maglev_sim.plant.Plant.sensor_gaps_m``):

       g_i = d0 - s_i . (t + R b_i - b_i),    R = Rz(yaw) Ry(pitch) Rx(roll)  (Z-Y-X Euler),

   with b_i the sensor magnet on the body at q = 0 and s_i the unit vector magnet -> sensor.
   Writing K_i = vec(s_i b_i^T) (row-major) and c_i = d0 + s_i . b_i it is

       g = c - S t - K vec(R(theta)),

   linear in the translation t and nonlinear only in the angles theta. Its small-angle form is
   the map of docs/physics.md, dg = M q with rows -[s_i^T, (b_i x s_i)^T] (``hall.gap_map``; cond 35 in
   SI units for the default 3-2-1 layout); the least-squares pseudo-inverse M^+ serves any
   n >= 6 sensors.

   ``method="linear"`` returns q = M^+ (g - d0): exact for pure translations, but off by about
   theta^2 |b| (~15 um, ~0.3 mrad at 1 deg on every axis) for rotations.

   ``method="nonlinear"`` (default) solves the gap equations exactly, from the linear estimate,
   by Gauss-Newton with the translation eliminated (variable projection, exact here because S
   is constant). With T a 3-row (six sensors) or (n-3)-row matrix with T S = 0 and h = c - g,
   the angles solve

       min_theta | T (h - K vec R(theta)) |^2,

   and then t = S^+ (h - K vec R(theta)). Six sensors: T = the angle rows of M^-1 (sparse, and
   the reduced Jacobian is -I at q = 0); the three equations are solved by Newton's method, and
   its angle iterates are exactly those of Newton on all six gap equations. More sensors: T^T is
   an orthonormal basis of the complement of range(S), so |T x| = |(I - S S^+) x| and this is
   Gauss-Newton for the full nonlinear least-squares problem (3 x 3 normal equations).

   The solve is one compiled function (``solve``) over the constants of the set of sensors in
   use (``PlanK``), which skips the structural zeros (the default 3-2-1 layout leaves one
   nonzero coefficient per equation); ``estimate`` runs the chain inverse and the solve in one
   compiled call, the controller's cycle runs it inside its own.

   Early exit, six sensors: Newton's error after a step delta is bounded by kappa |delta|^2,
   kappa = 2 (3 sqrt(3)/2) ||E|| / sigma_min(J_0) (1 + sqrt(6) ||S^+ K||) with E = T K, J_0 the
   reduced Jacobian at q = 0 (the second derivatives of R have Frobenius norm <= sqrt(3), the
   first-derivative matrix of vec R has norm <= sqrt(6), the factor 2 covers the change of
   sigma_min(J) over the range; the tests check the consequence). The solve stops as soon as
   kappa |delta|^2 <= tolerance_m (or |delta| <= tolerance_m): over the +-1 mm / +-1 deg range
   that takes 1-2 iterations (the linear guess is up to ~1.5e-5 off, the first step leaves
   ~1e-9, the bound then certifies ~1e-17). With more sensors the solve stops when
   |delta| <= tolerance_m (one iteration more). If it has not stopped after ``max_iterations``
   the estimate is flagged (ok False); that happens only far outside the physical range.

Invalid samples: with exactly six sensors any invalid sample makes the estimate invalid. With
more, the invalid rows are dropped if the remaining map still has rank 6 and a condition number
<= ``max_condition``; else the estimate is invalid. The reduced solvers are built once per set
of valid sensors and cached.

No rclpy, no maglev_sim: the controller runs on hardware without the simulator; the
kinematics and the forward sensor model are maglev_description's.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Dict, Sequence, Tuple

import numpy as np
from numba import njit

from maglev_description import hall as hall_chain
from maglev_description import kinematics
from maglev_description.hall import HallChainModel, gap_map
from maglev_description.machine import DEFAULT, HallChain, HallSensor
from maglev_description.validation import fail

__all__ = ["METHODS", "PoseEstimate", "PoseEstimator", "PlanK", "solve", "estimate",
           "OK", "INVALID_SAMPLE", "NOT_CONVERGED"]

#: Allowed values of ``PoseEstimator(method=...)``.
METHODS: Tuple[str, ...] = ("nonlinear", "linear")
#: Safety factor on the Newton error bound (sigma_min of the Jacobian over the range vs at 0).
_BOUND_SAFETY = 2.0
#: Largest number of cached solvers for subsets of valid sensors (more redundant layouts).
_CACHE_LIMIT = 256
#: What ``estimate`` found.
OK, INVALID_SAMPLE, NOT_CONVERGED = 0, 1, 2


# --- the solve (compiled) ------------------------------------------------------------------------

#: The constants of the solve for one set of sensors in use (``PoseEstimator`` builds them):
#: ``index`` the sensors used (rows of the layout); the linear estimate M^+ (g - d0) as
#: ``m_pinv`` (6 x m) and ``lin0`` = M^+ d0; the angle equations rho = a - E vec R(theta) with
#: a = T (c - g): ``t_eq`` (T), ``uc`` = T c, ``e`` (E = T K); the translation
#: t = S^+ (c - g) - F vec R(theta): ``s_pinv``, ``pc`` = S^+ c, ``f`` (F = S^+ K); the stop
#: threshold on |delta|^2, the iteration limit, and whether the angle system is square (six
#: sensors: Newton by Cramer's rule) or Gauss-Newton (normal equations).
PlanK = namedtuple("PlanK", ("index", "m_pinv", "lin0", "t_eq", "uc", "e", "s_pinv", "pc", "f",
                             "thr", "max_iterations", "square"))


@njit(cache=True)
def _dot(row, g, index):
    """Sum of row[j] g[index[j]] over the nonzero entries of row, left to right."""
    acc = 0.0
    for j in range(row.shape[0]):
        if row[j] != 0.0:
            acc += row[j] * g[index[j]]
    return acc


@njit(cache=True)
def _dot9(row, r):
    acc = 0.0
    for j in range(9):
        if row[j] != 0.0:
            acc += row[j] * r[j]
    return acc


@njit(cache=True)
def linear(plan, g, pose):
    """The small-angle estimate M^+ (g - d0) of the gaps g (all sensors) into pose."""
    for i in range(6):
        pose[i] = -plan.lin0[i] + _dot(plan.m_pinv[i], g, plan.index)


@njit(cache=True)
def solve(plan, g, pose):
    """The exact pose (module docstring, stage 2) from the gaps g [m] of all sensors (those of
    ``plan.index`` are used), from the linear estimate; into pose. Returns (iterations,
    converged): it stops when |delta|^2 <= thr, and gives up on a singular system or a step of a
    radian or more (the iterate stays finite, so cos and sin never see inf)."""
    m = plan.e.shape[0]
    t0 = -plan.lin0[3] + _dot(plan.m_pinv[3], g, plan.index)
    t1 = -plan.lin0[4] + _dot(plan.m_pinv[4], g, plan.index)
    t2 = -plan.lin0[5] + _dot(plan.m_pinv[5], g, plan.index)
    a = np.empty(m)
    for k in range(m):
        a[k] = plan.uc[k] - _dot(plan.t_eq[k], g, plan.index)
    r = np.empty(9)
    dp = np.empty(9)
    h = np.empty(m)
    jr = np.empty(m)
    jp = np.empty(m)
    jy = np.empty(m)
    converged = False
    it = 0
    for it in range(1, plan.max_iterations + 1):
        cp, sp, cy, sy, spr, spc = kinematics.rotation_from_rpy(t0, t1, t2, r)
        dp[0], dp[1], dp[2] = -cy * sp, cy * r[7], cy * r[8]  # dR/dpitch
        dp[3], dp[4], dp[5] = -sy * sp, sy * r[7], sy * r[8]
        dp[6], dp[7], dp[8] = -cp, -spr, -spc
        for k in range(m):  # residual and Jacobian (-j) row of each angle equation
            fr = 0.0
            vr = 0.0
            vp = 0.0
            vy = 0.0
            for i in range(9):
                ci = plan.e[k, i]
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
        if plan.square:  # j delta = h by Cramer's rule (j ~ -I: T holds the map's angle rows)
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
        else:  # the normal equations of Gauss-Newton
            g00 = g01 = g02 = g11 = g12 = g22 = v0 = v1 = v2 = 0.0
            for k in range(m):
                g00 += jr[k] * jr[k]
                g01 += jr[k] * jp[k]
                g02 += jr[k] * jy[k]
                g11 += jp[k] * jp[k]
                g12 += jp[k] * jy[k]
                g22 += jy[k] * jy[k]
                v0 += jr[k] * h[k]
                v1 += jp[k] * h[k]
                v2 += jy[k] * h[k]
            c00 = g11 * g22 - g12 * g12
            c01 = g02 * g12 - g01 * g22
            c02 = g01 * g12 - g02 * g11
            det = g00 * c00 + g01 * c01 + g02 * c02
            if not det > 0.0:
                break
            c11 = g00 * g22 - g02 * g02
            c12 = g01 * g02 - g00 * g12
            c22 = g00 * g11 - g01 * g01
            b0 = (c00 * v0 + c01 * v1 + c02 * v2) / det
            b1 = (c01 * v0 + c11 * v1 + c12 * v2) / det
            b2 = (c02 * v0 + c12 * v1 + c22 * v2) / det
        d2 = b0 * b0 + b1 * b1 + b2 * b2
        if not d2 < 1.0:  # a step of a radian (or NaN): no physical pose
            break
        t0 += b0
        t1 += b1
        t2 += b2
        if d2 <= plan.thr:
            converged = True
            break
    kinematics.rotation_from_rpy(t0, t1, t2, r)
    for i in range(3):
        pose[i] = plan.pc[i] - _dot(plan.s_pinv[i], g, plan.index) - _dot9(plan.f[i], r)
    pose[3], pose[4], pose[5] = t0, t1, t2
    return it, converged


@njit(cache=True)
def estimate(hk, plan, linear_only, volts, gaps, valid, pose):
    """The pose from the published voltages ``volts`` [V] of every sensor of ``plan`` (the full
    layout): the chain inverse (into gaps, valid), then the solve (into pose). Returns (code,
    iterations): OK, INVALID_SAMPLE (some sample unusable; pose untouched) or NOT_CONVERGED."""
    if not hall_chain.invert(hk, volts, gaps, valid):
        return INVALID_SAMPLE, 0
    if linear_only:
        linear(plan, gaps, pose)
        return OK, 0
    it, ok = solve(plan, gaps, pose)
    return (OK if ok else NOT_CONVERGED), it


def _clean(a: np.ndarray) -> np.ndarray:
    """Zero the rounding residue of structural zeros: entries below 64 eps of their row's
    largest magnitude (a change far below the 1e-12 accuracy asked)."""
    a = np.array(a, dtype=float)
    scale = np.max(np.abs(a), axis=1, keepdims=True)
    a[np.abs(a) <= 64.0 * np.finfo(float).eps * scale] = 0.0
    return a


# --- results -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PoseEstimate:
    """One estimate. Arrays are read-only.

    pose: (6,) [x, y, z, roll, pitch, yaw] [m, rad] relative to nominal; NaN where invalid.
    gaps_m: (n,) gaps from the exact chain inverse [m] (NaN for invalid samples).
    valid: (n,) bool per sensor (a valid sample of a redundant layout is always used).
    ok: the pose is usable. reason: "" if ok, else why (names the sensors).
    """

    pose: np.ndarray
    gaps_m: np.ndarray
    valid: np.ndarray
    ok: bool
    reason: str


class _Plan:
    """Precomputed solver for one set of valid sensors (rows ``index`` of the layout)."""

    __slots__ = ("index", "usable", "why", "cond", "thr", "sigma0", "kappa", "consts")

    def __init__(self, index: np.ndarray, usable: bool, why: str, cond: float) -> None:
        self.index, self.usable, self.why, self.cond = index, usable, why, cond


# --- the estimator ------------------------------------------------------------------------------

class PoseEstimator:
    """Hall voltages -> pose, see the module docstring.

    ``sensors``: the layout (>= 6 ``HallSensor``, unique names; the order of the voltages).
    ``chain``: the sensor chain (one ``HallChain`` shared by all sensors).
    ``method``: "nonlinear" (exact, Gauss-Newton) or "linear" (the small-angle map only).
    ``max_iterations``: Gauss-Newton iterations at most (over the operating range six sensors
    use 1-2, a redundant layout 3).
    ``tolerance_m``: stop when the pose error is certified below it [m, rad] (see above).
    ``max_condition``: largest condition number (SI units) of the map of the sensors in use;
    the full layout must satisfy it, a reduced one (invalid rows dropped) must too.
    """

    def __init__(self, sensors: Sequence[HallSensor] = DEFAULT.sensors,
                 chain: HallChain = DEFAULT.hall, method: str = "nonlinear",
                 max_iterations: int = 4, tolerance_m: float = 1e-13,
                 max_condition: float = 1e3) -> None:
        if (not isinstance(sensors, (tuple, list)) or len(sensors) < 6
                or not all(isinstance(s, HallSensor) for s in sensors)):
            fail("sensors", sensors, "must be a tuple of >= 6 maglev_description.machine."
                  "HallSensor")
        names = tuple(s.name for s in sensors)
        if len(set(names)) != len(names):
            fail("sensors", names, "sensor names must be unique")
        if not isinstance(chain, HallChain):
            fail("chain", chain, "must be a maglev_description.machine.HallChain")
        if not isinstance(method, str) or method not in METHODS:
            fail("method", method, f"allowed values are {METHODS}")
        if (isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer))
                or max_iterations < 1):
            fail("max_iterations", max_iterations, "must be an integer >= 1")
        for name, v, low in (("tolerance_m", tolerance_m, 0.0), ("max_condition", max_condition,
                                                                  1.0)):
            if (isinstance(v, bool) or not isinstance(v, (int, float, np.floating))
                    or not math.isfinite(v) or v <= low):
                fail(name, v, f"must be a finite number > {low:g}")

        self._sensors: Tuple[HallSensor, ...] = tuple(sensors)
        self._names = names
        self._n = len(names)
        self._chain = chain
        self._model = HallChainModel(chain)
        self._method = method
        self._linear = method == "linear"
        self._max_iterations = int(max_iterations)
        self._tol = float(tolerance_m)
        self._max_condition = float(max_condition)
        self._d0 = chain.nominal_gap_m

        self._b = np.array([s.magnet_body_m for s in sensors], dtype=float)  # (n, 3)
        self._s = np.array([s.direction for s in sensors], dtype=float)  # (n, 3)
        self._k = (self._s[:, :, None] * self._b[:, None, :]).reshape(self._n, 9)  # vec(s b^T)
        self._c = self._d0 + np.einsum("ij,ij->i", self._s, self._b)
        self._map = gap_map(self._sensors)  # (n, 6), rows -[s^T, (b x s)^T]
        for a in (self._b, self._s, self._k, self._c, self._map):
            a.setflags(write=False)

        # Saturation levels, to tell "at rail" from "beyond the largest gap" in the reasons.
        m = self._model
        raw_lo = chain.amplifier_gain * (0.0 - m.nominal_raw_v)
        raw_hi = chain.amplifier_gain * (chain.supply_v - m.nominal_raw_v)
        self._top = min(chain.rail_v, raw_hi)
        self._bottom = max(-chain.rail_v, raw_lo)
        self._margin = m.rail_margin_v

        self._plans: Dict[bytes, _Plan] = {}
        self._full = self._build_plan(np.arange(self._n))
        if not self._full.usable:
            fail("sensors", names, f"the layout's map: {self._full.why}")
        self._iterations = 0

    # -- properties --

    @property
    def sensor_names(self) -> Tuple[str, ...]:
        return self._names

    @property
    def sensors(self) -> Tuple[HallSensor, ...]:
        return self._sensors

    @property
    def method(self) -> str:
        return self._method

    @property
    def chain_model(self) -> HallChainModel:
        """The chain inverse in use."""
        return self._model

    @property
    def gap_map(self) -> np.ndarray:
        """(n, 6) small-angle map M: dg = M q (read-only)."""
        return self._map

    @property
    def condition_number(self) -> float:
        """cond(M) of the full layout in SI units (35 for the default)."""
        return self._full.cond

    @property
    def iterations(self) -> int:
        """Gauss-Newton iterations the last ``estimate`` used (0: linear, or no pose solved)."""
        return self._iterations

    # -- set-up of the solvers --

    def _build_plan(self, index: np.ndarray) -> _Plan:
        m_map = self._map[index]
        n = len(index)
        sv = np.linalg.svd(m_map, compute_uv=False)
        rank = int(np.sum(sv > sv[0] * max(m_map.shape) * np.finfo(float).eps))
        cond = float(sv[0] / sv[-1]) if rank == 6 else math.inf
        used = ", ".join(self._names[i] for i in index)
        if rank < 6:
            return _Plan(index, False, f"the {n} sensors {used} give rank {rank} < 6", cond)
        if not cond <= self._max_condition:
            return _Plan(index, False, f"the {n} sensors {used} give condition number "
                         f"{cond:.3g} > max_condition = {self._max_condition:g}", cond)
        plan = _Plan(index, True, "", cond)
        square = n == 6
        s, k, c = self._s[index], self._k[index], self._c[index]
        m_pinv = _clean(np.linalg.pinv(m_map))  # (6, n) least-squares map
        s_pinv = _clean(np.linalg.pinv(s))  # (3, n): t = S^+ (h - K vec R)
        if square:  # the map's angle rows: T S = 0 and T M = [0, I] (a sparse, scaled basis)
            t_eq = m_pinv[3:]
        else:  # orthonormal basis of the complement of range(S): |T x| = |(I - S S^+) x|
            q, _ = np.linalg.qr(s, mode="complete")
            t_eq = q[:, 3:].T
        e = _clean(t_eq @ k)  # (m, 9)
        f = _clean(s_pinv @ k)  # (3, 9)
        r0, d = np.empty(9), [np.empty(9) for _ in range(3)]
        kinematics.rotation_derivatives(r0, *kinematics.rotation_from_rpy(0.0, 0.0, 0.0, r0), *d)
        j0 = e @ np.array(d).T  # reduced Jacobian at q = 0
        plan.sigma0 = float(np.linalg.svd(j0, compute_uv=False)[-1])
        plan.kappa = (_BOUND_SAFETY * 1.5 * math.sqrt(3.0) * float(np.linalg.norm(e, 2))
                      / plan.sigma0 * (1.0 + math.sqrt(6.0) * float(np.linalg.norm(f, 2))))
        tol2 = self._tol * self._tol
        # Six sensors: Newton's quadratic bound certifies the error; more: the step itself.
        plan.thr = max(tol2, self._tol / plan.kappa) if square else tol2
        ro = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        plan.consts = PlanK(np.ascontiguousarray(index, dtype=np.int64), ro(m_pinv),
                            ro(m_pinv @ np.full(n, self._d0)), ro(t_eq), ro(t_eq @ c), ro(e),
                            ro(s_pinv), ro(s_pinv @ c), ro(f), float(plan.thr),
                            int(self._max_iterations), bool(square))
        return plan

    def _plan_for(self, valid: np.ndarray) -> _Plan:
        key = valid.tobytes()
        plan = self._plans.get(key)
        if plan is None:
            if len(self._plans) >= _CACHE_LIMIT:
                self._plans.clear()
            plan = self._plans[key] = self._build_plan(np.flatnonzero(valid))
        return plan

    # -- forward model --

    def _pose_array(self, pose) -> np.ndarray:
        try:
            q = np.asarray(pose, dtype=float)
        except (TypeError, ValueError):
            fail("pose", pose, "must be 6 finite numbers [x, y, z, roll, pitch, yaw]")
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            fail("pose", pose, "must be 6 finite numbers [x, y, z, roll, pitch, yaw]")
        return q

    def gaps_from_pose(self, pose) -> np.ndarray:
        """Gaps [m], shape (n,), at pose [x, y, z, roll, pitch, yaw] [m, rad]: the plant's model
        g_i = d0 - s_i . (t + R b_i - b_i) (``maglev_description.hall.sensor_gaps``)."""
        q = self._pose_array(pose)
        rot = np.empty(9)
        kinematics.rotation_from_rpy(q[3], q[4], q[5], rot)
        out = np.empty(self._n)
        hall_chain.sensor_gaps(q[0], q[1], q[2], rot, self._b, self._s, self._d0, out)
        return out

    def voltages_from_pose(self, pose) -> np.ndarray:
        """Noise-free published voltages [V], shape (n,), at pose; gaps below
        ``hall.MIN_GAP_M`` read as it, as the plant's sensors do."""
        return self._model.voltage(np.maximum(self.gaps_from_pose(pose), hall_chain.MIN_GAP_M))

    @property
    def plan(self) -> PlanK:
        """The solve's constants for the full layout (what the controller's cycle uses)."""
        return self._full.consts

    # -- the hot path --

    def _input(self, voltages_v) -> np.ndarray:
        v = voltages_v
        if not (isinstance(v, np.ndarray) and v.dtype == np.float64):
            try:
                v = np.asarray(v)
            except (TypeError, ValueError):
                v = None
            if v is None or v.dtype.kind not in "iuf":
                fail("voltages_v", voltages_v, f"must be {self._n} real numbers [V]")
            v = v.astype(float)
        if v.shape != (self._n,):
            fail("voltages_v", voltages_v,
                  f"must have shape ({self._n},) (one voltage per sensor {self._names})")
        return v

    def estimate(self, voltages_v) -> PoseEstimate:
        """Pose from the n published voltages [V] (order ``sensor_names``).

        A wrong length or non-numeric input raises ValueError (naming voltages_v); NaN, inf and
        saturated samples are data: flagged in ``valid`` and ``reason``, never raised or used.
        """
        v = np.ascontiguousarray(self._input(voltages_v))
        gaps, valid, pose = np.empty(self._n), np.empty(self._n, dtype=np.bool_), np.empty(6)
        code, self._iterations = estimate(self._model.consts, self._full.consts, self._linear,
                                          v, gaps, valid, pose)
        if code == INVALID_SAMPLE:
            why = self._invalid_reason(v, valid)
            plan = None if self._n == 6 else self._plan_for(valid)
            if plan is None or not plan.usable:
                return self._invalid(gaps, valid, why if plan is None else f"{why}; {plan.why}")
            if self._linear:
                linear(plan.consts, gaps, pose)
            else:
                self._iterations, converged = solve(plan.consts, gaps, pose)
                code = OK if converged else NOT_CONVERGED
        if code == NOT_CONVERGED:
            return self._invalid(gaps, valid, self.not_converged_reason())
        return self._result(pose, gaps, valid)

    def not_converged_reason(self) -> str:
        return (f"pose solve did not converge in max_iterations = {self._max_iterations} "
                "Gauss-Newton steps")

    @staticmethod
    def _result(pose, gaps, valid) -> PoseEstimate:
        for a in (pose, gaps, valid):
            a.setflags(write=False)
        return PoseEstimate(pose, gaps, valid, True, "")

    # -- invalid samples --

    def _invalid(self, gaps: np.ndarray, valid: np.ndarray, why: str) -> PoseEstimate:
        pose = np.full(6, np.nan)
        for a in (pose, gaps, valid):
            a.setflags(write=False)
        return PoseEstimate(pose, gaps, valid, False, why)

    def invalid_reason(self, voltages_v) -> str:
        """Why the samples ``voltages_v`` [V] give no pose ('' if each is usable)."""
        v = self._input(voltages_v)
        return self._invalid_reason(v, self._model.valid(v))

    def _invalid_reason(self, v: np.ndarray, valid: np.ndarray) -> str:
        parts = []
        for name, x, ok in zip(self._names, v.tolist(), valid.tolist()):
            if ok:
                continue
            if not math.isfinite(x):
                parts.append(f"non-finite sample from {name}")
            elif x > self._model.v_max:
                parts.append(f"sensor {name} at rail ({x:+.6g} V, upper saturation "
                             f"{self._top:+.6g} V: gap below "
                             f"{self._model.gap_min_m * 1e3:.3g} mm)")
            elif x <= self._bottom + self._margin:
                parts.append(f"sensor {name} at rail ({x:+.6g} V, lower saturation "
                             f"{self._bottom:+.6g} V)")
            else:
                parts.append(f"sensor {name} reads beyond the largest gap "
                             f"{self._model.gap_max_m * 1e3:.3g} mm ({x:+.6g} V; magnet missing?)")
        return "; ".join(parts)
