"""The controller node's parameters (maglev_ros.parameters; the YAML file's ``controller``
section), in the order of the YAML file, with the defaults of ``ControllerConfig()`` and
``DEFAULT_GAINS``; the configuration they give (``config``) and the check of a set request as
a whole (``plan``: the value and its range named, nothing changed on a refusal)."""

from __future__ import annotations

import dataclasses
import math
from typing import Dict, NamedTuple, Optional

from maglev_control import lqg_design
from maglev_control.controller import (DEFAULT_GAINS, GAIN_RANGES, LAWS, AxisGains, Controller,
                                       ControllerConfig, ControllerStateError, Mode)
from maglev_description.machine import AXIS_NAMES, COIL_NAMES, DEFAULT
from maglev_ros import display_parameters, scheduling
from maglev_ros.parameters import READ_ONLY, STARTUP
from maglev_ros.parameters import Parameter as Param
from maglev_ros.parameters import ParameterSpec

GAIN_FIELDS = ("kp", "ki", "kd", "tau")
DEFAULT_STALE_TIMEOUT_S = 0.05

_CFG = ControllerConfig()

_UNITS = {"kp": ("A/m", "A/rad"), "ki": ("A/(m s)", "A/(rad s)"), "kd": ("A s/m", "A s/rad"),
          "tau": ("s", "s")}
_GAIN_WHAT = {"kp": "proportional gain", "ki": "integral gain", "kd": "derivative gain",
              "tau": "derivative filter time constant"}


def _setpoint_row(k: int, axis: str) -> Param:
    lim, unit = (_CFG.setpoint_limit_m, "m") if k < 3 else (_CFG.setpoint_limit_rad, "rad")
    return Param(f"setpoint.{axis}", 0.0, f"set-point of {axis} relative to the nominal pose; "
                 "a change is a step (several via set_parameters_atomically step together)",
                 unit=unit, low=-lim, high=lim)


def _gain_row(k: int, axis: str, field: str, value: float) -> Param:
    lo, hi = GAIN_RANGES[field]
    return Param(f"gains.{axis}.{field}", float(value), f"{_GAIN_WHAT[field]} of the {axis} "
                 "loop (I-PD); retuned bumplessly", unit=_UNITS[field][0 if k < 3 else 1],
                 low=float(lo), high=float(hi))


LQG_DEFAULTS = lqg_design.flat(lqg_design.LqgConfig())


def _lqg_rows():
    """The model-based law's rows: per axis its filters' process noise, then the law's other
    parameters (run time, bumpless) and the model of the machine (start-up)."""
    for axis in AXIS_NAMES:
        for f, what in lqg_design.NOISE_FIELDS.items():
            name = f"lqg.{axis}.{f}"
            low_open = f.endswith("drift")
            yield Param(name, LQG_DEFAULTS[name], f"{what} of {axis} (model-based law; a "
                        "change recomputes the filters, bumplessly)",
                        unit=lqg_design.NOISE_UNITS[f], low=0.0, low_open=low_open)
    for f, (what, unit) in lqg_design.GLOBAL_FIELDS.items():
        name = f"lqg.{f}"
        yield Param(name, LQG_DEFAULTS[name], f"{what} (model-based law)", unit=unit, low=0.0,
                    low_open=True, high=1.0 if f == "current_fraction" else None)
    for f, (what, unit) in lqg_design.MODEL_FIELDS.items():
        name = f"model.{f}"
        zero_ok = f in ("K_at", "K_bl", "K_bc")
        yield Param(name, LQG_DEFAULTS[name], f"the model-based law's model: {what}",
                    unit=unit, low=0.0, low_open=not zero_ok, when=STARTUP)


