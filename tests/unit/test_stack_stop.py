"""Tests of maglev_tools.process.Stack.stop: the order in which a stack's nodes are stopped.

The driver is stopped first and alone, and the other nodes only once it has exited: its outputs
end with it, and its commands cannot stop while it still runs (signalled together, a driver
slower to leave than its command timeout tripped on the silence of a normal stop). Stand-in
processes record on CLOCK_MONOTONIC (one clock for every process) when SIGINT reached them and
when they left; no ROS is needed for the order.
"""

import subprocess
import sys
import time

import pytest

from maglev_tools import process

CHILD = r"""
import pathlib, signal, sys, time
out, linger, ignore = pathlib.Path(sys.argv[1]), float(sys.argv[2]), sys.argv[3] == "ignore"
def on_int(signum, frame):
    out.with_suffix(".int").write_text(repr(time.monotonic()))
    if ignore:
        return
    time.sleep(linger)  # winding down
    out.with_suffix(".exit").write_text(repr(time.monotonic()))
    sys.exit(0)
signal.signal(signal.SIGINT, on_int)
out.with_suffix(".ready").write_text("")
while True:
    time.sleep(0.01)
"""


@pytest.fixture
def stand_in(tmp_path):
    """``stand_in(name, linger_s, ignore=False)``: a stand-in node process; any still running
    when the test ends (a failed test) is killed, so that none outlives it."""
    started = []

    def start(name: str, linger_s: float, ignore: bool = False):
        p = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path / name), str(linger_s),
                              "ignore" if ignore else "obey"])
        started.append(p)
        return p
    yield start
    for p in started:
        if p.poll() is None:
            p.kill()
            p.wait()


def wait_ready(tmp_path, names):
    deadline = time.monotonic() + 30.0
    while not all((tmp_path / f"{n}.ready").exists() for n in names):
        assert time.monotonic() < deadline, "the stand-in processes did not start"
        time.sleep(0.01)


def read(tmp_path, name, what):
    return float((tmp_path / f"{name}.{what}").read_text())


def test_the_driver_is_stopped_first_and_the_others_only_after_it_left(tmp_path, stand_in):
    stack = process.Stack(domain_id=1)
    # the driver takes 0.3 s to leave: signalled together, the others would be gone by then
    stack.processes = {"plant": stand_in("plant", 0.0),
                       "controller": stand_in("controller", 0.0),
                       "driver": stand_in("driver", 0.3)}
    wait_ready(tmp_path, stack.processes)
    codes = stack.stop(timeout_s=10.0)
    assert codes == {"plant": 0, "controller": 0, "driver": 0}
    driver_left = read(tmp_path, "driver", "exit")
    for name in ("plant", "controller"):
        assert read(tmp_path, name, "int") > driver_left, (
            f"{name} got SIGINT before the driver had left")
        assert read(tmp_path, name, "int") > read(tmp_path, "driver", "int")


def test_a_driver_that_does_not_leave_holds_the_others_only_for_a_while(tmp_path, monkeypatch,
                                                                          stand_in):
    """A driver that ignores SIGINT: the others are stopped after DRIVER_FIRST_S anyway, and the
    driver is killed at the stop's timeout. The wait is seen where it is made: the stop's calls
    on the processes are recorded in order (no clock is judged); the stand-ins show the order
    they got the signals in."""
    monkeypatch.setattr(process, "DRIVER_FIRST_S", 0.3)
    stack = process.Stack(domain_id=1)
    stack.processes = {"plant": stand_in("plant", 0.0),
                       "driver": stand_in("driver", 0.0, ignore=True)}
    wait_ready(tmp_path, stack.processes)
    calls = []
    for name, p in stack.processes.items():
        def send(sig, _send=p.send_signal, _name=name):
            calls.append(("signal", _name))
            _send(sig)

        def wait(timeout=None, _wait=p.wait, _name=name):
            calls.append(("wait", _name, timeout))
            return _wait(timeout=timeout)
        monkeypatch.setattr(p, "send_signal", send)
        monkeypatch.setattr(p, "wait", wait)
    codes = stack.stop(timeout_s=1.5)
    assert codes["plant"] == 0  # stopped by its SIGINT, before the driver was killed
    assert codes["driver"] == -9  # SIGKILL at the timeout
    assert calls[:3] == [("signal", "driver"), ("wait", "driver", 0.3), ("signal", "plant")], calls
    assert read(tmp_path, "plant", "int") > read(tmp_path, "driver", "int")


@pytest.mark.parametrize("which", [("plant", "controller"), ("driver",)])
def test_a_stack_without_a_driver_or_with_only_it_stops(tmp_path, stand_in, which):
    stack = process.Stack(domain_id=1)
    stack.processes = {n: stand_in(n, 0.0) for n in which}
    wait_ready(tmp_path, stack.processes)
    assert stack.stop(timeout_s=10.0) == {n: 0 for n in which}


def test_a_driver_already_gone_is_not_waited_for(tmp_path, stand_in):
    stack = process.Stack(domain_id=1)
    stack.processes = {"plant": stand_in("plant", 0.0),
                       "driver": stand_in("driver", 0.0)}
    wait_ready(tmp_path, stack.processes)
    stack.processes["driver"].kill()
    stack.processes["driver"].wait()
    codes = stack.stop(timeout_s=10.0)
    assert codes == {"plant": 0, "driver": -9}
