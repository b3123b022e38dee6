"""Reference shaping: a set-point step becomes a smooth move, and what the current limit allows
(docs/physics.md s. 6.5).

A move is a quintic in the time tau since it began, from a state (q0, v0, a0) to rest at q1
after T: with rest at both ends it is the minimum-jerk profile q0 + (q1 - q0)(10 s^3 - 15 s^4
+ 6 s^5), s = tau / T, whose largest acceleration is (10 / sqrt(3)) |q1 - q0| / T^2. Its
duration (``move_duration``) is the shortest at which the model-inverse effort of that
acceleration and of holding the end stays within a fraction of the axis's effort headroom
(``effort_headroom``: the coils' current limit about the hover trim, Eq. 65-71), and never
shorter than a minimum.

``minimum_time`` is the physical limit of a move: the bang-bang effort between the headroom's
two bounds that takes the axis model from rest to rest at q0 + delta in the least time (the
optimal control of a second-order system with a bounded input switches once). No shaping and
no law moves the axis faster.

The compiled ``evaluate`` runs in the controller's cycle; the rest runs on events.
"""

from __future__ import annotations

import math
from typing import Tuple

import numpy as np
import scipy.linalg
import scipy.optimize
from numba import njit

from maglev_description.linear_model import AxisModel

#: The largest acceleration of a rest-to-rest minimum-jerk move, in units of |delta| / T^2.
PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


def quintic(q0: float, v0: float, a0: float, q1: float, duration: float) -> np.ndarray:
    """The coefficients c0 ... c5 of q(tau) = sum c_n tau^n from (q0, v0, a0) at tau = 0 to
    (q1, 0, 0) at tau = duration [s]."""
    t = float(duration)
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"duration = {duration!r} is invalid: allowed (0, inf) s")
    h = q1 - q0
    c3 = (10.0 * h + (-6.0 * v0 - 1.5 * a0 * t) * t) / t ** 3
    c4 = (-15.0 * h + (8.0 * v0 + 1.5 * a0 * t) * t) / t ** 4
    c5 = (6.0 * h + (-3.0 * v0 - 0.5 * a0 * t) * t) / t ** 5
    return np.array([q0, v0, 0.5 * a0, c3, c4, c5])


@njit(cache=True)
def evaluate(c, duration, tau):
    """(q, v, a) of the move with coefficients c (c[0] .. c[5]) at tau [s], tau clamped to
    [0, duration] (before its start the move waits at its start, after its end it rests)."""
    t = min(max(tau, 0.0), duration)
    q = ((((c[5] * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0]
    v = (((5.0 * c[5] * t + 4.0 * c[4]) * t + 3.0 * c[3]) * t + 2.0 * c[2]) * t + c[1]
    a = ((20.0 * c[5] * t + 12.0 * c[4]) * t + 6.0 * c[3]) * t + 2.0 * c[2]
    return q, v, a


@njit(cache=True)
def smoothstep_state(q0, q1, duration, tau):
    """(q, v, a) of the rest-to-rest minimum-jerk move from q0 to q1 over duration at tau
    (clamped): the controller's levitate and land sequences."""
    s = min(max(tau / duration, 0.0), 1.0)
    d = q1 - q0
    q = q0 + d * s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
    v = d * 30.0 * s * s * (1.0 - s) * (1.0 - s) / duration
    a = d * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (duration * duration)
    return q, v, a


def effort_headroom(current_limit_a: float, trim_current_a: float
                    ) -> Tuple[np.ndarray, np.ndarray]:
    """(up, down) [A]: per axis, how far the effort may go above and below the hover trim with
    every coil within +-current_limit_a (Eq. 65-71: x and y four coils of u / 4, yaw two of
    u / 2, z, roll and pitch the four levitating coils of u / 4 on top of the trim)."""
    lim, i0 = float(current_limit_a), float(trim_current_a)
    up = np.array([4 * lim, 4 * lim, 4 * (lim - i0), 4 * (lim - i0), 4 * (lim - i0), 2 * lim])
    down = np.array([4 * lim, 4 * lim, 4 * (lim + i0), 4 * (lim - i0), 4 * (lim - i0), 2 * lim])
    return up, down


def move_duration(delta: float, end: float, model: AxisModel, headroom: float,
                  fraction: float, minimum_s: float) -> float:
    """The duration [s] of a move by ``delta`` ending at ``end`` (both m or rad): the shortest
    whose peak model-inverse effort, |b0^-1 (PEAK_ACCELERATION delta / T^2)| plus the effort
    that holds ``end`` against the model's stiffness, is at most ``fraction`` of ``headroom``
    [A]; at least ``minimum_s``."""
    hold = abs(model.a0 * end) / model.b0
    spare = fraction * headroom - hold
    if spare <= 0.0:  # holding the end alone takes the fraction: the move may take its time
        return max(minimum_s, 1.0)
    return max(minimum_s, math.sqrt(PEAK_ACCELERATION * abs(delta) / (model.b0 * spare)))


def _rest_to_rest_error(model: AxisModel, u1: float, u2: float, t1: float, t2: float,
                        delta: float) -> np.ndarray:
    a, b, _, _ = model.state_space()
    m = np.zeros((3, 3))
    m[:2, :2] = a
    m[:2, 2:] = b
    x = np.array([0.0, 0.0])
    for u, t in ((u1, t1), (u2, t2)):
        e = scipy.linalg.expm(m * t)
        x = e[:2, :2] @ x + e[:2, 2] * u
    return np.array([(x[0] - delta) / abs(delta), x[1] * 1e-3 / abs(delta)])


def minimum_time(model: AxisModel, delta: float, up: float, down: float) -> float:
    """The least time [s] in which the axis model goes from rest at its trim to rest at
    ``delta`` (m or rad) with its effort within [-down, +up] [A] about the trim: full effort
    towards the target, then full effort against it (module docstring). ValueError when the
    end cannot be held within the bounds."""
    hold = model.a0 * delta / model.b0
    if not (-down < hold < up):
        raise ValueError(f"holding {delta!r} needs {hold:.3g} A of effort, beyond [-{down:g}, "
                         f"{up:g}] A")
    u1, u2 = (up, -down) if delta > 0 else (-down, up)
    acc, dec = abs(model.b0 * u1), abs(model.b0 * u2)
    t1 = math.sqrt(2.0 * abs(delta) * dec / (acc * (acc + dec)))  # the double integrator's
    t2 = t1 * acc / dec
    sol = scipy.optimize.fsolve(
        lambda p: _rest_to_rest_error(model, u1, u2, abs(p[0]), abs(p[1]), delta),
        [t1, t2], xtol=1e-12, full_output=True)
    (s1, s2), info, ok = sol[0], sol[1], sol[2]
    if ok != 1 or np.max(np.abs(info["fvec"])) > 1e-8:
        raise ValueError(f"no bang-bang move of {delta!r} found (fsolve: {sol[3]})")
    return abs(s1) + abs(s2)
