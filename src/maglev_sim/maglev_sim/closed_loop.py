"""The closed loop without ROS: nonlinear plant, Hall noise, controller, amplifier bank at a fixed
rate with one sample of computation delay (the command computed from the sample at t_k acts from
t_(k+1)), as the ROS graph runs it. Usable from Python and by ``maglev reproduce``.

``ClosedLoop.run(seconds)`` advances and records; ``step_response`` is the Fig. 15 experiment and
``step_metrics`` its figures (rise, 2 % settling, overshoot, precision).

``run`` and ``land`` take their cycles through the compiled twin of the loop
(``offline_kernel``, ``compiled=True``, the default) wherever it covers them; ``cycle`` and a run
with an ``until`` callback are the Python modules' own code, which the twin reproduces to
rounding (``tests/closed_loop/test_offline_kernel.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from maglev_sim import offline_kernel as kernel
from maglev_control.controller import Controller, ControllerConfig, Mode
from maglev_control.estimation import PoseEstimate
from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine
from maglev_driver.amplifier import ENABLED, OPEN, AmplifierConfig, SimulatedAmplifierBank
from maglev_sim import plant as plant_module
from maglev_sim.plant import Plant, PlantConfig
from maglev_sim.rigid_body import RigidBodyState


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
                 amplifier_config: Optional[AmplifierConfig] = None, compiled: bool = True):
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
        if not isinstance(compiled, bool):
            raise ValueError(f"compiled = {compiled!r} is invalid: must be True or False")
        self.compiled = compiled
        self._twin: Optional[_Twin] = None
        #: cycles taken by the compiled twin, by the Python code (``cycle``)
        self.compiled_cycles = 0
        self.python_cycles = 0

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
        self.python_cycles += 1

    def run(self, seconds: float, until: Optional[Callable[["ClosedLoop"], bool]] = None) -> None:
        """Advance by ``seconds`` (whole cycles), or until ``until(loop)`` is true after a cycle
        (that run is Python's: the callback sees every cycle)."""
        n = int(round(seconds / self.dt_s))
        if until is not None or not self._twin_ready():
            for _ in range(n):
                self.cycle()
                if until is not None and until(self):
                    return
            return
        self._run_compiled(n, stop_on_idle=False)

    def _twin_ready(self) -> bool:
        if not self.compiled:
            return False
        if self._twin is None or not self._twin.built_for(self):
            self._twin = _Twin(self)  # first use, or the loop's parts were replaced
        return self._twin.usable(self)

    def _run_compiled(self, n: int, stop_on_idle: bool) -> None:
        done = 0
        chunk = _Twin.CHUNK
        while done < n:
            k, reason = self._twin.run(self, min(n - done, chunk), stop_on_idle)
            done += k
            self.compiled_cycles += k
            if reason == kernel.STOPPED_IDLE:
                return
            if reason == kernel.DONE:
                chunk = min(2 * chunk, _Twin.CHUNK)  # a hand-over costs ~1 us per cycle asked
            elif done < n:  # a cycle the twin does not cover; then small chunks again
                self.cycle()
                done += 1
                chunk = _Twin.FIRST_CHUNK
                if stop_on_idle and self.controller.mode == Mode.IDLE:
                    return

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
        if self._twin_ready():
            self._run_compiled(int(round(timeout_s / self.dt_s)), stop_on_idle=True)
        else:
            self.run(timeout_s, until=lambda loop: loop.controller.mode == Mode.IDLE)


class _Twin:
    """The bridge to ``offline_kernel``: the loop's constants as the kernel's tuples (built once),
    its state handed over and taken back around each call. It reads the private state of the
    plant, Hall array, estimator, PIDs, allocator and amplifier bank, which the kernel mirrors;
    the equivalence test holds the two together."""

    #: largest number of cycles per kernel call (the record buffers), and the first after a
    #: cycle the twin gave back: the hand-over draws the noise and allocates the records for
    #: every cycle asked, so the calls then start small and double while they run through
    CHUNK = 20000
    FIRST_CHUNK = 64

    def __init__(self, loop: ClosedLoop):
        plant, ctrl = loop.plant, loop.controller
        dt = loop.dt_s
        self.dt = dt
        coils = plant._coils
        nmax = max(c[6] for c in coils)
        coef = np.zeros((len(coils), nmax, 4))
        for k, c in enumerate(coils):
            coef[k, :c[6]] = np.array(c[7])
        st, cfg = plant.machine.stops, plant.config
        n_sub = max(1, math.ceil(dt / cfg.max_substep_s - 1e-9))
        self.pk = kernel.PlantK(
            np.array([c[0] for c in coils]), np.array([c[1] for c in coils]),
            np.array([c[2] for c in coils]), np.array([c[3] for c in coils]),
            np.array([c[4] for c in coils]), np.array([c[5] for c in coils]),
            np.array([c[6] for c in coils], dtype=np.int64), coef, np.array(plant._inv_r),
            float(plant._mass), np.array(plant._inertia), float(plant._weight),
            bool(plant._voltage_drive), bool(cfg.stops), float(st.translation_m),
            float(st.rotation_rad), float(st.stiffness_n_per_m), float(st.damping_ns_per_m),
            float(st.rot_stiffness_nm_per_rad), float(st.rot_damping_nms_per_rad), n_sub,
            dt / n_sub, float(cfg.divergence_limit_m), float(cfg.divergence_limit_rad),
            np.array([s[0] for s in plant._sensors]), np.array([s[1] for s in plant._sensors]),
            float(plant.machine.hall.nominal_gap_m), float(plant_module.MIN_GAP_M))
        self.hk = _hall_k(plant.hall.model)
        est = ctrl.estimator
        self.hk_inverse = _hall_k(est.chain_model)
        plan = est._full
        a = plan.arrays
        self.square = bool(a["square"]) and est.method == "nonlinear" and len(plan.index) == 6
        m_pinv, s_pinv, t_eq, c = a["m_pinv"], a["s_pinv"], a["t_eq"], a["c"]
        self.ek = kernel.EstimatorK(
            m_pinv @ np.full(len(plan.index), est._d0), m_pinv, t_eq, t_eq @ c, a["e"], a["f"],
            s_pinv @ c, s_pinv, float(plan.thr), int(est._max_iterations))
        al = ctrl.allocator
        self.ak = kernel.AllocK(np.array(al.D, dtype=float), np.array(al.effort_limits_a),
                                float(al.current_limit_a), np.array(al._lev, dtype=np.int64),
                                np.array(al._sr), np.array(al._sp))
        self.n_sensors = len(plant._sensors)
        self.parts = _parts(loop)

    def built_for(self, loop: ClosedLoop) -> bool:
        """The loop still has the parts whose constants this twin holds."""
        return self.parts == _parts(loop)

    def usable(self, loop: ClosedLoop) -> bool:
        """The twin covers this loop: six sensors, the nonlinear solve, a simulated bank that
        is open, the loop's fixed dt, and none of the mirrored methods replaced on an instance
        (a patched ``plant.step`` must run: the benchmark's solve_ivp plant is one)."""
        patched = any(name in vars(obj) for obj, names in (
            (loop.plant, ("step", "hall_voltages", "hall_voltages_list")),
            (loop.controller, ("update",)), (loop.controller.estimator, ("estimate",)),
            (loop.amplifiers, ("write", "advance", "read"))) for name in names)
        return (not patched and self.square and self.n_sensors == 6 and loop.dt_s == self.dt
                and type(loop.plant) is Plant and type(loop.controller) is Controller
                and type(loop.amplifiers) is SimulatedAmplifierBank
                and loop.amplifiers.state in (OPEN, ENABLED))

    def _amp_k(self, bank: SimulatedAmplifierBank) -> "kernel.AmpK":
        dt = self.dt
        bank._prepare_step(dt)  # the factors SimulatedAmplifierBank.advance uses
        return kernel.AmpK(bank._limit, float(bank._omega), float(bank._slew),
                           float(bank._linear_error), float(bank._decay),
                           float(bank._thermal_decay), np.asarray(bank._thermal_gain, float),
                           float(bank._max_rise_k),
                           bool(bank.state == ENABLED and not bank._fault), dt)

    def handover(self, loop: ClosedLoop, n: int) -> SimpleNamespace:
        """The loop's state as the kernel's arrays, with n rows of noise drawn from the plant's
        generator and record buffers for n cycles (the amplifier bank's arrays themselves)."""
        plant, ctrl, bank = loop.plant, loop.controller, loop.amplifiers
        pids = ctrl._pids
        h = SimpleNamespace(n=n)
        h.ck = kernel.CtrlK(
            np.array(ctrl._ff, dtype=float), float(ctrl.config.levitate_duration_s),
            float(ctrl.config.land_duration_s), float(ctrl.config.release_duration_s),
            np.array(ctrl._seq_from, dtype=float), np.array(ctrl._seq_to, dtype=float),
            np.array(ctrl._setpoint, dtype=float),
            np.array([[p._kp, p._ki, p._kd, p._tau, p._beta, p._gamma, p._umin, p._umax,
                       float(p._aw), p._inv_tt] for p in pids]))
        h.mk = self._amp_k(bank)
        s = plant.state
        h.x = np.array((*s.position_m, *s.quaternion, *s.velocity_m_s, *s.omega_body_rad_s))
        h.cs = np.array((kernel.MODE_NAMES.index(ctrl._mode.value), ctrl._seq_t, ctrl._invalid,
                         ctrl.estimator._iterations, loop.time_s, loop.max_abs_command_a,
                         loop.max_abs_delivered_a))
        h.pid_st = np.array([[p._i, p._v, p._r_prev, p._y_prev, float(p._fresh), p._u,
                              float(p._saturated), p._p_last, p._i_last, p._d_last]
                             for p in pids])
        h.reference = np.array(ctrl._reference, dtype=float)
        h.efforts = np.array(ctrl._efforts, dtype=float)
        h.release_from = np.array(ctrl._release_from, dtype=float)
        h.pending = np.array(loop._pending, dtype=float)
        h.written = np.zeros(len(h.pending))
        h.command, h.current, h.rise = bank._command, bank._current, bank._rise_k
        hall = plant.hall
        h.sigma = hall.chain.noise_sigma_v
        h.noisy = hall.noise and h.sigma > 0.0
        if h.noisy:
            h.rng_state = hall._rng.bit_generator.state
            h.noise = hall._rng.normal(0.0, h.sigma, (n, self.n_sensors))
        else:
            h.noise = np.zeros((n, self.n_sensors))
        nc = len(h.pending)
        h.rec = (np.empty(n), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)),
                 np.empty((n, nc)), np.empty((n, nc)), np.empty((n, 6)), np.empty(n, np.int64))
        h.gaps = np.empty(self.n_sensors)
        h.rot = np.array(plant._rot, dtype=float)
        h.geo = np.array(plant._geo, dtype=float)
        h.offsets = np.array(plant._offsets, dtype=float)
        h.currents = np.array(plant._currents, dtype=float)
        return h

    def run(self, loop: ClosedLoop, n: int, stop_on_idle: bool) -> Tuple[int, int]:
        """Up to n cycles in the kernel; the state taken back. (cycles done, reason code)."""
        h = self.handover(loop, min(n, self.CHUNK))
        k, reason = kernel.run_cycles(
            h.n, self.dt, stop_on_idle, self.pk, self.hk, self.hk_inverse, self.ek, self.ak,
            h.mk, h.ck, h.x, h.written, h.command, h.current, h.rise, h.cs, h.pid_st,
            h.reference, h.efforts, h.release_from, h.pending, h.noise, *h.rec, h.gaps, h.rot,
            h.geo, h.offsets, h.currents)
        self.take_back(loop, h, k)
        return k, reason

    def take_back(self, loop: ClosedLoop, h: SimpleNamespace, k: int) -> None:
        """Write the state after k cycles back into the loop's objects and extend its record;
        the noise of the cycles not taken goes back to the generator."""
        plant, ctrl, bank = loop.plant, loop.controller, loop.amplifiers
        hall = plant.hall
        if h.noisy and k < h.n:
            hall._rng.bit_generator.state = h.rng_state
            if k:
                hall._rng.normal(0.0, h.sigma, (k, self.n_sensors))
        if k == 0:
            return
        x = h.x.tolist()
        plant.state = RigidBodyState(x[0:3], x[3:7], x[7:10], x[10:13])
        for _ in range(k):
            plant.time_s += self.dt
        plant._cmd = tuple(bank._current.tolist())
        plant._currents = h.currents.tolist()
        plant._rot = tuple(h.rot.tolist())
        plant._geo = [tuple(row) for row in h.geo.tolist()]
        plant._offsets = [tuple(row) for row in h.offsets.tolist()]
        np.not_equal(h.written, bank._command, out=bank._limited)
        cs = h.cs
        ctrl._mode = Mode(kernel.MODE_NAMES[int(cs[0])])
        ctrl._seq_t = float(cs[1])
        ctrl._invalid = int(cs[2])
        ctrl.estimator._iterations = int(cs[3])
        ctrl._reference, ctrl._efforts, ctrl._release_from = (h.reference, h.efforts,
                                                               h.release_from)
        for p, row in zip(ctrl._pids, h.pid_st.tolist()):
            (p._i, p._v, p._r_prev, p._y_prev, fresh, p._u, sat, p._p_last, p._i_last,
             p._d_last) = row
            p._fresh, p._saturated = fresh != 0.0, sat != 0.0
        pose, g = h.rec[2][k - 1].copy(), h.gaps.copy()
        valid = np.ones(self.n_sensors, dtype=bool)
        for arr in (pose, g, valid):
            arr.setflags(write=False)
        ctrl._last_estimate = PoseEstimate(pose, g, valid, True, "")
        loop._pending = h.pending
        loop.time_s = float(cs[4])
        loop.max_abs_command_a = float(cs[5])
        loop.max_abs_delivered_a = float(cs[6])
        r = loop.record
        t, truth, estimate, ref, command, delivered, eff, mode = (a[:k] for a in h.rec)
        r.t.extend(t.tolist())
        for lst, arr in ((r.truth, truth), (r.estimate, estimate), (r.reference, ref),
                         (r.command_a, command), (r.delivered_a, delivered),
                         (r.efforts_a, eff)):
            lst.extend(arr)
        names = kernel.MODE_NAMES
        r.mode.extend(names[m] for m in mode.tolist())


def _parts(loop: ClosedLoop) -> tuple:
    """The objects whose constants a twin holds (replaced ones need a new twin)."""
    ctrl = loop.controller
    return tuple(id(o) for o in (loop.plant, loop.plant.hall, ctrl, ctrl.estimator,
                                 ctrl.allocator, loop.amplifiers))


def _hall_k(model) -> "kernel.HallK":
    r2, length, k, off, kr2 = model._consts
    lo, hi = model._raw_limits
    return kernel.HallK(float(r2), float(length), float(k), float(off), float(kr2), float(lo),
                        float(hi), float(model.chain.rail_v), float(model.v_min),
                        float(model.v_max), float(model.gap_min_m), float(model.gap_max_m),
                        int(model.newton_iterations), np.array(model._v_nodes),
                        np.array(model._d_nodes))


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
