"""rosbag2 bags on well-kept libraries: a light recorder, ``info``, a reader, ``reindex`` and
``diff`` (README "The verbs": ``maglev bag``).

A bag is a directory ``NAME/`` with ``metadata.yaml`` (rosbag2 metadata version 9, as Jazzy's
rosbag2 writes it) and ``NAME_0.mcap``: MCAP profile ``ros2``, one schema per type (encoding
``ros2msg``), message encoding ``cdr``, channel metadata ``offered_qos_profiles`` (the
publishers' QoS, YAML) and ``topic_type_hash`` (RIHS01). Messages are the exact bytes taken from
the middleware; log time = the middleware's receive time, publish time = the source timestamp
[ns since the Unix epoch, system clock].

What comes from libraries: the message definitions and their RIHS01 hashes from ``rosbags``'
ROS 2 Jazzy typestore (``generate_msgdef`` / ``hash_rihs01``, the same ones
``rosbags.rosbag2.Writer`` stores); the MCAP records, chunks, indexes and summary from ``mcap``'s
``Writer``, ``SeekingReader`` and ``StreamReader``. The project's own part is the recorder loop
and the rosbag2 ``metadata.yaml`` beside the MCAP file. (``rosbags.rosbag2.Writer`` is not used
for writing: it keeps no publish times or sequence numbers, has no flush and writes
``metadata.yaml`` only when it closes, so a recorder on it that is killed would leave no
metadata and an unknown part of its last chunks.)

The recorder never spins an executor: one loop sleeps ``poll_period_s``, then takes every waiting
message of every subscription (``maglev_ros.rclpy_adapter.take_all``) into the current MCAP
chunk. Subscriptions keep ``depth`` (10000) messages, so a 1 kHz topic can wait up to ten
seconds (a recorder that shares the cores with a lockstep loop, which does not wait for it, falls
behind in bursts; the queue costs memory only while it holds messages). Every ``flush_period_s``
the chunk is finished and the file flushed, then ``metadata.yaml`` rewritten (atomically): a
recorder killed hard loses at most that last half second (the default period); its bag opens with :func:`info` and
:func:`read` (the complete chunks), and :func:`reindex` (``maglev bag reindex``) turns it into
a complete one. Ctrl-C closes the bag properly.

API: :func:`record` / :class:`Recorder` (record), :class:`BagWriter` (write without ROS),
:func:`info` + :func:`format_info` (``maglev bag info``), :func:`read` (messages for the plot),
:func:`reindex` (``maglev bag reindex``), :func:`diff` (``maglev bag diff``),
:func:`message_type`, :func:`message_definition`, :func:`type_hash`.
"""

from __future__ import annotations

import datetime
import errno
import functools
import heapq
import math
import os
import pathlib
import re
import sys
import threading
import time
import zlib
from dataclasses import dataclass, field
from typing import Callable, Dict, Iterable, Iterator, List, NamedTuple, Optional, Sequence, Union

import yaml
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, \
    Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from maglev_tools.interfaces import message_type, split_type  # noqa: F401 (API)

PathLike = Union[str, os.PathLike]

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9  #: rosbag2 metadata version of Jazzy
STORAGE_ID = "mcap"
SERIALIZATION = "cdr"
SCHEMA_ENCODING = "ros2msg"
LIBRARY = f"maglev_tools.bag; {LIBRARY_IDENTIFIER}"
MCAP_MAGIC = b"\x89MCAP0\r\n"
DEFAULT_DEPTH = 10000
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's C dumper where there is one


def _yaml(data) -> str:
    return yaml.dump(data, Dumper=_DUMPER, sort_keys=False, default_flow_style=False)


class BagInputError(ValueError):
    """The path is not a bag this module reads (bad input: ``maglev bag`` exits 2)."""


class ReindexRefused(RuntimeError):
    """:func:`reindex` found nothing it could recover (``maglev bag reindex`` exits 1)."""


# --- message types: rosbags' typestore ---------------------------------------------------------

@functools.lru_cache(maxsize=1)
def typestore():
    """rosbags' typestore of ROS 2 Jazzy (made once; read only here)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _full_name(name: str) -> str:
    package, kind, typ = split_type(name)
    return f"{package}/{kind}/{typ}"


def message_definition(name: str) -> str:
    """The ``ros2msg`` definition of type ``name`` stored in its MCAP schema: the type's fields,
    then every type it uses after a line of 80 ``=`` and ``MSG: pkg/Type``, as rosbags
    generates it from its Jazzy typestore. ValueError for a type the typestore does not know."""
    from rosbags.typesys import TypesysError

    full = _full_name(name)
    try:
        return typestore().generate_msgdef(full, ros_version=2)[0]
    except (TypesysError, KeyError):
        raise ValueError(f"no message definition for {name!r}: rosbags' ROS 2 Jazzy typestore "
                         "does not know the type") from None


def type_hash(name: str) -> str:
    """The RIHS01 type hash of ``name`` from rosbags' Jazzy typestore ('' for a type it does not
    know)."""
    try:
        return typestore().hash_rihs01(_full_name(name))
    except (KeyError, ValueError):
        return ""


# --- QoS ---------------------------------------------------------------------------------------

def qos_to_dict(qos) -> dict:
    """An rclpy QoSProfile as rosbag2 (metadata version 9) writes it: policy names in lower case,
    durations as {sec, nsec} (infinite = 9223372036 s 854775807 ns, RMW_DURATION_INFINITE)."""
    def duration(d):
        sec, nsec = divmod(int(d.nanoseconds), 10**9)
        return {"sec": sec, "nsec": nsec}

    return {"history": qos.history.name.lower(), "depth": int(qos.depth),
            "reliability": qos.reliability.name.lower(),
            "durability": qos.durability.name.lower(),
            "deadline": duration(qos.deadline), "lifespan": duration(qos.lifespan),
            "liveliness": qos.liveliness.name.lower(),
            "liveliness_lease_duration": duration(qos.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}


def qos_yaml(profiles: Sequence[dict]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (a YAML sequence; '' if none)."""
    if not profiles:
        return ""
    return _yaml(list(profiles)).rstrip()


def _qos_list(text) -> list:
    """The offered QoS profiles of a channel's metadata string ([] if none or unreadable)."""
    try:
        out = yaml.safe_load(text or "") or []
    except yaml.YAMLError:
        return []
    return out if isinstance(out, list) else []


