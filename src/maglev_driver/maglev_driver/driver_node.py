"""The ``driver`` node: a managed (lifecycle) node over the bank of 14 current amplifiers.

    ros2 run maglev_driver driver [--ros-args -r __ns:=/other -p current_limit_a:=1.5 ...]
    maglev run maglev_driver driver

Node ``driver`` in namespace ``/maglev`` by default; every name it uses is relative, so
``-r __ns:=/other`` moves it. The lifecycle services ``driver/change_state``, ``driver/get_state``
(and ``driver/transition_event``) come with ``rclpy.lifecycle.LifecycleNode``.

Topics (docs/interface.md): subscribes ``coil_currents/command`` (14 commanded currents [A], label
``"coil"``), publishes ``coil_currents`` (the 14 currents the amplifiers deliver [A], label
``"coil"``) and ``/diagnostics``. A command in the controller's layout on the simulated bank is
answered in compiled code (``driver_cycle``: its values read from the bytes, the watchdog in
Python, then the bank, the channel check, the clip and the answer's bytes in one call).

Lifecycle (only an active driver energises coils)::

    unconfigured --configure--> inactive --activate--> active
                 <--cleanup---           <-deactivate-

- ``configure``: reads the parameters, builds the :class:`AmplifierConfig` and the
  :class:`WatchdogConfig`, creates the bank of backend ``backend`` from the amplifier registry
  (:func:`maglev_driver.amplifier.create`) and opens it (outputs off), starts the ``rate_hz``
  timer. Any error (invalid parameter, unknown backend, a bank that does not open) answers
  FAILURE, logs the reason and leaves the node unconfigured.
- ``activate``: clears a latched amplifier fault if the bank allows it, enables the outputs and
  re-arms the watchdog (idle until the first good command).
- A gap in the commands while every current passed through was zero (the controller streams
  zeros while the body rests on its stops) is not a fault: the outputs stay at 0 A, the gap is
  logged and counted (``zero_command_gaps``), and the driver stays active. A gap while any coil
  is energised trips the watchdog.
- ``deactivate``: outputs to 0 A at once. ``cleanup`` / ``shutdown``: close the bank.

Unconfigured or inactive, the node answers every good command message with zeros; active, it follows
the valid commands. The delivered-current publisher is a regular (not a lifecycle) publisher, so
the zeros are published in every state: a plant in lockstep mode steps once per delivered-current
message.

One cycle (the command callback; per good command message exactly one ``coil_currents``
message):

1. ``read_raw_array(msg, 14, max_abs=command_reject_a)`` on the command's CDR bytes: a message
   that is not a Float64MultiArray, of the wrong length, with a NaN
   or inf, or with any ``|value| > command_reject_a`` is garbage: dropped, counted in the
   diagnostics, warned about (throttled); it never replaces the last good command. Commands between
   ``current_limit_a`` and ``command_reject_a`` are clamped by the bank.
2. Active: a good command feeds the watchdog; the last good command goes through
   ``watchdog.apply`` (pass-through, zeros before the first feed, the ramp to zero after a trip),
   ``bank.write``, ``bank.advance(dt)`` (dt since the last advance on the node clock, clamped to
   [0, 0.1] s), ``bank.read``. Inactive: zeros (the bank still advances, so the coils cool).
3. Belt and braces: a non-finite value becomes 0, then everything is clipped to
   ``+-current_limit_a``; published.

The ``rate_hz`` timer exists from ``configure`` to ``cleanup`` (unconfigured, only command
messages are answered). It does nothing while command messages arrive (one came within the last 1.5
periods: in lockstep an extra message would step the plant an extra time). When they stop it
checks the watchdog, advances the bank with the watchdog's output and publishes, so the ramp to
zero after a trip (no good command for ``command_timeout_s``) is visible on the topic. A trip is
logged once as an error, reported as ERROR in the diagnostics with its reason and latched: once
the ramp is over the bank is disabled, and the outputs stay at exactly zero, even if the commands
return, until the node is deactivated and activated again. A latched amplifier fault (seen in the
1 Hz health check; the bank has already switched its outputs off) trips the watchdog the same way,
and ``activate`` then needs the bank to accept ``clear_fault()`` (coils cooled). On the system
clock a tick that comes after this process itself did not run for ``command_timeout_s``
(``maglev_ros.own_stall``: the machine stalled, or the process was stopped) judges nothing: the
commands sent meanwhile wait in its queue behind the timers; the next tick judges
(``own_stalls`` in the diagnostics counts such wake-ups).

All times come from the node clock (``/clock`` when ``use_sim_time`` is set); a clock that jumps
back is re-based so the times the watchdog sees stay monotonic. On simulated time a command that
arrives while the clock still reads the time of the previous one waits for the /clock message of
its sample (``sim_time.ClockCatchUp``, at most ``CLOCK_WAIT_S`` of wall time): the lockstep
plant publishes the clock first, but from another writer, so the clock can come second, and the
amplifiers would be advanced by 0 and then 2 periods (runs with one seed would differ);
``clock_waits`` / ``clock_wait_timeouts`` in the diagnostics count them. ``/diagnostics`` is
published once per second of wall (steady) time, so it keeps coming when simulated time stalls,
and at every lifecycle transition and watchdog trip.

Parameters (:data:`SPEC`) are read at ``configure``. Changing one while the driver
is active is refused with a reason; otherwise the new value is validated at once and takes effect
at the next ``configure`` (from inactive: ``cleanup``, then ``configure``). ``coil_names`` is read
only (the topic order, docs/interface.md).

The command arrives and the delivered currents leave as CDR bytes (``maglev_ros.cdr``); the
simulated bank is compiled (``maglev_driver.amplifier``).

Amplifier backends: ``backend`` names an entry of the amplifier registry. A hardware backend
registers itself with :func:`maglev_driver.amplifier.register` on import; a backend that is not
registered yet is looked up in the entry-point group :data:`BACKEND_ENTRY_POINT_GROUP` (name =
backend, object = a factory ``factory(AmplifierConfig) -> AmplifierBank``, or a module that
registers itself), so a hardware package plugs in without touching this node.
"""

