"""The display topics' numerics (maglev_description.scene) and bytes (maglev_ros.display),
checked against independent methods: scipy's Rotation for the magnified body, rclpy's own
serialiser of message objects for the MarkerArray template, and the stack's fault reports."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from maglev_description import scene
from maglev_description.machine import COIL_NAMES, DEFAULT
from maglev_ros import display

POSE = np.array([1e-4, -3e-5, 2e-5, 2e-4, -1e-3, 5e-4])


def test_the_drawn_body_is_the_pose_scaled_about_nominal_as_scipy_rotates_it():
    """magnified: position factor * (x, y, z); orientation the Z-Y-X angles times the factor
    (scipy's intrinsic 'ZYX' Euler rotation, quaternion (x, y, z, w) reordered)."""
    t, q = scene.magnified(POSE, 100.0)
    np.testing.assert_allclose(t, 100.0 * POSE[:3])
    r = Rotation.from_euler("ZYX", 100.0 * POSE[[5, 4, 3]])
    xyzw = r.as_quat()
    expected = np.array([xyzw[3], *xyzw[:3]])
    assert np.allclose(q, expected) or np.allclose(q, -expected)


def test_parts_on_the_body_move_with_it_as_a_rigid_frame():
    """place: a part at p (body frame) is drawn at t + R p, its orientation R q_part (scipy)."""
    parts = scene.body(DEFAULT)
    pos = np.array([p.position for p in parts])
    quat = np.array([p.quaternion for p in parts])
    at, qs = scene.place(POSE, 50.0, pos, quat)
    r = Rotation.from_euler("ZYX", 50.0 * POSE[[5, 4, 3]])
    np.testing.assert_allclose(at, 50.0 * POSE[:3] + r.apply(pos), atol=1e-15)
    for q_part, q_out in zip(quat, qs):
        want = (r * Rotation.from_quat([*q_part[1:], q_part[0]])).as_quat()
        got = np.array([*q_out[1:], q_out[0]])
        assert np.allclose(got, want) or np.allclose(got, -want)


def test_a_cylinder_is_turned_onto_its_axis():
    """axis_quaternion maps z onto the axis (scipy applies it), also for -z and for x."""
    for axis in ([1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [0.6, 0, 0.8]):
        w, x, y, z = scene.axis_quaternion(axis)
        np.testing.assert_allclose(Rotation.from_quat([x, y, z, w]).apply([0, 0, 1]), axis,
                                   atol=1e-12)


def test_the_current_colours_run_blue_grey_red_and_stop_at_the_limit():
    rgba = scene.current_rgba([-2.0, -4.0, 0.0, 1.0, 2.0, 3.0], 2.0)
    np.testing.assert_allclose(rgba[0], scene.NEGATIVE_RGBA, atol=1e-7)
    np.testing.assert_allclose(rgba[1], scene.NEGATIVE_RGBA, atol=1e-7)
    np.testing.assert_allclose(rgba[2], scene.ZERO_RGBA, atol=1e-7)
    np.testing.assert_allclose(rgba[3], (np.array(scene.ZERO_RGBA) + scene.POSITIVE_RGBA) / 2,
                               atol=1e-7)
    np.testing.assert_allclose(rgba[4], scene.POSITIVE_RGBA, atol=1e-7)
    np.testing.assert_allclose(rgba[5], scene.POSITIVE_RGBA, atol=1e-7)


def test_the_display_cadence_is_about_30_hz_and_refuses_nonsense():
    assert scene.display_every(1000.0) == 33  # 30.3 Hz on plant time
    assert scene.display_every(2000.0) == 67
    assert scene.display_every(10.0) == 1
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="display rate"):
            scene.display_every(bad)


def _marker(kind: int, ns: str, ident: int, text: str = "") -> Marker:
    m = Marker()
    m.header.frame_id, m.ns, m.id, m.type, m.text = "maglev_base", ns, ident, kind, text
    m.scale.x = m.scale.y = m.scale.z = 0.01
    return m


def test_the_template_writes_what_rclpy_serialises_from_message_objects():
    """Bytes written into the template decode (rclpy's own deserialiser) to the MarkerArray
    filled field by field with the same values, every field of every marker, and their padding
    bytes are zeros (rosbags' encoder of the same message gives the same bytes)."""
    kinds = [Marker.CYLINDER, Marker.CUBE, Marker.TEXT_VIEW_FACING, Marker.CUBE]
    make = lambda: [_marker(k, f"n{i % 2}", i, "label: 7" if k == Marker.TEXT_VIEW_FACING else "")
                    for i, k in enumerate(kinds)]
    template = display.MarkerTemplate(make())
    rng = np.random.default_rng(1)
    pos = rng.normal(size=(4, 3))
    quat = rng.normal(size=(4, 4))
    rgba = rng.uniform(size=(4, 4)).astype(np.float32)
    stamp = 1_798_189_550_761_960_485
    raw = template.write(stamp, pos, quat, rgba)
    expected = make()
    for m, p, q, c in zip(expected, pos, quat, rgba):
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = p
        m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z = q
        m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in c)
    assert deserialize_message(raw, MarkerArray) == MarkerArray(markers=expected)
    store = get_typestore(Stores.ROS2_JAZZY)
    name = "visualization_msgs/msg/MarkerArray"
    assert bytes(store.serialize_cdr(store.deserialize_cdr(raw, name), name)) == raw


