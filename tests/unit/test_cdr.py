"""The CDR codec of the 1 kHz path: its bytes are rclpy's serialize_message output (same length,
same bytes but the alignment padding, which rclpy leaves uninitialised), they deserialise to the
same message, and the decoder reads any Float64MultiArray rclpy writes (other labels, several
dimensions, empty) and refuses what is not one."""

import math
import struct

import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from maglev_ros import cdr


def same_cdr(ours: bytes, msg) -> None:
    theirs = serialize_message(msg)
    assert len(ours) == len(theirs)
    differ = [k for k, (a, b) in enumerate(zip(ours, theirs)) if a != b]
    assert all(ours[k] == 0 for k in differ), differ  # only padding, zero in ours
    assert deserialize_message(ours, type(msg)) == msg


@pytest.mark.parametrize("label, n", [("coil", 14), ("hall", 6), ("axis", 6), ("", 3),
                                      ("abc", 1), ("x" * 13, 2)])
def test_array_encoding_is_what_serialize_message_writes(label, n):
    values = [0.1 * k - 0.3 for k in range(n)]
    same_cdr(cdr.ArrayMessage(label, n).encode(values), cdr.array_msg(values, label))


@pytest.mark.parametrize("frame", ["maglev_base", "", "a", "abcdefgh"])
def test_pose_encoding_is_what_serialize_message_writes(frame):
    pose = [1e-4, -2e-5, 3e-6, 1e-3, -2e-3, 5e-4]
    same_cdr(cdr.PoseEncoder(frame).encode(pose, 12, 345_000_000),
             cdr.pose_msg(pose, Time(sec=12, nanosec=345_000_000), frame))


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234])
def test_clock_encoding_is_what_serialize_message_writes(ns):
    from rosgraph_msgs.msg import Clock

    same_cdr(cdr.encode_clock(ns), Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)))


def _msg(dims, data):
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label=lab, size=s, stride=s) for lab, s in dims]
    m.data = data
    return serialize_message(m)


@pytest.mark.parametrize("dims, data", [
    ([("coil", 14)], [0.5] * 14), ([], [1.0, 2.0]), ([("a", 2), ("bb", 1), ("ccc", 2)], [3.0]),
    ([("hall", 6)], []), ([("z", 1)], [math.inf, math.nan]),
])
def test_decode_reads_what_rclpy_writes(dims, data):
    label, values = cdr.decode_array(_msg(dims, data))
    assert label == (dims[0][0] if dims else "")
    assert len(values) == len(data)
    assert all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(values, data))


@pytest.mark.parametrize("raw, why", [
    (b"", "0 bytes, too few for a CDR header"), (b"\x00\x01\x00", "3 bytes, too few"),
    (b"\x07\x01\x00\x00" + bytes(20), "unknown CDR encapsulation 0701"),
    (_msg([("coil", 14)], [0.5] * 14)[:-9], "truncated data \\(14 values announced\\)")])
def test_decode_refuses_bytes_that_are_not_an_array_saying_why(raw, why):
    with pytest.raises(ValueError, match=why):
        cdr.decode_array(raw)


@pytest.mark.parametrize("data, why", [
    ([0.1] * 13, "13 values, expected 14"), ([math.nan] + [0.0] * 13, "non-finite value at index 0"),
    ([0.0] * 13 + [math.inf], "non-finite value at index 13"),
    ([0.0] * 5 + [1e6] + [0.0] * 8, "value 1e\\+06 at index 5 beyond \\+-10"),
])
def test_read_raw_array_checks_like_read_array(data, why):
    raw = _msg([("coil", len(data))], data)
    with pytest.raises(ValueError, match=why):
        cdr.read_raw_array(raw, 14, "cmd", max_abs=10.0)
    with pytest.raises(ValueError, match=why):  # the fast read of the expected layout
        cdr.read_raw_array(raw, 14, "cmd", max_abs=10.0, layout=cdr.ArrayMessage("coil", 14))
    with pytest.raises(ValueError, match=why):
        cdr.read_array(cdr.array_msg(data, "coil"), 14, "cmd", max_abs=10.0)


def test_read_raw_array_returns_the_values():
    vals = [0.01 * k for k in range(14)]
    assert cdr.read_raw_array(_msg([("coil", 14)], vals), 14, "cmd", max_abs=10.0) == vals


def test_read_raw_array_refuses_inf_without_a_limit_too():
    with pytest.raises(ValueError, match="non-finite value at index 1"):
        cdr.read_raw_array(_msg([("coil", 2)], [0.0, math.inf]), 2, "x")
    with pytest.raises(ValueError, match="non-finite value at index 0"):
        cdr.read_raw_array(_msg([("coil", 2)], [-math.inf, 0.0]), 2, "x")


@pytest.mark.parametrize("dims, data", [
    ([("coil", 14)], [0.25 * k - 1.0 for k in range(14)]),  # the expected layout
    ([("hall", 14)], [0.5] * 14), ([("coil", 13)], [0.5] * 13), ([], [1.0, 2.0]),
    ([("coil", 7), ("x", 2)], [0.1] * 14),
])
def test_values_of_the_expected_layout_or_any_other_are_what_rclpy_wrote(dims, data):
    """ArrayMessage.values reads the bytes serialize_message wrote, whatever their layout."""
    assert list(cdr.ArrayMessage("coil", 14).values(_msg(dims, data))) == data


