"""One axis's sampled loop, analysed: the plant from the effort command to the measured
position with the loop's delay, either law's compensator from the measurement to the command,
and what follows from the two (docs/physics.md s. 6.6).

A system is a discrete state-space tuple (A, B, C, D) of 2-D arrays at the period dt. The loop
is broken at the axis's plant input: L(z) = -C(z) P(z), the compensator C carrying its own sign
(the command is c = C y). From it:

- ``margins``: the phase margin at every crossing of |L| = 1 and the gain margins at the
  crossings of the negative real axis, two-sided: on an open-loop-unstable axis the loop also
  fails when its gain drops (``lower_db``), not only when it grows (``upper_db``);
- ``gain_interval``: the same gain margins by a second method, the closed loop's eigenvalues
  under a gain k at the plant input (the largest and smallest k that keep them inside the unit
  circle);
- ``noise_response``: the steady-state covariance of the closed loop driven by white
  measurement noise (a discrete Lyapunov equation): the true position's variance and, for a
  compensator with an estimate output, the estimate's error variance.

numpy and scipy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
import scipy.linalg

from maglev_control.lqg_design import AxisDesign, Design, H
from maglev_description.linear_model import AxisModel

System = Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def plant(model: AxisModel, dt: float, amp: float, delay: int = 1) -> System:
    """The axis from the effort command to the sampled position: ``delay`` periods of
    computation delay (1: the loop's; the command of sample k acts from k + 1) and the
    amplifiers' pole ``amp``. States [q, v, i, c_{k-1} ... ]."""
    if not (isinstance(delay, int) and delay >= 1):
        raise ValueError(f"delay = {delay!r} is invalid: allowed integers >= 1")
    ad, bd = model.discretize(dt)
    n = 3 + delay - 1
    a = np.zeros((n, n))
    a[:2, :2] = ad
    a[:2, 2] = bd[:, 0]
    a[2, 2] = amp
    b = np.zeros((n, 1))
    if delay == 1:
        b[2, 0] = 1.0 - amp
    else:  # a shift register of the extra periods in front of the amplifier
        a[2, 3] = 1.0 - amp
        for k in range(3, n - 1):
            a[k, k + 1] = 1.0
        b[n - 1, 0] = 1.0
    c = np.zeros((1, n))
    c[0, 0] = 1.0
    return a, b, c, np.zeros((1, 1))


def lqg_compensator(axis: AxisDesign, which: int) -> Tuple[System, np.ndarray, np.ndarray]:
    """The model-based law of one axis with filter ``which`` (lqg_design.HOLD, MOVE, LOAD), at a
    fixed reference: its state is the filter's prior x^-, its input the measurement, its
    output the command; also (Ce, De), the estimate q^ of x^+ = x^- + L (y - H x^-)."""
    f, g, k = axis.f, axis.g, axis.k
    lg = axis.filters[which].gain
    i_lh = np.eye(4) - np.outer(lg, H[0])
    f_gk = f - np.outer(g, k)
    a = f_gk @ i_lh
    b = (f_gk @ lg).reshape(4, 1)
    c = -(k @ i_lh).reshape(1, 4)
    d = np.array([[-(k @ lg)]])
    ce = i_lh[0].reshape(1, 4)
    de = np.array([[lg[0]]])
    return (a, b, c, d), ce, de


def ipd_compensator(kp: float, ki: float, kd: float, tau: float, dt: float) -> System:
    """The paper's I-PD at a fixed set-point (maglev_control.pid's discretisation: the
    integral by forward Euler, the derivative filter by backward Euler, both on the
    measurement): states [I, v, y_prev]."""
    alpha, beta = tau / (tau + dt), 1.0 / (tau + dt)
    a = np.array([[1.0, 0.0, 0.0], [0.0, alpha, beta], [0.0, 0.0, 0.0]])
    b = np.array([[-ki * dt], [-beta], [1.0]])
    c = np.array([[1.0, kd * alpha, kd * beta]])
    d = np.array([[-kp - kd * beta]])
    return a, b, c, d


def closed_loop(p: System, comp: System, gain: float = 1.0) -> np.ndarray:
    """The closed loop's state matrix with ``gain`` at the plant input (plant states first)."""
    ap, bp, cp, _ = p
    ac, bc, cc, dc = comp
    return np.block([[ap + gain * bp @ dc @ cp, gain * bp @ cc], [bc @ cp, ac]])


def stable(p: System, comp: System, gain: float = 1.0) -> bool:
    return bool(np.max(np.abs(np.linalg.eigvals(closed_loop(p, comp, gain)))) < 1.0)


def _response(sys: System, z: np.ndarray) -> np.ndarray:
    a, b, c, d = sys
    eye = np.eye(a.shape[0])
    return np.array([(c @ np.linalg.solve(zz * eye - a, b) + d)[0, 0] for zz in z])


def loop_response(p: System, comp: System, omega: np.ndarray, dt: float) -> np.ndarray:
    """L(e^{j omega dt}) = -C P at the angular frequencies ``omega`` [rad/s]."""
    z = np.exp(1j * np.asarray(omega, dtype=float) * dt)
    return -_response(comp, z) * _response(p, z)


@dataclass(frozen=True)
class Margins:
    """Phase margin [deg] at the gain crossover ``crossover_rad_s`` (the smallest over all
    crossings of |L| = 1) and the gain margins [dB]: how much the loop gain may grow
    (``upper_db``) or drop (``lower_db``, inf on a stable plant that no drop destabilises)
    before the loop is unstable."""

    phase_deg: float
    crossover_rad_s: float
    upper_db: float
    lower_db: float

    @property
    def gain_db(self) -> float:
        """The smaller of the two gain margins (two-sided)."""
        return min(self.upper_db, self.lower_db)


def _refine(fn, lo: float, hi: float, steps: int = 60) -> float:
    """A root of fn between lo and hi (a sign change), by bisection in log frequency."""
    flo = fn(lo)
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        fm = fn(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return math.sqrt(lo * hi)


def margins(p: System, comp: System, dt: float, points: int = 4000) -> Margins:
    """The margins of the loop (module docstring), from its frequency response on a dense grid
    from 0.1 rad/s to the Nyquist frequency, each crossing refined by bisection. The closed
    loop must be stable (ValueError otherwise: margins of an unstable loop mean nothing)."""
    if not stable(p, comp):
        raise ValueError("the closed loop is unstable: it has no margins")
    nyq = math.pi / dt
    w = np.geomspace(0.1, nyq * (1 - 1e-9), points)
    lw = loop_response(p, comp, w, dt)
    one = lambda x: abs(loop_response(p, comp, np.array([x]), dt)[0]) - 1.0  # noqa: E731
    imag = lambda x: loop_response(p, comp, np.array([x]), dt)[0].imag  # noqa: E731
    pms: List[Tuple[float, float]] = []
    mags: List[float] = []
    for i in range(points - 1):
        if (abs(lw[i]) - 1.0) * (abs(lw[i + 1]) - 1.0) < 0:
            wc = _refine(one, w[i], w[i + 1])
            lc = loop_response(p, comp, np.array([wc]), dt)[0]
            pms.append((180.0 - abs(math.degrees(np.angle(lc))), wc))
        if lw[i].imag * lw[i + 1].imag < 0 and (lw[i].real < 0 or lw[i + 1].real < 0):
            wx = _refine(imag, w[i], w[i + 1])
            lx = loop_response(p, comp, np.array([wx]), dt)[0]
            if lx.real < 0:
                mags.append(abs(lx))
    end = loop_response(p, comp, np.array([nyq]), dt)[0]  # the Nyquist point is real
    if end.real < 0:
        mags.append(abs(end))
    start = lw[0]
    if start.real < 0 and abs(start.imag) < 1e-9 * abs(start):
        mags.append(abs(start))
    up = [1.0 / m for m in mags if m < 1.0]
    down = [1.0 / m for m in mags if m > 1.0]
    pm, wc = min(pms) if pms else (math.inf, math.nan)
    return Margins(pm, wc, 20 * math.log10(min(up)) if up else math.inf,
                   -20 * math.log10(max(down)) if down else math.inf)


def gain_interval(p: System, comp: System, top: float = 100.0,
                  steps: int = 60) -> Tuple[float, float]:
    """(smallest, largest) gain at the plant input for which the closed loop's eigenvalues stay
    inside the unit circle, each found by bisection from 1 (the second method of
    ``margins``); 0 or ``top`` where no bound was found within [1/top, top]."""
    if not stable(p, comp):
        raise ValueError("the closed loop is unstable at gain 1")

    def bound(lo: float, hi: float) -> float:  # stable at lo, not at hi (or the edge)
        if stable(p, comp, hi):
            return hi
        for _ in range(steps):
            mid = math.sqrt(lo * hi)
            if stable(p, comp, mid):
                lo = mid
            else:
                hi = mid
        return math.sqrt(lo * hi)

    upper = bound(1.0, top)
    lower = bound(1.0, 1.0 / top)
    return (0.0 if lower == 1.0 / top else lower, upper)


def noise_response(p: System, comp: System, r: float, estimate: Optional[Tuple[np.ndarray,
                   np.ndarray]] = None) -> Tuple[float, float]:
    """(variance of the true position, variance of the estimate's error [nan without an
    estimate output]) in the closed loop driven by white measurement noise of variance r."""
    ap, bp, cp, _ = p
    ac, bc, cc, dc = comp
    a = closed_loop(p, comp)
    b = np.vstack([bp @ dc, bc])
    # the states span metres to amperes: balanced first (a diagonal similarity), or the
    # Lyapunov solve loses every digit
    _, (scale, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
    ab = a / scale[:, None] * scale[None, :]
    bb = b / scale[:, None]
    xb = scipy.linalg.solve_discrete_lyapunov(ab, r * (bb @ bb.T))
    x = scale[:, None] * xb * scale[None, :]
    x = 0.5 * (x + x.T)
    n = ap.shape[0]
    var_true = float(x[0, 0])
    if estimate is None:
        return var_true, math.nan
    ce, de = estimate
    # e = q^ - q = Ce s + De (q + noise) - q, the noise of this sample independent of the state
    row = np.zeros(a.shape[0])
    row[:n] = de[0, 0] * cp[0]
    row[0] -= 1.0
    row[n:] = ce[0]
    return var_true, float(row @ x @ row + de[0, 0] ** 2 * r)


def lqg_loop(design: Design, j: int, which: int, delay: int = 1) -> Tuple[System, System]:
    """(plant, compensator) of axis j of the model-based law with filter ``which``."""
    axis = design.axes[j]
    return plant(axis.model, design.dt, design.amp, delay), lqg_compensator(axis, which)[0]


def noise_figures(design: Design, j: int, which: int) -> Tuple[float, float]:
    """3-sigma of the true position and of the estimate's error of axis j of the law with
    filter ``which``, driven by its own measurement noise (the design's prediction)."""
    axis = design.axes[j]
    comp, ce, de = lqg_compensator(axis, which)
    p = plant(axis.model, design.dt, design.amp)
    vt, ve = noise_response(p, comp, axis.r, (ce, de))
    return 3.0 * math.sqrt(vt), 3.0 * math.sqrt(ve)
