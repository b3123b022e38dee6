"""realtime_priority: refused out of range naming the range; 0 changes nothing; a priority moves
every thread of the process (the calling loop thread to it, the others one below) or, refused
by the system, none (all or nothing) with the reason; on simulated time (lockstep) it is not
applied."""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest
from rclpy.parameter import Parameter

from maglev_ros import scheduling
from maglev_sim.plant_node import PlantNode


@pytest.mark.parametrize("value", [-1, 100, 1.5, True, "50", None])
def test_a_priority_out_of_range_or_not_an_integer_is_refused_naming_the_range(value):
    with pytest.raises(ValueError, match=r"realtime_priority = .* is invalid: allowed an "
                                         r"integer in \[0, 99\]"):
        scheduling.check_priority(value)


def test_priority_zero_leaves_the_scheduler_alone(monkeypatch):
    monkeypatch.setattr(os, "sched_setscheduler", _never)
    assert scheduling.apply_priority(0) == (True, "normal scheduler (realtime_priority 0)")


def _never(*_args):
    raise AssertionError("sched_setscheduler called")


def test_a_refusal_part_way_puts_the_threads_moved_so_far_back(monkeypatch):
    calls = []

    def fake(tid, policy, param):
        calls.append((tid, policy, param.sched_priority))
        if len(calls) == 2:
            raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(scheduling, "_threads", lambda: [101, 102, 103])
    monkeypatch.setattr(scheduling.threading, "get_native_id", lambda: 101)  # the loop thread
    monkeypatch.setattr(os, "sched_getscheduler", lambda tid: os.SCHED_OTHER)
    monkeypatch.setattr(os, "sched_getparam", lambda tid: os.sched_param(0))
    monkeypatch.setattr(os, "sched_setscheduler", fake)
    ok, text = scheduling.apply_priority(30)
    assert not ok
    assert "SCHED_FIFO 30 refused (Operation not permitted)" in text and "ulimit -r" in text
    assert calls == [(101, os.SCHED_FIFO, 30), (102, os.SCHED_FIFO, 29),
                     (101, os.SCHED_OTHER, 0)]  # 101 back, 103 never touched


def test_the_other_middleware_threads_go_to_the_priority_given(monkeypatch):
    """``below``: the threads that are neither the loop nor a data receive thread take it (the
    nodes give one below the lowest loop); a value out of range is refused before any change."""
    calls = []
    monkeypatch.setattr(scheduling, "_threads", lambda: [101, 102])
    monkeypatch.setattr(scheduling.threading, "get_native_id", lambda: 101)
    monkeypatch.setattr(scheduling, "_comm", lambda tid: "dds.ev.0")
    monkeypatch.setattr(os, "sched_getscheduler", lambda tid: os.SCHED_OTHER)
    monkeypatch.setattr(os, "sched_getparam", lambda tid: os.sched_param(0))
    monkeypatch.setattr(os, "sched_setscheduler",
                        lambda tid, policy, param: calls.append((tid, param.sched_priority)))
    ok, text = scheduling.apply_priority(52, 49)
    assert ok and calls == [(101, 52), (102, 49)]
    assert text.endswith("49 (1 other middleware threads)")
    calls.clear()
    for below in (100, 53, 0, 49.0):  # above the loop, not a FIFO priority, not an integer
        with pytest.raises(ValueError, match=r"below = .* is invalid: allowed an integer in \[1, 52\]"):
            scheduling.apply_priority(52, below)
    assert calls == []


def test_the_nodes_middleware_sits_below_every_loop_of_the_chain():
    """docs/interface.md: loops at 50 / 51 / 52 (plant / controller / driver); each node's other
    middleware threads at 49, below all three, so that no node's discovery burst preempts a
    loop; a node given a lower priority keeps them one below its own, and never below 1."""
    from maglev_ros import node_main
    assert scheduling.REALTIME_PRIORITIES == {"plant": 50, "controller": 51, "driver": 52}
    assert [node_main.middleware_priority(p) for p in (50, 51, 52, 80)] == [49, 49, 49, 49]
    assert [node_main.middleware_priority(p) for p in (10, 1)] == [9, 1]


CAP_SYS_NICE = 23  # linux/capability.h


