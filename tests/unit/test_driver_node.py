"""Tests of maglev_driver.driver_node: the lifecycle driver node, in process, over real rclpy.

The driver and a test node share one SingleThreadedExecutor. Every wait is a spin_once loop
bounded by an iteration count. The driver runs on simulated time (use_sim_time, /clock published
by the test node, one 1 ms step per control cycle, as the plant does in lockstep mode), so the
watchdog timing is deterministic. Deliberately no importorskip: a missing rclpy fails the run.
"""

import dataclasses
import math
import threading
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from maglev_description.machine import COIL_NAMES
from maglev_ros.cdr import array_msg
from maglev_ros.contract import COIL_COMMAND, COIL_CURRENTS, QOS
from maglev_ros import sim_time
from maglev_driver import amplifier
from maglev_driver.amplifier import SimulatedAmplifierBank, register
from maglev_driver.driver_node import SPEC, DriverNode

N = len(COIL_NAMES)
G = COIL_NAMES.index("G")
MS = 1_000_000  # ns
T0 = 1_000 * MS  # the first simulated time [ns]
MAX_ITERATIONS = 400  # per wait; spin_once(timeout_sec=0.05) each
RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def command(values=None, **currents):
    """A 14-current command: ``values`` or zeros with the named coils set."""
    v = np.zeros(N) if values is None else np.asarray(values, dtype=float)
    for name, i in currents.items():
        v[COIL_NAMES.index(name)] = i
    return v


class Rig:
    """The driver under test plus a test node playing plant and controller."""

    def __init__(self, context, overrides=(), sim_time=True, cli_args=None):
        params = [Parameter("use_sim_time", value=sim_time)] + list(overrides)
        self.driver = DriverNode(context=context, parameter_overrides=params, cli_args=cli_args)
        ns = self.driver.get_namespace()
        self.node = rclpy.create_node("driver_test", namespace=ns, context=context)
        self.delivered = []
        self.diagnostics = []
        self.node.create_subscription(Float64MultiArray, COIL_CURRENTS, self.delivered.append, QOS)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, QOS)
        self.cmd_pub = self.node.create_publisher(Float64MultiArray, COIL_COMMAND, QOS)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", QOS)
        self.change_state_cli = self.node.create_client(ChangeState, "driver/change_state")
        self.get_state_cli = self.node.create_client(GetState, "driver/get_state")
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.node)
        self.t_ns = 0
        self.spin_until(lambda: self.cmd_pub.get_subscription_count() >= 1
                        and self.node.count_publishers(COIL_CURRENTS) >= 1
                        and self.node.count_subscribers("/diagnostics") >= 1
                        and (not sim_time or self.clock_pub.get_subscription_count() >= 1),
                        "discovery of the driver's topics")
        self.spin_until(lambda: self.change_state_cli.service_is_ready()
                        and self.get_state_cli.service_is_ready(), "the lifecycle services")
        if sim_time:
            self.set_clock(T0)

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name == self.driver.get_fully_qualified_name():
                self.diagnostics.append(st)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.driver.destroy_node()

    # --- waiting -----------------------------------------------------------------------------

    def spin_until(self, condition, what, max_iterations=MAX_ITERATIONS):
        for _ in range(max_iterations):
            if condition():
                return
            self.executor.spin_once(timeout_sec=0.05)
        assert condition(), f"timed out waiting for {what} ({max_iterations} spin_once calls)"

    def drain(self):
        """Until the test node has received every coil_currents message the driver published."""
        self.spin_until(lambda: len(self.delivered) >= self.driver.published_count,
                        "the delivered currents")
        assert len(self.delivered) == self.driver.published_count

    def set_clock(self, t_ns):
        """Publish /clock = t_ns and wait until the driver's clock reads it."""
        self.t_ns = t_ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        for k in range(MAX_ITERATIONS):
            if self.driver.get_clock().now().nanoseconds == t_ns:
                return
            if k % 20 == 0:  # /clock is best effort on the receiving side: publish again
                self.clock_pub.publish(msg)
            self.executor.spin_once(timeout_sec=0.05)
        assert self.driver.get_clock().now().nanoseconds == t_ns, "the driver never saw /clock"

    def step_clock(self, dt_ns=MS):
        """One time step without a command: returns the timer's message, or None if it was
        silent."""
        before_ticks, before_pub = self.driver.timer_ticks, self.driver.timer_publishes
        self.set_clock(self.t_ns + dt_ns)
        # the 1 kHz timer ticks unless it is parked (it is while commands flow and for up to
        # one watch period after they stop)
        self.spin_until(lambda: self.driver.timer_ticks > before_ticks
                        or self.driver._timer.is_canceled(), "the driver's timer")
        self.drain()
        return self.delivered[-1] if self.driver.timer_publishes > before_pub else None

    def send(self, msg):
        """Publish one command message; returns the coil_currents message answering it."""
        if not isinstance(msg, Float64MultiArray):
            msg = array_msg(msg, "coil")
        before = self.driver.commands_received
        self.cmd_pub.publish(msg)
        self.spin_until(lambda: self.driver.commands_received > before, "the command callback")
        self.drain()
        return self.delivered[-1]

    def cycle(self, msg, dt_ns=MS):
        """One lockstep control cycle: time advances by dt_ns, then one command message."""
        if self.t_ns:
            self.set_clock(self.t_ns + dt_ns)
        return self.send(msg)

    # --- lifecycle through the services ----------------------------------------------------------

    def _call(self, client, request):
        future = client.call_async(request)
        self.spin_until(future.done, f"the answer of {client.srv_name}")
        return future.result()

    def change_state(self, transition_id):
        req = ChangeState.Request()
        req.transition.id = transition_id
        return self._call(self.change_state_cli, req).success

    def state(self):
        return self._call(self.get_state_cli, GetState.Request()).current_state

    def activate(self):
        assert self.change_state(Transition.TRANSITION_CONFIGURE)
        assert self.change_state(Transition.TRANSITION_ACTIVATE)
        assert self.state().id == State.PRIMARY_STATE_ACTIVE

    def wait_diagnostics(self, condition, what):
        self.spin_until(lambda: any(condition(values(st)) for st in self.diagnostics),
                        f"diagnostics with {what}")
        return next(st for st in reversed(self.diagnostics) if condition(values(st)))


