"""`maglev demo --lockstep`: the main job end to end with real node processes (the shipped
scenario, maglev_bringup/scenarios/demo.yaml). It exits 0 (every bound of the scenario's
`expect` holds), leaves a bag that the independent `rosbags` library opens and decodes, with
every loop topic at one message per plant step, the step table and the PNG, and it reproduces
the committed bags/reference_demo: `maglev bag diff --tolerance 1e-9` finds every loop topic equal
(floats within 1e-9 in SI units, every integer, stamp and length exact)."""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.timeout(600)

REFERENCE = pathlib.Path(__file__).resolve().parents[2] / "bags" / "reference_demo"
LOOP = ["/maglev/hall_voltages", "/maglev/coil_currents/command", "/maglev/coil_currents",
        "/maglev/pose", "/maglev/pose/truth", "/maglev/reference", "/maglev/axis_efforts"]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "demo", "--lockstep",
                        "-o", str(out)], capture_output=True, text=True, timeout=500)
    assert r.returncode == 0, r.stdout + r.stderr
    (bag,) = [p for p in out.iterdir() if p.is_dir()]
    return r.stdout, bag


def test_demo_prints_the_step_table_beside_the_paper_and_the_verdict(demo):
    stdout, _ = demo
    assert "Step responses" in stdout and "expect: every bound holds" in stdout
    for axis in ("x", "y", "z", "roll", "pitch", "yaw"):
        assert sum(line.split()[:1] == [axis] for line in stdout.splitlines()) >= 2


def test_demo_steps_meet_the_fig15_targets_of_the_offline_loop(demo):
    _, bag = demo
    report = json.loads((bag / "scenario.json").read_text())
    assert len(report["steps"]) == 12
    for row in report["steps"]:  # tests/closed_loop/test_step_response.py's targets
        assert row["settling_ms"] <= 110.0, row
        assert row["overshoot_pct"] <= 2.0, row
        assert 30.0 <= row["rise_ms"] <= 80.0, row


def test_demo_bag_opens_with_rosbags_and_every_loop_topic_has_one_message_per_step(
        demo, cycle_counts):
    _, bag = demo
    from rosbags.rosbag2 import Reader

    _, decoded, total = cycle_counts(bag)
    assert decoded == total
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections if c.topic in LOOP}
    truth = counts["/maglev/pose/truth"]
    assert truth > 7000  # 0.7 s to a settled lift-off, 12 holds of 0.5 s, landing
    # one message per plant step on each, from the first step to the last: none lost
    assert counts == {t: truth for t in LOOP}


# The committed bag reproduces bit for bit only on a CPU whose compiled code rounds as that of the
# machine that made it: numba compiles for the host, and FMA or AVX-512 change the last bits
# (with AVX2 and FMA but no AVX-512 the loop topics differ by at most 1e-11 over the whole run).
# Byte identity is what two runs on one machine give (tests/ros/test_scenario.py); against the
# reference the run must agree to 1e-9: 100x that rounding, and well under what any change of the
# loop gives (the Hall noise alone is 3.33 mV, a step 100 um), at every one of its 8030 steps.
TOLERANCE = 1e-9


def test_demo_reproduces_the_committed_reference_bag(demo):
    _, bag = demo
    r = subprocess.run([sys.executable, "-m", "maglev_tools.cli", "bag", "diff", str(REFERENCE),
                        str(bag), "--tolerance", str(TOLERANCE), "--topic", *LOOP],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{len(LOOP)} topics equal within {TOLERANCE:g}" in r.stdout


def test_demo_writes_the_png_next_to_the_bag(demo):
    _, bag = demo
    png = bag / f"{bag.name}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


DISPLAY = ("/maglev/markers", "/maglev/markers/estimate")


def test_demo_bag_holds_the_markers_decodable_at_about_30_hz_of_plant_time(demo):
    """The display topics are in the demo's MCAP with the visualization_msgs/msg/MarkerArray
    schema (rosbags reads and decodes every message with its own definitions), stamped on plant
    time at 25-35 Hz over the run; robot_description holds a URDF that yourdfpy parses."""
    _, bag = demo
    import io

    import yourdfpy
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = {c.topic: c for c in reader.connections}
        for topic in DISPLAY:
            assert conns[topic].msgtype == "visualization_msgs/msg/MarkerArray", topic
        stamps = {t: [] for t in DISPLAY}
        urdf_texts = []
        wanted = [conns[t] for t in (*DISPLAY, "/maglev/robot_description")]
        for conn, _, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/maglev/robot_description":
                urdf_texts.append(msg.data)
                continue
            assert msg.markers, conn.topic
            head = msg.markers[0].header
            assert all(m.header.frame_id == "maglev_base" for m in msg.markers)
            stamps[conn.topic].append(head.stamp.sec + head.stamp.nanosec * 1e-9)
        truth = [c for c in reader.connections if c.topic == "/maglev/pose/truth"]
        t_truth = [reader.deserialize(raw, c.msgtype).header.stamp for c, _, raw
                   in reader.messages(connections=truth)]
    span = (t_truth[-1].sec + t_truth[-1].nanosec * 1e-9) - (t_truth[0].sec + t_truth[0].nanosec * 1e-9)
    for topic, ts in stamps.items():
        assert np.all(np.diff(ts) > 0), topic
        assert 25.0 <= len(ts) / span <= 35.0, (topic, len(ts), span)
    (text,) = urdf_texts
    model = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False)
    assert len([n for n in model.link_map if n.startswith("coil_")]) == 14
