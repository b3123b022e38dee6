"""Test-session setup shared by all maglev tests.

Set at import time, before any test imports rclpy, so that ROS 2 discovery
stays on this host and parallel test sessions never see each other's
topics: each session gets its own ROS_DOMAIN_ID, derived from its pid,
unless the caller already chose one.
"""

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
