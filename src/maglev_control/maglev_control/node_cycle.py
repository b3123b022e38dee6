"""The controller node's cycle in one compiled call: a Hall sample's CDR bytes in, the
command's CDR bytes out.

The node's part of the 1 kHz chain was mostly Python between the numerics (BENCHMARKS.md, "Why
the loop was late"): reading the sample, the sensor check, the cycle and the command's bytes
were four calls with Python floats and arrays between them. ``sample_to_command`` does the same
in one: the values from the message's bytes, the sensor check (``sensor_check.check_record``),
the cycle (``controller.cycle``: estimate, loops, allocation) and the currents into the command's
bytes. It calls the functions the node's Python path calls; what it does not handle it hands
back as a code, and the node goes on in Python:

- ``REFUSED``: the bytes are not the expected layout, or a value is not finite or lies beyond
  the rails. Nothing has changed; the node reads the message as it always does (and refuses it
  with the reason).
- ``NEW_SENSOR_FAULT``: the sensor check found a sensor faulty for the first time. The check's
  state is updated and the voltages are in ``volts``; the node latches and names the fault,
  re-plans the estimate and runs the cycle in Python.

Otherwise it returns the estimate's code, as ``controller.cycle`` does. It applies while the
controller runs its compiled cycle and no sensor is failed (``SampleToCommand.applies``): with a
failed sensor the node substitutes its output first, in Python. No rclpy.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from maglev_control import controller, sensor_check
from maglev_description.compiled import Bound
from maglev_ros import cdr_compiled

#: Codes below the estimate's (which are >= 0).
REFUSED, NEW_SENSOR_FAULT = -1, -2


@njit(cache=True)
def sample_to_command(cs, ak, hk, plan, linear_only, check, raw, head, limit, volts, command,
                      dt):
    """One cycle from the sample's bytes ``raw`` (uint8; ``head`` the bytes before its values,
    ``limit`` [V] the rails) to the command's (``command``: uint8, its head filled); ``volts``
    receives the voltages. The state record ``cs`` and the check's record ``check`` are
    updated. Returns the estimate's code, or REFUSED / NEW_SENSOR_FAULT (module docstring)."""
    if not cdr_compiled.read_values(raw, head, limit, volts):
        return REFUSED
    if sensor_check.check_record(volts, controller.clear_of_stops(int(cs.scalars[controller.MODE])),
                                 check):
        return NEW_SENSOR_FAULT
    code = controller.cycle(cs, ak, hk, plan, linear_only, volts, dt)
    cdr_compiled.write_values(cs.currents, command)
    return code


class SampleToCommand:
    """``sample_to_command`` for a controller, its sensor check, the sample's layout (``head``,
    uint8) and the command's buffer (``command``: uint8, its head filled; ``command_bytes``
    after a call)."""

    def __init__(self, ctrl: controller.Controller, check: sensor_check.SensorCheck,
                 head: np.ndarray, limit_v: float, command: np.ndarray) -> None:
        self.controller = ctrl
        self.check = check
        self.head = np.ascontiguousarray(head, dtype=np.uint8)
        self.limit_v = float(limit_v)
        self.volts = np.zeros(len(check.names))
        self.command = command
        self._call = Bound(sample_to_command)

    def applies(self) -> bool:
        """Whether the compiled cycle handles the next sample: the controller runs its
        compiled cycle (six sensors) and no sensor is failed."""
        c = self.controller
        return c.compiled_cycle and not c.sensors_failed

    def __call__(self, raw: bytes, dt_s: float) -> int:
        """One cycle on the sample's bytes ``raw``; the code (module docstring). The
        controller notes an unusable sample's reason."""
        code = self._call(*self.controller.cycle_arguments(), self.check.record,
                          np.frombuffer(raw, dtype=np.uint8), self.head, self.limit_v,
                          self.volts, self.command, dt_s)
        if code >= 0:
            self.controller.note_cycle(code, self.volts)
        return code

    def command_bytes(self) -> bytes:
        """The command's CDR bytes the last cycle wrote."""
        return self.command.tobytes()


def warm() -> None:
    """Compile (or load from numba's cache) what the controller node calls, before it joins
    the graph: ``controller.warm`` and ``sample_to_command`` with the node's argument types."""
    controller.warm()
    c = controller.Controller()
    chain = c.estimator.chain_model
    check = sensor_check.SensorCheck(c.estimator.sensor_names, chain.consts.rail,
                                     chain.rail_margin_v, 1e-3)
    head = np.zeros(4, dtype=np.uint8)  # any layout: the types are what is compiled
    volts = c.estimator.voltages_from_pose(np.zeros(6))
    raw = head.tobytes() + volts.tobytes()
    stc = SampleToCommand(c, check, head, chain.consts.rail,
                          np.zeros(4 + 8 * len(c.state.currents), dtype=np.uint8))
    stc(raw, c.config.period_s)
