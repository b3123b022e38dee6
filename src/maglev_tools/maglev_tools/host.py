"""The host's share of a virtual machine's CPUs: steal time.

On a VM the host may take a vCPU away for milliseconds to tens of milliseconds (its other
tenants, its own CPU quota for the VM). The guest cannot see or prevent it: a thread on that
vCPU, SCHED_FIFO or not, simply does not run, and the kernel counts the time as *steal*
(``/proc/stat``, the 8th value of each ``cpu`` line, in USER_HZ ticks). A real-time figure
measured on a VM says something about the stack only beside the steal of the same seconds, so
``maglev bench`` records it per second of each window, ``maglev soak`` with each of the plant's
per-second reports.

``steal_s(text, ticks_per_s)``: the machine's steal so far [s, summed over CPUs] from the
text of /proc/stat; ``read_steal_s()`` reads it (None where there is no /proc/stat or no steal
field).
"""

from __future__ import annotations

import os
from typing import List, Optional, Sequence, Tuple

#: seconds with less steal than this [ms, over all CPUs] are the host's quiet ones: one
#: USER_HZ tick (10 ms), the finest step /proc/stat shows
QUIET_STEAL_MS = 10.0


def steal_s(text: str, ticks_per_s: float) -> Optional[float]:
    """The steal of every CPU so far [s] from /proc/stat's aggregate ``cpu`` line."""
    for line in text.splitlines():
        fields = line.split()
        if fields and fields[0] == "cpu":
            if len(fields) < 9:
                return None
            return int(fields[8]) / ticks_per_s
    return None


def read_steal_s() -> Optional[float]:
    """The machine's steal so far [s, summed over CPUs]; None without /proc/stat."""
    try:
        with open("/proc/stat") as f:
            return steal_s(f.read(), float(os.sysconf("SC_CLK_TCK")))
    except (OSError, ValueError):
        return None


def steal_ms_per_interval(samples: Sequence[Optional[float]]) -> List[Optional[float]]:
    """The steal [ms] between consecutive samples of ``read_steal_s`` (None where one is)."""
    return [None if a is None or b is None else round(1e3 * (b - a), 1)
            for a, b in zip(samples[:-1], samples[1:])]


def share_by_steal(seconds: Sequence[Tuple[float, Optional[float]]],
                   quiet_ms: float = QUIET_STEAL_MS) -> Tuple[Optional[float], int]:
    """(the mean on-time share of the seconds the host stole less than ``quiet_ms`` in, their
    number) from (on-time share [%], steal [ms]) per second."""
    quiet = [pct for pct, ms in seconds if ms is not None and ms < quiet_ms]
    return (round(sum(quiet) / len(quiet), 3) if quiet else None), len(quiet)
