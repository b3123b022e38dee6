"""maglev_ros.rclpy_adapter, the one module that uses rclpy's internals: it is pinned to the
installed rclpy (this test fails loudly when rclpy changes underneath it), the lean executor
serves every kind of entity the stack's nodes have, and the stock fallback is chosen when asked
for or when the lean path cannot run."""

import pathlib
import re
import time

import pytest
import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from maglev_ros import rclpy_adapter
from maglev_ros.rclpy_adapter import SERVICE_POLL_S, LeanExecutor

REQUIREMENTS = pathlib.Path(__file__).resolve().parents[2] / "requirements.txt"


# --- the pin -------------------------------------------------------------------------------------

def test_the_installed_rclpy_is_the_pinned_one_and_has_every_internal_the_adapter_uses():
    pinned = re.search(r"^ros-jazzy-rclpy(?:\[\w+\])?==(\S+)$", REQUIREMENTS.read_text(), re.M)
    assert pinned and pinned.group(1) == rclpy_adapter.RCLPY_VERSION
    assert rclpy_adapter.installed_version() == rclpy_adapter.RCLPY_VERSION
    assert rclpy_adapter.problems() == []


def test_make_executor_is_lean_by_default_and_stock_when_asked_or_when_the_lean_path_cannot_run(
        monkeypatch):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        monkeypatch.delenv(rclpy_adapter.EXECUTOR_VARIABLE, raising=False)
        ex, kind = rclpy_adapter.make_executor(context)
        assert isinstance(ex, LeanExecutor) and kind == "lean executor"
        monkeypatch.setenv(rclpy_adapter.EXECUTOR_VARIABLE, "stock")
        ex, kind = rclpy_adapter.make_executor(context)
        assert isinstance(ex, rclpy_adapter.StockExecutor) and "MAGLEV_EXECUTOR=stock" in kind
        monkeypatch.delenv(rclpy_adapter.EXECUTOR_VARIABLE)
        monkeypatch.setattr(rclpy_adapter, "installed_version", lambda: "7.2.0")
        ex, kind = rclpy_adapter.make_executor(context)
        assert isinstance(ex, rclpy_adapter.StockExecutor)
        assert "rclpy 7.2.0 is not the pinned 7.1.6" in kind
    finally:
        rclpy.try_shutdown(context=context)


# --- the lean executor ---------------------------------------------------------------------------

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


def _spin(executor, until, n=200, timeout_ns=10_000_000):
    for _ in range(n):
        if until():
            return True
        executor.spin_once_ns(timeout_ns)
    return until()


def test_timers_and_subscriptions_are_dispatched_with_and_without_message_info(
        node_and_executor):
    node, executor = node_and_executor
    fired, got, infos = [], [], []
    node.create_timer(0.001, lambda: fired.append(1))
    node.create_subscription(Float64MultiArray, "lean_topic", got.append, 10)
    node.create_subscription(Float64MultiArray, "lean_topic",
                             lambda msg, info: infos.append(info), 10)
    pub = node.create_publisher(Float64MultiArray, "lean_topic", 10)

    def step():
        pub.publish(Float64MultiArray(data=[1.0]))
        return fired and got and infos
    assert _spin(executor, step)
    assert list(got[0].data) == [1.0] and "received_timestamp" in infos[0]


def test_a_poll_only_subscription_is_left_to_its_node(node_and_executor):
    node, executor = node_and_executor
    served = []
    sub = node.create_subscription(Float64MultiArray, "lean_polled", served.append, 10)
    executor.poll_only(sub)
    pub = node.create_publisher(Float64MultiArray, "lean_polled", 10)
    assert _spin(executor, lambda: pub.get_subscription_count() > 0)
    pub.publish(Float64MultiArray(data=[3.0]))
    taken = []
    assert _spin(executor, lambda: taken.extend(rclpy_adapter.take_all(sub)) or taken)
    assert not served and list(taken[0][0].data) == [3.0]


def test_a_cold_subscription_is_served_at_the_service_poll(node_and_executor):
    """A cold input (maglev_ros.node_main: a node's ``cold`` list) is not in the wait of every
    wake-up, but its messages are dispatched at the next poll of the services, in order."""
    node, executor = node_and_executor
    served = []
    sub = node.create_subscription(Float64MultiArray, "lean_cold", served.append, 10)
    executor.cold(sub)
    pub = node.create_publisher(Float64MultiArray, "lean_cold", 10)
    assert _spin(executor, lambda: pub.get_subscription_count() > 0)
    for v in (1.0, 2.0):
        pub.publish(Float64MultiArray(data=[v]))
    assert _spin(executor, lambda: len(served) == 2, timeout_ns=int(SERVICE_POLL_S * 1e9))
    assert [list(m.data) for m in served] == [[1.0], [2.0]]


