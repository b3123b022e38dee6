"""A discrete PID with set-point weighting, a filtered derivative and anti-windup.

This is only the algorithm, modelled on control_toolbox's ``Pid``: ``update`` is a compiled
function over a loop's parameter row (``parameters``) and state row (``PID_STATE``), which the
controller keeps for its six loops in two 6 x 10 arrays and runs in its compiled cycle; the
``Pid`` object is a loop's view of its two rows. Reading parameters and topics is the
controller node's job.

Control law at sample k, with r the set-point, y the measurement, f the feedforward and dt the
time since the previous update (Astrom & Hagglund, *Advanced PID Control*, ch. 3):

    P_k = kp (beta r_k - y_k)
    I_k = the integral term (already multiplied by ki), from the errors e_0 ... e_{k-1}
    D_k = kd v_k, where v is the backward-Euler discretisation of s / (tau s + 1) applied to
          w = gamma r - y:  v_k = (tau v_{k-1} + w_k - w_{k-1}) / (tau + dt)
    u_unsat = P_k + I_k + D_k + f_k,   u_k = clamp(u_unsat, output_min, output_max)

- Derivative: backward Euler keeps the single pole a = tau / (tau + dt) in [0, 1) for every
  tau >= 0 and dt > 0. It is stable and never rings. With tau = 0 it becomes the plain difference
  (w_k - w_{k-1}) / dt. The effective time constant is about tau + dt/2. The memory holds the
  previous r and y separately, so w_k - w_{k-1} = gamma (r_k - r_{k-1}) - (y_k - y_{k-1}). This
  means retuning gamma causes no kick. The first update after construction or ``reset`` starts
  the memory from its own sample, so that update has no derivative kick (D = 0). The filter
  state v holds the filtered rate without kd, so a change of kd acts at once and in proportion.
- Integral (forward Euler, the same as control_toolbox): the output at step k uses I_k, and
  afterwards I_{k+1} = I_k + ki e_k dt_k with e_k = r_k - y_k, adjusted by the anti-windup
  strategy. dt_k is the time since the previous update; it stands for the time e_k is held,
  which at a fixed rate is exactly the period. The integral is stored as the term (output units),
  not as the integral of the error. Because of this, retuning ki changes only future increments,
  and the next output stays the same (bumpless). A kp, kd or beta change acts at once, as it must.
- Anti-windup:
  ``NONE``: always I += ki e dt.
  ``CLAMP``: conditional integration. If the output was clamped and the error pushes further
  into that limit (u_unsat > output_max and e > 0, or u_unsat < output_min and e < 0), the
  integral is frozen. Otherwise it integrates as usual. Integration that leads out of
  saturation is never blocked.
  ``BACK_CALCULATION``: I += dt ki e + min(dt / Tt, 1) (u_k - u_unsat). Tt is
  ``tracking_time_s``; if that is None, ``PidConfig.effective_tracking_time_s`` gives
  Tt = sqrt(Ti Td) = sqrt(kd / ki), with Ti = kp / ki and Td = kd / kp (Astrom & Hagglund's rule
  of thumb). If kd = 0 it gives Tt = Ti = kp / ki. If ki = 0 it gives Tt = inf, so nothing is
  tracked. The gain dt / Tt is capped at 1. At the cap a single step brings u_unsat back to the
  limit (deadbeat). Without the cap a Tt shorter than dt would make the discrete tracking loop
  I <- (1 - dt / Tt) I oscillate, or diverge once dt > 2 Tt. The cap also handles Tt = 0, which
  happens for a pure I controller (kp = kd = 0).
- Guards: non-finite set-point, measurement, feedforward or dt, or dt < 0, raise ValueError
  naming the argument, and leave the state untouched. dt = 0 returns the previous output and
  changes nothing. ``last_output`` is 0.0 before the first update.

Units: the gains carry the units of the loop, [output unit / measurement unit] for kp, and so on.
For the maglev axes that is A (of axis effort) per m or per rad. Times are in seconds.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from numbers import Real
from typing import Optional, Tuple

import numpy as np
from numba import njit

from maglev_description.validation import fail

__all__ = ["AntiWindup", "PidConfig", "Pid", "update", "parameters", "reset", "PID_STATE",
           "PID_PARAMETERS"]

#: A loop's parameter row: gains, filter, set-point weights, output limits, the anti-windup
#: code and 1/Tt of back-calculation.
PID_PARAMETERS = ("kp", "ki", "kd", "tau", "beta", "gamma", "output_min", "output_max",
                  "antiwindup", "inv_tt")
#: A loop's state row: the integral term, the derivative filter state, the previous set-point
#: and measurement, fresh (no update since the last reset), the last output, saturated, and the
#: last P, I (the I_k used), D.
PID_STATE = ("i", "v", "r_prev", "y_prev", "fresh", "u", "saturated", "p_last", "i_last",
             "d_last")
KP, KI, KD, TAU, BETA, GAMMA, UMIN, UMAX, AW, INV_TT = range(10)
I, V, R_PREV, Y_PREV, FRESH, U, SATURATED, P_LAST, I_LAST, D_LAST = range(10)


class AntiWindup(str, enum.Enum):
    """Anti-windup strategy (module docstring)."""

    NONE = "none"
    #: Conditional integration: stop integrating while the output is saturated and the error
    #: pushes further into saturation.
    CLAMP = "clamp"
    #: I += dt (ki e + (u_sat - u_unsat) / tracking_time_s), tracking gain dt/Tt capped at 1.
    BACK_CALCULATION = "back_calculation"


_AW_CODE = {AntiWindup.NONE: 0, AntiWindup.CLAMP: 1, AntiWindup.BACK_CALCULATION: 2}


@njit(cache=True)
def update(par, st, r, y, dt, ff):
    """One update of the loop with parameters ``par`` and state ``st`` (module docstring) at
    set-point r, measurement y, dt > 0 [s] and feed-forward ff: returns the clamped output and
    advances the state. The inputs are finite (the callers check)."""
    if st[FRESH] != 0.0:  # the first update: no derivative kick
        st[FRESH] = 0.0
        v = st[V]
    else:
        v = (par[TAU] * st[V] + par[GAMMA] * (r - st[R_PREV]) - (y - st[Y_PREV])) / (par[TAU] + dt)
        st[V] = v
    st[R_PREV] = r
    st[Y_PREV] = y
    p = par[KP] * (par[BETA] * r - y)
    i = st[I]
    d = par[KD] * v
    u_unsat = p + i + d + ff
    if u_unsat > par[UMAX]:
        u = par[UMAX]
        saturated = True
    elif u_unsat < par[UMIN]:
        u = par[UMIN]
        saturated = True
    else:
        u = u_unsat
        saturated = False
    # the integral for the next sample (forward Euler) with anti-windup
    e = r - y
    aw = par[AW]
    if aw == 1.0:  # CLAMP: freeze while pushing further into the active limit
        if not saturated or (e < 0.0 if u_unsat > u else e > 0.0):
            st[I] = i + par[KI] * e * dt
    elif aw == 2.0:  # BACK_CALCULATION
        g = dt * par[INV_TT]
        st[I] = i + par[KI] * e * dt + (g if g < 1.0 else 1.0) * (u - u_unsat)
    else:  # NONE
        st[I] = i + par[KI] * e * dt
    st[U] = u
    st[SATURATED] = 1.0 if saturated else 0.0
    st[P_LAST], st[I_LAST], st[D_LAST] = p, i, d
    return u


@njit(cache=True)
def reset(st, integral):
    """Clear the derivative memory, the last output and the terms; set the integral term."""
    st[:] = 0.0
    st[I] = integral
    st[FRESH] = 1.0


def parameters(config: "PidConfig", out: Optional[np.ndarray] = None) -> np.ndarray:
    """The parameter row of ``config`` (into ``out`` if given)."""
    out = np.empty(len(PID_PARAMETERS)) if out is None else out
    tt = config.effective_tracking_time_s
    out[:] = (config.kp, config.ki, config.kd, config.tau_s, config.setpoint_weight_p,
              config.setpoint_weight_d, config.output_min, config.output_max,
              float(_AW_CODE[config.antiwindup]),
              math.inf if tt == 0.0 else 1.0 / tt)  # 1/inf = 0: no tracking
    return out


def _fmt(x: float) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else repr(x)


def _number(name: str, value: object, allowed: str) -> float:
    """``value`` as a float, or a ValueError naming the field, the value and ``allowed``."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} = {value!r} is invalid: must be a real number, allowed {allowed}")
    return float(value)


