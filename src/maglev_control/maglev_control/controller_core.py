"""The controller node's core: one Hall sample's cycle, from its values to the bytes of the
command and of the other messages, and what the node does on events (a sensor or a coil
found failed, a levitate or a land, a stale stream, a driver that left ``active``). No rclpy.

Every well-formed sample is answered, one command each (the lockstep loop stays one-to-one):
an unusable one with the efforts the loops hold; the stale check releases the coils when no
usable sample comes. The usual sample runs in one compiled call (``node_cycle``); a sample of
another layout, one that showed a new sensor fault, one with a failed sensor or the release
fade without samples go through ``Controller.cycle``. The node (``controller_node``) owns the
topics, the services, the timers and the parameters; ``log`` is its logger, ``problem(text)``
names a fault at ERROR in its status and ``report()`` publishes that status.
"""

from __future__ import annotations

import math
from typing import Callable, Dict, Optional, Sequence

import numpy as np

from maglev_control import estimation, node_cycle, supervision
from maglev_control.controller import Controller, ControllerStateError, Mode
from maglev_control.sensor_check import SensorCheck
from maglev_description.machine import AXIS_NAMES, COIL_NAMES

#: The modes in which the body flies (a failed sensor, coil or driver makes it land or fall).
FLYING = (Mode.LEVITATING, Mode.HOLDING, Mode.LANDING)


