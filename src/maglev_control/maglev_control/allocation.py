"""Current allocation: axis efforts u -> 14 coil currents i = D u (Eq. 65-71, corrected), with a
saturation policy at the coil current limit that keeps the axes decoupled.

The coil groups are disjoint but for the levitating coils: x owns B B' D D', y owns A A' C C',
yaw owns E F, and z, roll and pitch share G H I J. So x, y and yaw are limited each on its own
(only the saturating axis loses authority), and in the levitating group z comes first (it
carries the weight): u_z is limited to what four coils can give, then the tilt efforts
(u_roll, u_pitch) are scaled by one common factor in [0, 1] so that every levitating coil stays
within the limit. The direction of the tilt effort is kept, so roll and pitch stay decoupled.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np
from numba import njit

from maglev_description.machine import AXIS_NAMES, COIL_NAMES
from maglev_description.matrices import distribution_matrix, effort_matrix

X, Y, Z, ROLL, PITCH, YAW = range(6)

#: The allocation's constants (``Allocator.consts``): D (14 x 6), the largest |effort| of each
#: axis on its own, the coil current limit, the levitating coils' indices and the roll and
#: pitch signs of each (i = (u_z + sr u_roll + sp u_pitch) / 4).
AllocK = namedtuple("AllocK", ("d", "effort_limits", "current_limit", "lev", "sr", "sp",
                               "general"))


@njit(cache=True)
def _sparse_dot(row, vals):
    """Sum of row[j] vals[j] over the nonzero entries of row, left to right."""
    acc = 0.0
    for j in range(row.shape[0]):
        if row[j] != 0.0:
            acc += row[j] * vals[j]
    return acc


@njit(cache=True)
def _fit(a, b, lim, scale):
    """The largest s <= scale with |a + s b| <= lim for a coil carrying a (kept whole) plus s
    times b (scaled)."""
    if b > 0 and a + b > lim:
        return min(scale, (lim - a) / b)
    if b < 0 and a + b < -lim:
        return min(scale, (-lim - a) / b)
    return scale


@njit(cache=True)
def _distribute(ak, u, currents):
    """i = D u (into currents), clipped at the limit for rounding only."""
    lim = ak.current_limit
    for k in range(ak.d.shape[0]):
        v = _sparse_dot(ak.d[k], u)
        currents[k] = lim if v > lim else (-lim if v < -lim else v)


@njit(cache=True)
def allocate(ak, efforts, u, currents, limited):
    """The saturation policy of the module docstring, then i = D u: the efforts applied (into
    u), the coil currents (into currents, clipped for rounding only) and which axes the policy
    reduced (into limited); returns the tilt scale factor. Without some coils (``general``) the
    policy of ``allocate_general``."""
    if ak.general:
        return allocate_general(ak, efforts, u, currents, limited)
    for ax in range(6):
        u[ax] = efforts[ax]
        limited[ax] = False
    for ax in (X, Y, YAW, Z):
        lim = ak.effort_limits[ax]
        if abs(u[ax]) > lim:
            u[ax] = math.copysign(lim, u[ax])
            limited[ax] = True
    scale = 1.0
    lim = ak.current_limit
    cz = u[Z] / 4.0
    for n in range(ak.sr.shape[0]):
        scale = _fit(cz, (ak.sr[n] * u[ROLL] + ak.sp[n] * u[PITCH]) / 4.0, lim, scale)
    if scale < 1.0:
        scale = max(scale, 0.0)
        for ax in (ROLL, PITCH):
            if u[ax] != 0.0:
                u[ax] *= scale
                limited[ax] = True
    _distribute(ak, u, currents)
    return scale


@njit(cache=True)
def allocate_general(ak, efforts, u, currents, limited):
    """The policy without some coils (D the least-squares distribution of the coils left):
    z first (it carries the weight): u_z is reduced until its currents alone are within the
    limit; then every other effort is scaled by one common factor in [0, 1] so that every coil
    stays within it (the directions kept, the axes decoupled). Returns the factor."""
    lim = ak.current_limit
    n = ak.d.shape[0]
    for ax in range(6):
        u[ax] = efforts[ax]
        limited[ax] = False
    zmax = 0.0
    for k in range(n):
        zmax = max(zmax, abs(ak.d[k, Z] * u[Z]))
    if zmax > lim:
        u[Z] *= lim / zmax
        limited[Z] = True
    scale = 1.0
    for k in range(n):
        a = ak.d[k, Z] * u[Z]
        b = 0.0
        for ax in range(6):
            if ax != Z:
                b += ak.d[k, ax] * u[ax]
        scale = _fit(a, b, lim, scale)
    if scale < 1.0:
        scale = max(scale, 0.0)
        for ax in range(6):
            if ax != Z and u[ax] != 0.0:
                u[ax] *= scale
                limited[ax] = True
    _distribute(ak, u, currents)
    return scale


@dataclass(frozen=True)
class Allocation:
    """Result of one allocation: coil currents [A], the efforts actually applied [A], and which
    axes the saturation policy reduced (``limited``) with the tilt scale factor."""

    currents_a: np.ndarray
    efforts_a: np.ndarray
    limited: Tuple[bool, ...]
    tilt_scale: float

    @property
    def saturated(self) -> bool:
        return any(self.limited)

    def limited_axes(self) -> Tuple[str, ...]:
        return tuple(a for a, f in zip(AXIS_NAMES, self.limited) if f)


def distribution_without(lost: Sequence[str]) -> np.ndarray:
    """D for the coils left when ``lost`` deliver nothing: the least-squares (minimum-norm)
    solution of A' D = I, A' being A (Eq. 59-64) without the lost coils' columns, so that the
    remaining coils give every axis exactly its effort; the lost coils' rows are zero.
    ValueError when the coils left cannot give all six axes."""
    for c in lost:
        if c not in COIL_NAMES:
            raise ValueError(f"coil {c!r} is invalid: allowed one of {COIL_NAMES}")
    a = effort_matrix().copy()
    gone = [COIL_NAMES.index(c) for c in lost]
    a[:, gone] = 0.0
    if np.linalg.matrix_rank(a) < 6:
        raise ValueError(f"without coils {', '.join(lost)} the coils left cannot act on all "
                         "six axes")
    d = np.linalg.pinv(a)
    d[gone, :] = 0.0
    d[np.abs(d) < 1e-12] = 0.0  # exact structural zeros for the sparse products
    return d


def constants(current_limit_a: float, lost: Sequence[str] = ()) -> AllocK:
    """The allocation's constants for a per-coil current limit [A], without the coils
    ``lost`` (then the general policy)."""
    d = distribution_without(lost) if lost else distribution_matrix()
    lev = np.array([COIL_NAMES.index(c) for c in ("G", "H", "I", "J")], dtype=np.int64)
    lim = float(current_limit_a)
    # the largest |effort| of each single-group axis: 4 coils x lim / (1/4), or 2 x lim
    limits = np.array((4 * lim, 4 * lim, 4 * lim, 4 * lim, 4 * lim, 2 * lim))
    return AllocK(d, limits, lim, lev, 4.0 * d[lev, ROLL], 4.0 * d[lev, PITCH], bool(lost))


class Allocator:
    """i = D u with the saturation policy of the module docstring; ``current_limit_a`` per coil;
    without the coils ``lost`` (they deliver nothing) D is ``distribution_without(lost)`` and the
    policy ``allocate_general``'s."""

    def __init__(self, current_limit_a: float = 2.0, lost: Sequence[str] = ()):
        if not (isinstance(current_limit_a, (int, float)) and math.isfinite(current_limit_a)
                and current_limit_a > 0):
            raise ValueError(f"current_limit_a = {current_limit_a!r} is invalid: allowed (0, inf)")
        self.current_limit_a = float(current_limit_a)
        self.lost = tuple(lost)
        self.A = effort_matrix()
        self.consts = constants(self.current_limit_a, self.lost)
        self.D = self.consts.d
        self.effort_limits_a = tuple(self.consts.effort_limits.tolist())

    def allocate(self, efforts_a) -> Allocation:
        """Coil currents for the 6 efforts [A]; ValueError for a wrong length or non-finite."""
        try:
            e = np.array(efforts_a, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"efforts_a = {efforts_a!r} is invalid: must be 6 finite numbers "
                             "[A]") from None
        if e.ndim != 1:
            raise ValueError(f"efforts_a = {efforts_a!r} is invalid: must be 6 finite numbers "
                             "[A]")
        if e.shape != (6,):
            raise ValueError(f"efforts_a has {e.size} values: must have 6")
        if not math.isfinite(e.sum()):
            raise ValueError(f"efforts_a = {e.tolist()} is invalid: must be finite")
        u, currents = np.empty(6), np.empty(len(COIL_NAMES))
        limited = np.zeros(6, dtype=np.bool_)
        scale = allocate(self.consts, e, u, currents, limited)
        return Allocation(currents, u, tuple(limited.tolist()), float(scale))
