"""The machine as a picture: what the display topics and ``maglev view`` draw, as pure functions.

Motions of micrometres are invisible beside a machine of centimetres, so the body is drawn with
its displacement and rotation from the nominal pose magnified by ``factor``: a position
``factor * (x, y, z)`` and the Z-Y-X angles ``factor * (roll, pitch, yaw)``. The coils are
coloured by their current on a diverging scale (blue at minus the limit, grey at zero, red at
plus the limit); a coil or sensor the stack named in a fault is drawn in ``FAILED_RGBA``.
Lengths in m, angles in rad, currents in A, colours RGBA in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from maglev_description.kinematics import quaternion_from_rpy, rotation_matrix_from_rpy
from maglev_description.machine import DEFAULT, Machine

#: Display topics' rate [Hz] (about 30; on plant time every ``display_every`` steps).
DISPLAY_RATE_HZ = 30.0
#: The default magnification of the body's motion: a 100 um step is drawn as 10 mm.
MAGNIFICATION = 100.0
ZERO_RGBA = (0.62, 0.62, 0.62, 1.0)
POSITIVE_RGBA = (0.85, 0.10, 0.10, 1.0)
NEGATIVE_RGBA = (0.10, 0.25, 0.90, 1.0)
FAILED_RGBA = (1.0, 0.0, 1.0, 1.0)
SENSOR_RGBA = (0.15, 0.65, 0.20, 1.0)
#: The moving body drawn at the true pose, at the estimate, and at the reference.
BODY_RGBA = {"truth": (0.80, 0.65, 0.20, 1.0), "estimate": (0.20, 0.75, 0.85, 0.45),
             "reference": (1.0, 0.95, 0.25, 0.30)}


def display_every(rate_hz: float, display_hz: float = DISPLAY_RATE_HZ) -> int:
    """Loop cycles between two display messages (at least 1): about ``display_hz``."""
    if not (np.isfinite(rate_hz) and rate_hz > 0 and np.isfinite(display_hz) and display_hz > 0):
        raise ValueError(f"display rate {display_hz!r} Hz at loop rate {rate_hz!r} Hz: both must "
                         "be finite and > 0")
    return max(1, int(round(rate_hz / display_hz)))


def magnified(pose6, factor: float) -> Tuple[np.ndarray, np.ndarray]:
    """The drawn body pose of ``pose6`` = (x, y, z, roll, pitch, yaw) relative to nominal:
    position ``factor * (x, y, z)`` [m] and the unit quaternion (w, x, y, z) of the Z-Y-X
    angles times ``factor``."""
    q = np.asarray(pose6, dtype=float)
    return factor * q[:3], np.array(quaternion_from_rpy(*(factor * q[3:6])))


def quaternion_products(a, b) -> np.ndarray:
    """Row-wise Hamilton products of quaternions (w, x, y, z): a (4,) or (n, 4), b (n, 4)."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def place(pose6, factor: float, local_positions, local_quaternions):
    """Poses in the base frame of parts fixed to the body (their positions (n, 3) [m] and
    quaternions (n, 4) in the body frame), the body drawn magnified: (positions, quaternions)."""
    t, q = magnified(pose6, factor)
    r = rotation_matrix_from_rpy(*(factor * np.asarray(pose6, float)[3:6]))
    return t + np.asarray(local_positions) @ r.T, quaternion_products(q, local_quaternions)


def current_rgba(currents, limit_a: float) -> np.ndarray:
    """The colour of each coil for its current [A]: grey at 0, red at +limit, blue at -limit
    (linear between; beyond the limit the end colour). (n, 4) float32."""
    i = np.asarray(currents, dtype=float)
    s = np.clip(i / limit_a, -1.0, 1.0)[:, None]
    zero, pos, neg = (np.array(c) for c in (ZERO_RGBA, POSITIVE_RGBA, NEGATIVE_RGBA))
    rgba = np.where(s >= 0, zero + s * (pos - zero), zero - s * (neg - zero))
    return rgba.astype(np.float32)


def axis_quaternion(axis) -> np.ndarray:
    """The unit quaternion (w, x, y, z) turning the z axis onto the unit vector ``axis``
    (a cylinder's axis; the shortest rotation, a half turn about x for -z)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    w = 1.0 + a[2]
    if w < 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -a[1], a[0], 0.0])  # (1 + z.a, z x a)
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class Part:
    """One drawn solid: ``kind`` 'cylinder' (size: diameter, diameter, length along its z) or
    'box' (size: x, y, z), its centre [m] and quaternion (w, x, y, z) in the frame it belongs
    to (the base for the stator's parts, the body frame for the body's), its colour."""

    name: str
    kind: str
    size: Tuple[float, float, float]
    position: Tuple[float, float, float]
    quaternion: Tuple[float, float, float, float]
    rgba: Tuple[float, float, float, float]


def _q(axis) -> Tuple[float, ...]:
    return tuple(float(v) for v in axis_quaternion(axis))


def coils(machine: Machine = DEFAULT) -> Tuple[Part, ...]:
    """The 14 solenoids, fixed to the base, in coil order (coloured grey: at zero current)."""
    out = []
    for c in machine.coils:
        s = machine.solenoid(c)
        out.append(Part(f"coil {c.name}", "cylinder",
                        (s.outer_diameter_m, s.outer_diameter_m, s.length_m),
                        tuple(float(v) for v in c.centre_m), _q(c.axis), ZERO_RGBA))
    return tuple(out)


def sensors(machine: Machine = DEFAULT) -> Tuple[Part, ...]:
    """The Hall sensors, fixed to the base at their nominal gap from their magnets' faces."""
    gap = machine.hall.magnet_length_m / 2 + machine.hall.nominal_gap_m
    out = []
    for s in machine.sensors:
        pos = np.asarray(s.magnet_body_m) + gap * np.asarray(s.direction)
        out.append(Part(f"sensor {s.name}", "box", (0.004, 0.004, 0.0015),
                        tuple(float(v) for v in pos), _q(s.direction), SENSOR_RGBA))
    return tuple(out)


def body(machine: Machine = DEFAULT, rgba=BODY_RGBA["truth"]) -> Tuple[Part, ...]:
    """The moving body in its own frame: a plate spanning the levitating magnets, the 14
    actuator magnets and the sensors' magnets."""
    g = machine.geometry
    out = [Part("body", "box", (2 * g.a_m - 0.012, 2 * g.a_m - 0.012, 0.006),
                (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), tuple(rgba))]
    for c in machine.coils:
        m = machine.magnet(c)
        out.append(Part(f"magnet {c.name}", "cylinder",
                        (m.diameter_m, m.diameter_m, m.length_m),
                        tuple(float(v) for v in c.magnet_body_m), _q(c.axis), tuple(rgba)))
    h = machine.hall
    for s in machine.sensors:
        out.append(Part(f"magnet {s.name}", "cylinder",
                        (h.magnet_diameter_m, h.magnet_diameter_m, h.magnet_length_m),
                        tuple(float(v) for v in s.magnet_body_m), _q(s.direction), tuple(rgba)))
    return tuple(out)