class ControllerCore:
    """The core (module docstring) of the controller ``c`` with its sensor check ``check``:
    ``hall_head`` the sample's layout and ``command`` the command's buffer (uint8, its head
    filled), ``pose_head`` a PoseStamped's head and ``efforts`` the efforts' buffer; ``counts``
    the node's counters; ``fault_landing_s`` per sensor the landing after it failed (the
    shortest of the failed ones applies), ``coil_landing_s`` after a coil failure that the
    coils left cannot carry; ``levitate_after`` the scripted lift-off's cycle (0: none);
    ``rate``: the stream's rate check before a lift-off (None: none)."""

    def __init__(self, c: Controller, check: SensorCheck, hall_head, command: np.ndarray,
                 pose_head: bytes, efforts: np.ndarray, counts: Dict[str, int], log,
                 problem: Callable[[str], None], report: Callable[[], None], *,
                 fault_landing_s: Sequence[float], coil_landing_s: float,
                 levitate_after: int = 0,
                 rate: Optional[supervision.LoopRate] = None) -> None:
        self.controller, self.check = c, check
        self.dt = c.config.period_s
        rail = float(c.estimator.chain_model.consts.rail)
        self.sample_to_command = node_cycle.SampleToCommand(c, check, hall_head, rail, command)
        self.outputs = node_cycle.CycleOutputs(pose_head, efforts)
        self.counts, self.log, self.problem, self.report = counts, log, problem, report
        self.fault_landing_s, self.coil_landing_s = list(fault_landing_s), coil_landing_s
        self.levitate_after, self.rate = levitate_after, rate
        self.compiled_cycles = 0  # cycles node_cycle ran whole (the others ran in Python)
        self.coil_faults: list = []  # the driver's texts since the last lift-off
        self.last_invalid_reason = ""
        self.last_limited: tuple = ()
        self.last_fault_logged = ""
        self.last_mode = c.mode
        self.last_sample_ns: Optional[int] = None  # the last usable sample's node time
        self._usable = self._sampled = False  # the last command's cycle

    # --- the cycle --------------------------------------------------------------------------
    def command_compiled(self) -> bytes:
        """The command for the sample ``sample_to_command.read`` took: in compiled code;
        what that hands back goes on in Python."""
        self._levitate_if_scripted()
        stc = self.sample_to_command
        code = stc(self.dt)
        if code == node_cycle.NEW_SENSOR_FAULT:  # checked: latched and named in Python
            return self.command(stc.volts.copy(), scripted=False, found=self.check.latch_new())
        self.compiled_cycles += 1
        self._usable, self._sampled = code == estimation.OK, True
        return stc.command_bytes()

    def command(self, volts: Optional[np.ndarray], scripted: bool = True, found=None) -> bytes:
        """The command for the sample ``volts`` [V] (None: a cycle without a sample, the
        release fade of a stale stream). ``found``: the sample's sensor check ran and found
        these (not run again)."""
        if scripted:
            self._levitate_if_scripted()
        c = self.controller
        if volts is None:
            c.update(None, self.dt)
            usable = False
        else:  # one compiled call: estimate, loops, allocation (results in c.state)
            if found is None:
                found = self.check.update(volts, c.clear_of_stops)
            if found:
                self.sensor_failed(found)
            if c.sensors_failed and c.mode is not Mode.IDLE:
                # on the stops the sensors' own outputs again: a sensor that recovered makes
                # the sample usable (levitate checks it afresh), one still failed says why not
                volts = c.substitute(volts)
            usable = c.cycle(volts, self.dt) == estimation.OK
        self._usable, self._sampled = usable, volts is not None
        return self.sample_to_command.command_of(c.state.currents)

    def after_command(self, now_ns: int):
        """The rest of the cycle once its command is out, at node time ``now_ns`` [ns]: the
        bytes of (pose or None, estimate or None, reference, efforts), and the counters. The
        pose only from a usable sample; the filter's estimate while the body flies too
        (predicted across a gap)."""
        c, usable, sampled = self.controller, self._usable, self._sampled
        cs, mode = c.state, c.mode
        out = self.outputs
        out.write(cs)
        pose = out.stamped(out.pose, now_ns) if usable else None
        estimate = (out.stamped(out.estimate, now_ns) if usable or mode is not Mode.IDLE
                    else None)
        if not usable and sampled:
            self.counts["invalid_estimates"] += 1
            self.last_invalid_reason = c.last_reason
        if True in cs.limited.tolist():  # (a numpy any() costs ten times this on 6 flags)
            self.counts["saturated_cycles"] += 1
            self.last_limited = tuple(a for a, f in zip(AXIS_NAMES, cs.limited) if f)
        if usable:
            self.last_sample_ns = now_ns  # the stale check counts usable samples only
        if sampled and self.rate is not None:
            # the rate of the sample stream, usable or not (a failed sensor on the stops makes
            # samples unusable, not late: the window must not span that stretch)
            self.rate.sample(now_ns * 1e-9)
        self.counts["cycles"] += 1
        if mode is not self.last_mode:
            self._mode_changed(mode, c.fault)
        return pose, estimate, out.stamped(out.reference, now_ns), out.efforts.tobytes()

    def _levitate_if_scripted(self) -> None:
        """``levitate_after``: levitate before that cycle (a cycle count, not a time, so
        lockstep runs repeat exactly)."""
        if self.levitate_after and self.counts["cycles"] == self.levitate_after:
            try:
                self.controller.levitate()
                self.log.info(f"levitating at cycle {self.levitate_after} "
                              "(levitate_after_cycles)")
            except ControllerStateError as err:
                self.log.error(f"levitate_after_cycles: {err}")

    def _mode_changed(self, mode: Mode, fault: str) -> None:
        if fault and fault != self.last_fault_logged:
            self.log.error(f"controller fault: {fault}; releasing the coils")
            self.last_fault_logged = fault
        self.log.info(f"mode: {self.last_mode.value} -> {mode.value}")
        self.last_mode = mode

    # --- faults found -------------------------------------------------------------------------
    def sensor_failed(self, found) -> None:
        """Sensors found faulty now: named at ERROR at once; while the body flies, their
        outputs are replaced by the model's (Controller.fail_sensors) and it lands, quickly if a
        lateral one failed."""
        c = self.controller
        flying = c.mode in FLYING
        for i, _ in found:
            self.counts["sensor_faults"] += 1
            text = self.check.describe(i)
            if flying:
                c.fail_sensors([i])
                duration = min(self.fault_landing_s[k] for k in np.nonzero(c.failed_sensors)[0])
                c.land(duration)
                text += (f": its output is replaced by the model's at the reference pose and "
                         f"the body lands over {duration:g} s")
            self.problem(text)
        self.report()

    def coils_failed(self, coils: Sequence[str], text: str) -> None:
        """The driver found the channels ``coils`` failed (its ``text``): named at ERROR; while
        the body flies the efforts go to the coils left (Controller.lose_coils), and if the
        hover then needs more than the current limit, or the coils left cannot act on every
        axis, the body lands."""
        c = self.controller
        self.counts["coil_faults"] += len(coils)
        if c.mode in FLYING and coils:
            try:
                hover = c.lose_coils(list(coils))
            except ValueError as err:
                hover, why = math.inf, str(err)
            else:
                why = f"the hover needs {hover:.2f} A"
            left = len(COIL_NAMES) - len(c.allocator.lost)
            if hover > c.config.current_limit_a:
                c.land(self.coil_landing_s)
                text += f": {why}, beyond the {c.config.current_limit_a:g} A limit: landing"
            else:
                text += f": the efforts now go to the {left} coils left ({why})"
        self.coil_faults.append(text)
        self.problem(text)
        self.report()

    def release(self, reason: str) -> bool:
        """Abort while the body flies (the efforts fade to zero); whether it did."""
        if self.controller.mode not in FLYING:
            return False
        self.controller.abort(reason)
        self.last_fault_logged = reason
        return True

    # --- the sequences ----------------------------------------------------------------------
    def why_not_levitate(self, now_s: float) -> str:
        """Why a lift-off from the stops is refused now ('' when it is not): a fault the last
        sample still shows, or samples that do not come at the control rate."""
        if self.controller.mode is not Mode.IDLE:
            return ""
        showing = np.nonzero(self.check.found)[0]
        if showing.size:
            return "; ".join(self.check.describe(int(i)) for i in showing)
        return self.rate.why_not(now_s) if self.rate is not None else ""

    def levitate(self) -> str:
        """Levitate (ControllerStateError when the controller refuses); what to answer. A new
        lift-off checks the sensors and coils afresh."""
        c = self.controller
        before = c.mode
        c.levitate()
        if before is Mode.IDLE:
            self.check.clear()
            self.coil_faults = []
            c.restore_coils()
        if before in (Mode.LEVITATING, Mode.HOLDING):
            return f"already {before.value}"
        return f"levitating: lift-off to the set-point over {c.config.levitate_duration_s:g} s"

    def land(self) -> str:
        """Land (a controlled descent onto the stops, then the coils fade); what to answer."""
        c = self.controller
        before = c.mode
        c.land()
        if before is Mode.IDLE:
            return "already idle: on the stops, coils off"
        if before in (Mode.LANDING, Mode.RELEASING):
            return f"already {before.value}"
        return f"landing over {c.config.land_duration_s:g} s, then the coils fade to zero"
