"""The controller core: Hall voltages -> pose -> the control law -> allocation (paper section 5).

The law is chosen by ``ControllerConfig.law`` (the node's ``control_law``). ``ipd``: what the
paper's analog boards did, digitally: six independent loops on the decoupled axes (Eq. 53-58),
each an I-PD (2-DOF PID with set-point weight 0 on P and D, so a set-point step does not kick
the coils). ``lqg``: the model-based law (``maglev_control.lqg``: a Kalman estimate, state
feedback with integral action, shaped moves with feedforward), whose filter runs under either
law. Then the gravity feed-forward on z from the hover trim current, and Eq. 65-71 with the
saturation policy of ``allocation``. A switch of law is bumpless on the stops or while holding
(``set_law``).

Sequences (modes): ``idle`` (coils off, the body on its stops) -> ``levitate()`` -> ``levitating``
(the reference moves smoothly from the resting pose to the set-point) -> ``holding`` (set-point
steps) -> ``land()`` -> ``landing`` (the reference descends onto the stops) -> ``releasing`` (the
efforts fade to zero) -> ``idle``. The loops start bumplessly: at lift-off the integral terms are
set so that the first output equals the feed-forward.

The cycle is compiled (``update``, and ``cycle`` with the pose estimate in the same call) over
the controller's state record (``ControllerState``: arrays, the six loops' parameter and state
rows among them); the ``Controller`` object owns the record and runs the sequences' events
(levitate, land, abort, set-point steps, retuning) on it. The controller node, the offline
closed loop and the benchmark run the same functions.

No rclpy: the controller node wraps this. SI units; axes in REP-103 order.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Mapping, Optional, Tuple

import numpy as np
import scipy.linalg
from numba import njit

from maglev_control import allocation, estimation, lqg, pid
from maglev_control.allocation import Allocation, Allocator
from maglev_control.estimation import PoseEstimate, PoseEstimator
from maglev_control.lqg import ModelBasedLaw
from maglev_control.lqg_design import LqgConfig
from maglev_control.pid import AntiWindup, Pid, PidConfig
from maglev_description.compiled import Bound
from maglev_description.machine import AXIS_NAMES, COIL_NAMES, DEFAULT, Machine

#: Allowed ranges of the gains (refused outside, with the range in the message).
GAIN_RANGES = {"kp": (0.0, 1e6), "ki": (0.0, 1e8), "kd": (0.0, 1e4), "tau": (0.0, 1.0)}


class ControllerStateError(RuntimeError):
    """A sequence was asked for in a mode that cannot start it; the message says what to do."""


class Mode(str, enum.Enum):
    IDLE = "idle"
    LEVITATING = "levitating"
    HOLDING = "holding"
    LANDING = "landing"
    RELEASING = "releasing"


#: Mode codes in the state record (``Mode`` in this order).
IDLE, LEVITATING, HOLDING, LANDING, RELEASING = range(5)
MODES = (Mode.IDLE, Mode.LEVITATING, Mode.HOLDING, Mode.LANDING, Mode.RELEASING)
#: Fault codes: none, or the release after too many unusable estimates (the Python side holds
#: the text of every fault).
NO_FAULT, NO_VALID_POSE = 0, 1
#: Indices into ``ControllerState.scalars``.
MODE, SEQ_T, INVALID, ITERATIONS, LEVITATE_S, LAND_S, RELEASE_S, MAX_INVALID, FAULT, \
    LAST_OK, LAW = range(11)
#: The control laws (``control_law``; their codes in ``scalars[LAW]``): the paper's six I-PD
#: loops, and the model-based law (``maglev_control.lqg``).
LAWS = ("ipd", "lqg")
IPD, LQG = range(2)

#: The controller's state record: ``scalars`` (mode, sequence time, consecutive unusable
#: estimates, iterations of the last solve, the three sequence durations, the unusable
#: estimates bridged, the fault code, whether the last estimate was usable, the law); per axis
#: the gravity feed-forward, set-point, reference, sequence start and end, efforts, the efforts
#: a release fades from, the efforts applied after the saturation policy, the axes it limited;
#: the 14 coil currents; the I-PD loops' parameter and state rows (6 x 10 each); the last
#: estimate's gaps, sensor validity and pose; then the model-based law's arrays
#: (``lqg.state_arrays``: per axis its model, filter and feedback gains, the filter's prior and
#: posterior, the estimate, the innovations and the moves).
ControllerState = namedtuple("ControllerState", (
    "scalars", "ff", "setpoint", "reference", "seq_from", "seq_to", "efforts", "release_from",
    "applied", "limited", "currents", "pid_par", "pid_st", "gaps", "valid", "pose")
    + tuple(lqg.state_arrays()))


@njit(cache=True)
def clear_of_stops(mode):
    """Whether the body flies clear of its stops in the mode code ``mode`` (levitating or
    holding): the sensor checks that need a free body run then."""
    return mode == LEVITATING or mode == HOLDING


#: ``clear_of_stops`` as plain Python (its source; itself under NUMBA_DISABLE_JIT).
_CLEAR_OF_STOPS_PY = getattr(clear_of_stops, "py_func", clear_of_stops)


@njit(cache=True)
def _smoothstep(s):
    """Quintic 0 -> 1 with zero velocity and acceleration at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@njit(cache=True)