from __future__ import annotations

import math
import time
from typing import Dict, Optional, Tuple

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64MultiArray, String

from maglev_driver import amplifier as amplifier_core
from maglev_driver import driver_cycle
from maglev_driver.channel_check import ChannelCheck
from maglev_ros import (cdr, coil_fault_channel, contract, diagnostics, event_link, node_main,
                        rclpy_adapter, scheduling, sim_time)
from maglev_ros.own_stall import OwnStall
from maglev_ros.parameters import READ_ONLY, STARTUP
from maglev_ros.parameters import Parameter as Param
from maglev_ros.parameters import ParameterSpec
from maglev_description.machine import COIL_NAMES
from maglev_ros.contract import COIL_COMMAND, COIL_CURRENTS, NAMESPACE, QOS
from maglev_ros.diagnostics import ERROR, OK, WARN, LoopStats
from maglev_driver.amplifier import (AmplifierBank, AmplifierConfig, backends, create,
                                     register)
from maglev_driver.watchdog import CommandWatchdog, TripResponse, WatchdogConfig

NODE_NAME = "driver"

_AMP = AmplifierConfig()
_WD = WatchdogConfig()

def _fault_name(coil: str) -> str:
    """A coil's name in its fault parameter: A' is ``A_prime`` (a quote in a parameter name
    is trouble on a command line and in YAML)."""
    return coil.replace("'", "_prime")


#: The driver's parameters (maglev_ros.parameters; the YAML file's ``driver`` section), read at
#: ``configure`` (a change is refused while active), but for the injected faults.
SPEC = ParameterSpec([
    Param("backend", "simulated", "amplifier backend, a name in the amplifier registry "
          "('simulated' built in)", when=STARTUP),
    Param("current_limit_a", float(_AMP.current_limit_a), "symmetric output limit of every "
          "amplifier; commands beyond it are clamped", unit="A", low=0.0, low_open=True,
          when=STARTUP),
    Param("bandwidth_hz", float(_AMP.bandwidth_hz), "current-loop bandwidth of the amplifiers",
          unit="Hz", low=0.0, low_open=True, when=STARTUP),
    Param("slew_rate_a_per_s", float(_AMP.slew_rate_a_per_s), "maximum |di/dt| of the "
          "amplifiers", unit="A/s", low=0.0, low_open=True, when=STARTUP),
    Param("supply_voltage_v", float(_AMP.supply_voltage_v), "amplifier supply: |R i| may not "
          "exceed it", unit="V", low=0.0, low_open=True, when=STARTUP),
    Param("command_timeout_s", float(_WD.timeout_s), "watchdog: no valid command for this "
          "long trips it (unless every current is zero)", unit="s", low=0.0, low_open=True,
          when=STARTUP),
    Param("ramp_down_s", float(_WD.ramp_down_s), "watchdog: after a trip the currents ramp "
          "linearly to 0 within this", unit="s", low=0.0, when=STARTUP),
    Param("rate_hz", 1000.0, "rate of the node's own timer, which publishes when the commands "
          "stop", unit="Hz", low=0.0, low_open=True, when=STARTUP),
    Param("command_reject_a", 10.0, "a command with any |value| above this is garbage and "
          "dropped", unit="A", low=0.0, low_open=True, when=STARTUP),
    *[Param(f"fault.coil.{_fault_name(c)}", "none", f"injected fault of coil {c}'s channel "
            "(simulated backend): none, open (delivers 0 A), stuck (holds its present "
            "current); at once", choices=amplifier_core.CHANNEL_FAULTS) for c in COIL_NAMES],
    Param("coil_names", list(COIL_NAMES), "element order of coil_currents and "
          "coil_currents/command", when=READ_ONLY),
    scheduling.priority_row("driver"),
])
PARAMETER_NAMES = SPEC.names()
#: The injected channel faults' parameters: ``fault.coil.<coil>``.
FAULT_PREFIX = "fault.coil."
_FAULT_COIL = {FAULT_PREFIX + _fault_name(c): c for c in COIL_NAMES}

#: Entry-point group searched for a backend that is not registered yet (module docstring).
BACKEND_ENTRY_POINT_GROUP = "maglev_driver.backends"

