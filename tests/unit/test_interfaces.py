"""Interface types by name, messages from and to plain data, and the pure parts of the
introspection verbs (name resolution, rate statistics, echo formatting)."""

import pytest
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from std_msgs.msg import Float64MultiArray

from maglev_tools import interfaces

from maglev_tools import introspect
from maglev_ros import cdr


def test_type_names_resolve_by_importing_the_package():
    assert interfaces.message_type("std_msgs/msg/Float64MultiArray") is Float64MultiArray
    assert interfaces.message_type("geometry_msgs/PoseStamped") is PoseStamped
    assert interfaces.service_type("rcl_interfaces/srv/SetParameters") is SetParameters


@pytest.mark.parametrize("name, why", [
    ("std_msgs/msg/Nope", "std_msgs.msg has no message 'Nope'"),
    ("no_pkg/msg/X", "no Python message package 'no_pkg'"),
    ("std_msgs/srv/Float64MultiArray", "is not a message type"),
    ("Float64MultiArray", "expected 'pkg/msg/Type'"),
])
def test_unknown_or_malformed_type_names_are_refused_with_the_reason(name, why):
    with pytest.raises(ValueError, match=why):
        interfaces.message_type(name)


def test_fill_sets_nested_fields_and_sequences_of_messages():
    req = interfaces.fill(SetParameters.Request(), {"parameters": [
        {"name": "setpoint.z", "value": {"type": 3, "double_value": 1e-4}}]})
    assert req.parameters[0].name == "setpoint.z"
    assert req.parameters[0].value.double_value == 1e-4
    pose = interfaces.fill(PoseStamped(), {"header": {"frame_id": "f"},
                                           "pose": {"position": {"z": 2.0}}})
    assert pose.header.frame_id == "f" and pose.pose.position.z == 2.0


@pytest.mark.parametrize("data, why", [
    ({"nope": 1}, "no field 'nope'"),
    ({"pose": {"position": {"z": "high"}}}, "field 'pose.position.z'"),
    ({"pose": 3}, "pose needs a mapping"),
])
def test_fill_refuses_unknown_fields_and_wrong_types_naming_the_field(data, why):
    with pytest.raises(ValueError, match=why):
        interfaces.fill(PoseStamped(), data)


def test_to_data_gives_plain_python_values_in_field_order():
    data = interfaces.to_data(cdr.array_msg([1.0, 2.0], "coil"))
    assert data == {"layout": {"dim": [{"label": "coil", "size": 2, "stride": 2}],
                               "data_offset": 0}, "data": [1.0, 2.0]}


def test_refusal_reads_success_flags_and_parameter_results():
    res = SetParameters.Response()
    assert interfaces.refusal(res) is None
    from rcl_interfaces.msg import SetParametersResult
    res.results = [SetParametersResult(successful=False, reason="out of range")]
    assert interfaces.refusal(res) == "out of range"
    from std_srvs.srv import Trigger
    assert interfaces.refusal(Trigger.Response(success=False)) == "no reason given"


def test_relative_names_resolve_in_the_stack_namespace():
    assert introspect.resolve("pose/truth", "/maglev") == "/maglev/pose/truth"
    assert introspect.resolve("/diagnostics", "/maglev") == "/diagnostics"
    assert introspect.resolve("pose", "/") == "/pose"


def test_rate_report_of_evenly_spaced_stamps_is_their_rate():
    r = introspect.rate_report([i * 1_000_000 for i in range(1001)])
    assert r["rate_hz"] == pytest.approx(1000.0)
    assert r["std_s"] == pytest.approx(0.0, abs=1e-12) and r["window"] == 1001
    assert introspect.rate_report([5]) is None


def test_echo_format_names_the_elements_of_a_labelled_array():
    text = introspect.format_message(cdr.array_msg([0.5, 0.25], "coil"), ["A", "A'"])
    assert "data:\n  A: 0.5\n  A': 0.25" in text
    assert "label: coil" in text
    # names of the wrong length are not applied
    assert "- 0.5" in introspect.format_message(cdr.array_msg([0.5, 0.25], "coil"), ["A"])


@pytest.mark.parametrize("cls, data, why", [
    ("lifecycle_msgs/srv/ChangeState", {"transition": {"id": 259}}, r"allowed \[0, 255\]"),
    ("std_msgs/msg/Int8", {"data": -200}, r"allowed \[-128, 127\]"),
    ("rcl_interfaces/srv/SetParameters",
     {"parameters": [{"name": "x", "value": {"type": 2, "integer_value": 2**70}}]},
     r"parameters\[0\].value.integer_value.*allowed"),
    ("geometry_msgs/msg/PoseWithCovariance", {"covariance": [1.0, 2.0]},
     "needs exactly 36 elements, got 2"),
    ("std_msgs/msg/Bool", {"data": 1}, "needs true or false"),
    ("std_msgs/msg/Float64MultiArray", {"data": [1.0, "x"]}, r"data\[1\].*needs a number"),
])
def test_fill_refuses_values_the_wire_would_wrap_or_pad(cls, data, why):
    """Without ROS_PYTHON_CHECK_FIELDS rclpy's setters accept anything: 259 in a uint8 would go
    out as 3 (ChangeState id 3 is activate), a short fixed array as leftover memory."""
    kind = "srv" if "/srv/" in cls else "msg"
    typ = interfaces.interface_type(cls, kind)
    with pytest.raises(ValueError, match=why):
        interfaces.fill(typ.Request() if kind == "srv" else typ(), data)


def test_fill_converts_integers_for_float_fields_and_octets():
    from std_msgs.msg import Byte, Float64MultiArray
    msg = interfaces.fill(Float64MultiArray(), {"data": [1, 2.5]})
    assert list(msg.data) == [1.0, 2.5]
    assert interfaces.fill(Byte(), {"data": 7}).data == b"\x07"
