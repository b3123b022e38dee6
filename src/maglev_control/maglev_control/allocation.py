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
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from maglev_description.machine import AXIS_NAMES, COIL_NAMES, distribution_matrix, \
    effort_matrix

X, Y, Z, ROLL, PITCH, YAW = range(6)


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


class Allocator:
    """i = D u with the saturation policy of the module docstring; ``current_limit_a`` per coil."""

    def __init__(self, current_limit_a: float = 2.0):
        if not (isinstance(current_limit_a, (int, float)) and math.isfinite(current_limit_a)
                and current_limit_a > 0):
            raise ValueError(f"current_limit_a = {current_limit_a!r} is invalid: allowed (0, inf)")
        self.current_limit_a = float(current_limit_a)
        self.A = effort_matrix()
        self.D = distribution_matrix()
        lev = [COIL_NAMES.index(c) for c in ("G", "H", "I", "J")]
        self._lev = lev
        # roll/pitch signs of each levitating coil (i = (u_z + sr u_roll + sp u_pitch) / 4)
        self._sr = [4.0 * self.D[k, ROLL] for k in lev]
        self._sp = [4.0 * self.D[k, PITCH] for k in lev]
        lim = self.current_limit_a
        # the largest |effort| of each single-group axis: 4 coils x lim / (1/4), or 2 x lim
        self.effort_limits_a = (4 * lim, 4 * lim, 4 * lim, 4 * lim, 4 * lim, 2 * lim)
        # i = D u as one generated expression over the non-zero entries of D (Eq. 65-71: one to
        # three terms per coil): ~3 us a cycle instead of ~30 us for a loop over sparse rows
        terms = ["+".join(f"{float(c)!r}*u[{a}]" for a, c in enumerate(row) if c != 0.0)
                 or "0.0" for row in self.D]
        self._distribute = eval("lambda u: (" + ", ".join(terms) + ",)")  # noqa: S307 (ours)

    def allocate(self, efforts_a) -> Allocation:
        """Coil currents for the 6 efforts [A]; ValueError for a wrong length or non-finite.
        Plain float arithmetic on the sparse D (it runs every control cycle)."""
        try:
            u = [float(v) for v in efforts_a]
        except (TypeError, ValueError):
            raise ValueError(f"efforts_a = {efforts_a!r} is invalid: must be 6 finite numbers "
                             "[A]") from None
        if len(u) != 6:
            raise ValueError(f"efforts_a has {len(u)} values: must have 6")
        if not math.isfinite(math.fsum(u)):
            raise ValueError(f"efforts_a = {u} is invalid: must be finite")
        limited = [False] * 6
        for ax in (X, Y, YAW, Z):
            lim = self.effort_limits_a[ax]
            if abs(u[ax]) > lim:
                u[ax] = math.copysign(lim, u[ax])
                limited[ax] = True
        scale = 1.0
        lim = self.current_limit_a
        cz = u[Z] / 4.0
        for sr, sp in zip(self._sr, self._sp):
            d = (sr * u[ROLL] + sp * u[PITCH]) / 4.0
            if d > 0 and cz + d > lim:
                scale = min(scale, (lim - cz) / d)
            elif d < 0 and cz + d < -lim:
                scale = min(scale, (-lim - cz) / d)
        if scale < 1.0:
            scale = max(scale, 0.0)
            for ax in (ROLL, PITCH):
                if u[ax] != 0.0:
                    u[ax] *= scale
                    limited[ax] = True
        # i = D u; the clip is for rounding only
        i = [lim if v > lim else (-lim if v < -lim else v) for v in self._distribute(u)]
        return Allocation(np.array(i), np.array(u), tuple(limited), scale)
