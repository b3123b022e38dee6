"""Current amplifiers of the 14 coils: the hardware abstraction and its simulation.

No ROS here: the lifecycle driver node wraps an :class:`AmplifierBank` and picks the backend by
name from a registry (:func:`create`; ``"simulated"`` is built in, a hardware backend adds itself
with :func:`register` without touching the node). SI units throughout (A, V, Ohm, s, K); the
temperatures are in degrees Celsius (suffix ``_c``).

State machine (every backend)::

    closed --open()--> open (disabled: delivers 0 A) --enable()--> enabled (follows commands)
           <-close()--                              <--disable()--

A call the current state does not allow raises :class:`AmplifierStateError`, whose message says
what to call first. ``disable()`` and ``close()`` are safe in every state (they only ever remove
current). ``enable()`` starts from a zero command: a command written while disabled is validated
but never jumps in when the outputs switch on.

The simulation (:class:`SimulatedAmplifierBank`), per channel k:

1. command clamp: ``|i_cmd| <= min(current_limit_a, supply_voltage_v / R_k)``. The second term is
   the voltage headroom: the steady coil voltage ``R_k i`` may not exceed the supply. Only the
   resistive drop is counted; the inductive ``L di/dt`` and the magnets' back-EMF are represented
   by the slew limit below, not by the headroom. Defaults: 24 V / 7.5 Ohm = 3.2 A and
   24 V / 4.7 Ohm = 5.1 A, so the 2 A limit binds.
2. current loop: first order with the bandwidth f (omega = 2 pi f) whose rate is limited to the
   slew rate S: ``di/dt = clip(omega (i_cmd - i), -S, +S)``. Integrated exactly for a command held
   over the step (a linear ramp at S while ``|i_cmd - i| > S / omega``, then the exponential
   ``exp(-omega t)``), so the result does not depend on how a time span is cut into steps, a
   constant command is reached, and the current always moves monotonically from where it was
   towards the (clamped) command: it can never leave ``+-current_limit_a``.
3. coil heating, first order: ``dT/dt = (i^2 R R_th - (T - T_amb)) / tau_th``, discretised
   exactly for the current at the end of the step (the electrical time constants are microseconds,
   the thermal one a minute). ``T > max_temperature_c`` on any coil latches an over-temperature
   fault: all outputs drop to 0 A at once and stay there until :meth:`clear_fault`, which is
   refused until every coil is below ``max_temperature_c - cooldown_hysteresis_k``.

The model is three compiled functions over the bank's constants (``AmpK``) and state arrays
(``clamp``, ``step_currents``, ``heat``, joined in ``advance_bank``): the driver node, the
offline closed loop and the benchmark call them.
"""

from __future__ import annotations

import abc
import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np
from numba import njit

from maglev_description.validation import check, finite_positive, is_number
from maglev_description.machine import COIL_NAMES, DEFAULT, Machine

#: The three states of every bank (``AmplifierHealth.state``).
CLOSED, OPEN, ENABLED = "closed", "open", "enabled"
STATES: Tuple[str, ...] = (CLOSED, OPEN, ENABLED)

ABSOLUTE_ZERO_C = -273.15


_check, _is_number = check, is_number


_finite_positive = finite_positive


def _machine_resistances(machine: Machine) -> Tuple[float, ...]:
    return tuple(float(machine.solenoid(c).resistance_ohm) for c in machine.coils)


_DEFAULT_RESISTANCE_OHM = _machine_resistances(DEFAULT)


