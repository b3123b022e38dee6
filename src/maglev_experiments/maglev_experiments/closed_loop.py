"""The closed loop without ROS: nonlinear plant, Hall noise, controller, amplifier bank at a fixed
rate with one sample of computation delay (the command computed from the sample at t_k acts from
t_(k+1)), as the ROS graph runs it. Usable from Python and by ``maglev reproduce``.

``ClosedLoop.run(seconds)`` advances and records; ``step_response`` is the Fig. 15 experiment
(its figures: ``maglev_experiments.step_metrics``).

A cycle is the plant's, the controller's and the amplifiers' own compiled functions on their
objects' state (the same the three nodes call): ``cycle`` runs one from Python, ``run_cycles``
many in one compiled loop (``run`` and ``land`` use it; ``compiled=False``, a redundant sensor
layout or an ``until`` callback take ``cycle``). The noise stream is the plant's, drawn
beforehand for the cycles asked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

import numpy as np
from numba import njit

from maglev_control import controller as control
from maglev_control import estimation
from maglev_control.controller import Controller, ControllerConfig, Mode
from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine
from maglev_driver import amplifier
from maglev_driver.amplifier import AmplifierConfig, SimulatedAmplifierBank
from maglev_experiments.step_metrics import STEP_SIZES, step_metrics
from maglev_sim import plant as physics
from maglev_sim import rigid_body
from maglev_sim.plant import Plant, PlantConfig

#: Why ``run_cycles`` stopped.
DONE, STOPPED_IDLE, OFF_TABLE, DIVERGED = 0, 1, 2, 3


@dataclass
class Record:
    """Time series of a run (one row per control cycle)."""

    t: List[float] = field(default_factory=list)
    truth: List[np.ndarray] = field(default_factory=list)
    estimate: List[np.ndarray] = field(default_factory=list)
    reference: List[np.ndarray] = field(default_factory=list)
    command_a: List[np.ndarray] = field(default_factory=list)
    delivered_a: List[np.ndarray] = field(default_factory=list)
    efforts_a: List[np.ndarray] = field(default_factory=list)
    mode: List[str] = field(default_factory=list)
    #: the model-based filter's estimate (under either law), and which axes the allocation's
    #: saturation policy limited
    filtered: List[np.ndarray] = field(default_factory=list)
    limited: List[np.ndarray] = field(default_factory=list)

    def arrays(self) -> Dict[str, np.ndarray]:
        return {k: np.array(getattr(self, k)) for k in
                ("t", "truth", "estimate", "reference", "command_a", "delivered_a", "efforts_a",
                 "filtered", "limited")}


@njit(cache=True)
def _due(pending, queue, inject, c, out):
    """The command the amplifiers take at cycle c (into out): the one computed ``1 +
    len(queue)`` cycles ago (the oldest in the queue, which then takes ``pending``), plus the
    injection's row c if there is one."""
    nq = queue.shape[0]
    if nq == 0:
        out[:] = pending
    else:
        out[:] = queue[0]
        for r in range(nq - 1):
            queue[r] = queue[r + 1]
        queue[nq - 1] = pending
    if c < inject.shape[0]:
        for k in range(out.shape[0]):
            out[k] += inject[c, k]


