"""Hall-sensor faults found from what a single sensor shows (docs/interface.md, "Sensor
faults").

There are six sensors for six degrees of freedom: none is redundant, so a fault cannot be found
by comparing sensors; each one is checked on its own, sample by sample:

- **rail**: the output at (or within the chain's margin of) a rail: a dead sensor or cable;
- **stuck**: the same output, to the bit, ``stuck_samples`` times in a row while the chain has
  noise of sigma ``sigma_v`` (healthy outputs then never repeat exactly);
- **noisy**: the second difference v[k] - 2 v[k-1] + v[k-2], whose noise is sqrt(6) sigma and
  to which the body's motion adds a T^2 times the chain's slope (1 m/s^2 is 10 mV at 10 V/mm
  and 1 ms: the loop's steps stay below 0.3 m/s^2), averaged as an exponentially weighted mean
  square over ``noisy_window`` samples and beyond ``noisy_factor`` times its healthy value. A
  body that falls freely (g: about 0.1 V) shows as noisy on the sensors that see it fall: when
  the coils lose their current (a driver gone, a watchdog's ramp) the controller names those
  sensors before it learns why;
- **jump**: a second difference beyond ``jump_v``: a step no motion of the body can make in one
  period (the stops themselves stop it within about a period, so this check, like the noise
  check, runs only while the body flies clear of them).

A slowly drifting offset moves the body instead of showing in any of these: it cannot be told
from a motion, and is not detected.

``check`` is compiled and allocation-free; ``SensorCheck`` holds its state and constants and
turns its findings into text. A found fault stays latched until ``clear``.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import List, Sequence, Tuple

import numpy as np
from numba import njit

KINDS = ("ok", "rail", "stuck", "noisy", "jump")
OK, RAIL, STUCK, NOISY, JUMP = range(len(KINDS))


@njit(cache=True)
def check(volts, flying, rail_hi, sigma_v, stuck_samples, alpha, noisy_ms, jump_v, last,
          prev, same, ms, seen, found):
    """One sample ``volts`` [V] of every sensor: the first fault each shows now into ``found``
    (OK when none); ``flying``: the body is clear of the stops (the noise and jump checks run).
    State arrays, updated: ``last``, ``prev`` (the two previous outputs), ``same`` (repeats in a
    row), ``ms`` (mean square of the second difference), ``seen`` (samples seen, 0-2).
    Returns how many sensors show a fault now."""
    showing = 0
    for i in range(volts.shape[0]):
        v = volts[i]
        f = OK
        if not math.isfinite(v) or abs(v) >= rail_hi:
            f = RAIL
        elif sigma_v > 0.0 and seen[i] >= 1 and v == last[i]:
            same[i] += 1
            if same[i] >= stuck_samples - 1:
                f = STUCK
        else:
            same[i] = 0
        if f == OK and seen[i] >= 2 and math.isfinite(last[i]) and math.isfinite(prev[i]):
            d2 = v - 2.0 * last[i] + prev[i]
            if flying:
                if abs(d2) > jump_v:
                    f = JUMP
                elif sigma_v > 0.0:
                    ms[i] += alpha * (d2 * d2 - ms[i])
                    if ms[i] > noisy_ms:
                        f = NOISY
            else:
                ms[i] = 6.0 * sigma_v * sigma_v  # the healthy value, ready for lift-off
        found[i] = f
        if f != OK:
            showing += 1
        prev[i] = last[i]
        last[i] = v
        if seen[i] < 2:
            seen[i] += 1
    return showing


#: The check's constants and state as one record, for compiled callers (``check_record``):
#: ``consts`` [rail_hi, sigma_v, stuck_samples, alpha, noisy_ms, jump_v], then ``check``'s state
#: arrays and ``found``, and ``latched`` (the first fault of each sensor, kept until cleared).
CheckRecord = namedtuple("CheckRecord", ("consts", "last", "prev", "same", "ms", "seen",
                                         "found", "latched"))
RAIL_HI, SIGMA_V, STUCK_SAMPLES, ALPHA, NOISY_MS, JUMP_V = range(6)


@njit(cache=True)
def check_record(volts, flying, rec):
    """``check`` over the record ``rec``; True if a sensor shows a fault now that is not
    latched yet (``SensorCheck.latch_new`` names it)."""
    k = rec.consts
    if not check(volts, flying, k[RAIL_HI], k[SIGMA_V], int(k[STUCK_SAMPLES]), k[ALPHA],
                 k[NOISY_MS], k[JUMP_V], rec.last, rec.prev, rec.same, rec.ms, rec.seen,
                 rec.found):
        return False
    for i in range(rec.found.shape[0]):
        if rec.found[i] != OK and rec.latched[i] == OK:
            return True
    return False


class SensorCheck:
    """The checks of the module docstring for the sensors ``names``. ``rail_v`` - ``margin_v``
    is where a rail begins; ``sigma_v`` the chain's noise (0: no stuck and no noisy check: a
    plant simulated without noise repeats its outputs)."""

    def __init__(self, names: Sequence[str], rail_v: float, margin_v: float, sigma_v: float,
                 stuck_samples: int = 10, noisy_window: int = 32, noisy_factor: float = 4.0,
                 jump_v: float = 0.25) -> None:
        if not (sigma_v >= 0 and math.isfinite(sigma_v)):
            raise ValueError(f"sigma_v = {sigma_v!r} is invalid: allowed a finite number >= 0")
        if not stuck_samples >= 2:
            raise ValueError(f"stuck_samples = {stuck_samples!r} is invalid: allowed >= 2")
        if not (jump_v > 0 and noisy_factor > 1 and noisy_window >= 1):
            raise ValueError("jump_v > 0, noisy_factor > 1 and noisy_window >= 1 are required")
        self.names = tuple(names)
        n = len(self.names)
        self.rail_hi = float(rail_v - margin_v)
        self.sigma_v = float(sigma_v)
        self.stuck_samples = int(stuck_samples)
        self.alpha = 1.0 / noisy_window
        # healthy mean square 6 sigma^2; noisy_factor on the rms
        self.noisy_ms = noisy_factor ** 2 * 6.0 * sigma_v ** 2
        self.jump_v = float(jump_v)
        self.last = np.zeros(n)
        self.prev = np.zeros(n)
        self.same = np.zeros(n, dtype=np.int64)
        self.ms = np.full(n, 6.0 * sigma_v ** 2)
        self.seen = np.zeros(n, dtype=np.int64)
        self.found = np.zeros(n, dtype=np.int64)
        self.latched = np.zeros(n, dtype=np.int64)  # the first fault of each sensor, kept
        consts = np.array([self.rail_hi, self.sigma_v, self.stuck_samples, self.alpha,
                           self.noisy_ms, self.jump_v])
        #: the same arrays (changed in place only) with the constants, for compiled callers
        self.record = CheckRecord(consts, self.last, self.prev, self.same, self.ms, self.seen,
                                  self.found, self.latched)

    def update(self, volts: np.ndarray, flying: bool) -> List[Tuple[int, str]]:
        """Check one sample; the sensors found faulty now for the first time since ``clear``,
        as (index, kind)."""
        if not check(volts, flying, self.rail_hi, self.sigma_v, self.stuck_samples, self.alpha,
                     self.noisy_ms, self.jump_v, self.last, self.prev, self.same, self.ms,
                     self.seen, self.found):
            return []
        return self.latch_new()

    def latch_new(self) -> List[Tuple[int, str]]:
        """Latch what the last check found that was not latched yet; it, as (index, kind)."""
        new = []
        for i in np.nonzero(self.found)[0]:
            if not self.latched[i]:
                self.latched[i] = self.found[i]
                new.append((int(i), KINDS[self.found[i]]))
        return new

    @property
    def faulty(self) -> np.ndarray:
        """Indices of the sensors with a latched fault."""
        return np.nonzero(self.latched)[0]

    def describe(self, i: int) -> str:
        kind = KINDS[self.latched[i]] if self.latched[i] else KINDS[self.found[i]]
        what = {"rail": "at a rail (dead sensor or cable)",
                "stuck": f"stuck: the same output {self.stuck_samples} samples in a row",
                "noisy": "noisy: its noise far above the chain's sigma",
                "jump": f"jumped: a step beyond {self.jump_v:g} V in one period",
                "ok": "healthy"}[kind]
        return f"Hall sensor {self.names[i]} {what} ({self.last[i]:.4f} V)"

    def clear(self) -> None:
        """Forget the latched faults (a new lift-off checks afresh)."""
        self.latched[:] = OK
        self.same[:] = 0
