"""What the maglev nodes share of ROS: names and QoS, codecs, diagnostics, simulated time,
scheduling, parameters, the node's main, and the one adapter to rclpy's internals."""