@dataclass(frozen=True)
class AmplifierConfig:
    """The amplifier bank: one current-controlled channel per coil.

    ``coil_names``: channel order (default the 14 ``COIL_NAMES``, the order of every topic).
    ``resistance_ohm``: coil resistance per channel (default ``DEFAULT`` machine: 4.7 Ohm centering
    and stabilizing, 7.5 Ohm levitating). ``current_limit_a``: symmetric output limit [A].
    ``bandwidth_hz``: first-order current-loop bandwidth. ``slew_rate_a_per_s``: maximum |di/dt|.
    ``supply_voltage_v``: the voltage headroom, ``|R i| <= supply_voltage_v`` (resistive drop only,
    see the module docstring). ``thermal_resistance_k_per_w`` / ``thermal_time_constant_s``: the
    coil's first-order thermal model against ``ambient_temperature_c``.
    ``max_temperature_c``: above it the bank latches an over-temperature fault;
    ``cooldown_hysteresis_k``: ``clear_fault()`` needs every coil below max minus this.
    """

    coil_names: Tuple[str, ...] = COIL_NAMES
    resistance_ohm: Tuple[float, ...] = _DEFAULT_RESISTANCE_OHM
    current_limit_a: float = DEFAULT.current_limit_a
    bandwidth_hz: float = 2000.0
    slew_rate_a_per_s: float = 2000.0
    supply_voltage_v: float = 24.0
    thermal_resistance_k_per_w: float = 8.0  # hover (0.77 A, 7.5 Ohm): +35 K
    thermal_time_constant_s: float = 60.0
    ambient_temperature_c: float = 25.0
    max_temperature_c: float = 120.0
    cooldown_hysteresis_k: float = 10.0

    def __post_init__(self) -> None:
        names = self.coil_names
        _check(isinstance(names, tuple) and len(names) > 0
               and all(isinstance(n, str) and n for n in names),
               "amplifier.coil_names", names, "must be a non-empty tuple of non-empty strings")
        _check(len(set(names)) == len(names), "amplifier.coil_names", names,
               "must not repeat a name")
        r = self.resistance_ohm
        _check(isinstance(r, tuple) and len(r) == len(names)
               and all(_is_number(v) and math.isfinite(v) and v > 0 for v in r),
               "amplifier.resistance_ohm", r,
               f"must be a tuple of {len(names)} finite numbers > 0 (one per coil_names entry)")
        for f in ("current_limit_a", "bandwidth_hz", "slew_rate_a_per_s", "supply_voltage_v",
                  "thermal_resistance_k_per_w", "thermal_time_constant_s"):
            _finite_positive(f"amplifier.{f}", getattr(self, f))
        amb = self.ambient_temperature_c
        _check(_is_number(amb) and math.isfinite(amb) and amb > ABSOLUTE_ZERO_C,
               "amplifier.ambient_temperature_c", amb,
               f"must be a finite number > {ABSOLUTE_ZERO_C} (absolute zero)")
        tmax = self.max_temperature_c
        _check(_is_number(tmax) and math.isfinite(tmax) and tmax > amb,
               "amplifier.max_temperature_c", tmax,
               f"must be a finite number > ambient_temperature_c = {amb}")
        hyst = self.cooldown_hysteresis_k
        _check(_is_number(hyst) and math.isfinite(hyst) and 0 <= hyst < tmax - amb,
               "amplifier.cooldown_hysteresis_k", hyst,
               f"must lie in [0, max_temperature_c - ambient_temperature_c = {tmax - amb})")

    @classmethod
    def from_machine(cls, machine: Machine, **overrides) -> "AmplifierConfig":
        """Coil names, resistances and current limit from ``machine``; other fields overridable."""
        kwargs = dict(coil_names=machine.coil_names, resistance_ohm=_machine_resistances(machine),
                      current_limit_a=machine.current_limit_a)
        kwargs.update(overrides)
        return cls(**kwargs)

    @property
    def n_channels(self) -> int:
        return len(self.coil_names)

    @property
    def channel_limit_a(self) -> Tuple[float, ...]:
        """Per channel: ``min(current_limit_a, supply_voltage_v / R)`` [A], the clamp of step 1."""
        return tuple(min(self.current_limit_a, self.supply_voltage_v / r)
                     for r in self.resistance_ohm)

    @property
    def current_loop_time_constant_s(self) -> float:
        """1 / (2 pi bandwidth_hz): the small-signal step response reaches 63 % after this."""
        return 1.0 / (2.0 * math.pi * self.bandwidth_hz)


