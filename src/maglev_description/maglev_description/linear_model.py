"""Linearised per-axis model of the maglev micro-positioner (Choi, Park, Kim & Kwak 1995).

Eq. 47-58 of the paper.

At the nominal point every axis decouples (docs/physics.md section 3) into

    q'' + a1 q' + a0 q = b0 u,

q one of x, y, z [m] or roll, pitch, yaw [rad], u the axis effort current [A] of Eq. 59-64
(the signed sum of the coil current perturbations acting on that axis). a1 [1/s], a0 [1/s^2];
b0 [m/(A s^2)] for translations, [rad/(A s^2)] for rotations.

Coefficients, with m the mass, I = Ixx (roll) or Iyy (pitch), Iz = Izz, and the geometry of
Table 3 (b stabilizing-magnet radius, c levitating-magnet offset, e half plate separation):

    axis         a1                                       a0               b0            from
    x            4 K_iac K_bc / m                         -4 K_rl / m      K_iac / m     Eq. 47
    y            (4 K_iac K_bc + 2 K_ias K_bs) / m        -4 K_rl / m      K_iac / m     Eq. 48
    z            4 K_iat K_bl / m                         4 K_at / m       K_iat / m     Eq. 49
    roll, pitch  (4c^2 K_iat K_bl + 4e^2 K_iac K_bc) / I  4c^2 K_at / I    c K_iat / I   Eq. 50, 51
    yaw          2b^2 K_ias K_bs / Iz                     -8c^2 K_rl / Iz  b K_ias / Iz  Eq. 52

The damping terms are the back-EMF of the voltage-driven coils (Eq. 13): each coil adds
K_ia K_b along its axis; with an ideal current-mode amplifier set the K_b* to zero.

With Table 3's constants (``TABLE3``) and the ``DEFAULT`` machine:
x 0.0992, -532.727, 0.5636; y 0.1488, -532.727, 0.5636; z 1.2562, 1045.455, 3.2045;
roll/pitch 0.5199, 407.898, 43.870; yaw 0.0360, -412.997, 10.490. Open loop x, y have a real
unstable pole at +23.0 rad/s (e-folding 43 ms), yaw +20.3 rad/s; z oscillates at 5.146 Hz with
damping ratio 0.0194, roll and pitch at 3.214 Hz, 0.0129.

The paper's printed Eq. 53-58 (``PAPER_PRINTED``, preset "paper") differ; errata (docs/physics.md s. 7):

1. Eq. 53 prints "X'' - 532.727 X' = 0.564 i_X": X is meant, and the centering back-EMF damping
   is missing; the preset reads it as a1 = 0, a0 = -532.727.
2. Eq. 48/54: the y damping is printed -0.050; the physical value is +0.1488 (sign wrong, and the
   centering term 4 K_iac K_bc missing).
3. Eq. 56/57: the tilt damping 0.490 keeps only the levitating term 4c^2 K_iat K_bl / I and drops
   4e^2 K_iac K_bc / I (0.5199 in all); the paper's own damping ratio 0.013 matches 0.5199.
4. Eq. 56 and 57 both print phi; one of them is the roll angle.
5. Eq. 58 (0.0399, -457.672, 11.625) is the Table-3 formula with Izz = 4.16e-4 (the ``PAPER``
   machine preset) instead of Table 3's 4.61e-4: all three are 4.61 / 4.16 = 1.108 times too big.

numpy and scipy only; no ROS.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Dict, Mapping, Tuple

import numpy as np
import scipy.linalg

from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine

__all__ = [
    "ActuatorConstants",
    "AxisModel",
    "TABLE3",
    "PAPER_PRINTED",
    "PRESET_NAMES",
    "coefficients",
    "preset",
    "as_dict",
]


def _real(name: str, value: object) -> float:
    """``value`` as a float if it is a finite real number (not bool), else ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(float(value)):
        raise ValueError(f"{name} = {value!r} is invalid: must be a finite real number")
    return float(value)


