"""The committed reference bag (bags/reference_demo: `maglev demo --lockstep`, the shipped demo
scenario on plant time; tests/ros/test_demo.py reruns it and compares): the independent
`rosbags` library opens it and decodes every message, every stack topic is at the control rate,
and its twelve steps meet the Fig. 15 targets of tests/closed_loop/test_step_response.py."""

import json
import pathlib

import numpy as np
import pytest

from maglev_tools import plot

STACK = ("hall_voltages", "coil_currents/command", "coil_currents", "pose", "pose/truth",
         "reference", "axis_efforts")

BAG = pathlib.Path(__file__).resolve().parents[2] / "bags" / "reference_demo"


def test_reference_bag_is_small_and_documented():
    size = sum(p.stat().st_size for p in BAG.iterdir())
    assert size < 8 * 2**20
    readme = (BAG.parent / "README.md").read_text()
    assert "reference_demo" in readme


def test_rosbags_decodes_every_message_and_every_stack_topic_has_one_message_per_step(
        cycle_counts):
    from rosbags.rosbag2 import Reader

    _, decoded, total = cycle_counts(BAG)
    assert decoded == total
    with Reader(BAG) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections
                  if c.topic.removeprefix("/maglev/") in STACK}
    truth = counts["/maglev/pose/truth"]
    assert truth > 7000  # 0.7 s to a settled lift-off, 12 holds of 0.5 s, landing
    # lockstep: one message per plant step on each stack topic, the first to the last, none lost
    assert len(counts) == len(STACK) and set(counts.values()) == {truth}, counts


@pytest.fixture(scope="module")
def steps():
    return plot.step_table(plot.load(BAG))


def test_the_twelve_steps_meet_the_fig15_targets(steps):
    assert [(r["axis"], r["step"] > 0) for r in steps] == [
        (a, up) for a in plot.AXES for up in (True, False)]
    for row in steps:
        assert row["settling_ms"] <= 110.0, row
        assert row["overshoot_pct"] <= 2.0, row
        assert 30.0 <= row["rise_ms"] <= 80.0, row
        bound = 1.2 if row["axis"] in ("x", "y", "z") else 30.0  # um | urad
        assert row["precision"] <= bound and row["precision_true"] <= bound, row


def _poses(topic):
    """{stamp [s]: (x, y, z, roll, pitch, yaw)} of a PoseStamped topic, read with rosbags and
    scipy's rotations (extrinsic x-y-z, ROS's roll-pitch-yaw): nothing of the product's."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    from scipy.spatial.transform import Rotation

    store, out = get_typestore(Stores.ROS2_JAZZY), {}
    with Reader(BAG) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            m = store.deserialize_cdr(raw, conn.msgtype)
            p, q = m.pose.position, m.pose.orientation
            rpy = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_euler("xyz")
            out[m.header.stamp.sec + m.header.stamp.nanosec * 1e-9] = (p.x, p.y, p.z, *rpy)
    return out


def test_the_demo_table_stored_with_the_bag_is_what_the_bag_shows():
    """Each stored step against a second reading of the bag: the step where the reference
    changes, 2 % settling as the first sample after which the true pose stays within 2 % of the
    step of the new reference, overshoot as the largest excursion beyond it."""
    stored = json.loads((BAG / "scenario.json").read_text())["steps"]
    ref, truth = _poses("/maglev/reference"), _poses("/maglev/pose/truth")
    t = np.array(sorted(set(ref) & set(truth)))
    r = np.array([ref[k] for k in t])
    y = np.array([truth[k] for k in t])
    changes = np.nonzero(np.abs(np.diff(r, axis=0)).max(axis=1) > 1e-7)[0] + 1
    moved = [(k, int(np.argmax(np.abs(r[k] - r[k - 1])))) for k in changes
             if t[k] > stored[0]["t_s"] - 0.01 and t[k] < stored[-1]["t_s"] + 0.01]
    assert len(moved) == len(stored) == 12, moved
    names = ("x", "y", "z", "roll", "pitch", "yaw")
    for (k, axis), row in zip(moved, stored):
        assert names[axis] == row["axis"] and abs(t[k] - row["t_s"]) <= 1.5e-3, (row, t[k])
        size = r[k, axis] - r[k - 1, axis]
        assert size == pytest.approx(row["step"], rel=1e-6)
        hold = (t >= t[k]) & (t <= t[k] + 0.5 + 1e-9)
        rel = (y[hold, axis] - r[k - 1, axis]) / size
        outside = np.nonzero(np.abs(rel - 1.0) > 0.02)[0]
        settling_ms = (t[hold][outside[-1] + 1] - t[k]) * 1e3
        assert settling_ms == pytest.approx(row["settling_ms"], abs=1.01), row
        assert max(0.0, rel.max() - 1.0) * 100 == pytest.approx(row["overshoot_pct"], abs=0.05)

def test_the_readme_shows_rows_of_this_bag_as_the_demo_prints_them():
    stored = json.loads((BAG / "scenario.json").read_text())["steps"]
    printed = plot.format_table(stored).splitlines()
    readme = (BAG.parents[1] / "README.md").read_text()
    block = readme[readme.index("  axis         step"):].split("```")[0].splitlines()
    rows = [line for line in block if line.split()[:1] in (["x"], ["roll"])]
    assert len(rows) == 2 and all(row in printed for row in rows), rows
