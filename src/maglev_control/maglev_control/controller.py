"""The controller core: Hall voltages -> pose -> six I-PD loops -> allocation (paper section 5).

What the paper's analog boards did, digitally: six independent loops on the decoupled axes
(Eq. 53-58), each an I-PD (2-DOF PID with set-point weight 0 on P and D, so a set-point step does
not kick the coils), the gravity feed-forward on z from the hover trim current, then Eq. 65-71
with the saturation policy of ``allocation``.

Sequences (modes): ``idle`` (coils off, the body on its stops) -> ``levitate()`` -> ``levitating``
(the reference moves smoothly from the resting pose to the set-point) -> ``holding`` (set-point
steps) -> ``land()`` -> ``landing`` (the reference descends onto the stops) -> ``releasing`` (the
efforts fade to zero) -> ``idle``. The loops start bumplessly: at lift-off the integral terms are
set so that the first output equals the feed-forward.

No rclpy: the controller node wraps this. SI units; axes in REP-103 order.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Mapping, Optional, Tuple

import numpy as np

from maglev_control.allocation import Allocation, Allocator
from maglev_control.estimation import PoseEstimate, PoseEstimator
from maglev_control.pid import AntiWindup, Pid, PidConfig
from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine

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


#: DESIGN.md section 6: closed-loop poles -80, -80, -80, -400 rad/s on the corrected model.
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
    """Loop rate, gains, feed-forward, limits and sequence timing.

    trim_current_a: hover current of each levitating coil (gravity feed-forward u_z = 4 i0);
    the default is the accurate field model's 0.768 A (a test checks it against maglev_sim).
    rest_height_m: z of the body on its stops; landing descends to it minus ``land_press_m``.
    max_invalid_samples: consecutive unusable estimates that are bridged by holding the last
    efforts; one more and the controller releases the coils (fault).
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

    def __post_init__(self) -> None:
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


