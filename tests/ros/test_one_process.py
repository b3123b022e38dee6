"""The stack in one process and one executor thread (``maglev up --one-process``,
maglev_ros.container) in real time: the body levitates and the process stops cleanly on
SIGINT. (In lockstep its pose sequence equals three processes' step for step:
test_stack_repeatable.py.)"""

import numpy as np
import pytest

from maglev_tools import process

pytestmark = pytest.mark.timeout(600)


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


def test_the_container_activates_the_driver_itself_when_asked(one_process):
    """``--activate`` (the launch file's one_process): the driver is configured and activated
    in the process, by no client; the stack levitates."""
    stack, probe = one_process("oneact", "/oneact", activate_in_process=True,
                               params={"driver": {"command_timeout_s": 0.1}})
    assert probe.client.wait_for_nodes(["plant", "controller", "driver"], timeout_s=60.0)
    assert probe.client.lifecycle_state("driver", timeout_s=30.0) == "active"
    probe.samples(200)
    res = probe.client.levitate(timeout_s=30.0)
    assert res.success, res.message
    assert one_process.stop() == {process.ONE_PROCESS: 0}
