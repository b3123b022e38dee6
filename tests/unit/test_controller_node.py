"""The controller node in-process over real rclpy: parameters, one cycle per Hall sample, refusals,
levitate/land, driver state, stale stream, diagnostics.

Each test gets a fresh rclpy.Context and its own namespace (``--ros-args -r __ns:=...``, which also
tests that every name is relative); the controller and a small test node spin in one
SingleThreadedExecutor. Waits are bounded by spin_once iteration counts, never by wall-clock
thresholds. tests/conftest.py isolates ROS_DOMAIN_ID and keeps discovery on localhost.
"""

import importlib.metadata
import math
import threading
import time
import uuid

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import State, TransitionEvent
from lifecycle_msgs.srv import GetState
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from scipy.spatial.transform import Rotation
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from maglev_control import controller_node as cn
from maglev_control.controller import DEFAULT_GAINS, GAIN_RANGES, ControllerConfig, Mode
from maglev_ros import cdr, contract, diagnostics, sim_time
from maglev_ros.parameters import READ_ONLY
from maglev_description.machine import AXIS_NAMES, COIL_NAMES, DEFAULT
from maglev_sim.plant import Plant, PlantConfig

MAX_SPINS = 1000  # spin_once returns early on every callback (the 200 Hz stale timer)
SPIN_TIMEOUT_S = 0.02
#: Declared by rclpy itself in every Jazzy node.
RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}
REST = Plant(config=PlantConfig(noise=False)).hall_voltages().tolist()


class Rig:
    """The controller node plus a test node in one fresh context and a unique namespace."""

    def __init__(self, overrides=()):
        if not any(p.name == "rate_check_cycles" for p in overrides):
            # the rig publishes samples by hand, not at the control rate
            overrides = [Parameter("rate_check_cycles", value=0), *overrides]
        if not any(p.name == "sensor_check.sigma_v" for p in overrides):
            # its samples are noise-free (REST again and again): no stuck or noisy check
            overrides = [Parameter("sensor_check.sigma_v", value=0.0), *overrides]
        self.ns = f"/t{uuid.uuid4().hex[:10]}"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=["--ros-args", "-r", f"__ns:={self.ns}"])
        self.node = self.tester = self.executor = None
        try:
            self.node = cn.ControllerNode(context=self.context,
                                          parameter_overrides=list(overrides))
            self.tester = t = Node("tester", context=self.context)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
            self.executor.add_node(t)
        except BaseException:
            self.close()
            raise
        self.hall_pub = t.create_publisher(Float64MultiArray, contract.HALL_VOLTAGES, contract.QOS)
        self.setpoint_pub = t.create_publisher(PoseStamped, contract.SETPOINT, contract.QOS)
        self.event_pub = t.create_publisher(TransitionEvent, "driver/transition_event", contract.QOS)
        self.clock_pub = t.create_publisher(Clock, "/clock", 10)
        self.commands, self.poses, self.refs, self.efforts, self.diags = [], [], [], [], []
        self.cmd_sub = t.create_subscription(Float64MultiArray, contract.COIL_COMMAND,
                                             self.commands.append, contract.QOS)
        t.create_subscription(PoseStamped, contract.POSE, self.poses.append, contract.QOS)
        t.create_subscription(PoseStamped, contract.REFERENCE, self.refs.append, contract.QOS)
        t.create_subscription(Float64MultiArray, contract.AXIS_EFFORTS, self.efforts.append, contract.QOS)
        t.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self.diags.append, contract.QOS)
        self.set_params = t.create_client(SetParameters, "controller/set_parameters")
        self.set_atomic = t.create_client(SetParametersAtomically,
                                          "controller/set_parameters_atomically")
        self.levitate_client = t.create_client(Trigger, "controller/levitate")
        self.land_client = t.create_client(Trigger, "controller/land")
        self.driver_state = None

    # --- spinning --------------------------------------------------------------------------
    def spin_until(self, predicate, what, max_spins=MAX_SPINS):
        for _ in range(max_spins):
            if predicate():
                return
            self.executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        if not predicate():
            raise AssertionError(f"not within {max_spins} spin_once calls: {what}")

    def spin(self, n):
        for _ in range(n):
            self.executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)

    def call(self, client, request):
        self.spin_until(client.service_is_ready, f"service {client.srv_name} ready")
        future = client.call_async(request)
        self.spin_until(future.done, f"answer from {client.srv_name}")
        return future.result()

    # --- inputs ----------------------------------------------------------------------------
    def connected(self):
        self.spin_until(lambda: self.hall_pub.get_subscription_count() > 0
                        and self.node._cmd_pub.get_subscription_count() > 0, "topics matched")

    def publish_hall(self, values):
        self.hall_pub.publish(cdr.array_msg(values, "hall"))  # the plant's layout

    def cycle(self, values=REST):
        """One Hall sample -> wait for its command."""
        self.connected()
        n = len(self.commands)
        self.publish_hall(values)
        self.spin_until(lambda: len(self.commands) > n, "a command for the Hall sample")
        return self.commands[-1]

    def unusable(self, values):
        """One well-formed Hall sample that gives no pose -> its command (the efforts the core
        holds: every well-formed sample is answered), counted; returns the command."""
        self.connected()
        n, k = len(self.commands), self.node.counts["invalid_estimates"]
        self.publish_hall(values)
        self.spin_until(lambda: len(self.commands) > n, "a command for the unusable sample")
        assert self.node.counts["invalid_estimates"] == k + 1
        return self.commands[-1]

    def refused(self, values):
        """One Hall message that no sensor chain can produce -> refused, no command."""
        self.connected()
        n, k = len(self.commands), self.node.counts.get("rejected.hall_voltages", 0)
        self.publish_hall(values)
        self.spin_until(lambda: self.node.counts.get("rejected.hall_voltages", 0) > k,
                        "the message refused")
        assert len(self.commands) == n

    def set_parameters(self, **values):
        req = SetParameters.Request()
        req.parameters = [Parameter(k.replace("__", "."), value=v).to_parameter_msg()
                          for k, v in values.items()]
        return self.call(self.set_params, req).results

    def set_atomically(self, **values):
        req = SetParametersAtomically.Request()
        req.parameters = [Parameter(k.replace("__", "."), value=v).to_parameter_msg()
                          for k, v in values.items()]
        return self.call(self.set_atomic, req).result

    def fake_driver(self, state_id):
        """A driver/get_state service answering ``self.driver_state``."""
        self.driver_state = state_id

        def get_state(request, response):
            response.current_state = State(id=self.driver_state, label="")
            return response

        self.tester.create_service(GetState, "driver/get_state", get_state)

    def publish_clock(self, t_ns):
        """Simulated time t_ns on /clock; returns once the controller's clock shows it."""
        self.spin_until(lambda: self.clock_pub.get_subscription_count() > 0, "/clock matched")
        msg = Clock()
        msg.clock = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        for _ in range(20):  # the time source subscribes best effort: resend if ever lost
            self.clock_pub.publish(msg)
            for _ in range(20):
                if self.node.get_clock().now().nanoseconds == t_ns:
                    return
                self.executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        raise AssertionError(f"the controller's clock does not follow /clock to {t_ns} ns")

    def close(self):
        if self.executor is not None:
            self.executor.shutdown()
        for n in (self.tester, self.node):
            if n is not None:
                n.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def make_rig():
    rigs = []

    def make(overrides=()):
        rig = Rig(overrides)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


