"""Pose estimation: Hall voltages -> the manipulator's pose (DESIGN.md section 5).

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
   the map of DESIGN.md, dg = M q with rows -[s_i^T, (b_i x s_i)^T] (``hall.gap_map``; cond 35 in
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

   Each set of sensors in use gets a solver generated as straight-line Python with the
   constants inlined and exact zeros left out (``_compile_solver``): numpy's per-call overhead
   (~1-2 us per operation) would cost more than the arithmetic, so per call the only numpy work
   is the chain inverse; the default 3-2-1 layout leaves one nonzero coefficient per equation.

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

Cost (1 kHz hot path): see ``PoseEstimator.estimate``. No rclpy, no maglev_sim: the controller
runs on hardware without the simulator, so the Z-Y-X rotation is copied here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Sequence, Tuple

import numpy as np

from maglev_description.hall import HallChainModel, gap_map
from maglev_description.machine import DEFAULT, HallChain, HallSensor

__all__ = ["METHODS", "PoseEstimate", "PoseEstimator", "rotation_from_rpy"]

#: Allowed values of ``PoseEstimator(method=...)``.
METHODS: Tuple[str, ...] = ("nonlinear", "linear")
#: Safety factor on the Newton error bound (sigma_min of the Jacobian over the range vs at 0).
_BOUND_SAFETY = 2.0
#: Largest number of cached solvers for subsets of valid sensors (more redundant layouts).
_CACHE_LIMIT = 256
#: Gap floor of the noise-free forward chain [m], as in ``Plant.hall_voltages``.
_MIN_GAP_M = 1e-4


def _fail(name: str, value: object, allowed: str) -> None:
    raise ValueError(f"{name} = {value!r} is invalid: {allowed}")


# --- kinematics (copied from maglev_sim.rigid_body: the controller must not import the sim) ------

def _rotation_and_derivatives(roll: float, pitch: float, yaw: float):
    """R = Rz(yaw) Ry(pitch) Rx(roll) and dR/droll, dR/dpitch, dR/dyaw, each row-major (9,)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    r = (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
         sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
         -sp, cp * sr, cp * cr)
    d_roll = (0.0, r[2], -r[1], 0.0, r[5], -r[4], 0.0, r[8], -r[7])
    d_pitch = (-cy * sp, cy * cp * sr, cy * cp * cr,
               -sy * sp, sy * cp * sr, sy * cp * cr,
               -cp, -sp * sr, -sp * cr)
    d_yaw = (-r[3], -r[4], -r[5], r[0], r[1], r[2], 0.0, 0.0, 0.0)
    return r, d_roll, d_pitch, d_yaw


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), 3 x 3 (Z-Y-X Euler angles; same as maglev_sim's)."""
    return np.array(_rotation_and_derivatives(roll, pitch, yaw)[0]).reshape(3, 3)


# --- the generated Gauss-Newton solver ------------------------------------------------------------
#
# Per set of sensors in use the solver is generated as straight-line Python with the constants
# inlined and exact zeros left out (the default 3-2-1 layout has 3 of the 27 coefficients of E
# nonzero): at a 1 kHz cycle the interpreter's per-operation cost is what counts.

_R_ENTRIES = ("r00 = cy * cp", "r01 = cy * spr - sy * cr", "r02 = cy * spc + sy * sr",
              "r10 = sy * cp", "r11 = sy * spr + cy * cr", "r12 = sy * spc - cy * sr",
              "r20 = -sp", "r21 = cp * sr", "r22 = cp * cr")
#: dR/dpitch entries (row-major) in terms of the R entries above.
_PITCH = ("-cy * sp", "cy * r21", "cy * r22", "-sy * sp", "sy * r21", "sy * r22",
          "-cp", "-spr", "-spc")


def _lin(terms: List[Tuple[float, str]]) -> str:
    """Source of sum(c * x) for nonzero c, "0.0" if empty."""
    out = [f"{c!r} * {x}" for c, x in terms if c != 0.0]
    return " + ".join(out) if out else "0.0"


def _rotation_lines(indent: str) -> List[str]:
    return [indent + "cr = cos(t0); sr = sin(t0); cp = cos(t1); sp = sin(t1)",
            indent + "cy = cos(t2); sy = sin(t2); spr = sp * sr; spc = sp * cr",
            *(indent + line for line in _R_ENTRIES)]


def _affine(const: float, row: np.ndarray, index: np.ndarray, sign: str = "+") -> str:
    """Source of const + sign * sum(row_j g[index_j]) over the nonzero row entries."""
    terms = _lin([(c, f"g[{i}]") for c, i in zip(row.tolist(), index.tolist())])
    return f"{float(const)!r} {sign} ({terms})"


def _compile_solver(index: np.ndarray, m_pinv: np.ndarray, s_pinv: np.ndarray,
                    t_eq: np.ndarray, e: np.ndarray, f: np.ndarray, c: np.ndarray, d0: float,
                    thr: float, max_iterations: int, square: bool):
    """Source and functions ``solve(g) -> ((x, y, z, roll, pitch, yaw), iterations,
    converged)`` and ``linear(g) -> (x, y, z, roll, pitch, yaw)``; g: the gaps of all sensors
    as a list of floats, of which those at ``index`` are used.

    Linear estimate M^+ (g - d0); equations rho_k(theta) = a_k - E_k . vec R(theta) = 0 with
    a = T (c - g), E = T K; Jacobian -j, j_k = E_k . [vec dR/droll, vec dR/dpitch, vec dR/dyaw];
    step j delta = rho (square) or (j^T j) delta = j^T rho (Gauss-Newton); stop when
    |delta|^2 <= thr (converged) or give up on a singular system or a step >= 1 rad (the
    iterate stays finite, so the cos/sin never see inf); then
    t = S^+ (c - g) - (S^+ K) vec R(theta).
    """
    m = e.shape[0]
    ind = " " * 8
    lin0 = m_pinv @ np.full(len(index), d0)
    uc, pc = t_eq @ c, s_pinv @ c
    src = ["def linear(g):"]
    src += [f"    q{i} = {_affine(-lin0[i], m_pinv[i], index)}" for i in range(6)]
    src += ["    return (q0, q1, q2, q3, q4, q5)", "", "def solve(g):"]
    src += [f"    t{i} = {_affine(-lin0[3 + i], m_pinv[3 + i], index)}" for i in range(3)]
    src += [f"    a{k} = {_affine(uc[k], t_eq[k], index, '-')}" for k in range(m)]
    used_pitch = sorted({i for i in range(9) for k in range(m) if e[k, i] != 0.0})
    src += ["    converged = False", f"    for it in range(1, {max_iterations + 1}):"]
    src += _rotation_lines(ind)
    src += [f"{ind}p{i // 3}{i % 3} = {_PITCH[i]}" for i in used_pitch]
    for k in range(m):
        fr, jr, jp, jy = [], [], [], []
        for i, ci in enumerate(e[k].tolist()):
            row, col = divmod(i, 3)
            fr.append((ci, f"r{row}{col}"))
            jp.append((ci, f"p{row}{col}"))
            if col == 1:
                jr.append((ci, f"r{row}2"))
            elif col == 2:
                jr.append((-ci, f"r{row}1"))
            if row == 0:
                jy.append((-ci, f"r1{col}"))
            elif row == 1:
                jy.append((ci, f"r0{col}"))
        src += [f"{ind}h{k} = a{k} - ({_lin(fr)})", f"{ind}jr{k} = {_lin(jr)}",
                f"{ind}jp{k} = {_lin(jp)}", f"{ind}jy{k} = {_lin(jy)}"]
    if square:  # j delta = h by Cramer's rule (j ~ -I: T holds the map's angle rows)
        src += [f"{ind}c00 = jp1 * jy2 - jy1 * jp2; c01 = jy1 * jr2 - jr1 * jy2",
                f"{ind}c02 = jr1 * jp2 - jp1 * jr2",
                f"{ind}det = jr0 * c00 + jp0 * c01 + jy0 * c02",
                f"{ind}if not (det > 0.0 or det < 0.0):", f"{ind}    break",
                f"{ind}b0 = (c00 * h0 + (jy0 * jp2 - jp0 * jy2) * h1 "
                f"+ (jp0 * jy1 - jy0 * jp1) * h2) / det",
                f"{ind}b1 = (c01 * h0 + (jr0 * jy2 - jy0 * jr2) * h1 "
                f"+ (jy0 * jr1 - jr0 * jy1) * h2) / det",
                f"{ind}b2 = (c02 * h0 + (jp0 * jr2 - jr0 * jp2) * h1 "
                f"+ (jr0 * jp1 - jp0 * jr1) * h2) / det"]
    else:  # normal equations of Gauss-Newton
        def dot(u: str, w: str) -> str:
            return " + ".join(f"{u}{k} * {w}{k}" for k in range(m))
        src += [f"{ind}g00 = {dot('jr', 'jr')}", f"{ind}g01 = {dot('jr', 'jp')}",
                f"{ind}g02 = {dot('jr', 'jy')}", f"{ind}g11 = {dot('jp', 'jp')}",
                f"{ind}g12 = {dot('jp', 'jy')}", f"{ind}g22 = {dot('jy', 'jy')}",
                f"{ind}v0 = {dot('jr', 'h')}", f"{ind}v1 = {dot('jp', 'h')}",
                f"{ind}v2 = {dot('jy', 'h')}",
                f"{ind}c00 = g11 * g22 - g12 * g12; c01 = g02 * g12 - g01 * g22",
                f"{ind}c02 = g01 * g12 - g02 * g11",
                f"{ind}det = g00 * c00 + g01 * c01 + g02 * c02",
                f"{ind}if not det > 0.0:", f"{ind}    break",
                f"{ind}c11 = g00 * g22 - g02 * g02; c12 = g01 * g02 - g00 * g12",
                f"{ind}c22 = g00 * g11 - g01 * g01",
                f"{ind}b0 = (c00 * v0 + c01 * v1 + c02 * v2) / det",
                f"{ind}b1 = (c01 * v0 + c11 * v1 + c12 * v2) / det",
                f"{ind}b2 = (c02 * v0 + c12 * v1 + c22 * v2) / det"]
    src += [f"{ind}d2 = b0 * b0 + b1 * b1 + b2 * b2",
            f"{ind}if not d2 < 1.0:",  # a step of a radian (or NaN): no physical pose
            f"{ind}    break",
            f"{ind}t0 += b0; t1 += b1; t2 += b2",
            f"{ind}if d2 <= {float(thr)!r}:",
            f"{ind}    converged = True", f"{ind}    break"]
    src += _rotation_lines("    ")
    for i in range(3):
        terms = [(ci, f"r{j // 3}{j % 3}") for j, ci in enumerate(f[i].tolist())]
        src.append(f"    x{i} = {_affine(pc[i], s_pinv[i], index, '-')} - ({_lin(terms)})")
    src.append("    return (x0, x1, x2, t0, t1, t2), it, converged")
    source = "\n".join(src) + "\n"
    namespace = {"cos": math.cos, "sin": math.sin}
    exec(compile(source, "<maglev_control.estimation solver>", "exec"), namespace)  # noqa: S102
    return source, namespace["solve"], namespace["linear"]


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

    __slots__ = ("index", "usable", "why", "cond", "thr", "sigma0", "kappa", "solve", "linear",
                 "source", "arrays")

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
            _fail("sensors", sensors, "must be a tuple of >= 6 maglev_description.machine."
                  "HallSensor")
        names = tuple(s.name for s in sensors)
        if len(set(names)) != len(names):
            _fail("sensors", names, "sensor names must be unique")
        if not isinstance(chain, HallChain):
            _fail("chain", chain, "must be a maglev_description.machine.HallChain")
        if not isinstance(method, str) or method not in METHODS:
            _fail("method", method, f"allowed values are {METHODS}")
        if (isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer))
                or max_iterations < 1):
            _fail("max_iterations", max_iterations, "must be an integer >= 1")
        for name, v, low in (("tolerance_m", tolerance_m, 0.0), ("max_condition", max_condition,
                                                                  1.0)):
            if (isinstance(v, bool) or not isinstance(v, (int, float, np.floating))
                    or not math.isfinite(v) or v <= low):
                _fail(name, v, f"must be a finite number > {low:g}")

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
            _fail("sensors", names, f"the layout's map: {self._full.why}")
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
        _, d_roll, d_pitch, d_yaw = _rotation_and_derivatives(0.0, 0.0, 0.0)
        j0 = e @ np.array((d_roll, d_pitch, d_yaw)).T  # reduced Jacobian at q = 0
        plan.sigma0 = float(np.linalg.svd(j0, compute_uv=False)[-1])
        plan.kappa = (_BOUND_SAFETY * 1.5 * math.sqrt(3.0) * float(np.linalg.norm(e, 2))
                      / plan.sigma0 * (1.0 + math.sqrt(6.0) * float(np.linalg.norm(f, 2))))
        tol2 = self._tol * self._tol
        # Six sensors: Newton's quadratic bound certifies the error; more: the step itself.
        plan.thr = max(tol2, self._tol / plan.kappa) if square else tol2
        # the solver's constants as arrays, for a compiled twin (maglev_sim.offline_kernel)
        plan.arrays = {"m_pinv": m_pinv, "s_pinv": s_pinv, "t_eq": t_eq, "e": e, "f": f, "c": c,
                       "square": square}
        plan.source, plan.solve, plan.linear = _compile_solver(
            index, m_pinv, s_pinv, t_eq, e, f, c, self._d0, plan.thr, self._max_iterations,
            square)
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
            _fail("pose", pose, "must be 6 finite numbers [x, y, z, roll, pitch, yaw]")
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            _fail("pose", pose, "must be 6 finite numbers [x, y, z, roll, pitch, yaw]")
        return q

    def gaps_from_pose(self, pose) -> np.ndarray:
        """Gaps [m], shape (n,), at pose [x, y, z, roll, pitch, yaw] [m, rad]: the plant's model
        g_i = d0 - s_i . (t + R b_i - b_i) (``Plant.sensor_gaps_m``)."""
        q = self._pose_array(pose)
        rot = rotation_from_rpy(q[3], q[4], q[5])
        disp = self._b @ rot.T + q[:3] - self._b
        return self._d0 - np.einsum("ij,ij->i", disp, self._s)

    def voltages_from_pose(self, pose) -> np.ndarray:
        """Noise-free published voltages [V], shape (n,), at pose; gaps below 0.1 mm read as
        0.1 mm, as in ``Plant.hall_voltages`` (the output is on its rail there anyway)."""
        return self._model.voltage(np.maximum(self.gaps_from_pose(pose), _MIN_GAP_M))

    # -- the hot path --

    def _input(self, voltages_v) -> np.ndarray:
        v = voltages_v
        if not (isinstance(v, np.ndarray) and v.dtype == np.float64):
            try:
                v = np.asarray(v)
            except (TypeError, ValueError):
                v = None
            if v is None or v.dtype.kind not in "iuf":
                _fail("voltages_v", voltages_v, f"must be {self._n} real numbers [V]")
            v = v.astype(float)
        if v.shape != (self._n,):
            _fail("voltages_v", voltages_v,
                  f"must have shape ({self._n},) (one voltage per sensor {self._names})")
        return v

    def estimate(self, voltages_v) -> PoseEstimate:
        """Pose from the n published voltages [V] (order ``sensor_names``).

        A wrong length or non-numeric input raises ValueError (naming voltages_v); NaN, inf and
        saturated samples are data: flagged in ``valid`` and ``reason``, never raised or used.
        Cost with the default six sensors, measured on the 2-vCPU development machine (numpy
        ~1-2 us per operation there): about 61 us per call at the nominal pose (1 iteration),
        64 us for a combined motion (2 iterations), 55 us for ``method="linear"``; about 43 us
        of each is ``HallChainModel.gap``, the Gauss-Newton solve itself about 5-8 us.
        """
        v = self._input(voltages_v)
        gap_list, valid_list = self._model.gap_list(v.tolist())  # the scalar path: cheaper
        gaps, valid = np.array(gap_list), np.array(valid_list)
        gaps.setflags(write=False)
        valid.setflags(write=False)
        self._iterations = 0
        if all(valid_list):
            plan = self._full
        else:
            why = self._invalid_reason(v, valid)
            if self._n == 6:
                return self._invalid(gaps, valid, why)
            plan = self._plan_for(valid)
            if not plan.usable:
                return self._invalid(gaps, valid, f"{why}; {plan.why}")
        if self._linear:
            pose = np.array(plan.linear(gap_list))
        else:
            pose, self._iterations, converged = plan.solve(gap_list)
            if not converged:
                return self._invalid(gaps, valid, f"pose solve did not converge in "
                                     f"max_iterations = {self._max_iterations} Gauss-Newton "
                                     f"steps")
            pose = np.array(pose)
        pose.setflags(write=False)
        return PoseEstimate(pose, gaps, valid, True, "")

    # -- invalid samples --

    def _invalid(self, gaps: np.ndarray, valid: np.ndarray, why: str) -> PoseEstimate:
        pose = np.full(6, np.nan)
        pose.setflags(write=False)
        return PoseEstimate(pose, gaps, valid, False, why)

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