@njit(cache=True)
def run_cycles(n, dt, stop_on_idle, pk, dist, n_sub, h, x, rot, geo, offsets, currents, wr, hk, mk,
               driving, amp_command, amp_limited, amp_current, amp_rise, amp_fault, amp_held, cs,
               ak, hk_inverse, plan, linear_only, pending, queue, inject, noise, time_s, maxima,
               status, bad_volts, rec_t, rec_truth, rec_estimate, rec_reference, rec_command,
               rec_delivered, rec_efforts, rec_mode, rec_filtered, rec_limited):
    """Up to n cycles of ``ClosedLoop.cycle`` (noise row c for cycle c), each recorded; every
    state array is updated in place. ``queue`` holds the commands of the extra periods of delay
    (none: the loop's one), ``inject`` currents added at the amplifiers' input per cycle (rows
    beyond its length: none). ``time_s`` and ``maxima`` (the largest |command| and |delivered
    current|) are one- and two-element arrays; ``status`` gets the channel of an
    over-temperature fault (status[0]; the bank is then off) and the code of the last sample
    that gave no pose (status[1]; the sample in ``bad_volts``). Returns (cycles done, reason):
    DONE, STOPPED_IDLE (``stop_on_idle``: after the cycle that reached idle), or the plant's
    OFF_TABLE / DIVERGED (that cycle not done)."""
    n_sensors = noise.shape[1]
    gaps = np.empty(n_sensors)
    volts = np.empty(n_sensors)
    truth = np.empty(6)
    due = np.empty(pending.shape[0])
    for c in range(n):
        physics.sense(x, pk, hk, noise[c], rot, gaps, volts)
        _due(pending, queue, inject, c, due)
        amplifier.clamp(mk, due, amp_command, amp_limited)
        k = amplifier.advance_bank(mk, driving, amp_command, amp_current, amp_rise, dt,
                                   amp_fault, amp_held)
        if k >= 0:
            status[0] = k
            driving = False
        code = physics.step(x, pk, amp_current, dist, n_sub, h, rot, geo, offsets, currents, wr)
        if code == physics.OFF_TABLE:
            return c, OFF_TABLE
        if code == physics.DIVERGED:
            return c, DIVERGED
        est = control.cycle(cs, ak, hk_inverse, plan, linear_only, volts, dt)
        if est != estimation.OK:
            status[1] = est
            bad_volts[:] = volts
        pending[:] = cs.currents
        time_s[0] += dt
        for v in cs.currents:
            maxima[0] = max(maxima[0], abs(v))
        for v in amp_current:
            maxima[1] = max(maxima[1], abs(v))
        rigid_body.pose(x, rot, truth)
        rec_t[c] = time_s[0]
        rec_truth[c] = truth
        if est == estimation.OK:
            rec_estimate[c] = cs.pose
        else:
            rec_estimate[c] = np.nan
        rec_reference[c] = cs.reference
        rec_command[c] = cs.currents
        rec_delivered[c] = amp_current
        rec_efforts[c] = cs.applied
        rec_mode[c] = int(cs.scalars[control.MODE])
        rec_filtered[c] = cs.estimate
        rec_limited[c] = cs.limited
        if stop_on_idle and int(cs.scalars[control.MODE]) == control.IDLE:
            return c + 1, STOPPED_IDLE
    return n, DONE


