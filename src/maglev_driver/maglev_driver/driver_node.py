"""The ``driver`` node: a managed (lifecycle) node over the bank of 14 current amplifiers.

    ros2 run maglev_driver driver [--ros-args -r __ns:=/other -p current_limit_a:=1.5 ...]

Node ``driver`` in namespace ``/maglev`` (every name relative: ``-r __ns:=/other`` moves it).
Subscribes ``coil_currents/command``, publishes ``coil_currents`` (one answer per good
command in every lifecycle state: zeros unless active, so a lockstep plant keeps stepping),
``coil_faults`` and ``/diagnostics``. Only an active driver energises coils. The cycle is
``driver_core`` on the loop skeleton (``maglev_ros.sample_loop``); here are the lifecycle, the
parameters (``driver_parameters``: read at ``configure`` but for the injected faults; the
backend named from the amplifier registry or its entry points), the timer that publishes when
the commands stop (the ramp to zero after a trip) and the diagnostics. The whole contract:
docs/interface.md, "Driver".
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

from maglev_description.machine import COIL_NAMES
from maglev_driver import amplifier as amplifier_core
from maglev_driver import driver_cycle
from maglev_driver.amplifier import backends
from maglev_driver.driver_core import DriverCore
from maglev_driver.driver_parameters import (FAULT_COIL, FAULT_PREFIX, PARAMETER_NAMES, SPEC,
                                             Settings, check_change, fault_name, open_bank)
from maglev_ros import (cdr, coil_fault_channel, contract, diagnostics, event_link, node_main,
                        rclpy_adapter, sample_loop)
from maglev_ros.contract import COIL_COMMAND, COIL_CURRENTS, NAMESPACE, QOS
from maglev_ros.diagnostics import ERROR, OK, WARN
from maglev_ros.own_stall import OwnStall

NODE_NAME = "driver"
#: The timer stays silent while a command message came within this many timer periods.
SILENCE_PERIODS = 1.5
WATCH_PERIOD_S = 0.005  # how soon the fast timer starts after the commands stop
DIAGNOSTICS_PERIOD_S = 1.0
_N = len(COIL_NAMES)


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
        self._settings: Optional[Settings] = None
        self._own: Optional[OwnStall] = None  # whether this process itself ran (configure)
        self._timer = self._watch_timer = None
        self._reject_a = float(self.get_parameter("command_reject_a").value)
        self._silence_s = SILENCE_PERIODS / float(self.get_parameter("rate_hz").value)
        # counters and health, for the diagnostics
        self.commands_received = self.commands_rejected = self.published_count = 0
        self.timer_ticks = self.timer_publishes = 0
        self.own_stalls_skipped = 0  # timer ticks that judged nothing after a stall of its own
        self._rejected_since_report = 0
        self._last_reject = self._last_error = ""
        self._clock_lost_reported = 0
        self._enc = cdr.ArrayMessage("coil", _N)  # the command's layout, and the answer's
        self.core = DriverCore(COIL_NAMES, self._enc.head, self._enc.buffer(), self.get_logger(),
                               self._report_trip)
        self._pub = self.create_publisher(Float64MultiArray, COIL_CURRENTS, QOS)
        self.report = diagnostics.Reporter(self, self.get_fully_qualified_name(), "simulated")
        # scenario events (maglev_ros.events): parameters at a node time
        self.events = event_link.EventLink(self, "driver")
        self.cold = [self.events.subscription]  # waited for at the executor's poll only
        # the loop skeleton: take, time, due events, statistics (maglev_ros.sample_loop)
        self.loop = sample_loop.SampleLoop(
            self, Float64MultiArray, COIL_COMMAND, self, report=self.report, events=self.events,
            publish_diagnostics=self._publish_diagnostics, consequence="the command is not driven")
        # failed channels (channel_check): announced to the controller on coil_faults; on
        # simulated time the answer to the command that showed the failure waits for the
        # controller's acknowledgement, so its new distribution acts from the next sample on
        self._faults_pub = self.create_publisher(String, contract.COIL_FAULTS, contract.EVENTS_QOS)
        self._faults_ack = self.create_subscription(String, contract.COIL_FAULTS_ACK,
                                                    self._on_fault_ack, contract.EVENTS_QOS)
        self._held_answer: Optional[Tuple[int, bytes]] = None
        self._fault_reports = 0
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self.loop.after_cycle.timer,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"unconfigured (outputs 0 A); backends: {', '.join(backends())}; configure and "
            f"activate through {self.get_fully_qualified_name()}/change_state")

    @property
    def last_error(self) -> str:
        """The reason of the last failed transition or internal error ('' if none)."""
        return self._last_error

    def _now(self) -> float:
        return self.core.now(self.loop.clock.now_ns())

    # --- the cycle (maglev_ros.sample_loop's core) --------------------------------------------
    def read(self, raw: bytes) -> bool:
        """A command's bytes: its values (compiled for the controller's layout), or False when
        it is refused: dropped without an answer (the lockstep plant steps once per answer, so
        junk must not clock the loop), counted, warned."""
        self._ran()
        self.commands_received += 1
        if self.core.read(raw, self._reject_a):
            return True
        try:
            self.core.values = np.array(cdr.read_raw_array(
                raw, _N, COIL_COMMAND, max_abs=self._reject_a, layout=self._enc))
            return True
        except ValueError as e:
            self.commands_rejected += 1
            self._rejected_since_report += 1
            self._last_reject = str(e)
            self.report.refused("commands", str(e), label=self.resolve_topic_name(COIL_COMMAND),
                                consequence="the last good command stays active")
            return False

    def update(self, t_ns: int, t0: float) -> bool:
        """The command's cycle at node time ``t_ns``: answered, or held back with the failed
        channels it showed until the controller acknowledges them (simulated time)."""
        data, found = self.core.cycle(self.core.now(t_ns))
        simulated = self.loop.clock.simulated
        # held only while someone can acknowledge (the controller publishes the acks; a display
        # that reads the reports cannot release the answer)
        if found and simulated and self._faults_ack.get_publisher_count() > 0:
            self._announce(found, t_ns, held=data)
        else:
            self._publish(data)
            if found:
                self._announce(found, t_ns if simulated else None)
        self._deactivate_if_tripped()
        return True

    def failed(self, e: BaseException) -> None:
        """Unexpected error in a cycle: trip (latched), outputs off, zeros out."""
        if not self.context.ok():  # shutting down (Ctrl-C): a callback raced it, not an error
            return
        self._last_error = f"{type(e).__name__}: {e}"
        self.report.failed("cycle (outputs off)", e)
        try:
            self.core.trip(self._now(), f"internal error: {self._last_error}")
        except Exception:
            pass
        try:
            self._publish(self.core.answer(None))
        except Exception:
            pass

    def _publish(self, data: bytes) -> None:
        self._pub.publish(data)
        self.published_count += 1

    def _announce(self, found, ns: Optional[int], held: Optional[bytes] = None) -> None:
        """Name the failed channels at ERROR and tell the controller (coil_faults, JSON:
        id, coils, text); ``held``: the answer kept back until the controller acknowledges."""
        self._fault_reports += 1
        text = "; ".join(self.core.channel_check.describe(k) for k, _ in found)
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

    # --- the timer while commands are missing ------------------------------------------------
    def _ran(self) -> bool:
        """Whether this process ran within the command timeout before this wake-up (on the
        system clock; on simulated time the gaps the watchdog judges are simulated too)."""
        own = self._own
        return own is None or own.ran(time.monotonic()) or self.loop.clock.simulated

    def _on_watch(self) -> None:
        """Start the fast timer when commands have stopped (it stops itself when they return)."""
        ran = self._ran()
        t, t_msg = self._now(), self.core.t_msg
        if self._timer.is_canceled() and (t_msg is None or t - t_msg >= self._silence_s):
            self._timer.reset()
            self._on_timer(ran)

    def _on_timer(self, ran: Optional[bool] = None) -> None:
        if ran is None:
            ran = self._ran()
        t = self._now()
        self.timer_ticks += 1
        if self.core.t_msg is not None and t - self.core.t_msg < self._silence_s:
            self._timer.cancel()  # commands are flowing: each one is answered by its callback
            return
        if self.core.active and not ran:
            # This process was stopped or starved for longer than the timeout: the commands
            # sent meanwhile still wait in its queue, and the executor serves every due timer
            # first. Taken here, each as its callback takes it; judged at the next tick.
            self.own_stalls_skipped += 1
            self.loop.take_waiting()
            return
        try:
            self._publish(self.core.tick(t))
            self.timer_publishes += 1
            self._deactivate_if_tripped()
        except Exception as e:
            self.failed(e)

    def _deactivate_if_tripped(self) -> None:
        if self.core.deactivate_after_trip:
            self.core.deactivate_after_trip = False
            self.trigger_deactivate()

    def _report_trip(self) -> None:
        wd = self.core.watchdog
        self.get_logger().error(
            f"watchdog tripped: {wd.reason}; currents ramp to 0 A within "
            f"{wd.config.ramp_down_s} s and stay off until the driver is deactivated "
            "and activated again")
        self._publish_diagnostics()

    # --- parameters --------------------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        """One request, one answer: the injected faults (at once) after the others' checks."""
        faults = [p for p in params if p.name.startswith(FAULT_PREFIX)]
        try:
            accepted = check_change({n: self.get_parameter(n).value for n in PARAMETER_NAMES},
                                    {p.name: p.value for p in params
                                     if not p.name.startswith(FAULT_PREFIX)}, self._lifecycle)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        if accepted:
            self.get_logger().info(accepted)
        return self._inject(faults) if faults else SetParametersResult(successful=True)

    def _inject(self, params) -> SetParametersResult:
        """Injected channel faults (``fault.coil.*``): checked, and given to a simulated bank at
        once (or at configure); another backend has none to inject."""
        try:
            for p in params:
                SPEC.value(p.name, p.value)
        except (KeyError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        bank = self.core.bank
        if bank is not None and not isinstance(bank, amplifier_core.SimulatedAmplifierBank):
            return SetParametersResult(successful=False, reason=(
                f"{', '.join(p.name for p in params)}: the {self._settings.backend!r} backend "
                "has no fault injection (the simulated one has)"))
        if bank is not None:
            for p in params:
                bank.inject(FAULT_COIL[p.name], p.value)
            self.get_logger().warning(f"injected channel faults: {bank.injected()}")
        return SetParametersResult(successful=True)

    # --- lifecycle ---------------------------------------------------------------------------

    def _entered(self, state: str, text: str, error: bool = False) -> TransitionCallbackReturn:
        """A transition done: the state, logged as ``state: text`` (``error``: at ERROR, the
        text alone), reported."""
        self._lifecycle = state
        if error:
            self.get_logger().error(text)
        else:
            self.get_logger().info(f"{state}: {text}")
        self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def _fail(self, what: str, e: Exception) -> TransitionCallbackReturn:
        self._last_error = f"{what} failed: {e}"
        self.get_logger().error(self._last_error)
        self._publish_diagnostics()
        return TransitionCallbackReturn.FAILURE

    def _close(self) -> None:
        bank = self.core.bank
        self.core.close()
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self.destroy_timer(self._watch_timer)
            self._timer = self._watch_timer = None
        if bank is not None:
            try:
                bank.close()
            except Exception as e:  # close() never raises by contract; a broken backend may
                self.get_logger().error(f"closing the amplifier bank failed: {e}")

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            settings = Settings({n: self.get_parameter(n).value for n in PARAMETER_NAMES})
            bank, watchdog = open_bank(settings)
        except Exception as e:
            self._lifecycle = "unconfigured"
            return self._fail("configure", e)
        self._settings = settings
        self.core.configure(bank, watchdog, settings.current_limit_a)
        self._own = OwnStall(settings.watchdog.timeout_s)
        if isinstance(bank, amplifier_core.SimulatedAmplifierBank):
            for c in COIL_NAMES:
                bank.inject(c, self.get_parameter(FAULT_PREFIX + fault_name(c)).value)
        self._reject_a = settings.command_reject_a
        self._silence_s = SILENCE_PERIODS / settings.rate_hz
        # The fast timer runs only while commands are missing: a 1 kHz timer that wakes the
        # executor for nothing costs the loop's CPU. A slow watch timer starts it.
        self._timer = self.create_timer(1.0 / settings.rate_hz, self._on_timer)
        self._watch_timer = self.create_timer(WATCH_PERIOD_S, self._on_watch)
        self._last_error = ""
        a = settings.amplifier
        return self._entered("inactive", (
            f"configured: backend {settings.backend!r}, limit {a.current_limit_a} A, bandwidth "
            f"{a.bandwidth_hz} Hz, slew {a.slew_rate_a_per_s} A/s, command timeout "
            f"{settings.watchdog.timeout_s} s, timer {settings.rate_hz} Hz; outputs off"))

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        bank = self.core.bank
        try:
            if bank.health().fault:
                bank.clear_fault()  # refused (raises) while the cause persists
            bank.enable()
            self.core.activate(self._now())
        except Exception as e:
            bank.disable()
            return self._fail("activate", e)
        self._last_error = ""
        return self._entered("active", "the amplifiers follow coil_currents/command")

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.core.active = False
        self.core.bank.disable()
        return self._entered("inactive", "outputs off (0 A)")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return self._entered("unconfigured", "amplifier bank closed")

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return self._entered("finalized", "amplifier bank closed")

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        self._last_error = self._last_error or "error during a transition"
        return self._entered("unconfigured", f"error processing: amplifier bank closed "
                             f"({self._last_error})", error=True)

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
        self.loop.stats.reset()
        self._rejected_since_report = 0
        self.core.delivered_peak = self.core.delivered_max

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
        core = self.core
        level, message, health = core.status(level, message, self._now())
        values.update(health)
        values["scheduling"] = self.scheduling
        clock_lost = self.report.counts["clock_lost"]
        if clock_lost and clock_lost != self._clock_lost_reported:
            self._clock_lost_reported = clock_lost
            level, message = ERROR, self.report.last_problem
        if self._rejected_since_report and level < WARN:
            level = WARN
            message = f"{message}; {self._rejected_since_report} command(s) dropped"
        if self._last_error and level < WARN:
            level, message = WARN, f"{message}; last error: {self._last_error}"
        since = (core.t_last - core.t_msg) if core.t_msg is not None else math.inf
        values.update({
            "commands_received": self.commands_received,
            "rejected_commands": self.commands_rejected,
            "rejected_since_last_report": self._rejected_since_report,
            "last_rejected": self._last_reject,
            "time_since_command_s": f"{since:.4f}",
            "published": self.published_count,
            "timer_publishes": self.timer_publishes,
            "own_stalls": self._own.stalls if self._own is not None else 0,
            "clock_waits": self.loop.clock.waits,
            "clock_wait_timeouts": self.loop.clock.timeouts,
            "clock_lost": clock_lost,
            "nonfinite_outputs_zeroed": core.nonfinite_outputs,
            "delivered_max_a": f"{core.delivered_max:.4f}",
            "delivered_peak_a": f"{core.delivered_peak:.4f}",
            "current_limit_a": core.limit_a,
            "last_error": self._last_error,
        })
        values.update({f"command_{k}": v for k, v in self.loop.stats.values().items()})
        values.update({k: v for k, v in self.report.counts.items() if k.startswith("rejected.")})
        values.update(self.events.counts)
        values["last_event_problem"] = self.events.last_problem
        return level, message, values, str(values["backend"])


#: The driver as a component of a process (maglev_ros.container), and alone in one
#: (``main``; ``run``, the console script).
COMPONENT = node_main.Component(DriverNode, driver_cycle.warm)
main, run = COMPONENT.main, COMPONENT.run


if __name__ == "__main__":
    run()