@dataclass(frozen=True)
class AmplifierHealth:
    """Snapshot of a bank.

    ``state``: one of ``STATES``. ``enabled``: the outputs follow the commands right now (state
    ``"enabled"`` and no fault). ``fault``: latched fault text, ``""`` if none. Per channel, in
    ``coil_names`` order: ``temperatures_c``; ``limited``: the active command was clamped at the
    current limit or the voltage headroom (always False while the outputs are off);
    ``delivered_a``: the current in the coil.
    """

    state: str
    enabled: bool
    fault: str
    temperatures_c: Tuple[float, ...]
    limited: Tuple[bool, ...]
    delivered_a: Tuple[float, ...]

    def __post_init__(self) -> None:
        _check(self.state in STATES, "health.state", self.state, f"must be one of {STATES}")
        _check(isinstance(self.fault, str), "health.fault", self.fault, "must be a string")
        n = len(self.delivered_a)
        for f in ("temperatures_c", "limited", "delivered_a"):
            v = getattr(self, f)
            _check(isinstance(v, tuple) and len(v) == n, f"health.{f}", v,
                   f"must be a tuple of {n} entries (as many as delivered_a)")

    @property
    def ok(self) -> bool:
        """Enabled and free of faults."""
        return self.enabled and not self.fault


class AmplifierStateError(RuntimeError):
    """A bank method was called in a state that does not allow it; the message says what to call
    first."""


def _short_repr(value: object, limit: int = 240) -> str:
    """One-line repr of a command, cut at ``limit`` characters."""
    r = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    r = " ".join(r.split())
    return r if len(r) <= limit else r[:limit] + "..."


def _bad_commands_message(commands_a: object, cmd: Optional[np.ndarray],
                          coil_names: Tuple[str, ...]) -> str:
    n = len(coil_names)
    if cmd is None:
        why = "not convertible to numbers"
    elif cmd.shape != (n,):
        why = f"shape {cmd.shape}"
    else:
        k = next(k for k, v in enumerate(cmd.tolist()) if not math.isfinite(v))
        why = f"coil {coil_names[k]} is {cmd.tolist()[k]!r}"
    return (f"commands_a = {_short_repr(commands_a)} is invalid ({why}): must be {n} finite "
            "currents [A], one per coil; the last good command stays active")


def _check_dt(dt_s: float) -> float:
    if type(dt_s) is float and 0.0 <= dt_s < math.inf:  # the cycle's case, cheaply
        return dt_s
    _check(_is_number(dt_s), "dt_s", dt_s, "must be a finite number >= 0 [s]")
    dt = float(dt_s)
    _check(math.isfinite(dt) and dt >= 0, "dt_s", dt_s, "must be a finite number >= 0 [s]")
    return dt


