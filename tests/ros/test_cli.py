"""The `maglev` command's node verbs: run starts a node as `ros2 run` would; errors are one line."""

import os
import signal
import subprocess
import sys
import time

import rclpy

MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]


def test_run_starts_a_node_that_joins_the_graph_and_stops_cleanly_on_ctrl_c():
    ns = f"/cli{os.getpid()}"
    proc = subprocess.Popen(MAGLEV + ["run", "maglev_sim", "plant", "--ros-args", "-r",
                                      f"__ns:={ns}", "-p", "mode:=lockstep"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("cli_probe", context=ctx)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if ("plant", ns) in node.get_node_names_and_namespaces():
                break
            time.sleep(0.2)
        assert ("plant", ns) in node.get_node_names_and_namespaces()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert "Traceback" not in out


def test_run_of_an_unknown_executable_is_one_line_and_exit_1():
    r = subprocess.run(MAGLEV + ["run", "maglev_sim", "nope"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1
    assert r.stderr.strip().count("\n") == 0
    assert "no executable 'nope' in package 'maglev_sim' (it has: plant)" in r.stderr


def test_run_of_an_unknown_package_is_refused():
    r = subprocess.run(MAGLEV + ["run", "no_such_pkg", "x"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1 and "package 'no_such_pkg' is not installed" in r.stderr


def test_up_starts_the_stack_activates_the_driver_and_stops_it_on_ctrl_c(tmp_path):
    ns = f"/up{os.getpid()}"
    proc = subprocess.Popen(MAGLEV + ["up", "--lockstep", "--namespace", ns, "--log-dir",
                                      str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("driver active"):
                break
        assert lines and lines[-1].startswith("driver active"), "".join(lines)
        assert f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}" in lines[0]
        # the nodes' output goes to their log files: the plant's first line (it logs its
        # scheduling right after it is built, and the graph may see it built a moment before)
        plant_log = tmp_path / "plant.log"
        for _ in range(600):
            if plant_log.is_file() and plant_log.read_text():
                break
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, "".join(lines) + out
    assert "maglev up: stopped (plant 0, controller 0, driver 0)" in out
    assert (tmp_path / "plant.log").read_text()


def test_topic_echo_receives_a_latched_message_published_before_it_started():
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String
    topic = f"/latched_{os.getpid()}"
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("latcher", context=ctx)
    try:
        pub = node.create_publisher(String, topic, QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pub.publish(String(data="hello from before"))
        r = subprocess.run(MAGLEV + ["topic", "echo", topic, "--once", "--timeout", "30"],
                           capture_output=True, text=True, timeout=90)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert r.returncode == 0, r.stderr
    assert "data: hello from before" in r.stdout
