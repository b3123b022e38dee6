"""The positioner as a URDF, built from the machine's geometry (``maglev_description.machine``).

``urdf(machine)`` returns the XML text (robot ``maglev``); nothing is read from or written to a
file. Units and frames are REP-103: metres, radians, kilograms, z up. Frames:

- ``maglev_base``: the root link, the stator frame (docs/physics.md section 1's base frame).
- ``coil_<c>`` (joint ``maglev_base_to_coil_<c>``, fixed): at ``Coil.centre_m``, link z along
  ``Coil.axis``; a cylinder of the coil's solenoid (outer radius, length), visual and collision.
- ``hall_<s>`` (joint ``maglev_base_to_hall_<s>``, fixed): sensor s at q = 0, at
  ``magnet_body_m + (magnet_length_m / 2 + nominal_gap_m) * direction`` (the nominal gap from
  the magnet's face, docs/physics.md 5.1), link z along ``HallSensor.direction`` (s, magnet to sensor).
- ``stops`` (joint ``maglev_base_to_stops``, fixed): at the base origin; a transparent box of
  +-``Stops.translation_m`` on each axis, the travel of the body origin.
- ``body`` (joint ``body_pose``, floating, at the base origin): the body frame at the centre of
  mass, coincident with ``maglev_base`` at q = 0; ``<inertial>`` from ``Body``; the two plates
  (2a x 2a at z = +-e).
- ``magnet_<c>`` (joint ``body_to_magnet_<c>``, fixed): at ``Coil.magnet_body_m``, z along the
  coil axis; ``hall_magnet_<s>`` (joint ``body_to_hall_magnet_<s>``): at
  ``HallSensor.magnet_body_m``, z along the sensor direction. Cylinders of their magnets.

A name's prime is written ``_prime`` (A' -> ``coil_A_prime``). A link's z axis is turned onto a
unit vector n by rpy = (0, acos(n_z), atan2(n_y, n_x)), i.e. R = Rz Ry (URDF's fixed-axis
roll-pitch-yaw).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Optional, Sequence

from maglev_description import scene
from maglev_description.machine import DEFAULT, Machine

#: Materials [r, g, b, a] by name; the coils' by group.
_COLOURS = {
    "centering": (0.85, 0.45, 0.15, 1.0),
    "stabilizing": (0.2, 0.6, 0.25, 1.0),
    "levitating": (0.75, 0.2, 0.2, 1.0),
    "magnet": (0.35, 0.35, 0.4, 1.0),
    "hall": (0.1, 0.1, 0.1, 1.0),
    "body": (0.8, 0.82, 0.85, 0.6),
    "stops": (1.0, 0.3, 0.3, 0.25),
}
#: Drawing only, no physics: thickness of a body plate and the Hall sensor's package [m].
PLATE_THICKNESS_M = 0.002
HALL_BOX_M = (0.004, 0.003, 0.0015)


def _num(v: float) -> str:
    return repr(float(v))


def _vec(v: Sequence[float]) -> str:
    return " ".join(_num(x) for x in v)


def _safe(name: str) -> str:
    return name.replace("'", "_prime")


def _rpy_z_onto(n: Sequence[float]) -> tuple:
    """rpy [rad] of the rotation Rz(atan2(ny, nx)) Ry(acos(nz)), which takes z onto unit n."""
    return (0.0, math.acos(max(-1.0, min(1.0, n[2]))), math.atan2(n[1], n[0]))


def _origin(parent: ET.Element, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(xyz), rpy=_vec(rpy))


def _shape(parent: ET.Element, tag: str, geometry: dict, material: Optional[str] = None,
           xyz=(0.0, 0.0, 0.0)) -> None:
    element = ET.SubElement(parent, tag)
    _origin(element, xyz)
    shape, attrib = next(iter(geometry.items()))
    ET.SubElement(ET.SubElement(element, "geometry"), shape, attrib)
    if material is not None:
        ET.SubElement(element, "material", name=material)


def _cylinder(diameter_m: float, length_m: float) -> dict:
    return {"cylinder": {"radius": _num(diameter_m / 2), "length": _num(length_m)}}


def _box(size) -> dict:
    return {"box": {"size": _vec(size)}}


def _link(robot: ET.Element, name: str) -> ET.Element:
    return ET.SubElement(robot, "link", name=name)


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str,
           xyz=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(joint, xyz, _rpy_z_onto(axis))
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)


def urdf(machine: Machine = DEFAULT) -> str:
    """The URDF (XML text, robot ``maglev``) of ``machine``; frames and names: module docstring."""
    robot = ET.Element("robot", name="maglev")
    for name, rgba in _COLOURS.items():
        ET.SubElement(ET.SubElement(robot, "material", name=name), "color", rgba=_vec(rgba))

    _link(robot, "maglev_base")
    for coil in machine.coils:
        sol, link = machine.solenoid(coil), f"coil_{_safe(coil.name)}"
        element = _link(robot, link)
        _shape(element, "visual", _cylinder(sol.outer_diameter_m, sol.length_m), coil.group)
        _shape(element, "collision", _cylinder(sol.outer_diameter_m, sol.length_m))
        _joint(robot, f"maglev_base_to_{link}", "fixed", "maglev_base", link, coil.centre_m,
               coil.axis)

    # the sensing points as the display draws them (scene.sensors: the nominal gap from the
    # magnet's face)
    for sensor, part in zip(machine.sensors, scene.sensors(machine)):
        link = f"hall_{_safe(sensor.name)}"
        # the package lies behind its sensing point, away from the magnet
        _shape(_link(robot, link), "visual", _box(HALL_BOX_M), "hall",
               (0.0, 0.0, HALL_BOX_M[2] / 2))
        _joint(robot, f"maglev_base_to_{link}", "fixed", "maglev_base", link, part.position,
               sensor.direction)

    travel = 2 * machine.stops.translation_m
    _shape(_link(robot, "stops"), "visual", _box((travel, travel, travel)), "stops")
    _joint(robot, "maglev_base_to_stops", "fixed", "maglev_base", "stops")

    b, g = machine.body, machine.geometry
    body = _link(robot, "body")
    inertial = ET.SubElement(body, "inertial")
    _origin(inertial)
    ET.SubElement(inertial, "mass", value=_num(b.mass_kg))
    ET.SubElement(inertial, "inertia", ixx=_num(b.ixx_kgm2), ixy="0.0", ixz="0.0",
                  iyy=_num(b.iyy_kgm2), iyz="0.0", izz=_num(b.izz_kgm2))
    plate = (2 * g.a_m, 2 * g.a_m, PLATE_THICKNESS_M)
    for z in (g.e_m, -g.e_m):
        _shape(body, "visual", _box(plate), "body", (0.0, 0.0, z))
    _joint(robot, "body_pose", "floating", "maglev_base", "body")

    for coil in machine.coils:
        mag, link = machine.magnet(coil), f"magnet_{_safe(coil.name)}"
        _shape(_link(robot, link), "visual", _cylinder(mag.diameter_m, mag.length_m), "magnet")
        _joint(robot, f"body_to_{link}", "fixed", "body", link, coil.magnet_body_m, coil.axis)
    hall = machine.hall
    for sensor in machine.sensors:
        link = f"hall_magnet_{_safe(sensor.name)}"
        _shape(_link(robot, link), "visual",
               _cylinder(hall.magnet_diameter_m, hall.magnet_length_m), "magnet")
        _joint(robot, f"body_to_{link}", "fixed", "body", link, sensor.magnet_body_m,
               sensor.direction)

    ET.indent(robot)
    return ET.tostring(robot, encoding="unicode")