@pytest.fixture
def rig(make_rig):
    return make_rig()


def levitated_rig(make_rig, *extra):
    """A rig with an active fake driver, a lift-off of 10 ms and a stale timeout that spinning
    for service calls (wall time) cannot reach."""
    rig = make_rig([Parameter("levitate_duration_s", value=0.01),
                    Parameter("stale_timeout_s", value=30.0), *extra])
    rig.fake_driver(State.PRIMARY_STATE_ACTIVE)
    rig.spin_until(lambda: rig.node.driver_state == "active", "driver state polled")
    return rig


def pose6(msg):
    p, o = msg.pose.position, msg.pose.orientation
    return [p.x, p.y, p.z, *Rotation.from_quat([o.x, o.y, o.z, o.w]).as_euler("ZYX")[::-1]]


# --- parameters ------------------------------------------------------------------------------

def test_parameter_defaults_are_the_declared_parameters_with_their_values(make_rig):
    # the rig turns the rate and noise checks off unless asked: here they get their defaults
    node = make_rig([Parameter("rate_check_cycles", value=100),
                     Parameter("sensor_check.sigma_v", value=DEFAULT.hall.noise_sigma_v)]).node
    declared = set(node.list_parameters([], 0).names) - RCLPY_PARAMETERS
    assert declared == set(cn.SPEC.names())
    # docs/interface.md: one above the plant's 50, the stage before it in the chain
    assert node.get_parameter("realtime_priority").value == 51
    read_only = set(cn.SPEC.names(READ_ONLY))
    assert read_only == {"axis_names", "coil_names", "sensor_names"}
    defaults = cn.SPEC.defaults()
    for name, default in defaults.items():
        assert node.get_parameter(name).value == default, name
        if name not in read_only:
            integers = ("levitate_after_cycles", "rate_check_cycles", "realtime_priority",
                        "sensor_check.stuck_samples")
            kind = (str if name == "control_law" else bool if name == "display.enabled"
                    else int if name in integers else float)
            assert isinstance(default, kind), name
        assert node.describe_parameter(name).description, name
    cfg = ControllerConfig()
    assert defaults["rate_hz"] == cfg.rate_hz == 1000.0
    assert defaults["trim_current_a"] == cfg.trim_current_a
    assert defaults["current_limit_a"] == cfg.current_limit_a
    assert defaults["stale_timeout_s"] == 0.05
    for axis, g in zip(AXIS_NAMES, DEFAULT_GAINS):
        assert defaults[f"gains.{axis}.kp"] == g.kp
        assert defaults[f"gains.{axis}.tau"] == g.tau
        for field, (lo, hi) in GAIN_RANGES.items():
            r = node.describe_parameter(f"gains.{axis}.{field}").floating_point_range[0]
            assert (r.from_value, r.to_value) == (lo, hi)
    for axis, lim in zip(AXIS_NAMES, (1e-3,) * 3 + (math.radians(1.0),) * 3):
        assert defaults[f"setpoint.{axis}"] == 0.0
        r = node.describe_parameter(f"setpoint.{axis}").floating_point_range[0]
        assert r.from_value == pytest.approx(-lim) and r.to_value == pytest.approx(lim)
    assert node.get_parameter("axis_names").value == list(AXIS_NAMES)
    assert node.get_parameter("coil_names").value == list(COIL_NAMES)
    assert node.get_parameter("sensor_names").value == list(DEFAULT.sensor_names)
    for name in read_only:
        assert node.describe_parameter(name).read_only