def release(cs):
    """Start fading the efforts to zero (mode releasing)."""
    cs.scalars[MODE] = RELEASING
    cs.scalars[SEQ_T] = 0.0
    cs.release_from[:] = cs.efforts


@njit(cache=True)
def _advance_reference(cs, dt):
    mode = int(cs.scalars[MODE])
    if mode != LEVITATING and mode != LANDING:
        return
    dur = cs.scalars[LEVITATE_S] if mode == LEVITATING else cs.scalars[LAND_S]
    cs.scalars[SEQ_T] += dt
    s = _smoothstep(cs.scalars[SEQ_T] / dur)
    for k in range(6):
        cs.reference[k] = cs.seq_from[k] + (cs.seq_to[k] - cs.seq_from[k]) * s
    if cs.scalars[SEQ_T] >= dur:
        if mode == LEVITATING:
            cs.scalars[MODE] = HOLDING
            cs.reference[:] = cs.setpoint
        else:
            release(cs)


@njit(cache=True)
def update(cs, ak, usable, dt):
    """One control cycle after the estimate (``cs.pose``; ``usable``: it is) over dt [s]: the
    modes, the law (the six I-PD loops with the feed-forward, or the model-based law), the
    allocation (into cs.applied, cs.currents, cs.limited), the model-based filter (under either
    law). An unusable estimate holds the efforts; more than MAX_INVALID in a row release the
    coils (fault NO_VALID_POSE)."""
    mode = int(cs.scalars[MODE])
    cs.scalars[LAST_OK] = 1.0 if usable else 0.0
    if mode == IDLE:
        cs.efforts[:] = 0.0
        cs.applied[:] = 0.0
        cs.currents[:] = 0.0
        cs.limited[:] = False
        lqg.rest(cs, usable)
        return
    lqg.observe(cs, usable, mode == LEVITATING or mode == LANDING, dt)
    if mode == RELEASING:
        cs.scalars[SEQ_T] += dt
        s = 1.0 - min(cs.scalars[SEQ_T] / cs.scalars[RELEASE_S], 1.0)
        for k in range(6):
            cs.efforts[k] = cs.release_from[k] * s
        if s <= 0.0:
            cs.scalars[MODE] = IDLE
            for k in range(6):
                pid.reset(cs.pid_st[k], 0.0)
    elif not usable:
        cs.scalars[INVALID] += 1.0
        if cs.scalars[INVALID] > cs.scalars[MAX_INVALID]:
            cs.scalars[FAULT] = NO_VALID_POSE
            release(cs)
    else:
        cs.scalars[INVALID] = 0.0
        _advance_reference(cs, dt)
        if int(cs.scalars[LAW]) == IPD:
            for k in range(6):
                cs.efforts[k] = cs.ff[k] + pid.update(cs.pid_par[k], cs.pid_st[k],
                                                      cs.reference[k], cs.pose[k], dt, 0.0)
        else:
            now = int(cs.scalars[MODE])
            sequence = now == LEVITATING or now == LANDING
            if now == HOLDING:
                lqg.advance_moves(cs, dt)
            lqg.control(cs, sequence, cs.scalars[SEQ_T],
                        cs.scalars[LEVITATE_S] if now == LEVITATING else cs.scalars[LAND_S], dt)
    allocation.allocate(ak, cs.efforts, cs.applied, cs.currents, cs.limited)
    lqg.predict(cs)


