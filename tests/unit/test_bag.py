"""Tests of maglev_tools.bag: rosbag2 (MCAP) bags written without rosbag2.

A recorder (its own rclpy Context, a background thread) records an in-process publisher (another
Context) of three message types; ``rosbags`` -- an independent implementation -- opens the bag
and decodes every message, which must equal what was sent. Waits are bounded by wall-clock
timeouts only (never asserted on); killed and truncated bags are made deterministically.
"""

import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from std_msgs.msg import Float64MultiArray

from maglev_tools import bag
from maglev_ros import cdr, contract, diagnostics

NS = "/bagunit"
ARRAY, POSE, DIAG = f"{NS}/array", f"{NS}/pose", f"{NS}/diagnostics"
N_ARRAY, N_POSE, N_DIAG = 300, 300, 60
#: deep enough that a publisher burst never overwrites a sample before the recorder has it
PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)


def wait_for(condition, timeout_s=20.0, period_s=0.01):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(period_s)


def make_messages():
    arrays, poses, diags = [], [], []
    for i in range(N_ARRAY):
        arrays.append(cdr.array_msg([i, -0.5 * i, 1e-9 * i, float(i) ** 0.5], "coil"))
    for i in range(N_POSE):
        m = PoseStamped()
        m.header.stamp.sec, m.header.stamp.nanosec = 100 + i // 1000, (i % 1000) * 1_000_000
        m.header.frame_id = contract.FRAME_ID
        m.pose.position.x, m.pose.position.y, m.pose.position.z = 1e-6 * i, -2e-6 * i, 3e-6
        m.pose.orientation.x, m.pose.orientation.w = 0.6, 0.8
        poses.append(m)
    for i in range(N_DIAG):
        st = diagnostics.status(f"maglev/node{i % 3}", "maglev", i % 4, f"message {i}",
                       {"cycles": i, "rate_hz": f"{1000 - i}.0", "empty": ""})
        diags.append(diagnostics.diagnostic_array(poses[i].header.stamp, [st, st]))
    return arrays, poses, diags


class Publisher:
    """An in-process publisher node in its own Context."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bag_test_publisher", context=self.context)
        self.pubs = {ARRAY: self.node.create_publisher(Float64MultiArray, ARRAY, PUB_QOS),
                     POSE: self.node.create_publisher(PoseStamped, POSE, PUB_QOS),
                     DIAG: self.node.create_publisher(DiagnosticArray, DIAG, PUB_QOS)}

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A bag of N_ARRAY arrays, N_POSE poses and N_DIAG diagnostics; (path, sent, result)."""
    out = tmp_path_factory.mktemp("bags") / "unit"
    arrays, poses, diags = make_messages()
    pub = Publisher()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    progress = []
    try:
        recorder = bag.Recorder(out, ["array", "pose", "diagnostics"], namespace=NS,
                                context=ctx, on_progress=progress.append,
                                progress_period_s=0.2, flush_period_s=0.2)
        stop = threading.Event()
        thread = threading.Thread(target=recorder.run, kwargs={"stop": stop})
        thread.start()
        try:
            wait_for(pub.matched)
            for i in range(max(N_ARRAY, N_POSE)):
                if i < N_ARRAY:
                    pub.pubs[ARRAY].publish(arrays[i])
                if i < N_POSE:
                    pub.pubs[POSE].publish(poses[i])
                if i < N_DIAG:
                    pub.pubs[DIAG].publish(diags[i])
                if i % 50 == 49:
                    time.sleep(0.02)
            want = N_ARRAY + N_POSE + N_DIAG
            wait_for(lambda: recorder.bag.message_count >= want)
            time.sleep(0.3)  # a late duplicate would show in the counts
        finally:
            stop.set()
            thread.join()
            result = recorder.close()
    finally:
        rclpy.try_shutdown(context=ctx)
        pub.close()
    return out, {ARRAY: arrays, POSE: poses, DIAG: diags}, result, progress


