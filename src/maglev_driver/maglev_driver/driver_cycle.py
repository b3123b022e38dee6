"""The driver node's cycle in compiled code: the command's CDR bytes in, the delivered
currents' CDR bytes out (the controller's ``node_cycle`` is the same for its side), so that the
driver's part of the chain is little Python around the numerics.

Two calls, with the watchdog between them in Python (``watchdog.CommandWatchdog``, the pure state
machine): ``cdr_compiled.read_values`` reads and checks the command's values from its bytes, then
``drive_and_answer`` does for the simulated bank what the node's Python path does with the
watchdog's currents: ``write`` and ``advance`` (``amplifier.write_and_advance``), the channel check
on what the bank delivers (``channel_check.check_record``), the delivered currents made finite and
clipped to the driver's limit, their bytes. What it does not handle it hands back, and the node
goes on in Python:

- ``OVER_TEMPERATURE``: the bank faulted on a hot coil (``info[0]`` its channel); the bank has
  advanced, nothing else ran. The node latches the fault on the bank and answers as before.
- ``CHANNEL_FAULT``: the channel check found a channel failed now (its counts updated); the node
  latches and names it, and answers (or holds the answer) as before.

It applies to a bank that offers its record (``AmplifierBank.record``: the simulated one) while
the watchdog is not tripped and no channel is latched; else the node's Python path runs.
No rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maglev_driver import amplifier, channel_check
from maglev_description.compiled import Bound
from maglev_ros import cdr_compiled

ANSWERED, OVER_TEMPERATURE, CHANNEL_FAULT = 0, 1, 2
#: ``info`` entries: the hot channel, whether a delivered current was not finite, the largest
#: |delivered current| [A].
HOT, NONFINITE, DELIVERED_MAX = 0, 1, 2


@njit(cache=True)
def drive_and_answer(bank, driving, commands, dt, channels, limit, delivered, answer, info):
    """The bank's record ``bank`` written with ``commands`` [A] (the watchdog's currents) and
    advanced by dt [s] (``driving``: its outputs follow), the channel check ``channels`` on
    what it delivers, then the delivered currents, a non-finite one as 0 A, clipped to
    +-limit [A] into ``delivered`` and the answer's bytes ``answer`` (uint8, its head filled).
    Returns ANSWERED, OVER_TEMPERATURE or CHANNEL_FAULT (module docstring); ``info`` as named
    there. The checks ``write`` and ``advance`` make are the caller's: the bank open,
    ``commands`` finite (the watchdog's ``apply`` refuses others), dt in [0, MAX_DT_S]."""
    hot = amplifier.write_and_advance(bank, driving, commands, dt)
    if hot >= 0:
        info[HOT] = hot
        return OVER_TEMPERATURE
    if channel_check.check_record(bank.command, bank.current, channels):
        return CHANNEL_FAULT
    clip_and_write(bank.current, limit, delivered, answer, info)
    return ANSWERED


@njit(cache=True)
def clip_and_write(current, limit, delivered, answer, info):
    """The answer to the controller, once for every path: ``current`` [A] with a non-finite
    value as 0 A, clipped to +-limit [A], into ``delivered`` and the answer's bytes ``answer``;
    ``info`` NONFINITE and DELIVERED_MAX as named above."""
    nonfinite = 0.0
    peak = 0.0
    for k in range(delivered.shape[0]):
        v = current[k]
        if not math.isfinite(v):
            v = 0.0
            nonfinite = 1.0
        v = min(max(v, -limit), limit)
        delivered[k] = v
        peak = max(peak, abs(v))
    info[NONFINITE] = nonfinite
    info[DELIVERED_MAX] = peak
    cdr_compiled.write_values(delivered, answer)


class CommandToAnswer:
    """The two compiled calls for a driver of ``n`` channels: the command's layout (``head``,
    uint8) and the answer's buffer (``answer``: uint8, its head filled)."""

    def __init__(self, head: np.ndarray, answer: np.ndarray, n: int) -> None:
        self.head = np.ascontiguousarray(head, dtype=np.uint8)
        self.answer = answer
        self.commands = np.zeros(n)
        self.delivered = np.zeros(n)
        self.info = np.zeros(3)
        self._read = Bound(cdr_compiled.read_values)
        self._drive = Bound(drive_and_answer)
        self._clip = Bound(clip_and_write)

    def read(self, raw: bytes, reject_a: float):
        """The command's values (a fresh array) when ``raw`` is the layout and every value lies
        within +-reject_a [A]; else None (the node reads it in Python and refuses it with the
        reason)."""
        if self._read(np.frombuffer(raw, dtype=np.uint8), self.head, reject_a, self.commands):
            return self.commands.copy()
        return None

    def drive(self, bank, channels, commands: np.ndarray, dt_s: float, limit_a: float) -> int:
        """``drive_and_answer`` for the bank ``bank`` (an ``AmplifierBank`` with a record), the
        channel check ``channels`` and the clip limit_a [A]; the code."""
        return self._drive(bank.record, bank.driving, commands, dt_s, channels.record,
                           limit_a, self.delivered, self.answer, self.info)

    def answer_bytes(self) -> bytes:
        """The answer's CDR bytes the last ANSWERED call wrote."""
        return self.answer.tobytes()

    def answer_of(self, currents: np.ndarray, limit_a: float) -> bytes:
        """The answer's CDR bytes for the delivered ``currents`` [A] (``clip_and_write``; a path
        other than ``drive``'s: a trip's ramp, a latched channel, a backend without a record)."""
        self._clip(np.asarray(currents, dtype=np.float64), limit_a, self.delivered, self.answer,
                   self.info)
        return self.answer.tobytes()


def warm() -> None:
    """Compile (or load from numba's cache) what the driver node calls, before it joins the
    graph: the bank's model and the channel check (``amplifier.warm``) and the two calls with
    the node's argument types."""
    amplifier.warm()
    bank = amplifier.SimulatedAmplifierBank()
    bank.open()
    bank.enable()
    n = bank.config.n_channels
    head = np.zeros(4, dtype=np.uint8)  # any layout: the types are what is compiled
    cycle = CommandToAnswer(head, np.zeros(4 + 8 * n, dtype=np.uint8), n)
    cmd = cycle.read(head.tobytes() + np.zeros(n).tobytes(), 5.0)
    cycle.drive(bank, channel_check.ChannelCheck(bank.coil_names), cmd, 1e-3, 2.0)
    cycle.answer_of(np.zeros(n), 2.0)
