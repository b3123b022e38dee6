"""Lockstep runs repeat exactly: with one seed, again, with rclpy's stock executor and with the
three nodes in one process, step for step (another seed differs); the whole stack moves to
another namespace. Each run is a stack of its own; /clock is global in a domain, so these never
overlap another lockstep stack (the module-scoped one of test_stack_lockstep.py is gone when
this module runs)."""

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped

from maglev_ros import contract
from maglev_tools import process

pytestmark = pytest.mark.timeout(600)

#: Runs that more than one test compares with, made once per module (name -> stamps, poses).
_RUNS = {}


def seed7(run_scripted):
    """The three-process lockstep run with seed 7 (2000 steps) the others are compared with."""
    if "seed7" not in _RUNS:
        _RUNS["seed7"] = run_scripted("run1", seed=7, cycles=2000)
    return _RUNS["seed7"]


def same_steps(t1, q1, t2, q2):
    """The poses of the steps both runs recorded (the probe may join a few steps late)."""
    common = np.intersect1d(t1, t2)
    assert common.size >= 1000
    return q1[np.isin(t1, common)], q2[np.isin(t2, common)]


def test_two_lockstep_runs_with_one_seed_give_identical_pose_sequences(run_scripted):
    t1, q1 = seed7(run_scripted)
    t2, q2 = run_scripted("run2", seed=7, cycles=2000)
    for t in (t1, t2):
        d = np.diff(t)
        assert np.all(d == 1_000_000), (np.unique(d, return_counts=True), t[:3])
    # the probe may join a few hundred steps late: compare the steps both runs recorded
    common = np.intersect1d(t1, t2)
    assert common.size >= 1000 and common[-1] >= 1_500_000_000
    a = q1[np.isin(t1, common)]
    b = q2[np.isin(t2, common)]
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[-200:, :3]).max() < 20e-6  # and it did levitate
    # the control: another seed draws other noise, so the comparison can tell runs apart
    t3, q3 = run_scripted("run3", seed=8, cycles=500)
    other = np.intersect1d(t1, t3)
    assert other.size >= 300
    assert not np.array_equal(q1[np.isin(t1, other)], q3[np.isin(t3, other)])


def test_the_whole_stack_runs_in_another_namespace(run_scripted):
    t, q = run_scripted("ns", seed=1, namespace="/other")
    assert np.abs(q[-200:, :3]).max() < 20e-6
    assert process.Stack(namespace="/other").args_for("plant")[2:4] == ["-r", "__ns:=/other"]


def test_the_stock_executor_runs_the_same_loop(run_scripted):
    """rclpy's stock SingleThreadedExecutor, the fallback when the installed rclpy is not the one
    the lean executor is pinned to (maglev_ros.rclpy_adapter; MAGLEV_EXECUTOR=stock asks for
    it), runs the same nodes: a lockstep run with one seed gives the same pose sequence with it
    as with the lean executor, step for step."""
    t1, q1 = seed7(run_scripted)
    t2, q2 = run_scripted("stock", seed=7, cycles=1500, env={"MAGLEV_EXECUTOR": "stock"})
    for name in ("plant", "controller", "driver"):
        assert "executor: stock SingleThreadedExecutor (MAGLEV_EXECUTOR=stock)" in (
            run_scripted.log_dir / f"{name}.log").read_text(), name
    a, b = same_steps(t1, q1, t2, q2)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[-200:, :3]).max() < 20e-6  # and it did levitate


def test_one_process_in_lockstep_repeats_the_three_processes_step_for_step(run_scripted,
                                                                           one_process):
    """The three nodes in one process and one executor thread (maglev_ros.container): the
    same pose sequence as three processes with the seed, step for step."""
    t3, q3 = seed7(run_scripted)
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
    a, b = same_steps(t1, q1, t3, q3)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[-200:, :3]).max() < 20e-6  # and it did levitate