def values(st):
    return {kv.key: kv.value for kv in st.values}


def level(st):
    return st.level[0] if isinstance(st.level, bytes) else st.level


def currents(msg):
    assert msg.layout.dim[0].label == "coil" and msg.layout.dim[0].size == N
    a = np.array(msg.data)
    assert a.shape == (N,)
    return a


@pytest.fixture
def rig(context):
    r = Rig(context)
    yield r
    r.close()


def settle(rig, cmd, cycles=5):
    for _ in range(cycles):
        out = currents(rig.cycle(cmd))
    return out


# --- parameters and names ------------------------------------------------------------------------

def test_parameter_defaults_are_exactly_the_declared_parameters(rig):
    d = rig.driver
    declared = set(d._parameters) - RCLPY_PARAMETERS
    assert declared == set(SPEC.names())
    # docs/interface.md: one above the controller's 51, the stage before it in the chain
    assert d.get_parameter("realtime_priority").value == 52
    PARAMETER_DEFAULTS = SPEC.defaults()
    for name, default in PARAMETER_DEFAULTS.items():
        assert d.get_parameter(name).value == default, name
    assert PARAMETER_DEFAULTS["backend"] == "simulated"
    assert PARAMETER_DEFAULTS["current_limit_a"] == 2.0
    assert PARAMETER_DEFAULTS["command_timeout_s"] == 0.020
    assert PARAMETER_DEFAULTS["rate_hz"] == 1000.0
    assert PARAMETER_DEFAULTS["coil_names"] == list(COIL_NAMES)
    assert d.describe_parameter("coil_names").read_only
    assert not d.set_parameters([Parameter("coil_names", value=["x"] * N)])[0].successful


