"""The ``plant`` node: integrates the simulated machine and publishes what its sensors see:
``hall_voltages`` (label "hall", order ``sensor_names``), ``pose/truth`` and, in lockstep,
``/clock``; it takes ``coil_currents``. Real time: a wall-clock tick publishes the present
sample, then steps with the latest currents held, and waits (as an executor event) for a late
answer. Lockstep: the plant owns the time and steps once per answer, so runs with one seed
repeat exactly. Parameters: ``plant_parameters``; the answer timing: ``answer_timing``. The
whole contract: docs/interface.md, "Plant".
"""

from __future__ import annotations

import os
import time
from typing import Optional

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from geometry_msgs.msg import PoseStamped

from maglev_sim import hall_faults, lockstep, plant_cycle
from maglev_sim import plant as plant_core
from maglev_ros import cdr, contract, diagnostics, display, event_link, node_main, rclpy_adapter
from maglev_description.machine import DEFAULT, COIL_NAMES
from maglev_sim.answer_timing import AnswerTiming
from maglev_sim.plant import DivergenceError, Plant
from maglev_sim.plant_parameters import SPEC, check_runtime, make_plant



class PlantNode(Node):
    """See the module docstring. ``kwargs`` go to ``rclpy.node.Node``."""

    def __init__(self, **kwargs):
        super().__init__("plant", namespace=contract.NAMESPACE, **kwargs)
        SPEC.declare(self)
        p = SPEC.read(self)  # ValueError naming a refused start-up value and its range
        self.realtime_priority = node_main.realtime_priority(self, p["realtime_priority"],
                                                             p["mode"] == "lockstep")
        self.mode = p["mode"]
        self.dt = 1.0 / p["rate_hz"]
        self.reject_a = p["current_reject_a"]
        self.stall_s = p["lockstep_stall_s"]
        self.wait_subscribers = p["lockstep_wait_subscribers"]
        self.plant = make_plant(p["model"], p["field_model"], p["drive"], p["noise.enabled"],
                                int(p["noise.seed"]))
        self.n_coils = len(COIL_NAMES)
        self.held = np.zeros(self.n_coils)  # delivered currents applied in the next step
        self.sim_ns = 0
        self.steps = 0
        self.rejected = 0
        self.divergences = 0
        self.republished = 0
        self.stats = diagnostics.LoopStats()
        self.answer_timeout_s = float(p["answer_timeout_s"])
        self.amplifier_off_s = float(p["amplifier_off_s"])
        self.last_answer_wall = time.monotonic()
        self.amplifiers_off = 0  # times the delivered currents stopped for amplifier_off_s
        self.answered = True
        self.last_sample_wall = 0.0
        self.late_ticks = 0
        self.stalls = 0
        self._links_missing = ""  # what the lockstep start last said was missing
        self._links_since: Optional[float] = None  # when the lockstep start began to wait
        if p["fault.clock"] != "none" and self.mode != "lockstep":
            raise ValueError(f"fault.clock = {p['fault.clock']!r}: only in lockstep")
        self.clock_lost = p["fault.clock"] == "lost"  # fault.clock (lockstep)
        self._answer_wait = None
        self.wait_in_tick = True  # False once other nodes share the thread (share_thread)
        self.deferred = False  # a tick found the last sample unanswered (share_thread)
        self._timing_file = os.environ.get("MAGLEV_PLANT_TIMING_FILE") or None
        self.timing = AnswerTiming(self.dt, keep=self._timing_file is not None)
        self._hall_msg = cdr.ArrayMessage("hall", len(DEFAULT.sensors))
        self._currents_layout = cdr.ArrayMessage("coil", self.n_coils)  # what the driver sends
        self._truth = cdr.PoseEncoder()
        # the nonlinear plant's cycle in one compiled call (maglev_sim.plant_cycle): the
        # sample of the present state is sensed when the state is made (now, after each step)
        self.cycle = None
        if isinstance(self.plant, Plant):
            n_hall = len(DEFAULT.sensors)
            self.cycle = plant_cycle.PlantCycle(
                self.plant, self.dt, self._hall_msg.encode([0.0] * n_hall)[:-8 * n_hall],
                self._truth.encode(np.zeros(6), 0, 0)[:-56], self._currents_layout.head)
            self.cycle.sense()

        quiet = PublisherEventCallbacks(use_default_callbacks=False)  # no QoS-event waitables
        self.hall_pub = self.create_publisher(Float64MultiArray, contract.HALL_VOLTAGES, contract.QOS,
                                              event_callbacks=quiet)
        self.truth_pub = self.create_publisher(PoseStamped, contract.POSE_TRUTH, contract.QOS,
                                               event_callbacks=quiet)
        self.report = diagnostics.Reporter(self, f"{self.get_fully_qualified_name()}: plant",
                                           "maglev_sim")
        # Realtime: the delivered currents are taken at the tick (``polled``: the executor
        # leaves the subscription to the node) instead of a wake-up per message; an executor
        # that serves it anyway (rclpy's stock one) calls on_currents for each, the same work.
        # Lockstep: each answer steps the plant, from the callback.
        self._polled = self.create_subscription(
            Float64MultiArray, contract.COIL_CURRENTS, self.on_currents,
            contract.input_qos(self.mode == "lockstep"),
            raw=True, event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.polled = [self._polled] if self.mode == "realtime" else []
        chain = DEFAULT.hall
        self.faults = hall_faults.HallFaults(DEFAULT.sensor_names, chain.rail_v, chain.noise_sigma_v,
                                        int(p["noise.seed"]), chain_noise=p["noise.enabled"])
        for name in DEFAULT.sensor_names:
            self.faults.set(name, p[f"fault.hall.{name}"])
        self.plant.set_disturbance(p["disturbance.force"], p["disturbance.torque"])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(1.0, self.publish_diagnostics)
        if self.mode == "realtime":
            self.periodic = [(self.on_tick, self.dt)]  # run by the executor: see main()
        else:
            self.periodic = []
            self.clock_pub = self.create_publisher(Clock, "/clock", 10)
            # start, wait, horizon (no sample later than its plant time), stall
            self.lockstep = lockstep.LockstepProtocol(self.stall_s, p["lockstep_horizon"])
            if self.lockstep.horizon_ns is not None:
                self.create_subscription(Clock, contract.HORIZON, self._on_horizon,
                                         contract.HORIZON_QOS)
            self._next = None  # the next sample, sensed (None: not yet)
            self._shown = None  # the last sample published
            self.create_timer(0.02, self.on_lockstep_watch)
        self.events = event_link.EventLink(self, "plant")
        self.display = display.PlantDisplay(self, p["rate_hz"], p)  # markers, display/plant
        # waited for at the executor's poll only
        self.cold = [self.events.subscription, *self.display.subscriptions]
        self.get_logger().info(
            f"plant: {p['model']} model, {self.mode} at {p['rate_hz']:g} Hz, "
            f"noise {'on' if p['noise.enabled'] else 'off'} (seed {p['noise.seed']})")

    # --- parameters -----------------------------------------------------------------------
    def _on_set_parameters(self, params):
        """The injected faults (``fault.*``) and the disturbance (``disturbance.*``) change at
        any time, from the next sample (step) on; the rest is read at start-up."""
        try:
            check_runtime({p.name: p.value for p in params}, self.mode)
        except (KeyError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        clock = [p.value for p in params if p.name == "fault.clock"]
        dist = {p.name: p.value for p in params if p.name.startswith("disturbance.")}
        if dist:
            force = dist.get("disturbance.force", self.plant.disturbance[:3].tolist())
            torque = dist.get("disturbance.torque", self.plant.disturbance[3:].tolist())
            try:
                self.plant.set_disturbance(list(force), list(torque))
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
            self.get_logger().info(f"disturbance: force {list(force)} N, torque "
                                   f"{list(torque)} N m")
        self.display.set({p.name: p.value for p in params if p.name.startswith("display.")})
        hall = [p for p in params if p.name.startswith("fault.hall.")]
        for p in hall:
            self.faults.set(p.name[len("fault.hall."):], p.value)
        if hall:
            self.get_logger().warning(f"injected Hall faults: {self.faults.describe()}")
        if clock:
            self._set_clock_fault(clock[-1])
        return SetParametersResult(successful=True)

    def _set_clock_fault(self, value: str) -> None:
        """Lockstep: stop publishing /clock ('lost'), or publish it again ('none'); a sample
        that went out without its clock is published again with it (the same bytes)."""
        lost, self.clock_lost = self.clock_lost, value == "lost"
        if self.clock_lost:
            self.get_logger().warning("injected fault: /clock lost (samples go on without it)")
        elif lost:
            self.get_logger().warning("injected fault cleared: /clock published again")
            if self.lockstep.waiting and self._shown is not None:
                self.clock_pub.publish(self._shown.clock)
                self.hall_pub.publish(self._shown.hall)
                self.lockstep.sent_again(time.monotonic())

    # --- stepping -------------------------------------------------------------------------
    def _sample_bytes(self, ns: int):
        """The present state's sample as (Hall bytes, truth bytes stamped ``ns`` [ns], pose),
        the injected sensor faults applied: CDR bytes, not message objects (maglev_ros.cdr)."""
        sec, nsec = divmod(ns, 1_000_000_000)
        if self.cycle is None:  # the linear plants
            hall = self._hall_msg.encode(self.faults.publish(self.plant.hall_voltages()).tolist())
            pose = self.plant.pose()
            return hall, self._truth.encode(pose, sec, nsec), pose
        volts = self.cycle.volts
        out = self.faults.publish(volts)
        hall = (self.cycle.hall.tobytes() if out is volts
                else self._hall_msg.encode(out.tolist()))
        return hall, self.cycle.truth_bytes(sec, nsec), self.cycle.pose.copy()

    def _publish_sample(self) -> None:
        hall, truth, _ = self._sample_bytes(self.get_clock().now().nanoseconds)
        self.timing.published(time.time_ns())
        self.hall_pub.publish(hall)
        self.truth_pub.publish(truth)

    def _advance(self) -> None:
        """One step with the held currents (and, compiled, the next sample sensed); a
        divergence puts the body back on its stops."""
        try:
            if self.cycle is None:
                self.plant.step(self.held, self.dt)
            else:
                code = self.cycle.step_and_sense(self.held)
                if code != plant_core.DONE:
                    raise self.plant.divergence(code)
        except (DivergenceError, ValueError) as err:  # ValueError: currents the model refuses
            self.divergences += 1
            self.get_logger().error(f"plant diverged ({err}); the body is put back on its stops")
            self.plant.reset()
            if self.cycle is not None:
                self.cycle.sense()
        self.steps += 1
        self.sim_ns += int(round(self.dt * 1e9))
        if self.display.due():  # the state just made, on plant time in lockstep
            self.display.publish(self.sim_ns if self.mode == "lockstep" else
                                 self.get_clock().now().nanoseconds,
                                 self.plant.pose() if self.cycle is None else self.cycle.pose,
                                 self.held)

    def _take_currents(self) -> None:
        """Apply the delivered-current messages that arrived since the last tick."""
        for msg, info in rclpy_adapter.take_all(self._polled):
            self.on_currents(msg, info)

    def _wait_for_answer(self, deadline: float) -> None:
        """Block on the input subscription until the answer came or ``deadline`` (monotonic)."""
        waiter = self._answer_wait
        if waiter is None:
            waiter = self._answer_wait = rclpy_adapter.SubscriptionWait(self._polled, self.context)
        while not self.answered:
            left = deadline - time.monotonic()
            if left <= 0 or not self.context.ok():
                return
            waiter.wait(left)
            self._take_currents()

    def destroy_node(self):
        if self._timing_file is not None:
            try:
                self.timing.save(self._timing_file)
            except OSError as err:
                self.get_logger().error(f"timing file {self._timing_file}: {err}")
        return super().destroy_node()

    def share_thread(self) -> None:
        """Other nodes run on this node's thread (one process, one executor): a tick must
        not wait for the answer, which the controller and driver make on the same thread. A
        tick that finds the last sample unanswered defers the next sample to the answer's
        arrival (or to the first tick after the answer timeout), and the executor serves the
        delivered currents instead of the tick."""
        self.wait_in_tick = False
        self.polled = []

    def on_tick(self) -> None:
        t0 = time.perf_counter()
        if self.wait_in_tick:
            self._take_currents()
        now = time.monotonic()
        if not self.answered and now - self.last_sample_wall < self.answer_timeout_s:
            if self.wait_in_tick:
                self.late_ticks += 1  # the loop has not answered the last sample: wait for it
                self._wait_for_answer(self.last_sample_wall + self.answer_timeout_s)
                now = time.monotonic()
            else:
                if not self.deferred:
                    self.late_ticks += 1  # the answer's arrival publishes the next sample
                    self.deferred = True
                return
        self._sample(now, t0)

    def _sample(self, now: float, t0: float) -> None:
        """Real time: publish the next sample at ``now`` (monotonic) and step to the one after
        it; ``t0`` (perf_counter) when the work began, for the statistics."""
        self.deferred = False
        if now - self.last_answer_wall > self.amplifier_off_s and any(self.held):
            # no amplifier answers: a driver that died leaves its amplifiers without a command
            # stream, and they switch off (the currents do not stay where they were)
            self.held = np.zeros(self.n_coils)
            self.amplifiers_off += 1
        self.events.apply_due(time.time_ns())  # real time: events at wall time
        self._publish_sample()
        self._advance()
        self.answered = False
        self.last_sample_wall = now
        self.stats.tick(now, time.perf_counter() - t0)

    def _read_currents(self, raw: bytes):
        """The delivered currents [A] of the message's bytes (the driver's layout, read in
        compiled code; any other bytes through cdr.read_raw_array, which says what is wrong):
        14 finite values within current_reject_a, else ValueError."""
        currents = None if self.cycle is None else self.cycle.read_currents(raw, self.reject_a)
        if currents is not None:
            return currents
        return np.array(cdr.read_raw_array(raw, self.n_coils, "coil_currents",
                                           max_abs=self.reject_a, layout=self._currents_layout))

    def on_currents(self, msg, info=None) -> bool:
        """Apply a delivered-current message (its CDR bytes: the subscription is raw; ``info``
        its rmw message info); True if it was used (realtime: held)."""
        try:
            currents = self._read_currents(msg)
        except ValueError as err:
            self.rejected += 1
            self.report.refused("coil_currents", str(err),
                                label=self.resolve_topic_name(contract.COIL_CURRENTS),
                                consequence="the currents held stay")
            return False
        if self.mode == "realtime":
            self.held = currents
            self.answered = True
            self.last_answer_wall = time.monotonic()
            if info is not None:
                self.timing.answered(info["received_timestamp"])
            if self.deferred:  # a tick waited for this answer (share_thread)
                self._sample(self.last_answer_wall, time.perf_counter())
            return True
        if not self.lockstep.answer():
            return False  # not an answer to a sample: keep the currents of the last answer
        self.timing.answered(time.time_ns())
        t0 = time.perf_counter()
        self.held = currents  # for the step after the next: one sample of delay
        self._lockstep_publish()
        self.stats.tick(time.monotonic(), time.perf_counter() - t0)
        return True

    def _sense(self) -> lockstep.Sample:
        """Lockstep: the sample of the present state, as the bytes to publish."""
        hall, truth, pose = self._sample_bytes(self.sim_ns)
        return lockstep.Sample(self.sim_ns, cdr.encode_clock(self.sim_ns), hall, truth, pose)

    def _prepare(self) -> bool:
        """Lockstep: sense the sample of the present time, its events applied first, unless
        the horizon forbids it; True if a sample is ready."""
        if self._next is None:
            if not self.lockstep.may_sense(self.sim_ns):
                return False
            self.events.apply_due(self.sim_ns)
            self._next = self._sense()
        return True

    def _lockstep_publish(self) -> None:
        """Publish the prepared sample (clock, Hall, truth), then take the next step with the
        currents held (the previous answer's: one sample of delay) and sense the next sample
        (its events applied), where the horizon allows."""
        if self.lockstep.waiting or not self._prepare():
            return
        shown = self._shown = self._next
        self._next = None
        if not self.clock_lost:
            self.clock_pub.publish(shown.clock)
        self.timing.published(time.time_ns())
        self.hall_pub.publish(shown.hall)
        self.truth_pub.publish(shown.truth)
        self.lockstep.published(time.monotonic())
        self._advance()
        self._prepare()

    def _on_horizon(self, msg: Clock) -> None:
        if self.lockstep.horizon(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec):
            self._lockstep_publish()  # no-op while a sample waits for its answer

    def _loop_links(self):
        """lockstep.loop_links from the graph and this node's matched endpoints (the graph is
        asked only once both of the plant's links have matched something)."""
        def nodes(infos):
            return [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]
        if self.hall_pub.get_subscription_count() == 0 or self._polled.get_publisher_count() == 0:
            return False, "hall_voltages has no matched reader or coil_currents no matched writer"
        command = self.resolve_topic_name(contract.COIL_COMMAND)
        hall = nodes(self.get_subscriptions_info_by_topic(self.hall_pub.topic_name))
        currents = nodes(self.get_publishers_info_by_topic(self._polled.topic_name))
        return lockstep.loop_links(
            hall, self.hall_pub.get_subscription_count(),
            nodes(self.get_publishers_info_by_topic(command)),
            nodes(self.get_subscriptions_info_by_topic(command)), currents,
            self._polled.get_publisher_count(), self.truth_pub.get_subscription_count(),
            self.wait_subscribers)

    def on_lockstep_watch(self) -> None:
        """Start once the loop is connected (and a horizon came); publish an unanswered sample
        again once (without the horizon); report a stall (maglev_sim.lockstep)."""
        lk = self.lockstep
        connected = False
        now = time.monotonic()
        if not lk.started:
            connected, missing = self._loop_links()
            if self._links_since is None:
                self._links_since = now
            if (not connected and missing != self._links_missing
                    and now - self._links_since > lockstep.LINKS_QUIET_S):
                self._links_missing = missing  # said once per change, after a quiet while
                self.get_logger().warning(f"lockstep: waiting for the loop to connect: "
                                          f"{missing}")
        action = lk.watch(now, connected)
        if action == lockstep.START:
            self._lockstep_publish()
        elif action == lockstep.CLOCK:
            if not self.clock_lost:
                self.clock_pub.publish(cdr.encode_clock(self.sim_ns))
        elif action == lockstep.RESEND:
            # the same sample again (same bytes), for a message lost at start-up
            self.republished += 1
            if not self.clock_lost:
                self.clock_pub.publish(self._shown.clock)
            self.hall_pub.publish(self._shown.hall)
        elif action == lockstep.STALL:
            # time never goes on without the loop's answer: the run stops here, and says so
            self.stalls += 1
            self.report.problem(
                f"stalled: no answer to the sample at {self._shown.ns * 1e-9:.3f} s of plant "
                f"time for {time.monotonic() - lk.last_publish_s:.1f} s of wall time "
                "(lockstep waits for the loop; a dead or stuck controller or driver)")
            self.publish_diagnostics()

    # --- diagnostics ----------------------------------------------------------------------
    def publish_diagnostics(self) -> None:
        # lockstep: the plant is one prepared step ahead of what it published
        ahead = self.mode == "lockstep" and self._shown is not None
        pose = self._shown.pose if ahead else self.plant.pose()
        steps, sim_ns = (self.steps - 1, self._shown.ns) if ahead else (self.steps, self.sim_ns)
        level, msg = diagnostics.OK, "running"
        if self.mode == "lockstep" and self.lockstep.stalled:
            level, msg = diagnostics.ERROR, self.report.last_problem
        elif self.divergences:
            level, msg = diagnostics.ERROR, f"diverged {self.divergences} times"
        elif self.rejected:
            level, msg = diagnostics.WARN, f"{self.rejected} delivered-current messages dropped"
        values = {"mode": self.mode, "steps": steps, "sim_time_s": f"{sim_ns * 1e-9:.3f}",
                  "rejected_messages": self.rejected, "republished_samples": self.republished,
                  "late_ticks": self.late_ticks, "stalls": self.stalls,
                  "amplifiers_off": self.amplifiers_off,
                  "max_abs_current_a": f"{float(np.abs(self.held).max()):.4f}",
                  "z_um": f"{pose[2] * 1e6:.2f}", "scheduling": self.scheduling}
        values.update(self.events.counts)
        values.update(self.stats.values())
        values.update(self.timing.values())
        self.stats.reset()
        self.report.publish(level, msg, values)


#: The plant as a component of a process (maglev_ros.container), and alone in one
#: (``main``; ``run``, the console script).
COMPONENT = node_main.Component(PlantNode, plant_cycle.warm)
main, run = COMPONENT.main, COMPONENT.run


if __name__ == "__main__":
    run()
