"""The closed loop without ROS: nonlinear plant, Hall noise, controller, amplifier bank at a fixed
rate with one sample of computation delay (the command computed from the sample at t_k acts from
t_(k+1)), as the ROS graph runs it. Usable from Python and by ``maglev reproduce``.

``ClosedLoop.run(seconds)`` advances and records; ``step_response`` is the Fig. 15 experiment and
``step_metrics`` its figures (rise, 2 % settling, overshoot, precision).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

import numpy as np

from maglev_control.controller import Controller, ControllerConfig, Mode
from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine
from maglev_driver.amplifier import AmplifierConfig, SimulatedAmplifierBank
from maglev_sim.plant import Plant, PlantConfig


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

    def arrays(self) -> Dict[str, np.ndarray]:
        return {k: np.array(getattr(self, k)) for k in
                ("t", "truth", "estimate", "reference", "command_a", "delivered_a", "efforts_a")}


class ClosedLoop:
    """Plant + Hall chain + controller + amplifiers, stepped at the controller's rate."""

    def __init__(self, machine: Machine = DEFAULT, plant_config: PlantConfig = PlantConfig(),
                 controller_config: ControllerConfig = ControllerConfig(),
                 amplifier_config: Optional[AmplifierConfig] = None):
        self.plant = Plant(machine, plant_config)
        self.controller = Controller(controller_config, machine)
        self.amplifiers = SimulatedAmplifierBank(amplifier_config or AmplifierConfig())
        self.amplifiers.open()
        self.amplifiers.enable()
        self.dt_s = controller_config.period_s
        self._pending = np.zeros(len(machine.coils))
        self.record = Record()
        self.time_s = 0.0
        self.max_abs_command_a = 0.0
        self.max_abs_delivered_a = 0.0

    def cycle(self) -> None:
        """Sample, apply the previous command for one period, compute the next command."""
        volts = self.plant.hall_voltages()
        self.amplifiers.write(self._pending)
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

    def run(self, seconds: float, until: Optional[Callable[["ClosedLoop"], bool]] = None) -> None:
        for _ in range(int(round(seconds / self.dt_s))):
            self.cycle()
            if until is not None and until(self):
                return

    def levitate(self, settle_s: float = 0.5) -> None:
        """From rest on the stops: a first sample, levitate, lift, then settle at the set-point."""
        self.cycle()
        self.controller.levitate()
        self.run(self.controller.config.levitate_duration_s + settle_s)
        if self.controller.mode != Mode.HOLDING:
            raise RuntimeError(f"levitation did not complete: mode {self.controller.mode.value}")

    def land(self, timeout_s: float = 2.0) -> None:
        self.controller.land()
        self.run(timeout_s, until=lambda loop: loop.controller.mode == Mode.IDLE)


def step_metrics(t, y, ref_before: float, ref_after: float, t_step: float,
                 measured=None, hold_s: float = 0.5, window_s: float = 0.2) -> Dict[str, float]:
    """Rise (10-90 %) and 2 % settling time [ms], overshoot [%] of the true response ``y`` to a
    step from ref_before to ref_after at t_step; precision: +-3 sigma of the true and (if given)
    measured error over the last ``window_s`` of the ``hold_s`` hold [same unit as y]."""
    t, y = np.asarray(t), np.asarray(y)
    sel = (t > t_step) & (t <= t_step + hold_s + 1e-9)
    tt, yy = t[sel] - t_step, y[sel]
    step = ref_after - ref_before
    rel = (yy - ref_before) / step
    i10 = int(np.argmax(rel >= 0.1))
    i90 = int(np.argmax(rel >= 0.9))
    rise = (tt[i90] - tt[i10]) if rel.max() >= 0.9 else math.nan
    outside = np.nonzero(np.abs(rel - 1.0) > 0.02)[0]
    settling = tt[outside[-1] + 1] if outside.size and outside[-1] + 1 < tt.size else (
        0.0 if not outside.size else math.nan)
    overshoot = max(0.0, (rel.max() - 1.0) * 100.0)
    win = tt > hold_s - window_s
    out = {"rise_ms": rise * 1e3, "settling_ms": settling * 1e3, "overshoot_pct": overshoot,
           "precision_true": 3.0 * float(np.std(yy[win] - ref_after))}
    if measured is not None:
        mm = np.asarray(measured)[sel]
        out["precision"] = 3.0 * float(np.std(mm[win] - ref_after))
    return out


STEP_SIZES = {"x": 100e-6, "y": 100e-6, "z": 100e-6, "roll": 1e-3, "pitch": 1e-3, "yaw": 1e-3}


def step_response(axis: str, step: Optional[float] = None, hold_s: float = 0.5,
                  loop: Optional[ClosedLoop] = None, **loop_kwargs) -> Dict[str, float]:
    """Fig. 15 for one axis: levitate, settle, step the set-point of ``axis`` by ``step`` (100 um
    or 1 mrad by default), hold. Returns ``step_metrics`` in um / urad for the precision, plus
    the peak coil current [A] over the whole experiment."""
    k = AXIS_NAMES.index(axis)
    size = STEP_SIZES[axis] if step is None else step
    loop = loop or ClosedLoop(**loop_kwargs)
    loop.levitate()
    before = float(loop.controller.setpoint[k])
    t_step = loop.time_s
    loop.controller.set_setpoint({axis: before + size})
    loop.run(hold_s)
    rec = loop.record.arrays()
    m = step_metrics(rec["t"], rec["truth"][:, k], before, before + size, t_step,
                     measured=rec["estimate"][:, k], hold_s=hold_s)
    m["precision"] *= 1e6
    m["precision_true"] *= 1e6
    m["step"] = size
    m["peak_current_a"] = loop.max_abs_delivered_a
    return m
