"""Command watchdog: when the controller falls silent, ramp the coil currents down to zero.

No ROS and no wall clock here: every method takes the time ``t_s`` [s] explicitly (the driver node
passes its clock), so the behaviour is deterministic and testable. Times must be finite and
monotonic (equal is fine); they are compared to 1 ns, the resolution of the ROS clock.

States::

    idle --feed()--> armed --(no feed for timeout_s, or trip())--> tripped --rearm()--> idle
                       |  ^
                       |  +--feed()--+
                       +-- (no feed for timeout_s, every current zero) --> idle

- ``idle`` (new, or after ``rearm``): no valid command seen yet; ``apply`` returns zeros and
  nothing can time out. Supervision starts with the first ``feed``.
- ``armed``: ``apply`` passes the commands through unchanged. No feed for ``timeout_s`` while
  every current last passed through is zero (the body is not levitated: the controller streams
  zeros) is not a fault: back to ``idle`` (outputs stay at zero, the next ``feed`` arms again),
  counted in ``zero_gaps`` with ``last_zero_gap``. With any current non-zero it trips.
- ``tripped``: latched. ``apply`` ramps linearly from the currents it last passed through to
  exactly 0 within ``ramp_down_s``, then returns zeros. Commands that come back (``feed``) do not
  clear the trip; only ``rearm`` does (the driver calls it on re-activation). ``tripped`` and
  ``reason`` report the error.

"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from maglev_description.validation import check, is_number

IDLE, ARMED, TRIPPED = "idle", "armed", "tripped"

#: Time comparisons are made to this resolution (ROS time is integer nanoseconds).
TIME_RESOLUTION_S = 1e-9


_check, _is_number = check, is_number


def _short_repr(value: object, limit: int = 240) -> str:
    """One-line repr of a command, cut at ``limit`` characters."""
    r = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    r = " ".join(r.split())
    return r if len(r) <= limit else r[:limit] + "..."


@dataclass(frozen=True)
class WatchdogConfig:
    """``timeout_s``: no valid command for this long trips the watchdog. ``ramp_down_s``: after a
    trip every current ramps linearly to zero within this (0: cut at once)."""

    timeout_s: float = 0.020
    ramp_down_s: float = 0.1

    def __post_init__(self) -> None:
        _check(_is_number(self.timeout_s) and math.isfinite(self.timeout_s)
               and self.timeout_s > 0, "watchdog.timeout_s", self.timeout_s,
               "must be a finite number > 0 [s]")
        _check(_is_number(self.ramp_down_s) and math.isfinite(self.ramp_down_s)
               and self.ramp_down_s >= 0, "watchdog.ramp_down_s", self.ramp_down_s,
               "must be a finite number >= 0 [s]")


class CommandWatchdog:
    """Supervises the command stream and shapes the currents actually sent (module docstring)."""

    def __init__(self, config: Optional[WatchdogConfig] = None) -> None:
        if config is None:
            config = WatchdogConfig()
        if not isinstance(config, WatchdogConfig):
            raise TypeError(f"config = {config!r} is invalid: must be a WatchdogConfig")
        self._config = config
        self._state = IDLE
        self._last_t = -math.inf
        self._last_feed_t: Optional[float] = None
        self._reason = ""
        self._trip_t: Optional[float] = None
        self._ramp_end_t = math.inf
        self._held: Optional[np.ndarray] = None  # the last commands passed through
        self.zero_gaps = 0
        self.last_zero_gap = ""

    # --- properties --------------------------------------------------------------------------

    @property
    def config(self) -> WatchdogConfig:
        return self._config

    @property
    def state(self) -> str:
        """``"idle"``, ``"armed"`` or ``"tripped"``."""
        return self._state

    @property
    def tripped(self) -> bool:
        return self._state == TRIPPED

    @property
    def reason(self) -> str:
        """Why it tripped; ``""`` unless tripped."""
        return self._reason

    @property
    def trip_time_s(self) -> Optional[float]:
        """When it tripped (the ramp starts here); None unless tripped."""
        return self._trip_t

    # --- time --------------------------------------------------------------------------------

    def _time(self, t_s: float) -> float:
        if type(t_s) is float and -math.inf < t_s < math.inf and t_s >= self._last_t:
            # the cycle's case, without the general checks below
            self._last_t = t_s
            return t_s
        _check(_is_number(t_s) and math.isfinite(t_s), "t_s", t_s, "must be a finite time [s]")
        t = float(t_s)
        _check(t >= self._last_t, "t_s", t_s,
               f"must be >= the last time seen, {self._last_t!r} s (times must be monotonic)")
        self._last_t = t
        return t

    def time_since_feed_s(self, t_s: float) -> float:
        """Seconds since the last ``feed`` (inf if never fed)."""
        t = self._time(t_s)
        return math.inf if self._last_feed_t is None else t - self._last_feed_t

    # --- supervision -------------------------------------------------------------------------

    def feed(self, t_s: float) -> None:
        """A valid command arrived at ``t_s``. Arms an idle watchdog; never clears a trip."""
        t = self._time(t_s)
        self._last_feed_t = t
        if self._state == IDLE:
            self._state = ARMED

    def check(self, t_s: float) -> bool:
        """Trip if armed and no feed for ``timeout_s``; returns ``tripped``."""
        t = self._time(t_s)
        if self._state == ARMED:
            silent = t - self._last_feed_t
            if silent >= self._config.timeout_s - TIME_RESOLUTION_S:
                held = self._held
                if held is None or not np.any(held):
                    # nothing energised: a gap in a stream of zeros is no fault
                    self._state = IDLE
                    self.zero_gaps += 1
                    self.last_zero_gap = (f"no valid command for {silent:.4f} s while every "
                                          f"current was 0 A, at t = {t:.4f} s")
                else:
                    self._latch(t, f"no valid command for {silent:.4f} s "
                                   f"(timeout_s = {self._config.timeout_s} s) at t = {t:.4f} s")
        return self._state == TRIPPED

    def trip(self, t_s: float, reason: str) -> None:
        """Trip now for another cause (e.g. an amplifier fault). The first reason is kept."""
        t = self._time(t_s)
        _check(isinstance(reason, str) and reason != "", "reason", reason,
               "must be a non-empty string")
        if self._state != TRIPPED:
            self._latch(t, reason)

    def _latch(self, t: float, reason: str) -> None:
        self._state = TRIPPED
        self._reason = reason
        self._trip_t = t
        self._ramp_end_t = t + self._config.ramp_down_s

    def ramp_over(self, t_s: float) -> bool:
        """Tripped, and the ramp to zero has ended at ``t_s``: ``apply`` returns zeros from
        here on (to the time resolution)."""
        return self._state == TRIPPED and t_s >= self._ramp_end_t - TIME_RESOLUTION_S

    def rearm(self, t_s: float) -> None:
        """Clear a trip (or reset an idle/armed watchdog) at ``t_s``: back to idle, outputs zero
        until the next ``feed``."""
        self._time(t_s)
        self._state = IDLE
        self._reason = ""
        self._trip_t = None
        self._ramp_end_t = math.inf
        self._held = None

    def apply(self, commands_a: Sequence[float], t_s: float) -> np.ndarray:
        """The currents to send at ``t_s`` for the wanted ``commands_a`` (a fresh array).

        Runs ``check(t_s)`` first. Armed: ``commands_a`` unchanged. Idle: zeros. Tripped:
        ``held * (t_trip + ramp_down_s - t) / ramp_down_s``, where ``held`` is what was last passed
        through (zeros if nothing was), exactly zero from ``t_trip + ramp_down_s`` on.
        ``commands_a`` must be a 1-D sequence of finite currents (ValueError otherwise).
        """
        try:
            cmd = np.array(commands_a, dtype=float)
        except (TypeError, ValueError):
            cmd = None
        # Builtin all/isfinite over the floats: a third of the cost of isfinite().all().
        if cmd is None or cmd.ndim != 1 or not all(map(math.isfinite, cmd.tolist())):
            raise ValueError(f"commands_a = {_short_repr(commands_a)} is invalid: must be a 1-D "
                             "sequence of finite currents [A]")
        self.check(t_s)
        t = self._last_t
        if self._state == ARMED:
            self._held = cmd.copy()
            return cmd
        if self._state == IDLE:
            cmd[:] = 0.0
            return cmd
        held = self._held
        if held is None:
            held = np.zeros_like(cmd)
        if cmd.shape != held.shape:
            raise ValueError(f"commands_a = {_short_repr(commands_a)} is invalid: must have "
                             f"{held.shape[0]} entries, as many as the currents held at the trip")
        remaining = self._ramp_end_t - t
        if remaining <= TIME_RESOLUTION_S:
            return np.zeros_like(held)
        return held * (remaining / self._config.ramp_down_s)


class TripResponse:
    """The driver's response to a trip of its watchdog, each step once and in order:
    ``to_report`` is True once, as soon as the watchdog has tripped (name the trip at ERROR);
    ``to_latch(t_s)`` once, when its ramp is over (switch the outputs off, so they are exactly
    0 A rather than the current loop's tail, and deactivate until activated again). ``reset``
    on activation, when the watchdog is re-armed."""

    def __init__(self) -> None:
        self.reported = False
        self.latched = False

    def to_report(self, watchdog: CommandWatchdog) -> bool:
        if watchdog.tripped and not self.reported:
            self.reported = True
            return True
        return False

    def to_latch(self, watchdog: CommandWatchdog, t_s: float) -> bool:
        if not self.latched and watchdog.ramp_over(t_s):
            self.latched = True
            return True
        return False

    def reset(self) -> None:
        self.reported = self.latched = False