@dataclass(frozen=True)
class PidConfig:
    """Gains, filter, set-point weights, output limits and anti-windup of one loop.

    Every field is validated in ``__post_init__``. Numbers are stored as float, and
    ``antiwindup`` also accepts its string value (``"clamp"``). A bad field raises ValueError in
    the form ``"ki = -1.0 is invalid: allowed [0, inf)"``.
    """

    kp: float  # proportional gain [output unit / measurement unit]
    ki: float  # integral gain [output / (measurement * s)]
    kd: float  # derivative gain [output * s / measurement]
    tau_s: float  # derivative filter time constant [s]; D(s) = kd s / (tau s + 1)
    setpoint_weight_p: float = 0.0  # beta: P acts on (beta r - y); 0 = I-PD form
    setpoint_weight_d: float = 0.0  # gamma: D acts on (gamma r - y); 0 = derivative on measurement
    output_min: float = -math.inf
    output_max: float = math.inf
    antiwindup: AntiWindup = AntiWindup.CLAMP
    tracking_time_s: float | None = None  # back-calculation Tt [s]; None -> sqrt(Ti Td) rule

    def __post_init__(self) -> None:
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        for name in ("kp", "ki", "kd", "tau_s"):
            v = _number(name, getattr(self, name), "[0, inf)")
            if not (math.isfinite(v) and v >= 0.0):
                fail(name, getattr(self, name), "allowed [0, inf)")
            put(name, v)
        for name in ("setpoint_weight_p", "setpoint_weight_d"):
            v = _number(name, getattr(self, name), "[0, 1]")
            if not 0.0 <= v <= 1.0:
                fail(name, getattr(self, name), "allowed [0, 1]")
            put(name, v)
        lo = _number("output_min", self.output_min, "[-inf, output_max)")
        if math.isnan(lo) or lo == math.inf:
            fail("output_min", self.output_min, "allowed [-inf, output_max)")
        hi = _number("output_max", self.output_max, f"({_fmt(lo)}, inf]")
        if math.isnan(hi) or not hi > lo:
            fail("output_max", self.output_max, f"allowed (output_min = {_fmt(lo)}, inf]")
        put("output_min", lo)
        put("output_max", hi)
        try:
            put("antiwindup", AntiWindup(self.antiwindup))
        except ValueError:
            fail("antiwindup", self.antiwindup,
                 "allowed " + ", ".join(repr(a.value) for a in AntiWindup))
        if self.tracking_time_s is not None:
            tt = _number("tracking_time_s", self.tracking_time_s, "(0, inf) or None")
            if not (math.isfinite(tt) and tt > 0.0):
                fail("tracking_time_s", self.tracking_time_s, "allowed (0, inf) or None")
            put("tracking_time_s", tt)

    def with_gains(self, **changes: object) -> "PidConfig":
        """A copy with ``changes`` applied (``dataclasses.replace``), validated again."""
        return dataclasses.replace(self, **changes)

    @property
    def effective_tracking_time_s(self) -> float:
        """The back-calculation tracking time actually used [s].

        This is ``tracking_time_s`` if it is given. Otherwise: sqrt(Ti Td) = sqrt(kd / ki) if
        kd > 0, Ti = kp / ki if kd = 0 (0 for a pure I controller, in which case the capped
        tracking gain makes it deadbeat), and inf if ki = 0 (no integral to track).
        """
        if self.tracking_time_s is not None:
            return self.tracking_time_s
        if self.ki == 0.0:
            return math.inf
        if self.kd > 0.0:
            return math.sqrt(self.kd / self.ki)
        return self.kp / self.ki