def test_default_name_and_namespace_and_a_remapped_namespace(context):
    r = Rig(context, cli_args=["--ros-args", "-r", "__ns:=/other"], sim_time=False)
    try:
        assert r.driver.get_fully_qualified_name() == "/other/driver"
        absolute = r.node.create_client(GetState, "/other/driver/get_state")
        r.spin_until(absolute.service_is_ready, "/other/driver/get_state")
        assert r.state().label == "unconfigured"
        assert r.node.count_publishers("/other/coil_currents") == 1
    finally:
        r.close()
    d = DriverNode(context=context)
    try:
        assert d.get_fully_qualified_name() == "/maglev/driver"
    finally:
        d.destroy_node()


def test_a_destroyed_driver_leaves_the_graph_with_its_lifecycle_services(context, within):
    """Another participant (the next stack's client) must not find a destroyed driver's
    get_state: it would ask it and wait for an answer that never comes."""
    import gc

    observer_ctx = rclpy.Context()
    rclpy.init(context=observer_ctx)
    observer = rclpy.create_node("driver_graph_observer", context=observer_ctx)

    def present():
        services = {n for n, _ in observer.get_service_names_and_types()}
        nodes = set(observer.get_node_names_and_namespaces())
        return "/gone/driver/get_state" in services or ("driver", "/gone") in nodes
    gc.disable()  # what a garbage collection would release must go without one
    try:
        d = DriverNode(context=context, cli_args=["--ros-args", "-r", "__ns:=/gone"])
        assert within(present, 10.0), "the driver never appeared in the graph"
        d.destroy_node()
        assert within(lambda: not present(), 3.0), "the destroyed driver is still in the graph"
    finally:
        gc.enable()
        observer.destroy_node()
        rclpy.try_shutdown(context=observer_ctx)


def test_a_parameter_change_is_validated_and_refused_while_active(rig):
    d = rig.driver
    r = d.set_parameters([Parameter("current_limit_a", value=-1.0)])[0]
    assert not r.successful and "current_limit_a" in r.reason
    r = d.set_parameters([Parameter("command_reject_a", value=1.0)])[0]
    assert not r.successful and "current_limit_a" in r.reason
    assert d.set_parameters([Parameter("current_limit_a", value=1.5)])[0].successful
    rig.activate()
    r = d.set_parameters([Parameter("current_limit_a", value=1.0)])[0]
    assert not r.successful and "active" in r.reason
    assert d.get_parameter("current_limit_a").value == 1.5  # read at configure: 1.5 applies
    out = settle(rig, command(G=5.0))
    assert out[G] == pytest.approx(1.5, abs=1e-9)


def test_configure_with_an_unknown_backend_fails_and_stays_unconfigured(context):
    r = Rig(context, overrides=[Parameter("backend", value="no_such_amplifier")])
    try:
        assert not r.change_state(Transition.TRANSITION_CONFIGURE)
        assert r.state().id == State.PRIMARY_STATE_UNCONFIGURED
        assert "no_such_amplifier" in r.driver.last_error
        assert "simulated" in r.driver.last_error  # the message lists the known backends
        np.testing.assert_array_equal(currents(r.send(command(G=0.5))), np.zeros(N))
    finally:
        r.close()


# --- zero current unless active -----------------------------------------------------------------

def test_unconfigured_driver_answers_every_command_with_zeros(rig):
    assert rig.state().id == State.PRIMARY_STATE_UNCONFIGURED
    for msg in (command(G=0.5), command(np.full(N, 1.5)), command(G=1e6), [0.5] * 3):
        np.testing.assert_array_equal(currents(rig.cycle(msg)), np.zeros(N))
    assert rig.driver.commands_rejected == 2


def test_inactive_driver_delivers_zeros_and_active_follows_the_command(rig):
    assert rig.change_state(Transition.TRANSITION_CONFIGURE)
    assert rig.state().id == State.PRIMARY_STATE_INACTIVE
    np.testing.assert_array_equal(settle(rig, command(G=0.5)), np.zeros(N))
    assert rig.change_state(Transition.TRANSITION_ACTIVATE)
    assert rig.state().label == "active"
    out = settle(rig, command(G=0.5))
    assert out[G] == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_array_equal(np.delete(out, G), np.zeros(N - 1))
    # Deactivated: zero at once.
    assert rig.change_state(Transition.TRANSITION_DEACTIVATE)
    np.testing.assert_array_equal(currents(rig.cycle(command(G=0.5))), np.zeros(N))
    assert rig.change_state(Transition.TRANSITION_CLEANUP)
    assert rig.state().id == State.PRIMARY_STATE_UNCONFIGURED and rig.driver.core.bank is None


