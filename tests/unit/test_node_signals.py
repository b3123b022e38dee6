"""A Ctrl-C (or SIGTERM) while a node compiles its numerics ends the node before it starts, even
when its KeyboardInterrupt is raised inside a C library's callback into Python, where Python
swallows it (llvmlite's object cache calls back into Python while numba loads compiled code: a
node that got Ctrl-C there started anyway and ran until it was killed). Each case runs in a child
process: a ``warm()`` that is a ctypes callback which receives the signal, then a factory that
would build the node."""

import subprocess
import sys

import pytest

CHILD = """
import ctypes, os, signal, sys
# Python's own Ctrl-C, as in a process started from a terminal (one started in the background
# of a non-interactive shell inherits SIGINT ignored, and Python then leaves it so)
signal.signal(signal.SIGINT, signal.default_int_handler)
from maglev_ros import node_main

def inside():  # the signal arrives while Python code runs inside a C callback
    os.kill(os.getpid(), signal.{sig})
    for _ in range(100000):
        pass
callback = ctypes.CFUNCTYPE(None)(inside)

def factory():
    print("node built", flush=True)
    raise SystemExit(5)

{body}
"""


def child(sig: str, body: str):
    return subprocess.run([sys.executable, "-c", CHILD.format(sig=sig, body=body)],
                          capture_output=True, text=True, timeout=60)


def test_python_swallows_a_keyboard_interrupt_raised_inside_a_ctypes_callback():
    """The premise: with Python's own handler the callback's KeyboardInterrupt is printed and
    dropped, and the code after the callback runs on."""
    r = child("SIGINT", "callback()\nprint('went on', flush=True)")
    assert r.returncode == 0, r.stderr
    assert "went on" in r.stdout
    assert "KeyboardInterrupt" in r.stderr and "ctypes callback" in r.stderr


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_during_the_warm_up_ends_run_node_before_the_node_is_built(sig):
    r = child(sig, "code = node_main.run_node(factory, warm=callback)\n"
                   "print('run_node returned', code, flush=True)")
    assert r.returncode == 0, r.stderr
    assert "run_node returned 0" in r.stdout
    assert "node built" not in r.stdout


def test_without_a_signal_the_warm_up_lets_the_node_be_built():
    """The check is not always true: a warm-up without a signal goes on to the factory."""
    r = child("SIGINT", "print(node_main.warm_until_signal(lambda: None), flush=True)\n"
                        "node_main.run_node(factory, warm=lambda: None)")
    assert r.stdout.splitlines()[0] == "False"
    assert "node built" in r.stdout and r.returncode == 5, r.stderr


def test_outside_the_main_thread_the_warm_up_just_runs():
    """Signal handlers can only be set in the main thread: a run_node in a thread (a test's
    main()) warms up without them."""
    import threading

    from maglev_ros import node_main

    ran, got = [], []
    t = threading.Thread(target=lambda: got.append(node_main.warm_until_signal(
        lambda: ran.append(True))))
    t.start()
    t.join(timeout=30)
    assert ran == [True] and got == [False]


RUNNING = """
import os, signal, sys
from rclpy.node import Node
from maglev_ros import node_main

class Stopped(Node):
    def __init__(self):
        super().__init__("signals_{sig}")
        self.realtime_priority = 0
        self.scheduling = "normal scheduler"
        self.create_timer(0.05, self.tick)

    def tick(self):
        {tick}

code = node_main.run_node(Stopped)
print("run_node returned", code, flush=True)
"""

#: the timer's callback as rclpy's message conversion behaves when a Ctrl-C lands inside it:
#: pybind11 replaces the KeyboardInterrupt with a RuntimeError (the C callback returned NULL)
CONVERSION_CUT_SHORT = """try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(100000):
                pass
        except KeyboardInterrupt:
            raise RuntimeError("Unable to convert call argument '0' to Python object")"""


def running(sig: str, tick: str):
    env = {**__import__("os").environ, "ROS_DOMAIN_ID": "0", "ROS_AUTOMATIC_DISCOVERY_RANGE":
           "OFF"}
    return subprocess.run([sys.executable, "-c", RUNNING.format(sig=sig, tick=tick)],
                          capture_output=True, text=True, timeout=60, env=env)


def test_an_error_a_ctrl_c_caused_inside_a_callback_is_the_stop_not_a_fault():
    """A Ctrl-C that lands inside rclpy's conversion of a taken message comes out as a
    RuntimeError while rclpy.ok() may still be true (rclpy shuts the context down in a thread of
    its own): the node ends with 0, as for any Ctrl-C (a one-process lockstep stack ended 1)."""
    r = running("cut", CONVERSION_CUT_SHORT)
    assert r.returncode == 0, r.stderr
    assert "run_node returned 0" in r.stdout


def test_the_same_error_without_a_signal_is_a_fault():
    """The check is not always true: a RuntimeError in a callback with no signal ends the
    process with the traceback."""
    r = running("error", 'raise RuntimeError("a real error")')
    assert r.returncode != 0 and "a real error" in r.stderr
    assert "run_node returned" not in r.stdout


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_ends_a_running_node_with_0(sig):
    """Noting the signals keeps rclpy's own reaction: the context shuts down, the spin ends."""
    r = running(sig.lower(), f"os.kill(os.getpid(), signal.{sig})")
    assert r.returncode == 0, r.stderr
    assert "run_node returned 0" in r.stdout