class ClosedLoop:
    """Plant + Hall chain + controller + amplifiers, stepped at the controller's rate.

    ``plant_machine``: the machine the plant simulates when it differs from the one the
    controller was made for (``machine``; a robustness case); ``delay_samples``: the periods
    from a sample to the command's effect (1, the loop's; more: a slower computation).
    ``injection``: None, or a function of the cycle index array giving the currents [A] (one
    row of 14 per cycle) added at the amplifiers' input (a test signal at the plant input)."""

    #: largest number of cycles per compiled call (the record buffers)
    CHUNK = 20000

    def __init__(self, machine: Machine = DEFAULT, plant_config: PlantConfig = PlantConfig(),
                 controller_config: ControllerConfig = ControllerConfig(),
                 amplifier_config: Optional[AmplifierConfig] = None, compiled: bool = True,
                 plant_machine: Optional[Machine] = None, delay_samples: int = 1,
                 injection: Optional[Callable[[np.ndarray], np.ndarray]] = None):
        if not (isinstance(delay_samples, int) and not isinstance(delay_samples, bool)
                and delay_samples >= 1):
            raise ValueError(f"delay_samples = {delay_samples!r} is invalid: allowed integers "
                             ">= 1")
        self.plant = Plant(plant_machine or machine, plant_config)
        self.controller = Controller(controller_config, machine)
        self._queue = np.zeros((delay_samples - 1, len(machine.coils)))
        self.injection = injection
        self.cycles = 0  # cycles run (the injection's index)
        self.amplifiers = SimulatedAmplifierBank(amplifier_config or AmplifierConfig())
        self.amplifiers.open()
        self.amplifiers.enable()
        self.dt_s = controller_config.period_s
        self._pending = np.zeros(len(machine.coils))
        self.record = Record()
        self.time_s = 0.0
        self.max_abs_command_a = 0.0
        self.max_abs_delivered_a = 0.0
        if not isinstance(compiled, bool):
            raise ValueError(f"compiled = {compiled!r} is invalid: must be True or False")
        self.compiled = compiled
        #: cycles taken by the compiled loop, by ``cycle``
        self.compiled_cycles = 0
        self.python_cycles = 0

    def cycle(self) -> None:
        """Sample, apply the previous command for one period, compute the next command."""
        volts = self.plant.hall_voltages()
        due = np.empty(len(self._pending))
        _due(np.asarray(self._pending, dtype=float), self._queue, self._inject_rows(1), 0, due)
        self.cycles += 1
        self.amplifiers.write(due)
        self.amplifiers.advance(self.dt_s)
        delivered = self.amplifiers.read()
        self.plant.step(delivered, self.dt_s)
        out = self.controller.update(volts, self.dt_s)
        self._pending = out.currents_a
        self.time_s += self.dt_s
        self.max_abs_command_a = max(self.max_abs_command_a, float(np.abs(out.currents_a).max()))
        self.max_abs_delivered_a = max(self.max_abs_delivered_a, float(np.abs(delivered).max()))
        r = self.record
        r.t.append(self.time_s)
        r.truth.append(self.plant.pose())
        r.estimate.append(out.estimate.pose)
        r.reference.append(out.reference)
        r.command_a.append(out.currents_a)
        r.delivered_a.append(delivered)
        r.efforts_a.append(out.efforts_a)
        r.mode.append(out.mode.value)
        r.filtered.append(self.controller.estimate)
        r.limited.append(self.controller.state.limited.copy())
        self.python_cycles += 1

    def _inject_rows(self, n: int) -> np.ndarray:
        """The injection's rows for the next n cycles (none without an injection)."""
        if self.injection is None:
            return np.zeros((0, len(self._pending)))
        rows = np.asarray(self.injection(np.arange(self.cycles, self.cycles + n)), dtype=float)
        if rows.shape != (n, len(self._pending)) or not np.all(np.isfinite(rows)):
            raise ValueError(f"injection gave {rows.shape}: must be ({n}, "
                             f"{len(self._pending)}) finite currents")
        return rows

    def run(self, seconds: float, until: Optional[Callable[["ClosedLoop"], bool]] = None) -> None:
        """Advance by ``seconds`` (whole cycles), or until ``until(loop)`` is true after a cycle
        (that run goes cycle by cycle: the callback sees every one)."""
        n = int(round(seconds / self.dt_s))
        if until is not None or not self._loop_compiles():
            for _ in range(n):
                self.cycle()
                if until is not None and until(self):
                    return
            return
        self._run_compiled(n, stop_on_idle=False)

    def _loop_compiles(self) -> bool:
        """The compiled loop covers this one: the compiled cycle's six sensors, a simulated
        bank that is open, the nonlinear plant, and none of the methods the loop stands for
        replaced on an instance (a patched ``plant.step`` must run)."""
        patched = any(name in vars(obj) for obj, names in (
            (self.plant, ("step", "hall_voltages")), (self.controller, ("update", "cycle")),
            (self.amplifiers, ("write", "advance", "read"))) for name in names)
        return (self.compiled and not patched and self.controller.compiled_cycle
                and type(self.plant) is Plant and type(self.amplifiers) is SimulatedAmplifierBank
                and self.amplifiers.state != amplifier.CLOSED)

    def _run_compiled(self, n: int, stop_on_idle: bool) -> None:
        done = 0
        while done < n:
            k, reason = self._compiled_chunk(min(n - done, self.CHUNK), stop_on_idle)
            done += k
            if reason == STOPPED_IDLE:
                return

    def _compiled_chunk(self, n: int, stop_on_idle: bool):
        plant, ctrl, bank = self.plant, self.controller, self.amplifiers
        hall = plant.hall
        rng_state = hall.generator.bit_generator.state
        noise = hall.noise_rows(n)
        nc = len(self._pending)
        rec = (np.empty(n), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)),
               np.empty((n, nc)), np.empty((n, nc)), np.empty((n, 6)), np.empty(n, np.int64),
               np.empty((n, 6)), np.empty((n, 6), dtype=np.bool_))
        inject = self._inject_rows(n)
        time_s = np.array([self.time_s])
        maxima = np.array([self.max_abs_command_a, self.max_abs_delivered_a])
        status = np.array([-1, estimation.OK], dtype=np.int64)
        bad_volts = np.zeros(noise.shape[1])
        sub, h = physics.substeps(self.dt_s, plant.config.max_substep_s)
        w = plant.work
        est = ctrl.estimator
        pending = np.array(self._pending, dtype=float)
        k, reason = run_cycles(
            n, self.dt_s, stop_on_idle, plant.consts, plant.disturbance, sub, h, plant.x, w.rot,
            w.geo, w.offsets,
            w.currents, w.wrench, hall.model.consts, bank.consts, bank.driving, bank.command,
            bank.limited, bank.current, bank.rise, bank.fault, bank.held, ctrl.state, ctrl.allocator.consts,
            est.chain_model.consts, est.plan, est.method == "linear", pending, self._queue,
            inject, noise, time_s, maxima, status, bad_volts, *rec)
        consumed = k + (1 if reason in (OFF_TABLE, DIVERGED) else 0)
        if consumed < n:  # the noise of the cycles not taken goes back to the generator
            hall.generator.bit_generator.state = rng_state
            hall.noise_rows(consumed)
        if status[0] >= 0:
            bank.over_temperature(int(status[0]))
        if status[1] != estimation.OK:
            ctrl.note_unusable(int(status[1]), bad_volts)
        self._pending = pending
        plant.time_s += k * self.dt_s
        self.time_s = float(time_s[0])
        self.max_abs_command_a, self.max_abs_delivered_a = float(maxima[0]), float(maxima[1])
        self.compiled_cycles += k
        self.cycles += k
        r = self.record
        t, truth, estimate, ref, command, delivered, eff, mode, filtered, limited = (
            a[:k] for a in rec)
        r.t.extend(t.tolist())
        for lst, arr in ((r.truth, truth), (r.estimate, estimate), (r.reference, ref),
                         (r.command_a, command), (r.delivered_a, delivered),
                         (r.efforts_a, eff), (r.filtered, filtered), (r.limited, limited)):
            lst.extend(arr)
        r.mode.extend(control.MODES[m].value for m in mode.tolist())
        if reason in (OFF_TABLE, DIVERGED):
            raise plant.divergence(physics.OFF_TABLE if reason == OFF_TABLE
                                   else physics.DIVERGED)
        return k, reason

    def levitate(self, settle_s: float = 0.5) -> None:
        """From rest on the stops: a first sample, levitate, lift, then settle at the set-point."""
        self.cycle()
        self.controller.levitate()
        self.run(self.controller.config.levitate_duration_s + settle_s)
        if self.controller.mode != Mode.HOLDING:
            raise RuntimeError(f"levitation did not complete: mode {self.controller.mode.value}")

    def land(self, timeout_s: float = 2.0) -> None:
        """Descend onto the stops and release; returns once idle or after ``timeout_s``."""
        self.controller.land()
        if self._loop_compiles():
            self._run_compiled(int(round(timeout_s / self.dt_s)), stop_on_idle=True)
        else:
            self.run(timeout_s, until=lambda loop: loop.controller.mode == Mode.IDLE)