def test_a_command_is_reached_within_a_few_cycles_and_clamped_at_the_limit(rig):
    rig.activate()
    # Slew-rate limited and first order: on its way, monotonic, there after a few 1 ms cycles.
    g = [currents(rig.cycle(command(G=0.5)))[G] for _ in range(4)]
    assert all(0.0 <= a <= b <= 0.5 for a, b in zip(g, g[1:])) and 0.0 < g[1]
    assert g[-1] == pytest.approx(0.5, abs=1e-6)
    out = settle(rig, command(G=5.0, A=-3.0))  # beyond the 2 A limit, below command_reject_a
    assert out[G] == pytest.approx(2.0, abs=1e-9) and out[0] == pytest.approx(-2.0, abs=1e-9)
    assert rig.driver.commands_rejected == 0
    # commands in the controller's layout are answered by the compiled cycle (driver_cycle)
    d = rig.driver
    assert d.core.compiled_cycles == d.published_count - d.timer_publishes > 4


# --- garbage commands ---------------------------------------------------------------------------

def test_garbage_commands_are_dropped_counted_and_the_last_good_one_stays(rig):
    rig.activate()
    good = command(G=0.5, A=-0.25)
    out = settle(rig, good)
    np.testing.assert_allclose(out, good, atol=1e-6)
    wrong_length = array_msg([0.5] * (N - 1), "coil")
    empty = Float64MultiArray()
    garbage = [command(G=1e6), command(G=math.nan), command(A=math.inf), command(G=-11.0),
               wrong_length, empty]
    for _ in range(3):
        for msg in garbage:
            out = currents(rig.cycle(msg))
            assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 2.0)
            np.testing.assert_allclose(out, good, atol=1e-6)
    assert rig.driver.commands_rejected == 3 * len(garbage)
    st = rig.wait_diagnostics(lambda v: v["rejected_commands"] == str(3 * len(garbage)),
                              "the rejected count")
    assert values(st)["last_rejected"]
    # The watchdog is fed by good commands only: garbage for a timeout trips it.
    assert rig.driver.core.watchdog.state == "armed"
    for _ in range(25):
        rig.cycle(command(G=math.nan))
    assert rig.driver.core.watchdog.tripped


# --- the watchdog -------------------------------------------------------------------------------

