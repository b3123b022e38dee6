"""The machine of Choi, Park, Kim & Kwak (1995) as frozen, validated data.

Everything here is geometry and constants in SI units (m, kg, A, Ohm, T); no physics beyond
trivial derived quantities. The plant (maglev_sim) and the controller (maglev_control) both read
it, so every number has one source. Coordinates: REP-103, q = [x, y, z, roll, pitch, yaw],
body frame at the manipulator's centre of mass, z up (docs/physics.md section 1).

Presets: ``DEFAULT`` (Tables 1-3 with docs/physics.md's corrections) and ``PAPER`` (the numbers as
printed, where the paper differs: Izz = 4.16e-4 behind Eq. 58, N = 1000 in the text).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Tuple

from maglev_description.validation import check, finite, finite_positive

MU0 = 4e-7 * math.pi  # vacuum permeability [T m / A]
G0 = 9.80665  # standard gravity [m/s^2]

Vec3 = Tuple[float, float, float]

#: Coil order used on every topic and in every matrix (docs/physics.md section 1).
COIL_NAMES: Tuple[str, ...] = (
    "A", "A'", "B", "B'", "C", "C'", "D", "D'", "E", "F", "G", "H", "I", "J")
#: Axis order of efforts, set-points and poses (REP-103).
AXIS_NAMES: Tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw")


_check, _finite_positive, _finite = check, finite_positive, finite


def _vec3(name: str, value: Vec3) -> None:
    _check(isinstance(value, tuple) and len(value) == 3
           and all(isinstance(v, (int, float)) and math.isfinite(v) for v in value),
           name, value, "must be a tuple of 3 finite numbers")


def _unit3(name: str, value: Vec3) -> None:
    _vec3(name, value)
    norm = math.sqrt(sum(v * v for v in value))
    _check(abs(norm - 1.0) < 1e-9, name, value, "must be a unit vector")


@dataclass(frozen=True)
class Solenoid:
    """Air-core solenoid (Fig. 1, Tables 1-2): outer/inner diameter, length [m], turns, R [Ohm]."""

    name: str
    outer_diameter_m: float
    inner_diameter_m: float
    length_m: float
    turns: int
    resistance_ohm: float
    wire_diameter_m: float

    def __post_init__(self) -> None:
        for f in ("outer_diameter_m", "inner_diameter_m", "length_m", "resistance_ohm",
                  "wire_diameter_m"):
            _finite_positive(f"{self.name}.{f}", getattr(self, f))
        _check(isinstance(self.turns, int) and self.turns > 0, f"{self.name}.turns",
               self.turns, "must be a positive integer")
        _check(self.inner_diameter_m < self.outer_diameter_m, f"{self.name}.inner_diameter_m",
               self.inner_diameter_m, f"must be < outer_diameter_m = {self.outer_diameter_m}")


@dataclass(frozen=True)
class Magnet:
    """Axially magnetised NdFeB cylinder: remanence Br [T], diameter and length [m]."""

    name: str
    diameter_m: float
    length_m: float
    remanence_t: float = 1.15

    def __post_init__(self) -> None:
        for f in ("diameter_m", "length_m", "remanence_t"):
            _finite_positive(f"{self.name}.{f}", getattr(self, f))

    @property
    def volume_m3(self) -> float:
        return math.pi * (self.diameter_m / 2) ** 2 * self.length_m

    @property
    def moment_am2(self) -> float:
        """Dipole moment Br V / mu0 [A m^2]."""
        return self.remanence_t / MU0 * self.volume_m3


@dataclass(frozen=True)
class Coil:
    """One of the 14 coils with its magnet (docs/physics.md section 1 table).

    ``magnet_body_m``: magnet centre in the body frame at q = 0. ``axis``: unit vector of the coil
    axis in the base frame, equal to n, the direction of the force a positive current produces at
    q = 0. ``offset_m``: nominal axial offset z0 = (magnet centre - coil centre) . axis.
    ``polarity``: +1 or -1, the winding sense that makes a positive current push along n.
    """

    name: str
    group: str  # "centering" | "stabilizing" | "levitating"
    magnet_body_m: Vec3
    axis: Vec3
    offset_m: float
    polarity: int

    def __post_init__(self) -> None:
        _check(self.group in ("centering", "stabilizing", "levitating"), f"coil {self.name}.group",
               self.group, "must be 'centering', 'stabilizing' or 'levitating'")
        _vec3(f"coil {self.name}.magnet_body_m", self.magnet_body_m)
        _unit3(f"coil {self.name}.axis", self.axis)
        _finite(f"coil {self.name}.offset_m", self.offset_m)
        _check(self.polarity in (1, -1), f"coil {self.name}.polarity", self.polarity,
               "must be +1 or -1")

    @property
    def centre_m(self) -> Vec3:
        """Coil centre in the base frame (magnet position minus offset along the axis)."""
        return tuple(p - self.offset_m * a for p, a in zip(self.magnet_body_m, self.axis))


@dataclass(frozen=True)
class Body:
    """The manipulator (Table 3): mass [kg], principal inertias [kg m^2] about the CoM."""

    mass_kg: float = 0.22
    ixx_kgm2: float = 4.58e-4
    iyy_kgm2: float = 4.58e-4
    izz_kgm2: float = 4.61e-4

    def __post_init__(self) -> None:
        for f in ("mass_kg", "ixx_kgm2", "iyy_kgm2", "izz_kgm2"):
            _finite_positive(f"body.{f}", getattr(self, f))

    @property
    def inertia_diag(self) -> Vec3:
        return (self.ixx_kgm2, self.iyy_kgm2, self.izz_kgm2)


@dataclass(frozen=True)
class Geometry:
    """Magnet placement distances of Table 3 [m]: a (centering), b (stabilizing; printed "v"),
    c (levitating, both x and y), e (half the plate separation)."""

    a_m: float = 0.050
    b_m: float = 0.039
    c_m: float = 0.0285
    e_m: float = 0.025

    def __post_init__(self) -> None:
        for f in ("a_m", "b_m", "c_m", "e_m"):
            _finite_positive(f"geometry.{f}", getattr(self, f))


@dataclass(frozen=True)
class HallSensor:
    """One position sensor: its magnet on the body (frame at q = 0) and the unit vector s from
    magnet to sensor. The gap is g = d0 - s . (displacement of the magnet)."""

    name: str
    magnet_body_m: Vec3
    direction: Vec3

    def __post_init__(self) -> None:
        _vec3(f"sensor {self.name}.magnet_body_m", self.magnet_body_m)
        _unit3(f"sensor {self.name}.direction", self.direction)


@dataclass(frozen=True)
class HallChain:
    """Sensor chain of docs/physics.md section 5: position magnet, linear Hall sensor, amplifier."""

    magnet_diameter_m: float = 0.003
    magnet_length_m: float = 0.003
    magnet_remanence_t: float = 1.15
    nominal_gap_m: float = 0.003
    sensitivity_v_per_t: float = 25.0  # Honeywell 634SS2: 2.5 mV/G
    null_v: float = 2.5
    supply_v: float = 5.0
    amplifier_gain: float = 13.88
    rail_v: float = 18.0
    noise_sigma_v: float = 3.33e-3  # +-10 mV at 3 sigma at the amplifier output

    def __post_init__(self) -> None:
        for f in ("magnet_diameter_m", "magnet_length_m", "magnet_remanence_t", "nominal_gap_m",
                  "sensitivity_v_per_t", "supply_v", "amplifier_gain", "rail_v"):
            _finite_positive(f"hall.{f}", getattr(self, f))
        _check(math.isfinite(self.noise_sigma_v) and self.noise_sigma_v >= 0,
               "hall.noise_sigma_v", self.noise_sigma_v, "must be a finite number >= 0")
        _check(0 < self.null_v < self.supply_v, "hall.null_v", self.null_v,
               f"must lie in (0, supply_v = {self.supply_v})")


@dataclass(frozen=True)
class Stops:
    """Mechanical end stops (docs/physics.md section 3): one-sided stiff, damped contacts."""

    translation_m: float = 1.5e-3  # +- on x, y, z; the body rests at z = -translation_m
    rotation_rad: float = math.radians(1.5)  # +- on roll, pitch, yaw (beyond the 1 deg range)
    stiffness_n_per_m: float = 1.0e5  # contact mode ~107 Hz: resolved by a 1 ms step
    damping_ns_per_m: float = 200.0  # damping ratio ~0.7
    rot_stiffness_nm_per_rad: float = 225.0
    rot_damping_nms_per_rad: float = 0.45
    # friction of the body on its z stop: Coulomb mu N, regularised below the slip speed so
    # that the viscous part resolves in a 1 ms step (time constant slip / (mu g) = 5 ms at rest)
    friction_coefficient: float = 0.3
    slip_speed_m_per_s: float = 0.015
    friction_radius_m: float = 0.02  # lever arm of the friction against yaw

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _finite_positive(f"stops.{f.name}", getattr(self, f.name))


def _default_coils(g: Geometry) -> Tuple[Coil, ...]:
    a, b, c, e = g.a_m, g.b_m, g.c_m, g.e_m
    z0c, z0l = 0.010, -0.015
    X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
    mY = (0.0, -1.0, 0.0)
    # Centering coils sit outside the body, beyond their magnets: A, B on the +n side (the magnet
    # is pulled, offset -z0 along n), C, D on the -n side (pushed, offset +z0, winding reversed).
    return (
        Coil("A", "centering", (0.0, a, e), Y, -z0c, 1),
        Coil("A'", "centering", (0.0, a, -e), Y, -z0c, 1),
        Coil("B", "centering", (a, 0.0, e), X, -z0c, 1),
        Coil("B'", "centering", (a, 0.0, -e), X, -z0c, 1),
        Coil("C", "centering", (0.0, -a, e), Y, z0c, -1),
        Coil("C'", "centering", (0.0, -a, -e), Y, z0c, -1),
        Coil("D", "centering", (-a, 0.0, e), X, z0c, -1),
        Coil("D'", "centering", (-a, 0.0, -e), X, z0c, -1),
        # Stabilizing pair: yaw couple; each coil in front of its magnet along n.
        Coil("E", "stabilizing", (-b, 0.0, 0.0), mY, -z0c, 1),
        Coil("F", "stabilizing", (b, 0.0, 0.0), Y, -z0c, 1),
        # Levitating coils above their magnets: the magnet sits 15 mm below the coil centre,
        # inside the bore, and is pulled up.
        Coil("G", "levitating", (c, c, 0.0), Z, z0l, 1),
        Coil("H", "levitating", (c, -c, 0.0), Z, z0l, 1),
        Coil("I", "levitating", (-c, -c, 0.0), Z, z0l, 1),
        Coil("J", "levitating", (-c, c, 0.0), Z, z0l, 1),
    )


def _default_sensors() -> Tuple[HallSensor, ...]:
    mm = 1e-3
    return (
        HallSensor("z1", (45 * mm, 0.0, -25 * mm), (0.0, 0.0, 1.0)),
        HallSensor("z2", (-45 * mm, 35 * mm, -25 * mm), (0.0, 0.0, 1.0)),
        HallSensor("z3", (-45 * mm, -35 * mm, -25 * mm), (0.0, 0.0, 1.0)),
        HallSensor("x1", (50 * mm, 0.0, 0.0), (1.0, 0.0, 0.0)),
        HallSensor("y1", (35 * mm, 50 * mm, 0.0), (0.0, 1.0, 0.0)),
        HallSensor("y2", (-35 * mm, 50 * mm, 0.0), (0.0, 1.0, 0.0)),
    )


@dataclass(frozen=True)
class Machine:
    """The whole machine: body, coils (in COIL_NAMES order), solenoid and magnet types, sensors."""

    body: Body = field(default_factory=Body)
    geometry: Geometry = field(default_factory=Geometry)
    centering_solenoid: Solenoid = field(default_factory=lambda: Solenoid(
        "centering", 0.018, 0.008, 0.010, 442, 4.7, 0.33e-3))
    levitating_solenoid: Solenoid = field(default_factory=lambda: Solenoid(
        "levitating", 0.030, 0.016, 0.040, 960, 7.5, 0.5e-3))
    centering_magnet: Magnet = field(default_factory=lambda: Magnet("centering", 0.004, 0.006))
    levitating_magnet: Magnet = field(default_factory=lambda: Magnet("levitating", 0.010, 0.010))
    coils: Tuple[Coil, ...] = ()
    sensors: Tuple[HallSensor, ...] = field(default_factory=_default_sensors)
    hall: HallChain = field(default_factory=HallChain)
    stops: Stops = field(default_factory=Stops)
    current_limit_a: float = 2.0

    def __post_init__(self) -> None:
        if not self.coils:
            object.__setattr__(self, "coils", _default_coils(self.geometry))
        names = tuple(c.name for c in self.coils)
        _check(names == COIL_NAMES, "machine.coils", names, f"must be the 14 coils {COIL_NAMES}")
        _check(len(self.sensors) >= 6, "machine.sensors", len(self.sensors),
               "needs at least 6 sensors")
        _finite_positive("machine.current_limit_a", self.current_limit_a)

    def solenoid(self, coil: Coil) -> Solenoid:
        return self.levitating_solenoid if coil.group == "levitating" else self.centering_solenoid

    def magnet(self, coil: Coil) -> Magnet:
        return self.levitating_magnet if coil.group == "levitating" else self.centering_magnet

    @property
    def coil_names(self) -> Tuple[str, ...]:
        return tuple(c.name for c in self.coils)

    @property
    def sensor_names(self) -> Tuple[str, ...]:
        return tuple(s.name for s in self.sensors)

    @property
    def weight_n(self) -> float:
        return self.body.mass_kg * G0

    def trim_currents(self, trim_current_a: float) -> Tuple[float, ...]:
        """Coil currents [A] of the hover trim: ``trim_current_a`` in each levitating coil."""
        return tuple(trim_current_a if c.group == "levitating" else 0.0 for c in self.coils)


DEFAULT = Machine()
#: The paper as printed where it disagrees with itself: Izz = 4.16e-4 (behind Eq. 58) and the
#: text's N = 1000 levitating turns (Table 2 says 12 x 80 = 960).
PAPER = dataclasses.replace(
    DEFAULT,
    body=dataclasses.replace(DEFAULT.body, izz_kgm2=4.16e-4),
    levitating_solenoid=dataclasses.replace(DEFAULT.levitating_solenoid, turns=1000),
)
