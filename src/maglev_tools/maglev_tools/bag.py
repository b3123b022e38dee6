"""rosbag2 bags without rosbag2: a light recorder, ``info`` and a reader (INTERFACE.md "Bags").

A bag is a directory ``NAME/`` with ``metadata.yaml`` (rosbag2 metadata version 9, as Jazzy's
rosbag2 writes it) and ``NAME_0.mcap``: MCAP profile ``ros2``, one schema per type (encoding
``ros2msg``: the type's .msg text, then for every dependency a line of 80 ``=``, ``MSG: pkg/Type``
and its text, as rosbag2's local message-definition source builds it), message encoding ``cdr``,
channel metadata ``offered_qos_profiles`` (the publishers' QoS, YAML) and ``topic_type_hash``
(RIHS01). Messages are the exact bytes taken from the middleware; log time = the middleware's
receive time, publish time = the source timestamp [ns since the Unix epoch, system clock].

The recorder never spins an executor: one loop sleeps ``poll_period_s``, then takes every waiting
message of every subscription directly (``take_message(raw=True)``) into the current MCAP chunk.
Subscriptions keep ``depth`` (10000) messages, so a 1 kHz topic can wait up to ten seconds (a
recorder that shares the cores with a lockstep loop, which does not wait for it, falls behind in
bursts; with 1000 a demo bag under two CPU hogs lost 100-300 messages of a topic; the queue
costs memory only while it holds messages, ≈ 0.3 kB each). Every
``flush_period_s`` the chunk is finished and the file flushed, then ``metadata.yaml`` rewritten
(atomically): a recorder killed hard loses at most that last second, and its bag still opens
with :func:`info` and :func:`read` (the complete chunks). Ctrl-C closes the bag properly.

API: :func:`record` / :class:`Recorder` (record), :class:`BagWriter` (write without ROS),
:func:`info` + :func:`format_info` (``maglev bag info``), :func:`read` (messages for the plot),
:func:`message_type`, :func:`message_definition`.
"""

from __future__ import annotations

import datetime
import importlib
import importlib.util
import io
import json
import os
import pathlib
import re
import struct
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable, Dict, Iterable, Iterator, List, NamedTuple, Optional, Sequence, Union

import yaml

from maglev_tools.interfaces import message_type, split_type  # noqa: F401 (API)
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

PathLike = Union[str, os.PathLike]

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9  #: rosbag2 metadata version of Jazzy
STORAGE_ID = "mcap"
SERIALIZATION = "cdr"
SCHEMA_ENCODING = "ros2msg"
LIBRARY = f"maglev_tools.bag; {LIBRARY_IDENTIFIER}"
DEFINITION_DELIMITER = "=" * 80
MCAP_MAGIC = b"\x89MCAP0\r\n"
DEFAULT_DEPTH = 10000
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml: ~6x faster than pure Python


def _yaml(data) -> str:
    return yaml.dump(data, Dumper=_DUMPER, sort_keys=False, default_flow_style=False)

# rosbag2's MSG_FIELD_TYPE_REGEX: the type of each field line ("foo_msgs/Bar" in "foo_msgs/Bar[] b")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"))


# --- message types -----------------------------------------------------------------------------

