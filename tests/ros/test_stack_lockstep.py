"""The three nodes over DDS in lockstep (deterministic): lifecycle, levitation, set-point steps
through the parameter services, refusals, bad input. Sample counts stand for time: one truth
sample is one 1 ms step of the plant."""

import math
import os
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from maglev_ros import cdr, contract
from maglev_ros import scheduling

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def levitated(lockstep_stack):
    stack, probe = lockstep_stack
    r = probe.client.trigger("controller/levitate", timeout_s=30.0)
    assert r.success, r.message
    probe.samples(1500)
    return stack, probe


def test_driver_is_active_after_lifecycle_configure_and_activate(lockstep_stack):
    _, probe = lockstep_stack
    assert probe.client.lifecycle_state("driver") == "active"


def test_lockstep_nodes_stay_on_the_normal_scheduler(lockstep_stack):
    """Simulated time has no deadlines and the loop runs flat out: realtime_priority is not
    applied (it would only take the cores from every other process)."""
    stack, _ = lockstep_stack
    for name, proc in stack.processes.items():
        tasks = os.listdir(f"/proc/{proc.pid}/task")
        assert {scheduling.describe(int(t)) for t in tasks} == {"SCHED_OTHER"}, name


def test_the_loop_inputs_are_read_reliably_on_simulated_time(lockstep_stack):
    """In lockstep the plant steps once per answer: each loop input is one reliable reader (a
    lost message would hold the loop until the plant's sample came again)."""
    _, probe = lockstep_stack
    for topic, (node, reliability) in probe.input_reliability().items():
        assert reliability == [ReliabilityPolicy.RELIABLE], (topic, node, reliability)


def test_levitate_brings_the_true_pose_within_20_um_of_nominal(levitated):
    _, probe = levitated
    last = probe.samples(300)
    assert np.abs(last[:, :3]).max() < 20e-6
    assert np.abs(last[:, 3:]).max() < 200e-6


def reached(probe, axis, target, tol, n=1000):
    """Samples until the axis is within tol of target and stays there (None: never)."""
    y = probe.samples(n)[:, axis]
    inside = np.abs(y - target) <= tol
    for k in range(len(y)):
        if inside[k:].all():
            return k
    return None


def test_setpoint_z_step_through_set_parameters_is_reached_within_5_um_in_300_ms(levitated):
    """The paper's loops settle in about 100 ms (Fig. 15): within 5 um of a 100 um step (5 %)
    and staying there from a sample within 300 of the change on, there and back."""
    _, probe = levitated
    assert probe.client.set_parameters("controller", {"setpoint.z": 1e-4}) == [(True, "")]
    k = reached(probe, 2, 1e-4, 5e-6)
    assert k is not None and k <= 300, k
    assert probe.client.set_parameters("controller", {"setpoint.z": 0.0}) == [(True, "")]
    k = reached(probe, 2, 0.0, 5e-6)
    assert k is not None and k <= 300, k


def test_two_axes_step_together_with_set_parameters_atomically(levitated):
    _, probe = levitated
    res = probe.client.set_parameters("controller", {"setpoint.x": 5e-5, "setpoint.yaw": 5e-4},
                                      atomic=True)
    assert res == [(True, "")]
    y = probe.samples(1000)
    assert np.abs(y[-200:, 0] - 5e-5).max() < 5e-6
    assert np.abs(y[-200:, 5] - 5e-4).max() < 50e-6
    got = probe.client.get_parameters("controller", ["setpoint.x", "setpoint.yaw"])
    assert got == {"setpoint.x": 5e-5, "setpoint.yaw": 5e-4}
    # all or nothing: one member out of range refuses the set, naming it, and x stays
    ((ok, reason),) = probe.client.set_parameters(
        "controller", {"setpoint.x": 1e-5, "setpoint.yaw": 1.0}, atomic=True)
    assert not ok and "setpoint.yaw" in reason, reason
    assert probe.client.get_parameters("controller", ["setpoint.x", "setpoint.yaw"]) == got
    assert np.abs(probe.samples(200)[:, 0] - 5e-5).max() < 5e-6
    probe.client.set_parameters("controller", {"setpoint.x": 0.0, "setpoint.yaw": 0.0},
                                atomic=True)
    probe.samples(800)


def test_out_of_range_setpoint_is_refused_with_a_reason_and_the_pose_is_unaffected(levitated):
    _, probe = levitated
    before = probe.samples(50)
    ((ok, reason),) = probe.client.set_parameters("controller", {"setpoint.z": 0.01})
    assert not ok and "0.001" in reason and "setpoint.z" in reason
    after = probe.samples(300)
    assert np.abs(after[:, 2] - before[:, 2].mean()).max() < 5e-6
    assert probe.client.get_parameters("controller", ["setpoint.z"]) == {"setpoint.z": 0.0}