def test_read_only_names_cannot_be_set(rig):
    (res,) = rig.set_parameters(sensor_names=["a", "b"])
    assert not res.successful and "read-only" in res.reason
    assert rig.node.get_parameter("sensor_names").value == list(DEFAULT.sensor_names)


def test_node_name_and_default_namespace():
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    try:
        node = cn.ControllerNode(context=context)
        assert node.get_fully_qualified_name() == "/maglev/controller"
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_namespace_remap_moves_topics_and_services(rig):
    assert rig.node.get_fully_qualified_name() == f"{rig.ns}/controller"
    want = {f"{rig.ns}/controller/levitate", f"{rig.ns}/controller/land",
            f"{rig.ns}/controller/set_parameters"}
    rig.spin_until(lambda: want <= {n for n, _ in rig.tester.get_service_names_and_types()},
                   "the controller's services under the namespace")
    topics = {n for n, _ in rig.node.get_topic_names_and_types()}
    assert {f"{rig.ns}/coil_currents/command", f"{rig.ns}/hall_voltages", f"{rig.ns}/pose",
            f"{rig.ns}/reference", f"{rig.ns}/axis_efforts", "/diagnostics"} <= topics


def test_setpoint_out_of_range_is_refused_naming_the_range_and_nothing_changes(rig):
    (res,) = rig.set_parameters(setpoint__z=0.01)
    assert not res.successful
    assert "setpoint.z" in res.reason and "0.001" in res.reason and "0.01" in res.reason
    assert rig.node.get_parameter("setpoint.z").value == 0.0
    np.testing.assert_array_equal(rig.node.controller.setpoint, np.zeros(6))
    # just past the edge rclpy tolerates: the core refuses with its message
    (res,) = rig.set_parameters(setpoint__z=1.0000005e-3)
    assert not res.successful
    assert res.reason == "setpoint.z = 0.0010000005 is invalid: allowed [-0.001, 0.001] m"
    assert rig.node.get_parameter("setpoint.z").value == 0.0
    np.testing.assert_array_equal(rig.node.controller.setpoint, np.zeros(6))


def test_setpoint_in_range_is_accepted(rig):
    (res,) = rig.set_parameters(setpoint__z=1e-4)
    assert res.successful, res.reason
    assert rig.node.get_parameter("setpoint.z").value == 1e-4
    np.testing.assert_array_equal(rig.node.controller.setpoint, [0, 0, 1e-4, 0, 0, 0])


def test_atomic_setpoints_step_together_or_not_at_all(rig):
    res = rig.set_atomically(setpoint__x=2e-4, setpoint__yaw=1e-3)
    assert res.successful, res.reason
    np.testing.assert_array_equal(rig.node.controller.setpoint, [2e-4, 0, 0, 0, 0, 1e-3])
    res = rig.set_atomically(setpoint__x=3e-4, setpoint__y=0.01)
    assert not res.successful and "setpoint.y" in res.reason
    np.testing.assert_array_equal(rig.node.controller.setpoint, [2e-4, 0, 0, 0, 0, 1e-3])
    assert rig.node.get_parameter("setpoint.x").value == 2e-4


@pytest.mark.parametrize("name,value,words", [
    ("gains__z__kp", -1.0, ("gains.z.kp", "0.0", "1000000.0")),
    ("gains__roll__tau", 2.0, ("gains.roll.tau", "1.0")),
    ("gains__x__ki", math.nan, ("gains.x.ki",)),
    ("gains__yaw__kd", "high", ("type",)),
])
def test_bad_gains_are_refused_and_nothing_changes(rig, name, value, words):
    before = rig.node.controller.config.gains
    (res,) = rig.set_parameters(**{name: value})
    assert not res.successful
    for w in words:
        assert w in res.reason
    assert rig.node.controller.config.gains == before