def test_watchdog_ramps_to_zero_when_commands_stop_and_stays_latched(rig):
    rig.activate()
    good = command(G=0.5)
    settle(rig, good)
    t_last = rig.t_ns
    # One step after the last command the timer is silent (< 1.5 periods): nothing published.
    assert rig.step_clock() is None
    trace = []  # (ms since the last command, current of coil G)
    while rig.t_ns < t_last + 140 * MS:
        msg = rig.step_clock()
        if msg is None and rig.t_ns <= t_last + 6 * MS:
            continue  # the watch timer starts the 1 kHz timer within 5 ms of the last command
        assert msg is not None, "the timer publishes once the commands have stopped"
        out = currents(msg)
        assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 2.0)
        trace.append(((rig.t_ns - t_last) // MS, out[G]))
    g = dict(trace)
    # Before the 20 ms timeout: the last good command is held.
    assert all(g[k] == pytest.approx(0.5, abs=1e-6) for k in range(7, 21))
    # Then a visible, monotonic ramp, at zero 100 ms after the trip; the outputs are then
    # switched off: exactly 0 A.
    ramp = [g[k] for k in range(20, 121)]
    assert all(a >= b - 1e-9 for a, b in zip(ramp, ramp[1:]))  # the current loop settles by ~1e-10
    assert 0.45 < g[30] < 0.5 and g[70] == pytest.approx(0.25, abs=0.01) and 0 < g[110] < 0.06
    # the trip is seen within a millisecond of 20 ms (timer order on simulated time), so the
    # outputs are exactly zero from 122 ms on: 100 ms after the trip
    assert g[120] <= 0.011 and all(g[k] == 0.0 for k in range(122, 141))
    assert rig.driver.core.watchdog.tripped and rig.driver.core.bank.state == "open"
    st = rig.wait_diagnostics(lambda v: v["watchdog_state"] == "tripped", "the trip")
    assert level(st) == 2 and "no valid command" in values(st)["watchdog_reason"]
    assert "no valid command" in st.message
    # Commands returning do not clear the trip.
    for _ in range(10):
        np.testing.assert_array_equal(currents(rig.cycle(good)), np.zeros(N))
    # After the ramp the driver has deactivated itself (its state says the coils are off);
    # activating it again clears the trip.
    assert rig.state().label == "inactive"
    assert rig.change_state(Transition.TRANSITION_ACTIVATE)
    assert rig.driver.core.watchdog.state == "idle"
    assert settle(rig, good)[G] == pytest.approx(0.5, abs=1e-6)
    st = rig.wait_diagnostics(lambda v: v["watchdog_state"] == "armed", "a re-armed watchdog")
    assert level(st) == 0


def test_a_gap_in_zero_commands_is_no_trip_and_the_driver_stays_active(rig):
    rig.activate()
    settle(rig, command())  # the controller streams zeros while the body rests on its stops
    t_last = rig.t_ns
    while rig.t_ns < t_last + 60 * MS:  # a 60 ms gap (start-up, a busy machine)
        msg = rig.step_clock()
        if msg is not None:
            np.testing.assert_array_equal(currents(msg), np.zeros(N))
    assert not rig.driver.core.watchdog.tripped and rig.driver.core.watchdog.zero_gaps == 1
    st = rig.wait_diagnostics(lambda v: v["zero_command_gaps"] == "1", "the gap counted")
    assert level(st) == 0 and "0 A" in values(st)["last_zero_command_gap"]
    assert rig.state().label == "active"
    good = command(G=0.5)  # the next commands pass at once: supervised again
    assert settle(rig, good)[G] == pytest.approx(0.5, abs=1e-6)
    assert rig.driver.core.watchdog.state == "armed"


def test_active_without_any_command_publishes_zeros_from_the_timer(rig):
    rig.activate()
    for _ in range(30):
        msg = rig.step_clock()
        assert msg is not None
        np.testing.assert_array_equal(currents(msg), np.zeros(N))
    assert rig.driver.core.watchdog.state == "idle"  # nothing to supervise before the first command


def test_a_clock_jumping_back_does_not_break_the_cycle(rig):
    rig.activate()
    good = command(G=0.5)
    settle(rig, good)
    rig.set_clock(T0 - 500 * MS)  # e.g. a restarted simulation
    for _ in range(30):
        assert currents(rig.cycle(good))[G] == pytest.approx(0.5, abs=1e-6)
    assert rig.driver.core.watchdog.state == "armed" and rig.driver.last_error == ""


def test_a_command_that_overtook_its_clock_message_is_applied_at_the_clock_time(
        context, monkeypatch, request):
    """Lockstep: /clock t_k and the command answering sample k come from different writers, so
    the command can arrive first; it waits for the clock (ClockCatchUp) and the amplifiers
    advance by one period, not by 0 and then 2. Two coils ramped from 0 A the same way, one with
    the clock first and one with every command first, follow the same currents."""
    monkeypatch.setattr(sim_time, "CLOCK_WAIT_S", 30.0)  # the test thread publishes the clock late
    rig = Rig(context)
    request.addfinalizer(rig.close)
    rig.activate()
    rig.cycle(command())  # the first command after activate starts the amplifiers' time
    clock_first = [currents(rig.cycle(command(G=0.5)))[G] for _ in range(4)]
    waiting = rig.driver.loop.clock
    command_first = []
    for _ in range(4):
        before, t_next = waiting.waits, rig.t_ns + MS

        def publish_the_clock_once_the_driver_waits():
            for _ in range(30_000):
                if waiting.waits > before:
                    break
                time.sleep(0.001)
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(t_next, 1_000_000_000)
            rig.clock_pub.publish(msg)
        thread = threading.Thread(target=publish_the_clock_once_the_driver_waits, daemon=True)
        thread.start()
        command_first.append(currents(rig.send(command(G=0.5, A=0.5)))[0])
        thread.join()
        rig.t_ns = t_next
        assert rig.driver.get_clock().now().nanoseconds == t_next
    assert (waiting.waits, waiting.timeouts) == (4, 0)
    np.testing.assert_allclose(command_first, clock_first, rtol=0, atol=1e-12)
    assert 0.0 < clock_first[0] < 0.5  # one period on its way: the step length matters


# --- a registered backend and its faults ---------------------------------------------------------

def _hot_bank(config):
    """A simulated bank whose coils overheat within a millisecond at 2 A and cool within 0.1 s."""
    return SimulatedAmplifierBank(dataclasses.replace(
        config, thermal_time_constant_s=0.01, max_temperature_c=30.0, cooldown_hysteresis_k=1.0))


def test_a_registered_backend_is_used_and_its_fault_latches_until_reactivation(context,
                                                                            monkeypatch):
    monkeypatch.setattr(amplifier, "_REGISTRY", dict(amplifier._REGISTRY))  # restored after
    register("test_hot", _hot_bank)
    r = Rig(context, overrides=[Parameter("backend", value="test_hot")])
    try:
        r.activate()
        assert isinstance(r.driver.core.bank, SimulatedAmplifierBank)
        assert r.driver.core.bank.config.max_temperature_c == 30.0
        for _ in range(5):
            out = currents(r.cycle(command(G=5.0)))
        np.testing.assert_array_equal(out, np.zeros(N))  # over-temperature: outputs off
        st = r.wait_diagnostics(lambda v: v["amplifier_fault"] != "", "the amplifier fault")
        assert level(st) == 2 and "over-temperature" in st.message
        assert r.driver.core.watchdog.tripped and "amplifier fault" in r.driver.core.watchdog.reason
        # Re-activation is refused while the coil is hot, with the reason ...
        assert r.change_state(Transition.TRANSITION_DEACTIVATE)
        assert not r.change_state(Transition.TRANSITION_ACTIVATE)
        assert r.state().id == State.PRIMARY_STATE_INACTIVE
        assert "clear_fault" in r.driver.last_error
        # ... and accepted once it has cooled (inactive, the bank still advances).
        for _ in range(100):
            np.testing.assert_array_equal(currents(r.cycle(command(G=0.1))), np.zeros(N))
        assert r.change_state(Transition.TRANSITION_ACTIVATE)
        assert settle(r, command(G=0.1))[G] == pytest.approx(0.1, abs=1e-6)
    finally:
        r.close()


# --- diagnostics --------------------------------------------------------------------------------

def test_diagnostics_report_state_amplifier_watchdog_and_loop(rig):
    st = rig.wait_diagnostics(lambda v: v["lifecycle_state"] == "unconfigured", "unconfigured")
    assert level(st) == 0
    rig.activate()
    settle(rig, command(G=5.0), cycles=10)
    st = rig.wait_diagnostics(lambda v: v["lifecycle_state"] == "active"
                              and v["limited_channels"] == "G", "active and G limited")
    v = values(st)
    assert v["amplifier_state"] == "enabled" and v["amplifier_fault"] == ""
    assert v["watchdog_state"] == "armed" and v["backend"] == "simulated"
    assert float(v["delivered_max_a"]) == pytest.approx(2.0, abs=1e-6)
    # only G carries current: it is the hottest coil, barely above the 25 degC ambient after
    # 10 ms (its thermal time constant is a minute)
    assert v["hottest_coil"] == "G"
    assert float(v["max_temperature_c"]) == pytest.approx(25.0, abs=0.1)
    assert int(v["command_cycles"]) >= 1 and float(v["command_compute_max_us"]) > 0
    assert level(st) == 1  # at the current limit: a warning
    # The 1 Hz report keeps coming (steady clock) while simulated time stands still.
    n = len(rig.diagnostics)
    rig.spin_until(lambda: len(rig.diagnostics) > n + 1, "two periodic reports")


def test_an_injected_fault_takes_effect_at_once_but_carries_no_other_parameter_past_the_checks(
        rig):
    d = rig.driver
    rig.activate()
    # in one request with a fault, a start-up parameter is still refused while active, and the
    # fault with it (one request, one answer)
    r = d.set_parameters_atomically([Parameter("fault.coil.G", value="open"),
                                     Parameter("current_limit_a", value=1.0)])
    assert not r.successful and "active" in r.reason
    assert d.get_parameter("fault.coil.G").value == "none"
    assert d.set_parameters([Parameter("fault.coil.G", value="open")])[0].successful
    out = settle(rig, command(G=1.0))
    assert out[G] == 0.0  # the open coil delivers nothing
    r = d.set_parameters([Parameter("fault.coil.G", value="short")])[0]
    assert not r.successful and "'short'" in r.reason


def test_a_stall_of_the_driver_itself_is_no_trip_but_silence_while_it_runs_is(context):
    """On the system clock: the driver's process does not run for twice its command timeout
    (the machine stalled; here: nobody spins it) while the controller's next command waits in
    its queue. Its timers come first when it runs again and see a gap longer than the timeout;
    that is the driver's own gap, not the controller's, so it must not trip (the queued command
    feeds the watchdog). Commands that really stop while the driver runs trip it within the
    timeout as always. The timeout is 0.5 s here, not the default 20 ms: on the system clock a
    loaded machine that delays the rig's own commands by 20 ms would trip the driver
    legitimately before the stall this test is about (seen once in CI)."""
    timeout_s = 0.5
    r = Rig(context, sim_time=False,
            overrides=[Parameter("command_timeout_s", value=timeout_s)])
    try:
        r.activate()
        good = command(G=0.5)
        for _ in range(5):
            out = currents(r.send(good))
        assert out[G] > 0.1  # energised: a gap is no zero gap
        assert not r.driver.core.watchdog.tripped, r.driver.core.watchdog.reason  # before the stall
        time.sleep(2 * timeout_s)  # the driver does not run ...
        r.cmd_pub.publish(array_msg(good, "coil"))  # ... while a command waits for it
        time.sleep(0.2)  # delivered into the driver's queue (loopback)
        before = r.driver.commands_received
        r.spin_until(lambda: r.driver.commands_received > before, "the queued command")
        assert r.driver.own_stalls_skipped >= 1, "the timers came first and judged nothing"
        assert not r.driver.core.watchdog.tripped, r.driver.core.watchdog.reason
        assert r.driver.core.watchdog.state == "armed"
        # silence while the driver runs: tripped within the timeout (+ a watch period)
        # (each spin_once returns after one callback, and the 1 kHz timer runs: 0.5 s is some
        # 500 of them)
        r.spin_until(lambda: r.driver.core.watchdog.tripped, "the trip", max_iterations=40_000)
        assert "no valid command" in r.driver.core.watchdog.reason
        assert r.driver.own_stalls_skipped == 1
    finally:
        r.close()


def test_the_command_input_follows_use_sim_time_with_its_qos(context):
    """docs/interface.md: the loop input reads best effort on the system clock and reliably on
    simulated time. A use_sim_time set at run time makes the subscription again with the other
    profile: the graph then shows exactly one reader of coil_currents/command from the driver,
    of the new reliability, and commands are still answered through it."""
    from rclpy.qos import ReliabilityPolicy
    r = Rig(context, sim_time=False)
    try:
        topic = r.driver.resolve_topic_name(COIL_COMMAND)

        def readers():
            return [i.qos_profile.reliability
                    for i in r.node.get_subscriptions_info_by_topic(topic)
                    if i.node_name == r.driver.get_name()]

        r.spin_until(lambda: readers() == [ReliabilityPolicy.BEST_EFFORT], "a best-effort reader")
        for simulated, reliability in ((True, ReliabilityPolicy.RELIABLE),
                                       (False, ReliabilityPolicy.BEST_EFFORT)):
            assert r.driver.set_parameters(
                [Parameter("use_sim_time", value=simulated)])[0].successful
            r.spin_until(lambda: readers() == [reliability], f"one {reliability.name} reader")
        r.spin_until(lambda: r.cmd_pub.get_subscription_count() == 1, "the new reader matched")
        received = r.driver.commands_received
        assert currents(r.send(command(G=0.5))).tolist() == [0.0] * N  # unconfigured: off
        assert r.driver.commands_received == received + 1
    finally:
        r.close()
