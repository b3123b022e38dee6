"""Start-up and idle never trip: `maglev up` -> levitate -> step -> land, five times in a row on
the real-time stack (the driver's default 20 ms watchdog), as a new user runs it.

The driver's watchdog arms at the first command; the controller streams zero commands while the
body rests on its stops, so a gap in that stream during start-up (discovery, a busy core) used
to trip the driver and leave it inactive. A gap while every current is zero is not a fault now.
"""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import rclpy

from maglev_tools import process

MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]
CYCLES = 5


def _levitate(client, timeout_s=30.0):
    """Call levitate; a refusal while the stack is still starting (the controller has not yet
    seen the driver's activation, its 0.25 s poll; the loop not yet at its rate) is retried,
    any other refusal fails the test."""
    deadline = time.monotonic() + timeout_s
    while True:
        r = client.trigger("controller/levitate", timeout_s=10.0)
        if r.success:
            return r
        driver = client.lifecycle_state("driver")
        assert driver == "active", f"the driver went {driver}: {r.message}"
        assert r.message.startswith(("driver is", "no usable Hall sample", "the loop")), \
            r.message
        assert time.monotonic() < deadline, r.message
        client.spin_until(lambda: False, 0.3)


def _z(client, ns, n=200):
    """The mean true z [m] over n truth poses."""
    from geometry_msgs.msg import PoseStamped

    from maglev_ros import contract
    got = []
    sub = client.node.create_subscription(PoseStamped, f"{ns}/{contract.POSE_TRUTH}",
                                          lambda m: got.append(m.pose.position.z), 100)
    try:
        assert client.spin_until(lambda: len(got) >= n, 30.0), f"{len(got)} truth poses"
    finally:
        client.node.destroy_subscription(sub)
    return float(np.mean(got[-n:]))


def _one_cycle(k, tmp_path):
    ns = f"/su{os.getpid()}_{k}"
    logs = tmp_path / f"cycle{k}"
    proc = subprocess.Popen(MAGLEV + ["up", "--namespace", ns, "--log-dir", str(logs)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    client = None
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("driver active"):
                break
        assert lines and lines[-1].startswith("driver active"), "".join(lines)
        client = process.Client("startup_test", namespace=ns, context=ctx)
        assert client.wait_for_nodes(("plant", "controller", "driver"), 60.0)
        client.spin_until(lambda: False, 1.0)  # idle for a second: zeros, possibly gaps
        _levitate(client)
        client.spin_until(lambda: False, 1.0)  # lift-off (0.5 s) and settling
        assert abs(_z(client, ns)) < 20e-6
        ((ok, reason),) = client.set_parameters("controller", {"setpoint.z": 100e-6})
        assert ok, reason
        client.spin_until(lambda: False, 0.5)
        assert abs(_z(client, ns) - 100e-6) < 20e-6
        r = client.trigger("controller/land")
        assert r.success, r.message
        client.spin_until(lambda: False, 1.0)  # landing (0.5 s) and the release fade
        assert _z(client, ns) < -1.0e-3
        assert client.lifecycle_state("driver") == "active"
    except AssertionError as err:  # with what the nodes said
        logs_text = "\n".join(f"--- {f.name}\n{f.read_text()[-3000:]}" for f in
                              sorted(logs.glob("*.log")))
        raise AssertionError(f"cycle {k}: {err}\n{logs_text}") from None
    finally:
        if client is not None:
            client.close()
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, "".join(lines) + out
    assert "watchdog tripped" not in (logs / "driver.log").read_text()


def test_up_levitate_step_land_five_times_without_a_trip(tmp_path):
    for k in range(CYCLES):
        _one_cycle(k, tmp_path)
