"""rosbag2 bags on well-kept libraries: a light recorder, ``info``, a reader, ``reindex`` and
``diff`` (README "The verbs": ``maglev bag``), one module each.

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
recorder killed hard loses at most that last half second (the default period); its bag opens
with :func:`info` and :func:`read` (the complete chunks), and :func:`reindex` (``maglev bag
reindex``) turns it into a complete one. Ctrl-C closes the bag properly.

Modules: ``metadata`` (the directory, ``metadata.yaml``, the format's constants), ``schemas``
(message definitions, type hashes), ``qos``, ``writer`` (:class:`BagWriter`, without ROS),
``recorder`` (:func:`record`, :class:`Recorder`), ``reader`` (:func:`read`), ``info``
(:func:`info`, :func:`format_info`), ``reindex``, ``diff``. Their API is this package's: callers
use ``bag.read``, ``bag.info``, ...
"""

from maglev_tools.interfaces import message_type, split_type
from maglev_tools.bag.metadata import (DEFAULT_DEPTH, LIBRARY, MCAP_MAGIC, METADATA_VERSION,
                                       ROS_DISTRO, SCHEMA_ENCODING, SERIALIZATION, STORAGE_ID,
                                       BagInputError, PathLike)
from maglev_tools.bag.schemas import message_definition, type_hash, typestore
from maglev_tools.bag.qos import qos_to_dict, qos_yaml, subscription_qos
from maglev_tools.bag.writer import BagTopic, BagWriter
from maglev_tools.bag.reader import BagMessage, read
from maglev_tools.bag.info import format_info, info
from maglev_tools.bag.recorder import (Progress, Recorder, RecordResult, default_bag_path,
                                       format_progress, record)
from maglev_tools.bag.reindex import (ReindexedFile, ReindexRefused, ReindexResult,
                                      format_reindex, reindex)
from maglev_tools.bag.diff import DiffResult, TopicDiff, diff

__all__ = [
    "DEFAULT_DEPTH", "LIBRARY", "MCAP_MAGIC", "METADATA_VERSION", "ROS_DISTRO", "SCHEMA_ENCODING",
    "SERIALIZATION", "STORAGE_ID", "BagInputError", "PathLike", "message_type", "split_type",
    "message_definition", "type_hash", "typestore", "qos_to_dict", "qos_yaml", "subscription_qos",
    "BagTopic", "BagWriter", "BagMessage", "read", "format_info", "info", "Progress", "Recorder",
    "RecordResult", "default_bag_path", "format_progress", "record", "ReindexedFile",
    "ReindexRefused", "ReindexResult", "format_reindex", "reindex", "DiffResult", "TopicDiff",
    "diff",
]
