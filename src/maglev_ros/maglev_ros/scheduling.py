"""Real-time scheduling of a node's process: SCHED_FIFO at the node parameter
``realtime_priority`` (1-99; 0 keeps the normal scheduler), as ros2_control's controller_manager
does with its ``thread_priority``, and a warning naming the reason when the system refuses it.

Every thread of the process is moved, the middleware's too: the loop's latency is the Python
callback plus Fast DDS's receive and send threads, and a sample should not wait behind a batch
job or a test process for its core. The loop thread and the threads that receive its data run at
the priority, the rest of the middleware (discovery, events) below it (``apply_priority``), so
that no discovery burst holds a loop off its core. The kernel's real-time
throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps a runaway node from
locking the machine. Needs CAP_SYS_NICE (root has it unless dropped) or an ``rtprio`` limit
(``ulimit -r``, /etc/security/limits.conf) of at least the priority.
"""

import os
import threading
from typing import Optional, Tuple

from maglev_ros.parameters import STARTUP, Parameter

MAX_PRIORITY = 99
PARAMETER = "realtime_priority"
DESCRIPTION = ("SCHED_FIFO priority of the node's process (its threads, the middleware's too), "
               "1-99; 0: the normal scheduler. Refused by the system -> a warning, normal "
               "scheduling")


#: Defaults of the nodes' ``realtime_priority`` (SCHED_FIFO), by their stage in the loop's
#: chain plant -> controller -> driver -> plant: each stage one above the stage before it, so
#: that a sample on its way to its answer preempts what an earlier stage does after its publish
#: (the plant's step, the controller's other topics) or another loop at the base priority,
#: instead of waiting behind it on a shared core (SCHED_FIFO does not preempt at one priority).
#: The base, 50, is ros2_control's default.
REALTIME_PRIORITIES = {"plant": 50, "controller": 51, "driver": 52}


def priority_row(node_name: str) -> Parameter:
    """The ``realtime_priority`` row of a node's parameter table, with its stage's default."""
    return Parameter(PARAMETER, REALTIME_PRIORITIES[node_name],
                     DESCRIPTION + "; not applied on simulated time (lockstep)",
                     low=0, high=MAX_PRIORITY, when=STARTUP)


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


def receives_data(thread_name: str) -> bool:
    """Whether a thread of the process is Fast DDS's receive thread of a user-data port
    (``dds.udp.<port>``, ``dds.shm.<port>``): by the RTPS port mapping (PB 7400 + DG 250 x domain,
    offsets d0 = 0 / d2 = 10 for discovery traffic, d1 = 1 / d3 = 11 for user data, PG 2 per
    participant), an odd port carries user data, an even one discovery."""
    kind, _, port = thread_name.rpartition(".")
    return kind in ("dds.udp", "dds.shm") and port.isdigit() and int(port) % 2 == 1


def _comm(tid: int) -> str:
    try:
        with open(f"/proc/self/task/{tid}/comm") as fh:
            return fh.read().strip()
    except OSError:
        return ""


def apply_priority(priority: int, below: Optional[int] = None) -> Tuple[bool, str]:
    """Put this process on SCHED_FIFO: the calling thread (the node's loop: its executor) and
    the middleware's user-data receive threads (``receives_data``) at ``priority``, every other
    thread (Fast DDS's discovery receive, event and other threads) at ``below`` (default: one
    below ``priority``; the nodes give one below the lowest of their loops,
    ``node_main.middleware_priority``). Discovery bursts
    (a participant joining) then never hold the loop off its core, and the loop thread, woken by
    a sample, does not preempt the receive thread still delivering it (at one priority below,
    it did, then blocked on the reader's lock the receive thread held: four wake-ups per sample
    instead of one). Every thread still runs ahead of every normal process. 0 leaves the
    scheduler alone. Returns (done, what is in effect); on a refusal nothing is changed (all or
    nothing)."""
    priority = check_priority(priority)
    if priority == 0:
        return True, f"normal scheduler ({PARAMETER} 0)"
    if not hasattr(os, "sched_setscheduler"):
        return False, "normal scheduler: SCHED_FIFO is not available on this platform"
    loop = threading.get_native_id()
    if below is None:
        below = max(priority - 1, 1)
    elif not (isinstance(below, int) and not isinstance(below, bool) and 1 <= below <= priority):
        raise ValueError(f"below = {below!r} is invalid: allowed an integer in [1, {priority}] "
                         "(the middleware's other threads, at most the loop's priority)")
    done, receivers = [], 0
    try:
        for tid in _threads():
            top = tid == loop or receives_data(_comm(tid))
            try:
                before = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
                os.sched_setscheduler(tid, os.SCHED_FIFO,
                                      os.sched_param(priority if top else below))
                done.append((tid, before))
                receivers += top and tid != loop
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
    return True, (f"SCHED_FIFO {priority} (the loop thread, {receivers} data receive "
                  f"thread{'s' * (receivers != 1)}), {below} ({len(done) - 1 - receivers} other "
                  f"middleware threads)")


def normal_scheduler() -> int:
    """Every thread of this process back on the normal scheduler (SCHED_OTHER), as a node's
    stop begins: Fast DDS's participant destruction can spin on a lock until a discovery
    callback in flight has ended (``lifeline``'s docstring); at SCHED_FIFO that spin is never
    preempted on its core and may keep the lock from the callback's thread for good, on the
    normal scheduler it is preempted and the callback ends. The number of threads moved."""
    if not hasattr(os, "sched_setscheduler"):
        return 0
    moved = 0
    for tid in _threads():
        try:
            if os.sched_getscheduler(tid) in (os.SCHED_FIFO, os.SCHED_RR):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                moved += 1
        except OSError:
            continue  # the thread ended meanwhile (lowering a priority is never refused)
    return moved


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