class _Node:
    """What a display asks of its node: publishers that keep what they are given."""

    def __init__(self):
        self.sent = {}

    def get_namespace(self):
        return "/maglev"

    def create_publisher(self, _type, topic, _qos):
        node = self

        class Pub:
            def publish(self, msg):
                node.sent.setdefault(topic, []).append(msg)
        return Pub()

    def create_subscription(self, _type, topic, callback, _qos, raw=False):
        return (topic, callback)


P = {"display.enabled": True, "display.magnification": 100.0, "display.rate_hz": 30.0}


def _status(values):
    s = DiagnosticStatus(name="/maglev/controller: control loop")
    s.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return DiagnosticArray(status=[s])


def test_the_plant_display_draws_the_truth_the_currents_and_what_the_stack_named_failed():
    """markers: the body's plate at the magnified pose, each coil coloured by its current, a
    coil and a sensor named by the stack (driver report, controller status) in FAILED_RGBA, and
    not named any more once the controller's status no longer lists them; display/plant holds
    t, the pose and the currents; the URDF is published once."""
    node = _Node()
    d = display.PlantDisplay(node, 1000.0, P)
    subs = dict(d.subscriptions)
    currents = np.linspace(-2.0, 2.0, len(COIL_NAMES))
    assert [d.due() for _ in range(66)].count(True) == 2
    report = String(data='{"id": 1, "t_ns": null, "coils": ["G"], "text": "G open"}')
    subs["driver/coil_faults"](serialize_message(report))
    subs["driver/coil_faults"](b"\x00\x01\x00\x00junk")  # dropped, as malformed bytes
    subs["/diagnostics"](serialize_message(_status({"faulty_sensors": "z2", "lost_coils": ""})))
    subs["/diagnostics"](b"\x00\x01\x00\x00\xff\xff\xff\x7f/maglev/controller: control loop")
    d.publish(2_000_000_000, POSE, currents)
    subs["/diagnostics"](serialize_message(_status({"faulty_sensors": "", "lost_coils": ""})))
    d.faults.coil_report([], 1e12)  # long after the driver's report
    d.publish(3_000_000_000, POSE, currents)
    (urdf_msg,) = node.sent["robot_description"]
    assert "<robot" in urdf_msg.data
    first, second = (deserialize_message(raw, MarkerArray).markers
                     for raw in node.sent["markers"])
    coils = [m for m in first if m.ns == "coils"]
    sensors = {DEFAULT.sensor_names[m.id]: m for m in first if m.ns == "sensors"}
    rgba = lambda m: (m.color.r, m.color.g, m.color.b, m.color.a)
    expected = scene.current_rgba(currents, DEFAULT.current_limit_a)
    for m in coils:
        want = scene.FAILED_RGBA if COIL_NAMES[m.id] == "G" else expected[m.id]
        np.testing.assert_allclose(rgba(m), want, atol=1e-7)
    np.testing.assert_allclose(rgba(sensors["z2"]), scene.FAILED_RGBA, atol=1e-7)
    np.testing.assert_allclose(rgba(sensors["z1"]), scene.SENSOR_RGBA, atol=1e-7)
    again = [m for m in second if m.ns in ("coils", "sensors")]
    assert all(rgba(m) != pytest.approx(scene.FAILED_RGBA) for m in again)
    plate = next(m for m in first if m.ns == "body" and m.id == 0)
    np.testing.assert_allclose([plate.pose.position.x, plate.pose.position.y,
                                plate.pose.position.z], 100.0 * POSE[:3], atol=1e-15)
    assert (plate.header.stamp.sec, plate.header.stamp.nanosec) == (2, 0)
    legend = next(m for m in first if m.ns == "legend")
    assert "x100" in legend.text
    numbers = deserialize_message(node.sent["display/plant"][0], Float64MultiArray)
    assert numbers.layout.dim[0].label == "display_plant"
    np.testing.assert_allclose(numbers.data, [2.0, *POSE, *currents])


def test_display_parameters_switch_it_off_and_rescale_it_at_run_time():
    node = _Node()
    d = display.ControllerDisplay(node, 1000.0, P)
    d.set({"display.enabled": False})
    assert not any(d.due() for _ in range(100))
    d.set({"display.enabled": True, "display.magnification": 10.0})
    d.publish(0, POSE, np.zeros(6))
    markers = deserialize_message(node.sent["markers/estimate"][0], MarkerArray).markers
    body = next(m for m in markers if m.ns == "estimate" and m.id == 0)
    assert body.pose.position.x == pytest.approx(10.0 * POSE[0])
    assert "x10 " in next(m for m in markers if m.ns == "legend").text + " "