def rosbags_messages(path, store=None):
    """{topic: [decoded message]} and {topic: msgtype} of a bag, read with rosbags; the types
    come from the bag's own definitions unless a store is given."""
    typestore = store or get_typestore(Stores.EMPTY)
    out, types = {}, {}
    with Reader(Path(path)) as reader:
        if store is None:
            for conn in reader.connections:
                typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(typestore.deserialize_cdr(raw, conn.msgtype))
    return out, types


def check_array(got, sent):
    assert list(got.data) == list(sent.data)
    assert [d.label for d in got.layout.dim] == [d.label for d in sent.layout.dim]
    assert [d.size for d in got.layout.dim] == [d.size for d in sent.layout.dim]


def check_pose(got, sent):
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
        sent.header.stamp.sec, sent.header.stamp.nanosec)
    assert got.header.frame_id == sent.header.frame_id
    for a, b in ((got.pose.position, sent.pose.position),
                 (got.pose.orientation, sent.pose.orientation)):
        assert [getattr(a, k) for k in "xyz"] == [getattr(b, k) for k in "xyz"]
    assert got.pose.orientation.w == sent.pose.orientation.w


def check_diag(got, sent):
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
        sent.header.stamp.sec, sent.header.stamp.nanosec)
    assert len(got.status) == len(sent.status)
    for g, s in zip(got.status, sent.status):
        level = s.level[0] if isinstance(s.level, bytes) else s.level
        got_level = g.level[0] if isinstance(g.level, (bytes, bytearray)) else g.level
        assert (g.name, g.message, g.hardware_id, int(got_level)) == (
            s.name, s.message, s.hardware_id, int(level))
        assert [(kv.key, kv.value) for kv in g.values] == [(kv.key, kv.value)
                                                          for kv in s.values]


CHECKS = {ARRAY: check_array, POSE: check_pose, DIAG: check_diag}


# --- the recorded bag ---------------------------------------------------------------------------

def test_recorder_counts_every_message_and_reports_progress(recorded):
    _, sent, result, progress = recorded
    assert result.counts == {t: len(m) for t, m in sent.items()}
    assert result.messages == N_ARRAY + N_POSE + N_DIAG
    assert not result.skipped and not result.interrupted
    assert result.cpu_s > 0 and result.loop_cpu_s > 0 and result.cpu_per_message_us > 0
    assert progress and progress[-1].topics == 3
    assert "msg/s" in bag.format_progress(progress[-1])


@pytest.mark.parametrize("store", [None, Stores.ROS2_JAZZY],
                         ids=["the bag's own definitions", "the Jazzy typestore"])
def test_rosbags_decodes_every_message(recorded, store):
    path, sent, _, _ = recorded
    got, types = rosbags_messages(path, get_typestore(store) if store else None)
    assert types == {ARRAY: "std_msgs/msg/Float64MultiArray",
                     POSE: "geometry_msgs/msg/PoseStamped",
                     DIAG: "diagnostic_msgs/msg/DiagnosticArray"}
    for topic, messages in sent.items():
        assert len(got[topic]) == len(messages)
        for g, s in zip(got[topic], messages):
            CHECKS[topic](g, s)


def test_metadata_yaml_has_the_rosbag2_jazzy_fields(recorded):
    path, sent, _, _ = recorded
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["unit_0.mcap"]
    assert meta["message_count"] == N_ARRAY + N_POSE + N_DIAG
    assert meta["duration"]["nanoseconds"] > 0
    assert meta["starting_time"]["nanoseconds_since_epoch"] > 1_600_000_000 * 10**9
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    assert meta["ros_distro"] == "jazzy"
    assert meta["files"] == [{"path": "unit_0.mcap",
                              "starting_time": meta["starting_time"],
                              "duration": meta["duration"],
                              "message_count": meta["message_count"]}]
    hashes = {ARRAY: Float64MultiArray, POSE: PoseStamped, DIAG: DiagnosticArray}
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(topics) == set(sent)
    for name, t in topics.items():
        tm = t["topic_metadata"]
        assert t["message_count"] == len(sent[name])
        assert tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == bag.type_hash(tm["type"])
        assert tm["type_description_hash"].startswith("RIHS01_")
        assert bag.message_type(tm["type"]) is hashes[name]
        (qos,) = tm["offered_qos_profiles"]  # one publisher, as offered
        assert qos["reliability"] == "reliable" and qos["durability"] == "volatile"
        assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}  # infinite
        assert set(qos) == {"history", "depth", "reliability", "durability", "deadline",
                            "lifespan", "liveliness", "liveliness_lease_duration",
                            "avoid_ros_namespace_conventions"}