@dataclass(frozen=True)
class ActuatorConstants:
    """Linearised actuator constants of Eq. 7-13 (Table 3, with units corrected: erratum 11).

    K_iat  levitating axial force per ampere [N/A], > 0
    K_at   levitating axial stiffness at the bias current [N/m], any sign
    K_rl   levitating radial stiffness at the bias current [N/m], any sign
           (positive = destabilising, as in Table 3: it enters a0 of x, y, yaw with a minus)
    K_iac  centering force per ampere [N/A], > 0
    K_ias  stabilizing force per ampere [N/A], > 0
    K_bc   centering back-EMF constant [A s/m], >= 0
    K_bs   stabilizing back-EMF constant [A s/m], >= 0
    K_bl   levitating back-EMF constant [A s/m], >= 0 (zero for a current-mode amplifier)

    All must be finite; a ValueError names the offending field. Values are stored as float.
    """

    K_iat: float
    K_at: float
    K_rl: float
    K_iac: float
    K_ias: float
    K_bc: float
    K_bs: float
    K_bl: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = _real(f.name, getattr(self, f.name))
            if f.name in ("K_iat", "K_iac", "K_ias") and not value > 0:
                raise ValueError(f"{f.name} = {value!r} is invalid: must be > 0")
            if f.name in ("K_bc", "K_bs", "K_bl") and not value >= 0:
                raise ValueError(f"{f.name} = {value!r} is invalid: must be >= 0")
            object.__setattr__(self, f.name, value)


#: Table 3 of the paper (K_i* in N/A, not the printed N/m; K_b* as printed, see docs/physics.md s. 2).
TABLE3 = ActuatorConstants(
    K_iat=0.705, K_at=57.5, K_rl=29.3,
    K_iac=0.124, K_ias=0.124,
    K_bc=0.044, K_bs=0.044, K_bl=0.098,
)


