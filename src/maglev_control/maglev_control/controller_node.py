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
import math
import time
from typing import List, Optional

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

from maglev_control import (controller_parameters, controller_status, estimation, node_cycle,
                            sensor_check, supervision)
from maglev_control.controller import Controller, ControllerStateError, Mode
from maglev_control.controller_parameters import SPEC
from maglev_ros import (cdr, cdr_compiled, coil_fault_channel, contract, diagnostics,
                        event_link, node_main, sample_loop)
from maglev_description.machine import AXIS_NAMES, COIL_NAMES

NODE_NAME = "controller"
#: Driver services/topics, relative: they follow the namespace.
DRIVER_GET_STATE = "driver/get_state"
DRIVER_TRANSITION_EVENT = "driver/transition_event"
DRIVER_POLL_PERIOD_S = 0.25
DRIVER_ANSWER_TIMEOUT_S = 1.0
STALE_CHECK_PERIOD_S = 0.01  # a timer wake-up is costly next to the loop: keep timers slow
DIAGNOSTICS_EVERY = 4  # housekeeping ticks (of DRIVER_POLL_PERIOD_S): /diagnostics at 1 Hz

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
        config = controller_parameters.config(p)
        self.controller = Controller(config)
        self.controller.set_setpoint({a: p[f"setpoint.{a}"] for a in AXIS_NAMES})
        self._dt = config.period_s
        self.stale = supervision.StaleStream(
            controller_parameters.check_stale_timeout(p["stale_timeout_s"], self._dt))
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
                "cycles", "samples_dropped_no_subscriber",
                "rejected.hall_voltages", "rejected.setpoint", "invalid_estimates",
                "saturated_cycles", "stale_aborts", "driver_aborts", "sensor_faults",
                "coil_faults", "innovation_warnings"))
        self.counts = self.report.counts
        self._last_invalid_reason = ""
        self._last_limited: tuple = ()
        self._last_fault_logged = ""
        self._last_mode = self.controller.mode
        self._last_sample_ns: Optional[int] = None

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
        # the loop skeleton: take, time, due events, statistics (maglev_ros.sample_loop)
        self._compiled, self._volts = False, None  # the sample read: how, its values
        self.loop = sample_loop.SampleLoop(
            self, Float64MultiArray, contract.HALL_VOLTAGES, self, report=self.report,
            events=self.events, publish_diagnostics=self._publish_diagnostics,
            once_per_sample=True, consequence="the sample is not answered",
            event_callbacks=no_events)

        # the driver's lifecycle state (supervision.DriverState), polled and from its events
        self.driver = supervision.DriverState(self._driver_fqn(), DRIVER_ANSWER_TIMEOUT_S)
        self._state_client = self.create_client(GetState, DRIVER_GET_STATE)
        self._state_future = None
        self._driver_label = self.driver.label  # the last one logged
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # one steady housekeeping timer: driver poll every tick, diagnostics every 4th
        self._ticks = 0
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
    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        try:
            plan = controller_parameters.plan(self.controller,
                                              [(q.name, q.value) for q in params])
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

    # --- the control cycle ----------------------------------------------------------------
    def read(self, raw: bytes) -> bool:
        """A Hall sample's bytes (maglev_ros.sample_loop): read and checked in compiled code in
        the plant's layout, else in Python; False when it is refused (counted, warned: no
        sensor chain can produce it, and it gets no answer)."""
        stc = self._sample_to_command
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
        if self._compiled:
            self._compiled_cycle(t_ns)
        else:
            self._cycle(self._volts, t_ns)
        return True

    def failed(self, exc: BaseException) -> None:
        self._callback_failed("hall_voltages", exc)

    def _levitate_if_scripted(self) -> None:
        """``levitate_after_cycles``: levitate before that cycle."""
        if self._levitate_after and self.counts["cycles"] == self._levitate_after:
            try:  # scripted: at a cycle count, not a time, so lockstep runs repeat exactly
                self.controller.levitate()
                self.get_logger().info(f"levitating at cycle {self._levitate_after} "
                                       "(levitate_after_cycles)")
            except ControllerStateError as err:
                self.get_logger().error(f"levitate_after_cycles: {err}")

    def _compiled_cycle(self, now_ns: int) -> None:
        """``_cycle`` of a sample in the plant's layout, its values read: to the command's
        bytes in compiled code (``node_cycle``); what that hands back goes on in Python."""
        self._levitate_if_scripted()
        code = self._sample_to_command(self._dt)
        if code == node_cycle.NEW_SENSOR_FAULT:  # checked: latched and named in Python
            self._cycle(self._sample_to_command.volts.copy(), now_ns, scripted=False,
                        found=self.sensor_check.latch_new())
            return
        self._cmd_pub.publish(self._sample_to_command.command_bytes())
        self.compiled_cycles += 1
        self._after_command(code == estimation.OK, True, now_ns)

    def _cycle(self, volts, now_ns: int, scripted: bool = True, found=None) -> None:
        """One control cycle at node time ``now_ns`` [ns], which stamps the pose and the
        reference (``volts`` None: a cycle without a sample). ``found``: the sample's sensor
        check ran and found these (not run again)."""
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
        self._after_command(usable, volts is not None, now_ns)

    def _after_command(self, usable: bool, sampled: bool, now_ns: int) -> None:
        """The rest of a cycle once its command is out: the pose, reference and efforts, the
        counters; ``sampled``: the cycle had a sample."""
        c = self.controller
        cs, mode = c.state, c.mode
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
                why = self._rate.why_not(self.loop.clock.now_ns() * 1e-9)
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
            self.loop.after_cycle.timer()  # after the next cycle while the loop runs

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
        return (self.loop.clock.now_ns() - self._last_sample_ns) * 1e-9

    def _check_stale(self) -> None:
        try:
            mode = self.controller.mode
            if mode is Mode.IDLE:
                self._stale_timer.cancel()  # restarted by levitate
                return
            if self._fade_timer is not None:
                return
            reason = self.stale.check(time.monotonic(), self._sample_age_s(),
                                       own_gap_counts=not self.loop.clock.simulated)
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
            t0, now_ns = time.perf_counter(), self.loop.clock.now_ns()
            answered = self.loop.answered_ns
            if answered is not None and now_ns - answered < self._dt * 1e9:
                return  # samples come (usable or not): their cycles continue the release
            self._cycle(None, now_ns)
            self.loop.cycle_done(t0)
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
        loop = self.loop.stats.values()
        level, message, values = controller_status.status(
            self.controller, self.sensor_check, self.report.since_report(), self.counts,
            driver_state=self.driver_state, coil_faults=self._coil_faults,
            last_problem=self.report.last_problem,
            compute_mean_s=float(loop["compute_mean_us"]) * 1e-6)
        values.update(loop)
        values.update(self.counts)
        values.update(self.events.counts)
        values.update({"last_invalid_reason": self._last_invalid_reason,
                       "last_event_problem": self.events.last_problem,
                       "last_limited_axes": " ".join(self._last_limited),
                       "stale_timeout_s": f"{self.stale.timeout_s:g}",
                       "clock_waits": self.loop.clock.waits,
                       "clock_wait_timeouts": self.loop.clock.timeouts,
                       "scheduling": self.scheduling})
        self.loop.stats.reset()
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
