"""Stop a process for a set time: SIGSTOP, a sleep, SIGCONT, sent from a process of its own at
the highest SCHED_FIFO priority where the system permits it.

The fault harness cannot time a short stop itself: its main thread, woken from the sleep,
waits for the GIL behind its recorder thread and on a loaded machine behind the nodes' FIFO
threads, so a short stop timed from it lasts several times its length. Run as
``python -m maglev_tools.stopper PID SECONDS``; prints the stop's length [s], measured from
before the SIGSTOP to after the SIGCONT."""

from __future__ import annotations

import os
import signal
import sys
import time
from typing import List, Optional


def stop_for(pid: int, seconds: float) -> float:
    """Stop ``pid`` for ``seconds`` [s]; the stop's length as measured [s]."""
    t0 = time.monotonic()
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(pid, signal.SIGCONT)
    return time.monotonic() - t0


def punctual() -> bool:
    """Move this process to the highest SCHED_FIFO priority; False where it is refused."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO,
                              os.sched_param(os.sched_get_priority_max(os.SCHED_FIFO)))
    except (OSError, AttributeError):
        return False
    return True


def main(argv: Optional[List[str]] = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    try:
        pid, seconds = int(args[0]), float(args[1])
    except (IndexError, ValueError):
        print("usage: python -m maglev_tools.stopper PID SECONDS (SECONDS >= 0)", file=sys.stderr)
        return 2
    if not 0.0 <= seconds < 3600.0:
        print(f"SECONDS = {seconds!r}: must be in [0, 3600)", file=sys.stderr)
        return 2
    punctual()
    print(f"{stop_for(pid, seconds):.6f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