def subscription_qos(offered: Sequence, depth: int = DEFAULT_DEPTH):
    """A QoS that matches every offered profile (rosbag2's rule): reliable if all publishers are
    reliable, else best effort; transient local if all are, else volatile; keep last ``depth``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    transient = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable or not offered
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient
        else DurabilityPolicy.VOLATILE)


# --- metadata.yaml -----------------------------------------------------------------------------

def _bag_metadata(files: Sequence[dict], topics: Sequence[dict],
                  ros_distro: str = ROS_DISTRO) -> dict:
    """The ``rosbag2_bagfile_information`` mapping. ``files``: [{path, count, start, end}]
    (log times [ns]; start/end None without messages); ``topics``: [{name, type,
    serialization_format, offered_qos_profiles, type_description_hash, count}]."""
    def span(items):
        times = [(i["start"], i["end"]) for i in items if i["count"]]
        if not times:
            return 0, 0
        start = min(t[0] for t in times)
        return start, max(t[1] for t in times) - start

    start, duration = span(files)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f["count"] for f in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t["name"], "type": t["type"],
                                "serialization_format": t["serialization_format"],
                                "offered_qos_profiles": list(t["offered_qos_profiles"]),
                                "type_description_hash": t["type_description_hash"]},
             "message_count": t["count"]} for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": [{"path": f["path"],
                   "starting_time": {"nanoseconds_since_epoch": span([f])[0]},
                   "duration": {"nanoseconds": span([f])[1]},
                   "message_count": f["count"]} for f in files],
        "custom_data": None,
        "ros_distro": ros_distro,
    }


def _write_metadata(directory: pathlib.Path, metadata: dict) -> None:
    """Write ``metadata.yaml`` atomically (a reader never sees half a file)."""
    tmp = directory / "metadata.yaml.tmp"
    tmp.write_text(_yaml({"rosbag2_bagfile_information": metadata}))
    os.replace(tmp, directory / "metadata.yaml")


# --- writing -----------------------------------------------------------------------------------

@dataclass
class BagTopic:
    """One recorded topic: its MCAP channel and message count."""
    name: str
    type: str
    channel_id: int
    offered_qos_profiles: List[dict]
    type_description_hash: str
    count: int = 0


class BagWriter:
    """Writes a rosbag2 directory (``metadata.yaml`` + ``<dirname>_0.mcap``); no ROS needed.
    ``add_topic``, then ``write`` raw CDR messages; ``flush`` finishes the chunk and rewrites the
    metadata; ``close`` writes the MCAP summary and the final metadata. Refuses an existing
    directory (as rosbag2 does)."""

    def __init__(self, path: PathLike, chunk_size: int = 1 << 20, compression: str = "zstd",
                 library: str = LIBRARY):
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: the output directory already exists "
                                  "(a bag is never overwritten)")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression {compression!r} is invalid: allowed zstd, lz4, none")
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._file = open(self.mcap_path, "wb")
        self._mcap = Writer(self._file, chunk_size=chunk_size,
                            compression=_COMPRESSION[compression])
        self._mcap.start(profile="ros2", library=library)
        self._add = self._mcap.add_message
        self._schemas: Dict[str, int] = {}
        self.topics: Dict[str, BagTopic] = {}
        self.message_count = 0
        self.start_ns = 2**63 - 1  # earliest log time [ns]
        self.end_ns = 0  # latest log time [ns]
        self.closed = False
        self.write_metadata()

    def add_topic(self, name: str, type_name: str, definition: Optional[str] = None,
                  offered_qos_profiles: Sequence[dict] = (), type_description_hash: str = ""
                  ) -> BagTopic:
        """Register a topic (one MCAP channel; one schema per type). ``definition`` defaults to
        :func:`message_definition` (ValueError for a type rosbags' typestore does not know),
        the hash to :func:`type_hash`."""
        if name in self.topics:
            raise ValueError(f"topic {name!r} is already in the bag")
        if type_name not in self._schemas:
            text = message_definition(type_name) if definition is None else definition
            self._schemas[type_name] = self._mcap.register_schema(
                name=type_name, encoding=SCHEMA_ENCODING, data=text.encode())
        digest = type_description_hash or type_hash(type_name)
        profiles = [dict(p) for p in offered_qos_profiles]
        channel = self._mcap.register_channel(
            topic=name, message_encoding=SERIALIZATION, schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_yaml(profiles), "topic_type_hash": digest})
        topic = BagTopic(name, type_name, channel, profiles, digest)
        self.topics[name] = topic
        return topic

    def write(self, topic: BagTopic, data: bytes, log_time_ns: int, publish_time_ns: int = 0,
              sequence: int = 0) -> None:
        """Append one serialized (CDR) message; times in ns since the epoch."""
        self._add(topic.channel_id, log_time_ns, data, publish_time_ns or log_time_ns,
                  sequence & 0xFFFFFFFF)
        self._account(topic, 1, log_time_ns, log_time_ns)

    def write_taken(self, topic: BagTopic, taken: Iterable,
                    clock: Callable[[], int] = time.time_ns) -> int:
        """Write every (CDR bytes, message info) of ``taken`` (a raw subscription's messages,
        ``rclpy_adapter.take_all``); log time = the middleware's receive time (``clock()`` if it
        has none), publish time = the source timestamp. Returns how many. The recorder's hot
        loop: no per-message bookkeeping beyond the MCAP write."""
        add, cid = self._add, topic.channel_id
        n, lo, hi = 0, 2**63 - 1, 0
        for data, info in taken:
            t = info["received_timestamp"] or clock()
            add(cid, t, data, info["source_timestamp"] or t,
                (info["publication_sequence_number"] or 0) & 0xFFFFFFFF)
            n += 1
            if t < lo:
                lo = t
            if t > hi:
                hi = t
        if n:
            self._account(topic, n, lo, hi)
        return n

    def _account(self, topic: BagTopic, n: int, lo: int, hi: int) -> None:
        topic.count += n
        self.message_count += n
        if lo < self.start_ns:
            self.start_ns = lo
        if hi > self.end_ns:
            self.end_ns = hi

    @property
    def size(self) -> int:
        """Bytes written to the MCAP file so far (the open chunk not included)."""
        return self._file.tell()

    def flush(self) -> None:
        """Finish the open chunk, flush the file, then rewrite metadata.yaml to match it."""
        self._mcap.flush()
        self.write_metadata()

    def metadata(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping of what was written so far."""
        n = self.message_count
        files = [{"path": self.mcap_path.name, "count": n,
                  "start": self.start_ns if n else None, "end": self.end_ns if n else None}]
        topics = [{"name": t.name, "type": t.type, "serialization_format": SERIALIZATION,
                   "offered_qos_profiles": t.offered_qos_profiles,
                   "type_description_hash": t.type_description_hash, "count": t.count}
                  for t in self.topics.values()]
        return _bag_metadata(files, topics)

    def write_metadata(self) -> None:
        """Write metadata.yaml atomically (a reader never sees half a file)."""
        _write_metadata(self.path, self.metadata())

    def close(self) -> None:
        """Finish the MCAP file (summary, and rosbag2's ``rosbag2`` metadata record) and write
        the final metadata.yaml. Idempotent."""
        if self.closed:
            return
        self.closed = True
        try:
            self._mcap.flush()
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": _yaml(self.metadata())})
            self._mcap.finish()
        finally:
            self._file.close()
        self.write_metadata()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --- recording ---------------------------------------------------------------------------------

@dataclass
class Progress:
    """What a recording has done so far (passed to the progress callback)."""
    elapsed_s: float  #: wall time since the start [s]
    messages: int
    rate_hz: float  #: messages per second over the last progress period
    bytes: int  #: MCAP bytes written (flushed chunks)
    topics: int
    cpu_percent: float = 0.0  #: process CPU over the last period [% of one core]


def format_progress(p: Progress) -> str:
    """One status line: ``12.0 s  95123 msgs  7912 msg/s  21.3 MiB  9 topics  CPU 14 %``."""
    return (f"{p.elapsed_s:6.1f} s  {p.messages:9d} msgs  {p.rate_hz:7.0f} msg/s  "
            f"{_size_text(p.bytes):>10}  {p.topics} topics  CPU {p.cpu_percent:3.0f} %")


@dataclass
class RecordResult:
    """The outcome of a recording."""
    path: pathlib.Path
    messages: int
    counts: Dict[str, int]  #: messages per topic
    skipped: Dict[str, str]  #: topics not recorded, with the reason
    bytes: int  #: size of the MCAP file
    wall_s: float  #: wall time of the recording loop [s]
    cpu_s: float  #: CPU time of the whole process during the loop (all threads) [s]
    loop_cpu_s: float  #: CPU time of the recording thread alone [s]
    interrupted: bool = False  #: stopped by Ctrl-C

    @property
    def cpu_per_message_us(self) -> float:
        """Process CPU time per recorded message [µs] (middleware threads included)."""
        return self.cpu_s / self.messages * 1e6 if self.messages else 0.0


class _Entry(NamedTuple):
    sub: object
    topic: BagTopic


def _ignore(_msg) -> None:
    pass


