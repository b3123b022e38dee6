"""`maglev bag reindex` (maglev_tools.bag.reindex): the bag of a killed recorder made valid.

A recorder flushes one MCAP chunk a second; a SIGKILL leaves the file cut anywhere after the
last flushed chunk, with no summary or footer. The bags here are written with the project's
BagWriter (a flush per simulated second) and cut at chosen byte positions -- in a chunk, right
after one, in its message indexes, in the summary -- exactly as a kill leaves them; one test
kills a real writer process. After reindexing, the independent ``rosbags`` reader must read
every message of the complete chunks, and nothing else."""

import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from maglev_tools import bag, cli

STORE = get_typestore(Stores.ROS2_JAZZY)
ARRAY, POSE = "/kill/array", "/kill/pose"
SECONDS, PER_SECOND = 6, 100  # flush periods, array messages per period
T0 = 1_700_000_000 * 10**9


def array_bytes(i):
    t = STORE.types
    msg = t["std_msgs/msg/Float64MultiArray"](
        layout=t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
        data=__import__("numpy").array([float(i), i * 0.25]))
    return bytes(STORE.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))


def pose_bytes(i):
    t = STORE.types
    stamp = t["builtin_interfaces/msg/Time"](sec=i // 1000, nanosec=(i % 1000) * 10**6)
    msg = t["geometry_msgs/msg/PoseStamped"](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id="world"),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=1e-6 * i, y=0.0, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    return bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def write_bag(path, compression="zstd"):
    """SECONDS flush periods of 1 s (log times on a 10 ms grid), a flush after each, as the
    recorder does; returns [(topic, bytes, log time)] in write order."""
    sent = []
    with bag.BagWriter(path, compression=compression) as w:
        topics = {ARRAY: w.add_topic(ARRAY, "std_msgs/msg/Float64MultiArray"),
                  POSE: w.add_topic(POSE, "geometry_msgs/msg/PoseStamped")}
        for s in range(SECONDS):
            for k in range(PER_SECOND):
                i = s * PER_SECOND + k
                t = T0 + i * 10_000_000
                for topic, data in ((ARRAY, array_bytes(i)), (POSE, pose_bytes(i))):
                    if topic == POSE and k % 2:
                        continue
                    w.write(topics[topic], data, t, t, i)
                    sent.append((topic, data, t))
            w.flush()
    return sent


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """A complete bag, its messages, its chunk indexes (in file order) and its bytes."""
    path = tmp_path_factory.mktemp("reindex") / "full"
    sent = write_bag(path)
    mcap = path / "full_0.mcap"
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) == SECONDS  # one chunk per flush
    return path, sent, chunks, mcap.read_bytes()


