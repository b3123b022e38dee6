"""The paper's experiments as functions returning numbers, and ``maglev reproduce``.

``actuator_report``: K_iat, K_at, K_rl, K_iac and the hover trim current from the field model
(Table 3). ``linear_model_report``: Eq. 47-52 with Table 3's constants (default) and the printed
Eq. 53-58. ``free_oscillation``: the Fig. 13 experiment on the nonlinear plant: trim currents
held under voltage drive, a small initial displacement of one axis, the decaying oscillation
identified by a least-squares fit of the sampled free response (a second-order recurrence: its
two roots are the discrete poles exp(s T)). ``collect()`` adds the Fig. 15 step responses of the
closed loop and returns the document of ``maglev reproduce --json`` (docs/interface.md);
``main(json_output)`` prints it, or a table beside the paper's values. ``beyond_paper`` adds
the model-based law beside the paper's I-PD (``maglev_experiments.beyond_paper``).
"""


from __future__ import annotations

import math
from typing import Any, Dict, Optional

import numpy as np

from maglev_description.machine import AXIS_NAMES, DEFAULT, Machine
from maglev_description import linear_model
from maglev_experiments import beyond_paper, closed_loop
from maglev_sim import magnetics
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
    """Actuator constants at the nominal point and the hover trim current (docs/interface.md keys)."""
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


def free_response(axis: str, machine: Machine = DEFAULT, field_model: str = "coaxial",
                  amplitude: float = None, duration_s: float = 0.5, dt_s: float = 2.5e-4):
    """Fig. 13's record: ``axis`` (z [m], roll or pitch [rad]) of the nonlinear plant under
    voltage drive with the trim currents held, from a small displacement (``amplitude``, default
    10 um or 0.1 mrad), every ``dt_s`` for ``duration_s``: (samples, initial displacement).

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
    return y, float(pose[k])


def free_oscillation(axis: str, machine: Machine = DEFAULT, field_model: str = "coaxial",
                     amplitude: float = None, duration_s: float = 0.5,
                     dt_s: float = 2.5e-4) -> Dict[str, float]:
    """Fig. 13: the free response (``free_response``) identified as a second-order system."""
    y, _ = free_response(axis, machine, field_model, amplitude, duration_s, dt_s)
    return identify_second_order(y, dt_s)


def free_oscillation_report(machine: Machine = DEFAULT, field_model: str = "coaxial"):
    return {axis: free_oscillation(axis, machine, field_model) for axis in ("z", "roll", "pitch")}

AXES = ("x", "y", "z", "roll", "pitch", "yaw")


def collect(beyond: bool = True) -> Dict[str, Any]:
    """Every figure of ``maglev reproduce --json`` (plain numbers); ``beyond``: with the
    model-based law's (``beyond_paper``)."""
    doc = {
        "actuator": actuator_report(),
        "linear_model": linear_model_report(),
        "free_oscillation": free_oscillation_report(),
        "step_response": {axis: _step(axis) for axis in AXES},
    }
    if beyond:
        doc["beyond_paper"] = beyond_paper.collect()
    return plain(doc)


def _step(axis: str) -> Dict[str, float]:
    m = closed_loop.step_response(axis)
    return {k: m[k] for k in ("step", "rise_ms", "settling_ms", "overshoot_pct", "precision",
                              "precision_true", "peak_current_a")}


def plain(obj, digits: Optional[int] = None, significant: Optional[int] = None):
    """JSON-ready: dicts, lists and floats (numpy arrays as lists; NaN as None), rounded to
    ``digits`` decimals or ``significant`` significant digits if given."""
    if isinstance(obj, dict):
        return {k: plain(v, digits, significant) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist(), digits, significant)
    if isinstance(obj, (list, tuple)):
        return [plain(v, digits, significant) for v in obj]
    if isinstance(obj, (str, bool, np.bool_)) or obj is None:
        return bool(obj) if isinstance(obj, np.bool_) else obj
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    v = float(obj)
    if not math.isfinite(v):
        return None
    if digits is not None:
        return round(v, digits)
    if significant is not None and v != 0.0:
        return float(f"{v:.{significant - 1}e}")
    return v


def format_table(doc: Dict[str, Any]) -> str:
    """Human-readable report: each figure beside the paper's."""
    lines = ["Actuator at the hover trim (accurate coaxial field model)",
             f"  {'':16s}{'maglev':>10s}{'paper':>10s}"]
    units = {"K_iat": "N/A", "K_at": "N/m", "K_rl": "N/m", "K_iac": "N/A", "trim_current_a": "A"}
    for key, val in doc["actuator"].items():
        lines.append(f"  {key + ' [' + units[key] + ']':16s}{val:10.4g}"
                     f"{PAPER_ACTUATOR[key]:10.4g}")
    lines += ["", "Linear model q'' + a1 q' + a0 q = b0 u (Eq. 47-52 / printed Eq. 53-58)",
              f"  {'axis':6s}" + "".join(f"{c:>10s}" for c in ("a1", "a0", "b0"))
              + "   |" + "".join(f"{c:>10s}" for c in ("a1", "a0", "b0")) + "  (printed)"]
    lm = doc["linear_model"]
    for ax in AXES:
        d, p = lm["default"][ax], lm["paper"][ax]
        lines.append(f"  {ax:6s}" + "".join(f"{d[c]:10.4f}" for c in ("a1", "a0", "b0"))
                     + "   |" + "".join(f"{p[c]:10.4f}" for c in ("a1", "a0", "b0")))
    lines += ["", "Free oscillation of the nonlinear plant (Fig. 13; voltage drive, trim held)",
              f"  {'axis':6s}{'f [Hz]':>9s}{'zeta':>9s}{'theory':>18s}{'measured':>18s}"]
    for ax, fo in doc["free_oscillation"].items():
        ref = PAPER_FREE_OSCILLATION[ax]
        meas = (f"{ref['measured_hz']:.2f} Hz / " if "measured_hz" in ref else "") + \
            f"{ref['measured_zeta']:.3f}"
        lines.append(f"  {ax:6s}{fo['freq_hz']:9.3f}{fo['damping_ratio']:9.4f}"
                     f"{ref['theory_hz']:>9.2f} Hz/{ref['theory_zeta']:.3f}{meas:>18s}")
    lines += ["", "Step response, offline closed loop at 1 kHz, noise on (Fig. 15; paper: settling "
              "~100 ms, precision +-1 um)",
              f"  {'axis':6s}{'step':>9s}{'rise':>8s}{'settle':>8s}{'overshoot':>10s}"
              f"{'precision':>11s}{'(true)':>8s}{'peak':>7s}"]
    for ax, m in doc["step_response"].items():
        unit, scale = ("um", 1e6) if ax in ("x", "y", "z") else ("urad", 1e6)
        lines.append(f"  {ax:6s}{m['step'] * scale:6.0f}{unit:>4s}{m['rise_ms']:6.0f}ms"
                     f"{m['settling_ms']:6.0f}ms{m['overshoot_pct']:9.2f}%"
                     f"{m['precision']:8.2f}{unit:>4s}{m['precision_true']:7.2f}"
                     f"{m['peak_current_a']:6.2f}A")
    return "\n".join(lines)
