"""The paper's open-loop experiments as functions returning numbers (Table 3, Eq. 53-58, Fig. 13).

``actuator_report``: K_iat, K_at, K_rl, K_iac and the hover trim current from the field model.
``linear_model_report``: Eq. 47-52 with Table 3's constants (default) and the printed Eq. 53-58.
``free_oscillation``: the Fig. 13 experiment on the nonlinear plant: trim currents held under
voltage drive, a small initial displacement of one axis, the decaying oscillation identified by a
least-squares fit of the sampled free response (a second-order recurrence: its two roots are the
discrete poles exp(s T)).
"""

from __future__ import annotations

import math
from typing import Dict

import numpy as np

from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine
from maglev_sim import linear_model, magnetics
from maglev_sim.plant import Plant, PlantConfig

#: The paper's figures, for tables printed beside ours.
PAPER_ACTUATOR = {"K_iat": 0.705, "K_at": 57.5, "K_rl": 29.3, "K_iac": 0.124,
                  "trim_current_a": 0.9}
PAPER_FREE_OSCILLATION = {  # theory (Eq. 55-57) and measurement (Fig. 13)
    "z": {"theory_hz": 5.15, "theory_zeta": 0.019, "measured_hz": 5.20, "measured_zeta": 0.061},
    "roll": {"theory_hz": 3.22, "theory_zeta": 0.013, "measured_zeta": 0.059},
    "pitch": {"theory_hz": 3.22, "theory_zeta": 0.013, "measured_zeta": 0.059},
}


def actuator_report(machine: Machine = DEFAULT, model: str = "coaxial") -> Dict[str, float]:
    """Actuator constants at the nominal point and the hover trim current (INTERFACE.md keys)."""
    act = magnetics.actuator(machine, model)
    c = act.constants
    return {"K_iat": c.K_iat, "K_at": c.K_at, "K_rl": c.K_rl, "K_iac": c.K_iac,
            "trim_current_a": act.trim_current_a}


def linear_model_report() -> Dict[str, Dict[str, Dict[str, float]]]:
    """Eq. 47-52 coefficients: ``default`` (Table 3 constants) and ``paper`` (Eq. 53-58)."""
    return {name: linear_model.as_dict(linear_model.preset(name))
            for name in linear_model.PRESET_NAMES}


def identify_second_order(samples, dt_s: float) -> Dict[str, float]:
    """Natural frequency [Hz] and damping ratio of a sampled free response.

    Fits y[k+1] = a y[k] + b y[k-1] + c by least squares; the roots of z^2 - a z - b are the
    discrete poles exp(s dt), s = -zeta wn +- j wn sqrt(1 - zeta^2).
    """
    y = np.asarray(samples, dtype=float)
    if y.ndim != 1 or y.size < 10 or not np.all(np.isfinite(y)):
        raise ValueError("samples must be >= 10 finite values")
    reg = np.column_stack((y[1:-1], y[:-2], np.ones(y.size - 2)))
    (a, b, _), *_ = np.linalg.lstsq(reg, y[2:], rcond=None)
    z = np.roots([1.0, -a, -b]).astype(complex)
    s = np.log(z[np.argmax(z.imag)]) / dt_s
    wn = abs(s)
    return {"freq_hz": wn / (2 * math.pi), "damping_ratio": -s.real / wn}


def free_oscillation(axis: str, machine: Machine = DEFAULT, field_model: str = "coaxial",
                     amplitude: float = None, duration_s: float = 0.5,
                     dt_s: float = 2.5e-4) -> Dict[str, float]:
    """Fig. 13: free response of ``axis`` (z, roll or pitch) of the nonlinear plant under voltage
    drive with the trim currents held, from a small displacement (10 um or 0.1 mrad).

    The unstable axes (x, y, yaw) are not held: weak second-order couplings (the back-EMF of the
    stabilizing coils grows with z dz/dt) seed yaw at ~1e-12 rad, and it e-folds in ~50 ms, so
    the record is kept to 0.5 s (2.5 periods of z), over which yaw stays below 1e-7 rad."""
    k = AXIS_NAMES.index(axis)
    if axis not in ("z", "roll", "pitch"):
        raise ValueError(f"axis = {axis!r} is invalid: the stable axes are z, roll, pitch")
    plant = Plant(machine, PlantConfig(field_model=field_model, drive="voltage", stops=False))
    pose = np.zeros(6)
    pose[k] = amplitude if amplitude is not None else (1e-5 if k < 3 else 1e-4)
    plant.reset(pose)
    trim = plant.trim_currents()
    n = int(round(duration_s / dt_s))
    y = np.empty(n)
    for j in range(n):
        plant.step(trim, dt_s)
        y[j] = plant.pose()[k]
    return identify_second_order(y, dt_s)


def free_oscillation_report(machine: Machine = DEFAULT, field_model: str = "coaxial"):
    return {axis: free_oscillation(axis, machine, field_model) for axis in ("z", "roll", "pitch")}
