"""The controller node's cycle in compiled code: a Hall sample's CDR bytes in, the command's
CDR bytes out.

The node's part of the 1 kHz chain was mostly Python between the numerics: reading the sample,
the sensor check, the cycle and the command's bytes were four calls with Python floats and
arrays between them. Here they are two:
``SampleToCommand.read`` reads and checks the values from the message's bytes
(``cdr_compiled.read_values``: the plant's layout, every value finite and within the rails), first,
as the node's Python path reads a message before anything else; then, after the node's checks
of the sample (a duplicate, its clock, a command subscriber), ``sample_to_command`` runs the
sensor check (``sensor_check.check_record``), the cycle (``controller.cycle``: estimate, loops,
allocation) and writes the currents into the command's bytes. It calls the functions the node's
Python path calls; what it does not handle it hands back:

- ``read`` False: not the layout, or a value not finite or beyond the rails. The node reads the
  message as it always does (and refuses it with the reason).
- ``NEW_SENSOR_FAULT``: the sensor check found a sensor faulty for the first time. The check's
  state is updated, nothing else; the node latches and names the fault (while the body flies,
  the controller re-plans the estimate without it and lands) and runs the cycle in Python on
  ``volts``.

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

#: A code below the estimate's (which are >= 0).
NEW_SENSOR_FAULT = -1


@njit(cache=True)
def sample_to_command(cs, ak, hk, plan, linear_only, check, volts, command, dt):
    """One cycle from the sample's voltages ``volts`` [V] (read by ``read_values``) to the
    command's bytes (``command``: uint8, its head filled). The state record ``cs`` and the
    check's record ``check`` are updated. Returns the estimate's code, or NEW_SENSOR_FAULT
    (module docstring)."""
    if sensor_check.check_record(volts, controller.clear_of_stops(int(cs.scalars[controller.MODE])),
                                 check):
        return NEW_SENSOR_FAULT
    code = controller.cycle(cs, ak, hk, plan, linear_only, volts, dt)
    cdr_compiled.write_values(cs.currents, command)
    return code


@njit(cache=True)
def write_outputs(pose, estimate, reference, applied, scratch, pose_buf, estimate_buf,
                  reference_buf, efforts_buf):
    """The cycle's other messages' values: the pose, the estimate and the reference into their
    PoseStamped buffers, the applied efforts into the efforts' buffer (uint8, heads filled)."""
    cdr_compiled.write_pose(pose, scratch, pose_buf)
    cdr_compiled.write_pose(estimate, scratch, estimate_buf)
    cdr_compiled.write_pose(reference, scratch, reference_buf)
    cdr_compiled.write_values(applied, efforts_buf)


class CycleOutputs:
    """The buffers of a cycle's other messages (``pose``, ``estimate``, ``reference``:
    PoseStamped; ``efforts``: the efforts' array), written in one compiled call after each
    cycle, whichever path ran it (``cdr_compiled.stamped`` gives a pose's bytes, stamped)."""

    def __init__(self, pose_head: bytes, efforts: np.ndarray) -> None:
        def pose_buffer():
            return np.frombuffer(pose_head + bytes(56), dtype=np.uint8).copy()
        self.pose, self.estimate, self.reference = pose_buffer(), pose_buffer(), pose_buffer()
        self.efforts = efforts
        self._scratch = np.zeros(7)
        self._write = Bound(write_outputs)

    def write(self, cs) -> None:
        """Write the state record ``cs``'s pose, estimate, reference and applied efforts."""
        self._write(cs.pose, cs.estimate, cs.reference, cs.applied, self._scratch, self.pose,
                    self.estimate, self.reference, self.efforts)

    def stamped(self, buffer: np.ndarray, t_ns: int) -> bytes:
        """The bytes of one of the poses written (``pose``, ``estimate``, ``reference``),
        stamped ``t_ns`` [ns]."""
        sec, nsec = divmod(t_ns, 1_000_000_000)
        return cdr_compiled.stamped(buffer, sec, nsec)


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
        self._read = Bound(cdr_compiled.read_values)
        self._write = Bound(cdr_compiled.write_values)
        self._call = Bound(sample_to_command)

    def applies(self) -> bool:
        """Whether the compiled cycle handles the next sample: the controller runs its
        compiled cycle (six sensors) and no sensor is failed."""
        c = self.controller
        return c.compiled_cycle and not c.sensors_failed

    def read(self, raw: bytes) -> bool:
        """Read the sample's bytes ``raw`` into ``volts``; False when they are not the layout
        or a value is not finite or beyond the rails (``volts`` then holds nothing usable)."""
        return self._read(np.frombuffer(raw, dtype=np.uint8), self.head, self.limit_v,
                          self.volts)

    def __call__(self, dt_s: float) -> int:
        """One cycle on the voltages ``read`` took; the code (module docstring). The
        controller notes an unusable sample's reason."""
        code = self._call(*self.controller.cycle_arguments(), self.check.record, self.volts,
                          self.command, dt_s)
        if code >= 0:
            self.controller.note_cycle(code, self.volts)
        return code

    def command_bytes(self) -> bytes:
        """The command's CDR bytes the last cycle wrote."""
        return self.command.tobytes()

    def command_of(self, currents: np.ndarray) -> bytes:
        """The command's CDR bytes for ``currents`` [A] (a cycle the compiled call did not
        run: another layout, a failed sensor, the release fade without samples)."""
        self._write(np.ascontiguousarray(currents, dtype=np.float64), self.command)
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
    stc.read(raw)
    stc(c.config.period_s)
    stc.command_of(c.state.currents)
    out = CycleOutputs(bytes(16), np.zeros(4 + 8 * len(c.state.applied), dtype=np.uint8))
    out.write(c.state)
    cdr_compiled.stamped(out.pose, 0, 0)
