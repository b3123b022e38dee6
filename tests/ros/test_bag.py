"""The bag recorder against the real lockstep stack over DDS: every topic recorded at the stack's
full rate (-a), no message lost, every message decodable by ``rosbags``.

In lockstep one control cycle is one Hall sample, one command, one delivered-current message and
one truth pose (stamped with the plant's 1 ms steps), so loss shows as a gap in the truth stamps
or as counts that disagree over the window in which all four topics were being recorded."""

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import rclpy
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from maglev_tools import bag

from maglev_tools import process
from maglev_ros import contract

pytestmark = pytest.mark.timeout(120)

NS = "/bagtest"
LOOP = [f"{NS}/{t}" for t in (contract.HALL_VOLTAGES, contract.COIL_COMMAND, contract.COIL_CURRENTS,
                             contract.POSE_TRUTH)]
RECORD_S = 4.0
MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """The lockstep stack in its own namespace, recorded with ``maglev bag record -a`` (its own
    process, as a user runs it, with maglev's transport profile) for RECORD_S of wall time;
    yields (bag path, {"messages": n, "topics": m} as the command reported them)."""
    stack = process.Stack(domain_id=int(os.environ["ROS_DOMAIN_ID"]), lockstep=True,
                        namespace=NS, log_dir=tmp_path_factory.mktemp("bagstack"))
    stack.start(("controller", "driver"))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    client = process.Client("maglev_bag_test", namespace=NS, context=ctx)
    try:
        client.activate_driver(timeout_s=60.0)
        stack.start(("plant",))
        assert client.wait_for_nodes(["plant", "controller", "driver"], timeout_s=60.0)
        client.close()
        client = None
        out = tmp_path_factory.mktemp("bagrec") / "stack"
        r = subprocess.run(MAGLEV + ["bag", "record", "-a", "-o", str(out), "--namespace", NS,
                                     "--duration", str(RECORD_S)],
                           capture_output=True, text=True, timeout=90)
        print(r.stdout, r.stderr)
        assert r.returncode == 0, r.stderr
        done = re.search(r"maglev bag record: (\d+) messages on (\d+) topics", r.stdout)
        assert done, r.stdout
        assert all(stack.alive().values()), stack.alive()
        yield out, {"messages": int(done[1]), "topics": int(done[2])}
    finally:
        if client is not None:
            client.close()
        rclpy.try_shutdown(context=ctx)
        stack.stop()


def test_every_topic_of_the_stack_is_recorded(recording):
    path, result = recording
    info = bag.info(path)
    assert info["complete"]
    names = {t["name"] for t in info["topics"]}
    for t in LOOP + [f"{NS}/{contract.POSE}", f"{NS}/{contract.REFERENCE}", f"{NS}/{contract.AXIS_EFFORTS}",
                     contract.DIAGNOSTICS, "/clock"]:
        assert t in names, t
    counts = {t["name"]: t["count"] for t in info["topics"]}
    assert len(counts) == result["topics"] and sum(counts.values()) == result["messages"]
    assert min(counts[t] for t in LOOP) > 200  # the loop ran while it was recorded
    print(bag.format_info(info))


def test_rosbags_decodes_every_recorded_message(recording):
    path, result = recording
    typestore = get_typestore(Stores.EMPTY)
    n = 0
    with Reader(Path(path)) as reader:
        for conn in reader.connections:
            typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, _, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            if conn.topic in LOOP[:3]:
                assert msg.layout.dim[0].label in ("hall", "coil")
                assert len(msg.data) == msg.layout.dim[0].size
            n += 1
    assert n == result["messages"]


def test_no_message_of_the_loop_is_lost(recording):
    path, _ = recording
    times = {t: [] for t in LOOP}
    stamps = []
    for topic, _, log_time, msg in bag.read(path, topics=LOOP):
        times[topic].append(log_time)
        if topic == LOOP[3]:
            stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    # every 1 ms step of the plant is in the bag, once
    steps = np.diff(stamps)
    assert len(stamps) > 200 and np.all(steps == 1_000_000), np.unique(steps)
    # every message each (single) publisher sent while it was recorded: no sequence gaps
    seqs = {t: [] for t in LOOP}
    with open(path / "stack_0.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=LOOP):
            seqs[channel.topic].append(message.sequence)
    for topic, s in seqs.items():
        assert np.all(np.diff(np.sort(s)) == 1), (topic, np.unique(np.diff(np.sort(s))))
    # over the window in which all four were recorded, one message of each per cycle
    t0 = max(ts[0] for ts in times.values())
    t1 = min(ts[-1] for ts in times.values())
    in_window = {t: sum(1 for x in ts if t0 <= x <= t1) for t, ts in times.items()}
    assert max(in_window.values()) - min(in_window.values()) <= 3, in_window
    assert min(in_window.values()) > 200


def test_a_concurrent_stop_ends_a_recording_cleanly(tmp_path):
    """record() in a thread, stopped by an Event: the bag is complete (this is how a caller
    embeds the recorder); no stack needed, the graph alone has /rosout and /parameter_events."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    stop = threading.Event()
    out = {}
    try:
        th = threading.Thread(target=lambda: out.update(r=bag.record(
            tmp_path / "b", all_topics=True, stop=stop, context=ctx, poll_period_s=0.02)))
        th.start()
        stop.set()
        th.join(timeout=30)
        assert not th.is_alive()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert not out["r"].interrupted
    assert bag.info(tmp_path / "b")["complete"]
