"""The driver's core: one command's cycle over the bank of amplifiers, from the command's bytes
to the answer's, and the state it keeps (no rclpy).

The last good command goes through the watchdog (``watchdog.CommandWatchdog``, its trip
reported and latched by ``watchdog.TripResponse``), the bank (``amplifier``) and the channel
check (``channel_check``); the answer is the delivered currents, made finite and clipped once
(``driver_cycle.clip_and_write``). The usual command on the simulated bank runs in compiled
code (``driver_cycle.CommandToAnswer``); a trip's ramp, a latched channel or a bank without a
record take the Python path. Times are the node's [s], re-based when the clock jumps back so
the watchdog's stay monotonic. The node (``driver_node``) owns the lifecycle, the parameters,
the timers and the publishes; ``log`` is its logger (``info``, ``warning``, ``error``) and
``on_trip()`` runs once when the watchdog trips.
"""

from __future__ import annotations

import math
from typing import Callable, Dict, Optional, Sequence

import numpy as np

from maglev_driver import driver_cycle
from maglev_driver.amplifier import AmplifierBank
from maglev_driver.channel_check import ChannelCheck
from maglev_driver.watchdog import CommandWatchdog, TripResponse

#: Upper bound of the time step given to ``bank.advance`` [s].
MAX_DT_S = 0.1
#: Diagnostic levels (diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR = 0, 1, 2


