"""The stack in real time over DDS: measured rates (reported, not asserted) and the driver's
watchdog when the controller process dies. Dynamics are checked in lockstep
(test_stack_lockstep.py): on the two-core machine the real-time loop runs at the rate it can
close (the plant waits for the loop's answer), which the rate test reports."""

import os
import signal
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import ReliabilityPolicy

from maglev_ros import contract
from maglev_ros import scheduling

pytestmark = pytest.mark.timeout(600)


def test_realtime_rates_on_the_hall_and_command_topics_are_reported(realtime_stack, capsys):
    _, probe = realtime_stack
    rates = probe.rates_hz((contract.HALL_VOLTAGES, contract.COIL_COMMAND))
    with capsys.disabled():
        print("\n[measured] real-time rates: " + ", ".join(
            f"{t} {r:.0f} Hz" for t, r in rates.items()) + " (nominal 1000 Hz)")
    assert all(r > 0 for r in rates.values())


def test_the_loop_inputs_are_read_best_effort_on_wall_time(realtime_stack):
    """On wall time the three loop inputs are best-effort readers (no acknowledgement of each
    cycle's messages), one each, and each takes what the reliable publisher
    before it sends: in the nodes' own diagnostics the controller's cycles (its Hall samples)
    and the driver's commands received grow, and the plant's answered samples of the last
    second (a count per report) are at least half the rate: the loop closes through them."""
    _, probe = realtime_stack
    for topic, (node, reliability) in probe.input_reliability().items():
        assert reliability == [ReliabilityPolicy.BEST_EFFORT], (topic, node, reliability)
    counters = {f"{probe.ns}/controller: control loop": "cycles",
                f"{probe.ns}/driver": "commands_received",
                f"{probe.ns}/plant: plant": "answered_samples"}
    seen = {}  # status name -> the counter's values, in order

    def on_diag(msg):
        for st in msg.status:
            if st.name in counters:
                values = {kv.key: kv.value for kv in st.values}
                seen.setdefault(st.name, []).append(int(values[counters[st.name]]))
    sub = probe.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diag, 50)
    try:
        grown = lambda: all(  # noqa: E731
            len(v) >= 2 and (v[-1] >= 500 if name.endswith("plant") else v[-1] > v[0] > 0)
            for name, v in seen.items()) and len(seen) == len(counters)
        assert probe.client.spin_until(grown, 30.0), seen
    finally:
        probe.node.destroy_subscription(sub)


def thread_policies(pid: int) -> set:
    return {scheduling.describe(int(t)) for t in os.listdir(f"/proc/{pid}/task")}


def thread_names(pid: int, prefix: str) -> dict:
    """{thread name: policy} of the threads of ``pid`` whose name starts with ``prefix``."""
    out = {}
    for t in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{t}/comm") as fh:
            name = fh.read().strip()
        if name.startswith(prefix):
            out[name] = scheduling.describe(int(t))
    return out


#: docs/interface.md: the nodes' default realtime_priority, by their stage in the loop's chain
DEFAULT_PRIORITIES = {"plant": 50, "controller": 51, "driver": 52}


def test_every_thread_of_the_realtime_nodes_runs_at_their_realtime_priority(realtime_stack,
                                                                             may_use_fifo):
    """realtime_priority (defaults 50 / 51 / 52 for plant / controller / driver, one step per
    stage of the chain): SCHED_FIFO for every thread of the three processes, the loop thread
    (the main one) and Fast DDS's user-data receive thread at the node's priority
    (``dds.udp.<port>``, the port odd by the RTPS port mapping: 7400 + 250 domain + 11 + 2
    participant), the rest of the middleware at 49, below every loop (discovery's receive
    thread on the even port among them); where the system refuses it (decided from this process's capability and
    rtprio limit) the nodes run on the normal scheduler (and say so in their log and
    diagnostics)."""
    stack, _ = realtime_stack
    assert set(stack.processes) == set(DEFAULT_PRIORITIES)
    for name, proc in stack.processes.items():
        if may_use_fifo(DEFAULT_PRIORITIES[name]):
            # the other middleware threads below every loop of the chain
            top, below = f"SCHED_FIFO {DEFAULT_PRIORITIES[name]}", "SCHED_FIFO 49"
            assert thread_policies(proc.pid) == {top, below}, name
            assert scheduling.describe(proc.pid) == top, name  # the loop thread
            udp = thread_names(proc.pid, "dds.udp.")
            odd = {p for n, p in udp.items() if int(n.rsplit(".", 1)[1]) % 2 == 1}
            even = {p for n, p in udp.items() if int(n.rsplit(".", 1)[1]) % 2 == 0}
            assert odd == {top} and even == {below}, (name, udp)
        else:
            assert thread_policies(proc.pid) == {"SCHED_OTHER"}, name


def _activate_and_levitate(probe) -> None:
    # a fresh activation clears any trip (a tripped driver has deactivated itself); then lift
    # off and hover
    if probe.client.lifecycle_state("driver") == "active":
        assert probe.client.lifecycle("driver", "deactivate")
    assert probe.client.lifecycle("driver", "activate")
    for _ in range(20):
        probe.samples(100)
        r = probe.client.trigger("controller/levitate", timeout_s=30.0)
        if r.success:
            break
    assert r.success, r.message


def test_participants_joining_mid_flight_do_not_trip_the_watchdog(realtime_stack):
    """With Fast DDS's shared-memory transport a new participant blocks the stack's publishers
    for ~333 ms (eProsima/Fast-DDS#6535), more than the 100 ms watchdog: a `ros2` or `maglev`
    command started while levitating released the coils. The stack's processes run on maglev's
    loopback-UDP profile (graph.localhost_transport); four participants join and leave here,
    over more than two 3 s discovery announcement periods."""
    stack, probe = realtime_stack
    _activate_and_levitate(probe)
    probe.samples(700)  # lifted off and settled
    for k in range(4):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node(f"joiner_{k}", context=context)
        try:
            probe.samples(1500)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=context)
    assert probe.client.lifecycle_state("driver") == "active"
    assert stack.alive() == {"plant": True, "controller": True, "driver": True}


def test_killing_the_controller_ramps_the_delivered_currents_to_zero(realtime_stack, capsys):
    stack, probe = realtime_stack
    _activate_and_levitate(probe)
    probe.watch_delivered()
    probe.samples(300)
    assert np.abs(probe.delivered[-1]).max() > 0.5  # the levitating coils carry the body
    probe.delivered.clear()
    t_kill = time.monotonic()
    stack.kill("controller", signal.SIGKILL)
    assert probe.client.spin_until(
        lambda: any(np.all(d == 0.0) for d in probe.delivered[-5:]), timeout_s=30.0)
    t_zero = time.monotonic()
    n = next(i for i, d in enumerate(probe.delivered) if np.all(d == 0.0))
    with capsys.disabled():
        print(f"\n[measured] controller killed: delivered currents at zero after {n} driver "
              f"messages, {1e3 * (t_zero - t_kill):.0f} ms wall")
    # the fixture's 100 ms command timeout + the 100 ms ramp at the 1 kHz rate, 25 % margin
    assert n <= 1.25 * (0.1 + 0.1) * 1000
    assert stack.alive()["driver"] and stack.alive()["plant"]
    # the tripped driver has deactivated itself: its lifecycle state says the coils are off
    assert probe.client.spin_until(
        lambda: probe.client.lifecycle_state("driver") == "inactive", timeout_s=30.0)