def share_directory(package: str) -> pathlib.Path:
    """The share directory of ``package`` (its ``msg/*.msg`` files): from the ament index when
    there is one, else ``<prefix>/share/<package>`` of this interpreter (a plain venv)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return pathlib.Path(get_package_share_directory(package))
    except Exception:  # no AMENT_PREFIX_PATH in a plain venv, or not indexed
        pass
    candidates = [pathlib.Path(sys.prefix) / "share" / package]
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:  # <prefix>/lib/pythonX.Y/site-packages/<pkg>/__init__.py
        candidates.append(pathlib.Path(spec.origin).resolve().parents[4] / "share" / package)
    for c in candidates:
        if c.is_dir():
            return c
    raise ValueError(f"no share directory for package {package!r} (looked in "
                     f"{', '.join(str(c) for c in candidates)})")


def _msg_file(name: str) -> pathlib.Path:
    package, kind, typ = split_type(name)
    path = share_directory(package) / kind / f"{typ}.msg"
    if not path.is_file():
        raise ValueError(f"no message definition for {name!r}: {path} does not exist")
    return path


def _dependencies(text: str, package: str) -> List[str]:
    """The non-primitive field types of a .msg text, sorted (as rosbag2's std::set)."""
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        typ = match.group(1)
        if typ in _PRIMITIVES:
            continue
        if "/" not in typ:
            typ = "std_msgs/Header" if typ == "Header" else f"{package}/{typ}"
        deps.add(typ)
    return sorted(deps)


def message_definition(name: str) -> str:
    """The full ``ros2msg`` definition rosbag2 stores in the MCAP schema of type ``name``: the
    .msg text, then depth first, each dependency once, ``\\n`` + 80 ``=`` + ``\\nMSG: pkg/Type\\n``
    + its text. ValueError if a .msg file is missing."""
    seen = set()

    def text_of(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f"message definition of {name!r} nests too deeply")
        text = _msg_file(type_name).read_text()
        out = text
        for dep in _dependencies(text, split_type(type_name)[0]):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{DEFINITION_DELIMITER}\nMSG: {dep}\n" + text_of(dep, depth - 1)
        return out

    return text_of(name, 50)


def type_hash(name: str) -> str:
    """RIHS01 type hash of ``name`` from the generated ``<Type>.json`` ('' if there is none)."""
    package, kind, typ = split_type(name)
    try:
        data = json.loads((share_directory(package) / kind / f"{typ}.json").read_text())
    except (OSError, ValueError):
        return ""
    full = f"{package}/{kind}/{typ}"
    return next((h["hash_string"] for h in data.get("type_hashes", ())
                 if h.get("type_name") == full), "")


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
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE, "": CompressionType.NONE}
        if compression not in kinds:
            raise ValueError(f"compression {compression!r} is invalid: allowed zstd, lz4, none")
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._file = open(self.mcap_path, "wb")
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=kinds[compression])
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
        :func:`message_definition`, the hash to the type's generated one."""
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

    def take_from(self, topic: BagTopic, take: Callable, cls: type,
                  clock: Callable[[], int] = time.time_ns) -> int:
        """Write every message ``take(cls, True)`` returns until it returns None (an rclpy
        subscription handle's raw take: (bytes, info)); log time = the middleware's receive
        time (``clock()`` if it has none), publish time = the source timestamp. Returns how
        many. The recorder's hot loop: no per-message bookkeeping beyond the MCAP write."""
        add, cid = self._add, topic.channel_id
        n, lo, hi = 0, 2**63 - 1, 0
        while True:
            taken = take(cls, True)
            if taken is None:
                break
            data, info = taken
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
        start = self.start_ns if self.message_count else 0
        duration = self.end_ns - self.start_ns if self.message_count else 0
        name = self.mcap_path.name
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type,
                                    "serialization_format": SERIALIZATION,
                                    "offered_qos_profiles": t.offered_qos_profiles,
                                    "type_description_hash": t.type_description_hash},
                 "message_count": t.count}
                for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [name],
            "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": self.message_count}],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }

    def write_metadata(self) -> None:
        """Write metadata.yaml atomically (a reader never sees half a file)."""
        text = _yaml({"rosbag2_bagfile_information": self.metadata()})
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text)
        os.replace(tmp, self.path / "metadata.yaml")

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
    cls: type
    topic: BagTopic


def _ignore(_msg) -> None:
    pass


class Recorder:
    """Records topics into a new bag at ``output`` (see the module docstring).

    ``topics``: names to record (relative ones resolve against ``namespace``); ``all_topics``:
    every topic with a publisher, including ones that appear later (the graph is checked every
    ``discovery_period_s``), hidden ones only with ``include_hidden``, minus ``exclude``. A topic
    is subscribed once it has a publisher; one whose type cannot be imported (or has no .msg) is
    skipped with a warning to ``log``. ``context``: an initialised rclpy Context (None: the
    default one, which must be initialised). ``run`` records, ``close`` finishes the bag.
    """

    def __init__(self, output: PathLike, topics: Sequence[str] = (), *, all_topics: bool = False,
                 context=None, namespace: str = "/", exclude: Sequence[str] = (),
                 include_hidden: bool = False, depth: int = DEFAULT_DEPTH,
                 poll_period_s: float = 0.01, discovery_period_s: float = 0.5,
                 flush_period_s: float = 1.0, chunk_size: int = 1 << 20,
                 compression: str = "zstd",
                 on_progress: Optional[Callable[[Progress], None]] = None,
                 progress_period_s: float = 1.0,
                 log: Optional[Callable[[str], None]] = None,
                 node_name: str = "maglev_bag_recorder"):
        import rclpy
        from rclpy.expand_topic_name import expand_topic_name
        from rclpy.validate_full_topic_name import validate_full_topic_name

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
            self._entries.append(_Entry(sub, cls, topic))
            new += 1
        return new

    @property
    def complete(self) -> bool:
        """True when every explicitly named topic is subscribed (always False with -a)."""
        return not self.all_topics and self.wanted <= (
            {e.topic.name for e in self._entries} | set(self.skipped))

    # -- messages --
    def take_all(self) -> int:
        """Take every message waiting on every subscription into the bag; returns how many."""
        take_from = self.bag.take_from
        n = 0
        for sub, cls, topic in self._entries:
            handle = sub.handle
            with handle:
                n += take_from(topic, handle.take_message, cls)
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