def test_gains_retune_atomically(rig):
    res = rig.set_atomically(gains__z__kp=4000.0, gains__z__ki=-5.0)
    assert not res.successful
    assert rig.node.controller.gains("z") == DEFAULT_GAINS[2]
    assert rig.node.get_parameter("gains.z.kp").value == DEFAULT_GAINS[2].kp
    res = rig.set_atomically(gains__z__kp=4000.0, gains__z__ki=1.2e5, gains__x__tau=2e-3)
    assert res.successful, res.reason
    assert rig.node.controller.gains("z").kp == 4000.0
    assert rig.node.controller.gains("z").ki == 1.2e5
    assert rig.node.controller.gains("x").tau == 2e-3
    assert rig.node.controller.pids[2].config.kp == 4000.0


def test_start_up_parameters_are_refused_at_run_time_with_a_reason(rig):
    (res,) = rig.set_parameters(rate_hz=500.0)
    assert not res.successful and "start-up" in res.reason and "restart" in res.reason
    (res,) = rig.set_parameters(current_limit_a=2.0)  # unchanged: accepted, a no-op
    assert res.successful
    # read by the node alone (not in the configuration): refused with the reason, not failed
    (res,) = rig.node.set_parameters([Parameter("display.rate_hz", value=10.0)])
    assert not res.successful and "start-up" in res.reason and "internal" not in res.reason
    assert rig.node.report.counts["callback_errors"] == 0
    (res,) = rig.set_parameters(stale_timeout_s=1e-4)
    assert not res.successful and "stale_timeout_s" in res.reason and "allowed" in res.reason
    res = rig.set_atomically(stale_timeout_s=0.1, land_duration_s=0.8)
    assert res.successful, res.reason
    assert rig.node.stale.timeout_s == 0.1
    assert rig.node.controller.config.land_duration_s == 0.8


def test_start_up_overrides_configure_the_core(make_rig):
    rig = make_rig([Parameter("rate_hz", value=500.0), Parameter("trim_current_a", value=0.7),
                    Parameter("setpoint.z", value=2e-4), Parameter("gains.z.kp", value=3000.0),
                    Parameter("sensor_names", value=["bogus"])])
    c = rig.node.controller
    assert c.config.rate_hz == 500.0 and c.config.trim_current_a == 0.7
    assert c.setpoint[2] == 2e-4 and c.gains("z").kp == 3000.0
    assert rig.node.get_parameter("sensor_names").value == list(DEFAULT.sensor_names)


def test_invalid_start_up_parameter_fails_with_the_reason():
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    try:
        with pytest.raises(ValueError, match="stale_timeout_s"):
            cn.ControllerNode(context=context,
                              parameter_overrides=[Parameter("stale_timeout_s", value=1e-4)])
    finally:
        rclpy.try_shutdown(context=context)


# --- the cycle -------------------------------------------------------------------------------

def test_one_cycle_per_hall_sample(rig):
    for k in range(1, 6):
        rig.cycle()
        assert len(rig.commands) == k
    rig.spin_until(lambda: len(rig.refs) == 5 and len(rig.efforts) == 5 and len(rig.poses) == 5,
                   "pose, reference and efforts of each cycle")
    rig.spin(20)
    assert (len(rig.commands), len(rig.refs), len(rig.efforts), len(rig.poses)) == (5,) * 4
    cmd = rig.commands[-1]
    assert cmd.layout.dim[0].label == "coil" and cmd.layout.dim[0].size == 14
    assert list(cmd.data) == [0.0] * 14  # idle: coils off
    assert rig.efforts[-1].layout.dim[0].label == "axis" and len(rig.efforts[-1].data) == 6
    pose = pose6(rig.poses[-1])
    assert rig.poses[-1].header.frame_id == contract.FRAME_ID
    assert pose[2] == pytest.approx(-1.52e-3, abs=2e-5)  # on the stops
    assert rig.node.counts["cycles"] == 5
    # samples in the plant's layout run the node's cycle in compiled code (node_cycle)
    assert rig.node.core.compiled_cycles == 5


def test_a_sample_published_again_at_the_same_time_is_not_answered_twice(make_rig):
    """The lockstep plant publishes an unanswered sample again after lockstep_stall_s; if the
    first copy was only late, a second command would be taken as the answer to the next sample
    and shift the loop by one for the rest of the run. Same bytes at a new time are a new
    sample (a body at rest without noise)."""
    rig = make_rig([Parameter("use_sim_time", value=True)])
    rig.publish_clock(1_000_000_000)
    rig.cycle()
    rig.connected()
    rig.publish_hall(REST)  # the same sample again, same simulated time
    rig.spin_until(lambda: rig.node.counts["duplicate_samples"] == 1, "the duplicate counted")
    rig.spin(10)
    assert len(rig.commands) == 1 and rig.node.counts["cycles"] == 1
    rig.publish_clock(1_001_000_000)
    rig.cycle()  # the same voltages one step later: answered
    assert len(rig.commands) == 2 and rig.node.counts["duplicate_samples"] == 1


