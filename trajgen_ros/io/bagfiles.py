"""
What the bag writer and readers share: storage plugins, format version, the rosbags
typestore, the errors rosbags raises, offered-QoS profiles as rosbag2 writes them, output
path checks, and the small file-system pieces of crash-safe writing (atomic
``metadata.yaml`` replacement, fsync, the ``ros_distro`` rosbag2 writes).  No rclpy.

Every topic's offered QoS profiles are written into the bag metadata (``metadata.yaml`` and
the storage's own topic table) in rosbag2 format 9 -- lower-case policy names, durations as
{sec, nsec}, ``RMW_DURATION_INFINITE`` for "no deadline/lifespan/lease" -- so ``ros2 bag
play`` offers the same QoS again.  Default: reliable, keep-all, volatile (what the generator
offers); the metadata topic is transient-local (latched) with depth 1.
"""

import logging
import os
import re
import sqlite3
import struct
from contextlib import suppress
from pathlib import Path

import apsw
import numpy as np
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import ReaderError, StoragePlugin, WriterError
from rosbags.typesys import Stores, get_typestore

from trajgen_ros.core.validation import InputError
from trajgen_ros.paths import check_text, kind_of
from trajgen_ros.io import messages as m

__all__ = ["STORAGES", "BAG_VERSION", "DEFAULT_QOS_DEPTH", "DURATION_INFINITE", "READ_ERRORS",
           "WRITE_ERRORS", "LOG", "typestore", "qos_profile", "default_qos", "check_output_path",
           "ROS_DISTRO", "RESERVE_NAME", "RESERVE_MIN"]

#: Storage plugins, by the name the CLI and the recorder take.
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
#: rosbag2 format version written.
BAG_VERSION = 9
#: Default history depth of the offered QoS: 0 = keep all (the generator node's default).
DEFAULT_QOS_DEPTH = 0
#: RMW_DURATION_INFINITE as rosbag2 stores it.
DURATION_INFINITE = QosTime(9223372036, 854775807)

#: What rosbags raises on a bag it cannot read: its own ReaderError, OSError for the files, and
#: what its parsers let through on a damaged file (a seeded test damages bags of both storages
#: and finds these): a truncated or overwritten mcap gives struct.error or OverflowError, a
#: damaged topic table UnicodeDecodeError or KeyError, a damaged sqlite3 page apsw.Error.
READ_ERRORS = (ReaderError, OSError, struct.error, OverflowError, UnicodeDecodeError,
               LookupError, apsw.Error, sqlite3.Error,    # sqlite3: io.recover's own reading
               MemoryError)   # a corrupt record length: rosbags asks read() for exabytes
#: What rosbags raises when it cannot create or write a bag: its own WriterError (the folder
#: exists), OSError (mkdir, the mcap file), sqlite3.Error (the sqlite3 database).
WRITE_ERRORS = (WriterError, OSError, sqlite3.Error)

_TYPESTORE = None
LOG = logging.getLogger("trajgen_ros.io")


