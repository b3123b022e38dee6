"""Failed amplifier channels found from what they deliver (docs/interface.md, "Coil faults").

Each delivered-current message answers one command. A healthy channel follows its command
within a period (a 2 kHz current loop settles in well under 1 ms and slews 2 A per ms), so a
channel whose delivered current stays off its command by more than ``threshold_a`` (plus
``relative`` of the command) for ``samples`` answers in a row has failed: **open** (a broken coil
or cable) when it delivers nothing, **not following** (a stuck or failed amplifier) otherwise.
Pure: arrays in, findings out; a finding stays latched until ``clear``.
"""

from __future__ import annotations

from collections import namedtuple
from typing import List, Sequence, Tuple

import numpy as np
from numba import njit

#: |delivered| below this [A] while the command is not: the coil is open.
OPEN_A = 0.02


@njit(cache=True)
def check(command, delivered, threshold_a, relative, samples, off, latched):
    """Count each channel's answers in a row off its command (into off); True if a channel not
    latched yet has reached ``samples`` of them. Allocation-free: it runs once per command."""
    found = False
    for k in range(command.shape[0]):
        if abs(delivered[k] - command[k]) > threshold_a + relative * abs(command[k]):
            off[k] += 1
            if off[k] >= samples and not latched[k]:
                found = True
        else:
            off[k] = 0
    return found


#: The check's constants [threshold_a, relative, samples] and state, for compiled callers.
ChannelRecord = namedtuple("ChannelRecord", ("consts", "off", "latched"))


@njit(cache=True)
def check_record(command, delivered, rec):
    """``check`` over the record ``rec``."""
    k = rec.consts
    return check(command, delivered, k[0], k[1], int(k[2]), rec.off, rec.latched)


class ChannelCheck:
    def __init__(self, names: Sequence[str], threshold_a: float = 0.1, relative: float = 0.05,
                 samples: int = 5) -> None:
        if not (threshold_a > 0 and relative >= 0 and samples >= 1):
            raise ValueError("threshold_a > 0, relative >= 0 and samples >= 1 are required")
        self.names = tuple(names)
        n = len(self.names)
        self.threshold_a, self.relative, self.samples = float(threshold_a), relative, samples
        self.off = np.zeros(n, dtype=np.int64)  # answers in a row off the command
        self.latched = np.zeros(n, dtype=bool)
        self.any_latched = False
        self.last_command = np.zeros(n)
        self.last_delivered = np.zeros(n)
        #: the same arrays (changed in place only) with the constants, for compiled callers
        self.record = ChannelRecord(np.array([self.threshold_a, relative, samples], dtype=float),
                                    self.off, self.latched)

    def update(self, command: np.ndarray, delivered: np.ndarray) -> List[Tuple[int, str]]:
        """One answer: ``delivered`` [A] for ``command`` [A] (float64 arrays); the channels
        found failed now for the first time, as (index, "open" | "not following")."""
        self.last_command, self.last_delivered = command, delivered
        if not check(command, delivered, self.threshold_a, self.relative, self.samples,
                     self.off, self.latched):
            return []
        return self.latch_new(command, delivered)

    def latch_new(self, command: np.ndarray, delivered: np.ndarray) -> List[Tuple[int, str]]:
        """After a check of this answer found a channel failed now: latch and name them, as
        ``update`` returns them."""
        self.last_command, self.last_delivered = command, delivered
        new = []
        for k in np.nonzero((self.off >= self.samples) & ~self.latched)[0]:
            self.latched[k] = True
            new.append((int(k), "open" if abs(delivered[k]) < OPEN_A else "not following"))
        self.any_latched = True
        return new

    def describe(self, k: int) -> str:
        kind = "open" if abs(self.last_delivered[k]) < OPEN_A else "not following"
        return (f"coil {self.names[k]} {kind}: {self.last_delivered[k]:.3f} A delivered against "
                f"{self.last_command[k]:.3f} A commanded for {self.samples} answers in a row")

    def clear(self) -> None:
        self.latched[:] = False
        self.any_latched = False
        self.off[:] = 0
