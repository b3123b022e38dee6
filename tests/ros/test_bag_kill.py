"""`maglev bag record -a`, killed with SIGKILL, then `maglev bag reindex`: the bag is valid,
``rosbags`` reads every message in it, and the loss is at most one chunk, within 1 s.

A publisher node in this process sends a pose and a numbered array per millisecond or so, each
stamped with the system clock as it is published. The recorder (its own process, as a user runs
it) flushes a chunk and rewrites ``metadata.yaml`` twice a second; a new ``metadata.yaml`` is how
this test sees a flush. It kills the recorder at six moments: before its first flush, and 0,
0.35, 0.7, 1.3 and 2.6 s after its first flush with messages (three phases of the first flush
period, then after the second and the third flush). The moments count from the first flush
only, so a recorder that flushed less often than every second would lose more than a second at
the later ones. The loss is measured on the messages' stamps: the newest stamp sent before the
kill minus the newest stamp in the repaired bag. Waits are bounded by timeouts only."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.timeout(180)

NS = "/bagkill"
POSE, ARRAY = f"{NS}/pose", f"{NS}/array"
MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
FLUSH_S = 1.0  # the loss bound: one chunk (the recorder flushes every 0.5 s) and its lag


class Source:
    """Publishes a PoseStamped and a Float64MultiArray [i, stamp] about every millisecond from a
    thread, each stamped with the system clock; ``newest`` is the stamp last sent [ns]."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bag_kill_source", namespace=NS, context=self.context)
        self.pose = self.node.create_publisher(PoseStamped, POSE, QOS)
        self.array = self.node.create_publisher(Float64MultiArray, ARRAY, QOS)
        self.newest = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        i = 0
        pose, array = PoseStamped(), Float64MultiArray()
        while not self._stop.is_set():
            stamp = time.time_ns()
            pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(stamp, 10**9)
            pose.pose.position.x = float(i)
            array.data = [float(i), float(stamp)]
            self.pose.publish(pose)
            self.array.publish(array)
            self.newest = stamp
            i += 1
            time.sleep(0.001)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=10)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def source():
    s = Source()
    yield s
    s.close()


def wait_for(condition, timeout_s=60.0, what="condition"):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


def metadata(path):
    """(inode, message_count) of the bag's metadata.yaml (a new inode per rewrite), both of
    the same version of the file."""
    with open(path / "metadata.yaml") as f:
        ino = os.fstat(f.fileno()).st_ino
        meta = yaml.safe_load(f.read())["rosbag2_bagfile_information"]
    return ino, meta["message_count"]


def flushed_topics(path):
    """The topics with messages in the bag's metadata.yaml as last rewritten."""
    with open(path / "metadata.yaml") as f:
        meta = yaml.safe_load(f.read())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]
            if t["message_count"]}


def record_and_kill(source, out, after_s):
    """Start `maglev bag record -a`, wait for its first flush with messages of both topics (the
    recorder subscribes to each when it discovers its publisher, up to a discovery period
    apart), then ``after_s``
    more (None: kill it as soon as its bag exists) and SIGKILL it. The moment counts from the
    first flush only, so that a recorder flushing less often than every second loses more
    than a second. Returns (newest stamp sent before the kill [ns], messages flushed then)."""
    proc = subprocess.Popen(MAGLEV + ["bag", "record", "-a", "-o", str(out), "--namespace", NS],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: (out / "metadata.yaml").is_file() or proc.poll() is not None,
                 what="the recorder's bag")
        assert proc.poll() is None, proc.stderr.read()
        seen = metadata(out)
        if after_s is not None:
            wait_for(lambda: {POSE, ARRAY} <= flushed_topics(out),
                     what="a flush with messages of both topics")
            kill_at = time.monotonic() + after_s
            while time.monotonic() < kill_at:  # the flushes until then
                seen = metadata(out)
                time.sleep(0.005)
        newest = source.newest
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return newest, seen[1]


def rosbags_read(path):
    """{topic: [decoded message]} and {topic: count} of a bag, by rosbags (Jazzy types)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    got, counts = {}, {}
    with Reader(Path(path)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
    return got, counts


@pytest.mark.parametrize("after_s", [0.0, 0.35, 0.7, 1.3, 2.6],
                         ids=lambda s: f"{s} s after the first flush")
def test_a_killed_recording_reindexed_reads_whole_and_loses_at_most_1s(source, tmp_path,
                                                                       after_s):
    out = tmp_path / "killed"
    newest, flushed = record_and_kill(source, out, after_s)
    with pytest.raises(Exception, match="magic"):  # no footer: rosbags refuses a killed MCAP
        rosbags_read(out)

    r = subprocess.run(MAGLEV + ["bag", "reindex", str(out)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert "was not closed" in r.stdout

    got, counts = rosbags_read(out)
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in meta["topics_with_message_count"]} == counts
    assert {t: len(m) for t, m in got.items() if m} == {t: n for t, n in counts.items() if n}
    assert sum(counts.values()) == meta["message_count"] >= flushed  # every flushed message
    # every message from the first recorded one on, none missing (no chunk lost in between)
    numbers = np.array([m.data[0] for m in got[ARRAY]])
    assert np.all(np.diff(numbers) == 1), np.unique(np.diff(numbers))
    poses = np.array([m.pose.position.x for m in got[POSE]])
    assert np.all(np.diff(poses) == 1), np.unique(np.diff(poses))
    # the loss, on the stamps: what was sent after the newest recorded stamp, up to the kill
    stamp = got[POSE][-1].header.stamp
    kept = {POSE: stamp.sec * 10**9 + stamp.nanosec, ARRAY: int(got[ARRAY][-1].data[1])}
    for topic, newest_kept in kept.items():
        lost_s = (newest - newest_kept) * 1e-9
        print(f"{topic}: {counts[topic]} messages kept; lost {lost_s:.3f} s")
        assert 0 <= lost_s <= FLUSH_S, (topic, lost_s)


def test_a_recorder_killed_before_its_first_flush_leaves_nothing_to_recover(source, tmp_path):
    out = tmp_path / "early"
    _, flushed = record_and_kill(source, out, None)
    assert flushed == 0  # its metadata counted no message when it was killed
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = subprocess.run(MAGLEV + ["bag", "reindex", str(out)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "nothing to recover" in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
