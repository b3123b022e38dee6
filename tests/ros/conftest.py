"""Integration fixtures: real node processes over DDS in this session's own ROS_DOMAIN_ID
(tests/conftest.py), localhost only; a client node in a dedicated rclpy Context."""

import os
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from maglev_tools import process
from maglev_ros import cdr, contract, rclpy_adapter

#: The probe's recorders: reliable, keep-last 1000.
OBSERVER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


class Probe:
    """The test's client node: services plus recorders of truth poses and delivered currents.

    The recorders' subscriptions live on a helper node that is not spun: reading ``truth``,
    ``stamps`` or ``delivered`` takes every message that arrived (rclpy's executor serves one
    message per wake-up, ~0.2 ms here, and a probe that shares the two cores with the stack, or
    competes with a CPU hog, fell behind a 1 kHz stream until the reader's queue overflowed).
    Reliable, keep-last 1000 (1 s of the loop): no step of the stack is missed."""

    def __init__(self, namespace="/maglev"):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.client = process.Client("maglev_test", namespace=namespace, context=self.context)
        self.node = self.client.node
        self.ns = namespace
        self._truth, self._stamps, self._delivered = [], [], []
        self._taps = rclpy.create_node("maglev_test_taps", namespace=namespace,
                                       context=self.context, use_global_arguments=False,
                                       start_parameter_services=False, enable_rosout=False)
        self._truth_sub = self._taps.create_subscription(
            PoseStamped, f"{namespace}/{contract.POSE_TRUTH}", lambda msg: None, OBSERVER_QOS)
        self._delivered_sub = None

    def _take(self):
        """Take every truth pose and delivered current that arrived."""
        for msg, _ in rclpy_adapter.take_all(self._truth_sub):
            self._truth.append(cdr.read_pose(msg))
            self._stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        if self._delivered_sub is not None:
            for msg, _ in rclpy_adapter.take_all(self._delivered_sub):
                if msg.layout.dim and msg.layout.dim[0].label == "coil":  # not test junk
                    self._delivered.append(np.array(msg.data))

    @property
    def truth(self):
        """Truth poses (6-vectors) received so far, in order."""
        self._take()
        return self._truth

    @property
    def stamps(self):
        """The truth poses' stamps [ns]."""
        self._take()
        return self._stamps

    @property
    def delivered(self):
        """The driver's delivered currents received while watch_delivered() was on."""
        self._take()
        return self._delivered

    def watch_delivered(self, on: bool = True):
        """Record the driver's delivered currents (a 1 kHz subscription: only while needed)."""
        if on and self._delivered_sub is None:
            self._delivered_sub = self._taps.create_subscription(
                Float64MultiArray, f"{self.ns}/{contract.COIL_CURRENTS}", lambda msg: None,
                OBSERVER_QOS)
        elif not on and self._delivered_sub is not None:
            self._take()
            self._taps.destroy_subscription(self._delivered_sub)
            self._delivered_sub = None

    def rates_hz(self, topics, n_samples=2000):
        """Messages per second [Hz] on each of ``topics`` (Float64MultiArray, relative to the
        namespace), counted over the next ``n_samples`` truth samples by subscriptions on the
        unspun helper node (taken, as the recorders are: a spun callback per message falls
        behind 1 kHz)."""
        subs = {t: self._taps.create_subscription(
            Float64MultiArray, f"{self.ns}/{t}", lambda msg: None, OBSERVER_QOS) for t in topics}
        counts = dict.fromkeys(topics, 0)

        def take():
            for t, sub in subs.items():
                counts[t] += sum(1 for _ in rclpy_adapter.take_all(sub))
        try:
            self.samples(300)  # subscriptions matched
            take()
            before, t0 = dict(counts), time.monotonic()
            start = len(self.truth)
            assert self.client.spin_until(
                lambda: take() or len(self.truth) >= start + n_samples, 120.0), \
                f"only {len(self.truth) - start} of {n_samples} truth samples in 120 s"
            take()
            dt = time.monotonic() - t0
        finally:
            for sub in subs.values():
                self._taps.destroy_subscription(sub)
        return {t: (counts[t] - before[t]) / dt for t in topics}

    def input_reliability(self, timeout_s=30.0):
        """{loop input topic: (its reader node, the reliability its subscription offers)}, as
        another participant's graph sees them (the QoS the node really made), once each reader
        is in it (a participant learns of the others' endpoints asynchronously, possibly after
        their messages already flow) or ``timeout_s``."""
        readers = {contract.HALL_VOLTAGES: "controller", contract.COIL_COMMAND: "driver",
                   contract.COIL_CURRENTS: "plant"}
        out = {}

        def look():
            for topic, node in readers.items():
                infos = [i for i in self.node.get_subscriptions_info_by_topic(
                    f"{self.ns}/{topic}") if i.node_name == node and i.node_namespace == self.ns]
                out[topic] = (node, [i.qos_profile.reliability for i in infos])
            return all(r for _, r in out.values())
        self.client.spin_until(look, timeout_s)
        return out

    def samples(self, n, timeout_s=120.0):
        """Spin until n more truth samples arrived; returns them (n x 6)."""
        start = len(self.truth)
        assert self.client.spin_until(lambda: len(self.truth) >= start + n, timeout_s), \
            f"only {len(self.truth) - start} of {n} truth samples in {timeout_s} s"
        return np.array(self.truth[start:start + n])

    def close(self):
        self._taps.destroy_node()
        self.client.close()
        rclpy.try_shutdown(context=self.context)


