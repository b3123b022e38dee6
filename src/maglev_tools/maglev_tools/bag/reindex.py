"""``maglev bag reindex``: the bag of a killed recorder made complete (its complete chunks
rewritten with an index and a summary, ``metadata.yaml`` from what they hold)."""

from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass
from typing import Dict, List, Optional

from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import (Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata,
                          Schema)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from maglev_tools.bag.metadata import (BagInputError, MCAP_MAGIC, PathLike, ROS_DISTRO,
                                       _COMPRESSION, _bag_metadata, _check_storage, _mcap_files,
                                       _read_metadata, _write_metadata, _yaml)
from maglev_tools.bag.qos import _qos_list
from maglev_tools.bag.reader import _WholeReads, _summary


class ReindexRefused(RuntimeError):
    """:func:`reindex` found nothing it could recover (``maglev bag reindex`` exits 1)."""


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