def test_qos_event_waitables_are_served_on_the_service_poll(node_and_executor):
    node, executor = node_and_executor
    events = []
    node.create_publisher(Float64MultiArray, "lean_events",
                          QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
                          event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
    node.create_subscription(Float64MultiArray, "lean_events", lambda _m: None,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
                             event_callbacks=SubscriptionEventCallbacks(
                                 incompatible_qos=events.append))
    assert _spin(executor, lambda: events, n=400)


def test_a_service_is_answered_within_the_service_poll_and_a_client_future_completes(
        node_and_executor):
    node, executor = node_and_executor
    node.create_service(Trigger, "lean_service",
                        lambda _req, resp: setattr(resp, "success", True) or resp)
    client_node = rclpy.create_node("lean_client", context=node.context,
                                    start_parameter_services=False)
    try:
        client = client_node.create_client(Trigger, "lean_service")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        done = []
        future.add_done_callback(done.append)
        client_executor = LeanExecutor(context=node.context)
        client_executor.add_node(client_node)
        for _ in range(400):  # the server's waits are cut to the poll period: no hang
            executor.spin_once_ns(-1)
            client_executor.spin_once_ns(int(SERVICE_POLL_S * 1e9))
            if future.done():
                break
        assert future.done() and future.result().success and done == [future]
    finally:
        client_node.destroy_node()


def test_entities_created_or_destroyed_between_wake_ups_are_taken_into_account(
        node_and_executor):
    node, executor = node_and_executor
    pub = node.create_publisher(Float64MultiArray, "lean_changes", 10)
    first, second = [], []
    sub = node.create_subscription(Float64MultiArray, "lean_changes", first.append, 10)
    assert _spin(executor, lambda: pub.publish(Float64MultiArray(data=[1.0])) or first)
    node.destroy_subscription(sub)
    node.create_subscription(Float64MultiArray, "lean_changes", second.append, 10)
    n_first = len(first)
    assert _spin(executor, lambda: pub.publish(Float64MultiArray(data=[2.0])) or second)
    assert len(first) == n_first


def test_an_entity_destroyed_behind_its_nodes_back_does_not_stop_the_spin(node_and_executor):
    node, executor = node_and_executor
    fired = []
    timer = node.create_timer(0.001, lambda: fired.append(1))
    executor.spin_once_ns(10_000_000)  # the snapshot holds the timer
    timer.destroy()  # the handle is gone, the node still lists the timer
    node.create_timer(0.001, lambda: fired.append(2))
    assert _spin(executor, lambda: 2 in fired, n=50)


def test_periodic_callbacks_run_from_the_wait_timeout_and_spin_ends_at_shutdown():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("lean_periodic", context=context, start_parameter_services=False)
    executor = LeanExecutor(context=context)
    executor.add_node(node)
    ticks = []

    def tick():
        ticks.append(time.monotonic())
        if len(ticks) == 20:
            rclpy.try_shutdown(context=context)
    executor.add_periodic(node, tick, 0.002)
    from rclpy.executors import ExternalShutdownException
    with pytest.raises(ExternalShutdownException):
        executor.spin()
    assert len(ticks) == 20
    node.destroy_node()


def test_subscription_wait_returns_when_a_message_is_ready(node_and_executor):
    node, _ = node_and_executor
    sub = node.create_subscription(Float64MultiArray, "lean_wait", lambda _m: None, 10)
    pub = node.create_publisher(Float64MultiArray, "lean_wait", 10)
    waiter = rclpy_adapter.SubscriptionWait(sub, node.context)
    got = []
    for _ in range(100):
        pub.publish(Float64MultiArray(data=[4.0]))
        waiter.wait(0.05)
        got += list(rclpy_adapter.take_all(sub))
        if got:
            break
    assert got and list(got[0][0].data) == [4.0]
    # a subscription with nothing waiting (no publisher at all): None, never an error
    empty = node.create_subscription(Float64MultiArray, "lean_wait_nobody", lambda _m: None, 10)
    assert rclpy_adapter.take(empty) is None
    assert list(rclpy_adapter.take_all(empty)) == []


# --- lifecycle nodes -----------------------------------------------------------------------------

def _lifecycle_node_left_the_graph(release: bool, within) -> bool:
    """Whether a destroyed LifecycleNode (its context shut down, the object still referenced,
    garbage collection off) is gone from another participant's view of the graph: the node and
    its get_state service."""
    import gc
    from rclpy.lifecycle import LifecycleNode

    observer_ctx, doomed_ctx = rclpy.Context(), rclpy.Context()
    rclpy.init(context=observer_ctx)
    rclpy.init(context=doomed_ctx)
    observer = rclpy.create_node("adapter_observer", context=observer_ctx)
    name = f"adapter_doomed_{int(release)}"

    def seen() -> bool:
        nodes = {n for n, _ in observer.get_node_names_and_namespaces()}
        services = {s for s, _ in observer.get_service_names_and_types()}
        return name in nodes or f"/{name}/get_state" in services

    gc.disable()
    try:
        doomed = LifecycleNode(name, context=doomed_ctx)
        assert within(seen, 10.0), "the lifecycle node never appeared in the graph"
        doomed.destroy_node()
        if release:
            rclpy_adapter.release_state_machine(doomed)
        rclpy.try_shutdown(context=doomed_ctx)
        return within(lambda: not seen(), 2.0)
    finally:
        gc.enable()
        observer.destroy_node()
        rclpy.try_shutdown(context=observer_ctx)


def test_a_destroyed_lifecycle_node_leaves_the_graph_once_its_state_machine_is_released(within):
    # rclpy 7.1 keeps the state machine, which holds the node: the reason for the function
    # (this fails when a new rclpy no longer needs it)
    assert not _lifecycle_node_left_the_graph(False, within)
    assert _lifecycle_node_left_the_graph(True, within)
