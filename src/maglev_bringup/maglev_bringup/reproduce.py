"""``maglev reproduce``: the paper's numbers recomputed by the project (INTERFACE.md schema).

``collect()`` returns the JSON document; ``main(json_output)`` prints it, or a table beside the
paper's values. Keys: ``actuator`` (field model at the hover trim), ``linear_model`` (``default``
= Eq. 47-52 with Table 3's constants, ``paper`` = the printed Eq. 53-58), ``free_oscillation``
(the nonlinear plant's free response, Fig. 13), ``step_response`` (the offline closed loop at
1 kHz with sensor noise, Fig. 15: 100 um on x, y, z and 1 mrad on roll, pitch, yaw, held 500 ms).
"""

from __future__ import annotations

import json
import sys
from typing import Any, Dict

from maglev_bringup import offline
from maglev_sim import experiments

AXES = ("x", "y", "z", "roll", "pitch", "yaw")


def collect() -> Dict[str, Any]:
    """Every figure of ``maglev reproduce --json`` (plain floats)."""
    doc = {
        "actuator": experiments.actuator_report(),
        "linear_model": experiments.linear_model_report(),
        "free_oscillation": experiments.free_oscillation_report(),
        "step_response": {axis: _step(axis) for axis in AXES},
    }
    return _plain(doc)


def _step(axis: str) -> Dict[str, float]:
    m = offline.step_response(axis)
    return {k: m[k] for k in ("step", "rise_ms", "settling_ms", "overshoot_pct", "precision",
                              "precision_true", "peak_current_a")}


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    return float(obj)


def format_table(doc: Dict[str, Any]) -> str:
    """Human-readable report: each figure beside the paper's."""
    lines = ["Actuator at the hover trim (accurate coaxial field model)",
             f"  {'':16s}{'maglev':>10s}{'paper':>10s}"]
    units = {"K_iat": "N/A", "K_at": "N/m", "K_rl": "N/m", "K_iac": "N/A", "trim_current_a": "A"}
    for key, val in doc["actuator"].items():
        lines.append(f"  {key + ' [' + units[key] + ']':16s}{val:10.4g}"
                     f"{experiments.PAPER_ACTUATOR[key]:10.4g}")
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
        ref = experiments.PAPER_FREE_OSCILLATION[ax]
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


def main(json_output: bool = False) -> int:
    doc = collect()
    if json_output:
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_table(doc))
    return 0


