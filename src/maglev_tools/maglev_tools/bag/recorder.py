"""The recorder (``maglev bag record``): subscriptions taken in one loop without an executor,
into a :class:`~maglev_tools.bag.writer.BagWriter`; Ctrl-C closes the bag."""

from __future__ import annotations

import datetime
import os
import pathlib
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence

from maglev_tools.interfaces import message_type
from maglev_tools.bag.info import _size_text
from maglev_tools.bag.metadata import DEFAULT_DEPTH, PathLike
from maglev_tools.bag.qos import qos_to_dict, subscription_qos
from maglev_tools.bag.schemas import message_definition
from maglev_tools.bag.writer import BagTopic, BagWriter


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
