"""The lockstep plant's side of the loop protocol, as a pure state machine with explicit wall
time ``t_s`` [s] (like maglev_driver.watchdog): no ROS, no clock. The plant node does what it
says (publish, report) and tells it what happened.

The protocol: the plant publishes a sample and waits for the one delivered-current message
that answers it; plant time never goes on without that answer. It starts once the loop is
connected (and, with a horizon, once the first horizon came); until then it publishes its
clock, so that the nodes on simulated time see time 0. With a horizon (``maglev scenario
run``'s flow control) no sample later than the newest horizon time is sensed. A sample left
unanswered for ``stall_s`` of wall time is published again once (the same bytes; only without
a horizon, where a message lost at start-up is the likely cause), and then the stall is
reported, once per sample; the plant keeps waiting. Wall time decides only when to say so,
never what is computed.
"""

from __future__ import annotations

import math
from typing import Collection, NamedTuple, Optional, Tuple

import numpy as np

#: What ``LockstepProtocol.watch`` asks the plant to do.
START = "start"    # publish the first sample
CLOCK = "clock"    # not started: publish the clock of time 0 again
RESEND = "resend"  # publish the unanswered sample again (the same bytes)
STALL = "stall"    # report the stall at ERROR
#: How long the loop may take to connect before the plant says what it waits for [s] of wall
#: time (a start-up takes about a second; a reader whose QoS cannot match holds the start).
LINKS_QUIET_S = 3.0


class Sample(NamedTuple):
    """A lockstep sample ready to publish: its time [ns], /clock, Hall and truth CDR bytes,
    and the truth pose (x, y, z, roll, pitch, yaw)."""

    ns: int
    clock: bytes
    hall: bytes
    truth: bytes
    pose: np.ndarray


def loop_links(hall_readers: Collection[str], hall_matched: int, command_writers: Collection[str],
               command_readers: Collection[str], current_writers: Collection[str],
               currents_matched: int, truth_matched: int,
               truth_wanted: int) -> Tuple[bool, str]:
    """Whether the loop is connected so that no message of the first cycle can be lost (the
    lockstep start), and what is missing ("" when it is). The graph says who is there: the
    nodes (namespace/name) reading ``hall_voltages``, writing and reading
    ``coil_currents/command``, writing ``coil_currents``; the plant's own endpoints say how
    many of them have matched. Any reader of the samples is not enough (a recorder's may
    match before the controller's, and a sample published then never reaches the
    controller): a node that reads the samples and writes the command (the controller) and
    one that reads the command and writes the currents (the driver) must be there, every
    sample reader and every current writer in the graph matched, and ``truth_wanted`` readers
    of the true pose (``lockstep_wait_subscribers``)."""
    controllers = set(hall_readers) & set(command_writers)
    drivers = set(command_readers) & set(current_writers)
    if not controllers:
        return False, "no node reads hall_voltages and writes coil_currents/command"
    if not drivers:
        return False, "no node reads coil_currents/command and writes coil_currents"
    if hall_matched < len(hall_readers):
        return False, (f"{hall_matched} of the {len(hall_readers)} readers of hall_voltages "
                       f"matched ({', '.join(sorted(set(hall_readers)))})")
    if currents_matched < len(current_writers):
        return False, (f"{currents_matched} of the {len(current_writers)} writers of "
                       f"coil_currents matched")
    if truth_matched < truth_wanted:
        return False, f"{truth_matched} of {truth_wanted} readers of pose/truth matched"
    return True, ""


class LockstepProtocol:
    """``started``: the loop runs; ``waiting``: a published sample waits for its answer;
    ``stalled``: that sample's stall was reported; ``horizon_ns``: the newest horizon (None
    without flow control, -1 before the first)."""

    def __init__(self, stall_s: float, horizon: bool = False) -> None:
        if not (math.isfinite(stall_s) and stall_s > 0):
            raise ValueError(f"lockstep_stall_s = {stall_s!r} is invalid: allowed (0, inf) s")
        self.stall_s = stall_s
        self.started = False
        self.waiting = False
        self.resent = False
        self.stalled = False
        self.last_publish_s = 0.0
        self.horizon_ns: Optional[int] = -1 if horizon else None

    def may_sense(self, sim_ns: int) -> bool:
        """Whether the sample of plant time ``sim_ns`` [ns] may be sensed (the horizon)."""
        return self.horizon_ns is None or sim_ns <= self.horizon_ns

    def published(self, t_s: float) -> None:
        """A new sample went out at ``t_s``: it waits for its answer."""
        self.waiting, self.resent, self.last_publish_s = True, False, t_s

    def sent_again(self, t_s: float) -> None:
        """The waiting sample went out again at ``t_s`` (its stall is timed from here)."""
        self.last_publish_s = t_s

    def answer(self) -> bool:
        """A delivered-current message came: True if it answers the waiting sample (the plant
        then steps); False if no sample waits (it is no answer: the currents stay)."""
        if not self.waiting:
            return False
        self.waiting = self.stalled = False
        return True

    def horizon(self, ns: int) -> bool:
        """A horizon came: True if it moved on and the loop runs (the plant may go on)."""
        if self.horizon_ns is None or ns <= self.horizon_ns:
            return False
        self.horizon_ns = ns
        return self.started

    def watch(self, t_s: float, connected: bool) -> Optional[str]:
        """The periodic look at ``t_s``; ``connected``: the loop's endpoints are matched (only
        read before the start). What to do, or None."""
        if not self.started:
            if connected and (self.horizon_ns is None or self.horizon_ns >= 0):
                self.started = True
                return START
            return CLOCK
        if not self.waiting:
            self.stalled = False
            return None
        if t_s - self.last_publish_s <= self.stall_s:
            return None
        if self.horizon_ns is None and not self.resent:
            self.resent = True
            self.last_publish_s = t_s
            return RESEND
        if not self.stalled:
            self.stalled = True
            return STALL
        return None