class AmplifierBank(abc.ABC):
    """The current amplifiers of all coils, as the driver node sees them.

    A backend implements every abstract method with the semantics of the module docstring's state
    machine; commands and readings are in ``config.coil_names`` order, in amperes. Not
    thread-safe: call it from one executor thread.
    """

    #: The bank's state as a record its compiled step takes (``write_and_advance``): the
    #: simulated bank's ``BankRecord``; None for a backend without one, a subclass of the
    #: simulated bank with its own ``write``, ``advance`` or ``read`` among them (the driver
    #: then calls ``write``, ``advance`` and ``read``).
    record = None

    def __init__(self, config: Optional[AmplifierConfig] = None) -> None:
        if config is None:
            config = AmplifierConfig()
        if not isinstance(config, AmplifierConfig):
            raise TypeError(f"config = {config!r} is invalid: must be an AmplifierConfig")
        self._config = config

    @property
    def config(self) -> AmplifierConfig:
        return self._config

    @property
    def coil_names(self) -> Tuple[str, ...]:
        return self._config.coil_names

    @property
    @abc.abstractmethod
    def state(self) -> str:
        """One of ``STATES``."""

    @abc.abstractmethod
    def open(self) -> None:
        """Connect to the amplifiers, outputs disabled (0 A). closed -> open."""

    @abc.abstractmethod
    def enable(self) -> None:
        """Switch the outputs on, starting from a zero command. open -> enabled; refused while a
        fault is latched."""

    @abc.abstractmethod
    def disable(self) -> None:
        """Outputs to 0 A at once. enabled -> open; a no-op in the other states (never raises)."""

    @abc.abstractmethod
    def write(self, commands_a: Sequence[float]) -> None:
        """Command one current per channel [A]. Needs an open bank; a command of the wrong length
        or with a non-finite entry raises ValueError and the last good command stays active.
        While disabled the command is validated but not applied, and ``enable()`` discards it."""

    @abc.abstractmethod
    def read(self) -> np.ndarray:
        """The delivered currents [A] (a fresh array). Needs an open bank."""

    @abc.abstractmethod
    def health(self) -> AmplifierHealth:
        """A snapshot of the bank; allowed in every state."""

    @abc.abstractmethod
    def clear_fault(self) -> None:
        """Clear a latched fault (no-op without one); the command restarts from zero. Refused
        while the cause persists."""

    @abc.abstractmethod
    def close(self) -> None:
        """Outputs off and disconnect. Any state -> closed (never raises)."""

    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` seconds of the model pass after a ``write()``.

        For hardware this is a no-op (real time passes by itself; the argument is still validated
        so both backends accept the same calls); the simulation steps its electrical and thermal
        model here. ``dt_s`` must be finite and >= 0.
        """
        _check_dt(dt_s)

    def __enter__(self) -> "AmplifierBank":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: The simulated bank's constants: per channel the current limit, omega = 2 pi f of the
#: current loop, the slew rate, the error below which the loop is linear (slew / omega), the
#: thermal time constant, R R_th per channel, and the temperature rise that faults.
AmpK = namedtuple("AmpK", ("limit", "omega", "slew", "linear_error", "thermal_tau", "r_rth",
                           "max_rise"))


@njit(cache=True)
def clamp(mk, commands, command, limited):
    """The accepted command: ``commands`` [A] clamped to each channel's limit (into command);
    which were clamped (into limited)."""
    for k in range(commands.shape[0]):
        c = min(max(commands[k], -mk.limit[k]), mk.limit[k])
        command[k] = c
        limited[k] = c != commands[k]


@njit(cache=True)
def step_currents(mk, command, current, dt):
    """The exact solution of di/dt = clip(omega (command - i), -S, S) over dt [s], the command
    held (into current): linear where every error is below slew / omega, else a ramp at S then
    the exponential tail. The current never leaves [i_old, command], within the limit."""
    n = current.shape[0]
    linear = True
    for k in range(n):
        if abs(command[k] - current[k]) > mk.linear_error:
            linear = False
    decay = math.exp(-mk.omega * dt)
    for k in range(n):
        e = command[k] - current[k]
        if linear:
            current[k] = command[k] - e * decay
        else:
            ae = abs(e)
            s = np.sign(e)
            t_ramp = max(ae - mk.linear_error, 0.0) / mk.slew  # time spent on the slew ramp
            if dt < t_ramp:
                current[k] = current[k] + s * (mk.slew * dt)
            else:
                current[k] = command[k] - s * min(ae, mk.linear_error) * math.exp(
                    -mk.omega * max(dt - t_ramp, 0.0))
        current[k] = max(min(current[k], mk.limit[k]), -mk.limit[k])


@njit(cache=True)
def heat(mk, current, rise, dt):
    """Coil heating over dt [s], exact for the end-of-step current: rise' = rise e^(-dt/tau) +
    i^2 R R_th (1 - e^(-dt/tau)). Returns the first channel beyond the allowed rise, or -1."""
    decay = math.exp(-dt / mk.thermal_tau)
    hot = -1
    worst = mk.max_rise
    for k in range(current.shape[0]):
        rise[k] = rise[k] * decay + current[k] * current[k] * (mk.r_rth[k] * (1.0 - decay))
        if rise[k] > worst:
            worst = rise[k]
            hot = k
    return hot


#: Injected channel faults of the simulated bank (``SimulatedAmplifierBank.inject``): an open
#: coil delivers 0 A; a stuck amplifier holds the current it delivered when it stuck.
CHANNEL_FAULTS = ("none", "open", "stuck")
HEALTHY, OPEN_COIL, STUCK_OUTPUT = range(len(CHANNEL_FAULTS))


@njit(cache=True)
def channel_faults(fault, held, current):
    """The delivered currents of faulted channels (into current): 0 A for an open coil, the
    held current for a stuck amplifier."""
    for k in range(current.shape[0]):
        if fault[k] == OPEN_COIL:
            current[k] = 0.0
        elif fault[k] == STUCK_OUTPUT:
            current[k] = held[k]


@njit(cache=True)
def advance_bank(mk, driving, command, current, rise, dt, fault, held):
    """dt [s] of the bank: the current loop while ``driving`` (outputs enabled, no fault; off,
    the current is zero and stays so), the injected channel faults, then the heating. Returns
    the channel that faulted on over-temperature (its current and every other then 0 A), or
    -1."""
    if driving:
        step_currents(mk, command, current, dt)
        channel_faults(fault, held, current)
    hot = heat(mk, current, rise, dt)
    if hot >= 0:
        current[:] = 0.0
    return hot


#: The simulated bank's constants and state arrays as one record, for a compiled caller (the
#: driver's cycle, ``maglev_driver.driver_cycle``); ``write`` and ``advance`` change the arrays
#: in place.
BankRecord = namedtuple("BankRecord", ("consts", "command", "limited", "current", "rise", "fault",
                                       "held"))


@njit(cache=True)
def write_and_advance(rec, driving, commands, dt):
    """``write(commands)`` (finite [A]) then ``advance(dt)`` [s] on a bank's record; what
    ``advance_bank`` returns (a channel that faulted on over-temperature, or -1)."""
    clamp(rec.consts, commands, rec.command, rec.limited)
    return advance_bank(rec.consts, driving, rec.command, rec.current, rec.rise, dt, rec.fault,
                        rec.held)


def amplifier_constants(config: AmplifierConfig) -> AmpK:
    return AmpK(np.array(config.channel_limit_a, dtype=float), 2.0 * math.pi * config.bandwidth_hz,
                float(config.slew_rate_a_per_s),
                float(config.slew_rate_a_per_s) / (2.0 * math.pi * config.bandwidth_hz),
                float(config.thermal_time_constant_s),
                np.array(config.resistance_ohm, dtype=float) * config.thermal_resistance_k_per_w,
                float(config.max_temperature_c - config.ambient_temperature_c))


class SimulatedAmplifierBank(AmplifierBank):
    """The model of the module docstring: clamp, rate-limited first-order current loop, coil
    heating with a latched over-temperature fault. ``consts`` and the state arrays
    ``command``, ``current``, ``rise`` (T - T_amb per coil), ``limited`` are what the compiled
    functions take."""

    def __init__(self, config: Optional[AmplifierConfig] = None) -> None:
        super().__init__(config)
        n = self._config.n_channels
        self._state = CLOSED
        self._fault = ""
        self.consts = amplifier_constants(self._config)
        self._max_rise_k = self.consts.max_rise
        self.command = np.zeros(n)  # the accepted (clamped) command
        self.limited = np.zeros(n, dtype=np.bool_)
        self.current = np.zeros(n)
        self.rise = np.zeros(n)
        self._written = np.zeros(n)
        self.fault = np.zeros(n, dtype=np.int64)  # injected channel faults (CHANNEL_FAULTS)
        self.held = np.zeros(n)  # a stuck channel's current
        # a subclass that changes the model keeps it: no record, so no compiled step runs
        # this class's model in its place
        own = all(getattr(type(self), m) is getattr(SimulatedAmplifierBank, m)
                  for m in ("write", "advance", "read"))
        self.record = (BankRecord(self.consts, self.command, self.limited, self.current,
                                  self.rise, self.fault, self.held) if own else None)

    # --- state machine -----------------------------------------------------------------------

    @property
    def state(self) -> str:
        return self._state

    @property
    def driving(self) -> bool:
        """The outputs follow the commands now (enabled, no fault)."""
        return self._state == ENABLED and not self._fault

    def _require_open(self, action: str) -> None:
        if self._state == CLOSED:
            raise AmplifierStateError(
                f"{action}() is not allowed while the amplifier bank is closed: call open() first")

    def _outputs_off(self) -> None:
        self.command[:] = 0.0
        self.limited[:] = False
        self.current[:] = 0.0

    def open(self) -> None:
        if self._state != CLOSED:
            raise AmplifierStateError(
                f"open() is not allowed in state '{self._state}': the bank is already open; "
                "call close() first")
        self._outputs_off()
        self._state = OPEN

    def enable(self) -> None:
        self._require_open("enable")
        if self._fault:
            raise AmplifierStateError(
                f"enable() is refused while a fault is latched ({self._fault}): let the coils "
                "cool (advance() with the outputs off) and call clear_fault() first")
        if self._state == OPEN:
            self.command[:] = 0.0
            self.limited[:] = False
            self._state = ENABLED

    def disable(self) -> None:
        self._outputs_off()
        if self._state == ENABLED:
            self._state = OPEN

    def close(self) -> None:
        self._outputs_off()
        self._state = CLOSED

    def clear_fault(self) -> None:
        self._require_open("clear_fault")
        if not self._fault:
            return
        threshold_k = self._max_rise_k - self._config.cooldown_hysteresis_k
        hot = int(np.argmax(self.rise))
        if self.rise[hot] >= threshold_k:
            amb = self._config.ambient_temperature_c
            raise AmplifierStateError(
                f"clear_fault() is refused: coil {self.coil_names[hot]} is at "
                f"{amb + self.rise[hot]:.1f} degC, not yet below {amb + threshold_k:.1f} degC "
                "(max_temperature_c - cooldown_hysteresis_k): call advance() with the outputs "
                "off until it has cooled first")
        self._fault = ""
        self._outputs_off()

    def over_temperature(self, hot: int) -> None:
        """Latch the over-temperature fault of channel ``hot`` (``advance_bank`` found it)."""
        c = self._config
        self._fault = (f"over-temperature: coil {self.coil_names[hot]} at "
                       f"{c.ambient_temperature_c + self.rise[hot]:.1f} degC exceeds "
                       f"max_temperature_c = {c.max_temperature_c} degC")

    # --- commands and readings ---------------------------------------------------------------

    def write(self, commands_a: Sequence[float]) -> None:
        self._require_open("write")
        n = self.command.shape[0]
        try:
            cmd = np.array(commands_a, dtype=float)
        except (TypeError, ValueError):
            cmd = None
        # the sum is finite only if every value is (a finite sum that overflowed is checked
        # value by value): on 14 floats a third of the cost of isfinite().all()
        if (cmd is None or cmd.shape != (n,)
                or not (math.isfinite(sum(cmd.tolist())) or np.isfinite(cmd).all())):
            raise ValueError(_bad_commands_message(commands_a, cmd, self.coil_names))
        clamp(self.consts, cmd, self.command, self.limited)

    def read(self) -> np.ndarray:
        self._require_open("read")
        return self.current.copy()

    def health(self) -> AmplifierHealth:
        driving = self.driving
        amb = self._config.ambient_temperature_c
        return AmplifierHealth(
            state=self._state,
            enabled=driving,
            fault=self._fault,
            temperatures_c=tuple((self.rise + amb).tolist()),
            limited=tuple(self.limited.tolist()) if driving else (False,) * len(self.limited),
            delivered_a=tuple(self.current.tolist()),
        )

    @property
    def temperatures_c(self) -> np.ndarray:
        """Coil temperatures [degC] (a fresh array)."""
        return self.rise + self._config.ambient_temperature_c

    # --- injected faults ---------------------------------------------------------------------

    def inject(self, coil: str, mode: str) -> None:
        """Channel ``coil`` fails as ``mode`` (CHANNEL_FAULTS; ``none``: healthy again) from the
        next advance on; a stuck one holds the current it delivers now. ValueError naming
        what is allowed."""
        if coil not in self.coil_names:
            raise ValueError(f"coil {coil!r} is invalid: allowed one of {self.coil_names}")
        if mode not in CHANNEL_FAULTS:
            raise ValueError(f"channel fault {mode!r} is invalid: allowed one of "
                             f"{CHANNEL_FAULTS}")
        k = self.coil_names.index(coil)
        self.fault[k] = CHANNEL_FAULTS.index(mode)
        self.held[k] = self.current[k]

    def injected(self) -> str:
        return ", ".join(f"{c} {CHANNEL_FAULTS[f]}" for c, f in zip(self.coil_names, self.fault)
                         if f) or "none"

    # --- the model ---------------------------------------------------------------------------

    def advance(self, dt_s: float) -> None:
        dt = _check_dt(dt_s)
        hot = advance_bank(self.consts, self.driving, self.command, self.current, self.rise, dt,
                           self.fault, self.held)
        if hot >= 0:
            self.over_temperature(hot)


# --- backend registry ------------------------------------------------------------------------

BankFactory = Callable[[AmplifierConfig], AmplifierBank]
_REGISTRY: Dict[str, BankFactory] = {}


def register(name: str, factory: BankFactory, *, replace: bool = False) -> None:
    """Make ``create(name, config)`` call ``factory(config)``. A hardware backend registers itself
    on import; re-registering a name needs ``replace=True``."""
    _check(isinstance(name, str) and name.strip() == name and name != "", "name", name,
           "must be a non-empty string without surrounding spaces")
    _check(callable(factory), "factory", factory,
           "must be callable as factory(config) -> AmplifierBank")
    _check(replace or name not in _REGISTRY, "name", name,
           f"is already registered (known backends: {backends()}); pass replace=True to replace it")
    _REGISTRY[name] = factory


def backends() -> Tuple[str, ...]:
    """The registered backend names, sorted."""
    return tuple(sorted(_REGISTRY))


def create(name: str, config: Optional[AmplifierConfig] = None) -> AmplifierBank:
    """A new (closed) bank of backend ``name`` with ``config`` (default ``AmplifierConfig()``)."""
    _check(isinstance(name, str) and name in _REGISTRY, "backend", name,
           f"must be a registered backend; known backends are {backends()}")
    bank = _REGISTRY[name](config if config is not None else AmplifierConfig())
    if not isinstance(bank, AmplifierBank):
        raise TypeError(f"backend {name!r} returned {bank!r}: the factory must return an "
                        "AmplifierBank")
    return bank


register("simulated", SimulatedAmplifierBank)


def warm() -> None:
    """Compile (or load from numba's cache) the simulated bank's model and the channel check,
    before the driver node joins the graph."""
    from maglev_driver.channel_check import ChannelCheck

    bank = SimulatedAmplifierBank()
    bank.open()
    bank.enable()
    bank.write(np.zeros(bank.config.n_channels))
    bank.advance(1e-3)
    bank.advance(1e-3)
    ChannelCheck(bank.coil_names).update(bank.command, bank.read())
