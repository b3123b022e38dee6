"""`maglev bag diff A B [--tolerance X] [--topic T ...] [--exclude T ...]`: per topic the first
differing message, or that the counts differ; exit 0 identical, 1 not, 2 an error.

The bags are written with the project's BagWriter from messages serialized by rosbags; B is A
with one change made on purpose, and received at other times (log times are not compared: two
runs never receive at the same instants)."""

import math

import numpy as np
import pytest

from maglev_tools import bag, cli
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
HALL, POSE, ROSOUT = "/maglev/hall_voltages", "/maglev/pose", "/rosout"
N = 300


def hall(i):
    return T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](
            dim=[T["std_msgs/msg/MultiArrayDimension"](label="hall", size=3, stride=3)],
            data_offset=0),
        data=np.array([0.1 * i, -0.2 * i, 1.5]))


def pose(i):
    stamp = T["builtin_interfaces/msg/Time"](sec=i // 1000, nanosec=(i % 1000) * 10**6)
    return T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="world"),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1e-6 * i, y=0.0, z=-1.5e-3),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))


def log(i, text):
    return T["rcl_interfaces/msg/Log"](
        stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0), level=20,
        name="maglev.controller", msg=text, file="c.py", function="f", line=1)


def write(path, change=None, drop=0, t0=10**18, rosout="levitating"):
    """A bag of N Hall samples and poses and 3 log lines; ``change(topic, i, msg)`` may alter a
    message before it is written, ``drop`` leaves out the last Hall samples."""
    types = {HALL: "std_msgs/msg/Float64MultiArray", POSE: "geometry_msgs/msg/PoseStamped",
             ROSOUT: "rcl_interfaces/msg/Log"}
    with bag.BagWriter(path) as w:
        topics = {name: w.add_topic(name, typ) for name, typ in types.items()}
        for i in range(N):
            msgs = [(HALL, hall(i)), (POSE, pose(i))] + ([(ROSOUT, log(i, rosout))]
                                                         if i % 100 == 0 else [])
            for name, msg in msgs:
                if name == HALL and i >= N - drop:
                    continue
                if change is not None:
                    change(name, i, msg)
                data = bytes(STORE.serialize_cdr(msg, types[name]))
                w.write(topics[name], data, t0 + i * 10**6)
    return path


@pytest.fixture(scope="module")
def a(tmp_path_factory):
    return write(tmp_path_factory.mktemp("diff") / "a")


def run(capsys, *argv):
    code = cli.main(["bag", "diff", *map(str, argv)])
    out = capsys.readouterr()
    lines = {line.split()[0]: line.split(None, 1)[1] for line in out.out.splitlines()
             if line.startswith("/")}
    return code, lines, out


def test_identical_bags_exit_0_with_a_line_per_topic(a, tmp_path, capsys):
    b = write(tmp_path / "b", t0=2 * 10**18)  # received at other times
    code, lines, out = run(capsys, a, b)
    assert code == 0, out
    assert lines == {HALL: f"identical ({N} messages)", POSE: f"identical ({N} messages)",
                     ROSOUT: "identical (3 messages)"}
    assert bag.diff(a, b).identical


def test_one_changed_message_exits_1_naming_the_topic_index_and_field(a, tmp_path, capsys):
    def change(name, i, msg):
        if name == POSE and i == 123:
            msg.pose.position.x += 1e-6
    code, lines, _ = run(capsys, a, write(tmp_path / "b", change))
    assert code == 1
    x = 1e-6 * 123
    assert lines[POSE] == f"message 123 differs: pose.position.x: {x!r} vs {x + 1e-6!r}"
    assert lines[HALL] == f"identical ({N} messages)"


def test_a_count_difference_is_named_with_both_counts(a, tmp_path, capsys):
    code, lines, _ = run(capsys, a, write(tmp_path / "b", drop=5))
    assert code == 1
    assert lines[HALL] == f"counts differ: {N} vs {N - 5} (the first {N - 5} identical)"
    assert lines[POSE] == f"identical ({N} messages)"


