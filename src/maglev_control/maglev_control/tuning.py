"""Gain design by pole placement for one decoupled axis (docs/physics.md section 6).

Plant q'' + a1 q' + a0 q = b0 u (Eq. 53-58), controller in the feedback path
C(s) = kp + ki/s + kd s/(tau s + 1) (the I-PD's set-point weights do not move the poles).
The closed-loop characteristic polynomial
  tau s^4 + (1 + tau a1) s^3 + (a1 + tau a0 + b0 (kp tau + kd)) s^2 + (a0 + b0 (kp + ki tau)) s
  + b0 ki
is matched to prod (s + p_k) for four chosen poles; the four gains follow in closed form.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from maglev_control.controller import AxisGains


def pole_placement_gains(a1: float, a0: float, b0: float,
                         poles_rad_s: Sequence[float] = (80.0, 80.0, 80.0, 400.0)) -> AxisGains:
    """Gains that put the four closed-loop poles at -poles_rad_s (all > 0) [rad/s]."""
    if len(poles_rad_s) != 4 or not all(math.isfinite(p) and p > 0 for p in poles_rad_s):
        raise ValueError(f"poles_rad_s = {tuple(poles_rad_s)!r} is invalid: "
                         "four finite numbers > 0 (the poles are at -p)")
    if not (math.isfinite(b0) and b0 > 0 and math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"plant (a1, a0, b0) = {(a1, a0, b0)!r} is invalid: finite, b0 > 0")
    c4, c3, c2, c1, c0 = np.poly([-p for p in poles_rad_s]).real
    tau = 1.0 / (c3 - a1)
    ki = c0 * tau / b0
    kp = (c1 * tau - a0) / b0 - ki * tau
    kd = (c2 * tau - a1 - tau * a0) / b0 - kp * tau
    return AxisGains(kp=kp, ki=ki, kd=kd, tau=tau)

