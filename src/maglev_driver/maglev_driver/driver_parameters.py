"""The driver node's parameters (maglev_ros.parameters; the YAML file's ``driver`` section),
read at ``configure`` but for the injected faults, and what they turn into (``Settings``); the
amplifier backends of the registry or of the entry points (``load_backend``)."""

from __future__ import annotations

from typing import Dict

from maglev_description.machine import COIL_NAMES
from maglev_driver import amplifier as amplifier_core
from maglev_driver.amplifier import AmplifierConfig, backends, create, register
from maglev_driver.watchdog import CommandWatchdog, WatchdogConfig
from maglev_ros import scheduling
from maglev_ros.parameters import READ_ONLY, STARTUP
from maglev_ros.parameters import Parameter as Param
from maglev_ros.parameters import ParameterSpec

_AMP = AmplifierConfig()
_WD = WatchdogConfig()


def fault_name(coil: str) -> str:
    """A coil's name in its fault parameter: A' is ``A_prime`` (a quote in a parameter name
    is trouble on a command line and in YAML)."""
    return coil.replace("'", "_prime")


#: The driver's parameters (maglev_ros.parameters; the YAML file's ``driver`` section), read at
#: ``configure`` (a change is refused while active), but for the injected faults.
SPEC = ParameterSpec([
    Param("backend", "simulated", "amplifier backend, a name in the amplifier registry "
          "('simulated' built in)", when=STARTUP),
    Param("current_limit_a", float(_AMP.current_limit_a), "symmetric output limit of every "
          "amplifier; commands beyond it are clamped", unit="A", low=0.0, low_open=True,
          when=STARTUP),
    Param("bandwidth_hz", float(_AMP.bandwidth_hz), "current-loop bandwidth of the amplifiers",
          unit="Hz", low=0.0, low_open=True, when=STARTUP),
    Param("slew_rate_a_per_s", float(_AMP.slew_rate_a_per_s), "maximum |di/dt| of the "
          "amplifiers", unit="A/s", low=0.0, low_open=True, when=STARTUP),
    Param("supply_voltage_v", float(_AMP.supply_voltage_v), "amplifier supply: |R i| may not "
          "exceed it", unit="V", low=0.0, low_open=True, when=STARTUP),
    Param("command_timeout_s", float(_WD.timeout_s), "watchdog: no valid command for this "
          "long trips it (unless every current is zero)", unit="s", low=0.0, low_open=True,
          when=STARTUP),
    Param("ramp_down_s", float(_WD.ramp_down_s), "watchdog: after a trip the currents ramp "
          "linearly to 0 within this", unit="s", low=0.0, when=STARTUP),
    Param("rate_hz", 1000.0, "rate of the node's own timer, which publishes when the commands "
          "stop", unit="Hz", low=0.0, low_open=True, when=STARTUP),
    Param("command_reject_a", 10.0, "a command with any |value| above this is garbage and "
          "dropped", unit="A", low=0.0, low_open=True, when=STARTUP),
    *[Param(f"fault.coil.{fault_name(c)}", "none", f"injected fault of coil {c}'s channel "
            "(simulated backend): none, open (delivers 0 A), stuck (holds its present "
            "current); at once", choices=amplifier_core.CHANNEL_FAULTS) for c in COIL_NAMES],
    Param("coil_names", list(COIL_NAMES), "element order of coil_currents and "
          "coil_currents/command", when=READ_ONLY),
    scheduling.priority_row("driver"),
])
PARAMETER_NAMES = SPEC.names()
#: The injected channel faults' parameters: ``fault.coil.<coil>``.
FAULT_PREFIX = "fault.coil."
FAULT_COIL = {FAULT_PREFIX + fault_name(c): c for c in COIL_NAMES}

#: Entry-point group searched for a backend that is not registered yet (``load_backend``).
BACKEND_ENTRY_POINT_GROUP = "maglev_driver.backends"


class Settings:
    """The parameters, checked and turned into the objects the node uses."""

    def __init__(self, values: Dict[str, object]) -> None:
        values = {n: SPEC.value(n, v) for n, v in values.items() if n in SPEC}
        backend = values["backend"]
        if not isinstance(backend, str) or not backend.strip():
            raise ValueError(f"backend = {backend!r} is invalid: must be the name of a registered "
                             f"amplifier backend (known: {', '.join(backends())})")
        names = tuple(values["coil_names"])
        if names != COIL_NAMES:
            raise ValueError(f"coil_names = {list(names)!r} is invalid: it is read only and must "
                             f"be the topic order {list(COIL_NAMES)!r}")
        limit = float(values["current_limit_a"])
        reject = float(values["command_reject_a"])
        if reject < limit:
            raise ValueError(f"command_reject_a = {reject!r} is invalid: must be >= "
                             f"current_limit_a = {limit!r} (commands between the two are clamped, "
                             "beyond command_reject_a dropped)")
        self.backend = backend
        self.amplifier = AmplifierConfig(
            coil_names=COIL_NAMES, current_limit_a=limit,
            bandwidth_hz=float(values["bandwidth_hz"]),
            slew_rate_a_per_s=float(values["slew_rate_a_per_s"]),
            supply_voltage_v=float(values["supply_voltage_v"]))
        self.watchdog = WatchdogConfig(timeout_s=float(values["command_timeout_s"]),
                                       ramp_down_s=float(values["ramp_down_s"]))
        self.rate_hz = float(values["rate_hz"])
        self.command_reject_a = reject
        self.current_limit_a = limit


def load_backend(name: str) -> None:
    """Make backend ``name`` known from the entry points, if it is not registered yet."""
    if name in backends():
        return
    from importlib.metadata import entry_points
    for ep in entry_points(group=BACKEND_ENTRY_POINT_GROUP):
        if ep.name == name:
            obj = ep.load()  # a module registers itself on import
            if name not in backends() and callable(obj):
                register(name, obj)
            return


def open_bank(settings: Settings):
    """The amplifier bank of ``settings`` (its backend loaded if needed), open with its
    outputs off, and the watchdog: (bank, watchdog); a bank that fails on the way is closed."""
    load_backend(settings.backend)
    bank = create(settings.backend, settings.amplifier)
    try:
        bank.open()
        return bank, CommandWatchdog(settings.watchdog)
    except Exception:
        try:
            bank.close()
        except Exception:  # noqa: BLE001 -- the first error is the one to report
            pass
        raise


def check_change(values: Dict[str, object], changes: Dict[str, object], lifecycle: str) -> str:
    """Check a set request ``changes`` (not the injected faults) against the driver's present
    ``values`` in lifecycle state ``lifecycle``: ValueError with the reason, else what to log
    ('' when none of the names is the driver's). The driver reads them at configure: refused
    while active."""
    mine = {n: v for n, v in changes.items() if n in SPEC and n != scheduling.PARAMETER}
    if not mine:
        return ""
    names = ", ".join(mine)
    if lifecycle == "active":
        raise ValueError(f"{names}: the driver reads its parameters at configure and is active "
                         "now; deactivate and clean it up, set the parameter, then configure "
                         "and activate again")
    Settings({**values, **mine})
    when = ("at the next configure (cleanup, then configure)" if lifecycle == "inactive"
            else "at configure")
    return f"{names} accepted; takes effect {when}"
