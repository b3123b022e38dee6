"""The ``controller`` node: a thin rclpy wrapper around ``maglev_control.controller.Controller``.

Node ``controller`` in namespace ``/maglev`` (``--ros-args -r __ns:=/other`` moves it; every
name below is relative or private). No control math here: every callback hands its data to the
core and publishes what the core returns.

Topics (QoS ``contract.QOS``; see docs/interface.md)
  sub ``hall_voltages`` (Float64MultiArray, one value per sensor of ``sensor_names``): one sample
      = one control cycle (``node_cycle``: compiled from the sample's bytes to the command's
      when they have the plant's layout; else ``Controller.cycle``), then publish
      ``coil_currents/command`` (14 currents [A], label "coil"), ``pose`` (the per-sample
      estimate; not published for a cycle whose estimate is not ok), ``pose/estimate`` (the
      model-based filter's, every cycle while the body flies), ``reference`` and
      ``axis_efforts`` (label "axis"). A message no sensor chain can produce (the wrong length, non-numeric, NaN, inf,
      beyond the +-18 V rails) is refused and counted (throttled warning) and gets no command
      (before anything else: it never waits for a /clock of its own); a
      well-formed unusable sample (a sensor at its rail) is answered with the efforts the core
      holds. Each sample is checked for sensor faults (``sensor_check``) before the cycle.
      Lockstep determinism: a cycle runs only while ``coil_currents/command`` has a matched
      subscription; without one the sample is dropped silently (counted in the diagnostics).
      On simulated time a sample that arrives while the clock still reads the time of the last
      sample answered waits for its /clock message (``sim_time.ClockCatchUp``, at most
      ``CLOCK_WAIT_S`` of wall time; ``clock_waits`` / ``clock_wait_timeouts``), so stamps and
      the check for a sample published again do not depend on which message came first.
  sub ``setpoint`` (PoseStamped, frame ``maglev_base`` or empty): all six axes are stepped
      together (``Controller.set_setpoint``, atomic); a non-finite value, a non-unit quaternion,
      a foreign frame or a value beyond +-1 mm / +-1 deg is refused, counted, warned (throttled).
      A streamed set-point does not rewrite the ``setpoint.*`` parameters (they keep the last
      value set through parameters); ``reference`` shows what the loops track.
  sub ``driver/transition_event`` (lifecycle_msgs/TransitionEvent): updates the cached driver
      state at once.
  pub ``/diagnostics`` at 1 Hz (steady clock, so also while simulated time is paused): loop
      rate and compute time, mode, fault, driver state, dropped/refused samples, invalid
      estimates, saturated cycles and the last limited axes. ERROR while a fault is set (until
      the next levitate: a controller fault, a failed Hall sensor, a coil the driver reported
      failed), a /clock was lost or a callback failed; WARN for refusals, invalid estimates, saturation,
      dropped samples or an inactive driver while not idle, or a slow loop; else OK.

Services
  ``~/levitate`` (std_srvs/Trigger): refused unless the driver is active (the message says how
      to activate it), unless a Hall sample arrived within ``stale_timeout_s``, and whenever the
      core refuses (``ControllerStateError``'s message).
  ``~/land`` (std_srvs/Trigger): controlled descent onto the stops, then the coils fade to zero.
  ``~/set_parameters``, ``~/set_parameters_atomically`` (rclpy's parameter services).

Driver state: ``driver/get_state`` is called asynchronously every 0.25 s (steady clock; a
request unanswered for 1 s is dropped and the state becomes "unknown"); transition events update
it immediately. When the driver is known to leave ``active`` (a definite non-active state, or its
node is gone) while the body is levitating, holding or landing, the controller aborts.

Stale sensor stream: a 200 Hz timer on the node clock (simulated time with ``use_sim_time``),
running from ``levitate`` until the core is idle again, aborts (``Controller.abort``) when no
Hall sample ran a cycle for ``stale_timeout_s`` while levitating, holding or landing, and then a
timer at ``rate_hz`` publishes ``Controller.update(None)`` commands until the core is idle: the
release fade reaches the driver and keeps it fed.

Executor cost: every entity in the wait set costs CPU at each wake-up (1 kHz here), so the node
keeps few: no QoS event handlers on its publishers and subscriptions, one steady housekeeping
timer (driver poll at 4 Hz, diagnostics at 1 Hz), the stale timer only while levitated, the
fade timer only while fading.

Parameters (``SPEC``; the YAML file's ``controller`` section)
  ``control_law`` ('ipd' | 'lqg'): run time, bumpless on the stops or while holding
      (``Controller.set_law``), refused with the reason while a sequence runs.
  ``setpoint.{x,y,z}`` [m] in [-1e-3, 1e-3], ``setpoint.{roll,pitch,yaw}`` [rad] in +-1 deg:
      run time; a change is a step; several through ``set_parameters_atomically`` step together.
  ``gains.<axis>.{kp,ki,kd,tau}``: run time, bumpless (``Controller.set_gains``), ranges of
      ``GAIN_RANGES``.
  ``lqg.*``: the model-based law's filters and moves (``lqg_design``): run time, bumpless
      (``Controller.set_lqg``; a few ms to recompute the axes that changed). ``model.*``: its
      model of the machine, start-up only.
  ``stale_timeout_s`` [s]: run time, at least two control periods.
  ``levitate_duration_s``, ``land_duration_s`` [s]: run time, except while that kind of sequence
      is running (the reference would jump).
  ``rate_hz`` [Hz], ``trim_current_a`` [A], ``current_limit_a`` [A]: start-up only (they size the
      loops, the feed-forward and the allocator); a run-time change is refused with a reason.
  Read only (not in the YAML file, overrides ignored): ``axis_names``,
  ``coil_names``, ``sensor_names`` -- the element order of the arrays.

Every set request is validated as a whole before anything changes: the floating-point ranges
by rclpy (reason "Parameter ... out of range Min: .., Max: .., value: .."), then set-points as
one dict by ``Controller.check_setpoint`` and gains by ``AxisGains`` (their messages name the
value and the allowed range); any error refuses the whole request and changes nothing.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import time
from typing import Dict, List, Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import State, TransitionEvent
from lifecycle_msgs.srv import GetState
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from maglev_control import estimation, lqg_design, node_cycle, sensor_check, supervision
from maglev_control.controller import (DEFAULT_GAINS, GAIN_RANGES, LAWS, AxisGains, Controller,
                                       ControllerConfig, ControllerStateError, Mode)
from maglev_ros import (cdr, cdr_compiled, coil_fault_channel, contract, diagnostics,
                        event_link, node_main, scheduling, sim_time)
from maglev_ros.parameters import READ_ONLY, STARTUP
from maglev_ros.parameters import Parameter as Param
from maglev_ros.parameters import ParameterSpec
from maglev_description.machine import AXIS_NAMES, COIL_NAMES, DEFAULT

NODE_NAME = "controller"
GAIN_FIELDS = ("kp", "ki", "kd", "tau")
#: Driver services/topics, relative: they follow the namespace.
DRIVER_GET_STATE = "driver/get_state"
DRIVER_TRANSITION_EVENT = "driver/transition_event"
DRIVER_POLL_PERIOD_S = 0.25
DRIVER_ANSWER_TIMEOUT_S = 1.0
STALE_CHECK_PERIOD_S = 0.01  # a timer wake-up is costly next to the loop: keep timers slow
DIAGNOSTICS_EVERY = 4  # housekeeping ticks (of DRIVER_POLL_PERIOD_S): /diagnostics at 1 Hz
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


_LQG_DEFAULTS = lqg_design.flat(lqg_design.LqgConfig())


def _lqg_rows():
    """The model-based law's rows: per axis its filters' process noise, then the law's other
    parameters (run time, bumpless) and the model of the machine (start-up)."""
    for axis in AXIS_NAMES:
        for f, what in lqg_design.NOISE_FIELDS.items():
            name = f"lqg.{axis}.{f}"
            low_open = f.endswith("drift")
            yield Param(name, _LQG_DEFAULTS[name], f"{what} of {axis} (model-based law; a "
                        "change recomputes the filters, bumplessly)",
                        unit=lqg_design.NOISE_UNITS[f], low=0.0, low_open=low_open)
    for f, (what, unit) in lqg_design.GLOBAL_FIELDS.items():
        name = f"lqg.{f}"
        yield Param(name, _LQG_DEFAULTS[name], f"{what} (model-based law)", unit=unit, low=0.0,
                    low_open=True, high=1.0 if f == "current_fraction" else None)
    for f, (what, unit) in lqg_design.MODEL_FIELDS.items():
        name = f"model.{f}"
        zero_ok = f in ("K_at", "K_bl", "K_bc")
        yield Param(name, _LQG_DEFAULTS[name], f"the model-based law's model: {what}",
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
    scheduling.priority_row("controller"),
])
#: Start-up-only parameters (a run-time change is refused).
FIXED_PARAMETERS = SPEC.names(STARTUP)

_LIFECYCLE_LABELS = {
    State.PRIMARY_STATE_UNKNOWN: "unknown", State.PRIMARY_STATE_UNCONFIGURED: "unconfigured",
    State.PRIMARY_STATE_INACTIVE: "inactive", State.PRIMARY_STATE_ACTIVE: "active",
    State.PRIMARY_STATE_FINALIZED: "finalized", State.TRANSITION_STATE_CONFIGURING: "configuring",
    State.TRANSITION_STATE_CLEANINGUP: "cleaningup",
    State.TRANSITION_STATE_SHUTTINGDOWN: "shuttingdown",
    State.TRANSITION_STATE_ACTIVATING: "activating",
    State.TRANSITION_STATE_DEACTIVATING: "deactivating",
    State.TRANSITION_STATE_ERRORPROCESSING: "errorprocessing",
}
_ACTIVE = supervision.DRIVER_ACTIVE
_FLYING = (Mode.LEVITATING, Mode.HOLDING, Mode.LANDING)


def _state_label(state: State) -> str:
    return _LIFECYCLE_LABELS.get(state.id) or state.label or f"state {state.id}"


class ControllerNode(Node):
    """See the module docstring. ``node_kwargs`` go to ``rclpy.node.Node`` (context,
    parameter_overrides, cli_args, namespace ...)."""

    def __init__(self, **node_kwargs) -> None:
        node_kwargs.setdefault("namespace", contract.NAMESPACE)
        super().__init__(NODE_NAME, **node_kwargs)
        SPEC.declare(self)
        p = SPEC.read(self)  # ValueError naming a refused start-up value and its range
        self.realtime_priority = node_main.realtime_priority(
            self, p["realtime_priority"], self.get_parameter("use_sim_time").value)
        gains = tuple(AxisGains(**{f: p[f"gains.{a}.{f}"] for f in GAIN_FIELDS})
                      for a in AXIS_NAMES)
        lqg_config = lqg_design.with_parameters(
            lqg_design.LqgConfig(), {n: p[n] for n in _LQG_DEFAULTS})
        config = ControllerConfig(rate_hz=p["rate_hz"], gains=gains, law=p["control_law"],
                                  lqg=lqg_config,
                                  trim_current_a=p["trim_current_a"],
                                  current_limit_a=p["current_limit_a"],
                                  levitate_duration_s=p["levitate_duration_s"],
                                  land_duration_s=p["land_duration_s"],
                                  # unusable samples are bridged; the time-based stale check
                                  # below releases the coils when no usable one arrives for
                                  # stale_timeout_s (a count would let a burst of junk from
                                  # another publisher abort a healthy loop)
                                  max_invalid_samples=2 ** 31)
        self.controller = Controller(config)
        self.controller.set_setpoint({a: p[f"setpoint.{a}"] for a in AXIS_NAMES})
        self._dt = config.period_s
        self.stale = supervision.StaleStream(self._check_stale_timeout(p["stale_timeout_s"]))
        self._levitate_after = int(p["levitate_after_cycles"])
        self.compiled_cycles = 0  # cycles node_cycle ran whole (the others ran in Python)
        self._rate = (supervision.LoopRate(self._dt, p["rate_check_cycles"])
                      if p["rate_check_cycles"] else None)
        self._n_sensors = len(self.controller.estimator.sensor_names)
        self._sensor_names = tuple(self.controller.estimator.sensor_names)
        chain = self.controller.estimator.chain_model
        self.sensor_check = sensor_check.SensorCheck(
            self._sensor_names, chain.consts.rail, chain.rail_margin_v, p["sensor_check.sigma_v"],
            stuck_samples=p["sensor_check.stuck_samples"], jump_v=p["sensor_check.jump_v"])
        self._fault_landing_vertical_s = p["fault_landing.vertical_s"]
        # a failed sensor whose direction is mostly vertical leaves z, roll or pitch unobserved
        self._fault_landing_s = [
            p["fault_landing.vertical_s"] if abs(sensor.direction[2]) > 0.5
            else p["fault_landing.lateral_s"] for sensor in self.controller.estimator.sensors]

        # counters (totals; the diagnostics report them and their change per report)
        self.report = diagnostics.Reporter(
            self, f"{self.get_fully_qualified_name()}: control loop", "maglev", (
                "cycles", "samples_dropped_no_subscriber", "duplicate_samples",
                "rejected.hall_voltages", "rejected.setpoint", "invalid_estimates",
                "saturated_cycles", "stale_aborts", "driver_aborts", "sensor_faults",
                "coil_faults", "innovation_warnings"))
        self.counts = self.report.counts
        self._answered = (None, None)  # the last sample answered: its bytes, its node time [ns]
        self.clock_catch_up = sim_time.ClockCatchUp(self)
        self._last_invalid_reason = ""
        self._last_limited: tuple = ()
        self._last_fault_logged = ""
        self._last_mode = self.controller.mode
        self._last_sample_ns: Optional[int] = None
        self._stats = diagnostics.LoopStats()

        # Publishers. No QoS event handlers (rclpy's default incompatible-QoS/-type loggers):
        # each is a waitable in the executor's wait set; a mismatched peer shows in the
        # diagnostics (no cycles, dropped samples).
        pub = functools.partial(self.create_publisher, qos_profile=contract.QOS,
                                event_callbacks=PublisherEventCallbacks(
                                    use_default_callbacks=False))
        self._cmd_pub = pub(Float64MultiArray, contract.COIL_COMMAND)
        self._pose_pub = pub(PoseStamped, contract.POSE)
        self._estimate_pub = pub(PoseStamped, contract.POSE_ESTIMATE)
        self._ref_pub = pub(PoseStamped, contract.REFERENCE)
        self._eff_pub = pub(Float64MultiArray, contract.AXIS_EFFORTS)
        # The 1 kHz messages leave as CDR bytes (maglev_ros.cdr), not message objects
        self._cmd_enc = cdr.ArrayMessage("coil", len(COIL_NAMES))
        self._eff_enc = cdr.ArrayMessage("axis", len(AXIS_NAMES))
        self._hall_layout = cdr.ArrayMessage("hall", self._n_sensors)  # what the plant sends
        self._rail_v = float(self.controller.estimator.chain_model.consts.rail)
        self._pose_enc = cdr.PoseEncoder()
        # the usual sample's cycle in compiled code, bytes to bytes (node_cycle)
        self._sample_to_command = node_cycle.SampleToCommand(
            self.controller, self.sensor_check, self._hall_layout.head, self._rail_v,
            self._cmd_enc.buffer())
        # the pose, estimate, reference and efforts, written after every cycle in one call
        self._outputs = node_cycle.CycleOutputs(self._pose_enc.encode([0.0] * 6, 0, 0)[:-56],
                                                self._eff_enc.buffer())

        no_events = SubscriptionEventCallbacks(use_default_callbacks=False)
        sub = functools.partial(self.create_subscription, qos_profile=contract.QOS,
                                event_callbacks=no_events)
        # the CDR bytes, with the QoS of the node's time (made again when use_sim_time changes)
        self.hall_input = sim_time.LoopInput(self, self.clock_catch_up, Float64MultiArray,
                                             contract.HALL_VOLTAGES, self._on_hall,
                                             event_callbacks=no_events)
        sub(PoseStamped, contract.SETPOINT, self._on_setpoint)
        sub(TransitionEvent, DRIVER_TRANSITION_EVENT, self._on_transition_event)
        # the driver's last report (why it is not active), kept as bytes: parsed only for a
        # refusal, so the 1 Hz reports of every node cost the loop a byte search each
        self._driver_reports = collections.deque(maxlen=4)
        self._driver_name_cdr = cdr.cdr_string(self._driver_fqn())
        sub(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics, raw=True)
        # failed amplifier channels, as the driver finds them (maglev_driver.channel_check):
        # acknowledged once the efforts go to the coils left
        self.create_subscription(String, contract.COIL_FAULTS, self._on_coil_faults,
                                 contract.EVENTS_QOS)
        self._faults_ack = self.create_publisher(String, contract.COIL_FAULTS_ACK,
                                                 contract.EVENTS_QOS)
        self._coil_faults: list = []  # the driver's texts since the last lift-off
        self.create_service(Trigger, "~/levitate", self._on_levitate)
        self.create_service(Trigger, "~/land", self._on_land)
        # scenario events (maglev_ros.events): levitate, land and parameters at a node time
        self.events = event_link.EventLink(self, "controller", self._apply_event)

        # the driver's lifecycle state (supervision.DriverState), polled and from its events
        self.driver = supervision.DriverState(self._driver_fqn(), DRIVER_ANSWER_TIMEOUT_S)
        self._state_client = self.create_client(GetState, DRIVER_GET_STATE)
        self._state_future = None
        self._driver_label = self.driver.label  # the last one logged
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # one steady housekeeping timer: driver poll every tick, diagnostics every 4th
        self._ticks = 0
        self._diagnostics = diagnostics.AfterCycle(self._publish_diagnostics)
        self.create_timer(DRIVER_POLL_PERIOD_S, self._housekeeping, clock=steady)
        # stale stream watch (runs only while not idle) and the release fade without samples
        # (created only while needed), both on the node clock
        self._stale_timer = self.create_timer(STALE_CHECK_PERIOD_S, self._check_stale,
                                              autostart=False)
        self._fade_timer = None

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"controller at {config.rate_hz:g} Hz, {self._n_sensors} Hall sensors "
            f"{self._sensor_names}; driver at {self._driver_fqn()}")

    # --- parameters -----------------------------------------------------------------------
    def _check_stale_timeout(self, v) -> float:
        lo = 2.0 * self._dt
        if not (isinstance(v, float) and math.isfinite(v) and v >= lo):
            raise ValueError(f"stale_timeout_s = {v!r} is invalid: allowed [{lo:g}, inf) s "
                             "(at least two control periods)")
        return v

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        try:
            plan = self._plan_parameters(params)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as exc:  # never let a bug kill the parameter service
            self._callback_failed("set_parameters", exc)
            return SetParametersResult(successful=False, reason=f"internal error: {exc!r}")
        setpoint, gains, config_changes, stale, law, lqg_config = plan
        c = self.controller
        if lqg_config is not None:
            c.set_lqg(lqg_config)
        if law is not None:
            c.set_law(law)
        if setpoint:
            c.set_setpoint(setpoint)
        for axis, g in gains.items():
            c.set_gains(axis, g)
        if config_changes:
            c.set_timing(**config_changes)
        if stale is not None:
            self.stale.timeout_s = stale
        names = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters set: {names}")
        return SetParametersResult(successful=True)

    def _plan_parameters(self, params: List[Parameter]):
        """Validate the whole request; ValueError (value and range) on the first bad one."""
        c = self.controller
        setpoint: Dict[str, float] = {}
        gain_changes: Dict[str, Dict[str, float]] = {}
        config_changes: Dict[str, float] = {}
        lqg_changes: Dict[str, float] = {}
        stale = law = None
        for prm in params:
            name, v = prm.name, prm.value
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
                       else getattr(c.config, name))
                if v != now:
                    raise ValueError(
                        f"{name} = {v!r} refused: {name} is fixed at start-up (now {now:g}); "
                        f"set it in the parameter file or with --ros-args -p {name}:=VALUE "
                        "and restart the controller")
            elif name == "stale_timeout_s":
                stale = self._check_stale_timeout(v)
            elif name in ("levitate_duration_s", "land_duration_s"):
                busy = Mode.LEVITATING if name == "levitate_duration_s" else Mode.LANDING
                if c.mode == busy:
                    raise ValueError(f"{name} = {v!r} refused while {busy.value}: "
                                     "wait until the sequence has finished")
                config_changes[name] = v
            # other names (use_sim_time, read-only ones handled by rclpy) are not ours
        if setpoint:
            c.check_setpoint(setpoint)
        gains: Dict[str, AxisGains] = {}
        for axis, changes in gain_changes.items():
            try:
                gains[axis] = dataclasses.replace(c.gains(axis), **changes)
            except ValueError as err:
                raise ValueError(f"gains.{axis}.{err}") from None
        if config_changes:
            dataclasses.replace(c.config, **config_changes)  # validates (ValueError)
        lqg_config = (lqg_design.with_parameters(c.config.lqg, lqg_changes) if lqg_changes
                      else None)
        if law is not None:
            try:
                c.check_law(law)
            except ControllerStateError as err:
                raise ValueError(str(err)) from None
        return setpoint, gains, config_changes, stale, law, lqg_config

    # --- the control cycle ----------------------------------------------------------------
    def _on_hall(self, msg) -> None:
        """One Hall sample: its CDR bytes (the subscription is raw)."""
        try:
            t0 = time.perf_counter()
            # the plant's layout: read and checked in compiled code, for the compiled cycle
            stc = self._sample_to_command
            compiled = stc.applies() and stc.read(msg)  # False for any other layout too
            data = None if compiled else self._read_hall(msg)
            if data is False:
                return
            # simulated time: the sample's time (its /clock message may come after it, see
            # ClockCatchUp); None on the system clock, read after the command is out
            now_ns = self.clock_catch_up.now_after(self._answered[1])
            if msg == self._answered[0] and now_ns == self._answered[1]:
                # the same sample at the same time: the lockstep plant published it again
                # (no answer within lockstep_stall_s); one answer per sample keeps it one-to-one
                self.counts["duplicate_samples"] += 1
                return
            if self.clock_catch_up.timed_out:
                self._clock_lost(f"no /clock after {now_ns * 1e-9:.3f} s came within "
                                 f"{sim_time.CLOCK_WAIT_S:g} s of wall time")
                return
            self.events.apply_due(now_ns if now_ns is not None else time.time_ns())
            if self._cmd_pub.get_subscription_count() == 0:
                self.counts["samples_dropped_no_subscriber"] += 1
                return
            if compiled:
                answered_ns = self._compiled_cycle(t0, now_ns)
            else:
                answered_ns = self._cycle(np.array(data, dtype=np.float64), t0, now_ns)
            if answered_ns is not None:
                self._answered = (msg, answered_ns)
        except Exception as exc:
            self._callback_failed("hall_voltages", exc)

    def _read_hall(self, msg):
        """The values of a Hall message, or False when it is refused (counted, warned: no
        sensor chain can produce it, and it gets no answer)."""
        try:
            return cdr.read_raw_array(msg, self._n_sensors, "hall_voltages",
                                      max_abs=self._rail_v, layout=self._hall_layout)
        except ValueError as err:
            self._reject("hall_voltages", f"{err} (one value per sensor "
                         f"{self._sensor_names}, within the output rails "
                         f"+-{self._rail_v:g} V)")
            return False

    def _levitate_if_scripted(self) -> None:
        """``levitate_after_cycles``: levitate before that cycle."""
        if self._levitate_after and self.counts["cycles"] == self._levitate_after:
            try:  # scripted: at a cycle count, not a time, so lockstep runs repeat exactly
                self.controller.levitate()
                self.get_logger().info(f"levitating at cycle {self._levitate_after} "
                                       "(levitate_after_cycles)")
            except ControllerStateError as err:
                self.get_logger().error(f"levitate_after_cycles: {err}")

    def _compiled_cycle(self, t0: float, now_ns: Optional[int]) -> Optional[int]:
        """``_cycle`` of a sample in the plant's layout, its values read: to the command's
        bytes in compiled code (``node_cycle``); what that hands back goes on in Python."""
        self._levitate_if_scripted()
        code = self._sample_to_command(self._dt)
        if code == node_cycle.NEW_SENSOR_FAULT:  # checked: latched and named in Python
            return self._cycle(self._sample_to_command.volts.copy(), t0, now_ns,
                               scripted=False, found=self.sensor_check.latch_new())
        self._cmd_pub.publish(self._sample_to_command.command_bytes())
        self.compiled_cycles += 1
        return self._after_command(code == estimation.OK, True, t0, now_ns)

    def _cycle(self, volts, t0: float, now_ns: Optional[int] = None, scripted: bool = True,
               found=None) -> Optional[int]:
        """One control cycle at node time ``now_ns`` (None: read the clock), which stamps the
        pose and the reference; returns it if a command was published (None: none).
        ``found``: the sample's sensor check ran and found these (not run again)."""
        if scripted:
            self._levitate_if_scripted()
        c = self.controller
        if volts is None:  # a cycle without a sample (the release fade of a stale stream)
            c.update(None, self._dt)
            usable = False
        else:  # one compiled call: estimate, loops, allocation (results in c.state)
            if found is None:
                found = self.sensor_check.update(volts, c.clear_of_stops)
            if found:
                self._sensor_failed(found)
            if c.sensors_failed and c.mode is not Mode.IDLE:
                # on the stops the sensors' own outputs again: a sensor that recovered makes
                # the sample usable (levitate checks it afresh), one still failed says why not
                volts = c.substitute(volts)
            usable = c.cycle(volts, self._dt) == estimation.OK
        # Every well-formed sample is answered, one command each (the lockstep loop stays
        # one-to-one): an unusable one with the efforts the core holds; the stale check releases
        # the coils if no usable sample comes.
        self._cmd_pub.publish(self._cmd_enc.encode(c.state.currents.tolist()))
        return self._after_command(usable, volts is not None, t0, now_ns)

    def _after_command(self, usable: bool, sampled: bool, t0: float,
                       now_ns: Optional[int]) -> int:
        """The rest of a cycle once its command is out: the pose, reference and efforts, the
        counters; ``sampled``: the cycle had a sample. Returns the node time of the cycle."""
        c = self.controller
        cs, mode = c.state, c.mode
        if now_ns is None:
            now_ns = self.clock_catch_up.now_ns()
        sec, nsec = divmod(now_ns, 1_000_000_000)
        out = self._outputs
        out.write(cs)
        if usable:
            self._pose_pub.publish(cdr_compiled.stamped(out.pose, sec, nsec))
        if usable or mode is not Mode.IDLE:  # the filter's, predicted across a gap
            self._estimate_pub.publish(cdr_compiled.stamped(out.estimate, sec, nsec))
        if not usable and sampled:
            self.counts["invalid_estimates"] += 1
            self._last_invalid_reason = c.last_reason
        self._ref_pub.publish(cdr_compiled.stamped(out.reference, sec, nsec))
        self._eff_pub.publish(out.efforts.tobytes())
        if True in cs.limited.tolist():  # (a numpy any() costs ten times this on 6 flags)
            self.counts["saturated_cycles"] += 1
            self._last_limited = tuple(a for a, f in zip(AXIS_NAMES, cs.limited) if f)
        if usable:
            self._last_sample_ns = now_ns  # the stale check counts usable samples only
        if sampled and self._rate is not None:
            # the rate of the sample stream, usable or not (a failed sensor on the stops makes
            # samples unusable, not late: the window must not span that stretch)
            self._rate.sample(now_ns * 1e-9)
        self.counts["cycles"] += 1
        if mode is not self._last_mode:
            self._mode_changed(mode, c.fault)
        self._stats.tick(t0, time.perf_counter() - t0)
        self._diagnostics.cycle_done()
        return now_ns

    def _on_coil_faults(self, msg) -> None:
        """The driver found failed channels: named at ERROR; while the body flies the efforts go
        to the coils left (Controller.lose_coils), and if the hover then needs more than the
        current limit, or the coils left cannot act on every axis, the body lands. Then the
        acknowledgement (on simulated time the driver holds the answer that showed the failure
        until it comes: the new distribution acts from the next sample on, in every run)."""
        try:
            report = coil_fault_channel.decode_report(msg.data, COIL_NAMES)
        except ValueError as err:  # no acknowledgement: the driver waits for its own report's
            self.report.refused("coil_faults", str(err),
                                label=self.resolve_topic_name(contract.COIL_FAULTS))
            return
        try:
            coils, text = list(report.coils), report.text
            c = self.controller
            self.counts["coil_faults"] += len(coils)
            self._coil_faults.append(text)
            if c.mode in _FLYING and coils:
                try:
                    hover = c.lose_coils(coils)
                except ValueError as err:
                    hover, why = math.inf, str(err)
                else:
                    why = f"the hover needs {hover:.2f} A"
                left = len(COIL_NAMES) - len(c.allocator.lost)
                if hover > c.config.current_limit_a:
                    c.land(self._fault_landing_vertical_s)
                    text += f": {why}, beyond the {c.config.current_limit_a:g} A limit: landing"
                else:
                    text += f": the efforts now go to the {left} coils left ({why})"
            self._coil_faults[-1] = text
            self.report.problem(text)
            self._publish_diagnostics()
        except Exception as exc:
            self._callback_failed("coil_faults", exc)
        finally:  # the driver holds an answer back until this comes (simulated time)
            ack = String()
            ack.data = coil_fault_channel.encode_ack(report.id)
            self._faults_ack.publish(ack)

    def _sensor_failed(self, found) -> None:
        """Sensors found faulty now: named at ERROR at once; while the body flies, their
        outputs are replaced by the model's (Controller.fail_sensors) and it lands, quickly if a
        lateral one failed."""
        c = self.controller
        flying = c.mode in _FLYING
        for i, _ in found:
            self.counts["sensor_faults"] += 1
            text = self.sensor_check.describe(i)
            if flying:
                c.fail_sensors([i])
                duration = min(self._fault_landing_s[k] for k in np.nonzero(c.failed_sensors)[0])
                c.land(duration)
                text += (f": its output is replaced by the model's at the reference pose and "
                         f"the body lands over {duration:g} s")
            self.report.problem(text)
        self._publish_diagnostics()

    def _mode_changed(self, mode: Mode, fault: str) -> None:
        log = self.get_logger()
        if fault and fault != self._last_fault_logged:
            log.error(f"controller fault: {fault}; releasing the coils")
            self._last_fault_logged = fault
        log.info(f"mode: {self._last_mode.value} -> {mode.value}")
        self._last_mode = mode

    # --- set-point topic ------------------------------------------------------------------
    def _on_setpoint(self, msg: PoseStamped) -> None:
        try:
            frame = msg.header.frame_id
            if frame not in ("", contract.FRAME_ID):
                self._reject("setpoint", f"frame_id {frame!r}: allowed {contract.FRAME_ID!r} (or empty)")
                return
            try:
                pose = cdr.read_pose(msg)
                self.controller.set_setpoint(dict(zip(AXIS_NAMES, pose.tolist())))
            except ValueError as err:
                self._reject("setpoint", str(err))
        except Exception as exc:
            self._callback_failed("setpoint", exc)

    # --- services -------------------------------------------------------------------------
    def _driver_fqn(self) -> str:
        ns = self.get_namespace().rstrip("/")
        return f"{ns}/driver"

    def _on_diagnostics(self, raw) -> None:
        if self._driver_name_cdr in raw:  # the name as a whole string: a status of the driver,
            self._driver_reports.append(raw)  # or rarely a value that names it

    def driver_report(self) -> str:
        """The message of the driver's last /diagnostics status ('' if none came)."""
        from rclpy.serialization import deserialize_message
        name = self._driver_fqn()
        for raw in reversed(self._driver_reports):
            msg = deserialize_message(raw, DiagnosticArray)
            for st in msg.status:
                if st.name == name:
                    return st.message
        return ""

    def _on_levitate(self, request, response):
        try:
            if self.driver_state != _ACTIVE:
                response.success = False
                report = self.driver_report()
                why = f" (it reports: {report})" if report else ""
                response.message = (f"driver is {self.driver_state}{why}: activate it first, "
                                    f"e.g. `maglev up` or change_state on {self._driver_fqn()}")
                return response
            age = self._sample_age_s()
            if age is None or age > self.stale.timeout_s:
                response.success = False
                why = (f" (the last one: {self._last_invalid_reason})"
                       if self._last_invalid_reason else "")
                response.message = (
                    "no usable Hall sample " + ("received yet" if age is None else
                                                f"for {age * 1e3:.0f} ms") + why
                    + f" on {self.resolve_topic_name(contract.HALL_VOLTAGES)}: start the plant or "
                    "the sensor stream (and the driver, which must subscribe to "
                    f"{self.resolve_topic_name(contract.COIL_COMMAND)}) first")
                return response
            before = self.controller.mode
            if before is Mode.IDLE:
                showing = np.nonzero(self.sensor_check.found)[0]
                if showing.size:  # a fault the last sample still shows
                    response.success = False
                    response.message = "; ".join(self.sensor_check.describe(int(i))
                                                 for i in showing)
                    return response
            if before is Mode.IDLE and self._rate is not None:
                why = self._rate.why_not(self.clock_catch_up.now_ns() * 1e-9)
                if why:
                    response.success = False
                    response.message = why
                    return response
            self.controller.levitate()
            if before is Mode.IDLE:
                self.sensor_check.clear()  # a new lift-off checks afresh
                self._coil_faults = []
                self.controller.restore_coils()
            self._stale_timer.reset()
            response.success = True
            response.message = (f"already {before.value}" if before in (Mode.LEVITATING,
                                                                          Mode.HOLDING)
                                else f"levitating: lift-off to the set-point over "
                                     f"{self.controller.config.levitate_duration_s:g} s")
            if before is Mode.IDLE:
                self.get_logger().info(response.message)
        except ControllerStateError as err:
            response.success = False
            response.message = str(err)
        except Exception as exc:
            self._callback_failed("levitate", exc)
            response.success = False
            response.message = f"internal error: {exc!r}"
        return response

    def _apply_event(self, event) -> None:
        """A scenario's levitate or land, checked as the services check them."""
        serve = self._on_levitate if event.kind == "levitate" else self._on_land
        res = serve(None, Trigger.Response())
        if not res.success:
            raise ValueError(res.message)

    def _clock_lost(self, why: str) -> None:
        """Simulated time: a sample whose /clock did not come is not acted on (the lockstep
        run stops there, and says why, instead of going on at another time)."""
        self.counts["clock_lost"] = self.counts.get("clock_lost", 0) + 1
        self.report.problem(f"hall_voltages: {why}: the sample is not answered")
        self._publish_diagnostics()

    def _on_land(self, request, response):
        try:
            before = self.controller.mode
            self.controller.land()
            response.success = True
            if before is Mode.IDLE:
                response.message = "already idle: on the stops, coils off"
            elif before in (Mode.LANDING, Mode.RELEASING):
                response.message = f"already {before.value}"
            else:
                response.message = (f"landing over {self.controller.config.land_duration_s:g} s"
                                    ", then the coils fade to zero")
                self.get_logger().info(response.message)
        except Exception as exc:
            self._callback_failed("land", exc)
            response.success = False
            response.message = f"internal error: {exc!r}"
        return response

    # --- driver state ---------------------------------------------------------------------
    def _housekeeping(self) -> None:
        self._poll_driver()
        self._ticks += 1
        if self._ticks % DIAGNOSTICS_EVERY == 0:
            self._diagnostics.timer()  # after the next cycle while the loop runs

    def _poll_driver(self) -> None:
        try:
            token = self.driver.poll(time.monotonic(), self._state_client.service_is_ready())
            if token is not None:
                old = self._state_future
                if old is not None and not old.done():  # given up: its answer is dropped
                    self._state_client.remove_pending_request(old)
                    old.cancel()
                fut = self._state_future = self._state_client.call_async(GetState.Request())
                fut.add_done_callback(lambda f, k=token: self._on_driver_state(f, k))
            self._driver_state_known()
        except Exception as exc:
            self._callback_failed("driver_poll", exc)

    def _on_driver_state(self, fut, token: int) -> None:
        try:
            if fut.cancelled():
                return
            res = fut.result()
            self.driver.answered(token, None if res is None else _state_label(res.current_state))
            self._driver_state_known()
        except Exception as exc:
            self._callback_failed("driver_state", exc)

    def _on_transition_event(self, msg: TransitionEvent) -> None:
        try:
            self.driver.transition(_state_label(msg.goal_state))
            self._driver_state_known()
        except Exception as exc:
            self._callback_failed("transition_event", exc)

    @property
    def driver_state(self) -> str:
        """The driver's lifecycle state as far as the controller knows it."""
        return self.driver.label

    def _driver_state_known(self) -> None:
        """Log a new driver state; release the coils while flying if the driver is definitely
        not active."""
        label = self.driver.label
        if label != self._driver_label:
            self.get_logger().info(f"driver state: {self._driver_label} -> {label}")
            self._driver_label = label
        if self.driver.releases() and self.controller.mode in _FLYING:
            reason = f"driver is {label}"
            self.controller.abort(reason)
            self.counts["driver_aborts"] += 1
            self._last_fault_logged = reason
            self.get_logger().error(f"{reason} while {self._last_mode.value}: releasing the coils")

    # --- stale sensor stream --------------------------------------------------------------
    def _sample_age_s(self) -> Optional[float]:
        if self._last_sample_ns is None:
            return None
        return (self.clock_catch_up.now_ns() - self._last_sample_ns) * 1e-9

    def _check_stale(self) -> None:
        try:
            mode = self.controller.mode
            if mode is Mode.IDLE:
                self._stale_timer.cancel()  # restarted by levitate
                return
            if self._fade_timer is not None:
                return
            reason = self.stale.check(time.monotonic(), self._sample_age_s(),
                                       own_gap_counts=not self.clock_catch_up.simulated)
            if reason is None:
                return
            if mode is not Mode.RELEASING:
                self.controller.abort(reason)
                self.counts["stale_aborts"] += 1
                self._last_fault_logged = reason
                self.get_logger().error(f"{reason} (stale_timeout_s = "
                                        f"{self.stale.timeout_s:g}): releasing the coils")
            self._fade_timer = self.create_timer(self._dt, self._fade_cycle)
        except Exception as exc:
            self._callback_failed("stale_check", exc)

    def _fade_cycle(self) -> None:
        """While the stream is stale: one cycle without a sample per period, until idle."""
        try:
            if self.controller.mode is Mode.IDLE:
                self._stop_fade()
                return
            if (self._answered[1] is not None
                    and self.clock_catch_up.now_ns() - self._answered[1] < self._dt * 1e9):
                return  # samples come (usable or not): their cycles continue the release
            self._cycle(None, time.perf_counter())
            if self.controller.mode is Mode.IDLE:
                self._stop_fade()
        except Exception as exc:
            self._callback_failed("release_fade", exc)

    def _stop_fade(self) -> None:
        if self._fade_timer is not None:
            self.destroy_timer(self._fade_timer)
            self._fade_timer = None

    # --- diagnostics and error handling ---------------------------------------------------
    def _reject(self, topic: str, why: str) -> None:
        self.report.refused(topic, why, label=self.resolve_topic_name(topic))

    def _callback_failed(self, where: str, exc: BaseException) -> None:
        self.report.failed(where, exc)

    def _publish_diagnostics(self) -> None:
        try:
            self.report.publish(*self.diagnostic_status())
        except Exception as exc:
            self._callback_failed("diagnostics", exc)

    def diagnostic_status(self):
        """(level, message, values) of the node's status now; resets the per-report loop
        statistics."""
        c = self.controller
        delta = self.report.since_report()
        mode = c.mode
        level, problems = diagnostics.OK, []
        if c.fault:
            level = diagnostics.ERROR
            problems.append(f"fault: {c.fault}")
        if delta["callback_errors"]:
            level = diagnostics.ERROR
            problems.append(f"{delta['callback_errors']} callback errors")
        if delta.get("clock_lost"):
            level = diagnostics.ERROR
            problems.append(self.report.last_problem)
        faulty = self.sensor_check.faulty
        if faulty.size:
            level = diagnostics.ERROR
            problems.extend(self.sensor_check.describe(int(i)) for i in faulty)
        if self._coil_faults:
            level = diagnostics.ERROR
            problems.extend(self._coil_faults)
        warn = []
        if mode is not Mode.IDLE and self.driver_state != _ACTIVE:
            warn.append(f"driver is {self.driver_state}")
        if mode is not Mode.IDLE and delta["samples_dropped_no_subscriber"]:
            warn.append("samples dropped: no subscriber on the command topic")
        for key, what in (("rejected.hall_voltages", "hall_voltages messages refused"),
                          ("rejected.setpoint", "setpoint messages refused"),
                          ("invalid_estimates", "invalid pose estimates"),
                          ("saturated_cycles", "saturated cycles")):
            if delta[key]:
                warn.append(f"{delta[key]} {what}")
        if mode is not Mode.IDLE and delta["cycles"] == 0:
            warn.append("no control cycles")
        high = c.model_based.innovation_high_s
        bound_s = c.config.lqg.innovation_warn_s
        if mode is not Mode.IDLE:
            for axis, t in zip(AXIS_NAMES, high.tolist()):
                if t >= bound_s:
                    self.counts["innovation_warnings"] += 1
                    warn.append(f"{axis}: the innovations are beyond the bound for "
                                f"{t * 1e3:.0f} ms (the model does not explain the sensors)")
        loop = self._stats.values()
        if float(loop["compute_mean_us"]) * 1e-6 > 0.5 * self._dt:
            warn.append("mean compute time above half the period")
        if warn and level == diagnostics.OK:
            level = diagnostics.WARN
        problems += warn
        message = "; ".join(problems) if problems else f"{mode.value}, ok"
        values: Dict[str, object] = {"mode": mode.value, "fault": c.fault,
                                     "driver_state": self.driver_state,
                                     "control_law": c.law,
                                     "filters": " ".join(
                                         lqg_design.FILTERS[k]
                                         for k in c.model_based.filters_in_use.tolist())}
        values.update(loop)
        values.update(self.counts)
        values.update(self.events.counts)
        values.update({"faulty_sensors": " ".join(self._sensor_names[int(i)] for i in faulty),
                       "lost_coils": " ".join(self.controller.allocator.lost),
                       "substituted_sensors": " ".join(
                           n for n, f in zip(self._sensor_names, self.controller.failed_sensors)
                           if f),
                       "last_invalid_reason": self._last_invalid_reason,
                       "last_event_problem": self.events.last_problem,
                       "last_limited_axes": " ".join(self._last_limited),
                       "setpoint": " ".join(f"{v:.6g}" for v in c.setpoint.tolist()),
                       "stale_timeout_s": f"{self.stale.timeout_s:g}",
                       "clock_waits": self.clock_catch_up.waits,
                       "clock_wait_timeouts": self.clock_catch_up.timeouts,
                       "scheduling": self.scheduling})
        self._stats.reset()
        return level, message, values


#: The controller as a component of a process (maglev_ros.container, ``main``).
COMPONENT = node_main.Component(ControllerNode, node_cycle.warm)


def main(args=None) -> int:
    return node_main.run_node(COMPONENT.factory, args, warm=COMPONENT.warm)


def run() -> None:
    """The console script (`ros2 run`, the launch file): ``main``, then the end of the process
    without the C exit handlers (maglev_ros.node_main.exit_process)."""
    node_main.exit_process(main())


if __name__ == "__main__":
    run()
