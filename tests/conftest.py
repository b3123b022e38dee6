"""Test-session setup shared by all maglev tests.

Set at import time, before any test imports rclpy, so that ROS 2 discovery
stays on this host and parallel test sessions never see each other's
topics: each session gets its own ROS_DOMAIN_ID, derived from its pid,
unless the caller already chose one. With pytest-xdist (``make test`` runs two
workers) worker k of a session with domain d uses (d + k) mod 100 + 1, so the
workers never see each other's nodes either; the integration tests (tests/ros)
all run on one worker, one stack at a time, and the unit and offline tests
beside them, mostly on the other.
"""

import os
import tempfile

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
#: the session's domain (the caller's, or derived from the pid of the process that started
#: the session); pytest-xdist's workers inherit it from their controller
os.environ.setdefault('MAGLEV_TEST_SESSION_DOMAIN',
                      os.environ.get('ROS_DOMAIN_ID', str(1 + os.getpid() % 100)))
_WORKER = os.environ.get('PYTEST_XDIST_WORKER', '')  # 'gw0', 'gw1', ... in an xdist worker
_SESSION_DOMAIN = int(os.environ['MAGLEV_TEST_SESSION_DOMAIN'])
os.environ['ROS_DOMAIN_ID'] = str(
    (_SESSION_DOMAIN + int(_WORKER[2:])) % 100 + 1 if _WORKER.startswith('gw')
    and _WORKER[2:].isdigit() else _SESSION_DOMAIN)
# `maglev up` records its stack in $XDG_RUNTIME_DIR: the session's own, so that a stack of the
# user's (or of another session) is never taken for one of the tests'
os.environ['XDG_RUNTIME_DIR'] = tempfile.mkdtemp(prefix='maglev-tests-')


import pytest  # noqa: E402  (after the environment is set)

#: The topics a running stack publishes once per control cycle (relative to its namespace).
STACK_TOPICS = ("hall_voltages", "coil_currents/command", "coil_currents", "pose", "pose/truth",
                "reference", "axis_efforts")


def _within(condition, timeout_s: float, poll_s: float = 0.05) -> bool:
    """Whether ``condition()`` holds within ``timeout_s`` of wall time (looked at every
    ``poll_s``): for what another participant sees of the graph, which discovery updates."""
    import time

    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(poll_s)
    return True


@pytest.fixture
def within():
    """within(condition, timeout_s, poll_s=0.05) -> bool."""
    return _within


@pytest.fixture
def context():
    """An rclpy Context of the test's own (initialised; shut down after it)."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def cycle_counts():
    """cycle_counts(bag, namespace="/maglev") -> ({topic: count} of the per-cycle stack topics
    over the span in which all of them were recorded, messages decoded, messages in the bag),
    read with rosbags."""
    def count(bag, namespace="/maglev"):
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        names = {f"{namespace}/{t}" for t in STACK_TOPICS}
        stamps, decoded = {n: [] for n in names}, 0
        with Reader(bag) as reader:
            for conn, t, raw in reader.messages():
                store.deserialize_cdr(raw, conn.msgtype)
                decoded += 1
                if conn.topic in names:
                    stamps[conn.topic].append(t)
            total = sum(c.msgcount for c in reader.connections)
        # the span over which every one of them was recorded: the recorder joins each topic
        # when it discovers it, and its last drain cuts each at a slightly different moment
        start = max(s[0] for s in stamps.values())
        end = min(s[-1] for s in stamps.values())
        counts = {n: sum(1 for t in s if start <= t <= end) for n, s in stamps.items()}
        return counts, decoded, total
    return count


CAP_SYS_NICE = 23  # linux/capability.h


def _fifo_allowed(priority: int, status: str, rtprio_soft: int, rt_runtime_us=None) -> bool:
    """Whether the kernel lets a process take SCHED_FIFO ``priority``, decided from the facts
    of the system and not from the product: CAP_SYS_NICE in its effective capability set
    (``status``: its /proc/<pid>/status), or an RLIMIT_RTPRIO soft limit >= priority
    (sched_setscheduler(2)); either is void when its cpu cgroup has no real-time budget
    (cgroup v1 cpu.rt_runtime_us = 0 under CONFIG_RT_GROUP_SCHED refuses even root)."""
    cap_eff = next(int(line.split()[1], 16) for line in status.splitlines()
                   if line.startswith("CapEff:"))
    if rt_runtime_us == 0:
        return False
    unlimited = rtprio_soft < 0 or rtprio_soft >= 2 ** 63  # RLIM_INFINITY
    return bool(cap_eff >> CAP_SYS_NICE & 1) or unlimited or rtprio_soft >= priority


@pytest.fixture
def fifo_allowed():
    """fifo_allowed(priority, status, rtprio_soft, rt_runtime_us=None) -> bool."""
    return _fifo_allowed


@pytest.fixture
def may_use_fifo():
    """may_use_fifo(priority) -> bool: whether a process started as this one (the nodes are)
    may take SCHED_FIFO ``priority``, from this process's capabilities and rtprio limit."""
    import resource

    def check(priority: int) -> bool:
        with open("/proc/self/status") as f:
            status = f.read()
        return _fifo_allowed(priority, status, resource.getrlimit(resource.RLIMIT_RTPRIO)[0])
    return check


def pytest_collection_modifyitems(config, items):
    """The integration tests (real node processes, real time among them) form one
    pytest-xdist group: they run on one worker, one after another, never beside each other. A
    module that names a group of its own keeps it (tests/ros/test_multihost.py: its nodes run
    in network namespaces of their own, with their own TMPDIR, and meet no other test's)."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    ros = config.rootpath / "tests" / "ros"
    for item in items:
        if ros in item.path.parents and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group("ros"))
