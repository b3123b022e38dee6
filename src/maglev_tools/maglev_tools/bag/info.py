"""``maglev bag info``: what a bag holds (topics, types, QoS, counts, span), from its summary
or, for a bag whose writer was killed, from a scan of its complete chunks."""

from __future__ import annotations

import datetime
import errno
import pathlib
from typing import Dict

from maglev_tools.bag.metadata import PathLike, SERIALIZATION, STORAGE_ID, _bag_files
from maglev_tools.bag.qos import _qos_list
from maglev_tools.bag.reader import _corrupt, _linear, _summary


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
