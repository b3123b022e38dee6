"""The plant node's parameters (maglev_ros.parameters; the YAML file's ``plant`` section)
and the simulated machine they choose (``make_plant``)."""

from __future__ import annotations

from maglev_description.machine import COIL_NAMES, DEFAULT
from maglev_ros import display_parameters, scheduling
from maglev_ros.parameters import READ_ONLY, STARTUP, Parameter, ParameterSpec
from maglev_sim import hall_faults
from maglev_sim.linear_plant import LinearPlant
from maglev_sim.plant import Plant, PlantConfig

MODES = ("realtime", "lockstep")
MODELS = ("nonlinear", "linear", "paper")

#: Values of ``fault.clock``.
CLOCK_FAULTS = ("none", "lost")
#: The plant's parameters (maglev_ros.parameters; the YAML file's ``plant`` section). All are
#: read at start-up: the node refuses a change at run time.
SPEC = ParameterSpec([
    Parameter("mode", "realtime", "realtime (wall-clock timer) | lockstep (publishes /clock, "
              "one step per delivered current message)", choices=MODES, when=STARTUP),
    Parameter("rate_hz", 1000.0, "integration and publishing rate; the step is 1/rate_hz",
              unit="Hz", low=0.0, low_open=True, when=STARTUP),
    Parameter("model", "nonlinear", "nonlinear (6-DOF, field model) | linear (Eq. 47-52, "
              "Table 3) | paper (Eq. 53-58)", choices=MODELS, when=STARTUP),
    Parameter("field_model", "coaxial", "coaxial (accurate) | layered (the paper's layered "
              "dipole); nonlinear only", choices=("coaxial", "layered"), when=STARTUP),
    Parameter("drive", "voltage", "voltage (the paper's amplifiers: back-EMF damping) | "
              "current (ideal)", choices=("voltage", "current"), when=STARTUP),
    Parameter("noise.enabled", True, "Gaussian Hall noise, sigma 3.33 mV", when=STARTUP),
    Parameter("noise.seed", 0, "seed of the Hall noise", low=0, when=STARTUP),
    Parameter("current_reject_a", 10.0, "a delivered-current message with |i| above this is "
              "dropped", unit="A", low=0.0, low_open=True, when=STARTUP),
    Parameter("lockstep_stall_s", 0.5, "lockstep: wall time before an unanswered sample is "
              "published again, then reported as a stall", unit="s", low=0.0, low_open=True, when=STARTUP),
    Parameter("answer_timeout_s", 0.02, "realtime: a tick waits for the answer (a "
              "delivered-current message) to the last sample at most this long, so the loop "
              "keeps its one sample of delay when the machine is busy", unit="s", low=0.0,
              low_open=True, when=STARTUP),
    Parameter("amplifier_off_s", 0.1, "realtime: with no delivered-current message for this "
              "long the amplifiers are off (their driver is gone): the coils carry 0 A",
              unit="s", low=0.0, low_open=True, when=STARTUP),
    Parameter("lockstep_wait_subscribers", 0, "lockstep: the first step waits until "
              "pose/truth has this many subscribers (a recorder or test probe that must see "
              "every step; 0: only the loop)", low=0, when=STARTUP),
    Parameter("lockstep_horizon", False, "lockstep: sense and publish no sample later than the "
              "newest scenario/horizon time (maglev scenario run's flow control; false: run "
              "free)", when=STARTUP),
    *[Parameter(f"fault.hall.{name}", "none", f"injected fault of Hall sensor {name}: "
                "none, stuck (frozen), dead (at the + rail), noisy (10x the noise), jump "
                f"(+{hall_faults.JUMP_V:g} V); from the next sample on", choices=hall_faults.MODES)
      for name in DEFAULT.sensor_names],
    Parameter("fault.clock", "none", "lockstep: injected loss of /clock: none, lost (the "
              "samples go on without their /clock messages; cleared, the unanswered sample is "
              "published again with its clock)", choices=CLOCK_FAULTS),
    Parameter("disturbance.force", [0.0, 0.0, 0.0], "external force on the body at its "
              "centre of mass, base frame (x, y, z); a payload of mass m placed on it: "
              "[0, 0, -m g]; from the next step on", unit="N"),
    Parameter("disturbance.torque", [0.0, 0.0, 0.0], "external torque on the body about its "
              "centre of mass, base frame (x, y, z); from the next step on", unit="N m"),
    Parameter("sensor_names", list(DEFAULT.sensor_names), "Hall sensors, in the order of "
              "hall_voltages", when=READ_ONLY),
    Parameter("coil_names", list(COIL_NAMES), "coils, in the order of coil_currents",
              when=READ_ONLY),
    *display_parameters.rows("markers: the body at its true pose, the coils' currents; "
                             "display/plant"),
    scheduling.priority_row("plant"),
])



def make_plant(model: str, field_model: str, drive: str, noise: bool, seed: int):
    """The simulated machine for the node's parameters."""
    if model == "nonlinear":
        return Plant(DEFAULT, PlantConfig(field_model=field_model, drive=drive, noise=noise,
                                          seed=seed))
    if model in ("linear", "paper"):
        return LinearPlant(DEFAULT, "default" if model == "linear" else "paper", noise=noise,
                           seed=seed)
    raise ValueError(f"model = {model!r} is invalid: allowed {MODELS}")


def check_runtime(changes: dict, mode: str) -> None:
    """Check a run-time change of the plant's parameters, ``{name: value}`` (KeyError or
    ValueError with the reason): only the injected faults (``fault.*``), the disturbance
    (``disturbance.*``) and the display (``display.enabled``, ``display.magnification``)
    change at run time; ``fault.clock`` only in lockstep."""
    fixed = [n for n in changes if not n.startswith(("fault.", "disturbance."))
             and n not in display_parameters.RUNTIME]
    if fixed:
        raise ValueError(f"{', '.join(fixed)}: the plant reads its parameters at start-up; "
                         "restart the node to change them")
    for name, value in changes.items():
        SPEC.value(name, value)
    clock = changes.get("fault.clock", "none")
    if clock != "none" and mode != "lockstep":
        raise ValueError(f"fault.clock = {clock!r}: only in lockstep (on the system clock the "
                         "plant publishes no /clock)")
