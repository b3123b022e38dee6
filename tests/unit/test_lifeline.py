"""A node whose starter is gone ends even when its shutdown is stuck in C code that holds the
GIL (maglev_ros.lifeline): the hard end is the kernel's timer, not a Python thread. Each case
runs in a child process; where the starter is to be gone, its MAGLEV_PARENT_PID names a process
that is not its parent (one already reaped), which ``watch()`` takes as a starter already
gone; the other cases name the real parent."""

import os
import signal
import subprocess
import sys

STUCK_S = 60  # far beyond the grace: an end before it is the hard end, not the sleep's

CHILD = f"""
import ctypes, signal
signal.signal(signal.SIGINT, lambda signum, frame: None)  # the Ctrl-C path does not end it
from maglev_ros import lifeline
lifeline.watch()
print("watching", flush=True)
# libc's sleep through PyDLL keeps the GIL, as rcl_node_fini does under rclpy's binding:
# no Python thread can run until it returns
ctypes.PyDLL(None).sleep({STUCK_S})
print("the sleep returned", flush=True)
"""


def _run(code: str, parent: int, timeout_s: float = STUCK_S + 30):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout_s, env={**os.environ, "MAGLEV_PARENT_PID": str(parent)})


def _gone_pid() -> int:
    """The pid of a process that has ended and been reaped: nobody's parent."""
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def test_a_process_stuck_holding_the_gil_ends_hard_when_its_starter_is_gone():
    r = _run(CHILD, _gone_pid())
    assert "watching" in r.stdout, r.stderr
    assert "the sleep returned" not in r.stdout
    assert r.returncode == -signal.SIGALRM, (r.returncode, r.stderr)


def test_a_starter_that_lives_leaves_the_process_alone():
    """The control: with its real parent named, the same child sleeps to the end (a short
    sleep here) and exits 0."""
    r = _run(CHILD.replace(f"sleep({STUCK_S})", "sleep(1)"), os.getpid(), 60)
    assert r.returncode == 0, r.stderr
    assert "the sleep returned" in r.stdout


def test_a_sigint_inherited_as_ignored_is_ctrl_c_again_for_a_watched_node():
    """A starter in the background of a non-interactive shell passes SIGINT on as ignored; the
    starter's stop and the lifeline are SIGINT, so a watched node takes it as Ctrl-C."""
    code = ("import signal\n"
            "from maglev_ros import lifeline\n"
            "print(signal.getsignal(signal.SIGINT) == signal.SIG_IGN)\n"
            "lifeline.watch()\n"
            "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n")
    # the shell ignores SIGINT and passes that on to the Python it becomes, as a background job
    r = subprocess.run(["sh", "-c", 'trap "" INT; exec "$0" -c "$1"', sys.executable, code],
                       capture_output=True, text=True, timeout=60,
                       env={**os.environ, "MAGLEV_PARENT_PID": str(os.getpid())})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True"], r.stdout
