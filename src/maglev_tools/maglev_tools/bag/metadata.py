"""The bag directory: rosbag2's ``metadata.yaml`` (version 9, Jazzy) beside its MCAP files, the
format's constants, and finding a bag's files from its path."""

from __future__ import annotations

import os
import pathlib
import re
from typing import List, Optional, Sequence, Union

import yaml
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType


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