def _bag_files(path: PathLike):
    """(bag directory or None, metadata mapping or None, MCAP files) of a bag directory or of
    one .mcap file."""
    path = pathlib.Path(path)
    if path.is_file():
        return None, None, [path]
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such bag (a directory or an .mcap file)")
    meta = None
    meta_path = path / "metadata.yaml"
    if meta_path.is_file():
        try:
            meta = (yaml.safe_load(meta_path.read_text()) or {}).get(
                "rosbag2_bagfile_information")
        except yaml.YAMLError as err:
            raise ValueError(f"{meta_path}: invalid YAML: {err}") from None
    if meta and meta.get("storage_identifier", STORAGE_ID) != STORAGE_ID:
        raise ValueError(f"{path}: storage {meta.get('storage_identifier')!r} is not supported "
                         "(only mcap)")
    names = [pathlib.PurePath(p).name for p in (meta or {}).get("relative_file_paths", ())]
    files = [path / n for n in names if (path / n).is_file()] or sorted(path.glob("*.mcap"))
    if not files:
        raise FileNotFoundError(f"{path}: no .mcap file in the bag")
    return path, meta, files


class _Prefix:
    """The first ``length`` bytes of a binary file, as a stream."""

    def __init__(self, f, length: int):
        self._f, self._left = f, length

    def read(self, n: int = -1) -> bytes:
        n = self._left if n is None or n < 0 or n > self._left else n
        data = self._f.read(n)
        self._left -= len(data)
        return data


def _complete_prefix(f) -> int:
    """Length of the leading complete MCAP records of a file (magic included)."""
    size = f.seek(0, io.SEEK_END)
    pos = len(MCAP_MAGIC)
    while pos + 9 <= size:
        f.seek(pos)
        _, length = struct.unpack("<BQ", f.read(9))
        if pos + 9 + length > size:
            break
        pos += 9 + length
    return pos


def _summary(f):
    """The MCAP summary of a properly closed file, else None (killed while recording)."""
    size = f.seek(0, io.SEEK_END)
    if size < 2 * len(MCAP_MAGIC):
        return None
    f.seek(size - len(MCAP_MAGIC))
    if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        return None
    try:
        f.seek(0)
        summary = SeekingReader(f).get_summary()
    except (McapError, struct.error, ValueError):
        return None
    return summary


def _linear(f, topics) -> Iterator:
    """(schema, channel, message) of the complete records of a truncated MCAP, in file order."""
    length = _complete_prefix(f)
    f.seek(0)
    try:
        yield from NonSeekingReader(_Prefix(f, length)).iter_messages(
            topics=topics, log_time_order=False)
    except McapError:  # EndOfFile at the end of the complete records
        return


def _iter_mcap(path: pathlib.Path, topics) -> Iterator:
    """(schema, channel, message) in log-time order; a truncated file yields its complete
    chunks (sorted in memory)."""
    with open(path, "rb") as f:
        if _summary(f) is not None:
            f.seek(0)
            yield from SeekingReader(f).iter_messages(topics=topics, log_time_order=True)
        else:
            items = list(_linear(f, topics))
            items.sort(key=lambda item: item[2].log_time)
            yield from items


def read(path: PathLike, topics: Optional[Iterable[str]] = None, raw: bool = False
         ) -> Iterator[BagMessage]:
    """The messages of a bag (a directory or an .mcap file) in log-time order, as
    ``(topic, type_name, log_time_ns, message)``; only ``topics`` if given; ``raw``: the CDR
    bytes instead of the deserialized message. A bag whose recorder was killed reads up to its
    last complete chunk. ValueError for a type that cannot be imported."""
    from rclpy.serialization import deserialize_message

    wanted = None if topics is None else list(topics)
    classes: Dict[str, type] = {}
    _, _, files = _bag_files(path)
    for mcap_path in files:
        messages = _iter_mcap(mcap_path, wanted)
        while True:
            try:
                item = next(messages, None)
                if item is None:
                    break
                schema, channel, message = item
                type_name = schema.name if schema is not None else ""
                if raw:
                    out = BagMessage(channel.topic, type_name, message.log_time, message.data)
                else:
                    cls = classes.get(type_name)
                    if cls is None:
                        cls = classes[type_name] = message_type(type_name)
                    out = BagMessage(channel.topic, type_name, message.log_time,
                                     deserialize_message(message.data, cls))
            except ValueError:
                raise
            except Exception as err:  # zstd, struct, KeyError, the rmw's own errors
                raise _corrupt(mcap_path, err) from None
            yield out


def _corrupt(path, err: BaseException) -> ValueError:
    return ValueError(f"{path}: corrupt MCAP ({type(err).__name__}: {err})")


def _scan(path: pathlib.Path) -> dict:
    """Channels, counts and time range of one MCAP file (from its summary, else by a scan);
    ValueError for a corrupt file."""
    try:
        return _scan_file(path)
    except (OSError, ValueError):
        raise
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
            qos = yaml.safe_load(qos) or []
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
                qos = yaml.safe_load(chmeta.get("offered_qos_profiles", "") or "") or []
                topics[name] = {"name": name, "type": type_name, "count": 0,
                                "serialization_format": SERIALIZATION,
                                "offered_qos_profiles": qos,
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
                     "are those of its complete chunks.")
    return "\n".join(lines)