def test_receive_threads_of_user_data_are_told_by_the_rtps_port_mapping():
    """RTPS 9.6.1.1: discovery ports PB + DG d + d0 (multicast) and + d2 + PG p (unicast), user
    traffic + d1 and + d3 + PG p, with PB 7400, DG 250, PG 2, d0 0, d1 1, d2 10, d3 11."""
    for domain in (0, 1, 57, 232):
        for participant in (0, 1, 31):
            base = 7400 + 250 * domain
            for port in (base + 1, base + 11 + 2 * participant):
                assert scheduling.receives_data(f"dds.udp.{port}"), port
                assert scheduling.receives_data(f"dds.shm.{port}"), port
            for port in (base, base + 10 + 2 * participant):
                assert not scheduling.receives_data(f"dds.udp.{port}"), port
    for name in ("dds.ev.0", "dds.rx.7411", "python", "dds.udp.", "dds.udp.x11", ""):
        assert not scheduling.receives_data(name), name


def test_fifo_allowed_reads_the_capability_bit_and_the_rlimit(fifo_allowed):
    with_nice = "Name:\tx\nCapEff:\t000001fffeffffff\n"
    without = "Name:\tx\nCapEff:\t000001fffe7fffff\n"  # bit 23 cleared
    assert fifo_allowed(10, with_nice, 0) and not fifo_allowed(10, without, 0)
    assert fifo_allowed(10, without, 10) and not fifo_allowed(10, without, 9)
    assert fifo_allowed(99, without, -1) and fifo_allowed(99, without, 2 ** 64 - 1)
    assert not fifo_allowed(10, with_nice, 99, rt_runtime_us=0)


_CHILD = textwrap.dedent("""
    import os, resource, threading
    from maglev_ros import scheduling

    def rt_runtime_us():  # the real-time budget of this process's cgroup v1 cpu controller
        with open("/proc/self/cgroup") as fh:
            lines = fh.read().splitlines()
        for line in lines:
            _, controllers, path = line.split(":", 2)
            if "cpu" in controllers.split(","):
                for mount in ("cpu", "cpu,cpuacct", "cpuacct,cpu"):
                    try:
                        with open(f"/sys/fs/cgroup/{mount}{path}/cpu.rt_runtime_us") as fh:
                            return int(fh.read())
                    except (OSError, ValueError):
                        pass
        return None

    stop = threading.Event()
    threads = [threading.Thread(target=stop.wait) for _ in range(3)]
    for t in threads:
        t.start()
    # named as Fast DDS names its threads (domain 0, participant 0): the user-data receive
    # thread on 7400 + 11, the discovery receive thread on 7400 + 10, the event thread
    for t, name in zip(threads, ("dds.udp.7411", "dds.udp.7410", "dds.ev.0")):
        with open(f"/proc/self/task/{t.native_id}/comm", "w") as fh:
            fh.write(name)
    tids = [int(t) for t in os.listdir("/proc/self/task")]
    before = sorted({scheduling.describe(t) for t in tids})
    with open("/proc/self/status") as fh:
        cap = next(line for line in fh if line.startswith("CapEff:")).strip()
    rtprio = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    ok, text = scheduling.apply_priority(10)
    policies = sorted({scheduling.describe(t) for t in tids})
    loop = scheduling.describe(threading.get_native_id())
    data = scheduling.describe(threads[0].native_id)
    stop.set()
    print(ok, len(tids), before, policies, loop, data, text, cap, rtprio, rt_runtime_us(), sep="|")
""")


#: How the child is started: as this process is, and (where setpriv can drop it) without
#: CAP_SYS_NICE, so that both the applied and the refused branch run on a privileged host.
LAUNCHERS = [
    pytest.param([], id="as-started"),
    pytest.param(["setpriv", "--inh-caps", "-sys_nice", "--bounding-set", "-sys_nice", "--"],
                 id="without-CAP_SYS_NICE"),
]


