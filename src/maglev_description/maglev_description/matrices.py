"""Eq. 59-71 (corrected): the axis efforts of the coil currents, u = A i, and the distribution
of efforts to the coils, i = D u (docs/physics.md section 4). Set-up data: the allocation
(maglev_control.allocation) and the plant's tests build on these two matrices."""

from __future__ import annotations

import numpy as np

from maglev_description.machine import AXIS_NAMES, COIL_NAMES


def effort_matrix():
    """A (6 x 14): axis efforts u = A i [A] from coil currents, rows x, y, z, roll, pitch, yaw
    (Eq. 59-64; the y row carries the E/F terms of Eq. 48 that Eq. 60 leaves out)."""
    rows = {
        "x": {"B": 1, "B'": 1, "D": 1, "D'": 1},
        "y": {"A": 1, "A'": 1, "C": 1, "C'": 1, "E": -1, "F": 1},
        "z": {"G": 1, "H": 1, "I": 1, "J": 1},
        "roll": {"G": 1, "H": -1, "I": -1, "J": 1},
        "pitch": {"G": -1, "H": -1, "I": 1, "J": 1},
        "yaw": {"E": 1, "F": 1},
    }
    a = np.zeros((len(AXIS_NAMES), len(COIL_NAMES)))
    for r, axis in enumerate(AXIS_NAMES):
        for coil, v in rows[axis].items():
            a[r, COIL_NAMES.index(coil)] = v
    return a


def distribution_matrix():
    """D (14 x 6): coil currents i = D u (Eq. 65-71, symbols fixed: erratum 7).

    i_B = i_B' = i_D = i_D' = u_x/4; i_A = i_A' = i_C = i_C' = u_y/4; i_E = i_F = u_yaw/2;
    i_G = (u_z + u_roll - u_pitch)/4, i_H = (u_z - u_roll - u_pitch)/4,
    i_I = (u_z - u_roll + u_pitch)/4, i_J = (u_z + u_roll + u_pitch)/4. A D = I.
    """
    cols = {
        "x": {"B": .25, "B'": .25, "D": .25, "D'": .25},
        "y": {"A": .25, "A'": .25, "C": .25, "C'": .25},
        "z": {"G": .25, "H": .25, "I": .25, "J": .25},
        "roll": {"G": .25, "H": -.25, "I": -.25, "J": .25},
        "pitch": {"G": -.25, "H": -.25, "I": .25, "J": .25},
        "yaw": {"E": .5, "F": .5},
    }
    d = np.zeros((len(COIL_NAMES), len(AXIS_NAMES)))
    for c, axis in enumerate(AXIS_NAMES):
        for coil, v in cols[axis].items():
            d[COIL_NAMES.index(coil), c] = v
    return d