#: The timer stays silent while a command message came within this many timer periods.
SILENCE_PERIODS = 1.5
WATCH_PERIOD_S = 0.005  # how soon the fast timer starts after the commands stop
#: Upper bound of the time step given to ``bank.advance`` [s].
MAX_DT_S = 0.1
DIAGNOSTICS_PERIOD_S = 1.0

_N = len(COIL_NAMES)


class Settings:
    """The parameters, checked and turned into the objects the node uses."""

    def __init__(self, values: Dict[str, object]) -> None:
        values = {n: SPEC.value(n, v) for n, v in values.items() if n in SPEC}
        backend = values["backend"]
        if not isinstance(backend, str) or not backend.strip():
            raise ValueError(f"backend = {backend!r} is invalid: must be the name of a registered "
                             f"amplifier backend (known: {', '.join(backends())})")
        names = tuple(values["coil_names"])
        if names != COIL_NAMES:
            raise ValueError(f"coil_names = {list(names)!r} is invalid: it is read only and must "
                             f"be the topic order {list(COIL_NAMES)!r}")
        limit = float(values["current_limit_a"])
        reject = float(values["command_reject_a"])
        if reject < limit:
            raise ValueError(f"command_reject_a = {reject!r} is invalid: must be >= "
                             f"current_limit_a = {limit!r} (commands between the two are clamped, "
                             "beyond command_reject_a dropped)")
        self.backend = backend
        self.amplifier = AmplifierConfig(
            coil_names=COIL_NAMES, current_limit_a=limit,
            bandwidth_hz=float(values["bandwidth_hz"]),
            slew_rate_a_per_s=float(values["slew_rate_a_per_s"]),
            supply_voltage_v=float(values["supply_voltage_v"]))
        self.watchdog = WatchdogConfig(timeout_s=float(values["command_timeout_s"]),
                                       ramp_down_s=float(values["ramp_down_s"]))
        self.rate_hz = float(values["rate_hz"])
        self.command_reject_a = reject
        self.current_limit_a = limit


def _load_backend(name: str) -> None:
    """Make backend ``name`` known from the entry points, if it is not registered yet."""
    if name in backends():
        return
    from importlib.metadata import entry_points
    for ep in entry_points(group=BACKEND_ENTRY_POINT_GROUP):
        if ep.name == name:
            obj = ep.load()  # a module registers itself on import
            if name not in backends() and callable(obj):
                register(name, obj)
            return