def test_bad_messages_on_every_input_neither_crash_nor_exceed_limits(levitated):
    stack, probe = levitated
    node, ns = probe.node, probe.ns
    pubs = [node.create_publisher(Float64MultiArray, f"{ns}/{t}", contract.QOS)
            for t in (contract.HALL_VOLTAGES, contract.COIL_COMMAND, contract.COIL_CURRENTS)]
    sp = node.create_publisher(PoseStamped, f"{ns}/{contract.SETPOINT}", contract.QOS)
    # right lengths with bad content, and wrong lengths; labelled "junk" so that the probe's
    # record of the driver's output ("coil") leaves them out (the nodes check content, not labels)
    bad = [cdr.array_msg(v, "junk") for v in ([math.nan] * 6, [math.inf] * 14, [1.0, 2.0],
                                             [1e6] * 14, [-1e6] * 6, [math.nan] * 14)]
    bad.append(Float64MultiArray())
    stamp = node.get_clock().now().to_msg()
    bad_poses = [cdr.pose_msg([0.0, 0.0, 0.02, 0.0, 0.0, 0.0], stamp),
                 cdr.pose_msg([math.nan] * 6, stamp)]
    probe.watch_delivered()
    probe.samples(200)
    probe.delivered.clear()
    start, k = len(probe.truth), 0
    # at least 2000 cycles and 150 bursts (a loaded machine runs fewer bursts per cycle)
    while len(probe.truth) < start + 2000 or k <= 150:
        for pub in pubs:
            pub.publish(bad[k % len(bad)])
        sp.publish(bad_poses[k % 2])
        k += 1
        # ~100 bursts a second (400 bad messages a second; faster starves the two cores: a
        # load test, not an input test). The loop condition drains the probe's queues (a
        # queue that overflows loses messages) and spin_once serves the client node.
        t_end = time.monotonic() + 0.01
        while time.monotonic() < t_end:
            probe.client.executor.spin_once(timeout_sec=0.001)
    assert k > 150  # hundreds of bad messages on every input
    assert all(stack.alive().values()), stack.alive()
    delivered = np.array(probe.delivered)
    assert len(delivered) > 1000 and np.all(np.isfinite(delivered))
    assert np.abs(delivered).max() <= 2.0
    probe.watch_delivered(False)
    last = probe.samples(300)
    assert np.abs(last[:, :3]).max() < 20e-6  # still levitated


def maglev(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "maglev_tools.cli", *args],
                          capture_output=True, text=True, timeout=120)


def test_maglev_step_and_param_verbs_drive_the_running_controller(levitated):
    _, probe = levitated
    r = maglev("step", "z", "50um", "--namespace", "/maglev")
    assert r.returncode == 0, r.stderr
    assert "setpoint.z = 5e-05" in r.stdout
    assert reached(probe, 2, 5e-5, 5e-6) is not None
    r = maglev("param", "get", "controller", "setpoint.z", "--namespace", "/maglev")
    assert r.returncode == 0 and float(r.stdout) == pytest.approx(5e-5)
    r = maglev("step", "z", "5mm", "--namespace", "/maglev")
    assert r.returncode == 1 and "refused by /maglev/controller" in r.stderr
    assert "0.001" in r.stderr and r.stderr.strip().count("\n") == 0
    r = maglev("step", "z", "5deg", "--namespace", "/maglev")
    assert r.returncode == 1 and "not a unit of length" in r.stderr
    r = maglev("param", "set", "controller", "setpoint.z", "0.0", "--namespace", "/maglev")
    assert r.returncode == 0, r.stderr
    assert reached(probe, 2, 0.0, 5e-6) is not None


def test_topic_verbs_list_echo_with_element_names_and_measure_the_rate(levitated):
    r = maglev("topic", "list", "-t")
    assert r.returncode == 0, r.stderr
    for line in ("/maglev/hall_voltages [std_msgs/msg/Float64MultiArray]",
                 "/maglev/pose/truth [geometry_msgs/msg/PoseStamped]",
                 "/maglev/coil_currents/command [std_msgs/msg/Float64MultiArray]"):
        assert line in r.stdout.splitlines()
    r = maglev("topic", "echo", "hall_voltages", "--once", "--namespace", "/maglev")
    assert r.returncode == 0, r.stderr
    assert "label: hall" in r.stdout and "  z1: " in r.stdout and "  y2: " in r.stdout
    r = maglev("topic", "echo", "/maglev/coil_currents", "--once")
    assert r.returncode == 0 and "  A': " in r.stdout and "  J: " in r.stdout, r.stderr
    r = maglev("topic", "hz", "/maglev/hall_voltages", "--duration", "3")
    assert r.returncode == 0 and "average rate:" in r.stdout, r.stderr
    # (a short discovery wait: the default waits 10 s for a topic that may still appear)
    r = maglev("topic", "echo", "/maglev/nope", "--once", "--timeout", "2")
    assert r.returncode == 1 and "unknown topic /maglev/nope" in r.stderr
    assert r.stderr.strip().count("\n") == 0