def test_a_sample_that_overtook_its_clock_waits_for_it_is_stamped_with_it_and_answered(
        make_rig, monkeypatch):
    """Lockstep: /clock t_k and sample k come from different writers, so the sample can arrive
    while the clock still reads t_(k-1). It waits for the clock (ClockCatchUp): stamped t_k, and
    a sample with the bytes of the last one (a body at rest, no noise) is a new sample, not the
    same one published again."""
    monkeypatch.setattr(sim_time, "CLOCK_WAIT_S", 30.0)  # the test thread publishes the clock late
    rig = make_rig([Parameter("use_sim_time", value=True)])
    t1 = 1_000_000_000
    rig.publish_clock(t1)
    rig.cycle()
    waiting = rig.node.loop.clock

    def publish_the_clock_once_the_controller_waits():
        for _ in range(30_000):
            if waiting.waits:
                break
            time.sleep(0.001)
        msg = Clock()
        msg.clock = Time(sec=1, nanosec=1_000_000)
        rig.clock_pub.publish(msg)
    thread = threading.Thread(target=publish_the_clock_once_the_controller_waits, daemon=True)
    thread.start()
    rig.cycle()  # the same voltages, before their clock
    thread.join()
    assert (waiting.waits, waiting.timeouts) == (1, 0)
    assert len(rig.commands) == 2 and rig.node.counts["duplicate_samples"] == 0
    rig.spin_until(lambda: len(rig.refs) == 2, "the second reference")
    stamp = rig.refs[-1].header.stamp
    assert stamp.sec * 1_000_000_000 + stamp.nanosec == t1 + 1_000_000


def test_without_a_command_subscriber_samples_are_dropped_and_counted(rig):
    rig.tester.destroy_subscription(rig.cmd_sub)
    rig.spin_until(lambda: rig.hall_pub.get_subscription_count() > 0
                   and rig.node._cmd_pub.get_subscription_count() == 0, "no command subscriber")
    for _ in range(3):
        rig.publish_hall(REST)
    rig.spin_until(lambda: rig.node.counts["samples_dropped_no_subscriber"] == 3,
                   "3 dropped samples")
    rig.spin(10)
    assert rig.node.counts["cycles"] == 0 and rig.refs == [] and rig.poses == []


def test_wrong_length_and_nan_hall_messages_do_not_crash_and_are_counted(rig):
    rig.connected()
    rig.publish_hall([1.0, 2.0, 3.0])
    rig.spin_until(lambda: rig.node.counts["rejected.hall_voltages"] == 1, "rejected sample")
    rig.publish_hall([])
    rig.spin_until(lambda: rig.node.counts["rejected.hall_voltages"] == 2, "rejected sample")
    assert rig.commands == []
    rig.refused([math.nan] * 6)  # no sensor chain gives these: refused, no command
    rig.refused(REST[:-1] + [math.inf])
    rig.refused(REST[:-1] + [1e3])  # beyond the +-18 V output rails
    assert rig.node.counts["rejected.hall_voltages"] == 5
    assert rig.commands == [] and rig.node.counts["invalid_estimates"] == 0
    held = rig.unusable(REST[:-1] + [18.0])  # y2 at its rail: answered, no pose
    assert list(held.data) == [0.0] * 14  # idle: the efforts held are none
    assert rig.node.counts["invalid_estimates"] == 1
    assert "y2" in rig.node.core.last_invalid_reason and "rail" in rig.node.core.last_invalid_reason
    rig.cycle()
    # a reference for each answered sample, a pose for the usable one only
    rig.spin_until(lambda: len(rig.refs) == 2, "a reference for each answered sample")
    rig.spin_until(lambda: len(rig.poses) == 1, "the pose of the usable sample")
    assert len(rig.poses) == 1
    assert rig.node.counts["callback_errors"] == 0


def test_an_exception_in_a_callback_is_logged_and_counted_not_fatal(rig, monkeypatch):
    arguments = rig.node.controller.cycle_arguments  # what every cycle of the node asks for
    calls = []

    def broken(*a, **k):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("boom")
        return arguments(*a, **k)

    monkeypatch.setattr(rig.node.controller, "cycle_arguments", broken)
    rig.connected()
    rig.publish_hall(REST)
    rig.spin_until(lambda: rig.node.counts["callback_errors"] == 1, "the error counted")
    rig.cycle()
    assert len(rig.commands) == 1


def test_setpoint_topic_steps_all_axes_and_refuses_bad_ones(rig):
    def send(pose=(0, 0, 2e-4, 0, 0, 1e-3), quat=None, frame=contract.FRAME_ID):
        msg = cdr.pose_msg(pose, Time(), frame)
        if quat is not None:
            o = msg.pose.orientation
            o.x, o.y, o.z, o.w = quat
        rig.spin_until(lambda: rig.setpoint_pub.get_subscription_count() > 0, "matched")
        rig.setpoint_pub.publish(msg)

    send()
    rig.spin_until(lambda: rig.node.controller.setpoint[2] == pytest.approx(2e-4),
                   "set-point applied")
    np.testing.assert_allclose(rig.node.controller.setpoint, [0, 0, 2e-4, 0, 0, 1e-3],
                               atol=1e-15)
    good = rig.node.controller.setpoint
    bad = [dict(quat=(0.0, 0.0, 0.0, 2.0)), dict(pose=(0, 0, 0.01, 0, 0, 0)),
           dict(pose=(math.nan, 0, 0, 0, 0, 0)), dict(pose=(0, 0, 0, 0, 0, 0.1)),
           dict(frame="world")]
    for k, kw in enumerate(bad, 1):
        send(**kw)
        rig.spin_until(lambda: rig.node.counts["rejected.setpoint"] == k, f"refusal {k}")
    np.testing.assert_array_equal(rig.node.controller.setpoint, good)