def start_stack(tmp_path_factory, name, **kwargs):
    stack = process.Stack(domain_id=int(os.environ["ROS_DOMAIN_ID"]),
                        log_dir=tmp_path_factory.mktemp(name), **kwargs)
    return stack


@pytest.fixture(scope="module")
def lockstep_stack(tmp_path_factory):
    """Lockstep stack: driver and controller first, the driver activated, then the plant."""
    stack = start_stack(tmp_path_factory, "lockstep", lockstep=True)
    stack.start(("controller", "driver"))
    probe = Probe()
    try:
        probe.client.activate_driver(timeout_s=60.0)
        stack.start(("plant",))
        probe.samples(100)
        yield stack, probe
    finally:
        probe.close()
        stack.stop()


@pytest.fixture
def run_scripted(tmp_path_factory):
    """run(name, seed, cycles=1500, namespace=None, env=None): a lockstep run whose controller
    levitates by itself at cycle 50; returns the stamps [ns] and truth poses of its first
    ``cycles`` steps. ``env``: variables set for the nodes; ``run.log_dir``: the last run's
    node logs."""

    def run(name, seed, cycles=1500, namespace=None, env=None):
        namespace = namespace or f"/{name}"  # never two stacks on one namespace in one domain
        # the plant's first step waits for the probe: it records every step of the run
        params = {"plant": {"noise.seed": seed, "lockstep_wait_subscribers": 1},
                  "controller": {"levitate_after_cycles": 50}}
        stack = start_stack(tmp_path_factory, name, lockstep=True, namespace=namespace,
                            params=params)
        run.log_dir = stack.log_dir
        stack.start(("controller", "driver"), env=env)
        probe = Probe(namespace)
        try:
            probe.client.activate_driver(timeout_s=60.0)
            stack.start(("plant",), env=env)
            probe.samples(cycles)
            return np.array(probe.stamps[:cycles]), np.array(probe.truth[:cycles])
        finally:
            probe.close()
            stack.stop()
    return run


@pytest.fixture(scope="module")
def realtime_stack(tmp_path_factory):
    """Real-time stack with the driver activated.

    The driver's watchdog runs with a 100 ms command timeout here instead of the default 20 ms:
    the test process shares the two cores with three 1 kHz nodes, and the scheduling stalls it
    causes (tens of ms when it creates subscriptions) would trip a 20 ms watchdog on a healthy
    loop. The 20 ms default is tested on simulated time in tests/unit/test_driver_node.py."""
    stack = start_stack(tmp_path_factory, "realtime", namespace="/rt",
                        params={"driver": {"command_timeout_s": 0.1}})
    stack.start()
    probe = Probe("/rt")
    try:
        probe.client.activate_driver(timeout_s=60.0)
        probe.samples(200)
        yield stack, probe
    finally:
        probe.close()
        stack.stop()


@pytest.fixture
def one_process(tmp_path_factory):
    """start(name, namespace, lockstep=False, params=None, **stack) -> (stack, probe): the three
    nodes in one process (maglev_ros.container) and a probe (``stack``: more fields of the
    Stack); ``one_process.codes``: the exit codes of the last ``stop()`` (each stack is stopped
    by the fixture, if not by the test)."""
    started = []

    def start(name, namespace, lockstep=False, params=None, **fields):
        stack = start_stack(tmp_path_factory, name, lockstep=lockstep, namespace=namespace,
                            params=params or {}, one_process=True, **fields)
        stack.start()
        probe = Probe(namespace)
        started.append((stack, probe))
        return stack, probe

    def stop():
        while started:
            stack, probe = started.pop()
            probe.close()
            start.codes = stack.stop()
        return start.codes

    start.stop = stop
    yield start
    stop()
