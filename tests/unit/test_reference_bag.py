"""The committed reference bag (bags/reference_demo: `maglev demo --lockstep`, the shipped demo
scenario on plant time; tests/ros/test_demo.py reruns it and compares): the independent
`rosbags` library opens it and decodes every message, every stack topic is at the control rate,
and its twelve steps meet the Fig. 15 targets of tests/closed_loop/test_step_response.py."""

import json
import pathlib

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


def test_the_demo_table_stored_with_the_bag_matches_a_fresh_analysis(steps):
    stored = json.loads((BAG / "scenario.json").read_text())["steps"]
    assert len(stored) == len(steps)
    for a, b in zip(stored, steps):
        assert a["axis"] == b["axis"]
        assert a["settling_ms"] == pytest.approx(b["settling_ms"])


def test_the_readme_shows_rows_of_this_bag_as_the_demo_prints_them():
    stored = json.loads((BAG / "scenario.json").read_text())["steps"]
    printed = plot.format_table(stored).splitlines()
    readme = (BAG.parents[1] / "README.md").read_text()
    block = readme[readme.index("  axis         step"):].split("```")[0].splitlines()
    rows = [line for line in block if line.split()[:1] in (["x"], ["roll"])]
    assert len(rows) == 2 and all(row in printed for row in rows), rows
