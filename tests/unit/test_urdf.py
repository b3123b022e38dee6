"""Tests of maglev_description.urdf: the URDF is the machine of maglev_description.machine.

The URDF is loaded with yourdfpy (no meshes) and its forward kinematics at the zero
configuration compared with values the tests compute from the machine's data themselves.
"""

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections import Counter

import numpy as np
import pytest
import yourdfpy

from maglev_description.machine import COIL_NAMES, DEFAULT, Geometry
from maglev_description.urdf import urdf

#: DEFAULT, and a machine of other distances, so that nothing is taken from DEFAULT by accident
OTHER = dataclasses.replace(DEFAULT, geometry=Geometry(a_m=0.06, b_m=0.045, c_m=0.03, e_m=0.03),
                            coils=())
MACHINES = {"default": DEFAULT, "other": OTHER}
TOL = 1e-12


def _name(name):
    return name.replace("'", "_prime")


@pytest.fixture(scope="module", params=sorted(MACHINES))
def case(request, tmp_path_factory):
    machine = MACHINES[request.param]
    text = urdf(machine)
    path = tmp_path_factory.mktemp("urdf") / "maglev.urdf"
    path.write_text(text)
    model = yourdfpy.URDF.load(str(path), load_meshes=False)
    return machine, text, model


def _pose(model, frame, base="maglev_base"):
    """(position, z axis) of ``frame`` in ``base`` at the model's zero configuration."""
    t = model.get_transform(frame, base)
    return t[:3, 3], t[:3, 2]


def _only(link, tag):
    (element,) = getattr(link, tag)
    return element


def test_the_robot_has_the_fourteen_coils_and_six_sensors_by_name(case):
    """Robot ``maglev``; the links are maglev_base, one coil_<c> per coil in COIL_NAMES with the
    prime written _prime, one hall_<s> per sensor, stops, body, magnet_<c>, hall_magnet_<s>."""
    machine, _, model = case
    assert model.robot.name == "maglev"
    coils = [f"coil_{_name(c)}" for c in COIL_NAMES]
    assert coils[:2] == ["coil_A", "coil_A_prime"] and len(coils) == 14
    sensors = [f"hall_{s}" for s in ("z1", "z2", "z3", "x1", "y1", "y2")]
    assert [s.name for s in machine.sensors] == ["z1", "z2", "z3", "x1", "y1", "y2"]
    expected = ({"maglev_base", "stops", "body"} | set(coils) | set(sensors)
                | {f"magnet_{_name(c)}" for c in COIL_NAMES}
                | {f"hall_magnet_{s.name}" for s in machine.sensors})
    assert set(model.link_map) == expected
    assert model.base_link == "maglev_base"


def test_every_coil_link_sits_at_the_coil_centre_with_z_along_its_axis(case):
    """coil_<c> in maglev_base: at magnet_body_m - offset_m * axis (Coil.centre_m), z = axis;
    joint maglev_base_to_coil_<c>, fixed, from maglev_base."""
    machine, _, model = case
    for coil in machine.coils:
        link = f"coil_{_name(coil.name)}"
        centre = np.array(coil.magnet_body_m) - coil.offset_m * np.array(coil.axis)
        np.testing.assert_allclose(centre, coil.centre_m, atol=TOL)
        position, z = _pose(model, link)
        np.testing.assert_allclose(position, centre, atol=TOL, err_msg=link)
        np.testing.assert_allclose(z, coil.axis, atol=TOL, err_msg=link)
        joint = model.joint_map[f"maglev_base_to_{link}"]
        assert (joint.type, joint.parent, joint.child) == ("fixed", "maglev_base", link)


def test_every_coil_is_drawn_and_collides_as_its_solenoid(case):
    """coil_<c>'s visual and collision: a cylinder of the solenoid's outer radius and length at
    the link origin; the visual's material is the coil's group."""
    machine, _, model = case
    for coil in machine.coils:
        link = model.link_map[f"coil_{_name(coil.name)}"]
        sol = (machine.levitating_solenoid if coil.group == "levitating"
               else machine.centering_solenoid)
        for element in (_only(link, "visuals"), _only(link, "collisions")):
            cylinder = element.geometry.cylinder
            assert cylinder.radius == pytest.approx(sol.outer_diameter_m / 2, abs=TOL)
            assert cylinder.length == pytest.approx(sol.length_m, abs=TOL)
            np.testing.assert_allclose(element.origin, np.eye(4), atol=TOL)
        assert _only(link, "visuals").material.name == coil.group


def test_every_sensor_sits_at_the_nominal_gap_from_its_magnet_facing_away_from_it(case):
    """hall_<s> in maglev_base: at the nominal gap from its magnet's face (docs/physics.md 5.1),
    HallSensor.magnet_body_m + (magnet length / 2 + HallChain.nominal_gap_m) * s, z = s; fixed
    to maglev_base; a box drawn."""
    machine, _, model = case
    reach = machine.hall.magnet_length_m / 2 + machine.hall.nominal_gap_m
    for sensor in machine.sensors:
        link = f"hall_{sensor.name}"
        expected = np.array(sensor.magnet_body_m) + reach * np.array(sensor.direction)
        position, z = _pose(model, link)
        np.testing.assert_allclose(position, expected, atol=TOL, err_msg=link)
        np.testing.assert_allclose(z, sensor.direction, atol=TOL, err_msg=link)
        joint = model.joint_map[f"maglev_base_to_{link}"]
        assert (joint.type, joint.parent) == ("fixed", "maglev_base")
        assert _only(model.link_map[link], "visuals").geometry.box is not None