# --- services, driver state, stale stream ----------------------------------------------------

def test_levitate_is_refused_while_no_driver_is_active_with_the_hint(rig):
    rig.cycle()
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert not res.success
    assert "activate it first" in res.message and "maglev up" in res.message
    assert f"change_state on {rig.ns}/driver" in res.message
    rig.fake_driver(State.PRIMARY_STATE_INACTIVE)
    rig.spin_until(lambda: rig.node.driver_state == "inactive", "driver state polled")
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert not res.success and res.message.startswith("driver is inactive: activate it first")
    assert rig.node.controller.mode is Mode.IDLE


def test_levitate_refusal_says_why_the_driver_is_not_active_from_its_diagnostics(rig):
    rig.cycle()
    rig.fake_driver(State.PRIMARY_STATE_INACTIVE)
    rig.spin_until(lambda: rig.node.driver_state == "inactive", "driver state polled")
    pub = rig.tester.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.QOS)
    rig.spin_until(lambda: pub.get_subscription_count() > 0, "/diagnostics matched")
    why = "watchdog tripped: no valid command for 0.0213 s (timeout_s = 0.02 s) at t = 3.1 s"
    others = diagnostics.status(f"{rig.ns}/plant: plant", "maglev_sim", diagnostics.OK, "running",
                       {"driver": f"{rig.ns}/driver"})
    pub.publish(diagnostics.diagnostic_array(rig.tester.get_clock().now().to_msg(), [
        others, diagnostics.status(f"{rig.ns}/driver", "simulated", diagnostics.ERROR, why, {})]))
    pub.publish(diagnostics.diagnostic_array(rig.tester.get_clock().now().to_msg(), [others]))
    rig.spin_until(lambda: rig.node.driver_report() == why, "the driver's report kept")
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert not res.success
    assert res.message.startswith(f"driver is inactive (it reports: {why}): activate it first")


def test_levitate_is_refused_until_the_loop_runs_at_its_rate(make_rig):
    """On simulated time (deterministic): samples 20 ms apart (the plant waiting for answers
    that do not reach it) are refused with the rate; samples 1 ms apart are accepted."""
    rig = make_rig([Parameter("use_sim_time", value=True), Parameter("rate_check_cycles",
                                                                     value=10),
                    Parameter("stale_timeout_s", value=30.0)])
    rig.fake_driver(State.PRIMARY_STATE_ACTIVE)
    rig.spin_until(lambda: rig.node.driver_state == "active", "driver state polled")
    t = 1_000_000_000
    for _ in range(10):
        t += 20_000_000
        rig.publish_clock(t)
        rig.cycle()
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert not res.success and res.message.startswith("the loop does not run at its rate")
    assert "every 20.0 ms, expected 1.0 ms" in res.message
    assert rig.node.controller.mode is Mode.IDLE
    for _ in range(10):
        t += 1_000_000
        rig.publish_clock(t)
        rig.cycle()
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert res.success, res.message


def test_levitate_is_refused_without_a_valid_estimate(make_rig):
    rig = levitated_rig(make_rig)
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert not res.success and "no usable Hall sample" in res.message
    rig.unusable(REST[:-1] + [18.0])
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert not res.success and "sensor y2 at rail" in res.message


def test_levitate_hold_land_and_abort_when_the_driver_goes_inactive(make_rig):
    rig = levitated_rig(make_rig)
    rig.cycle()
    res = rig.call(rig.levitate_client, Trigger.Request())
    assert res.success, res.message
    assert rig.node.controller.mode is Mode.LEVITATING
    for _ in range(12):
        rig.cycle()
    assert rig.node.controller.mode is Mode.HOLDING
    assert max(abs(v) for v in rig.commands[-1].data) > 0.1  # the coils carry current
    res = rig.set_atomically(setpoint__x=1e-4, setpoint__yaw=1e-3)
    assert res.successful
    rig.cycle()
    rig.spin_until(lambda: len(rig.refs) == len(rig.commands), "reference of the cycle")
    np.testing.assert_allclose(pose6(rig.refs[-1]), [1e-4, 0, 0, 0, 0, 1e-3], atol=1e-12)
    # the driver is deactivated: the controller releases at once
    rig.driver_state = State.PRIMARY_STATE_INACTIVE
    ev = TransitionEvent()
    ev.start_state = State(id=State.TRANSITION_STATE_DEACTIVATING, label="deactivating")
    ev.goal_state = State(id=State.PRIMARY_STATE_INACTIVE, label="inactive")
    rig.event_pub.publish(ev)
    rig.spin_until(lambda: rig.node.controller.mode is Mode.RELEASING, "abort on driver loss")
    assert rig.node.controller.fault == "driver is inactive"
    assert rig.node.counts["driver_aborts"] == 1
    for _ in range(110):  # release_duration 0.1 s
        rig.cycle()
    assert rig.node.controller.mode is Mode.IDLE and list(rig.commands[-1].data) == [0.0] * 14


