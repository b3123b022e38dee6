"""Real-time scheduling of a node's process: SCHED_FIFO at the node parameter
``realtime_priority`` (1-99; 0 keeps the normal scheduler), as ros2_control's controller_manager
does with its ``thread_priority``, and a warning naming the reason when the system refuses it.

Every thread of the process is moved, the middleware's too: the loop's latency is the Python
callback plus Fast DDS's receive and send threads, and a sample should not wait behind a batch
job or a test process for its core. The loop thread runs one priority above the middleware's
threads (``apply_priority``; BENCHMARKS.md, "Why the loop was late"). The kernel's real-time
throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps a runaway node from
locking the machine. Needs CAP_SYS_NICE (root has it unless dropped) or an ``rtprio`` limit
(``ulimit -r``, /etc/security/limits.conf) of at least the priority.
"""

import os
import threading
from typing import Tuple

MAX_PRIORITY = 99
PARAMETER = "realtime_priority"
DESCRIPTION = ("SCHED_FIFO priority of the node's process (its threads, the middleware's too), "
               "1-99; 0: the normal scheduler. Refused by the system -> a warning, normal "
               "scheduling")


def check_priority(value) -> int:
    """``value`` as a priority; ValueError naming it and the allowed range."""
    if not (isinstance(value, int) and not isinstance(value, bool)
            and 0 <= value <= MAX_PRIORITY):
        raise ValueError(f"{PARAMETER} = {value!r} is invalid: allowed an integer in "
                         f"[0, {MAX_PRIORITY}] (0: the normal scheduler)")
    return value


def _threads() -> list:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]  # this thread only


def apply_priority(priority: int) -> Tuple[bool, str]:
    """Put this process on SCHED_FIFO: the calling thread (the node's loop: its executor) at
    ``priority``, every other thread (the middleware's: Fast DDS's receive, event and discovery
    threads) one below it, so that the middleware's bursts (discovery when a participant joins,
    heartbeats) never hold the loop off its core, while its receive path still runs ahead of
    every normal process. 0 leaves the scheduler alone. Returns (done, what is in effect); on a
    refusal nothing is changed (all or nothing)."""
    priority = check_priority(priority)
    if priority == 0:
        return True, f"normal scheduler ({PARAMETER} 0)"
    if not hasattr(os, "sched_setscheduler"):
        return False, "normal scheduler: SCHED_FIFO is not available on this platform"
    loop = threading.get_native_id()
    below = max(priority - 1, 1)
    done = []
    try:
        for tid in _threads():
            try:
                before = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
                os.sched_setscheduler(tid, os.SCHED_FIFO,
                                      os.sched_param(priority if tid == loop else below))
                done.append((tid, before))
            except ProcessLookupError:
                continue  # the thread ended meanwhile
    except OSError as err:
        for tid, (policy, prio) in done:  # all or nothing
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(prio))
            except OSError:
                pass
        return False, (f"normal scheduler: SCHED_FIFO {priority} refused ({err.strerror or err}); "
                       f"needs CAP_SYS_NICE (root has it unless dropped) or an rtprio limit, "
                       f"`ulimit -r` >= {priority}")
    return True, (f"SCHED_FIFO {priority} (the loop thread), {below} ({len(done) - 1} "
                  f"middleware threads)")


def describe(pid: int = 0) -> str:
    """The scheduling policy and priority of process ``pid`` (0: this one), e.g. 'SCHED_FIFO 50'."""
    names = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH",
                                          "SCHED_IDLE") if hasattr(os, n)}
    try:
        policy = os.sched_getscheduler(pid)
        prio = os.sched_getparam(pid).sched_priority
    except (OSError, AttributeError) as err:
        return f"unknown ({err})"
    name = names.get(policy, str(policy))
    return f"{name} {prio}" if policy in (getattr(os, "SCHED_FIFO", -1),
                                          getattr(os, "SCHED_RR", -1)) else name