def test_every_magnet_sits_on_the_body_where_the_machine_puts_it(case):
    """magnet_<c> in body: at Coil.magnet_body_m, z = coil axis, a cylinder of the coil's magnet;
    hall_magnet_<s> in body: at HallSensor.magnet_body_m, z = s, a cylinder of the chain's
    magnet; fixed to body. At q = 0 the same holds in maglev_base."""
    machine, _, model = case
    placed = [(f"magnet_{_name(c.name)}", c.magnet_body_m, c.axis,
               machine.levitating_magnet if c.group == "levitating" else machine.centering_magnet)
              for c in machine.coils]
    placed += [(f"hall_magnet_{s.name}", s.magnet_body_m, s.direction, None)
               for s in machine.sensors]
    for link, at, axis, magnet in placed:
        for base in ("body", "maglev_base"):
            position, z = _pose(model, link, base)
            np.testing.assert_allclose(position, at, atol=TOL, err_msg=f"{link} in {base}")
            np.testing.assert_allclose(z, axis, atol=TOL, err_msg=f"{link} in {base}")
        joint = model.joint_map[f"body_to_{link}"]
        assert (joint.type, joint.parent, joint.child) == ("fixed", "body", link)
        cylinder = _only(model.link_map[link], "visuals").geometry.cylinder
        diameter, length = ((magnet.diameter_m, magnet.length_m) if magnet else
                            (machine.hall.magnet_diameter_m, machine.hall.magnet_length_m))
        assert (cylinder.radius, cylinder.length) == pytest.approx((diameter / 2, length),
                                                                   abs=TOL)


def test_the_body_has_the_machines_mass_and_inertia_at_its_origin(case):
    """body's <inertial>: mass Body.mass_kg, inertia diag(ixx, iyy, izz) with zero products, at
    the link origin (the body frame is at the centre of mass)."""
    machine, _, model = case
    inertial = model.link_map["body"].inertial
    assert inertial.mass == machine.body.mass_kg
    np.testing.assert_array_equal(
        inertial.inertia,
        np.diag([machine.body.ixx_kgm2, machine.body.iyy_kgm2, machine.body.izz_kgm2]))
    np.testing.assert_allclose(inertial.origin, np.eye(4), atol=TOL)
    assert all(model.link_map[n].inertial is None for n in model.link_map if n != "body")


def test_the_body_floats_on_body_pose_from_the_base_origin(case):
    """body_pose: the only joint that is not fixed, floating, maglev_base -> body, at the
    identity; the body frame coincides with maglev_base at q = 0; yourdfpy counts 6 DOF."""
    _, _, model = case
    joint = model.joint_map["body_pose"]
    assert (joint.type, joint.parent, joint.child) == ("floating", "maglev_base", "body")
    np.testing.assert_allclose(joint.origin, np.eye(4), atol=TOL)
    assert [j.name for j in model.robot.joints if j.type != "fixed"] == ["body_pose"]
    assert model.num_dofs == 6
    np.testing.assert_allclose(model.get_transform("body", "maglev_base"), np.eye(4), atol=TOL)


def test_the_stops_show_the_travel_box_around_the_body_origin(case):
    """stops: fixed to maglev_base at its origin; a box of 2 * Stops.translation_m on each axis."""
    machine, _, model = case
    joint = model.joint_map["maglev_base_to_stops"]
    assert (joint.type, joint.parent, joint.child) == ("fixed", "maglev_base", "stops")
    np.testing.assert_allclose(joint.origin, np.eye(4), atol=TOL)
    box = _only(model.link_map["stops"], "visuals").geometry.box
    np.testing.assert_allclose(box.size, [2 * machine.stops.translation_m] * 3, atol=TOL)


def test_the_body_plates_span_the_magnets(case):
    """body's visuals: two plates of 2a x 2a at z = +e and z = -e (docs/physics.md 1.1)."""
    machine, _, model = case
    g = machine.geometry
    visuals = model.link_map["body"].visuals
    assert sorted(v.origin[2, 3] for v in visuals) == pytest.approx([-g.e_m, g.e_m], abs=TOL)
    for v in visuals:
        assert tuple(v.geometry.box.size[:2]) == pytest.approx((2 * g.a_m, 2 * g.a_m), abs=TOL)


def test_the_urdf_is_well_formed_and_refers_only_to_what_it_defines(case):
    """The text parses as XML with root <robot name="maglev">; link, joint and material names
    are unique; every joint's parent and child is a link, every link but the root is the child
    of exactly one joint; every material a visual names is defined; yourdfpy validates it."""
    _, text, model = case
    root = ET.fromstring(text)
    assert (root.tag, root.get("name")) == ("robot", "maglev")
    for tag in ("link", "joint", "material"):
        names = Counter(e.get("name") for e in root.findall(tag))
        assert names and max(names.values()) == 1, (tag, names.most_common(3))
    links = {e.get("name") for e in root.findall("link")}
    children = Counter(j.find("child").get("link") for j in root.findall("joint"))
    assert {j.find("parent").get("link") for j in root.findall("joint")} <= links
    assert set(children) == links - {"maglev_base"} and max(children.values()) == 1
    defined = {m.get("name") for m in root.findall("material")}
    assert {m.get("name") for m in root.iter("material") if m.find("color") is None} <= defined
    for number in (v for e in root.iter() for k, v in e.attrib.items()
                   if k in ("xyz", "rpy", "size", "radius", "length", "value")):
        assert all(math.isfinite(float(x)) for x in number.split())
    assert model.validate()