def test_land_from_holding_descends_then_releases(make_rig):
    rig = levitated_rig(make_rig, Parameter("land_duration_s", value=0.01))
    rig.cycle()
    assert rig.call(rig.levitate_client, Trigger.Request()).success
    for _ in range(12):
        rig.cycle()
    res = rig.call(rig.land_client, Trigger.Request())
    assert res.success and "landing" in res.message
    assert rig.node.controller.mode is Mode.LANDING
    for _ in range(130):
        rig.cycle()
    assert rig.node.controller.mode is Mode.IDLE and rig.node.controller.fault == ""
    res = rig.call(rig.land_client, Trigger.Request())
    assert res.success and "already idle" in res.message


def test_stale_sensor_stream_aborts_and_fades_the_coils_to_zero(make_rig):
    rig = levitated_rig(make_rig, Parameter("use_sim_time", value=True),
                        Parameter("stale_timeout_s", value=0.05))
    t = 100 * 1_000_000_000
    ms = 1_000_000
    rig.publish_clock(t)
    rig.cycle()
    assert rig.call(rig.levitate_client, Trigger.Request()).success
    for _ in range(15):
        t += ms
        rig.publish_clock(t)
        rig.cycle()
    assert rig.node.controller.mode is Mode.HOLDING
    last_hall = len(rig.commands)
    for _ in range(400):  # the Hall stream stops; simulated time goes on
        t += ms
        rig.publish_clock(t)
        rig.spin(3)
        if rig.node.controller.mode is Mode.IDLE:
            break
    c = rig.node.controller
    assert c.mode is Mode.IDLE
    assert rig.node.counts["stale_aborts"] == 1
    assert c.fault.startswith("stale sensor stream: no usable Hall sample for ")
    age_ms = float(c.fault.split("for ")[1].split(" ms")[0])
    assert 50 <= age_ms <= 60
    rig.spin_until(lambda: list(rig.commands[-1].data) == [0.0] * 14, "the final zero command")
    fade = rig.commands[last_hall:]
    assert len(fade) >= 10  # commands kept coming without Hall samples
    assert max(abs(v) for v in fade[0].data) > 0.1  # the fade starts from the held currents
    n = len(rig.commands)
    for _ in range(20):
        t += ms
        rig.publish_clock(t)
        rig.spin(2)
    assert len(rig.commands) == n  # idle: the fade timer stopped


# --- diagnostics and the executable ----------------------------------------------------------

def test_diagnostics_report_counters_mode_and_driver_state(rig):
    rig.cycle()
    rig.publish_hall([1.0])
    rig.spin_until(lambda: rig.node.counts["rejected.hall_voltages"] == 1, "rejected sample")
    name = f"{rig.ns}/controller: control loop"

    def report():
        for arr in rig.diags:
            for st in arr.status:
                values = {kv.key: kv.value for kv in st.values}
                if st.name == name and values.get("rejected.hall_voltages") == "1":
                    return st, values
        return None

    rig.spin_until(lambda: report() is not None, "a diagnostics report", max_spins=2000)
    st, values = report()
    level = st.level[0] if isinstance(st.level, bytes) else st.level
    assert level == diagnostics.WARN and "1 hall_voltages messages refused" in st.message
    assert values["mode"] == "idle" and values["cycles"] == "1"
    assert values["driver_state"].startswith("not running")
    for key in ("samples_dropped_no_subscriber", "rejected.setpoint", "invalid_estimates",
                "saturated_cycles", "last_limited_axes", "fault", "compute_mean_us",
                "period_mean_ms", "callback_errors"):
        assert key in values, key


def test_console_script_is_registered():
    eps = importlib.metadata.entry_points(group="console_scripts", name="controller")
    assert [ep.value for ep in eps] == ["maglev_control.controller_node:run"]


def test_main_spins_and_shuts_down_cleanly():
    ns = f"/m{uuid.uuid4().hex[:10]}"
    result = {}

    def run():
        # realtime_priority 0: main() here runs in the pytest process, which must not go
        # SCHED_FIFO (its busy test loops would then starve the machine)
        result["rc"] = cn.main(["--ros-args", "-r", f"__ns:={ns}", "-p", "realtime_priority:=0"])

    observer_context = rclpy.Context()
    rclpy.init(context=observer_context)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        observer = Node("observer", context=observer_context)
        reports = []
        observer.create_subscription(
            DiagnosticArray, contract.DIAGNOSTICS,
            lambda m: reports.extend(st.name for st in m.status
                                     if st.name.startswith(f"{ns}/controller")), contract.QOS)
        executor = SingleThreadedExecutor(context=observer_context)
        executor.add_node(observer)
        for _ in range(MAX_SPINS):  # a diagnostics report: the node is built and spinning
            if reports:
                break
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        assert reports, "main() did not bring up a spinning controller"
        rclpy.shutdown()  # the default context main() initialised: spin ends
        thread.join(timeout=30)
        assert not thread.is_alive() and result["rc"] == 0
        executor.shutdown()
        observer.destroy_node()
    finally:
        rclpy.try_shutdown()
        rclpy.try_shutdown(context=observer_context)


