"""The ``controller`` node: a thin rclpy adapter around ``maglev_control.controller``.

Node ``controller`` in namespace ``/maglev`` (every name relative: ``-r __ns:=/other`` moves
it). One Hall sample (``hall_voltages``) is one control cycle, on the loop skeleton
(``maglev_ros.sample_loop``) and in compiled code from the sample's bytes to the command's
(``node_cycle``); then ``coil_currents/command``, ``pose``, ``pose/estimate``, ``reference``
and ``axis_efforts``. ``setpoint`` steps all six axes together; ``~/levitate`` and ``~/land``
(std_srvs/Trigger) run the sequences; the driver's lifecycle state is polled and followed (the
body is released when the driver leaves ``active``); a stale sensor stream aborts and fades the
coils to zero; ``/diagnostics`` at 1 Hz. Parameters: ``controller_parameters``, each set
request checked as a whole before anything changes. The whole contract: docs/interface.md,
"Controller".
"""

from __future__ import annotations

import collections
import functools
import time
from typing import List, Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from maglev_control import (controller_parameters, controller_status, node_cycle, sensor_check,
                            supervision)
from maglev_control.controller import Controller, ControllerStateError, Mode
from maglev_control.controller_core import ControllerCore
from maglev_control.controller_parameters import SPEC
from maglev_ros import (cdr, coil_fault_channel, contract, diagnostics, display, event_link,
                        lifecycle_watch, node_main, sample_loop)
from maglev_description.machine import AXIS_NAMES, COIL_NAMES