@dataclass(frozen=True)
class AxisModel:
    """One decoupled axis q'' + a1 q' + a0 q = b0 u.

    a1 [1/s], a0 [1/s^2], b0 [m/(A s^2)] or [rad/(A s^2)]; u [A]. All finite (ValueError otherwise).
    """

    a1: float
    a0: float
    b0: float

    def __post_init__(self) -> None:
        for name in ("a1", "a0", "b0"):
            object.__setattr__(self, name, _real(name, getattr(self, name)))

    @property
    def poles(self) -> np.ndarray:
        """Roots of s^2 + a1 s + a0 [rad/s], complex, sorted by descending real part."""
        disc = np.lib.scimath.sqrt(complex(self.a1 * self.a1 - 4.0 * self.a0))
        roots = np.array([(-self.a1 + disc) / 2.0, (-self.a1 - disc) / 2.0], dtype=complex)
        return roots[np.lexsort((-roots.imag, -roots.real))]

    @property
    def natural_frequency_hz(self) -> float:
        """Undamped natural frequency sqrt(a0) / (2 pi) [Hz]; NaN when a0 <= 0 (no oscillation)."""
        return math.sqrt(self.a0) / (2.0 * math.pi) if self.a0 > 0 else math.nan

    @property
    def damping_ratio(self) -> float:
        """Damping ratio a1 / (2 sqrt(a0)) [-]; NaN when a0 <= 0. Negative if a1 < 0."""
        return self.a1 / (2.0 * math.sqrt(self.a0)) if self.a0 > 0 else math.nan

    @property
    def unstable_pole_rad_s(self) -> float:
        """The positive real pole of a saddle (a0 < 0) [rad/s]; NaN when a0 >= 0.

        The e-folding time of the divergence is 1 / this value [s].
        """
        if not self.a0 < 0:
            return math.nan
        return (-self.a1 + math.sqrt(self.a1 * self.a1 - 4.0 * self.a0)) / 2.0

    def state_space(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Continuous (A, B, C, D) with state [q, q'], input u [A], output q.

        A = [[0, 1], [-a0, -a1]], B = [[0], [b0]], C = [[1, 0]], D = [[0]].
        """
        a = np.array([[0.0, 1.0], [-self.a0, -self.a1]])
        b = np.array([[0.0], [self.b0]])
        c = np.array([[1.0, 0.0]])
        d = np.zeros((1, 1))
        return a, b, c, d

    def discretize(self, dt_s: float) -> Tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation over a step dt_s [s]: (Ad, Bd).

        expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]], so Ad = expm(A dt) and
        Bd = int_0^dt expm(A t) dt B; x[k+1] = Ad x[k] + Bd u[k]. ValueError if dt_s is not a
        finite number > 0.
        """
        if isinstance(dt_s, bool) or not isinstance(dt_s, numbers.Real) \
                or not math.isfinite(float(dt_s)) or not float(dt_s) > 0:
            raise ValueError(f"dt_s = {dt_s!r} is invalid: must be a finite number > 0")
        a, b, _, _ = self.state_space()
        m = np.zeros((3, 3))
        m[:2, :2] = a
        m[:2, 2:] = b
        e = scipy.linalg.expm(m * float(dt_s))
        return e[:2, :2].copy(), e[:2, 2:].copy()


def coefficients(constants: ActuatorConstants,
                 machine: Machine = DEFAULT) -> Dict[str, AxisModel]:
    """Per-axis models from Eq. 47-52 (corrected, docs/physics.md s. 3), keyed "x" ... "yaw".

    Uses the body's mass [kg] and Ixx, Iyy, Izz [kg m^2] and the geometry b, c, e [m] of
    ``machine``. Roll uses Ixx, pitch Iyy.
    """
    k = constants
    m = machine.body.mass_kg
    ixx, iyy, izz = machine.body.inertia_diag
    g = machine.geometry
    b, c, e = g.b_m, g.c_m, g.e_m
    cent_damp = 4.0 * k.K_iac * k.K_bc          # four centering coils per axis [N s/m]
    stab_damp = 2.0 * k.K_ias * k.K_bs          # the stabilizing pair [N s/m]
    tilt_damp = 4.0 * c * c * k.K_iat * k.K_bl + 4.0 * e * e * k.K_iac * k.K_bc  # [N m s]
    tilt_stiff = 4.0 * c * c * k.K_at           # [N m]

    models = {
        "x": AxisModel(cent_damp / m, -4.0 * k.K_rl / m, k.K_iac / m),                  # Eq. 47
        "y": AxisModel((cent_damp + stab_damp) / m, -4.0 * k.K_rl / m, k.K_iac / m),    # Eq. 48
        "z": AxisModel(4.0 * k.K_iat * k.K_bl / m, 4.0 * k.K_at / m, k.K_iat / m),      # Eq. 49
        "roll": AxisModel(tilt_damp / ixx, tilt_stiff / ixx, c * k.K_iat / ixx),        # Eq. 50
        "pitch": AxisModel(tilt_damp / iyy, tilt_stiff / iyy, c * k.K_iat / iyy),       # Eq. 51
        "yaw": AxisModel(2.0 * b * b * k.K_ias * k.K_bs / izz,                          # Eq. 52
                         -8.0 * c * c * k.K_rl / izz, b * k.K_ias / izz),
    }
    return {axis: models[axis] for axis in AXIS_NAMES}


#: Eq. 53-58 exactly as printed (errata 1-5 in the module docstring). Treat as read-only.
PAPER_PRINTED: Dict[str, AxisModel] = {
    "x": AxisModel(a1=0.0, a0=-532.727, b0=0.564),        # Eq. 53 (prints X' for X)
    "y": AxisModel(a1=-0.050, a0=-532.727, b0=0.564),     # Eq. 54 (damping sign wrong)
    "z": AxisModel(a1=1.256, a0=1045.455, b0=3.205),      # Eq. 55
    "roll": AxisModel(a1=0.490, a0=407.898, b0=43.870),   # Eq. 56 (printed with phi)
    "pitch": AxisModel(a1=0.490, a0=407.898, b0=43.870),  # Eq. 57
    "yaw": AxisModel(a1=0.0399, a0=-457.672, b0=11.625),  # Eq. 58 (Izz = 4.16e-4)
}

#: Names accepted by ``preset``.
PRESET_NAMES: Tuple[str, ...] = ("default", "paper")


def preset(name: str) -> Dict[str, AxisModel]:
    """A fresh dict of axis models: "default" = coefficients(TABLE3, DEFAULT), "paper" =
    PAPER_PRINTED (Eq. 53-58 as printed). ValueError for any other name."""
    if name == "default":
        return coefficients(TABLE3, DEFAULT)
    if name == "paper":
        return dict(PAPER_PRINTED)
    raise ValueError(f"unknown linear-model preset {name!r}; allowed: {', '.join(PRESET_NAMES)}")


def as_dict(models: Mapping[str, AxisModel]) -> Dict[str, Dict[str, float]]:
    """JSON-ready {"axis": {"a1": .., "a0": .., "b0": ..}} in the order of ``models``."""
    return {axis: {"a1": float(mdl.a1), "a0": float(mdl.a0), "b0": float(mdl.b0)}
            for axis, mdl in models.items()}