@njit(cache=True)
def cycle(cs, ak, hk, plan, linear_only, volts, dt):
    """The whole cycle from the Hall voltages [V] of the full layout: the estimate (into
    cs.gaps, cs.valid, cs.pose), then ``update``. Returns the estimate's code
    (estimation.OK, INVALID_SAMPLE, NOT_CONVERGED)."""
    code, it = estimation.estimate(hk, plan, linear_only, volts, cs.gaps, cs.valid, cs.pose)
    cs.scalars[ITERATIONS] = it
    update(cs, ak, code == estimation.OK, dt)
    return code


@dataclass(frozen=True)
class AxisGains:
    """Gains of one axis: kp [A/m or A/rad], ki [A/(m s)], kd [A s/m], tau [s] (derivative
    filter time constant)."""

    kp: float
    ki: float
    kd: float
    tau: float

    def __post_init__(self) -> None:
        for name, (lo, hi) in GAIN_RANGES.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} is invalid: allowed [{lo:g}, {hi:g}]")


#: docs/physics.md section 6: closed-loop poles -80, -80, -80, -400 rad/s on the corrected model.
DEFAULT_GAINS: Tuple[AxisGains, ...] = (
    AxisGains(2.277e4, 5.678e5, 285.1, 1.563e-3),  # x
    AxisGains(2.277e4, 5.678e5, 285.1, 1.563e-3),  # y
    AxisGains(3519.0, 1.001e5, 49.87, 1.566e-3),  # z
    AxisGains(271.3, 7300.0, 3.656, 1.564e-3),  # roll
    AxisGains(271.3, 7300.0, 3.656, 1.564e-3),  # pitch
    AxisGains(1212.0, 3.051e4, 15.32, 1.563e-3),  # yaw
)


@dataclass(frozen=True)
class ControllerConfig:
    """Loop rate, gains, feed-forward, limits, sequence timing and the control law.

    trim_current_a: hover current of each levitating coil (gravity feed-forward u_z = 4 i0);
    the default is the accurate field model's 0.768 A (a test checks it against maglev_sim).
    rest_height_m: z of the body on its stops; landing descends to it minus ``land_press_m``.
    max_invalid_samples: consecutive unusable estimates that are bridged by holding the last
    efforts; one more and the controller releases the coils (fault).
    law: "ipd" (the paper's loops, ``gains``) or "lqg" (the model-based law, ``lqg``).
    """

    rate_hz: float = 1000.0
    gains: Tuple[AxisGains, ...] = DEFAULT_GAINS
    trim_current_a: float = 0.768
    current_limit_a: float = 2.0
    setpoint_limit_m: float = 1e-3
    setpoint_limit_rad: float = math.radians(1.0)
    levitate_duration_s: float = 0.5
    land_duration_s: float = 0.5
    release_duration_s: float = 0.1
    rest_height_m: float = -1.52e-3
    land_press_m: float = 0.05e-3
    max_invalid_samples: int = 10
    antiwindup: AntiWindup = AntiWindup.CLAMP
    law: str = "ipd"
    lqg: LqgConfig = LqgConfig()

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"law = {self.law!r} is invalid: allowed {', '.join(LAWS)}")
        if not isinstance(self.lqg, LqgConfig):
            raise ValueError(f"lqg = {self.lqg!r} is invalid: must be an LqgConfig")
        if len(self.gains) != 6 or not all(isinstance(g, AxisGains) for g in self.gains):
            raise ValueError("gains must be 6 AxisGains in the order x, y, z, roll, pitch, yaw")
        for name in ("rate_hz", "trim_current_a", "current_limit_a", "setpoint_limit_m",
                     "setpoint_limit_rad", "levitate_duration_s", "land_duration_s",
                     "release_duration_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r} is invalid: allowed (0, inf)")
        if not (isinstance(self.max_invalid_samples, int) and self.max_invalid_samples >= 0):
            raise ValueError(f"max_invalid_samples = {self.max_invalid_samples!r} is invalid: "
                             "allowed integers >= 0")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def setpoint_limits(self) -> Tuple[float, ...]:
        return (self.setpoint_limit_m,) * 3 + (self.setpoint_limit_rad,) * 3