def typestore():
    """The rosbags typestore of ROS 2 Jazzy (cached)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


# --- QoS -------------------------------------------------------------------------

def _duration(ns, name):
    if ns is None:
        return DURATION_INFINITE
    ns = int(ns)
    if ns < 0:
        raise InputError(f"qos.{name}", "must be >= 0 ns or None (infinite)", ns)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def _policy(enum, value, name):
    key = str(getattr(value, "name", value)).upper()
    try:
        return enum[key]
    except KeyError:
        raise InputError(f"qos.{name}", "must be one of "
                         + ", ".join(e.name.lower() for e in enum), value) from None


def qos_profile(*, depth=DEFAULT_QOS_DEPTH, reliability="reliable", durability="volatile",
                history="keep_last", liveliness="automatic", deadline_ns=None, lifespan_ns=None,
                liveliness_lease_duration_ns=None, avoid_ros_namespace_conventions=False):
    """
    One offered QoS profile in rosbags' form.

    Parameters
    ----------
    depth : int
        History depth (keep_last).
    reliability, durability, history, liveliness : str or enum
        Policy names, case-insensitive (``"reliable"``, ``"BEST_EFFORT"``, ...), or any enum
        member whose ``.name`` is one (rclpy's ``ReliabilityPolicy.RELIABLE`` works).
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns : int or None
        Durations [ns]; None (or 2**63 - 1) means infinite.

    Returns
    -------
    rosbags.interfaces.Qos
    """
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or depth < 0:
        raise InputError("qos.depth", "must be an integer >= 0", depth)
    return Qos(
        history=_policy(QosHistory, history, "history"),
        depth=int(depth),
        reliability=_policy(QosReliability, reliability, "reliability"),
        durability=_policy(QosDurability, durability, "durability"),
        deadline=_duration(deadline_ns, "deadline_ns"),
        lifespan=_duration(lifespan_ns, "lifespan_ns"),
        liveliness=_policy(QosLiveliness, liveliness, "liveliness"),
        liveliness_lease_duration=_duration(liveliness_lease_duration_ns,
                                            "liveliness_lease_duration_ns"),
        avoid_ros_namespace_conventions=bool(avoid_ros_namespace_conventions),
    )


def default_qos(topic, *, depth=DEFAULT_QOS_DEPTH):
    """
    The offered QoS profiles written for ``topic``: what the generator node offers --
    reliable, volatile, keep-all (``depth`` 0) or keep-last ``depth`` -- and for
    ``/trajgen/metadata`` and ``/tf_static`` a latched profile (transient_local, depth 1).
    """
    if _abs(topic) in (m.TOPIC_METADATA, m.TOPIC_TF_STATIC):
        return [qos_profile(depth=1, durability="transient_local")]
    return [qos_profile(depth=depth, history="keep_all" if depth == 0 else "keep_last")]


# --- helpers ---------------------------------------------------------------------

def _abs(topic):
    return topic if topic.startswith("/") else "/" + topic


class _NothingFlushed(Exception):
    """No flush had completed when the storage failed: nothing readable to keep."""


def _one_line(err):
    """``Type: message`` of a library's exception on one line (YAML errors span several)."""
    return f"{type(err).__name__}: " + " ".join(str(err).split())


def _storage(storage):
    if storage not in STORAGES:
        raise InputError("storage", "must be one of " + ", ".join(STORAGES), storage)
    return STORAGES[storage]


def check_output_path(path, field="output"):
    """
    Validate a bag path that is about to be created (call it before long work).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        ``field``: the path exists (never overwritten), is empty, or lies under a file.
    """
    path = check_text(path, field)
    if path.exists() or path.is_symlink():
        raise InputError(field, "already exists; refusing to overwrite it", str(path))
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(field, f"cannot create a bag under {parent} ({kind_of(parent)}, not "
                                "a directory)", str(path))
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(field, f"cannot create a bag: {parent} is not writable", str(path))
    return path


# --- incremental writer ------------------------------------------------------------

#: The ``ros_distro`` a bag records, as rosbag2 writes it (rosbags writes ``rosbags``).
ROS_DISTRO = "jazzy"
_DISTRO_LINE = re.compile(r"^(\s*ros_distro:\s*)rosbags\s*$", re.MULTILINE)


def _as_distro(text):
    return _DISTRO_LINE.sub(lambda mt: mt.group(1) + ROS_DISTRO, text)


def _replace_atomically(path, text):
    """Write ``text`` to ``path`` through a synced temporary file and a rename: a reader (or a
    crash) sees the old content or the new, never a torn file."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _sync_dir(path.parent)


def _sync_file(path):
    """fsync a file -- or a folder, so that a rename or a new file in it is durable."""
    with suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


_sync_dir = _sync_file


def _metadata_as_distro(path):
    meta = Path(path) / "metadata.yaml"
    _replace_atomically(meta, _as_distro(meta.read_text(encoding="utf-8")))


def _file_info(writer):
    """What ``metadata.yaml`` says of one storage file of an open rosbags ``Writer``: its
    name, first and last stamp [ns], message count and counts by topic."""
    return {"path": writer.storage.path.name, "start": writer.min_timestamp,
            "end": writer.max_timestamp, "count": sum(writer.counts.values()),
            "topics": {c.topic: writer.counts[c.id] for c in writer.connections}}


def _metadata_text(writer, cache, previous=(), *, current=True):
    """
    ``metadata.yaml`` of an open rosbags ``Writer`` with the counts so far: the structure
    rosbags' own close writes (rosbag2 format 9, keys sorted), dumped with libyaml; each
    topic's constant part is dumped once into ``cache`` (rosbags' pure-Python dump costs a
    large share of a recorder's time at every flush).

    ``previous``: the :func:`_file_info` of the files of a split bag written before the
    writer's file (same topics, same connection ids); the metadata then lists every file
    (``relative_file_paths``, ``files`` with each one's start, duration and count) and the
    totals over them, as rosbag2 writes a split bag.  ``current`` False: the writer's file is
    closed and already among ``previous``.
    """
    import yaml
    from rosbags.interfaces import ConnectionExtRosbag2
    from rosbags.rosbag2.metadata import dump_qos_v9
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    conns = [c for c in writer.connections if isinstance(c.ext, ConnectionExtRosbag2)]
    files = list(previous) + ([_file_info(writer)] if current else [])
    count = sum(f["count"] for f in files)
    start = min(f["start"] for f in files)
    duration = max(0, max(f["end"] for f in files) - start)
    topics = []
    for c in conns:
        if c.id not in cache:
            cache[c.id] = {"name": c.topic, "type": c.msgtype,
                           "serialization_format": c.ext.serialization_format,
                           "offered_qos_profiles": dump_qos_v9(c.ext.offered_qos_profiles),
                           "type_description_hash": c.digest}
        topics.append({"topic_metadata": cache[c.id],
                       "message_count": sum(f["topics"].get(c.topic, 0) for f in files)})
    info = {
        "version": writer.version, "storage_identifier": writer.storage_plugin.name.lower(),
        "relative_file_paths": [f["path"] for f in files],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start}, "message_count": count,
        "topics_with_message_count": topics, "compression_format": "", "compression_mode": "",
        "files": [{"path": f["path"], "starting_time": {"nanoseconds_since_epoch": f["start"]},
                   "duration": {"nanoseconds": max(0, f["end"] - f["start"])},
                   "message_count": f["count"]} for f in files],
        "custom_data": writer.custom_data or None, "ros_distro": ROS_DISTRO,
    }
    return yaml.dump({"rosbag2_bagfile_information": info}, Dumper=dumper,
                     default_flow_style=False, sort_keys=True)


def _merged_metadata(texts):
    """
    One ``metadata.yaml`` text for a split bag from the ``metadata.yaml`` texts of its files
    (each a one-file bag, in order): every file listed, topics merged by name (counts summed,
    in the order they first appear), totals over the files.
    """
    import yaml
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    infos = [yaml.safe_load(t)["rosbag2_bagfile_information"] for t in texts]
    out = dict(infos[0])
    topics = {}
    files = []
    for info in infos:
        for entry in info["topics_with_message_count"]:
            name = entry["topic_metadata"]["name"]
            if name in topics:
                topics[name]["message_count"] += entry["message_count"]
            else:
                topics[name] = {"topic_metadata": entry["topic_metadata"],
                                "message_count": entry["message_count"]}
        files.extend(info["files"])
    used = [f for f in files if f["message_count"]] or files
    start = min(f["starting_time"]["nanoseconds_since_epoch"] for f in used)
    end = max(f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
              for f in used)
    out.update(relative_file_paths=[p for info in infos for p in info["relative_file_paths"]],
               files=files, topics_with_message_count=list(topics.values()),
               message_count=sum(f["message_count"] for f in files),
               starting_time={"nanoseconds_since_epoch": start},
               duration={"nanoseconds": max(0, end - start)}, ros_distro=ROS_DISTRO)
    return yaml.dump({"rosbag2_bagfile_information": out}, Dumper=dumper,
                     default_flow_style=False, sort_keys=True)


def _close_as_distro(writer, path):
    """
    Close a rosbags ``Writer`` so that the bag names :data:`ROS_DISTRO` where rosbags writes
    its own name: in ``metadata.yaml`` (of the bag folder ``path``; None: left as rosbags
    wrote it), the metadata the storage file embeds (mcap's ``rosbag2`` metadata record,
    sqlite3's ``metadata`` table) and sqlite3's ``schema`` table.
    """
    storage = getattr(writer, "storage", None)
    close = getattr(storage, "close", None)
    if close is not None:
        def close_as_distro(version, metadata):
            cursor = getattr(storage, "cursor", None)
            if cursor is not None:                              # sqlite3
                cursor.execute("UPDATE schema SET ros_distro = ?", (ROS_DISTRO,))
            close(version, _as_distro(metadata))
            _sync_file(storage.path)         # on disk before metadata.yaml names its counts
        storage.close = close_as_distro
    writer.close()
    if path is not None:
        with suppress(OSError):
            _metadata_as_distro(path)


#: Name of the disk-space reserve a recording :class:`BagWriter` keeps in its bag folder
#: (released to close the bag when the disk fills up; removed at close).
RESERVE_NAME = ".trajgen_reserve"
#: Smallest reserve [bytes]: room for the summary, the footer and ``metadata.yaml``.
RESERVE_MIN = 256 * 1024