def test_mcap_has_the_ros2_profile_schemas_and_channel_metadata(recorded):
    path, _, _, _ = recorded
    with open(path / "unit_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        meta_records = list(reader.iter_metadata())
    assert header.profile == "ros2"
    assert "mcap" in header.library and "maglev" in header.library
    assert summary.statistics.chunk_count >= 1
    assert {s.name for s in summary.schemas.values()} == {
        "std_msgs/msg/Float64MultiArray", "geometry_msgs/msg/PoseStamped",
        "diagnostic_msgs/msg/DiagnosticArray"}
    for schema in summary.schemas.values():
        assert schema.encoding == "ros2msg"
        assert schema.data.decode() == bag.message_definition(schema.name)
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert qos[0]["reliability"] == "reliable"
        assert ch.metadata["topic_type_hash"] == bag.type_hash(
            summary.schemas[ch.schema_id].name)
    (rosbag2,) = [m for m in meta_records if m.name == "rosbag2"]
    assert yaml.safe_load(rosbag2.metadata["serialized_metadata"])["message_count"] == 660


def rosidl_hash(name):
    """The RIHS01 hash rosidl generated for ``pkg/msg/Type`` (its ``<Type>.json`` in the venv's
    share directory): the one the middleware announces."""
    import json
    pkg, _, typ = name.split("/")
    data = json.loads((Path(sys.prefix) / "share" / pkg / "msg" / f"{typ}.json").read_text())
    return next(h["hash_string"] for h in data["type_hashes"] if h["type_name"] == name)


@pytest.mark.parametrize("name", ["geometry_msgs/msg/PoseStamped",
                                  "diagnostic_msgs/msg/DiagnosticArray",
                                  "std_msgs/msg/Float64MultiArray", "rcl_interfaces/msg/Log"])
def test_schema_text_defines_the_type_completely_with_rosidls_hash(name):
    """The schema text alone (a fresh, empty typestore) rebuilds the type, and hashes to the
    RIHS01 that rosidl generated and bag.type_hash gives."""
    text = bag.message_definition(name)
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, name))
    assert store.hash_rihs01(name) == bag.type_hash(name) == rosidl_hash(name)


def test_schema_text_lists_every_dependency_once_after_the_type():
    text = bag.message_definition("geometry_msgs/msg/PoseStamped")
    sections = text.split("\n" + "=" * 80 + "\n")
    assert sections[0] == "std_msgs/Header header\ngeometry_msgs/Pose pose"
    names = [s.split("\n", 1)[0] for s in sections[1:]]
    assert sorted(names) == ["MSG: builtin_interfaces/Time", "MSG: geometry_msgs/Point",
                             "MSG: geometry_msgs/Pose", "MSG: geometry_msgs/Quaternion",
                             "MSG: std_msgs/Header"]
    diag = bag.message_definition("diagnostic_msgs/msg/DiagnosticArray")
    for dep in ("diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue",
                "std_msgs/Header", "builtin_interfaces/Time"):
        assert diag.count(f"MSG: {dep}\n") == 1
    assert "byte OK=0" in diag  # constants are part of the definition
    with pytest.raises(ValueError, match="typestore does not know"):
        bag.message_definition("no_such_pkg/msg/Thing")
    assert bag.type_hash("no_such_pkg/msg/Thing") == ""