@dataclass(frozen=True)
class ControlOutput:
    """One control cycle: coil commands [A], applied efforts [A], reference, estimate, mode."""

    currents_a: np.ndarray
    efforts_a: np.ndarray
    reference: np.ndarray
    estimate: PoseEstimate
    mode: Mode
    allocation: Optional[Allocation]
    fault: str = ""


class Controller:
    """Six I-PD loops or the model-based law, with allocation and the levitate/land sequences;
    see the module docstring. ``state`` is the record the compiled cycle takes; ``pids`` the
    loops' views of their rows, ``model_based`` the model-based law on the same record."""

    def __init__(self, config: ControllerConfig = ControllerConfig(),
                 machine: Machine = DEFAULT, estimator: Optional[PoseEstimator] = None):
        self.config = config
        self.estimator = estimator or PoseEstimator(machine.sensors, machine.hall)
        self.allocator = Allocator(config.current_limit_a)
        n = len(self.estimator.sensor_names)
        z6 = lambda: np.zeros(6)  # noqa: E731
        self.state = cs = ControllerState(
            np.zeros(11), z6(), z6(), z6(), z6(), z6(), z6(), z6(), z6(),
            np.zeros(6, dtype=np.bool_), np.zeros(len(COIL_NAMES)),
            np.zeros((6, len(pid.PID_PARAMETERS))), np.zeros((6, len(pid.PID_STATE))),
            np.zeros(n), np.zeros(n, dtype=np.bool_), z6(), **lqg.state_arrays())
        cs.ff[2] = 4.0 * config.trim_current_a
        cs.scalars[LAW] = LAWS.index(config.law)
        self._write_timing()
        lim = self.allocator.effort_limits_a
        self._pids = [Pid(self._pid_config(k, g, lim), cs.pid_par[k], cs.pid_st[k])
                      for k, g in enumerate(config.gains)]
        self.model_based = ModelBasedLaw(cs, config.lqg, config.period_s,
                                         config.current_limit_a, config.trim_current_a, machine)
        self._last_estimate: Optional[PoseEstimate] = None
        self._last_reason = "no Hall sample received"
        self.failed_sensors = np.zeros(len(self.estimator.sensor_names), dtype=bool)
        self.sensors_failed = False  # failed_sensors.any(), kept for the cycle (cheaper)
        self._degraded_plans: dict = {}
        self._nominal_gaps = self.estimator.gaps_from_pose(np.zeros(6))
        #: the compiled cycle applies: six sensors (no redundant subsets to solve)
        self.compiled_cycle = n == 6
        self._cycle_call = Bound(cycle)  # without numba's per-call dispatch
        self.fault = ""

    def _write_timing(self) -> None:
        c, sc = self.config, self.state.scalars
        sc[LEVITATE_S], sc[LAND_S], sc[RELEASE_S] = (c.levitate_duration_s, c.land_duration_s,
                                                     c.release_duration_s)
        sc[MAX_INVALID] = c.max_invalid_samples

    def _pid_config(self, k: int, g: AxisGains, lim) -> PidConfig:
        ff = self.state.ff[k]
        return PidConfig(kp=g.kp, ki=g.ki, kd=g.kd, tau_s=g.tau, setpoint_weight_p=0.0,
                         setpoint_weight_d=0.0, output_min=-lim[k] - ff,
                         output_max=lim[k] - ff, antiwindup=self.config.antiwindup)

    # --- state ----------------------------------------------------------------------------
    @property
    def mode(self) -> Mode:
        return MODES[int(self.state.scalars[MODE])]

    @property
    def law(self) -> str:
        """The control law in use (``LAWS``)."""
        return LAWS[int(self.state.scalars[LAW])]

    @property
    def estimate(self) -> np.ndarray:
        """The model-based filter's estimate of the pose [m, rad] (under either law)."""
        return self.state.estimate.copy()

    @property
    def setpoint(self) -> np.ndarray:
        return self.state.setpoint.copy()

    @property
    def reference(self) -> np.ndarray:
        return self.state.reference.copy()

    def gains(self, axis: str) -> AxisGains:
        return self.config.gains[_axis_index(axis)]

    @property
    def pids(self) -> Tuple[Pid, ...]:
        return tuple(self._pids)

    @property
    def invalid_samples(self) -> int:
        """Consecutive unusable estimates so far."""
        return int(self.state.scalars[INVALID])

    def set_timing(self, **durations: float) -> None:
        """Change ``levitate_duration_s`` / ``land_duration_s`` (ValueError as the config)."""
        self.config = dataclasses.replace(self.config, **durations)
        self._write_timing()

    # --- set-points and gains -------------------------------------------------------------
    def check_setpoint(self, values: Mapping[str, float]) -> np.ndarray:
        """The set-point with ``values`` applied; ValueError (value and range) if any is bad."""
        new = self.state.setpoint.copy()
        limits = self.config.setpoint_limits()
        for axis, v in values.items():
            k = _axis_index(axis)
            unit = "m" if k < 3 else "rad"
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    and abs(v) <= limits[k]):
                raise ValueError(f"setpoint.{axis} = {v!r} is invalid: allowed "
                                 f"[{-limits[k]:g}, {limits[k]:g}] {unit}")
            new[k] = float(v)
        return new

    def set_setpoint(self, values: Mapping[str, float]) -> None:
        """Step the set-point of one or several axes at once (atomic: all or nothing)."""
        new = self.check_setpoint(values)
        cs = self.state
        cs.setpoint[:] = new
        if self.mode == Mode.LEVITATING:
            cs.seq_to[:] = new
        elif self.mode == Mode.HOLDING:
            if self.law == "lqg":
                self.model_based.plan(new)  # shaped moves from where the reference is
            else:
                cs.reference[:] = new

    def set_gains(self, axis: str, gains: AxisGains) -> None:
        """Retune one axis, bumplessly (the integral is stored as the term)."""
        k = _axis_index(axis)
        if not isinstance(gains, AxisGains):
            raise ValueError(f"gains = {gains!r} is invalid: must be AxisGains")
        self._pids[k].retune(self._pid_config(k, gains, self.allocator.effort_limits_a))
        g = list(self.config.gains)
        g[k] = gains
        self.config = dataclasses.replace(self.config, gains=tuple(g))

    def set_law(self, law: str) -> None:
        """Switch the control law: at once on the stops (idle) or holding, bumplessly (the new
        law's first command is the old one's last, up to the next sample's news); refused
        (ControllerStateError, with the reason) while a sequence runs. ValueError for a name not
        in LAWS."""
        self.check_law(law)
        if law == self.law:
            return
        mode = self.mode
        cs = self.state
        if mode is Mode.HOLDING:
            last = cs.efforts.copy()
            if law == "lqg":  # the filter has been running: a move from where it says the
                self.model_based.take_over(cs.setpoint, last)  # body is, the rest matched
            else:  # each loop's integral so that its first output is the last effort
                self.model_based.stop_moves()
                cs.reference[:] = cs.setpoint
                for k, p in enumerate(self._pids):
                    p.reset(integral=float(last[k] - cs.ff[k]
                                           + self.config.gains[k].kp * cs.pose[k]))
        cs.scalars[LAW] = LAWS.index(law)
        self.config = dataclasses.replace(self.config, law=law)

    def check_law(self, law: str) -> None:
        """What ``set_law(law)`` would refuse, raised without changing anything."""
        if law not in LAWS:
            raise ValueError(f"control_law = {law!r} is invalid: allowed {', '.join(LAWS)}")
        mode = self.mode
        if law != self.law and mode not in (Mode.IDLE, Mode.HOLDING):
            raise ControllerStateError(f"control_law = {law!r} refused while {mode.value}: "
                                       "switch on the stops or while holding")

    def set_lqg(self, config: LqgConfig) -> None:
        """Retune the model-based law (new filters and feedback from ``config``), bumplessly."""
        if not isinstance(config, LqgConfig):
            raise ValueError(f"lqg = {config!r} is invalid: must be an LqgConfig")
        cs = self.state
        mode = self.mode
        sequence = mode in (Mode.LEVITATING, Mode.LANDING)
        dur = cs.scalars[LEVITATE_S] if mode is Mode.LEVITATING else cs.scalars[LAND_S]
        self.model_based.retune(config, sequence=sequence,
                                seq_t=cs.scalars[SEQ_T] + self.config.period_s, seq_dur=dur)
        self.config = dataclasses.replace(self.config, lqg=config)

    # --- sequences ------------------------------------------------------------------------
    def levitate(self) -> None:
        """Lift off from the present pose to the set-point along a smooth reference."""
        if self.mode in (Mode.LEVITATING, Mode.HOLDING):
            return
        if self.mode != Mode.IDLE:
            raise ControllerStateError(f"cannot levitate while {self.mode.value}: wait for idle")
        cs = self.state
        if not cs.scalars[LAST_OK]:
            raise ControllerStateError(f"cannot levitate: no valid pose estimate yet "
                                       f"({self._last_reason})")
        self.fault = ""
        cs.scalars[FAULT] = NO_FAULT
        self._write_timing()  # a fault landing's own duration ends with it
        self.failed_sensors[:] = False
        self.sensors_failed = False
        start = cs.pose.copy()
        for k, p in enumerate(self._pids):
            # bumpless start: u = -kp y + I + D = 0 (the feed-forward alone) at the first sample
            p.reset(integral=self.config.gains[k].kp * start[k])
        self.model_based.start(start)
        self._begin(Mode.LEVITATING, start, cs.setpoint)

    def land(self, duration_s: Optional[float] = None) -> None:
        """Descend onto the stops, then release the coils; over ``duration_s`` [s] (a fault
        landing) instead of ``land_duration_s``."""
        cs = self.state
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s = {duration_s!r} is invalid: allowed > 0 s")
        target = np.zeros(6)
        target[2] = self.config.rest_height_m - self.config.land_press_m
        if self.mode is Mode.LANDING:
            # a fault landing during a landing: from where the reference is, over what is left
            # of the landing or the new duration, whichever is shorter (never a jump, never a
            # release in mid-air)
            left = cs.scalars[LAND_S] - cs.scalars[SEQ_T]
            if duration_s is not None and duration_s < left:
                self._begin(Mode.LANDING, cs.reference.copy(), target)
                cs.scalars[LAND_S] = duration_s
            return
        if self.mode in (Mode.IDLE, Mode.RELEASING):
            return
        if duration_s is not None:
            cs.scalars[LAND_S] = duration_s
        self.model_based.stop_moves()
        self._begin(Mode.LANDING, cs.reference, target)

    def lose_coils(self, coils) -> float:
        """These coils deliver nothing: from now on the efforts are distributed over the others
        (allocation.distribution_without, the general saturation policy). Returns the largest
        coil current the hover needs then [A] (the weight alone; beyond the current limit the
        caller must land). ValueError when the coils left cannot act on all six axes."""
        lost = tuple(dict.fromkeys(tuple(self.allocator.lost) + tuple(coils)))
        self.allocator = Allocator(self.config.current_limit_a, lost=lost)
        return float(np.abs(self.allocator.D @ self.state.ff).max())

    def restore_coils(self) -> None:
        """Every coil delivers again: the distribution of Eq. 65-71."""
        if self.allocator.lost:
            self.allocator = Allocator(self.config.current_limit_a)

    def fail_sensors(self, indices) -> None:
        """These sensors have failed: from now on their outputs are replaced (``substitute``)
        and the loops go on with the others (a controlled landing instead of a drop). Cleared
        by the next levitate."""
        self.failed_sensors[np.asarray(indices, dtype=np.int64)] = True
        self.sensors_failed = bool(self.failed_sensors.any())

    def _degraded(self, failed: Tuple[int, ...]):
        """For the failed sensors F: N, a basis of the motions the others cannot see (the null
        space of their rows of the small-motion map M), and the inverse of M with the rows of F
        replaced by N^T."""
        plan = self._degraded_plans.get(failed)
        if plan is None:
            m = self.estimator.gap_map
            good = np.ones(m.shape[0], dtype=bool)
            good[list(failed)] = False
            null = scipy.linalg.null_space(m[good])
            a = m.copy()
            a[list(failed)] = null.T
            plan = self._degraded_plans[failed] = (good, null, np.linalg.inv(a))
        return plan

    def substitute(self, voltages_v: np.ndarray) -> np.ndarray:
        """``voltages_v`` with the failed sensors' outputs replaced (a new array): the pose
        that the healthy sensors see, with the motions they cannot see held at the reference
        (small-motion map; exact in translation), gives the failed ones' outputs by the model.
        The loops then act on what is observed, and the unobserved motion is left to follow its
        reference: on an open-loop-unstable lateral axis it drifts, so that landing is quick."""
        failed = tuple(np.nonzero(self.failed_sensors)[0].tolist())
        out = np.array(voltages_v, dtype=float)
        if not failed:
            return out
        good, null, inverse = self._degraded(failed)
        gaps, _ = self.estimator.chain_model.gap(out)
        dg = gaps - self._nominal_gaps
        b = dg.copy()
        b[list(failed)] = null.T @ self.state.reference
        pose = inverse @ b
        if not np.isfinite(pose).all():  # a healthy sensor gave no gap either: no pose
            out[list(failed)] = math.nan
            return out
        out[list(failed)] = self.estimator.voltages_from_pose(pose)[list(failed)]
        return out

    def abort(self, reason: str) -> None:
        """Release the coils now (stale sensors, lost driver): fade the efforts to zero."""
        if self.mode in (Mode.IDLE, Mode.RELEASING):
            return
        self.fault = reason
        release(self.state)

    def _begin(self, mode: Mode, start, target) -> None:
        cs = self.state
        cs.scalars[MODE] = MODES.index(mode)
        cs.scalars[SEQ_T] = 0.0
        cs.seq_from[:] = start
        cs.seq_to[:] = target
        cs.reference[:] = cs.seq_from

    def _note_fault(self) -> None:
        """The text of a fault the compiled cycle raised."""
        if self.state.scalars[FAULT] == NO_VALID_POSE and not self.fault:
            self.fault = f"no valid pose for {self.invalid_samples} samples: {self._last_reason}"

    # --- the cycle ------------------------------------------------------------------------
    def update(self, voltages_v, dt_s: Optional[float] = None) -> ControlOutput:
        """One control cycle from the Hall voltages [V]; ``dt_s`` defaults to the period.
        ``voltages_v=None`` is a cycle without a sample (a stale sensor stream): it counts as an
        unusable estimate, so the last efforts are held, and a release keeps fading."""
        dt = self.config.period_s if dt_s is None else dt_s
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt_s = {dt_s!r} is invalid: allowed (0, inf)")
        est = (self._no_sample() if voltages_v is None
               else self.estimator.estimate(voltages_v))
        self._last_estimate = est
        cs = self.state
        if est.ok:
            cs.pose[:] = est.pose
        else:
            self._last_reason = est.reason
        mode = self.mode
        update(cs, self.allocator.consts, est.ok, float(dt))
        self._note_fault()
        if mode == Mode.IDLE:
            return ControlOutput(np.zeros(14), cs.efforts.copy(), cs.reference.copy(), est,
                                 mode, None, self.fault)
        alloc = Allocation(cs.currents.copy(), cs.applied.copy(),
                           tuple(cs.limited.tolist()), 1.0)
        return ControlOutput(alloc.currents_a, alloc.efforts_a, cs.reference.copy(), est,
                             self.mode, alloc, self.fault)

    def cycle(self, voltages_v: np.ndarray, dt_s: float) -> int:
        """The node's cycle: ``update`` in one compiled call, its results in ``state`` (no
        output objects). ``voltages_v``: a float64 array of the n sensors; dt_s > 0. Returns
        the estimate's code (estimation.OK, INVALID_SAMPLE, NOT_CONVERGED); ``last_reason``
        says why a sample gave no pose. Six sensors; a redundant layout takes ``update``."""
        if not self.compiled_cycle:
            est = self.update(voltages_v, dt_s).estimate
            return estimation.OK if est.ok else estimation.INVALID_SAMPLE
        code = self._cycle_call(*self.cycle_arguments(), voltages_v, dt_s)
        self.note_cycle(code, voltages_v)
        return code

    def cycle_arguments(self) -> tuple:
        """What ``cycle`` (the compiled function) takes before the voltages: the state record,
        the allocation's and the Hall chain's constants, the estimate's plan, whether it is
        linear (the current ones: the plan changes when a sensor fails)."""
        est = self.estimator
        return (self.state, self.allocator.consts, est.chain_model.consts, est.plan,
                est.method == "linear")

    @property
    def clear_of_stops(self) -> bool:
        """Whether the body flies clear of its stops (levitating or holding); the compiled
        function's Python, without numba's per-call dispatch."""
        return _CLEAR_OF_STOPS_PY(int(self.state.scalars[MODE]))

    def note_cycle(self, code: int, voltages_v) -> None:
        """A compiled cycle (``cycle``, or a caller's that contains it) ran on ``voltages_v``
        with the estimate's ``code``: keep why an unusable sample gave no pose."""
        self._last_estimate = None
        if code != estimation.OK:
            self.note_unusable(code, voltages_v)

    def note_unusable(self, code: int, voltages_v) -> None:
        """A compiled cycle found the sample ``voltages_v`` unusable (``code``): keep why, and
        the text of a fault it raised."""
        est = self.estimator
        self._last_reason = (est.invalid_reason(voltages_v) if code == estimation.INVALID_SAMPLE
                             else est.not_converged_reason())
        self._note_fault()

    @property
    def last_reason(self) -> str:
        """Why the last unusable sample gave no pose."""
        return self._last_reason

    def _no_sample(self) -> PoseEstimate:
        n = len(self.estimator.sensor_names)
        return PoseEstimate(np.full(6, np.nan), np.full(n, np.nan), np.zeros(n, bool), False,
                            "no Hall sample")


def _axis_index(axis: str) -> int:
    try:
        return AXIS_NAMES.index(axis)
    except ValueError:
        raise ValueError(f"axis = {axis!r} is invalid: allowed {AXIS_NAMES}") from None


def warm() -> None:
    """Compile (or load from numba's cache) what the controller node calls, before it joins
    the graph: the estimate, the compiled cycle and the per-call loop."""
    from maglev_control import sensor_check

    c = Controller()
    v = c.estimator.voltages_from_pose(np.zeros(6))
    c.cycle(v, c.config.period_s)
    c.update(v, c.config.period_s)
    c.estimator.estimate(v)
    # what a fault brings into the loop: the sensor checks, the allocation without a coil
    sensor_check.SensorCheck(c.estimator.sensor_names, 18.0, 1e-6, 1e-3).update(v, True)
    c.lose_coils(["G"])
    c.cycle(v, c.config.period_s)
