"""A node started by maglev exits when the process that started it dies, whatever killed it.

The starter (``maglev up``, ``run``, ``demo``, ``bench``, the launch file, the test fixtures)
puts its pid in the environment variable ``MAGLEV_PARENT_PID`` of the node's process.
``watch()`` opens a pidfd on that process (Linux >= 5.3; robust against pid reuse, and unlike
``PR_SET_PDEATHSIG`` it follows the process, not the thread that forked) and a daemon thread
blocks on it: when the parent is gone it sends this process SIGINT, the Ctrl-C path (the node
shuts down, the driver switches its outputs off), and after ``GRACE_S`` more it ends hard. A
parent that is already gone when the node starts (the pid is no longer our parent) ends the
node at once. Without the variable nothing is watched: a node started by hand lives on its own.

The hard end is the kernel's: an interval timer whose SIGALRM, left at its default action, ends
the process. A Python timer thread would need the GIL, and a shutdown can be stuck in C code
that holds it: Fast DDS's participant destruction (``DomainParticipant::set_listener``, called
by rmw's ``destroy_participant`` under ``rcl_node_fini``) spins until a discovery callback in
flight finishes, and that callback waits for a mutex the spinning thread keeps taking back; at
the node's real-time priority it held a core for as long as it lived.
"""

from __future__ import annotations

import os
import select
import signal
import threading
from typing import Optional

VARIABLE = "MAGLEV_PARENT_PID"
#: After the SIGINT, the node gets this long to shut down cleanly before it ends hard (by
#: SIGALRM: its exit status is that signal's) [s].
GRACE_S = 0.8

_watched: Optional[int] = None  # the pid watched by this process (watch() runs once)


def environment(pid: Optional[int] = None) -> dict:
    """The variable for a child of process ``pid`` (default: this one) to watch it."""
    return {VARIABLE: str(os.getpid() if pid is None else pid)}


def end_hard_after(seconds: float) -> None:
    """End this process ``seconds`` [s] from now, whatever its threads are doing (module
    docstring): SIGALRM from ``ITIMER_REAL``, its action the default one."""
    signal.setitimer(signal.ITIMER_REAL, seconds)


def _parent_gone() -> None:
    end_hard_after(GRACE_S)
    os.kill(os.getpid(), signal.SIGINT)


def _watch(fd: int) -> None:
    poller = select.poll()
    poller.register(fd, select.POLLIN)
    while not poller.poll():
        pass
    _parent_gone()


def watch(environ=os.environ) -> Optional[int]:
    """Watch the process named by ``MAGLEV_PARENT_PID`` (if set); returns its pid, or None.
    Once per process (a second call returns the pid watched), from its main thread, where the
    actions of SIGALRM and SIGINT are set (elsewhere they stay as they are). ValueError for a
    value that is not a pid."""
    global _watched
    if _watched is not None:
        return _watched
    text = environ.get(VARIABLE, "").strip()
    if not text:
        return None
    try:
        pid = int(text)
        if pid <= 0:
            raise ValueError
    except ValueError:
        raise ValueError(f"{VARIABLE} = {text!r} is invalid: allowed the pid (an integer > 0) "
                         "of the process whose end ends this one") from None
    _watched = pid
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGALRM, signal.SIG_DFL)  # the hard end's action (end_hard_after)
        if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
            # the starter and the lifeline stop the node by SIGINT: one inherited as ignored
            # (a starter run in the background of a non-interactive shell) is Ctrl-C again
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if os.getppid() != pid:  # it died before we got here (we were re-parented), or is not ours
        _parent_gone()
        return pid
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        _parent_gone()
        return pid
    threading.Thread(target=_watch, args=(fd,), name="maglev-lifeline", daemon=True).start()
    return pid