def step_and_hold(loop: ClosedLoop, axis: str, size: float, hold_s: float):
    """Levitate ``loop``, settle, step the set-point of ``axis`` by ``size`` [m | rad], hold
    ``hold_s`` [s]. Returns (the set-point before [m | rad], the step's time [s], the index of
    the step's first record)."""
    k = AXIS_NAMES.index(axis)
    loop.levitate()
    before = float(loop.controller.setpoint[k])
    n0 = len(loop.record.t)
    t_step = loop.time_s
    loop.controller.set_setpoint({axis: before + size})
    loop.run(hold_s)
    return before, t_step, n0


def step_response(axis: str, step: Optional[float] = None, hold_s: float = 0.5,
                  loop: Optional[ClosedLoop] = None, **loop_kwargs) -> Dict[str, float]:
    """Fig. 15 for one axis: levitate, settle, step the set-point of ``axis`` by ``step`` (100 um
    or 1 mrad by default), hold. Returns ``step_metrics`` in um / urad for the precision, plus
    the peak coil current [A] over the whole experiment."""
    k = AXIS_NAMES.index(axis)
    size = STEP_SIZES[axis] if step is None else step
    loop = loop or ClosedLoop(**loop_kwargs)
    before, t_step, _ = step_and_hold(loop, axis, size, hold_s)
    rec = loop.record.arrays()
    m = step_metrics(rec["t"], rec["truth"][:, k], before, before + size, t_step,
                     measured=rec["estimate"][:, k], hold_s=hold_s)
    m["precision"] *= 1e6
    m["precision_true"] *= 1e6
    m["step"] = size
    m["peak_current_a"] = loop.max_abs_delivered_a
    return m


def warm() -> None:
    """Compile every numerical function of the stack into numba's cache (``make venv`` runs
    this once, so that nodes starting together load instead of compiling on shared cores):
    the three nodes' entry points and the offline loop."""
    from maglev_control import node_cycle
    from maglev_driver import driver_cycle
    from maglev_sim import plant as plant_core

    plant_core.warm()
    node_cycle.warm()  # the controller's too
    driver_cycle.warm()  # the amplifiers' too
    loop = ClosedLoop()
    loop.levitate(settle_s=0.01)
    loop.land(timeout_s=0.01)


if __name__ == "__main__":
    warm()
