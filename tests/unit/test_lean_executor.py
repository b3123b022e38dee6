"""The lean executor really takes its direct path for the stack's nodes (a regression: rclpy's
``Node.waitables`` is a generator, always truthy, and every wake-up fell back to the stock
``spin_once``), and falls back for nodes with other waitables."""

import pytest
import rclpy
from std_msgs.msg import Float64MultiArray

from maglev_description import ros_interface as ri
from maglev_description.lean_executor import LeanExecutor


@pytest.fixture
def node_and_executor():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("lean_test", context=context, start_parameter_services=False)
    executor = LeanExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_timers_and_subscriptions_dispatch_without_the_stock_spin_once(node_and_executor,
                                                                       monkeypatch):
    node, executor = node_and_executor
    fired, got = [], []
    node.create_timer(0.001, lambda: fired.append(1))
    node.create_subscription(Float64MultiArray, "lean_topic", got.append, 10)
    pub = node.create_publisher(Float64MultiArray, "lean_topic", 10)
    assert ri.strip_event_handlers(node) > 0  # as run_node does for the stack's nodes

    def stock(*_args, **_kwargs):
        raise AssertionError("fell back to SingleThreadedExecutor.spin_once")
    monkeypatch.setattr(executor, "spin_once", stock)
    for _ in range(200):
        if fired and got:
            break
        pub.publish(Float64MultiArray(data=[1.0]))
        executor.spin_once_lean(10_000_000)
    assert fired and got and list(got[0].data) == [1.0]


def test_a_node_with_other_waitables_falls_back_to_the_stock_path(node_and_executor,
                                                                   monkeypatch):
    node, executor = node_and_executor
    from rclpy.event_handler import SubscriptionEventCallbacks
    node.create_subscription(Float64MultiArray, "lean_events", lambda _m: None, 10,
                             event_callbacks=SubscriptionEventCallbacks(
                                 incompatible_qos=lambda _e: None))
    calls = []
    monkeypatch.setattr(executor, "spin_once", lambda *a, **k: calls.append(a))
    executor.spin_once_lean(1_000_000)
    assert calls