class Pid:
    """One loop of the module docstring: its ``config`` and the views ``par`` / ``st`` of its
    parameter and state rows (its own, or rows of the controller's arrays). Not thread-safe."""

    __slots__ = ("_config", "par", "st")

    def __init__(self, config: PidConfig, par: Optional[np.ndarray] = None,
                 st: Optional[np.ndarray] = None) -> None:
        self.par = np.zeros(len(PID_PARAMETERS)) if par is None else par
        self.st = np.zeros(len(PID_STATE)) if st is None else st
        self._apply(config)
        self.reset()

    def _apply(self, config: PidConfig) -> None:
        if not isinstance(config, PidConfig):
            raise TypeError(f"config must be a PidConfig, got {type(config).__name__}")
        self._config = config
        parameters(config, self.par)

    @property
    def config(self) -> PidConfig:
        return self._config

    def retune(self, config: PidConfig) -> None:
        """Switch to ``config`` from the next update on and keep the state.

        The integral term, the derivative filter state and memory, and the last output are kept.
        A change of ki therefore moves neither the integral nor the next output (bumpless). kp,
        kd and beta act at once. A gamma change causes no derivative kick (the memory holds r
        and y separately). New output limits and anti-windup apply from the next update.
        """
        self._apply(config)

    def reset(self, integral: float = 0.0) -> None:
        """Clear the derivative memory, the last output and the terms; set the integral term."""
        if isinstance(integral, bool) or not isinstance(integral, Real) \
                or not math.isfinite(integral):
            raise ValueError(f"integral = {integral!r} is invalid: allowed a finite number")
        reset(self.st, float(integral))

    def update(self, setpoint: float, measurement: float, dt_s: float,
               feedforward: float = 0.0) -> float:
        """Advance by ``dt_s`` seconds and return the clamped output (module docstring)."""
        # One test for all four inputs: x * 0.0 is 0.0 for finite x and NaN for NaN or +-inf.
        if setpoint * 0.0 + measurement * 0.0 + feedforward * 0.0 + dt_s * 0.0 != 0.0:
            _bad_input(setpoint, measurement, dt_s, feedforward)
        if dt_s <= 0.0:
            if dt_s == 0.0:
                return float(self.st[U])
            raise ValueError(f"dt_s = {dt_s!r} is invalid: allowed (0, inf)")
        return update(self.par, self.st, float(setpoint), float(measurement), float(dt_s),
                      float(feedforward))

    @property
    def integral(self) -> float:
        """The integral term [output unit] that the next update will use (I_{k+1})."""
        return float(self.st[I])

    @property
    def last_output(self) -> float:
        """The last returned (clamped) output; 0.0 before the first update and after reset."""
        return float(self.st[U])

    @property
    def saturated(self) -> bool:
        """Whether the last output was clamped to output_min or output_max."""
        return bool(self.st[SATURATED])

    @property
    def terms(self) -> Tuple[float, float, float]:
        """(P, I, D) of the last update, where I is the I_k that output used.

        P + I + D + feedforward is the unclamped output.
        """
        return (float(self.st[P_LAST]), float(self.st[I_LAST]), float(self.st[D_LAST]))


def _bad_input(setpoint: float, measurement: float, dt_s: float, feedforward: float) -> None:
    """Raise the ValueError for the first non-finite argument of ``Pid.update``."""
    for name, value in (("dt_s", dt_s), ("setpoint", setpoint), ("measurement", measurement),
                        ("feedforward", feedforward)):
        if not math.isfinite(value):
            allowed = "(0, inf)" if name == "dt_s" else "a finite number"
            raise ValueError(f"{name} = {value!r} is invalid: allowed {allowed}")
    # All finite but the products overflowed (cannot happen: x * 0.0 of a finite x is 0.0).
    raise ValueError("update arguments are invalid: allowed finite numbers")  # pragma: no cover