class DriverCore:
    """The cycle of a driver of the channels ``coil_names`` (module docstring): ``head`` the
    command's CDR layout and ``answer`` the answer's buffer (uint8, its head filled)."""

    def __init__(self, coil_names: Sequence[str], head: np.ndarray, answer: np.ndarray, log,
                 on_trip: Callable[[], None]) -> None:
        self.n = len(coil_names)
        self.compiled = driver_cycle.CommandToAnswer(head, answer, self.n)
        self.zero_bytes = self.compiled.answer_of(np.zeros(self.n), 1.0)
        self.log, self.on_trip = log, on_trip
        self.channel_check = ChannelCheck(coil_names)
        self.trip_response = TripResponse()
        self.bank: Optional[AmplifierBank] = None
        self.watchdog: Optional[CommandWatchdog] = None
        self.active = False
        self.limit_a = 1.0
        self.command = np.zeros(self.n)  # the last good command [A]
        self.values: Optional[np.ndarray] = None  # the command read, until its cycle
        self.t_last, self.t_offset = -math.inf, 0.0
        self.t_advance: Optional[float] = None  # the bank's last advance [s]
        self.t_msg: Optional[float] = None  # the last good command message [s]
        self.deactivate_after_trip = False  # the trip's ramp is over: the node deactivates
        self.zero_gaps_logged = 0
        self.compiled_cycles = 0  # commands answered by the compiled call
        self.nonfinite_outputs = 0
        self.delivered_max = self.delivered_peak = 0.0

    # --- the node's lifecycle ---------------------------------------------------------------
    def configure(self, bank: AmplifierBank, watchdog: CommandWatchdog, limit_a: float) -> None:
        self.bank, self.watchdog, self.limit_a = bank, watchdog, limit_a
        self.command = np.zeros(self.n)
        self.t_advance = None
        self.zero_gaps_logged = 0

    def activate(self, t: float) -> None:
        self.watchdog.rearm(t)
        self.command = np.zeros(self.n)
        self.trip_response.reset()
        self.active = True

    def close(self) -> None:
        self.active = False
        self.bank = self.watchdog = None
        self.t_advance = None

    # --- time ---------------------------------------------------------------------------------
    def now(self, ns: int) -> float:
        """The node time [s] of a clock reading ``ns`` [ns], never going back."""
        t = ns * 1e-9 + self.t_offset
        if t < self.t_last:  # the clock jumped back (sim restart): continue from where we were
            self.t_offset += self.t_last - t
            t = self.t_last
        self.t_last = t
        return t

    def advance_dt(self, t: float) -> float:
        """The step [s] the bank advances by to reach ``t`` (at most MAX_DT_S); taken."""
        dt = 0.0 if self.t_advance is None else min(max(t - self.t_advance, 0.0), MAX_DT_S)
        self.t_advance = t
        return dt

    # --- one command ----------------------------------------------------------------------------
    def read(self, raw: bytes, reject_a: float) -> bool:
        """The command's values when ``raw`` has the controller's layout and every value lies
        within +-reject_a [A] (kept for ``cycle``); False otherwise (the node reads it in
        Python and says why)."""
        self.values = self.compiled.read(raw, reject_a)
        return self.values is not None

    def cycle(self, t: float):
        """The cycle of the command read, at node time ``t`` [s]: (the answer's bytes, the
        channels found failed now)."""
        self.t_msg = t  # the node's timer stays silent while good commands flow
        if not self.active:
            self.idle(t)
            return self.answer(None), []
        self.command = self.values
        self.watchdog.feed(t)
        bank, check = self.bank, self.channel_check
        if bank.record is None or check.any_latched:
            out = self.drive(t)
            return self.answer(out), self.check_channels(out)
        out = self.watchdog_output(t)
        if self.watchdog.tripped:
            out = self._write_and_advance(out, t)
            return self.answer(out), self.check_channels(out)
        fast = self.compiled
        code = fast.drive(bank, check, out, self.advance_dt(t), self.limit_a)
        if code == driver_cycle.ANSWERED:
            self.compiled_cycles += 1
            self._count(fast.info)
            return fast.answer_bytes(), []
        if code == driver_cycle.OVER_TEMPERATURE:  # as bank.advance does
            bank.over_temperature(int(fast.info[driver_cycle.HOT]))
            out = bank.read()
            return self.answer(out), self.check_channels(out)
        out = bank.read()  # CHANNEL_FAULT: checked, latched here
        return self.answer(out), check.latch_new(bank.command, out)

    def tick(self, t: float) -> bytes:
        """The node's timer while commands are missing: the watchdog judges, the bank advances
        (inactive: it cools); the answer's bytes."""
        if not self.active:
            self.idle(t)
            return self.answer(None)
        return self.answer(self.drive(t))

    def answer(self, out: Optional[np.ndarray]) -> bytes:
        """The answer's bytes for the delivered currents ``out`` (None: outputs off)."""
        if out is None:
            self.delivered_max = 0.0
            return self.zero_bytes
        data = self.compiled.answer_of(out, self.limit_a)
        self._count(self.compiled.info)
        return data

    def _count(self, info: np.ndarray) -> None:
        self.nonfinite_outputs += int(info[driver_cycle.NONFINITE])
        m = self.delivered_max = float(info[driver_cycle.DELIVERED_MAX])
        if m > self.delivered_peak:
            self.delivered_peak = m

    def check_channels(self, out: Optional[np.ndarray]) -> list:
        """The channels that deliver off their accepted command (channel_check), while the
        amplifiers drive and the watchdog passes the commands through."""
        bank, wd = self.bank, self.watchdog
        if out is None or wd is None or wd.tripped or not self.active:
            return []
        accepted = getattr(bank, "command", None)
        if accepted is None:
            return []
        if self.channel_check.any_latched and not accepted.any():
            self.channel_check.clear()  # every coil at rest (the body landed): check afresh
        return self.channel_check.update(accepted, out)

    def drive(self, t: float) -> np.ndarray:
        """Active: the last good command through the watchdog and the bank; the delivered
        currents."""
        return self._write_and_advance(self.watchdog_output(t), t)

    def _write_and_advance(self, out: np.ndarray, t: float) -> np.ndarray:
        bank = self.bank
        bank.write(out)
        bank.advance(self.advance_dt(t))
        return bank.read()

    def watchdog_output(self, t: float) -> np.ndarray:
        """The last good command through the watchdog at ``t``; a trip's report and latch."""
        wd = self.watchdog
        out = wd.apply(self.command, t)
        if wd.zero_gaps != self.zero_gaps_logged:
            self.zero_gaps_logged = wd.zero_gaps
            self.log.info(f"{wd.last_zero_gap}: not a fault (nothing energised); the outputs "
                          "stay at 0 A and the next command arms the watchdog")
        if wd.tripped:
            if self.trip_response.to_report(wd):
                self.on_trip()
            if self.trip_response.to_latch(wd, t):
                # The ramp is over: switch the outputs off, so they are exactly 0 A (not the
                # current loop's exponential tail) until deactivate + activate.
                self.bank.disable()
                self.log.warning("watchdog ramp finished: amplifier outputs disabled; the "
                                 "driver deactivates itself until activated again")
                # the lifecycle state tells everyone (the controller refuses to levitate with
                # an inactive driver); activate clears the trip
                self.deactivate_after_trip = True
        return out

    def idle(self, t: float) -> None:
        """Inactive: outputs off; the (open) bank still advances, so the coils cool."""
        if self.bank is not None:
            self.bank.advance(self.advance_dt(t))

    def trip(self, t: float, reason: str) -> None:
        """Trip the watchdog (latched) and switch the outputs off: an internal error."""
        if self.active and self.watchdog is not None:
            self.watchdog.trip(t, reason)
            if self.trip_response.to_report(self.watchdog):
                self.on_trip()
        if self.bank is not None and self.active:
            self.bank.disable()

    def status(self, level: int, message: str, t: float):
        """The amplifiers' and the watchdog's part of the node's status at ``t`` [s]: (level,
        message, values), from the node's ``level`` and ``message`` (diagnostic levels 0 OK,
        1 WARN, 2 ERROR). Also the 1 Hz health check: a latched amplifier fault trips the
        watchdog (latched)."""
        bank, wd = self.bank, self.watchdog
        values: Dict[str, object] = {}
        if bank is not None:
            h = bank.health()
            temps = h.temperatures_c
            hot = max(range(len(temps)), key=temps.__getitem__) if temps else 0
            limited = [n for n, lim in zip(bank.coil_names, h.limited) if lim]
            values.update({
                "amplifier_state": h.state, "amplifier_enabled": h.enabled,
                "amplifier_fault": h.fault,
                "max_temperature_c": f"{temps[hot]:.1f}" if temps else "",
                "hottest_coil": bank.coil_names[hot] if temps else "",
                "limited_channels": " ".join(limited)})
            if h.fault and self.active and wd is not None and not wd.tripped:
                wd.trip(t, f"amplifier fault: {h.fault}")
            if h.fault:
                level, message = ERROR, f"amplifier fault: {h.fault}"
            elif limited and level < WARN:
                level, message = WARN, f"{message}; current limit reached on {' '.join(limited)}"
        else:
            values.update({"amplifier_state": "closed", "amplifier_enabled": False,
                           "amplifier_fault": "", "max_temperature_c": "", "hottest_coil": "",
                           "limited_channels": ""})
        values["watchdog_state"] = wd.state if wd is not None else ""
        values["watchdog_reason"] = wd.reason if wd is not None else ""
        values["zero_command_gaps"] = wd.zero_gaps if wd is not None else 0
        values["last_zero_command_gap"] = wd.last_zero_gap if wd is not None else ""
        if wd is not None and wd.tripped:
            if self.trip_response.to_report(wd):
                self.log.error(f"watchdog tripped: {wd.reason}; outputs off until deactivate "
                               "+ activate")
            level = ERROR
            message = (f"watchdog tripped: {wd.reason}; outputs latched at 0 A until the driver "
                       "is deactivated and activated again")
        return level, message, values