def _smoothstep(s: float) -> float:
    """Quintic 0 -> 1 with zero velocity and acceleration at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class Controller:
    """Six I-PD loops with allocation and the levitate/land sequences; see the module docstring."""

    def __init__(self, config: ControllerConfig = ControllerConfig(),
                 machine: Machine = DEFAULT, estimator: Optional[PoseEstimator] = None):
        self.config = config
        self.estimator = estimator or PoseEstimator(machine.sensors, machine.hall)
        self.allocator = Allocator(config.current_limit_a)
        self._ff = np.zeros(6)
        self._ff[2] = 4.0 * config.trim_current_a
        self._ff_list = self._ff.tolist()
        lim = self.allocator.effort_limits_a
        self._pids = [Pid(self._pid_config(k, g, lim)) for k, g in enumerate(config.gains)]
        self._setpoint = np.zeros(6)
        self._reference = np.zeros(6)
        self._mode = Mode.IDLE
        self._seq_t = 0.0
        self._seq_from = np.zeros(6)
        self._seq_to = np.zeros(6)
        self._efforts = np.zeros(6)
        self._release_from = np.zeros(6)
        self._invalid = 0
        self._last_estimate: Optional[PoseEstimate] = None
        self.fault = ""

    def _pid_config(self, k: int, g: AxisGains, lim) -> PidConfig:
        return PidConfig(kp=g.kp, ki=g.ki, kd=g.kd, tau_s=g.tau, setpoint_weight_p=0.0,
                         setpoint_weight_d=0.0, output_min=-lim[k] - self._ff[k],
                         output_max=lim[k] - self._ff[k], antiwindup=self.config.antiwindup)

    # --- state ----------------------------------------------------------------------------
    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def setpoint(self) -> np.ndarray:
        return self._setpoint.copy()

    @property
    def reference(self) -> np.ndarray:
        return self._reference.copy()

    def gains(self, axis: str) -> AxisGains:
        return self.config.gains[_axis_index(axis)]

    @property
    def pids(self) -> Tuple[Pid, ...]:
        return tuple(self._pids)

    # --- set-points and gains -------------------------------------------------------------
    def check_setpoint(self, values: Mapping[str, float]) -> np.ndarray:
        """The set-point with ``values`` applied; ValueError (value and range) if any is bad."""
        new = self._setpoint.copy()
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
        self._setpoint = new
        if self._mode == Mode.LEVITATING:
            self._seq_to = new.copy()
        elif self._mode == Mode.HOLDING:
            self._reference = new.copy()

    def set_gains(self, axis: str, gains: AxisGains) -> None:
        """Retune one axis, bumplessly (the integral is stored as the term)."""
        k = _axis_index(axis)
        if not isinstance(gains, AxisGains):
            raise ValueError(f"gains = {gains!r} is invalid: must be AxisGains")
        self._pids[k].retune(self._pid_config(k, gains, self.allocator.effort_limits_a))
        g = list(self.config.gains)
        g[k] = gains
        self.config = dataclasses.replace(self.config, gains=tuple(g))

    # --- sequences ------------------------------------------------------------------------
    def levitate(self) -> None:
        """Lift off from the present pose to the set-point along a smooth reference."""
        if self._mode in (Mode.LEVITATING, Mode.HOLDING):
            return
        if self._mode != Mode.IDLE:
            raise ControllerStateError(f"cannot levitate while {self._mode.value}: wait for idle")
        est = self._last_estimate
        if est is None or not est.ok:
            raise ControllerStateError("cannot levitate: no valid pose estimate yet "
                                       f"({est.reason if est else 'no Hall sample received'})")
        self.fault = ""
        start = est.pose.copy()
        for k, pid in enumerate(self._pids):
            # bumpless start: u = -kp y + I + D = 0 (the feed-forward alone) at the first sample
            pid.reset(integral=self.config.gains[k].kp * start[k])
        self._begin(Mode.LEVITATING, start, self._setpoint)

    def land(self) -> None:
        """Descend onto the stops, then release the coils."""
        if self._mode in (Mode.IDLE, Mode.LANDING, Mode.RELEASING):
            return
        target = np.zeros(6)
        target[2] = self.config.rest_height_m - self.config.land_press_m
        self._begin(Mode.LANDING, self._reference, target)

    def abort(self, reason: str) -> None:
        """Release the coils now (stale sensors, lost driver): fade the efforts to zero."""
        if self._mode in (Mode.IDLE, Mode.RELEASING):
            return
        self.fault = reason
        self._release()

    def _begin(self, mode: Mode, start, target) -> None:
        self._mode = mode
        self._seq_t = 0.0
        self._seq_from = np.array(start, dtype=float)
        self._seq_to = np.array(target, dtype=float)
        self._reference = self._seq_from.copy()

    def _release(self) -> None:
        self._mode = Mode.RELEASING
        self._seq_t = 0.0
        self._release_from = self._efforts.copy()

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
        alloc = None
        mode = self._mode
        if mode == Mode.IDLE:
            self._efforts = np.zeros(6)
            return ControlOutput(np.zeros(14), self._efforts.copy(), self._reference.copy(), est,
                                 mode, None, self.fault)
        if mode == Mode.RELEASING:
            self._seq_t += dt
            s = 1.0 - min(self._seq_t / self.config.release_duration_s, 1.0)
            self._efforts = self._release_from * s
            if s <= 0.0:
                self._mode = Mode.IDLE
                for pid in self._pids:
                    pid.reset()
        elif not est.ok:
            self._invalid += 1
            if self._invalid > self.config.max_invalid_samples:
                self.abort(f"no valid pose for {self._invalid} samples: {est.reason}")
        else:
            self._invalid = 0
            self._advance_reference(dt)
            ff = self._ff_list
            pose, ref = est.pose.tolist(), self._reference.tolist()  # floats: cheaper in Pid
            self._efforts = np.array([ff[k] + pid.update(ref[k], pose[k], dt)
                                      for k, pid in enumerate(self._pids)])
        alloc = self.allocator.allocate(self._efforts)
        return ControlOutput(alloc.currents_a, alloc.efforts_a, self._reference.copy(), est,
                             self._mode, alloc, self.fault)

    def _no_sample(self) -> PoseEstimate:
        n = len(self.estimator.sensor_names)
        return PoseEstimate(np.full(6, np.nan), np.full(n, np.nan), np.zeros(n, bool), False,
                            "no Hall sample")

    def _advance_reference(self, dt: float) -> None:
        if self._mode not in (Mode.LEVITATING, Mode.LANDING):
            return
        dur = (self.config.levitate_duration_s if self._mode == Mode.LEVITATING
               else self.config.land_duration_s)
        self._seq_t += dt
        s = _smoothstep(self._seq_t / dur)
        self._reference = self._seq_from + (self._seq_to - self._seq_from) * s
        if self._seq_t >= dur:
            if self._mode == Mode.LEVITATING:
                self._mode = Mode.HOLDING
                self._reference = self._setpoint.copy()
            else:
                self._release()


def _axis_index(axis: str) -> int:
    try:
        return AXIS_NAMES.index(axis)
    except ValueError:
        raise ValueError(f"axis = {axis!r} is invalid: allowed {AXIS_NAMES}") from None