#: The controller's parameters (maglev_ros.parameters; the YAML file's ``controller``
#: section), in the order of the YAML file. Defaults from ControllerConfig() and DEFAULT_GAINS.
SPEC = ParameterSpec([
    Param("control_law", _CFG.law, "the control law: 'ipd' (the paper's six I-PD loops) or "
          "'lqg' (Kalman estimate, state feedback with integral action, shaped references with "
          "feedforward); switched bumplessly on the stops or while holding, refused while a "
          "sequence runs", choices=LAWS),
    Param("rate_hz", float(_CFG.rate_hz), "control rate; each Hall sample is one cycle of "
          "dt = 1/rate_hz", unit="Hz", low=0.0, low_open=True, when=STARTUP),
    Param("trim_current_a", float(_CFG.trim_current_a), "hover current of each levitating "
          "coil (gravity feed-forward u_z = 4 i0)", unit="A", low=0.0, low_open=True,
          when=STARTUP),
    Param("current_limit_a", float(_CFG.current_limit_a), "per-coil current limit of the "
          "allocation", unit="A", low=0.0, low_open=True, when=STARTUP),
    Param("stale_timeout_s", DEFAULT_STALE_TIMEOUT_S, "abort (release the coils) when no "
          "usable Hall sample came for this long while levitated; at least two control "
          "periods", unit="s", low=0.0, low_open=True),
    Param("levitate_duration_s", float(_CFG.levitate_duration_s), "duration of the lift-off "
          "reference; not changed while levitating", unit="s", low=0.0, low_open=True),
    Param("land_duration_s", float(_CFG.land_duration_s), "duration of the landing reference; "
          "not changed while landing", unit="s", low=0.0, low_open=True),
    Param("sensor_check.sigma_v", float(DEFAULT.hall.noise_sigma_v), "the Hall chain's noise "
          "sigma, which the stuck and noisy checks rely on (maglev_control.sensor_check; 0: a "
          "plant simulated without noise, no stuck or noisy check)", unit="V", low=0.0,
          when=STARTUP),
    Param("sensor_check.stuck_samples", 10, "a sensor whose output repeats to the bit this "
          "many samples in a row is stuck", low=2, when=STARTUP),
    Param("sensor_check.jump_v", 0.25, "a sensor whose output jumps by more than this in one "
          "period (second difference) while the body flies has failed", unit="V", low=0.0,
          low_open=True, when=STARTUP),
    Param("fault_landing.vertical_s", 0.5, "duration of the landing after a z sensor failed",
          unit="s", low=0.0, low_open=True, when=STARTUP),
    Param("fault_landing.lateral_s", 0.15, "duration of the landing after an x or y sensor "
          "failed (its axis is open-loop unstable and unobserved: quick)", unit="s", low=0.0,
          low_open=True, when=STARTUP),
    Param("rate_check_cycles", 100, "levitate is refused unless the last this many usable "
          "samples came at the control rate (median interval within 1.5 periods; 0: no check): "
          "a loop whose answers do not yet reach the plant would trip the driver in the air",
          low=0, when=STARTUP),
    Param("levitate_after_cycles", 0, "scripted runs: levitate by itself at this control "
          "cycle (0: never; wait for the levitate service); with the lockstep plant, runs "
          "with one seed then repeat exactly", low=0, when=STARTUP),
    *(_setpoint_row(k, a) for k, a in enumerate(AXIS_NAMES)),
    *(_gain_row(k, a, f, getattr(g, f)) for k, (a, g) in enumerate(zip(AXIS_NAMES,
                                                                        DEFAULT_GAINS))
      for f in GAIN_FIELDS),
    *_lqg_rows(),
    Param("axis_names", list(AXIS_NAMES), "element order of the axis arrays", when=READ_ONLY),
    Param("coil_names", list(COIL_NAMES), "element order of the coil arrays", when=READ_ONLY),
    Param("sensor_names", list(DEFAULT.sensor_names), "element order of the sensor arrays",
          when=READ_ONLY),
    *display_parameters.rows("markers/estimate: the body at the estimate, the reference; "
                             "display/controller"),
    scheduling.priority_row("controller"),
])
#: Start-up-only parameters (a run-time change is refused).
FIXED_PARAMETERS = SPEC.names(STARTUP)


def config(p: Dict[str, object]) -> ControllerConfig:
    """The controller's configuration from its parameters ``p`` (``SPEC.read``)."""
    gains = tuple(AxisGains(**{f: p[f"gains.{a}.{f}"] for f in GAIN_FIELDS}) for a in AXIS_NAMES)
    lqg = lqg_design.with_parameters(lqg_design.LqgConfig(), {n: p[n] for n in LQG_DEFAULTS})
    return ControllerConfig(rate_hz=p["rate_hz"], gains=gains, law=p["control_law"], lqg=lqg,
                            trim_current_a=p["trim_current_a"],
                            current_limit_a=p["current_limit_a"],
                            levitate_duration_s=p["levitate_duration_s"],
                            land_duration_s=p["land_duration_s"],
                            # unusable samples are bridged; the node's time-based stale check
                            # releases the coils when no usable one arrives for
                            # stale_timeout_s (a count would let a burst of junk from another
                            # publisher abort a healthy loop)
                            max_invalid_samples=2 ** 31)


