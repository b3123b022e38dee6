"""The figures of a set-point step (the paper's Fig. 15): rise, 2 % settling, overshoot and
precision, from a recorded response; and the steps of the experiments. Used by the offline
loop's experiments and by the bag analysis of ``maglev plot`` and the scenarios alike."""

from __future__ import annotations

import math
from typing import Dict

import numpy as np

#: The Fig. 15 steps [m | rad].
STEP_SIZES = {"x": 100e-6, "y": 100e-6, "z": 100e-6, "roll": 1e-3, "pitch": 1e-3, "yaw": 1e-3}


def step_metrics(t, y, ref_before: float, ref_after: float, t_step: float,
                 measured=None, hold_s: float = 0.5, window_s: float = 0.2) -> Dict[str, float]:
    """Rise (10-90 %) and 2 % settling time [ms], overshoot [%] of the true response ``y`` to a
    step from ref_before to ref_after at t_step; precision: +-3 sigma of the true and (if given)
    measured error over the last ``window_s`` of the ``hold_s`` hold [same unit as y]; all NaN
    for a hold without a sample (the next change came at once: nothing to measure)."""
    t, y = np.asarray(t), np.asarray(y)
    sel = (t > t_step) & (t <= t_step + hold_s + 1e-9)
    tt, yy = t[sel] - t_step, y[sel]
    rise = settling = overshoot = precision_true = precision = math.nan
    if yy.size:
        rel = (yy - ref_before) / (ref_after - ref_before)
        i10 = int(np.argmax(rel >= 0.1))
        i90 = int(np.argmax(rel >= 0.9))
        if rel.max() >= 0.9:
            rise = tt[i90] - tt[i10]
        outside = np.nonzero(np.abs(rel - 1.0) > 0.02)[0]
        if not outside.size:
            settling = 0.0
        elif outside[-1] + 1 < tt.size:
            settling = tt[outside[-1] + 1]
        overshoot = max(0.0, (rel.max() - 1.0) * 100.0)
        win = tt > hold_s - window_s
        precision_true = 3.0 * float(np.std(yy[win] - ref_after))
        if measured is not None:
            precision = 3.0 * float(np.std(np.asarray(measured)[sel][win] - ref_after))
    out = {"rise_ms": rise * 1e3, "settling_ms": settling * 1e3, "overshoot_pct": overshoot,
           "precision_true": precision_true}
    if measured is not None:
        out["precision"] = precision
    return out