def test_the_hall_input_follows_use_sim_time_with_its_qos(rig):
    """docs/interface.md: the loop input reads best effort on the system clock and reliably on
    simulated time. A use_sim_time set at run time makes the subscription again with the other
    profile: the graph then shows exactly one reader of hall_voltages from the controller, of
    the new reliability, and samples still run cycles through it."""
    from rclpy.qos import ReliabilityPolicy
    topic = rig.node.resolve_topic_name(contract.HALL_VOLTAGES)

    def readers():
        return [i.qos_profile.reliability
                for i in rig.tester.get_subscriptions_info_by_topic(topic)
                if i.node_name == cn.NODE_NAME]

    rig.spin_until(lambda: readers() == [ReliabilityPolicy.BEST_EFFORT], "a best-effort reader")
    for simulated, reliability in ((True, ReliabilityPolicy.RELIABLE),
                                   (False, ReliabilityPolicy.BEST_EFFORT)):
        assert rig.node.set_parameters([Parameter("use_sim_time", value=simulated)])[0].successful
        rig.spin_until(lambda: readers() == [reliability], f"one {reliability.name} reader")
    cycles = rig.node.counts["cycles"]
    rig.cycle()
    assert rig.node.counts["cycles"] == cycles + 1


# --- the model-based law ----------------------------------------------------------------------

def test_the_law_switches_while_holding_and_is_refused_mid_sequence_with_the_reason(make_rig):
    rig = levitated_rig(make_rig, Parameter("levitate_duration_s", value=0.05))
    rig.cycle()
    assert rig.call(rig.levitate_client, Trigger.Request()).success
    rig.cycle()
    (res,) = rig.set_parameters(control_law="lqg")
    assert not res.successful and "refused while levitating" in res.reason
    assert rig.node.controller.law == "ipd" and rig.node.get_parameter("control_law").value \
        == "ipd"
    for _ in range(60):
        rig.cycle()
    assert rig.node.controller.mode is Mode.HOLDING
    rig.spin_until(lambda: rig.efforts and len(rig.efforts) >= len(rig.commands),
                   "efforts of the holding cycles")
    before, seen = np.array(rig.efforts[-1].data), len(rig.efforts)
    (res,) = rig.set_parameters(control_law="lqg")
    assert res.successful, res.reason
    assert rig.node.controller.law == "lqg"
    rig.cycle()
    rig.spin_until(lambda: len(rig.efforts) > seen, "efforts of the first lqg cycle")
    # the same sample again: the same efforts, bumplessly
    assert np.max(np.abs(np.array(rig.efforts[-1].data) - before)) < 1e-3
    (res,) = rig.set_parameters(control_law="pid")
    assert not res.successful and "one of 'ipd', 'lqg'" in res.reason


def test_the_laws_parameters_retune_at_run_time_and_the_model_is_fixed(rig):
    (res,) = rig.set_parameters(lqg__z__hold_noise=1e-6)
    assert res.successful, res.reason
    assert rig.node.controller.config.lqg.noise[2].hold_noise == 1e-6
    (res,) = rig.set_parameters(lqg__z__hold_drift=0.0)
    assert not res.successful and "lqg.z.hold_drift = 0.0" in res.reason
    assert rig.node.controller.config.lqg.noise[2].hold_drift > 0
    (res,) = rig.set_parameters(lqg__current_fraction=1.5)
    assert not res.successful and "current_fraction" in res.reason
    (res,) = rig.set_parameters(model__K_iat=0.8)
    assert not res.successful and "start-up" in res.reason
    res = rig.set_atomically(lqg__min_move_s=0.03, setpoint__z=5e-5)
    assert res.successful, res.reason
    assert rig.node.controller.config.lqg.min_move_s == 0.03


def test_the_estimate_is_published_beside_the_pose(make_rig):
    rig = make_rig([Parameter("control_law", value="lqg")])
    estimates = []
    rig.tester.create_subscription(PoseStamped, contract.POSE_ESTIMATE, estimates.append,
                                   contract.QOS)
    rig.cycle()
    rig.spin_until(lambda: estimates and rig.poses, "an estimate and a pose")
    # on the stops the estimate is the measured pose
    np.testing.assert_allclose(pose6(estimates[-1]), pose6(rig.poses[-1]), atol=1e-12)
    assert rig.node.diagnostic_status()[2]["control_law"] == "lqg"