NODE_NAME = "controller"
#: Driver services/topics, relative: they follow the namespace.
DRIVER_GET_STATE = "driver/get_state"
DRIVER_TRANSITION_EVENT = "driver/transition_event"
DRIVER_POLL_PERIOD_S = 0.25
DRIVER_ANSWER_TIMEOUT_S = 1.0
STALE_CHECK_PERIOD_S = 0.01  # a timer wake-up is costly next to the loop: keep timers slow
DIAGNOSTICS_EVERY = 4  # housekeeping ticks (of DRIVER_POLL_PERIOD_S): /diagnostics at 1 Hz
#: The counters of the node's diagnostics (totals, and their change per report).
COUNTERS = ("cycles", "samples_dropped_no_subscriber", "rejected.hall_voltages",
            "rejected.setpoint", "invalid_estimates", "saturated_cycles", "stale_aborts",
            "driver_aborts", "sensor_faults", "coil_faults", "innovation_warnings")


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
        c = self.controller = Controller(controller_parameters.config(p))
        c.set_setpoint({a: p[f"setpoint.{a}"] for a in AXIS_NAMES})
        self._dt = c.config.period_s
        self.stale = supervision.StaleStream(
            controller_parameters.check_stale_timeout(p["stale_timeout_s"], self._dt))
        self._sensor_names = tuple(c.estimator.sensor_names)
        self._n_sensors = len(self._sensor_names)
        chain = c.estimator.chain_model
        self._rail_v = float(chain.consts.rail)
        self.sensor_check = sensor_check.SensorCheck(
            self._sensor_names, chain.consts.rail, chain.rail_margin_v, p["sensor_check.sigma_v"],
            stuck_samples=p["sensor_check.stuck_samples"], jump_v=p["sensor_check.jump_v"])
        self.report = diagnostics.Reporter(
            self, f"{self.get_fully_qualified_name()}: control loop", "maglev", COUNTERS)
        self.counts = self.report.counts
        # The 1 kHz messages leave as CDR bytes (maglev_ros.cdr), not message objects
        self._cmd_enc = cdr.ArrayMessage("coil", len(COIL_NAMES))
        self._hall_layout = cdr.ArrayMessage("hall", self._n_sensors)  # what the plant sends
        # the core: the cycle in compiled code where it can, and the events (controller_core);
        # a failed sensor whose direction is mostly vertical leaves z, roll or pitch unobserved
        self.core = ControllerCore(
            c, self.sensor_check, self._hall_layout.head, self._cmd_enc.buffer(),
            cdr.PoseEncoder().encode([0.0] * 6, 0, 0)[:-56],
            cdr.ArrayMessage("axis", len(AXIS_NAMES)).buffer(), self.counts, self.get_logger(),
            self.report.problem, self._publish_diagnostics,
            fault_landing_s=[p["fault_landing.vertical_s"] if abs(s.direction[2]) > 0.5
                             else p["fault_landing.lateral_s"] for s in c.estimator.sensors],
            coil_landing_s=p["fault_landing.vertical_s"],
            levitate_after=int(p["levitate_after_cycles"]),
            rate=(supervision.LoopRate(self._dt, p["rate_check_cycles"])
                  if p["rate_check_cycles"] else None))
        self._compiled, self._volts = False, None  # the sample read: how, its values

        # Publishers and subscriptions without QoS event handlers (rclpy's default loggers):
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
        no_events = SubscriptionEventCallbacks(use_default_callbacks=False)
        sub = functools.partial(self.create_subscription, qos_profile=contract.QOS,
                                event_callbacks=no_events)
        setpoint = sub(PoseStamped, contract.SETPOINT, self._on_setpoint)
        # the driver's last report (why it is not active), kept as bytes: parsed only for a
        # refusal, so the 1 Hz reports of every node cost the loop a byte search each
        self._driver_reports = collections.deque(maxlen=4)
        self._driver_name_cdr = cdr.cdr_string(self._driver_fqn())
        reports = sub(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics, raw=True)
        # failed amplifier channels, as the driver finds them (maglev_driver.channel_check):
        # acknowledged once the efforts go to the coils left
        self.create_subscription(String, contract.COIL_FAULTS, self._on_coil_faults,
                                 contract.EVENTS_QOS)
        self._faults_ack = self.create_publisher(String, contract.COIL_FAULTS_ACK,
                                                 contract.EVENTS_QOS)
        self.create_service(Trigger, "~/levitate", self._on_levitate)
        self.create_service(Trigger, "~/land", self._on_land)
        # scenario events (maglev_ros.events): levitate, land and parameters at a node time
        self.events = event_link.EventLink(self, "controller", self._apply_event)
        # the loop skeleton: take, time, due events, statistics (maglev_ros.sample_loop)
        self.loop = sample_loop.SampleLoop(
            self, Float64MultiArray, contract.HALL_VOLTAGES, self, report=self.report,
            events=self.events, publish_diagnostics=self._publish_diagnostics,
            once_per_sample=True, consequence="the sample is not answered",
            event_callbacks=no_events)
        # the driver's lifecycle state (supervision.DriverState), polled and from its events
        self.driver = supervision.DriverState(self._driver_fqn(), DRIVER_ANSWER_TIMEOUT_S)
        self._driver_label = self.driver.label  # the last one logged
        self._driver_watch = lifecycle_watch.LifecycleWatch(
            self, self.driver, DRIVER_GET_STATE, DRIVER_TRANSITION_EVENT,
            self._driver_state_known, self._callback_failed)
        self.display = display.ControllerDisplay(self, c.config.rate_hz, p)  # markers/estimate
        # rare inputs, waited for at the executor's services' poll only (maglev_ros.node_main)
        self.cold = [setpoint, reports, self.events.subscription,
                     self._driver_watch.subscription]
        # one steady housekeeping timer: driver poll every tick, diagnostics every 4th
        self._ticks = 0
        self.create_timer(DRIVER_POLL_PERIOD_S, self._housekeeping,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # stale stream watch (runs only while not idle) and the release fade without samples
        # (created only while needed), both on the node clock
        self._stale_timer = self.create_timer(STALE_CHECK_PERIOD_S, self._check_stale,
                                              autostart=False)
        self._fade_timer = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"controller at {c.config.rate_hz:g} Hz, {self._n_sensors} Hall sensors "
            f"{self._sensor_names}; driver at {self._driver_fqn()}")

    # --- parameters -----------------------------------------------------------------------
    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        try:
            plan = controller_parameters.plan(self.controller,
                                              [(q.name, q.value) for q in params])
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as exc:  # never let a bug kill the parameter service
            self._callback_failed("set_parameters", exc)
            return SetParametersResult(successful=False, reason=f"internal error: {exc!r}")
        controller_parameters.apply(plan, self.controller, self.stale)
        self.display.set({q.name: q.value for q in params if q.name.startswith("display.")})
        self.get_logger().info(f"parameters set: {', '.join(q.name for q in params)}")
        return SetParametersResult(successful=True)

    # --- the control cycle (maglev_ros.sample_loop's core) -----------------------------------
    def read(self, raw: bytes) -> bool:
        """A Hall sample's bytes: read and checked in compiled code in the plant's layout, else
        in Python; False when it is refused (counted, warned: no sensor chain can produce it,
        and it gets no answer)."""
        stc = self.core.sample_to_command
        self._compiled = stc.applies() and stc.read(raw)  # False for any other layout too
        if self._compiled:
            return True
        try:
            self._volts = np.array(cdr.read_raw_array(
                raw, self._n_sensors, "hall_voltages", max_abs=self._rail_v,
                layout=self._hall_layout), dtype=np.float64)
            return True
        except ValueError as err:
            self._reject("hall_voltages", f"{err} (one value per sensor "
                         f"{self._sensor_names}, within the output rails "
                         f"+-{self._rail_v:g} V)")
            return False

    def update(self, t_ns: int, t0: float) -> bool:
        """The sample's cycle at node time ``t_ns``; True when a command was published."""
        if self._cmd_pub.get_subscription_count() == 0:
            self.counts["samples_dropped_no_subscriber"] += 1
            return False
        core = self.core
        self._publish(core.command_compiled() if self._compiled else core.command(self._volts),
                      t_ns)
        return True

    def failed(self, exc: BaseException) -> None:
        self._callback_failed("hall_voltages", exc)

    def _publish(self, command: bytes, t_ns: int) -> None:
        """A cycle's messages: the command first, then what the core writes after it."""
        self._cmd_pub.publish(command)
        pose, estimate, reference, efforts = self.core.after_command(t_ns)
        if pose is not None:
            self._pose_pub.publish(pose)
        if estimate is not None:
            self._estimate_pub.publish(estimate)
        self._ref_pub.publish(reference)
        self._eff_pub.publish(efforts)
        if self.display.due():  # after the loop's messages (maglev_ros.display)
            cs = self.controller.state
            self.display.publish(t_ns, cs.estimate, cs.reference)

    def _on_coil_faults(self, msg) -> None:
        """The driver found failed channels (ControllerCore.coils_failed); then the
        acknowledgement (on simulated time the driver holds the answer that showed the failure
        until it comes: the new distribution acts from the next sample on, in every run)."""
        try:
            report = coil_fault_channel.decode_report(msg.data, COIL_NAMES)
        except ValueError as err:  # no acknowledgement: the driver waits for its own report's
            self.report.refused("coil_faults", str(err),
                                label=self.resolve_topic_name(contract.COIL_FAULTS))
            return
        try:
            self.core.coils_failed(report.coils, report.text)
        except Exception as exc:
            self._callback_failed("coil_faults", exc)
        finally:  # the driver holds an answer back until this comes (simulated time)
            ack = String()
            ack.data = coil_fault_channel.encode_ack(report.id)
            self._faults_ack.publish(ack)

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

    def _why_not_levitate(self) -> str:
        if self.driver_state != supervision.DRIVER_ACTIVE:
            report = self.driver_report()
            why = f" (it reports: {report})" if report else ""
            return (f"driver is {self.driver_state}{why}: activate it first, e.g. `maglev up` "
                    f"or change_state on {self._driver_fqn()}")
        age = self._sample_age_s()
        if age is None or age > self.stale.timeout_s:
            last = self.core.last_invalid_reason
            return ("no usable Hall sample " + ("received yet" if age is None else
                                                f"for {age * 1e3:.0f} ms")
                    + (f" (the last one: {last})" if last else "")
                    + f" on {self.resolve_topic_name(contract.HALL_VOLTAGES)}: start the plant "
                    "or the sensor stream (and the driver, which must subscribe to "
                    f"{self.resolve_topic_name(contract.COIL_COMMAND)}) first")
        return self.core.why_not_levitate(self.loop.clock.now_ns() * 1e-9)

    def _on_levitate(self, request, response):
        try:
            why = self._why_not_levitate()
            response.success = not why
            if why:
                response.message = why
                return response
            lift_off = self.controller.mode is Mode.IDLE
            response.message = self.core.levitate()
            self._stale_timer.reset()
            if lift_off:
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

    def _on_land(self, request, response):
        try:
            descent = self.controller.mode not in (Mode.IDLE, Mode.LANDING, Mode.RELEASING)
            response.message = self.core.land()
            response.success = True
            if descent:
                self.get_logger().info(response.message)
        except Exception as exc:
            self._callback_failed("land", exc)
            response.success = False
            response.message = f"internal error: {exc!r}"
        return response

    # --- driver state ---------------------------------------------------------------------
    def _housekeeping(self) -> None:
        self._driver_watch.poll()
        self._ticks += 1
        if self._ticks % DIAGNOSTICS_EVERY == 0:
            self.loop.after_cycle.timer()  # after the next cycle while the loop runs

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
        mode = self.controller.mode
        if self.driver.releases() and self.core.release(f"driver is {label}"):
            self.counts["driver_aborts"] += 1
            self.get_logger().error(f"driver is {label} while {mode.value}: releasing the coils")

    # --- stale sensor stream --------------------------------------------------------------
    def _sample_age_s(self) -> Optional[float]:
        last = self.core.last_sample_ns
        return None if last is None else (self.loop.clock.now_ns() - last) * 1e-9

    def _check_stale(self) -> None:
        try:
            if self.controller.mode is Mode.IDLE:
                self._stale_timer.cancel()  # restarted by levitate
                return
            if self._fade_timer is not None:
                return
            reason = self.stale.check(time.monotonic(), self._sample_age_s(),
                                      own_gap_counts=not self.loop.clock.simulated)
            if reason is None:
                return
            if self.core.release(reason):  # flying (releasing already: the fade goes on)
                self.counts["stale_aborts"] += 1
                self.get_logger().error(f"{reason} (stale_timeout_s = "
                                        f"{self.stale.timeout_s:g}): releasing the coils")
            self._fade_timer = self.create_timer(self._dt, self._fade_cycle)
        except Exception as exc:
            self._callback_failed("stale_check", exc)

    def _fade_cycle(self) -> None:
        """While the stream is stale: one cycle without a sample per period, until idle."""
        try:
            if self.controller.mode is not Mode.IDLE:
                t0, now_ns = time.perf_counter(), self.loop.clock.now_ns()
                answered = self.loop.answered_ns
                if answered is not None and now_ns - answered < self._dt * 1e9:
                    return  # samples come (usable or not): their cycles continue the release
                self._publish(self.core.command(None), now_ns)
                self.loop.cycle_done(t0)
            if self.controller.mode is Mode.IDLE and self._fade_timer is not None:
                self.destroy_timer(self._fade_timer)
                self._fade_timer = None
        except Exception as exc:
            self._callback_failed("release_fade", exc)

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
        loop, core = self.loop.stats.values(), self.core
        level, message, values = controller_status.status(
            self.controller, self.sensor_check, self.report.since_report(), self.counts,
            driver_state=self.driver_state, coil_faults=core.coil_faults,
            last_problem=self.report.last_problem,
            compute_mean_s=float(loop["compute_mean_us"]) * 1e-6)
        values.update(loop)
        values.update(self.counts)
        values.update(self.events.counts)
        values.update({"last_invalid_reason": core.last_invalid_reason,
                       "last_event_problem": self.events.last_problem,
                       "last_limited_axes": " ".join(core.last_limited),
                       "stale_timeout_s": f"{self.stale.timeout_s:g}",
                       "clock_waits": self.loop.clock.waits,
                       "clock_wait_timeouts": self.loop.clock.timeouts,
                       "scheduling": self.scheduling})
        self.loop.stats.reset()
        return level, message, values


#: The controller as a component of a process (maglev_ros.container), and alone in one
#: (``main``; ``run``, the console script).
COMPONENT = node_main.Component(ControllerNode, node_cycle.warm)
main, run = COMPONENT.main, COMPONENT.run


if __name__ == "__main__":
    run()
