"""realtime_priority: refused out of range naming the range; 0 changes nothing; a priority moves
every thread of the process or, refused by the system, none (all or nothing) with the reason;
on simulated time (lockstep) it is not applied."""

import os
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
    monkeypatch.setattr(os, "sched_getscheduler", lambda tid: os.SCHED_OTHER)
    monkeypatch.setattr(os, "sched_getparam", lambda tid: os.sched_param(0))
    monkeypatch.setattr(os, "sched_setscheduler", fake)
    ok, text = scheduling.apply_priority(30)
    assert not ok
    assert "SCHED_FIFO 30 refused (Operation not permitted)" in text and "ulimit -r" in text
    assert calls == [(101, os.SCHED_FIFO, 30), (102, os.SCHED_FIFO, 30),
                     (101, os.SCHED_OTHER, 0)]  # 101 back, 103 never touched


def test_a_priority_moves_every_thread_of_the_process_or_none():
    """In a child process with helper threads (the middleware's stand-ins): either all of
    them end on SCHED_FIFO 10, or the system refused and all are as they were."""
    code = textwrap.dedent("""
        import os, threading
        from maglev_ros import scheduling
        stop = threading.Event()
        threads = [threading.Thread(target=stop.wait) for _ in range(3)]
        for t in threads:
            t.start()
        ok, text = scheduling.apply_priority(10)
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        policies = {scheduling.describe(t) for t in tids}
        stop.set()
        print(ok, len(tids), sorted(policies), text, sep="|")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout.strip()
    ok, n, policies, text = out.split("|")
    assert int(n) == 4
    if ok == "True":
        assert policies == "['SCHED_FIFO 10']" and text == "SCHED_FIFO 10 (4 threads)"
    else:
        assert policies == "['SCHED_OTHER']" and "refused" in text, out


def test_describe_names_this_process_policy():
    assert scheduling.describe() in ("SCHED_OTHER", "SCHED_BATCH", "SCHED_IDLE") or \
        scheduling.describe().startswith(("SCHED_FIFO ", "SCHED_RR "))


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