def test_huge_finite_values_within_the_limit_are_accepted():
    """Their sum overflows to inf; still none is refused."""
    vals = [1.7e308, 1.7e308, -1.0]
    assert cdr.read_raw_array(_msg([("coil", 3)], vals), 3, "x") == vals


def _pose_bytes(frame, stamp, pos, quat_xyzw):
    from geometry_msgs.msg import PoseStamped

    m = PoseStamped()
    m.header.stamp = stamp
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y, m.pose.position.z = pos
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = quat_xyzw
    return serialize_message(m)


@pytest.mark.parametrize("frame", ["maglev_base", "", "a", "abc", "abcdefgh", "x" * 13])
def test_read_raw_pose_reads_the_stamp_and_pose_rclpy_wrote(frame):
    """The stamp and position are the message's; roll, pitch, yaw are scipy's Z-Y-X Euler angles
    of its quaternion (an independent conversion), for every alignment of the frame_id."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_euler("ZYX", [0.3, -0.2, 0.1]).as_quat()  # x, y, z, w
    raw = _pose_bytes(frame, Time(sec=7, nanosec=123_456_789), (1e-4, -2e-5, 3e-6), q)
    pose = cdr.read_raw_pose(raw)
    assert cdr.read_raw_stamp(raw) == 7_123_456_789
    assert list(pose[:3]) == [1e-4, -2e-5, 3e-6]
    yaw, pitch, roll = Rotation.from_quat(q).as_euler("ZYX")
    assert pose[3:] == pytest.approx([roll, pitch, yaw], abs=1e-12)


def test_read_raw_stamp_reads_the_header_stamp_rclpy_wrote():
    """The stamp of a PoseStamped and of a Clock (both begin with a time) as rclpy wrote them;
    bytes too short for one are refused."""
    from rosgraph_msgs.msg import Clock

    raw = _pose_bytes("maglev_base", Time(sec=3, nanosec=999_999_999), (0.0,) * 3,
                      (0.0, 0.0, 0.0, 1.0))
    assert cdr.read_raw_stamp(raw) == 3_999_999_999
    assert cdr.read_raw_stamp(serialize_message(Clock(clock=Time(sec=-2, nanosec=5)))) == (
        -2 * 10**9 + 5)
    with pytest.raises(ValueError, match="no header stamp"):
        cdr.read_raw_stamp(raw[:10])


def test_big_endian_bytes_are_read_in_their_byte_order():
    """A PoseStamped in big-endian CDR (encapsulation 00 00), laid out by hand after the IDL
    (stamp, frame_id with its NUL, padding to 8 counted from the end of the header, position,
    orientation x y z w): rclpy writes only little endian, so this is the branch's one check."""
    frame = b"ab\x00"
    head = b"\x00\x00\x00\x00" + struct.pack(">iI", -3, 250_000_000)
    head += struct.pack(">I", len(frame)) + frame
    head += bytes(-(len(head) - 4) % 8)
    pose = (1e-4, -2e-5, 3e-6, 0.0, 0.0, math.sin(0.05), math.cos(0.05))  # yaw 0.1 rad
    raw = head + struct.pack(">7d", *pose)
    assert cdr.read_raw_stamp(raw) == -3 * 10**9 + 250_000_000
    assert list(cdr.read_raw_pose(raw)) == pytest.approx([1e-4, -2e-5, 3e-6, 0.0, 0.0, 0.1],
                                                         abs=1e-15)
    little = b"\x00\x01" + raw[2:]  # the same bytes read as little endian are something else
    assert cdr.read_raw_stamp(little) != cdr.read_raw_stamp(raw)


@pytest.mark.parametrize("reader", [cdr.read_raw_stamp, cdr.read_raw_pose, cdr.decode_array])
@pytest.mark.parametrize("raw", [b"\x00\x02\x00\x00" + bytes(60),
                                 b"\x01\x01\x00\x00" + bytes(60), b"\x00\x01"])
def test_an_unknown_encapsulation_or_a_short_header_is_refused_by_every_reader(reader, raw):
    """XCDR2 (00 02), a nonzero first byte, two bytes: no reader guesses a byte order."""
    with pytest.raises(ValueError, match="CDR"):
        reader(raw)


@pytest.mark.parametrize("raw, why", [
    (_pose_bytes("f", Time(), (0.0, math.nan, 0.0), (0.0, 0.0, 0.0, 1.0)), "non-finite"),
    (_pose_bytes("f", Time(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 2.0)), "unit quaternion"),
    (_pose_bytes("f", Time(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))[:-1], "too few"),
    (b"\x00\x01\x00\x00\x01\x00", "not a PoseStamped"),
    (b"\x07\x01\x00\x00" + bytes(60), "encapsulation"),
    (b"", "not a PoseStamped"),
], ids=["nan position", "quaternion of norm 2", "one byte short", "six bytes",
        "encapsulation 07 01", "empty"])  # by name: rclpy leaves the padding bytes unset
def test_read_raw_pose_refuses_what_is_not_a_valid_pose(raw, why):
    with pytest.raises(ValueError, match=why):
        cdr.read_raw_pose(raw)
