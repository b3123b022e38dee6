"""Smoke test: rclpy works in this environment (no ROS sourcing needed).

Deliberately no importorskip: a missing or broken rclpy must fail the run.
"""

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray

MAX_SPIN_ITERATIONS = 200


def test_publish_subscribe_in_process():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = None
    executor = None
    try:
        node = rclpy.create_node('maglev_smoke_test', context=context)
        received = []
        node.create_subscription(
            Float64MultiArray, 'maglev_smoke', received.append, 10)
        pub = node.create_publisher(Float64MultiArray, 'maglev_smoke', 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)

        msg = Float64MultiArray()
        msg.data = [1.0, 2.5, -3.0]
        for _ in range(MAX_SPIN_ITERATIONS):
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.05)
            if received:
                break

        assert received, (
            f'no message received after {MAX_SPIN_ITERATIONS} spin_once calls')
        assert list(received[0].data) == [1.0, 2.5, -3.0]
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)
