"""sim_time.ClockCatchUp: on simulated time a sample (or a command) that overtook its /clock
message waits for it, so a node acts at the sample's time whichever message came first.

The nodes are not spun: the catch-up takes the clock messages itself. /clock is remapped to a
topic of this module's own, so no other clock in the test domain reaches these nodes."""

import threading
import time

import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from maglev_ros import sim_time

CLOCK_TOPIC = "/clock_catch_up_test"
T0 = 5_000_000_000
MS = 1_000_000


class Rig:
    def __init__(self, context, sim_time=True):
        self.node = rclpy.create_node(
            "catch_up", context=context, cli_args=["--ros-args", "-r", f"/clock:={CLOCK_TOPIC}"],
            parameter_overrides=[Parameter("use_sim_time", value=sim_time)])
        self.pub_node = rclpy.create_node("clock_source", context=context)
        self.pub = self.pub_node.create_publisher(
            Clock, CLOCK_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        if sim_time:
            for _ in range(400):
                if self.pub.get_subscription_count() >= 1:
                    break
                time.sleep(0.01)
            assert self.pub.get_subscription_count() >= 1, "the node's /clock never matched"

    def publish(self, t_ns):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.pub.publish(msg)

    def set_clock(self, t_ns):
        """The node's clock reads t_ns (published, then taken by a catch-up from t_ns - 1)."""
        catch_up = sim_time.ClockCatchUp(self.node, timeout_s=30.0)
        self.publish(t_ns)
        assert catch_up.now_after(self.node.get_clock().now().nanoseconds) == t_ns

    def close(self):
        self.pub_node.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def rig(context):
    r = Rig(context)
    r.set_clock(T0)
    yield r
    r.close()


def publish_when_waiting(rig, catch_up, t_ns):
    """A thread that publishes /clock = t_ns once ``catch_up`` is waiting for it."""
    def run():
        while catch_up.waits == 0:
            time.sleep(0.001)
        rig.publish(t_ns)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_sample_that_overtook_its_clock_waits_for_it_and_gets_its_time(rig):
    catch_up = sim_time.ClockCatchUp(rig.node, timeout_s=30.0)
    thread = publish_when_waiting(rig, catch_up, T0 + MS)
    assert catch_up.now_after(T0) == T0 + MS  # the clock read T0, the last sample's time
    thread.join(5.0)
    assert (catch_up.waits, catch_up.timeouts) == (1, 0)
    assert rig.node.get_clock().now().nanoseconds == T0 + MS  # the node clock moved too


def test_a_clock_that_already_moved_is_read_without_waiting(rig):
    catch_up = sim_time.ClockCatchUp(rig.node, timeout_s=30.0)
    assert catch_up.now_after(T0 - MS) == T0
    assert catch_up.now_after(None) == T0
    assert (catch_up.waits, catch_up.timeouts) == (0, 0)


def test_a_clock_that_does_not_move_gives_up_after_the_timeout(rig):
    """A paused simulation, or the lockstep plant publishing one sample again."""
    catch_up = sim_time.ClockCatchUp(rig.node, timeout_s=0.05)
    assert catch_up.now_after(T0) == T0
    assert (catch_up.waits, catch_up.timeouts) == (1, 1)


def test_a_republished_clock_of_the_same_time_does_not_end_the_wait(rig):
    catch_up = sim_time.ClockCatchUp(rig.node, timeout_s=30.0)

    def run():
        while catch_up.waits == 0:
            time.sleep(0.001)
        rig.publish(T0)  # the same time again: still waiting
        rig.publish(T0 + 2 * MS)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    assert catch_up.now_after(T0) == T0 + 2 * MS
    thread.join(5.0)
    assert (catch_up.waits, catch_up.timeouts) == (1, 0)


def test_on_the_system_clock_it_reads_nothing_and_it_follows_use_sim_time(context):
    r = Rig(context, sim_time=False)
    try:
        catch_up = sim_time.ClockCatchUp(r.node, timeout_s=30.0)
        assert catch_up.now_after(None) is None  # the caller reads the clock off the loop's path
        assert (catch_up.waits, catch_up.timeouts) == (0, 0)
        assert r.node.set_parameters([Parameter("use_sim_time", value=True)])[0].successful
        assert catch_up.simulated
        for _ in range(400):
            if r.pub.get_subscription_count() >= 1:
                break
            time.sleep(0.01)
        thread = publish_when_waiting(r, catch_up, T0)
        assert catch_up.now_after(0) == T0  # simulated time starts at 0 until a clock came
        thread.join(5.0)
        assert (catch_up.waits, catch_up.timeouts) == (1, 0)
    finally:
        r.close()


def test_now_ns_is_the_node_clock_on_either_time(context):
    """On the system clock, the wall clock (between two readings of the node's ROS clock, which
    reads it then); on simulated time, the last /clock."""
    r = Rig(context, sim_time=False)
    try:
        catch_up = sim_time.ClockCatchUp(r.node, timeout_s=30.0)
        before = r.node.get_clock().now().nanoseconds
        now = catch_up.now_ns()
        after = r.node.get_clock().now().nanoseconds
        assert before <= now <= after
        assert r.node.set_parameters([Parameter("use_sim_time", value=True)])[0].successful
        for _ in range(400):
            if r.pub.get_subscription_count() >= 1:
                break
            time.sleep(0.01)
        thread = publish_when_waiting(r, catch_up, T0)
        assert catch_up.now_after(0) == T0
        thread.join(5.0)
        assert catch_up.now_ns() == T0
    finally:
        r.close()