class Recorder:
    """Records topics into a new bag at ``output`` (see the module docstring).

    ``topics``: names to record (relative ones resolve against ``namespace``); ``all_topics``:
    every topic with a publisher, including ones that appear later (the graph is checked every
    ``discovery_period_s``), hidden ones only with ``include_hidden``, minus ``exclude``. A topic
    is subscribed once it has a publisher; one whose type cannot be imported (or that rosbags'
    typestore does not know) is skipped with a warning to ``log``. ``context``: an initialised
    rclpy Context (None: the default one, which must be initialised). ``run`` records,
    ``close`` finishes the bag.
    """

    def __init__(self, output: PathLike, topics: Sequence[str] = (), *, all_topics: bool = False,
                 context=None, namespace: str = "/", exclude: Sequence[str] = (),
                 include_hidden: bool = False, depth: int = DEFAULT_DEPTH,
                 poll_period_s: float = 0.01, discovery_period_s: float = 0.5,
                 flush_period_s: float = 0.5, chunk_size: int = 1 << 20,
                 compression: str = "zstd",
                 on_progress: Optional[Callable[[Progress], None]] = None,
                 progress_period_s: float = 1.0,
                 log: Optional[Callable[[str], None]] = None,
                 node_name: str = "maglev_bag_recorder",
                 on_message: Optional[Callable[[str, bytes], None]] = None,
                 tap: Sequence[str] = (),
                 gate: Optional[Callable[[str, int, bytes], bool]] = None):
        import rclpy
        from rclpy.expand_topic_name import expand_topic_name
        from rclpy.validate_full_topic_name import validate_full_topic_name

        from maglev_ros import rclpy_adapter

        topics = list(topics or ())
        if not topics and not all_topics:
            raise ValueError("nothing to record: give topic names or all_topics=True")
        if topics and all_topics:
            raise ValueError("give topic names or all_topics=True, not both")
        for name, value in (("poll_period_s", poll_period_s), ("flush_period_s", flush_period_s),
                            ("discovery_period_s", discovery_period_s),
                            ("progress_period_s", progress_period_s)):
            if not value > 0:
                raise ValueError(f"{name} = {value!r} is invalid: allowed (0, inf)")
        if depth < 1:
            raise ValueError(f"depth = {depth!r} is invalid: allowed >= 1")
        namespace = "/" + namespace.strip("/")
        resolved = []
        for t in topics:
            try:
                full = expand_topic_name(t, node_name, namespace)
                validate_full_topic_name(full)
            except Exception as err:  # rclpy's InvalidTopicNameException (not a ValueError)
                raise ValueError(f"invalid topic name {t!r}: {err}") from None
            resolved.append(full)
        self._take_all = rclpy_adapter.take_all
        self.wanted = set(resolved)
        self.all_topics = all_topics
        self.exclude = {expand_topic_name(t, node_name, namespace) for t in exclude}
        self.include_hidden = include_hidden
        self.depth = depth
        self.poll_period_s = poll_period_s
        self.discovery_period_s = discovery_period_s
        self.flush_period_s = flush_period_s
        self.progress_period_s = progress_period_s
        self.on_progress = on_progress
        self.log = log or (lambda text: print(text, file=sys.stderr))
        self.context = context if context is not None else rclpy.get_default_context()
        self.skipped: Dict[str, str] = {}
        self._entries: List[_Entry] = []
        self._stop = threading.Event()
        self.bag = BagWriter(output, chunk_size=chunk_size, compression=compression)
        try:
            self.node = rclpy.create_node(f"{node_name}_{os.getpid()}", context=self.context,
                                          enable_rosout=False, start_parameter_services=False)
        except BaseException:
            self.bag.close()
            raise
        self._wall_s = self._cpu_s = self._loop_cpu_s = 0.0
        self._interrupted = False
        self._result: Optional[RecordResult] = None
        # what a caller sees besides the bag: every message taken, written or not, counted per
        # topic; the ``tap`` topics' bytes handed to ``on_message(topic, bytes)`` on the
        # recording thread; ``gate(topic, index, bytes)`` (index: the message's place among
        # those taken on its topic, from 0) decides which are written (None: all)
        self.gate = gate
        self.received: Dict[str, int] = {}
        self.on_message = on_message
        self.tap = {expand_topic_name(t, node_name, namespace) for t in tap}

    @property
    def path(self) -> pathlib.Path:
        return self.bag.path

    def stop(self) -> None:
        """Ask ``run`` to finish (thread-safe); it drains what is queued, then returns."""
        self._stop.set()

    # -- graph --
    def discover(self) -> int:
        """Subscribe to the wanted topics that have publishers now; returns how many are new."""
        from rclpy.event_handler import SubscriptionEventCallbacks
        from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

        known = {e.topic.name for e in self._entries}
        new = 0
        for name, types in self.node.get_topic_names_and_types():
            if name in known or name in self.skipped:
                continue
            if self.all_topics:
                if name in self.exclude or (
                        not self.include_hidden and topic_or_service_is_hidden(name)):
                    continue
            elif name not in self.wanted:
                continue
            infos = self.node.get_publishers_info_by_topic(name)
            if not infos:
                continue  # only subscribers so far (rosbag2 records published topics only)
            type_name = infos[0].topic_type
            if len(set(types)) > 1:
                self.log(f"bag: topic {name} has several types ({', '.join(types)}); "
                         f"recording {type_name}")
            try:
                cls = message_type(type_name)
                definition = message_definition(type_name)
            except ValueError as err:
                self.skipped[name] = str(err)
                self.log(f"bag: not recording {name}: {err}")
                continue
            same = [i for i in infos if i.topic_type == type_name]
            offered = [i.qos_profile for i in same]
            digest = next((str(i.topic_type_hash) for i in same
                           if str(i.topic_type_hash).startswith("RIHS")), "")
            sub = self.node.create_subscription(
                cls, name, _ignore, subscription_qos(offered, self.depth), raw=True,
                event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
            topic = self.bag.add_topic(name, type_name, definition,
                                       [qos_to_dict(q) for q in offered], digest)
            self._entries.append(_Entry(sub, topic))
            new += 1
        return new

    def matched(self) -> Dict[str, int]:
        """{topic: publishers its subscription is matched with} for every subscribed topic (a
        publisher sends a volatile topic's messages only to the readers it has matched)."""
        return {e.topic.name: e.sub.get_publisher_count() for e in list(self._entries)}

    @property
    def complete(self) -> bool:
        """True when every explicitly named topic is subscribed (always False with -a)."""
        return not self.all_topics and self.wanted <= (
            {e.topic.name for e in self._entries} | set(self.skipped))

    # -- messages --
    def take_all(self) -> int:
        """Take every message waiting on every subscription into the bag; returns how many."""
        write, take_all = self.bag.write_taken, self._take_all
        n = 0
        for sub, topic in self._entries:
            taken = list(take_all(sub))
            if not taken:
                continue
            name = topic.name
            first = self.received.get(name, 0)
            self.received[name] = first + len(taken)
            if self.on_message is not None and name in self.tap:
                for msg, _ in taken:
                    self.on_message(name, msg)
            if self.gate is not None:
                gate = self.gate
                taken = [m for k, m in enumerate(taken) if gate(name, first + k, m[0])]
            if taken:
                n += write(topic, taken)
        return n

    def progress(self, elapsed_s: float, rate_hz: float, cpu_percent: float = 0.0
                 ) -> Progress:
        return Progress(elapsed_s, self.bag.message_count, rate_hz, self.bag.size,
                        len(self._entries), cpu_percent)

    def run(self, duration_s: Optional[float] = None,
            stop: Optional[threading.Event] = None) -> None:
        """Record until ``duration_s`` of wall time passed, ``stop`` (or :meth:`stop`) is set,
        the context shuts down or Ctrl-C (KeyboardInterrupt is caught: the bag stays valid)."""
        if duration_s is not None and not duration_s > 0:
            raise ValueError(f"duration_s = {duration_s!r} is invalid: allowed (0, inf)")
        t0 = time.monotonic()
        cpu0, loop0 = time.process_time(), time.thread_time()
        end = t0 + duration_s if duration_s is not None else float("inf")
        next_discovery = t0
        next_flush = t0 + self.flush_period_s
        next_progress = t0 + self.progress_period_s
        last_count, last_cpu = self.bag.message_count, cpu0
        try:
            while not self._stop.is_set() and not (stop is not None and stop.is_set()):
                if not self.context.ok():
                    break
                now = time.monotonic()
                if now >= next_discovery and not self.complete:
                    self.discover()
                    next_discovery = now + self.discovery_period_s
                self.take_all()
                if now >= next_flush:
                    self.bag.flush()
                    next_flush = max(next_flush + self.flush_period_s, now)
                if self.on_progress is not None and now >= next_progress:
                    count, cpu = self.bag.message_count, time.process_time()
                    period = now - next_progress + self.progress_period_s
                    self.on_progress(self.progress(now - t0, (count - last_count) / period,
                                                   (cpu - last_cpu) / period * 100.0))
                    last_count, last_cpu = count, cpu
                    next_progress = now + self.progress_period_s
                if now >= end:
                    break
                time.sleep(self.poll_period_s)
            if self.context.ok():
                self.take_all()  # what arrived during the last sleep
        except KeyboardInterrupt:
            self._interrupted = True
        finally:
            self._wall_s += time.monotonic() - t0
            self._cpu_s += time.process_time() - cpu0
            self._loop_cpu_s += time.thread_time() - loop0

    def close(self) -> RecordResult:
        """Destroy the node and finish the bag; returns what was recorded. Idempotent."""
        if self._result is None:
            try:
                self.node.destroy_node()
            finally:
                self.bag.close()
            self._result = RecordResult(
                path=self.bag.path, messages=self.bag.message_count,
                counts={t.name: t.count for t in self.bag.topics.values()},
                skipped=dict(self.skipped), bytes=self.bag.mcap_path.stat().st_size,
                wall_s=self._wall_s, cpu_s=self._cpu_s, loop_cpu_s=self._loop_cpu_s,
                interrupted=self._interrupted)
        return self._result


def record(output: PathLike, topics: Sequence[str] = (), *, all_topics: bool = False,
           duration_s: Optional[float] = None, stop: Optional[threading.Event] = None,
           context=None, **options) -> RecordResult:
    """Record ``topics`` (or ``all_topics``) into the new bag directory ``output`` until
    ``duration_s`` [s] of wall time, ``stop`` is set, or Ctrl-C; the bag is closed properly in
    every case. ``context``: an initialised rclpy Context; None makes (and shuts down) one of its
    own, in the ROS environment of this process (``process.apply_ros_environment`` first).
    ``options``: the keyword arguments of :class:`Recorder` (``namespace``, ``on_progress``...)."""
    import rclpy

    if duration_s is not None and not duration_s > 0:  # before any directory is made
        raise ValueError(f"duration_s = {duration_s!r} is invalid: allowed (0, inf)")
    own = context is None
    if own:
        context = rclpy.Context()
        rclpy.init(context=context)
    try:
        recorder = Recorder(output, topics, all_topics=all_topics, context=context, **options)
        try:
            recorder.run(duration_s, stop)
        finally:
            result = recorder.close()
        return result
    finally:
        if own:
            rclpy.try_shutdown(context=context)


def default_bag_path(directory: PathLike = "bags", now: Optional[datetime.datetime] = None
                     ) -> pathlib.Path:
    """``<directory>/rosbag2_YYYY_MM_DD-HH_MM_SS`` (rosbag2's default name, local time)."""
    now = now or datetime.datetime.now()
    return pathlib.Path(directory) / now.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


# --- reading -----------------------------------------------------------------------------------

class BagMessage(NamedTuple):
    """One message read from a bag (unpacks as ``topic, type_name, log_time_ns, message``)."""
    topic: str
    type_name: str
    log_time_ns: int  #: receive time [ns since the epoch]
    message: object  #: the deserialized message (bytes with ``raw=True``)


def _mcap_files(directory: pathlib.Path, meta: Optional[dict]) -> List[pathlib.Path]:
    """The MCAP files of a bag directory: those metadata.yaml names, else every ``*.mcap`` in
    rosbag2's split order (``NAME_0``, ``NAME_1``, ... ``NAME_10``)."""
    names = [pathlib.PurePath(p).name for p in (meta or {}).get("relative_file_paths", ())]
    files = [directory / n for n in names if (directory / n).is_file()]
    if files:
        return files

    def order(p: pathlib.Path):
        m = re.search(r"_(\d+)$", p.stem)
        return (p.stem[:m.start()] if m else p.stem, int(m.group(1)) if m else -1, p.name)
    return sorted(directory.glob("*.mcap"), key=order)


def _read_metadata(directory: pathlib.Path) -> Optional[dict]:
    """The ``rosbag2_bagfile_information`` of ``directory/metadata.yaml`` (None without one);
    ValueError for invalid YAML."""
    meta_path = directory / "metadata.yaml"
    if not meta_path.is_file():
        return None
    try:
        meta = yaml.safe_load(meta_path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"{meta_path}: invalid YAML: {err}") from None
    meta = meta.get("rosbag2_bagfile_information") if isinstance(meta, dict) else None
    return meta if isinstance(meta, dict) else None


def _check_storage(directory: pathlib.Path, meta: Optional[dict]) -> None:
    """BagInputError for a bag whose metadata names another storage than MCAP (sqlite3)."""
    if meta and meta.get("storage_identifier", STORAGE_ID) != STORAGE_ID:
        raise BagInputError(f"{directory}: storage {meta.get('storage_identifier')!r} is not "
                            "supported (only mcap)")


def _bag_files(path: PathLike):
    """(bag directory or None, metadata mapping or None, MCAP files) of a bag directory or of
    one .mcap file."""
    path = pathlib.Path(path)
    if path.is_file():
        return None, None, [path]
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such bag (a directory or an .mcap file)")
    meta = _read_metadata(path)
    _check_storage(path, meta)
    files = _mcap_files(path, meta)
    if not files:
        raise FileNotFoundError(f"{path}: no .mcap file in the bag")
    return path, meta, files


class _WholeReads:
    """A binary file whose short reads are its end: mcap's StreamReader then stops with
    EndOfFile at a record that a killed writer left unfinished, instead of parsing its first
    part (its ReadDataStream takes a short read for data)."""

    def __init__(self, f):
        self._f = f

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        return data if n is None or n < 0 or len(data) == n else b""


def _summary(f):
    """The MCAP summary of a properly closed file, else None (killed while recording)."""
    size = f.seek(0, os.SEEK_END)
    if size < 2 * len(MCAP_MAGIC):
        return None
    f.seek(size - len(MCAP_MAGIC))
    if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        return None
    try:
        f.seek(0)
        summary = SeekingReader(f).get_summary()
    except Exception:  # noqa: BLE001 -- mcap, struct, zstd: a damaged summary
        return None
    return summary


def _linear(f, topics) -> Iterator:
    """(schema, channel, message) of the complete records of an unfinished MCAP, in file
    order (mcap's stream reader, up to the first unfinished record)."""
    f.seek(0)
    try:
        yield from NonSeekingReader(_WholeReads(f), validate_crcs=True).iter_messages(
            topics=topics, log_time_order=False)
    except EndOfFile:
        return


def _closed(f) -> bool:
    """Whether the file ends with the MCAP magic (its writer closed it; a recorder killed
    while recording leaves it open)."""
    size = f.seek(0, os.SEEK_END)
    if size < 2 * len(MCAP_MAGIC):
        return False
    f.seek(size - len(MCAP_MAGIC))
    return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC


def _summary_crc_ok(f) -> bool:
    """Whether the summary section matches the CRC its footer carries (0: none written)."""
    size = f.seek(0, os.SEEK_END)
    footer_at = size - len(MCAP_MAGIC) - 29  # opcode, length, two offsets, the CRC
    f.seek(footer_at + 9)
    start = int.from_bytes(f.read(8), "little")
    f.read(8)
    crc = int.from_bytes(f.read(4), "little")
    if start == 0 or crc == 0:
        return True
    f.seek(start)
    covered = f.read(footer_at + 9 + 16 - start)  # up to the CRC field itself
    return zlib.crc32(covered) == crc


def _iter_chunks(f, summary, topics) -> Iterator:
    """(schema, channel, message) through the summary's chunk indexes, each chunk read whole
    with its CRC checked (not through the message indexes, which no CRC covers: a damaged
    one would point at another message), merged in log-time order."""
    wanted = None if topics is None else set(topics)
    schemas, channels = dict(summary.schemas), dict(summary.channels)
    heap: list = []
    seq = 0
    for ci in sorted(summary.chunk_indexes,
                     key=lambda c: (c.message_start_time, c.chunk_start_offset)):
        while heap and heap[0][0] < ci.message_start_time:
            yield heapq.heappop(heap)[2]
        f.seek(ci.chunk_start_offset)
        chunk = next(iter(StreamReader(_WholeReads(f), skip_magic=True, emit_chunks=True,
                                       validate_crcs=True).records))
        if not isinstance(chunk, Chunk):
            raise McapError(f"no chunk at offset {ci.chunk_start_offset}")
        for r in breakup_chunk(chunk, validate_crc=True):
            if isinstance(r, Schema):
                schemas[r.id] = r
            elif isinstance(r, Channel):
                channels[r.id] = r
            elif isinstance(r, Message):
                ch = channels[r.channel_id]
                if wanted is None or ch.topic in wanted:
                    heapq.heappush(heap, (r.log_time, seq, (schemas.get(ch.schema_id), ch, r)))
                    seq += 1
    while heap:
        yield heapq.heappop(heap)[2]


def _iter_mcap(path: pathlib.Path, topics) -> Iterator:
    """(schema, channel, message) in log-time order; an unfinished file yields its complete
    chunks (sorted in memory). Every chunk's CRC is checked, and the summary's, and a chunk
    is read whole: damaged bytes are refused, never read as other data."""
    with open(path, "rb") as f:
        summary = _summary(f)
        if summary is not None:
            if not _summary_crc_ok(f):
                raise McapError("the summary does not match its CRC")
            yield from _iter_chunks(f, summary, topics)
        elif _closed(f):  # a recorder that finished wrote a summary: this one is damaged
            raise McapError("the file was closed, but its summary cannot be read")
        else:
            items = list(_linear(f, topics))
            items.sort(key=lambda item: item[2].log_time)
            yield from items


def _iter_bag(path: PathLike, topics=None) -> Iterator:
    """(MCAP path, schema, channel, message) of every file of a bag, each file in log-time
    order; ValueError (naming the file) for a corrupt one."""
    _, _, files = _bag_files(path)
    for mcap_path in files:
        messages = _iter_mcap(mcap_path, topics)
        while True:
            try:
                item = next(messages, None)
            except OSError as err:
                if err.errno != errno.EINVAL:
                    raise  # the file system's error, not the data's
                # a damaged offset: the reader seeks before the file's start
                raise _corrupt(mcap_path, err) from None
            except Exception as err:  # zstd, struct, KeyError, mcap's own errors
                raise _corrupt(mcap_path, err) from None
            if item is None:
                break
            yield (mcap_path,) + tuple(item)


def read(path: PathLike, topics: Optional[Iterable[str]] = None, raw: bool = False,
         skip_malformed: bool = False) -> Iterator[BagMessage]:
    """The messages of a bag (a directory or an .mcap file) in log-time order, as
    ``(topic, type_name, log_time_ns, message)``; only ``topics`` if given; ``raw``: the CDR
    bytes instead of the deserialized (rclpy) message. A bag whose recorder was killed reads up
    to its last complete chunk. ValueError for a type that cannot be imported, a corrupt file,
    or a recorded message whose bytes are not of its topic's type (a bag keeps what was
    published, malformed messages too: ``skip_malformed`` passes over them instead)."""
    from rclpy.serialization import deserialize_message

    wanted = None if topics is None else list(topics)
    classes: Dict[str, type] = {}
    for mcap_path, schema, channel, message in _iter_bag(path, wanted):
        type_name = schema.name if schema is not None else ""
        if raw:
            yield BagMessage(channel.topic, type_name, message.log_time, message.data)
            continue
        cls = classes.get(type_name)
        if cls is None:
            cls = classes[type_name] = message_type(type_name)
        try:
            out = deserialize_message(message.data, cls)
        except Exception as err:  # the rmw's own errors for bytes that are not the type
            if skip_malformed:
                continue
            raise ValueError(f"{mcap_path}: the message on {channel.topic} at log time "
                             f"{message.log_time} ns ({len(message.data)} bytes) is not a "
                             f"{type_name} ({type(err).__name__}: {err}); "
                             "skip_malformed reads past it") from None
        yield BagMessage(channel.topic, type_name, message.log_time, out)


def _corrupt(path, err: BaseException) -> ValueError:
    return ValueError(f"{path}: corrupt MCAP ({type(err).__name__}: {err})")


def _scan(path: pathlib.Path) -> dict:
    """Channels, counts and time range of one MCAP file (from its summary, else by a scan);
    ValueError for a corrupt file."""
    try:
        return _scan_file(path)
    except OSError as err:
        if err.errno != errno.EINVAL:
            raise
        raise _corrupt(path, err) from None  # a damaged offset (a seek before the start)
    except ValueError as err:
        if str(path) in str(err):  # ours: it names the file already
            raise
        raise _corrupt(path, err) from None  # mcap's CRC check, a bad length
    except Exception as err:  # zstd, struct, KeyError from a damaged file
        raise _corrupt(path, err) from None


def _scan_file(path: pathlib.Path) -> dict:
    out = {"complete": False, "channels": {}, "counts": {}, "start": None, "end": None}
    with open(path, "rb") as f:
        summary = _summary(f)
        if summary is not None:
            out["complete"] = True
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                out["channels"][ch.topic] = (schema.name if schema else "", ch.metadata)
            stats = summary.statistics
            if stats is not None:
                for cid, n in stats.channel_message_counts.items():
                    topic = summary.channels[cid].topic
                    out["counts"][topic] = out["counts"].get(topic, 0) + n
                if stats.message_count:
                    out["start"], out["end"] = stats.message_start_time, stats.message_end_time
            return out
        for schema, ch, msg in _linear(f, None):
            out["channels"].setdefault(ch.topic, (schema.name if schema else "", ch.metadata))
            out["counts"][ch.topic] = out["counts"].get(ch.topic, 0) + 1
            t = msg.log_time
            out["start"] = t if out["start"] is None else min(out["start"], t)
            out["end"] = t if out["end"] is None else max(out["end"], t)
    return out


def info(path: PathLike) -> dict:
    """What a bag holds: ``path``, ``files`` [{path, size, complete}], ``size`` [bytes],
    ``storage_identifier``, ``version``, ``ros_distro``, ``start_ns``, ``end_ns``,
    ``duration_ns`` (log times, ns since the epoch; None without messages), ``message_count``,
    ``complete`` (every MCAP file was closed properly) and ``topics``: [{name, type, count,
    serialization_format, offered_qos_profiles (list of dicts), type_description_hash}].
    Counts come from the MCAP file (for a killed recording: its complete chunks)."""
    bagdir, meta, files = _bag_files(path)
    meta = meta or {}
    topics: Dict[str, dict] = {}
    for t in meta.get("topics_with_message_count", ()):
        tm = t.get("topic_metadata", {})
        qos = tm.get("offered_qos_profiles") or []
        if isinstance(qos, str):  # metadata version <= 8
            qos = _qos_list(qos)
        topics[tm.get("name")] = {"name": tm.get("name"), "type": tm.get("type"), "count": 0,
                                  "serialization_format": tm.get("serialization_format", ""),
                                  "offered_qos_profiles": qos,
                                  "type_description_hash": tm.get("type_description_hash", "")}
    file_info, start, end, complete = [], None, None, True
    for p in files:
        scan = _scan(p)
        complete &= scan["complete"]
        file_info.append({"path": p.name, "size": p.stat().st_size,
                          "complete": scan["complete"]})
        for name, (type_name, chmeta) in scan["channels"].items():
            if name not in topics:
                topics[name] = {"name": name, "type": type_name, "count": 0,
                                "serialization_format": SERIALIZATION,
                                "offered_qos_profiles": _qos_list(
                                    chmeta.get("offered_qos_profiles")),
                                "type_description_hash": chmeta.get("topic_type_hash", "")}
        for name, n in scan["counts"].items():
            topics[name]["count"] += n
        if scan["start"] is not None:
            start = scan["start"] if start is None else min(start, scan["start"])
            end = scan["end"] if end is None else max(end, scan["end"])
    return {
        "path": str(bagdir if bagdir is not None else files[0]),
        "files": file_info,
        "size": sum(f["size"] for f in file_info),
        "storage_identifier": meta.get("storage_identifier", STORAGE_ID),
        "version": meta.get("version"),
        "ros_distro": meta.get("ros_distro"),
        "start_ns": start,
        "end_ns": end,
        "duration_ns": None if start is None else end - start,
        "message_count": sum(t["count"] for t in topics.values()),
        "complete": complete,
        "topics": sorted(topics.values(), key=lambda t: t["name"]),
    }


def _size_text(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"


def _time_text(ns: int) -> str:
    sec, nsec = divmod(ns, 10**9)
    stamp = datetime.datetime.fromtimestamp(sec).strftime("%b %d %Y %H:%M:%S")
    return f"{stamp}.{nsec:09d} ({sec}.{nsec:09d})"


def _qos_text(q: dict) -> str:
    hist = q.get("history", "?")
    if hist == "keep_last":
        hist = f"keep_last {q.get('depth')}"
    return f"{q.get('reliability', '?')}, {q.get('durability', '?')}, {hist}"


def format_info(bag: dict, verbose: bool = False) -> str:
    """``ros2 bag info`` style text of an :func:`info` result; ``verbose`` adds the offered
    QoS profiles and type hashes."""
    label = lambda text: f"{text + ':':<19}"  # noqa: E731
    lines = [label("Files") + ("\n" + " " * 19).join(f["path"] for f in bag["files"]),
             label("Bag size") + _size_text(bag["size"]),
             label("Storage id") + str(bag["storage_identifier"]),
             label("ROS Distro") + str(bag.get("ros_distro") or "unknown")]
    if bag["start_ns"] is not None:
        d = bag["duration_ns"]
        lines += [label("Duration") + f"{d // 10**9}.{d % 10**9:09d}s",
                  label("Start") + _time_text(bag["start_ns"]),
                  label("End") + _time_text(bag["end_ns"])]
    else:
        lines += [label("Duration") + "0s"]
    lines.append(label("Messages") + str(bag["message_count"]))
    width = max((len(t["name"]) for t in bag["topics"]), default=0)
    twidth = max((len(t["type"] or "") for t in bag["topics"]), default=0)
    cwidth = max((len(str(t["count"])) for t in bag["topics"]), default=0)
    for i, t in enumerate(bag["topics"]):
        head = label("Topic information") if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']:<{twidth}} | "
                     f"Count: {t['count']:>{cwidth}} | Serialization Format: "
                     f"{t['serialization_format']}")
        if verbose:
            for q in t["offered_qos_profiles"]:
                lines.append(" " * 26 + f"Offered QoS: {_qos_text(q)}")
            lines.append(" " * 26 + f"Type hash: {t['type_description_hash'] or 'unknown'}")
    if not bag["topics"]:
        lines.append(label("Topic information"))
    lines += [label("Service") + "0", label("Service information")]
    if not bag["complete"]:
        lines.append("Note: the MCAP file was not closed (the recorder was killed?): counts "
                     "are those of its complete chunks; `maglev bag reindex` repairs it.")
    return "\n".join(lines)


# --- reindex -----------------------------------------------------------------------------------

@dataclass
class ReindexedFile:
    """What :func:`reindex` did with one MCAP file."""
    path: str  #: its name in the bag
    was_complete: bool  #: it had its summary and footer (kept as it was)
    messages: int
    chunks: int  #: chunks kept (of a rewritten file)
    dropped_bytes: int = 0  #: the unfinished end a killed writer left (rewritten files)
    reason: str = ""  #: why the rest of the file was dropped


@dataclass
class ReindexResult:
    """The outcome of :func:`reindex`."""
    path: pathlib.Path
    files: List[ReindexedFile]
    counts: Dict[str, int]  #: messages per topic, as metadata.yaml now says
    start_ns: Optional[int]
    end_ns: Optional[int]

    @property
    def messages(self) -> int:
        return sum(self.counts.values())


def _topic_record(channel: Channel, schema: Optional[Schema]) -> dict:
    return {"name": channel.topic, "type": schema.name if schema is not None else "",
            "serialization_format": channel.message_encoding,
            "offered_qos_profiles": _qos_list(channel.metadata.get("offered_qos_profiles")),
            "type_description_hash": channel.metadata.get("topic_type_hash", ""), "count": 0}


class _Rewrite:
    """A new MCAP file beside ``source`` (``<name>.reindex``) holding the complete records of
    ``source``, written with mcap's Writer: every complete chunk becomes one chunk (the same
    messages, bytes, times and sequence numbers), channels and schemas as they came."""

    def __init__(self, source: pathlib.Path):
        self.source = source
        self.tmp = source.with_name(source.name + ".reindex")
        self.size = source.stat().st_size
        self.header: Optional[Header] = None
        self.file = None
        self.writer: Optional[Writer] = None
        self.schemas: Dict[int, Schema] = {}
        self.schema_ids: Dict[int, int] = {}  # source schema id -> new id
        self.channels: Dict[int, Channel] = {}
        self.channel_ids: Dict[int, int] = {}  # source channel id -> new id
        self.counts: Dict[int, int] = {}  # source channel id -> messages
        self.start: Optional[int] = None
        self.end: Optional[int] = None
        self.chunks = 0
        self.kept = 0  # bytes of the source read as complete records
        self.reason = ""
        self.pending: List = []  # schemas and channels before the writer exists

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def _open(self, compression: str) -> None:
        if self.writer is not None:
            return
        self.tmp.unlink(missing_ok=True)  # left by a reindex that was itself killed
        self.file = open(self.tmp, "wb")
        # chunks end where the source's ended (flush); the size only bounds unchunked input
        self.writer = Writer(self.file, chunk_size=64 << 20,
                             compression=_COMPRESSION.get(compression, CompressionType.ZSTD))
        header = self.header or Header(profile="ros2", library="")
        library = "; ".join(s for s in (header.library, "reindexed by maglev_tools.bag") if s)
        self.writer.start(profile=header.profile, library=library)
        pending, self.pending = self.pending, []
        for record in pending:
            self._add(record)

    def _add(self, record) -> None:
        if self.writer is None:
            self.pending.append(record)
            return
        w = self.writer
        if isinstance(record, Schema):
            if record.id not in self.schema_ids:
                self.schemas[record.id] = record
                self.schema_ids[record.id] = w.register_schema(record.name, record.encoding,
                                                               record.data)
        elif isinstance(record, Channel):
            if record.id not in self.channel_ids:
                if record.schema_id and record.schema_id not in self.schema_ids:
                    raise McapError(f"channel {record.id} refers to the unknown schema "
                                    f"{record.schema_id}")
                self.channels[record.id] = record
                self.counts[record.id] = 0
                self.channel_ids[record.id] = w.register_channel(
                    record.topic, record.message_encoding,
                    self.schema_ids.get(record.schema_id, 0), dict(record.metadata))
        elif isinstance(record, Message):
            cid = self.channel_ids.get(record.channel_id)
            if cid is None:
                raise McapError(f"a message of the unknown channel {record.channel_id}")
            w.add_message(cid, record.log_time, record.data, record.publish_time,
                          record.sequence)
            self.counts[record.channel_id] += 1
            t = record.log_time
            self.start = t if self.start is None or t < self.start else self.start
            self.end = t if self.end is None or t > self.end else self.end

    def copy(self) -> None:
        """Read the source up to its first unfinished (or damaged) record."""
        with open(self.source, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC[:len(head)]:
                raise BagInputError(f"{self.source}: not an MCAP file (it does not start with "
                                    "the MCAP magic)")
            f.seek(0)
            # CRCs checked: a damaged chunk ends what is kept instead of passing on as data
            records = StreamReader(_WholeReads(f), emit_chunks=True, validate_crcs=True).records
            try:
                for record in records:
                    if isinstance(record, Header):
                        self.header = record
                    elif isinstance(record, Chunk):
                        inner = breakup_chunk(record, validate_crc=True)
                        self._open(record.compression)
                        for r in inner:
                            self._add(r)
                        self.writer.flush()
                        self.chunks += 1
                    elif isinstance(record, (Schema, Channel)):
                        self._add(record)
                    elif isinstance(record, Message):  # an unchunked file
                        self._open("zstd")
                        self._add(record)
                    elif isinstance(record, Metadata) and record.name != "rosbag2":
                        self._open("zstd")
                        self.writer.add_metadata(record.name, dict(record.metadata))
                    elif isinstance(record, Attachment):
                        self._open("zstd")
                        self.writer.add_attachment(record.create_time, record.log_time,
                                                   record.name, record.media_type, record.data)
                    elif isinstance(record, (DataEnd, Footer)):
                        break  # the summary section follows: rebuilt from the data
                    self.kept = f.tell()
            except EndOfFile:
                self.reason = "an unfinished record, as a killed writer leaves it"
            except InvalidMagic:
                raise BagInputError(f"{self.source}: not an MCAP file (invalid magic)") from None
            except Exception as err:  # noqa: BLE001 -- mcap, zstd, lz4, struct: damaged data
                self.reason = f"damaged data ({type(err).__name__}: {err})"

    def topics(self) -> List[dict]:
        out: Dict[str, dict] = {}
        for cid, ch in self.channels.items():
            t = out.setdefault(ch.topic, _topic_record(ch, self.schemas.get(ch.schema_id)))
            t["count"] += self.counts[cid]
        return list(out.values())

    def finish(self, metadata: dict) -> None:
        """Write the rosbag2 metadata record, the summary and the footer; sync the file."""
        self._open("zstd")
        self.writer.add_metadata("rosbag2", {"serialized_metadata": _yaml(metadata)})
        self.writer.finish()
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()

    def abort(self) -> None:
        if self.file is not None:
            self.file.close()
        self.tmp.unlink(missing_ok=True)


def _complete_file(path: pathlib.Path, summary) -> tuple:
    """(file entry, topics) of a properly closed MCAP file, from its summary."""
    topics: Dict[str, dict] = {}
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    for cid, ch in summary.channels.items():
        t = topics.setdefault(ch.topic, _topic_record(ch, summary.schemas.get(ch.schema_id)))
        t["count"] += counts.get(cid, 0)
    n = summary.statistics.message_count if summary.statistics else 0
    entry = {"path": path.name, "count": n,
             "start": summary.statistics.message_start_time if n else None,
             "end": summary.statistics.message_end_time if n else None}
    return entry, list(topics.values())


def reindex(path: PathLike) -> ReindexResult:
    """Make the bag directory ``path`` valid again, as ``ros2 bag reindex`` does, also after its
    recorder was killed: an MCAP file without summary and footer is rewritten with every
    complete chunk (the unfinished end a killed writer leaves is dropped), its summary, footer
    and rosbag2 metadata record, and replaces the old one atomically; ``metadata.yaml`` is
    written anew with the true per-topic counts and time span. Complete files stay as they
    are. FileNotFoundError / BagInputError for a path that is not a bag directory,
    ReindexRefused when no complete message is left (the files are not touched then)."""
    directory = pathlib.Path(path)
    if not directory.exists():
        raise FileNotFoundError(f"{directory}: no such bag directory")
    if not directory.is_dir():
        raise BagInputError(f"{directory}: not a bag directory (reindex takes the directory "
                            "that holds metadata.yaml and the .mcap file)")
    try:
        meta = _read_metadata(directory)
    except ValueError:
        meta = None  # a damaged metadata.yaml is what reindex replaces
    _check_storage(directory, meta)
    files = _mcap_files(directory, None)
    if not files:
        raise BagInputError(f"{directory}: not a bag: no .mcap file in it")
    entries, topics, rewrites, reports = [], [], [], []
    try:
        for p in files:
            with open(p, "rb") as f:
                summary = _summary(f)
            if summary is not None:
                entry, file_topics = _complete_file(p, summary)
                reports.append(ReindexedFile(p.name, True, entry["count"],
                                             summary.statistics.chunk_count
                                             if summary.statistics else 0))
            else:
                rw = _Rewrite(p)
                rewrites.append(rw)
                rw.copy()
                entry = {"path": p.name, "count": rw.messages, "start": rw.start,
                         "end": rw.end}
                file_topics = rw.topics()
                reports.append(ReindexedFile(p.name, False, rw.messages, rw.chunks,
                                             rw.size - rw.kept, rw.reason))
            entries.append(entry)
            topics.append(file_topics)
        if rewrites and not sum(e["count"] for e in entries):
            raise ReindexRefused(
                f"{directory}: nothing to recover: "
                + "; ".join(f"{rw.source.name} ({rw.size} bytes) holds no complete chunk"
                            for rw in rewrites)
                + " (a recorder killed before its first flush)")
        merged: Dict[str, dict] = {}
        for file_topics in topics:
            for t in file_topics:
                m = merged.setdefault(t["name"], dict(t, count=0))
                m["count"] += t["count"]
        metadata = _bag_metadata(entries, list(merged.values()),
                                 (meta or {}).get("ros_distro") or ROS_DISTRO)
        for rw in rewrites:
            rw.finish(metadata)
        for rw in rewrites:
            os.replace(rw.tmp, rw.source)
    except BaseException:
        for rw in rewrites:
            rw.abort()
        raise
    _write_metadata(directory, metadata)
    counts = {t["name"]: t["count"] for t in merged.values()}
    spans = [(e["start"], e["end"]) for e in entries if e["count"]]
    return ReindexResult(directory, reports, counts,
                         min(s for s, _ in spans) if spans else None,
                         max(e for _, e in spans) if spans else None)


def format_reindex(result: ReindexResult) -> str:
    """What :func:`reindex` did, a line per file and one for metadata.yaml."""
    lines = []
    for f in result.files:
        if f.was_complete:
            lines.append(f"{f.path}: complete (summary and footer present), kept as it was: "
                         f"{f.messages} messages")
        else:
            why = f" ({f.reason})" if f.reason else ""
            lines.append(f"{f.path}: was not closed: kept {f.chunks} complete chunks "
                         f"({f.messages} messages), dropped the last {f.dropped_bytes} bytes"
                         f"{why}; wrote its summary and footer")
    span = ((result.end_ns - result.start_ns) * 1e-9 if result.start_ns is not None else 0.0)
    lines.append(f"metadata.yaml rewritten: {result.messages} messages on "
                 f"{len(result.counts)} topics over {span:.3f} s")
    return "\n".join(lines)


# --- diff --------------------------------------------------------------------------------------

@dataclass
class TopicDiff:
    """How one topic compares in two bags."""
    topic: str
    count_a: int
    count_b: int
    type_a: str = ""
    type_b: str = ""
    index: Optional[int] = None  #: the first differing message (0-based, log-time order)
    detail: str = ""  #: what differs in it

    @property
    def identical(self) -> bool:
        return (self.count_a == self.count_b and self.type_a == self.type_b
                and self.index is None)

    def describe(self, tolerance: Optional[float] = None) -> str:
        """One line: what differs first, or that every message is the same (byte for byte, or
        float for float within ``tolerance`` when one was given)."""
        same = "identical" if tolerance is None else f"equal within {tolerance:g}"
        if self.count_b == 0 and not self.type_b:
            return f"only in A ({self.count_a} messages)"
        if self.count_a == 0 and not self.type_a:
            return f"only in B ({self.count_b} messages)"
        if self.type_a != self.type_b:
            return f"types differ: {self.type_a} vs {self.type_b}"
        first = f"message {self.index} differs: {self.detail}" if self.index is not None else ""
        if self.count_a != self.count_b:
            common = min(self.count_a, self.count_b)
            return (f"counts differ: {self.count_a} vs {self.count_b}"
                    + (f"; {first}" if first else f" (the first {common} {same})"))
        if first:
            return first
        return f"{same} ({self.count_a} messages)"


@dataclass
class DiffResult:
    """The outcome of :func:`diff`: a :class:`TopicDiff` per compared topic."""
    topics: List[TopicDiff] = field(default_factory=list)
    tolerance: Optional[float] = None

    @property
    def identical(self) -> bool:
        return all(t.identical for t in self.topics)

    def format(self) -> str:
        width = max((len(t.topic) for t in self.topics), default=0)
        lines = [f"{t.topic:<{width}}  {t.describe(self.tolerance)}" for t in self.topics]
        differ = sum(not t.identical for t in self.topics)
        same = "identical" if self.tolerance is None else f"equal within {self.tolerance:g}"
        lines.append(f"{len(self.topics)} topics {same}" if not differ
                     else f"{differ} of {len(self.topics)} topics differ")
        return "\n".join(lines)


class _Decoder:
    """Decodes the CDR messages of one bag with rosbags, from the bag's own ``ros2msg``
    schemas (rosbags' Jazzy typestore for a type whose schema it cannot parse)."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore
        self.store = get_typestore(Stores.EMPTY)
        self._known: Dict[str, bool] = {}

    def decode(self, schema: Optional[Schema], data: bytes):
        """The message, or None if it cannot be decoded."""
        if schema is None:
            return None
        name = schema.name
        if name not in self._known:
            self._known[name] = self._register(schema)
        store = self.store if self._known[name] else typestore()
        try:
            return store.deserialize_cdr(data, name)
        except Exception:  # noqa: BLE001 -- bytes that are not the type, an unknown type
            return None

    def _register(self, schema: Schema) -> bool:
        from rosbags.typesys import get_types_from_idl, get_types_from_msg
        try:
            text = schema.data.decode()
            types = (get_types_from_idl(text) if schema.encoding == "ros2idl"
                     else get_types_from_msg(text, schema.name))
            self.store.register(types)
            return True
        except Exception:  # noqa: BLE001 -- a schema rosbags cannot parse
            return False


def _value_text(v) -> str:
    """A field value as the diff prints it: floats to the last digit, strings quoted."""
    return repr(v) if isinstance(v, (float, str)) else str(v)


def _difference(a, b, tolerance: float, where: str, store) -> Optional[str]:
    """The first field in which decoded messages ``a`` and ``b`` differ, as text, or None:
    floats within ``tolerance`` (absolute; NaN equals NaN), everything else exact."""
    import numpy as np

    if hasattr(a, "__msgtype__") and hasattr(b, "__msgtype__"):
        if a.__msgtype__ != b.__msgtype__:
            return f"{where or 'type'}: {a.__msgtype__} vs {b.__msgtype__}"
        for name, _ in store.fielddefs[a.__msgtype__][1]:
            d = _difference(getattr(a, name), getattr(b, name), tolerance,
                            f"{where}.{name}" if where else name, store)
            if d is not None:
                return d
        return None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return f"{where}: {len(a)} vs {len(b)} elements"
        if a.dtype.kind == "f" or b.dtype.kind == "f":
            fa, fb = a.astype(float), b.astype(float)
            bad = ~((np.abs(fa - fb) <= tolerance) | (np.isnan(fa) & np.isnan(fb)))
        else:
            bad = a != b
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            return f"{where}[{i}]: {_value_text(a[i].item())} vs {_value_text(b[i].item())}"
        return None
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return f"{where}: {len(a)} vs {len(b)} elements"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _difference(x, y, tolerance, f"{where}[{i}]", store)
            if d is not None:
                return d
        return None
    if isinstance(a, float) and isinstance(b, float):
        if abs(a - b) <= tolerance or (math.isnan(a) and math.isnan(b)):
            return None
        return f"{where}: {_value_text(a)} vs {_value_text(b)}"
    if type(a) is not type(b) or a != b:
        return f"{where}: {_value_text(a)} vs {_value_text(b)}"
    return None


def _first_byte(a: bytes, b: bytes) -> int:
    return next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))


def _compare(a_schema, a: bytes, b_schema, b: bytes, tolerance: Optional[float],
             decoders) -> Optional[str]:
    """None when message ``a`` equals ``b`` (the same bytes; with a tolerance, the same fields
    within it), else what differs first."""
    if a == b:
        return None
    ma, mb = decoders[0].decode(a_schema, a), decoders[1].decode(b_schema, b)
    if ma is None or mb is None:
        return (f"bytes differ from offset {_first_byte(a, b)} ({len(a)} vs {len(b)} bytes; "
                "not decodable)")
    store = decoders[0].store if a_schema.name in decoders[0].store.fielddefs else typestore()
    try:
        d = _difference(ma, mb, tolerance or 0.0, "", store)
    except (AttributeError, KeyError):  # the bags define the type differently
        d = f"bytes differ from offset {_first_byte(a, b)} (the definitions differ)"
    if d is not None:
        return d
    if tolerance is not None:
        return None
    return (f"bytes differ from offset {_first_byte(a, b)} ({len(a)} vs {len(b)} bytes; the "
            "decoded fields are equal)")


def diff(a: PathLike, b: PathLike, tolerance: Optional[float] = None,
         topics: Optional[Sequence[str]] = None, exclude: Sequence[str] = ()) -> DiffResult:
    """Compare bags ``a`` and ``b`` topic by topic: the same topics, and per topic the same
    type, the same number of messages and, in log-time order, byte-identical messages (log and
    publish times are not compared: they are when each run received them). ``tolerance``: the
    messages are decoded (rosbags, each bag's own definitions) and float fields may differ by up
    to it (absolute); integers (stamps included), strings, booleans and sequence lengths stay
    exact. ``topics``: only these (each must be in one of the bags); ``exclude``: not these.
    FileNotFoundError / ValueError for a missing or corrupt bag, a bad tolerance or topic."""
    if tolerance is not None and not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance {tolerance!r} is invalid: allowed a finite number >= 0")
    # the topics of both bags first: a missing or damaged bag is an error before any output
    infos = [info(a), info(b)]
    names = [{t["name"]: t["type"] for t in i["topics"]} for i in infos]
    every = sorted(set(names[0]) | set(names[1]))
    if topics:
        unknown = [t for t in topics if t not in every]
        if unknown:
            raise ValueError(f"topic {unknown[0]!r} is in neither bag (topics: "
                             f"{', '.join(every) or 'none'})")
        chosen = sorted(set(topics))
    else:
        chosen = every
    chosen = [t for t in chosen if t not in set(exclude)]
    # bag A's messages per topic in memory, bag B's compared as they come
    a_msgs: Dict[str, list] = {t: [] for t in chosen}
    for _, schema, channel, message in _iter_bag(a, chosen) if chosen else ():
        a_msgs[channel.topic].append((schema, message.data))
    result = {t: TopicDiff(t, len(a_msgs[t]), 0, names[0].get(t, ""), names[1].get(t, ""))
              for t in chosen}
    decoders = (_Decoder(), _Decoder())
    for _, schema, channel, message in _iter_bag(b, chosen) if chosen else ():
        d = result[channel.topic]
        i = d.count_b
        d.count_b += 1
        if d.index is None and i < d.count_a and d.type_a == d.type_b:
            a_schema, a_data = a_msgs[channel.topic][i]
            detail = _compare(a_schema, a_data, schema, message.data, tolerance, decoders)
            if detail is not None:
                d.index, d.detail = i, detail
    return DiffResult([result[t] for t in chosen], tolerance)