def test_service_verbs_list_call_and_print_a_refusal_as_one_line(levitated):
    r = maglev("service", "list", "-t")
    assert r.returncode == 0, r.stderr
    assert "/maglev/controller/levitate [std_srvs/srv/Trigger]" in r.stdout.splitlines()
    r = maglev("service", "call", "/maglev/driver/get_state", "lifecycle_msgs/srv/GetState")
    assert r.returncode == 0 and "label: active" in r.stdout, r.stderr
    r = maglev("service", "call", "/maglev/controller/set_parameters",
               "rcl_interfaces/srv/SetParameters",
               "{parameters: [{name: setpoint.z, value: {type: 3, double_value: 0.01}}]}")
    assert r.returncode == 1 and "refused by /maglev/controller/set_parameters" in r.stderr
    assert "0.001" in r.stderr and r.stderr.strip().count("\n") == 0
    r = maglev("service", "call", "/maglev/controller/levitate", "std_srvs/srv/Nope", "{}")
    assert r.returncode == 1 and "unknown service type 'std_srvs/srv/Nope'" in r.stderr
    r = maglev("service", "call", "/maglev/controller/levitate", "std_srvs/srv/Trigger", "{x: [")
    assert r.returncode == 1 and "bad YAML" in r.stderr


def test_bag_verbs_record_the_running_stack_and_info_and_plot_read_it(levitated, tmp_path):
    out = tmp_path / "cli_bag"
    r = maglev("bag", "record", "-o", str(out), "--duration", "4", "--namespace", "/maglev",
               "hall_voltages", "pose", "pose/truth", "reference")
    assert r.returncode == 0, r.stderr
    assert f"-> {out}" in r.stdout and "msg/s" in r.stdout  # the progress lines
    r = maglev("bag", "info", str(out))
    assert r.returncode == 0, r.stderr
    assert "Storage id:        mcap" in r.stdout
    counts = {line.split("Topic:")[1].split("|")[0].strip(): int(line.split("Count:")[1].split(
        "|")[0]) for line in r.stdout.splitlines() if "Topic:" in line}
    assert set(counts) == {"/maglev/hall_voltages", "/maglev/pose", "/maglev/pose/truth",
                           "/maglev/reference"}
    assert min(counts.values()) > 0
    r = maglev("plot", str(out), "-o", str(tmp_path / "p.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_bag_verbs_refuse_bad_arguments_with_one_line():
    for args, why in ((("bag", "record"), "needs TOPIC... or -a"),
                      (("bag", "info", "/no/such/bag"), "no such bag"),
                      (("plot", "/no/such/bag"), "no such bag")):
        r = maglev(*args)
        assert r.returncode == 1 and why in r.stderr, (args, r.stderr)
        assert r.stderr.strip().count("\n") == 0


def test_param_list_names_the_parameters_of_one_node_or_of_the_whole_stack(levitated):
    r = maglev("param", "list", "controller", "--namespace", "/maglev")
    assert r.returncode == 0, r.stderr
    names = r.stdout.split()
    assert "setpoint.z" in names and "gains.yaw.kp" in names and names == sorted(names)
    r = maglev("param", "list", "--namespace", "/maglev")
    assert r.returncode == 0, r.stderr
    for heading in ("/maglev/plant:", "/maglev/controller:", "/maglev/driver:"):
        assert heading in r.stdout.splitlines()
    assert "  command_timeout_s" in r.stdout.splitlines()
    r = maglev("param", "get", "controller")
    assert r.returncode == 1 and "param get needs NODE NAME" in r.stderr


def test_bag_record_all_stopped_by_ctrl_c_leaves_a_closed_bag_rosbags_reads(levitated, tmp_path,
                                                                            cycle_counts):
    import signal
    import subprocess
    import sys
    out = tmp_path / "ctrl_c"
    proc = subprocess.Popen([sys.executable, "-m", "maglev_tools.cli", "bag", "record", "-a",
                             "-o", str(out), "--namespace", "/maglev"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:  # the progress lines: wait for a few seconds of recording
            if line.split()[:1] and line.split()[0].replace(".", "").isdigit() \
                    and float(line.split()[0]) >= 4.0:
                break
    finally:
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr
    from maglev_tools import bag
    assert bag.info(out)["complete"]  # the MCAP summary and footer were written
    counts, decoded, total = cycle_counts(out)
    assert decoded == total and min(counts.values()) > 100