def test_the_tolerance_accepts_float_differences_within_it_and_nothing_else(a, tmp_path,
                                                                            capsys):
    def tiny(name, i, msg):
        if name == HALL:
            msg.data[0] += 1e-12 * (i % 3)
    b = write(tmp_path / "tiny", tiny)
    code, lines, _ = run(capsys, a, b)
    assert code == 1 and lines[HALL].startswith("message 1 differs: data[0]: 0.1 vs 0.1000000")
    code, lines, _ = run(capsys, a, b, "--tolerance", "1e-9")
    assert code == 0 and lines[HALL] == f"equal within 1e-09 ({N} messages)"

    def big(name, i, msg):
        if name == HALL and i == 7:
            msg.data[2] += 1e-6
    code, lines, _ = run(capsys, a, write(tmp_path / "big", big), "--tolerance", "1e-9")
    assert code == 1 and lines[HALL].startswith("message 7 differs: data[2]: 1.5 vs 1.500001")

    def text(name, i, msg):  # strings and integers stay exact under any tolerance
        if name == POSE and i == 9:
            msg.header.frame_id = "base"
        if name == HALL and i == 4:
            msg.layout.dim[0].size = 4
    code, lines, _ = run(capsys, a, write(tmp_path / "text", text), "--tolerance", "1")
    assert code == 1
    assert lines[POSE] == "message 9 differs: header.frame_id: 'world' vs 'base'"
    assert lines[HALL] == "message 4 differs: layout.dim[0].size: 3 vs 4"


def test_nan_equals_nan_under_a_tolerance(tmp_path, capsys):
    def nan(name, i, msg):
        if name == HALL and i == 2:
            msg.data[1] = math.nan

    def nan_and_tiny(name, i, msg):  # other bytes, so that the fields are compared
        nan(name, i, msg)
        if name == HALL and i == 2:
            msg.data[0] += 1e-12

    def number(name, i, msg):
        if name == HALL and i == 2:
            msg.data[1] = 0.0
    x, y = write(tmp_path / "x", nan), write(tmp_path / "y", nan_and_tiny)
    assert run(capsys, x, y)[0] == 1  # not the same bytes
    code, lines, _ = run(capsys, x, y, "--tolerance", "1e-9")
    assert code == 0 and lines[HALL] == f"equal within 1e-09 ({N} messages)"
    code, lines, _ = run(capsys, x, write(tmp_path / "z", number), "--tolerance", "1")
    assert code == 1 and lines[HALL].startswith("message 2 differs: data[1]: nan vs 0"), lines


def test_topics_that_differ_run_to_run_can_be_left_out(a, tmp_path, capsys):
    b = write(tmp_path / "b", rosout="levitating (run 2)")
    code, lines, _ = run(capsys, a, b)
    assert code == 1 and lines[ROSOUT].startswith("message 0 differs: msg: 'levitating' vs")
    code, lines, _ = run(capsys, a, b, "--exclude", ROSOUT)
    assert code == 0 and ROSOUT not in lines and len(lines) == 2
    code, lines, _ = run(capsys, a, b, "--topic", HALL, POSE)
    assert code == 0 and set(lines) == {HALL, POSE}


def test_a_topic_in_one_bag_only_differs(a, tmp_path, capsys):
    b = tmp_path / "b"
    with bag.BagWriter(b) as w:
        t = w.add_topic("/extra", "std_msgs/msg/Float64MultiArray")
        w.write(t, bytes(STORE.serialize_cdr(hall(0), "std_msgs/msg/Float64MultiArray")), 1)
    code, lines, _ = run(capsys, a, b)
    assert code == 1
    assert lines["/extra"] == "only in B (1 messages)"
    assert lines[HALL] == f"only in A ({N} messages)"


def test_errors_exit_2_with_a_one_line_reason(a, tmp_path, capsys):
    for argv, why in (((a, tmp_path / "nope"), "no such bag"),
                      ((a, a, "--tolerance", "-1"), "tolerance -1.0 is invalid"),
                      ((a, a, "--tolerance", "nan"), "tolerance nan is invalid"),
                      ((a, a, "--topic", "/nope"), "topic '/nope' is in neither bag")):
        code, _, out = run(capsys, *argv)
        assert code == 2, argv
        assert why in out.err and len(out.err.strip().splitlines()) == 1, out.err