@pytest.mark.parametrize("launcher", LAUNCHERS)
def test_a_priority_moves_every_thread_of_the_process_or_none(launcher, fifo_allowed):
    """In a child process with helper threads (the middleware's stand-ins): where the system
    allows SCHED_FIFO 10 (decided from the child's capabilities and rtprio limit, not from
    apply_priority's answer) all of them end on it; elsewhere the system refuses, all stay as
    they were, and the refusal names CAP_SYS_NICE and the rlimit."""
    if launcher and shutil.which(launcher[0]) is None:
        pytest.skip(f"{launcher[0]} not installed")
    run = subprocess.run([*launcher, sys.executable, "-c", _CHILD], capture_output=True,
                         text=True, timeout=60)
    if launcher and run.returncode != 0:
        pytest.skip(f"cannot drop CAP_SYS_NICE here: {run.stderr.strip()}")
    assert run.returncode == 0, run.stderr
    out = run.stdout.strip()
    ok, n, before, policies, loop, data, text, cap, rtprio, budget = out.split("|")
    if launcher:  # the launcher did drop it (else this case would test nothing new)
        assert not int(cap.split()[1], 16) >> CAP_SYS_NICE & 1, out
    assert int(n) == 4
    allowed = fifo_allowed(10, cap, int(rtprio), None if budget == "None" else int(budget))
    if allowed:  # the calling (loop) thread and the data receive thread at 10, the others at 9
        assert (ok, policies, loop, data) == ("True", "['SCHED_FIFO 10', 'SCHED_FIFO 9']",
                                              "SCHED_FIFO 10", "SCHED_FIFO 10"), out
        assert text == ("SCHED_FIFO 10 (the loop thread, 1 data receive thread), "
                        "9 (2 other middleware threads)"), out
    else:
        assert ok == "False" and policies == before, out
        assert "SCHED_FIFO 10 refused" in text and "CAP_SYS_NICE" in text, out
        assert "rtprio" in text and "ulimit -r` >= 10" in text, out


def test_describe_names_this_process_policy():
    """What the kernel says of this process (os.sched_getscheduler / sched_getparam), named."""
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_BATCH: "SCHED_BATCH",
             os.SCHED_IDLE: "SCHED_IDLE", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}
    want = names[policy]
    if policy in (os.SCHED_FIFO, os.SCHED_RR):
        want += f" {os.sched_getparam(0).sched_priority}"
    assert scheduling.describe() == want


def test_the_lockstep_plant_does_not_apply_its_priority(context):
    node = PlantNode(context=context, parameter_overrides=[Parameter("mode", value="lockstep")])
    try:
        assert node.realtime_priority == 0
        assert "simulated time" in node.scheduling and "50 is not applied" in node.scheduling
    finally:
        node.destroy_node()
    node = PlantNode(context=context)
    try:
        assert node.realtime_priority == 50
    finally:
        node.destroy_node()


def test_a_node_refuses_a_priority_out_of_range_at_start_up(context):
    with pytest.raises(Exception, match="realtime_priority out of range. Min: 0, Max: 99"):
        PlantNode(context=context, parameter_overrides=[Parameter("realtime_priority",
                                                                  value=120)])


_BACK = textwrap.dedent("""
    import os, threading
    from maglev_ros import scheduling

    stop = threading.Event()
    threads = [threading.Thread(target=stop.wait) for _ in range(2)]
    for t in threads:
        t.start()
    tids = [int(t) for t in os.listdir("/proc/self/task")]
    ok, _ = scheduling.apply_priority(10)
    fifo = sum(os.sched_getscheduler(t) == os.SCHED_FIFO for t in tids)
    moved = scheduling.normal_scheduler()
    other = sum(os.sched_getscheduler(t) == os.SCHED_OTHER for t in tids)
    stop.set()
    print(ok, len(tids), fifo, moved, other)
""")


def test_a_stop_puts_every_thread_back_on_the_normal_scheduler():
    """A node's stop (node_main.run_nodes) runs on SCHED_OTHER: in a child with helper threads
    put on SCHED_FIFO, normal_scheduler moves each back, as the kernel then reports. Where the
    system refused SCHED_FIFO (the kernel shows none), there is nothing to move."""
    run = subprocess.run([sys.executable, "-c", _BACK], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    ok, n, fifo, moved, other = run.stdout.split()
    assert int(n) == 3 and int(other) == 3, run.stdout
    if int(fifo):  # the kernel put them on FIFO: each is moved back
        assert ok == "True" and int(fifo) == 3 and int(moved) == 3, run.stdout
    else:
        assert ok == "False" and int(moved) == 0, run.stdout
