"""Writing a bag without ROS: MCAP chunks through mcap's ``Writer``, and ``metadata.yaml``
rewritten atomically at every flush, so a writer killed hard leaves a bag that opens."""

from __future__ import annotations

import pathlib
import time
from dataclasses import dataclass
from typing import Callable, Dict, Iterable, List, Optional, Sequence

from mcap.writer import Writer

from maglev_tools.bag.metadata import (LIBRARY, PathLike, SCHEMA_ENCODING, SERIALIZATION,
                                       _COMPRESSION, _bag_metadata, _write_metadata, _yaml)
from maglev_tools.bag.qos import qos_yaml
from maglev_tools.bag.schemas import message_definition, type_hash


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