def test_read_yields_the_sent_messages_in_log_time_order(recorded):
    path, sent, _, _ = recorded
    items = list(bag.read(path))
    assert len(items) == N_ARRAY + N_POSE + N_DIAG
    times = [t for _, _, t, _ in items]
    assert times == sorted(times)
    for topic, messages in sent.items():
        got = [m for t, _, _, m in items if t == topic]
        assert got == messages  # rclpy messages compare by value
    only = list(bag.read(path, topics=[POSE]))
    assert [m.message for m in only] == sent[POSE]
    assert {m.type_name for m in only} == {"geometry_msgs/msg/PoseStamped"}
    raw = next(iter(bag.read(path / "unit_0.mcap", topics=[ARRAY], raw=True)))
    assert isinstance(raw.message, bytes)


def test_info_and_format_info(recorded):
    path, sent, result, _ = recorded
    i = bag.info(path)
    assert i["complete"] and i["message_count"] == 660 and i["version"] == 9
    assert i["size"] == result.bytes == (path / "unit_0.mcap").stat().st_size
    assert i["duration_ns"] == i["end_ns"] - i["start_ns"] > 0
    assert {t["name"]: t["count"] for t in i["topics"]} == {t: len(m) for t, m in sent.items()}
    assert all(t["offered_qos_profiles"][0]["reliability"] == "reliable" for t in i["topics"])
    text = bag.format_info(i)
    assert "Storage id:        mcap" in text
    assert "Messages:          660" in text
    assert f"Topic: {POSE}" in text and "Count: 300" in text and "Count:  60" in text
    assert "not closed" not in text
    assert "Offered QoS: reliable, volatile" in bag.format_info(i, verbose=True)


# --- killed and truncated bags ------------------------------------------------------------------

def write_many(path, n, chunk_size=4096):
    """A BagWriter bag of n Float64MultiArray messages with small chunks; returns the payloads."""
    payloads = []
    from rclpy.serialization import serialize_message
    with bag.BagWriter(path, chunk_size=chunk_size) as w:
        t = w.add_topic("/a", "std_msgs/msg/Float64MultiArray")
        for i in range(n):
            data = serialize_message(cdr.array_msg([i, i + 0.25], "x"))
            payloads.append(data)
            w.write(t, data, 1_000_000_000 + i * 1000, 1_000_000_000 + i * 1000, i)
    return payloads


def test_a_truncated_mcap_reads_every_complete_chunk(tmp_path):
    full = tmp_path / "full"
    payloads = write_many(full, 2000)
    mcap = full / "full_0.mcap"
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 5
    size = mcap.stat().st_size
    for cut in (chunks[2].chunk_start_offset + chunks[2].chunk_length // 2,
                chunks[4].chunk_start_offset + chunks[4].chunk_length, size - 10, 30):
        cut_dir = tmp_path / f"cut{cut}"
        cut_dir.mkdir()
        shutil.copy(full / "metadata.yaml", cut_dir / "metadata.yaml")
        (cut_dir / "full_0.mcap").write_bytes(mcap.read_bytes()[:cut])
        complete = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        expected = 0
        with open(mcap, "rb") as f:
            for c in complete:
                expected += sum(1 for _ in _chunk_messages(f, c))
        got = list(bag.read(cut_dir, raw=True))
        assert [m.message for m in got] == payloads[:expected]
        assert bag.info(cut_dir)["message_count"] == expected
        assert not bag.info(cut_dir)["complete"]
        assert "not closed" in bag.format_info(bag.info(cut_dir))


def _chunk_messages(f, chunk_index):
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk
    f.seek(chunk_index.chunk_start_offset + 1 + 8)
    chunk = Chunk.read(ReadDataStream(f))
    return [r for r in breakup_chunk(chunk) if isinstance(r, Message)]


KILLED = textwrap.dedent("""
    import sys, time
    from rclpy.serialization import serialize_message
    from maglev_tools import bag
    from maglev_ros import cdr, contract, diagnostics
    w = bag.BagWriter(sys.argv[1], chunk_size=1 << 20)
    t = w.add_topic("/a", "std_msgs/msg/Float64MultiArray")
    for i in range(1500):
        if i == 1000:
            w.flush()
            print("flushed", flush=True)
        w.write(t, serialize_message(cdr.array_msg([i], "x")), 10**18 + i, 10**18 + i)
    time.sleep(60)
""")


