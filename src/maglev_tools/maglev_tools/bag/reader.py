"""Reading a bag's messages (``maglev plot``, the analyses): chunks read whole and checked
against their CRCs; a damaged bag is refused naming the file, never read as other data."""

from __future__ import annotations

import errno
import heapq
import os
import pathlib
import zlib
from typing import Dict, Iterable, Iterator, NamedTuple, Optional

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from maglev_tools.interfaces import message_type
from maglev_tools.bag.metadata import MCAP_MAGIC, PathLike, _bag_files


class BagMessage(NamedTuple):
    """One message read from a bag (unpacks as ``topic, type_name, log_time_ns, message``)."""
    topic: str
    type_name: str
    log_time_ns: int  #: receive time [ns since the epoch]
    message: object  #: the deserialized message (bytes with ``raw=True``)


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