def killed_copy(full, tmp_path, cut, name="full"):
    """The bag as a recorder killed when ``cut`` bytes of its MCAP were on disk leaves it
    (metadata.yaml as of some earlier flush: stale)."""
    path, _, _, data = full
    out = tmp_path / f"cut{cut}" / name
    out.mkdir(parents=True)
    shutil.copy(path / "metadata.yaml", out / "metadata.yaml")
    meta = yaml.safe_load((out / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["message_count"] = 1  # stale counts
    (out / "metadata.yaml").write_text(yaml.safe_dump(meta))
    (out / f"{name}_0.mcap").write_bytes(data[:cut])
    return out


def rosbags_read(path):
    """[(topic, bytes, log time)] read and decoded by rosbags, and its per-topic counts."""
    got, counts = [], {}
    with Reader(path) as reader:
        for conn in reader.connections:
            counts[conn.topic] = conn.msgcount
        for conn, t, raw in reader.messages():
            STORE.deserialize_cdr(raw, conn.msgtype)
            got.append((conn.topic, bytes(raw), t))
    return got, counts


def in_complete_chunks(full, cut):
    """The messages of the chunks wholly before byte ``cut``, in write order."""
    _, sent, chunks, _ = full
    n_chunks = sum(1 for c in chunks if c.chunk_start_offset + c.chunk_length <= cut)
    per_chunk = PER_SECOND + PER_SECOND // 2
    return sent[:n_chunks * per_chunk], n_chunks


def cuts(full):
    """Byte positions a kill can leave: in each place a record can be unfinished."""
    _, _, chunks, data = full
    c2, c4, last = chunks[2], chunks[4], chunks[-1]
    return {
        "one byte into a chunk record": c2.chunk_start_offset + 1,
        "in the middle of a chunk": c2.chunk_start_offset + c2.chunk_length // 2,
        "right after a chunk, before its message indexes": c4.chunk_start_offset
        + c4.chunk_length,
        "in the message indexes of a chunk": c4.chunk_start_offset + c4.chunk_length
        + c4.message_index_length // 2,
        "in the middle of the last chunk": last.chunk_start_offset + last.chunk_length // 2,
        "in the summary (no footer)": len(data) - 30,
    }


@pytest.mark.parametrize("where", ["one byte into a chunk record", "in the middle of a chunk",
                                   "right after a chunk, before its message indexes",
                                   "in the message indexes of a chunk",
                                   "in the middle of the last chunk",
                                   "in the summary (no footer)"])
def test_reindex_keeps_every_complete_chunk_and_rosbags_reads_it(full, tmp_path, where):
    cut = cuts(full)[where]
    out = killed_copy(full, tmp_path, cut)
    with pytest.raises(Exception, match="magic"):  # what a killed bag is without reindex
        rosbags_read(out)
    expected, n_chunks = in_complete_chunks(full, cut)
    assert expected  # every cut leaves a complete chunk before it

    result = bag.reindex(out)

    got, counts = rosbags_read(out)
    assert got == sorted(expected, key=lambda m: m[2])  # same bytes and log times, all of them
    want_counts = {ARRAY: sum(1 for m in expected if m[0] == ARRAY),
                   POSE: sum(1 for m in expected if m[0] == POSE)}
    assert counts == want_counts == result.counts
    (f,) = result.files
    assert not f.was_complete and f.chunks == n_chunks and f.messages == len(expected)
    last_complete = max(c.chunk_start_offset + c.chunk_length for c in full[2]
                        if c.chunk_start_offset + c.chunk_length <= cut)
    assert cut - f.dropped_bytes >= last_complete  # nothing of a complete chunk was dropped
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == len(expected)
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in meta["topics_with_message_count"]} == want_counts
    assert meta["starting_time"]["nanoseconds_since_epoch"] == expected[0][2]
    assert meta["duration"]["nanoseconds"] == expected[-1][2] - expected[0][2]
    assert meta["relative_file_paths"] == ["full_0.mcap"]
    i = bag.info(out)
    assert i["complete"] and i["message_count"] == len(expected)
    assert {t["name"]: t["type_description_hash"] for t in i["topics"]} == {
        ARRAY: bag.type_hash("std_msgs/msg/Float64MultiArray"),
        POSE: bag.type_hash("geometry_msgs/msg/PoseStamped")}  # channel metadata kept
    assert sorted(p.name for p in out.iterdir()) == ["full_0.mcap", "metadata.yaml"]


def test_the_loss_of_a_kill_in_the_last_chunk_is_that_chunk_alone(full, tmp_path):
    """Cut anywhere in the last chunk: every earlier chunk is kept, and what is lost spans at
    most one flush period (1 s) of log time."""
    _, sent, chunks, _ = full
    last = chunks[-1]
    for cut in (last.chunk_start_offset, last.chunk_start_offset + 9,
                last.chunk_start_offset + last.chunk_length - 1):
        out = killed_copy(full, tmp_path, cut)
        bag.reindex(out)
        got, _ = rosbags_read(out)
        lost = sent[len(got):]
        assert got == sent[:len(got)]
        assert len(lost) == PER_SECOND + PER_SECOND // 2  # one chunk
        assert lost[-1][2] - got[-1][2] <= 10**9


def test_a_damaged_chunk_ends_what_is_kept(full, tmp_path):
    """A chunk whose bytes are damaged (not a kill: a disk fault) is not passed on: its CRC
    fails, the chunks before it are kept and the report says why."""
    path, sent, chunks, data = full
    c3 = chunks[3]
    out = tmp_path / "damaged" / "full"
    out.mkdir(parents=True)
    b = bytearray(data[:chunks[-1].chunk_start_offset + 5])
    b[c3.chunk_start_offset + c3.chunk_length - 40] ^= 0xFF
    (out / "full_0.mcap").write_bytes(bytes(b))
    result = bag.reindex(out)
    got, _ = rosbags_read(out)
    assert got == sent[:3 * (PER_SECOND + PER_SECOND // 2)]
    assert "damaged" in result.files[0].reason


def test_a_killed_writer_process_is_reindexed_to_its_last_flush(tmp_path):
    """A real SIGKILL of a BagWriter process after a flush and 500 more messages."""
    script = textwrap.dedent("""
        import sys, time
        from maglev_tools import bag
        sys.path.insert(0, sys.argv[2])
        from test_bag_reindex import array_bytes  # the same bytes as this test makes
        w = bag.BagWriter(sys.argv[1])
        t = w.add_topic("/a", "std_msgs/msg/Float64MultiArray")
        for i in range(1500):
            if i == 1000:
                w.flush()
                print("flushed", flush=True)
            w.write(t, array_bytes(i), 10**18 + i * 10**6, 10**18 + i * 10**6, i)
        time.sleep(60)
    """)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", script, str(out),
                             str(Path(__file__).parent)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "flushed"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert cli.main(["bag", "reindex", str(out)]) == 0
    got, counts = rosbags_read(out)
    assert [m[1] for m in got] == [array_bytes(i) for i in range(1000)]
    assert counts == {"/a": 1000}


def test_a_complete_bag_is_kept_as_it_is_and_its_metadata_rewritten(full, tmp_path):
    path, sent, _, data = full
    out = tmp_path / "complete" / "full"
    shutil.copytree(path, out)
    (out / "metadata.yaml").unlink()  # reindex makes it anew from the MCAP file
    result = bag.reindex(out)
    assert result.files[0].was_complete and result.messages == len(sent)
    assert (out / "full_0.mcap").read_bytes() == data
    got, counts = rosbags_read(out)
    assert len(got) == len(sent) and counts == {ARRAY: 600, POSE: 300}


def test_reindex_twice_changes_nothing_more(full, tmp_path):
    out = killed_copy(full, tmp_path, cuts(full)["in the middle of a chunk"])
    first = bag.reindex(out)
    mcap = (out / "full_0.mcap").read_bytes()
    second = bag.reindex(out)
    assert second.files[0].was_complete and second.counts == first.counts
    assert (out / "full_0.mcap").read_bytes() == mcap


def test_the_cli_verb_reports_and_exits_0(full, tmp_path, capsys):
    out = killed_copy(full, tmp_path, cuts(full)["in the middle of a chunk"])
    assert cli.main(["bag", "reindex", str(out)]) == 0
    text = capsys.readouterr().out
    assert "full_0.mcap: was not closed: kept 2 complete chunks (300 messages)" in text
    assert "metadata.yaml rewritten: 300 messages on 2 topics" in text


@pytest.mark.parametrize("cut", [0, 5, 8, 20], ids=["empty", "in the magic", "after the magic",
                                                   "in the header"])
def test_nothing_to_recover_is_a_refusal_that_touches_nothing(full, tmp_path, capsys, cut):
    out = killed_copy(full, tmp_path, cut)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert cli.main(["bag", "reindex", str(out)]) == 1
    err = capsys.readouterr().err
    assert "nothing to recover" in err and "full_0.mcap" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_bad_input_exits_2_naming_the_path(full, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "notmcap").mkdir()
    (tmp_path / "notmcap" / "x_0.mcap").write_bytes(b"SQLite format 3\x00" + b"\x00" * 100)
    (tmp_path / "file.mcap").write_bytes(full[3])
    (tmp_path / "sqlite").mkdir()
    (tmp_path / "sqlite" / "metadata.yaml").write_text(
        "rosbag2_bagfile_information: {storage_identifier: sqlite3}\n")
    for path, why in ((tmp_path / "nope", "no such bag directory"),
                      (tmp_path / "sqlite", "storage 'sqlite3' is not supported"),
                      (tmp_path / "empty", "no .mcap file"),
                      (tmp_path / "notmcap", "not an MCAP file"),
                      (tmp_path / "file.mcap", "not a bag directory")):
        assert cli.main(["bag", "reindex", str(path)]) == 2, path
        err = capsys.readouterr().err
        assert why in err and str(path) in err, err