class DriverNode(LifecycleNode):
    """The lifecycle driver node (module docstring). ``kwargs`` go to ``LifecycleNode``
    (``context``, ``cli_args``, ``parameter_overrides``, ...)."""

    def __init__(self, node_name: str = NODE_NAME, *, namespace: str = NAMESPACE,
                 **kwargs) -> None:
        super().__init__(node_name, namespace=namespace, **kwargs)
        SPEC.declare(self)  # the others are read and checked at configure
        self.realtime_priority = node_main.realtime_priority(
            self, SPEC.value("realtime_priority", self.get_parameter("realtime_priority").value),
            self.get_parameter("use_sim_time").value)
        # Registered after declaring: declare_parameter runs the callbacks too.
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._lifecycle = "unconfigured"
        self._active = False
        self._settings: Optional[Settings] = None
        self._bank: Optional[AmplifierBank] = None
        self._watchdog: Optional[CommandWatchdog] = None
        self._own: Optional[OwnStall] = None  # whether this process itself ran (configure)
        self._timer = None
        self._limit = float(self.get_parameter("current_limit_a").value)
        self._reject_a = float(self.get_parameter("command_reject_a").value)
        self._silence_s = SILENCE_PERIODS / float(self.get_parameter("rate_hz").value)
        self._command = np.zeros(_N)  # the last good command

        # Time: node clock, re-based on backward jumps so it stays monotonic.
        self._t_last = -math.inf
        self._t_offset = 0.0
        self._t_advance: Optional[float] = None
        self._t_msg: Optional[float] = None  # last good command message
        self._command_clock_ns: Optional[int] = None  # its raw node-clock time
        self.clock_catch_up = sim_time.ClockCatchUp(self)
        self.clock_lost = 0
        self._clock_lost_reported = 0
        self._deactivate_after_trip = False
        self._zero_gaps_logged = 0

        # Counters and health, for the diagnostics.
        self.commands_received = 0
        self.commands_rejected = 0
        self.published_count = 0
        self.timer_ticks = 0
        self.timer_publishes = 0
        self.own_stalls_skipped = 0  # timer ticks that judged nothing after a stall of its own
        self._rejected_since_report = 0
        self._last_reject = ""
        self._nonfinite_outputs = 0
        self._delivered_max = 0.0
        self._delivered_peak = 0.0
        # a trip is reported once, then latched off when its ramp is over (until re-activation)
        self.trip_response = TripResponse()
        self._last_error = ""
        self._stats = LoopStats()

        # CDR bytes in and out on the 1 kHz path (maglev_ros.cdr)
        self._enc = cdr.ArrayMessage("coil", _N)
        self._zero_bytes = self._enc.encode([0.0] * _N)
        # the usual command's cycle in compiled code, bytes to bytes (driver_cycle)
        self._compiled = driver_cycle.CommandToAnswer(self._enc.head, self._enc.buffer(), _N)
        self.compiled_cycles = 0  # commands answered by it (the others in Python)
        self._pub = self.create_publisher(Float64MultiArray, COIL_CURRENTS, QOS)
        self.report = diagnostics.Reporter(self, self.get_fully_qualified_name(), "simulated")
        # the CDR bytes, with the QoS of the node's time (made again when use_sim_time changes)
        self.command_input = sim_time.LoopInput(self, self.clock_catch_up, Float64MultiArray,
                                                COIL_COMMAND, self._on_command)
        # scenario events (maglev_ros.events): parameters at a node time
        self.events = event_link.EventLink(self, "driver")
        # failed channels (channel_check): announced to the controller on coil_faults; on
        # simulated time the answer to the command that showed the failure waits for the
        # controller's acknowledgement, so its new distribution acts from the next sample on
        self.channel_check = ChannelCheck(COIL_NAMES)
        self._faults_pub = self.create_publisher(String, contract.COIL_FAULTS, contract.EVENTS_QOS)
        self.create_subscription(String, contract.COIL_FAULTS_ACK, self._on_fault_ack,
                                 contract.EVENTS_QOS)
        self._held_answer: Optional[Tuple[int, Optional[np.ndarray]]] = None
        self._fault_reports = 0
        # after the next answered command while commands flow (diagnostics.AfterCycle)
        self._diagnostics = diagnostics.AfterCycle(self._publish_diagnostics)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._diagnostics.timer,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"unconfigured (outputs 0 A); backends: {', '.join(backends())}; configure and "
            f"activate through {self.get_fully_qualified_name()}/change_state")

    # --- read-only views (diagnostics, tests) ----------------------------------------------

    @property
    def lifecycle_state(self) -> str:
        return self._lifecycle

    @property
    def bank(self) -> Optional[AmplifierBank]:
        return self._bank

    @property
    def watchdog(self) -> Optional[CommandWatchdog]:
        return self._watchdog

    @property
    def last_error(self) -> str:
        """The reason of the last failed transition or internal error ('' if none)."""
        return self._last_error

    # --- time --------------------------------------------------------------------------------

    def _now(self, ns: Optional[int] = None) -> float:
        """The node time [s] (``ns``: a raw node-clock reading to use), never going back."""
        if ns is None:
            ns = self.clock_catch_up.now_ns()
        t = ns * 1e-9 + self._t_offset
        if t < self._t_last:  # the clock jumped back (sim restart): continue from where we were
            self._t_offset += self._t_last - t
            t = self._t_last
        self._t_last = t
        return t

    # --- the cycle ---------------------------------------------------------------------------

    def _on_command(self, msg) -> None:
        """One command: its CDR bytes (the subscription is raw)."""
        c0 = time.perf_counter()
        self._ran()
        self.commands_received += 1
        t = None
        try:
            # the controller's layout: read and checked in compiled code
            cmd = self._compiled.read(msg, self._reject_a)  # None for any other layout too
            if cmd is None:
                try:
                    cmd = np.array(cdr.read_raw_array(msg, _N, COIL_COMMAND,
                                                      max_abs=self._reject_a, layout=self._enc))
                except ValueError as e:
                    # Dropped without an answer: a delivered-current message answers a command,
                    # and the lockstep plant steps once per answer, so junk must not clock the
                    # loop.
                    self._reject(str(e))
                    return
            # simulated time: the /clock of this command's sample may arrive after it (junk
            # above never waits for it)
            ns = self.clock_catch_up.now_after(self._command_clock_ns)  # None: system clock
            if self.clock_catch_up.timed_out:
                # simulated time: not acted on at a stale time (the lockstep run stops here)
                self.clock_lost += 1
                self.report.problem(f"coil_currents/command: no /clock after "
                                    f"{ns * 1e-9:.3f} s came within {sim_time.CLOCK_WAIT_S:g} s "
                                    "of wall time: the command is not driven")
                self._publish_diagnostics()
                return
            self._command_clock_ns = ns
            self.events.apply_due(ns if ns is not None else time.time_ns())
            t = self._now(ns)
            self._t_msg = t  # the timer stays silent while good commands flow
            answer = None
            if self._active:
                self._command = cmd
                self._watchdog.feed(t)
                out, found, answer = self._drive_and_check(t)
            else:
                self._idle(t)
                out, found = None, []
            if (found and self.clock_catch_up.simulated
                    and self._faults_pub.get_subscription_count() > 0):
                self._announce(found, ns, held=out)  # answered once the controller took it
            else:
                self._publish(out, answer)
                if found:
                    self._announce(found, ns)
            self._deactivate_if_tripped()
        except Exception as e:  # never let one message take the node down
            t = self._now() if t is None else t
            self._internal_error(t, e)
        self._stats.tick(t, time.perf_counter() - c0)
        self._diagnostics.cycle_done()

    def _check_channels(self, out: Optional[np.ndarray]) -> list:
        """The channels that deliver off their accepted command (channel_check), while the
        amplifiers drive and the watchdog passes the commands through."""
        bank, wd = self._bank, self._watchdog
        if out is None or wd is None or wd.tripped or not self._active:
            return []
        accepted = getattr(bank, "command", None)
        if accepted is None:
            return []
        if self.channel_check.any_latched and not accepted.any():
            self.channel_check.clear()  # every coil at rest (the body landed): check afresh
        return self.channel_check.update(accepted, out)

    def _announce(self, found, ns: Optional[int], held=None) -> None:
        """Name the failed channels at ERROR and tell the controller (coil_faults, JSON:
        id, coils, text); ``held``: the answer kept back until the controller acknowledges."""
        self._fault_reports += 1
        text = "; ".join(self.channel_check.describe(k) for k, _ in found)
        self.report.problem(text)
        msg = String()
        msg.data = coil_fault_channel.encode_report(coil_fault_channel.Report(
            self._fault_reports, ns, tuple(COIL_NAMES[k] for k, _ in found), text))
        if held is not None:
            self._held_answer = (self._fault_reports, held)
        self._faults_pub.publish(msg)
        self._publish_diagnostics()

    def _on_fault_ack(self, msg) -> None:
        try:
            try:
                ack = coil_fault_channel.decode_ack(msg.data)
            except ValueError as err:
                self.report.refused("coil_faults/ack", str(err),
                                    label=self.resolve_topic_name(contract.COIL_FAULTS_ACK))
                return
            held = self._held_answer
            if held is not None and ack == held[0]:
                self._held_answer = None
                self._publish(held[1])
        except Exception as e:  # noqa: BLE001 -- a message never takes the node down
            self.report.failed("coil_faults/ack", e)

    def _ran(self) -> bool:
        """Whether this process ran within the command timeout before this wake-up (on the
        system clock; on simulated time the gaps the watchdog judges are simulated too)."""
        own = self._own
        return own is None or own.ran(time.monotonic()) or self.clock_catch_up.simulated

    def _on_watch(self) -> None:
        """Start the fast timer when commands have stopped (it stops itself when they return)."""
        ran = self._ran()
        t = self._now()
        if self._timer.is_canceled() and (self._t_msg is None or t - self._t_msg >= self._silence_s):
            self._timer.reset()
            self._on_timer(ran)

    def _on_timer(self, ran: Optional[bool] = None) -> None:
        if ran is None:
            ran = self._ran()
        t = self._now()
        self.timer_ticks += 1
        if self._t_msg is not None and t - self._t_msg < self._silence_s:
            self._timer.cancel()  # commands are flowing: each one is answered by its callback
            return
        if self._active and not ran:
            # This process was stopped or starved for longer than the timeout (the machine
            # stalled): the commands sent meanwhile still wait in its queue, and the executor
            # serves timers first, all of them that are due (another timer would judge with
            # the queue still full). Taken here, each as its callback takes it; judged at the
            # next tick.
            self.own_stalls_skipped += 1
            # taken first: a command's scenario event may set use_sim_time, and LoopInput then
            # destroys this subscription
            for msg, _ in list(rclpy_adapter.take_all(self.command_input.subscription)):
                self._on_command(msg)
            return
        try:
            out = self._drive(t) if self._active else self._idle(t)
            self._publish(out)
            self.timer_publishes += 1
            self._deactivate_if_tripped()
        except Exception as e:
            self._internal_error(t, e)

    def _deactivate_if_tripped(self) -> None:
        if self._deactivate_after_trip:
            self._deactivate_after_trip = False
            self.trigger_deactivate()

    def _advance(self, t: float) -> None:
        self._bank.advance(self._advance_dt(t))

    def _advance_dt(self, t: float) -> float:
        """The time [s] the bank advances by to reach ``t`` (from its last advance; at most
        MAX_DT_S); taken: the next is counted from ``t``."""
        dt = 0.0 if self._t_advance is None else min(max(t - self._t_advance, 0.0), MAX_DT_S)
        self._t_advance = t
        return dt

    def _drive_and_check(self, t: float):
        """Active, a command's cycle: ``_drive`` and the channel check. Returns the delivered
        currents, the channels found failed now, and the answer's bytes when the compiled cycle
        wrote them (``driver_cycle``: a bank with a record, the watchdog passing, no channel
        latched; the currents returned then are the answer's, made finite and clipped), else
        None."""
        bank, check = self._bank, self.channel_check
        if bank.record is None or check.any_latched:
            out = self._drive(t)
            return out, self._check_channels(out), None
        out = self._watchdog_output(t)
        if self._watchdog.tripped:
            out = self._write_and_advance(out, t)
            return out, self._check_channels(out), None
        fast = self._compiled
        code = fast.drive(bank, check, out, self._advance_dt(t), self._limit)
        if code == driver_cycle.ANSWERED:
            self.compiled_cycles += 1
            return fast.delivered.copy(), [], fast.answer_bytes()
        if code == driver_cycle.OVER_TEMPERATURE:  # as bank.advance does
            bank.over_temperature(int(fast.info[driver_cycle.HOT]))
            out = bank.read()
            return out, self._check_channels(out), None
        out = bank.read()  # CHANNEL_FAULT: checked, latched here
        return out, check.latch_new(bank.command, out), None

    def _drive(self, t: float) -> np.ndarray:
        """Active: the last good command through the watchdog and the bank; the delivered
        currents."""
        return self._write_and_advance(self._watchdog_output(t), t)

    def _write_and_advance(self, out: np.ndarray, t: float) -> np.ndarray:
        bank = self._bank
        bank.write(out)
        self._advance(t)
        return bank.read()

    def _watchdog_output(self, t: float) -> np.ndarray:
        """The last good command through the watchdog at ``t``; a trip's report and latch."""
        wd = self._watchdog
        out = wd.apply(self._command, t)
        if wd.zero_gaps != self._zero_gaps_logged:
            self._zero_gaps_logged = wd.zero_gaps
            self.get_logger().info(f"{wd.last_zero_gap}: not a fault (nothing energised); the "
                                   "outputs stay at 0 A and the next command arms the watchdog")
        bank = self._bank
        if wd.tripped:
            if self.trip_response.to_report(wd):
                self._report_trip()
            if self.trip_response.to_latch(wd, t):
                # The ramp is over: switch the outputs off, so they are exactly 0 A (not the
                # current loop's exponential tail) until deactivate + activate.
                bank.disable()
                self.get_logger().warning("watchdog ramp finished: amplifier outputs disabled; "
                                          "the driver deactivates itself until activated again")
                # the lifecycle state tells everyone (the controller refuses to levitate with
                # an inactive driver); activate clears the trip
                self._deactivate_after_trip = True
        return out

    def _idle(self, t: float) -> None:
        """Inactive: outputs off; the (open) bank still advances, so the coils cool."""
        if self._bank is not None:
            self._advance(t)
        return None

    def _publish(self, out: Optional[np.ndarray], answer: Optional[bytes] = None) -> None:
        """Answer with the delivered currents ``out`` (None: outputs off), or with the bytes
        ``answer`` the compiled cycle wrote for them (made finite and clipped there)."""
        if answer is not None:
            data = answer
            info = self._compiled.info
            self._nonfinite_outputs += int(info[driver_cycle.NONFINITE])
            m = self._delivered_max = float(info[driver_cycle.DELIVERED_MAX])
            if m > self._delivered_peak:
                self._delivered_peak = m
        elif out is None:
            data = self._zero_bytes
            self._delivered_max = 0.0
        else:
            # Belt and braces, on the 14 Python floats (cheaper than numpy calls at this size):
            # a non-finite value becomes 0, then everything is clipped to +-current_limit_a.
            lst = out.tolist()
            if not all(map(math.isfinite, lst)):
                self._nonfinite_outputs += 1
                lst = [v if math.isfinite(v) else 0.0 for v in lst]
            hi = self._limit
            lo = -hi
            lst = [hi if v > hi else (lo if v < lo else v) for v in lst]
            m = max(max(lst), -min(lst))
            self._delivered_max = m
            if m > self._delivered_peak:
                self._delivered_peak = m
            data = self._enc.encode(lst)
        self._pub.publish(data)
        self.published_count += 1

    def _reject(self, why: str) -> None:
        self.commands_rejected += 1
        self._rejected_since_report += 1
        self._last_reject = why
        self.report.refused("commands", why, label=self.resolve_topic_name(COIL_COMMAND),
                            consequence="the last good command stays active")

    def _report_trip(self) -> None:
        self.get_logger().error(
            f"watchdog tripped: {self._watchdog.reason}; currents ramp to 0 A within "
            f"{self._watchdog.config.ramp_down_s} s and stay off until the driver is deactivated "
            "and activated again")
        self._publish_diagnostics()

    def _internal_error(self, t: float, e: Exception) -> None:
        """Unexpected error in a cycle: trip (latched), outputs off, zeros out."""
        if not self.context.ok():  # shutting down (Ctrl-C): a callback raced it, not an error
            return
        self._last_error = f"{type(e).__name__}: {e}"
        self.report.failed("cycle (outputs off)", e)
        try:
            if self._active and self._watchdog is not None:
                self._watchdog.trip(t, f"internal error: {self._last_error}")
                if self.trip_response.to_report(self._watchdog):
                    self._report_trip()
            if self._bank is not None and self._active:
                self._bank.disable()
        except Exception:
            pass
        try:
            self._publish(None)
        except Exception:
            pass

    # --- parameters --------------------------------------------------------------------------

    def _on_set_parameters(self, params) -> SetParametersResult:
        faults = [p for p in params if p.name.startswith(FAULT_PREFIX)]
        rest = [p for p in params if not p.name.startswith(FAULT_PREFIX)]
        if faults and rest:  # one request, one answer: the faults with the others' checks
            result = self._on_set_parameters(rest)
            return self._inject(faults) if result.successful else result
        if faults:
            return self._inject(faults)
        mine = [p for p in params if p.name in SPEC and p.name != 'realtime_priority']
        if not mine:
            return SetParametersResult(successful=True)
        names = ", ".join(p.name for p in mine)
        if self._lifecycle == "active":
            return SetParametersResult(successful=False, reason=(
                f"{names}: the driver reads its parameters at configure and is active now; "
                "deactivate and clean it up, set the parameter, then configure and activate "
                "again"))
        values = {n: self.get_parameter(n).value for n in PARAMETER_NAMES}
        values.update({p.name: p.value for p in mine})
        try:
            Settings(values)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        when = ("at the next configure (cleanup, then configure)"
                if self._lifecycle == "inactive" else "at configure")
        self.get_logger().info(f"{names} accepted; takes effect {when}")
        return SetParametersResult(successful=True)

    def _inject(self, params) -> SetParametersResult:
        """Injected channel faults (``fault.coil.*``): checked, and given to a simulated bank at
        once (or at configure); another backend has none to inject."""
        try:
            for p in params:
                SPEC.value(p.name, p.value)
        except (KeyError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        bank = self._bank
        if bank is not None and not isinstance(bank, amplifier_core.SimulatedAmplifierBank):
            return SetParametersResult(successful=False, reason=(
                f"{', '.join(p.name for p in params)}: the {self._settings.backend!r} backend "
                "has no fault injection (the simulated one has)"))
        if bank is not None:
            for p in params:
                bank.inject(_FAULT_COIL[p.name], p.value)
            self.get_logger().warning(f"injected channel faults: {bank.injected()}")
        return SetParametersResult(successful=True)

    # --- lifecycle ---------------------------------------------------------------------------

    def _fail(self, what: str, e: Exception) -> TransitionCallbackReturn:
        self._last_error = f"{what} failed: {e}"
        self.get_logger().error(self._last_error)
        self._publish_diagnostics()
        return TransitionCallbackReturn.FAILURE

    def _close(self) -> None:
        self._active = False
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self.destroy_timer(self._watch_timer)
            self._timer = self._watch_timer = None
        if self._bank is not None:
            try:
                self._bank.close()
            except Exception as e:  # close() never raises by contract; a broken backend may
                self.get_logger().error(f"closing the amplifier bank failed: {e}")
        self._bank = None
        self._watchdog = None
        self._t_advance = None

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        bank = None
        try:
            values = {n: self.get_parameter(n).value for n in PARAMETER_NAMES}
            settings = Settings(values)
            _load_backend(settings.backend)
            bank = create(settings.backend, settings.amplifier)
            bank.open()
            watchdog = CommandWatchdog(settings.watchdog)
        except Exception as e:
            if bank is not None:
                try:
                    bank.close()
                except Exception:
                    pass
            self._lifecycle = "unconfigured"
            return self._fail("configure", e)
        self._settings = settings
        self._bank = bank
        self._watchdog = watchdog
        self._own = OwnStall(settings.watchdog.timeout_s)
        if isinstance(bank, amplifier_core.SimulatedAmplifierBank):
            for c in COIL_NAMES:
                bank.inject(c, self.get_parameter(FAULT_PREFIX + _fault_name(c)).value)
        self._zero_gaps_logged = 0
        self._limit = settings.current_limit_a
        self._reject_a = settings.command_reject_a
        self._silence_s = SILENCE_PERIODS / settings.rate_hz
        self._command = np.zeros(_N)
        self._t_advance = None
        # The fast timer runs only while commands are missing: a 1 kHz timer that wakes the
        # executor for nothing costs the loop's CPU. A slow watch timer starts it.
        self._timer = self.create_timer(1.0 / settings.rate_hz, self._on_timer)
        self._watch_timer = self.create_timer(WATCH_PERIOD_S, self._on_watch)
        self._last_error = ""
        self._lifecycle = "inactive"
        a = settings.amplifier
        self.get_logger().info(
            f"configured: backend {settings.backend!r}, limit {a.current_limit_a} A, bandwidth "
            f"{a.bandwidth_hz} Hz, slew {a.slew_rate_a_per_s} A/s, command timeout "
            f"{settings.watchdog.timeout_s} s, timer {settings.rate_hz} Hz; outputs off")
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            if self._bank.health().fault:
                self._bank.clear_fault()  # refused (raises) while the cause persists
            self._bank.enable()
            t = self._now()
            self._watchdog.rearm(t)
        except Exception as e:
            self._bank.disable()
            return self._fail("activate", e)
        self._command = np.zeros(_N)
        self.trip_response.reset()
        self._active = True
        self._lifecycle = "active"
        self._last_error = ""
        self.get_logger().info("active: the amplifiers follow coil_currents/command")
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self._bank.disable()
        self._lifecycle = "inactive"
        self.get_logger().info("inactive: outputs off (0 A)")
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        self._lifecycle = "unconfigured"
        self.get_logger().info("unconfigured: amplifier bank closed")
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        self._lifecycle = "finalized"
        self.get_logger().info("finalized: amplifier bank closed")
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        self._lifecycle = "unconfigured"
        self._last_error = self._last_error or "error during a transition"
        self.get_logger().error(f"error processing: amplifier bank closed ({self._last_error})")
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self):
        self._close()  # outputs off whatever happens
        result = super().destroy_node()
        rclpy_adapter.release_state_machine(self)  # the node leaves the graph now
        return result

    # --- diagnostics -------------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        try:
            self.report.publish(*self.diagnostic_status())
        except Exception as e:  # e.g. while the context shuts down
            self.report.failed("diagnostics", e)
        self._stats.reset()
        self._rejected_since_report = 0
        self._delivered_peak = self._delivered_max

    def diagnostic_status(self):
        """(level, message, values, hardware id) of the driver's status now (does not reset the
        per-report statistics). Also the 1 Hz health check: a latched amplifier fault trips the
        watchdog (latched)."""
        values: Dict[str, object] = {"lifecycle_state": self._lifecycle}
        level, message = OK, {"unconfigured": "unconfigured: outputs off (0 A)",
                              "inactive": "inactive: outputs off (0 A)",
                              "active": "active: following coil_currents/command",
                              "finalized": "finalized: bank closed"}.get(self._lifecycle,
                                                                          self._lifecycle)
        s = self._settings
        values["backend"] = s.backend if s is not None else self.get_parameter("backend").value
        bank, wd = self._bank, self._watchdog
        if bank is not None:
            h = bank.health()
            temps = h.temperatures_c
            hot = max(range(len(temps)), key=temps.__getitem__) if temps else 0
            limited = [n for n, lim in zip(bank.coil_names, h.limited) if lim]
            values.update({
                "amplifier_state": h.state, "amplifier_enabled": h.enabled,
                "amplifier_fault": h.fault,
                "max_temperature_c": f"{temps[hot]:.1f}" if temps else "",
                "hottest_coil": bank.coil_names[hot] if temps else "",
                "limited_channels": " ".join(limited)})
            if h.fault and self._active and wd is not None and not wd.tripped:
                wd.trip(self._now(), f"amplifier fault: {h.fault}")
            if h.fault:
                level, message = ERROR, f"amplifier fault: {h.fault}"
            elif limited and level < WARN:
                level, message = WARN, f"{message}; current limit reached on {' '.join(limited)}"
        else:
            values.update({"amplifier_state": "closed", "amplifier_enabled": False,
                           "amplifier_fault": "", "max_temperature_c": "", "hottest_coil": "",
                           "limited_channels": ""})
        values["watchdog_state"] = wd.state if wd is not None else ""
        values["watchdog_reason"] = wd.reason if wd is not None else ""
        values["zero_command_gaps"] = wd.zero_gaps if wd is not None else 0
        values["last_zero_command_gap"] = wd.last_zero_gap if wd is not None else ""
        values["scheduling"] = self.scheduling
        if wd is not None and wd.tripped:
            if self.trip_response.to_report(wd):
                self.get_logger().error(f"watchdog tripped: {wd.reason}; outputs off until "
                                        "deactivate + activate")
            level = ERROR
            message = (f"watchdog tripped: {wd.reason}; outputs latched at 0 A until the driver "
                       "is deactivated and activated again")
        if self.clock_lost and self.clock_lost != self._clock_lost_reported:
            self._clock_lost_reported = self.clock_lost
            level, message = ERROR, self.report.last_problem
        if self._rejected_since_report and level < WARN:
            level = WARN
            message = f"{message}; {self._rejected_since_report} command(s) dropped"
        if self._last_error and level < WARN:
            level, message = WARN, f"{message}; last error: {self._last_error}"
        t = self._t_last
        since = (t - self._t_msg) if self._t_msg is not None else math.inf
        values.update({
            "commands_received": self.commands_received,
            "rejected_commands": self.commands_rejected,
            "rejected_since_last_report": self._rejected_since_report,
            "last_rejected": self._last_reject,
            "time_since_command_s": f"{since:.4f}",
            "published": self.published_count,
            "timer_publishes": self.timer_publishes,
            "own_stalls": self._own.stalls if self._own is not None else 0,
            "clock_waits": self.clock_catch_up.waits,
            "clock_wait_timeouts": self.clock_catch_up.timeouts,
            "clock_lost": self.clock_lost,
            "nonfinite_outputs_zeroed": self._nonfinite_outputs,
            "delivered_max_a": f"{self._delivered_max:.4f}",
            "delivered_peak_a": f"{self._delivered_peak:.4f}",
            "current_limit_a": self._limit,
            "last_error": self._last_error,
        })
        values.update({f"command_{k}": v for k, v in self._stats.values().items()})
        values.update({k: v for k, v in self.report.counts.items() if k.startswith("rejected.")})
        values.update(self.events.counts)
        values["last_event_problem"] = self.events.last_problem
        return level, message, values, str(values["backend"])


#: The driver as a component of a process (maglev_ros.container, ``main``).
COMPONENT = node_main.Component(DriverNode, driver_cycle.warm)


def main(args=None) -> int:
    return node_main.run_node(COMPONENT.factory, args, warm=COMPONENT.warm)


def run() -> None:
    """The console script (`ros2 run`, the launch file): ``main``, then the end of the process
    without the C exit handlers (maglev_ros.node_main.exit_process)."""
    node_main.exit_process(main())


if __name__ == "__main__":
    run()