def check_stale_timeout(v, period_s: float) -> float:
    """``stale_timeout_s`` checked: at least two control periods of ``period_s`` [s]."""
    lo = 2.0 * period_s
    if not (isinstance(v, float) and math.isfinite(v) and v >= lo):
        raise ValueError(f"stale_timeout_s = {v!r} is invalid: allowed [{lo:g}, inf) s "
                         "(at least two control periods)")
    return v


class Plan(NamedTuple):
    """What a set request changes, checked: set-points, gains by axis, timing, the stale
    timeout, the law and the model-based law's configuration (None / empty: unchanged)."""

    setpoint: Dict[str, float]
    gains: Dict[str, AxisGains]
    timing: Dict[str, float]
    stale_timeout_s: Optional[float]
    law: Optional[str]
    lqg: Optional[lqg_design.LqgConfig]


def plan(c: Controller, params) -> Plan:
    """Check the whole request ``params`` (name, value pairs) against the controller ``c``;
    ValueError (the value and its range) on the first bad one."""
    setpoint: Dict[str, float] = {}
    gain_changes: Dict[str, Dict[str, float]] = {}
    timing: Dict[str, float] = {}
    lqg_changes: Dict[str, float] = {}
    stale = law = None
    for name, v in params:
        if name in SPEC:
            v = SPEC.value(name, v)  # names the value and its range
        if name.startswith("setpoint."):
            setpoint[name.split(".", 1)[1]] = v
        elif name.startswith("gains."):
            _, axis, field = name.split(".")
            gain_changes.setdefault(axis, {})[field] = v
        elif name == "control_law":
            law = v
        elif name.startswith("lqg."):
            lqg_changes[name] = v
        elif name in FIXED_PARAMETERS:
            now = (lqg_design.flat(c.config.lqg)[name] if name.startswith("model.")
                   else getattr(c.config, name, None))
            if now is None:  # read by the node at start-up (display.rate_hz, the priority)
                raise ValueError(f"{name} = {v!r} refused: {name} is fixed at start-up; set it "
                                 f"in the parameter file or with --ros-args -p {name}:=VALUE "
                                 "and restart the controller")
            if v != now:
                raise ValueError(
                    f"{name} = {v!r} refused: {name} is fixed at start-up (now {now:g}); "
                    f"set it in the parameter file or with --ros-args -p {name}:=VALUE "
                    "and restart the controller")
        elif name == "stale_timeout_s":
            stale = check_stale_timeout(v, c.config.period_s)
        elif name in ("levitate_duration_s", "land_duration_s"):
            busy = Mode.LEVITATING if name == "levitate_duration_s" else Mode.LANDING
            if c.mode == busy:
                raise ValueError(f"{name} = {v!r} refused while {busy.value}: "
                                 "wait until the sequence has finished")
            timing[name] = v
        # other names (use_sim_time, read-only ones handled by rclpy) are not ours
    if setpoint:
        c.check_setpoint(setpoint)
    gains: Dict[str, AxisGains] = {}
    for axis, changes in gain_changes.items():
        try:
            gains[axis] = dataclasses.replace(c.gains(axis), **changes)
        except ValueError as err:
            raise ValueError(f"gains.{axis}.{err}") from None
    if timing:
        dataclasses.replace(c.config, **timing)  # validates (ValueError)
    lqg = lqg_design.with_parameters(c.config.lqg, lqg_changes) if lqg_changes else None
    if law is not None:
        try:
            c.check_law(law)
        except ControllerStateError as err:
            raise ValueError(str(err)) from None
    return Plan(setpoint, gains, timing, stale, law, lqg)


def apply(p: Plan, c: Controller, stale) -> None:
    """Carry out a checked request ``p`` on the controller ``c`` and its stale-stream check
    ``stale`` (``supervision.StaleStream``): the model-based law's configuration first, then
    the law, the set-points, the gains and the timing."""
    if p.lqg is not None:
        c.set_lqg(p.lqg)
    if p.law is not None:
        c.set_law(p.law)
    if p.setpoint:
        c.set_setpoint(p.setpoint)
    for axis, g in p.gains.items():
        c.set_gains(axis, g)
    if p.timing:
        c.set_timing(**p.timing)
    if p.stale_timeout_s is not None:
        stale.timeout_s = p.stale_timeout_s