def test_a_bag_whose_writer_was_killed_reads_up_to_its_last_flush(tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(out)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "flushed"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 1000  # as of the last flush
    got = list(bag.read(out))
    assert [list(m.message.data) for m in got] == [[float(i)] for i in range(1000)]
    i = bag.info(out)
    assert i["message_count"] == 1000 and not i["complete"]
    assert i["topics"][0]["type_description_hash"].startswith("RIHS01_")


# --- recorder options ---------------------------------------------------------------------------

def test_all_topics_skips_a_type_that_cannot_be_imported_and_ctrl_c_closes_the_bag(
        tmp_path, monkeypatch):
    real = bag.message_type

    def fake(name):
        if name == "diagnostic_msgs/msg/DiagnosticArray":
            raise ValueError(f"unknown message type {name!r} (test)")
        return real(name)

    monkeypatch.setattr(bag.recorder, "message_type", fake)  # the recorder's lookup
    pub = Publisher()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    seen = []

    def progress(p):  # Ctrl-C once the arrays are being recorded
        seen.append(p)
        if recorder.bag.topics.get(ARRAY) and recorder.bag.topics[ARRAY].count >= 10:
            raise KeyboardInterrupt

    try:
        recorder = bag.Recorder(tmp_path / "all", all_topics=True, context=ctx,
                                on_progress=progress, progress_period_s=0.05, log=seen.append)
        thread = threading.Thread(target=recorder.run, kwargs={"duration_s": 30.0})
        thread.start()
        try:
            wait_for(lambda: pub.pubs[ARRAY].get_subscription_count() > 0)
            while thread.is_alive():
                pub.pubs[ARRAY].publish(cdr.array_msg([1.0], "x"))
                time.sleep(0.005)
        finally:
            thread.join()
            result = recorder.close()
    finally:
        rclpy.try_shutdown(context=ctx)
        pub.close()
    assert result.interrupted
    assert DIAG in result.skipped and "unknown message type" in result.skipped[DIAG]
    assert any(isinstance(s, str) and DIAG in s for s in seen)  # the warning
    assert ARRAY in result.counts and POSE in result.counts  # POSE: published, no messages
    i = bag.info(tmp_path / "all")
    assert i["complete"]
    assert {t["name"]: t["count"] for t in i["topics"]}[ARRAY] == result.counts[ARRAY] >= 10
    got, _ = rosbags_messages(tmp_path / "all")
    assert len(got[ARRAY]) == result.counts[ARRAY]


def test_message_type_resolves_names_and_refuses_unknown_ones():
    assert bag.message_type("std_msgs/msg/Float64MultiArray") is Float64MultiArray
    assert bag.message_type("geometry_msgs/PoseStamped") is PoseStamped
    assert bag.message_type("diagnostic_msgs/msg/DiagnosticStatus") is DiagnosticStatus
    assert bag.message_type("diagnostic_msgs/msg/KeyValue") is KeyValue
    for bad, why in (("no_such_pkg/msg/Thing", "no Python message package"),
                     ("std_msgs/msg/NoSuchType", "has no message"),
                     ("std_msgs", "invalid message type name"),
                     ("std_srvs/srv/Trigger", "not a message type")):
        with pytest.raises(ValueError, match=why):
            bag.message_type(bad)


def test_bag_writer_refuses_an_existing_directory_and_bad_options(tmp_path):
    with pytest.raises(FileExistsError):
        bag.BagWriter(tmp_path)
    with pytest.raises(ValueError, match="compression"):
        bag.BagWriter(tmp_path / "x", compression="bzip2")
    with pytest.raises(ValueError, match="nothing to record"):
        bag.Recorder(tmp_path / "y", None, context=None)
    with pytest.raises(ValueError, match="invalid topic name"):
        bag.Recorder(tmp_path / "y", ["bad topic"], context=None)
    assert not (tmp_path / "y").exists()


def test_subscription_qos_matches_the_offers():
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    best = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    q = bag.subscription_qos([reliable, reliable])
    assert (q.reliability, q.durability, q.history, q.depth) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, HistoryPolicy.KEEP_LAST,
        bag.DEFAULT_DEPTH)
    assert bag.DEFAULT_DEPTH >= 10_000  # ten seconds of a 1 kHz topic may wait for the recorder
    assert bag.subscription_qos([reliable, best]).reliability == ReliabilityPolicy.BEST_EFFORT
    assert bag.subscription_qos([latched]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert bag.subscription_qos([latched, reliable]).durability == DurabilityPolicy.VOLATILE


def test_default_bag_path_is_rosbag2_style():
    import datetime
    p = bag.default_bag_path("bags", datetime.datetime(2026, 1, 2, 3, 4, 5))
    assert p == Path("bags/rosbag2_2026_01_02-03_04_05")


def test_info_of_a_missing_bag_says_so(tmp_path):
    with pytest.raises(FileNotFoundError):
        bag.info(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no .mcap"):
        bag.info(tmp_path / "empty")


def test_a_chunk_index_pointing_past_any_file_is_a_corrupt_bag_not_an_os_error(recorded,
                                                                              tmp_path):
    """A damaged chunk offset in the summary (2**60: the reader's seek fails with EINVAL, an
    OSError the file system never caused) is a ValueError naming the file, as any damage is.
    MCAP layout: the footer record (opcode 0x02) holds the summary's start and its CRC (0: not
    checked); a chunk index record (opcode 0x08) holds the chunk's offset after two times."""
    import shutil
    import struct
    path = recorded[0]
    bad = tmp_path / path.name
    shutil.copytree(path, bad)
    mcap = bad / f"{path.name}_0.mcap"
    b = bytearray(mcap.read_bytes())
    footer = len(b) - 8 - (1 + 8 + 20)
    assert b[footer] == 0x02
    (summary_start,) = struct.unpack_from("<Q", b, footer + 9)
    struct.pack_into("<I", b, footer + 9 + 16, 0)
    pos, damaged = summary_start, 0
    while pos < footer:
        (length,) = struct.unpack_from("<Q", b, pos + 1)
        if b[pos] == 0x08:
            struct.pack_into("<Q", b, pos + 9 + 16, 2 ** 60)
            damaged += 1
        pos += 9 + length
    assert damaged >= 1
    mcap.write_bytes(bytes(b))
    with pytest.raises(ValueError, match="corrupt MCAP"):
        list(bag.read(bad))


def test_a_corrupt_bag_is_a_value_error_never_a_crash(recorded, tmp_path):
    """Damaged chunks (zstd, record framing, channel ids) give one clear error for
    `maglev bag info`, `maglev plot` and the demo's report, whatever the damage: any other
    exception fails here; a refusal names the file; a read that goes through (the damage
    outside what it reads) gives exactly the undamaged bag's messages, never altered data."""
    import random
    import shutil
    path = recorded[0]
    rng = random.Random(0)
    data = (path / f"{path.name}_0.mcap").read_bytes()
    refused = survived = 0  # the reads
    messages = []
    whole = [(m.topic, m.log_time_ns, bytes(m.message)) for m in bag.read(path, raw=True)]
    for trial in range(20):
        bad = tmp_path / f"bad{trial}" / path.name
        shutil.copytree(path, bad)
        b = bytearray(data)
        for _ in range(10):
            b[rng.randrange(64, len(b))] = rng.randrange(256)
        (bad / f"{path.name}_0.mcap").write_bytes(bytes(b))
        try:
            bag.info(bad)
        except ValueError as err:
            messages.append(str(err))
        try:
            got = [(m.topic, m.log_time_ns, bytes(m.message)) for m in bag.read(bad, raw=True)]
        except ValueError as err:
            refused += 1
            messages.append(str(err))
        else:
            survived += 1
            assert got == whole, f"trial {trial}: a damaged bag read through with other data"
    assert refused >= 10  # most damage is found; what is not read through is exact
    assert all(path.name in m for m in messages), messages[:3]
