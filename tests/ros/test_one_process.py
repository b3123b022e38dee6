"""The stack in one process and one executor thread (``maglev up --one-process``,
maglev_ros.container): the same nodes, topics and services as three processes. In lockstep the
pose sequence equals the three processes' step for step with one seed; in real time the body
levitates and the process stops cleanly on SIGINT."""

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped

from maglev_ros import contract
from maglev_tools import process

pytestmark = pytest.mark.timeout(600)


def test_one_process_in_lockstep_repeats_the_three_processes_step_for_step(run_scripted,
                                                                           one_process):
    t3, q3 = run_scripted("three", seed=7, cycles=1500)
    ns = "/one"
    # the plant's first step waits for two readers of its truth: the probe's and a gate the
    # test opens once the driver is active (run_scripted starts the plant after that instead)
    stack, probe = one_process("one", ns, lockstep=True, params={
        "plant": {"noise.seed": 7, "lockstep_wait_subscribers": 2},
        "controller": {"levitate_after_cycles": 50}})
    assert set(stack.processes) == {process.ONE_PROCESS}
    assert probe.client.wait_for_nodes(("plant", "controller", "driver"), 60.0)
    probe.client.activate_driver(timeout_s=60.0)
    probe.node.create_subscription(PoseStamped, f"{ns}/{contract.POSE_TRUTH}", lambda msg: None,
                                   10)
    probe.samples(1500)
    t1, q1 = np.array(probe.stamps[:1500]), np.array(probe.truth[:1500])
    assert one_process.stop() == {process.ONE_PROCESS: 0}
    assert np.all(np.diff(t1) == 1_000_000)
    common = np.intersect1d(t1, t3)
    assert common.size >= 1000
    np.testing.assert_array_equal(q1[np.isin(t1, common)], q3[np.isin(t3, common)])
    assert np.abs(q1[-200:, :3]).max() < 20e-6  # and it did levitate


def test_one_process_in_real_time_levitates(one_process):
    stack, probe = one_process("onert", "/onert", params={"driver": {"command_timeout_s": 0.1}})
    probe.client.activate_driver(timeout_s=60.0)
    probe.samples(200)
    res = probe.client.levitate(timeout_s=30.0)
    assert res.success, res.message
    last = probe.samples(1500)[-300:]
    assert np.abs(last[:, :3]).max() < 20e-6
    assert stack.alive() == {process.ONE_PROCESS: True}
    assert one_process.stop() == {process.ONE_PROCESS: 0}
