"""The plant node's cycle in compiled code: the held currents in, the next sample's Hall and
truth CDR bytes out, in one call (as maglev_control.node_cycle is the controller's).

The node stepped the plant, sensed, converted the voltages to a list, encoded them and the
pose (through Euler angles to a quaternion) in Python, one call each. ``step_and_sense`` does
the step (``plant.step``), the sensing (``plant.sense``, with the noise row the node draws
from the Hall array's seeded stream, in the same order as before) and writes both messages'
values into their buffers; ``sense_sample`` is the sensing alone (the first sample, and after
the body was put back on its stops). What it does not handle it hands back: a code other
than DONE (the node reports the divergence and resets the plant), and the injected sensor
faults, which the node applies to ``volts`` in Python when a fault is set (an event). The
stamp is the node's: simulated time in lockstep, the wall clock when it publishes in real
time. No rclpy.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from maglev_description.compiled import Bound
from maglev_ros import cdr_compiled
from maglev_sim import plant, rigid_body
from maglev_sim.plant import DONE


@njit(cache=True)
def sense_sample(x, pk, hk, noise, rot, gaps, volts, pose, pose7, hall, truth):
    """The sample at the state ``x``: the voltages [V] with the noise row ``noise`` into
    ``volts`` and the last bytes of ``hall`` (uint8, a message's head before them), the pose
    [x, y, z, roll, pitch, yaw] into ``pose`` and as position and quaternion into the last 56
    bytes of ``truth``."""
    plant.sense(x, pk, hk, noise, rot, gaps, volts)
    cdr_compiled.write_values(volts, hall)
    rigid_body.pose(x, rot, pose)
    cdr_compiled.write_pose(pose, pose7, truth)


@njit(cache=True)
def step_and_sense(x, pk, cmd, dist, n_sub, h, rot, geo, offsets, currents, wr, hk, noise,
                   gaps, volts, pose, pose7, hall, truth):
    """``plant.step`` with the currents ``cmd`` [A], then ``sense_sample`` of the new state;
    the step's code (DONE, or OFF_TABLE / DIVERGED: nothing is sensed)."""
    code = plant.step(x, pk, cmd, dist, n_sub, h, rot, geo, offsets, currents, wr)
    if code != DONE:
        return code
    sense_sample(x, pk, hk, noise, rot, gaps, volts, pose, pose7, hall, truth)
    return DONE


class PlantCycle:
    """The compiled cycle for a ``plant.Plant`` stepped by ``dt_s`` [s]: the sample's buffers,
    ``hall`` (the Hall message ``hall_head`` is the head of) and ``truth`` (a PoseStamped's CDR
    head, stamp zero, then the pose), ``volts`` and ``pose`` of the last sample sensed;
    ``currents_head``: the head of the delivered currents' message in the driver's layout."""

    def __init__(self, p: plant.Plant, dt_s: float, hall_head: bytes, truth_head: bytes,
                 currents_head: bytes) -> None:
        self.plant, self.dt_s = p, dt_s
        self.n_sub, self.h = plant.substeps(dt_s, p.config.max_substep_s)
        n = len(p.machine.sensors)
        self.volts, self.pose, self._pose7 = np.zeros(n), np.zeros(6), np.zeros(7)
        self._gaps, self._rot = np.zeros(n), np.zeros(9)
        self.hall = np.frombuffer(hall_head + bytes(8 * n), dtype=np.uint8).copy()
        self.truth = np.frombuffer(truth_head + bytes(56), dtype=np.uint8).copy()
        self._hk = p.hall.model.consts
        self._sense = Bound(sense_sample)
        self._step = Bound(step_and_sense)
        self._currents_head = np.frombuffer(bytes(currents_head), dtype=np.uint8).copy()
        self._currents = np.zeros(len(p.machine.coils))
        self._read = Bound(cdr_compiled.read_values)

    def read_currents(self, raw: bytes, reject_a: float):
        """The delivered currents [A] of a message's bytes in the driver's layout (a copy), or
        None: another layout, a non-finite value or one beyond ``reject_a``."""
        if self._read(np.frombuffer(raw, dtype=np.uint8), self._currents_head, reject_a,
                      self._currents):
            return self._currents.copy()
        return None

    def sense(self) -> None:
        """Sense the present state (the next noise row drawn)."""
        p = self.plant
        self._sense(p.x, p.consts, self._hk, p.hall.noise_v(), self._rot, self._gaps,
                    self.volts, self.pose, self._pose7, self.hall, self.truth)

    def step_and_sense(self, currents: np.ndarray) -> int:
        """Step with ``currents`` [A] (14, checked by the node: finite, within its reject
        limit), then sense; the step's code (DONE: the buffers hold the new sample)."""
        p = self.plant
        w = p.work
        code = self._step(p.x, p.consts, currents, p.disturbance, self.n_sub, self.h, w.rot,
                          w.geo, w.offsets, w.currents, w.wrench, self._hk, p.hall.noise_v(),
                          self._gaps, self.volts, self.pose, self._pose7, self.hall, self.truth)
        if code == DONE:
            p.time_s += self.dt_s
        return code

    def truth_bytes(self, sec: int, nanosec: int) -> bytes:
        """The truth message of the last sample, stamped ``sec``, ``nanosec``."""
        return cdr_compiled.stamped(self.truth, sec, nanosec)


def warm() -> None:
    """Compile (or load from numba's cache) what the plant node calls, before it joins the
    graph: ``plant.warm``, the cycle and the currents' reader with the node's argument types."""
    plant.warm()
    p = plant.Plant(config=plant.PlantConfig(noise=True))
    c = PlantCycle(p, 1e-3, bytes(4), bytes(16), bytes(4))
    c.sense()
    c.step_and_sense(p.trim_currents())
    c.truth_bytes(0, 0)
    c.read_currents(bytes(4 + 8 * len(p.machine.coils)), 2.0)
