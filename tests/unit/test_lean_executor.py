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


def test_a_service_is_answered_within_the_service_poll_with_nothing_else_to_wake(
        node_and_executor):
    from std_srvs.srv import Trigger

    from maglev_description.lean_executor import SERVICE_POLL_S

    node, executor = node_and_executor
    node.create_service(Trigger, "lean_service",
                        lambda _req, resp: setattr(resp, "success", True) or resp)
    client_node = rclpy.create_node("lean_client", context=node.context,
                                    start_parameter_services=False)
    try:
        client = client_node.create_client(Trigger, "lean_service")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        client_executor = LeanExecutor(context=node.context)
        client_executor.add_node(client_node)
        for _ in range(400):  # the server's waits are cut to the poll period: no hang
            executor.spin_once_lean(-1)
            client_executor.spin_once_lean(int(SERVICE_POLL_S * 1e9))
            if future.done():
                break
        assert future.done() and future.result().success
    finally:
        client_node.destroy_node()


def test_entities_created_or_destroyed_between_wake_ups_are_taken_into_account(
        node_and_executor):
    node, executor = node_and_executor
    pub = node.create_publisher(Float64MultiArray, "lean_changes", 10)
    first, second = [], []
    sub = node.create_subscription(Float64MultiArray, "lean_changes", first.append, 10)
    ri.strip_event_handlers(node)
    for _ in range(100):
        pub.publish(Float64MultiArray(data=[1.0]))
        executor.spin_once_lean(10_000_000)
        if first:
            break
    node.destroy_subscription(sub)
    node.create_subscription(Float64MultiArray, "lean_changes", second.append, 10)
    ri.strip_event_handlers(node)
    n_first = len(first)
    for _ in range(200):
        pub.publish(Float64MultiArray(data=[2.0]))
        executor.spin_once_lean(10_000_000)
        if second:
            break
    assert first and second and len(first) == n_first


def test_an_entity_destroyed_behind_its_nodes_back_does_not_crash_the_spin(node_and_executor):
    node, executor = node_and_executor
    fired = []
    timer = node.create_timer(0.001, lambda: fired.append(1))
    ri.strip_event_handlers(node)
    executor.spin_once_lean(10_000_000)  # the snapshot holds the timer
    timer.destroy()  # the handle is gone, the node still lists the timer
    node.create_timer(0.001, lambda: fired.append(2))
    for _ in range(50):
        executor.spin_once_lean(10_000_000)
        if 2 in fired:
            break
    assert 2 in fired
