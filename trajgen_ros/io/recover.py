"""
Bags cut short (a killed recorder, a power loss, a full disk): read what is on disk (the
readers of :mod:`trajgen_ros.io.bag` use it, and its ``reindex`` rebuilds the bag from it as
``ros2 bag reindex`` does).

- mcap: the records are scanned from the start of the file; every complete chunk (its
  schemas, channels and messages) is kept -- mcap chunk recovery -- and the torn tail (a
  chunk or index cut by the crash, a missing summary and footer) is skipped and measured.
- sqlite3: an unfinished transaction (a hot ``-journal`` next to the database) is rolled
  back on a private copy, never in place by a reader; what the commits hold is kept.

:func:`recover` reads; :func:`trajgen_ros.io.bag.reindex` rewrites the bag in place (a
complete storage file with its summary / metadata table, and ``metadata.yaml``).  The mcap
scan reads the file into memory.
"""

import dataclasses
import re
import shutil
import sqlite3
import struct
import tempfile
from binascii import crc32
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import DECOMPRESSORS, get_qos, zstd

from trajgen_ros.core.validation import InputError

#: What a chunk decompressor raises on damaged data (lz4: RuntimeError; zstd: ZstdError).
DECOMPRESS_ERRORS = (RuntimeError, ValueError, MemoryError, zstd.ZstdError)

_MAGIC = b"\x89MCAP0\r\n"
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


@dataclass(frozen=True)
class Recovery:
    """
    What a recovering read skipped.

    Attributes
    ----------
    file : Path
        The storage file.
    storage : {"mcap", "sqlite3"}
    size_bytes : int
        Size of the file on disk.
    skipped_bytes : int
        Bytes not used: the torn tail of an mcap (from the end of the last complete chunk
        and its index), or the journal of a rolled-back sqlite3 transaction.
    skipped_messages : int
        Complete message records seen in the skipped part (an uncompressed torn chunk);
        messages of a compressed torn chunk or of an sqlite3 rollback cannot be counted.
    messages : int
        Messages recovered.
    """

    file: Path
    storage: str
    size_bytes: int
    skipped_bytes: int
    skipped_messages: int
    messages: int

    @property
    def complete(self):
        """True if nothing was skipped."""
        return self.skipped_bytes == 0 and self.skipped_messages == 0

    def describe(self):
        """One line: what was skipped."""
        if self.storage == "mcap" and not self.skipped_bytes:
            what = "nothing skipped (the file lacks only its summary and footer)"
        elif self.storage == "mcap":
            what = (f"skipped {self.skipped_bytes} bytes of a torn tail "
                    f"({self.skipped_messages} complete messages in it)")
        else:
            what = (f"rolled back an unfinished transaction ({self.skipped_bytes} bytes of "
                    "journal)") if self.skipped_bytes else "nothing skipped"
        return f"{self.file}: recovered {self.messages} messages; {what}"


@dataclass
class RecoveredTopic:
    """One topic (connection) found on disk."""

    id: int
    topic: str
    msgtype: str
    msgdef: str = ""
    serialization_format: str = "cdr"
    qos: list = field(default_factory=list)
    digest: str = ""


@dataclass
class RecoveredBag:
    """
    What :func:`recover` found: ``topics`` (id -> RecoveredTopic), ``recovery`` and
    :meth:`messages`.
    """

    file: Path
    storage: str
    topics: dict
    recovery: Recovery
    _chunks: list = field(default_factory=list, repr=False)
    _db: Path = None

    def messages(self):
        """Yield ``(RecoveredTopic, timestamp_ns, bytes)`` in file order."""
        if self.storage == "mcap":
            with open(self.file, "rb") as f:
                for chunk in self._chunks:
                    for cid, ts, data in _chunk_messages(_read_chunk(f, chunk)):
                        if cid in self.topics:
                            yield self.topics[cid], ts, data
        else:
            conn = sqlite3.connect(f"file:{self._db}?mode=ro", uri=True)
            try:
                for tid, ts, data in conn.execute(
                        "SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
                    if tid in self.topics:
                        yield self.topics[tid], ts, bytes(data)
            finally:
                conn.close()

    def close(self):
        """Remove a private copy (sqlite3 rollback)."""
        if self._db is not None and self._db.parent.name.startswith("trajgen_recover_"):
            shutil.rmtree(self._db.parent, ignore_errors=True)


@dataclass
class RecoveredSplitBag:
    """
    The files of a split bag (``<name>_0.<ext>``, ``<name>_1.<ext>``, ...), each recovered on
    its own (``parts``, in order), read as one bag: ``topics`` merged by name and type (ids
    renumbered), ``messages`` file after file, ``recovery`` the sums over the files (``file``
    the folder).
    """

    folder: Path
    parts: list

    def __post_init__(self):
        self.storage = self.parts[0].storage
        self.file = self.folder
        self.topics = {}
        self._ids = []
        by_key = {}
        for part in self.parts:
            ids = {}
            for tid, t in sorted(part.topics.items()):
                key = (t.topic, t.msgtype)
                if key not in by_key:
                    by_key[key] = dataclasses.replace(t, id=len(by_key) + 1)
                    self.topics[by_key[key].id] = by_key[key]
                ids[tid] = by_key[key]
            self._ids.append(ids)
        recs = [p.recovery for p in self.parts]
        self.recovery = Recovery(self.folder, self.storage, sum(r.size_bytes for r in recs),
                                 sum(r.skipped_bytes for r in recs),
                                 sum(r.skipped_messages for r in recs),
                                 sum(r.messages for r in recs))

    def messages(self):
        """Yield ``(RecoveredTopic, timestamp_ns, bytes)``, file after file."""
        for part, ids in zip(self.parts, self._ids):
            for t, ts, data in part.messages():
                yield ids[t.id], ts, data

    def close(self):
        """Close every part."""
        for part in self.parts:
            part.close()


# --- mcap ------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Chunk:
    offset: int           # of the compressed records in the file
    compressed_size: int
    compression: str
    uncompressed_size: int
    crc: int


class _Torn(Exception):
    """The file ends inside a record: a torn tail."""


class _Corrupt(Exception):
    """A complete record with invalid content: damage, not a crash."""


def _read_chunk(f, chunk):
    f.seek(chunk.offset)
    data = f.read(chunk.compressed_size)
    if len(data) != chunk.compressed_size:
        raise _Torn("chunk cut")
    if chunk.compression not in DECOMPRESSORS:
        raise _Torn(f"unsupported chunk compression {chunk.compression!r}")
    try:
        raw = DECOMPRESSORS[chunk.compression](data, chunk.uncompressed_size)
    except DECOMPRESS_ERRORS as err:
        raise _Torn(f"chunk does not decompress ({err})") from None
    if len(raw) != chunk.uncompressed_size or (chunk.crc and crc32(raw) != chunk.crc):
        raise _Torn("chunk size or checksum mismatch")
    return raw


def _records(buf, *, partial=False):
    """``(op, body)`` of the records in ``buf``; a cut record ends it (raises unless
    ``partial``)."""
    pos, n = 0, len(buf)
    while pos < n:
        if pos + 9 > n:
            if partial:
                return
            raise _Torn("record header cut")
        op = buf[pos]
        (size,) = _U64.unpack_from(buf, pos + 1)
        if pos + 9 + size > n:
            if partial:
                return
            raise _Torn("record cut")
        yield op, buf[pos + 9:pos + 9 + size]
        pos += 9 + size


def _string(body, pos):
    (n,) = _U32.unpack_from(body, pos)
    if pos + 4 + n > len(body):
        raise _Torn("string cut")
    return bytes(body[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _chunk_messages(raw):
    for op, body in _records(memoryview(raw)):
        if op == 0x05:
            if len(body) < 22:
                raise _Torn("message record too short")
            (cid,) = _U16.unpack_from(body, 0)
            (ts,) = _U64.unpack_from(body, 6)
            yield cid, ts, bytes(body[22:])


def _schema_channel(op, body, schemas, channels):
    if op == 0x03:
        (sid,) = _U16.unpack_from(body, 0)
        name, p = _string(body, 2)
        encoding, p = _string(body, p)
        data, p = _string(body, p)
        schemas[sid] = (name, encoding, data)
    elif op == 0x04:
        cid, sid = struct.unpack_from("<HH", body, 0)
        topic, p = _string(body, 4)
        encoding, p = _string(body, p)
        (n,) = _U32.unpack_from(body, p)
        meta = bytes(body[p + 4:p + 4 + n])
        if sid not in schemas:
            raise _Torn("channel before its schema")
        name, _, data = schemas[sid]
        try:
            qos = get_qos(meta)
        except ReaderError as err:     # the channel's QoS YAML is damaged
            raise _Torn(f"channel {cid} has unreadable QoS metadata ({err})") from None
        channels.setdefault(cid, RecoveredTopic(cid, topic, name, data, encoding, qos))


def _scan_mcap(file):
    size = file.stat().st_size
    schemas, channels, chunks = {}, {}, []
    messages = 0
    good = 0          # end of the last complete record kept
    skipped_messages = 0
    with open(file, "rb") as f:
        buf = f.read()
    view = memoryview(buf)
    if size < 8 or view[:8] != _MAGIC:
        raise InputError("bag", "not an mcap file (bad magic)", str(file))
    pos = good = 8
    try:
        while pos < size:
            if pos + 9 > size:
                raise _Torn("record header cut")
            op = view[pos]
            (rlen,) = _U64.unpack_from(view, pos + 1)
            end = pos + 9 + rlen
            if end > size:
                if op == 0x06:
                    skipped_messages = _count_partial_chunk(view[pos + 9:size])
                raise _Torn("record cut")
            body = view[pos + 9:end]
            try:
                if op == 0x00:
                    raise _Torn("opcode 0 is reserved")
                if op == 0x06:
                    n, sch, chn, chunk = _parse_chunk(body, pos, schemas, channels)
                    schemas, channels = sch, chn
                    chunks.append(chunk)
                    messages += n
                elif op in (0x03, 0x04):
                    _schema_channel(op, body, schemas, channels)
                elif op == 0x05:
                    raise _Torn("unchunked messages")
                elif op in (0x0F, 0x02):      # data end / footer: the rest is the summary
                    good = size
                    break
            except (_Torn, struct.error, UnicodeDecodeError) as err:
                if any(view[pos:]):
                    raise _Corrupt(f"invalid record at offset {pos} ({err})") from None
                raise _Torn("zero-filled tail") from None   # a power loss: pages not written
            pos = good = end
    except _Torn:
        pass
    except _Corrupt as err:
        raise InputError("bag", f"corrupt mcap: {err}", str(file)) from None
    return schemas, channels, chunks, Recovery(file, "mcap", size, size - good,
                                               skipped_messages, messages)


def _parse_chunk(body, pos, schemas, channels):
    """Messages, schemas and channels of one complete chunk record at ``pos``."""
    _, _, usize, crc = struct.unpack_from("<QQQI", body, 0)
    compression, p = _string(body, 28)
    (csize,) = _U64.unpack_from(body, p)
    if p + 8 + csize > len(body):
        raise _Torn("chunk data exceeds its record")
    chunk = _Chunk(pos + 9 + p + 8, csize, compression, usize, crc)
    if compression not in DECOMPRESSORS:
        raise _Torn(f"unsupported chunk compression {compression!r}")
    data = body[p + 8:p + 8 + csize]
    raw = bytes(data) if compression == "" else _read_chunk_bytes(data, chunk)
    if len(raw) != usize or (crc and crc32(raw) != crc):
        raise _Torn("chunk size or checksum mismatch")
    sch, chn = dict(schemas), dict(channels)
    n = 0
    for iop, ibody in _records(memoryview(raw)):
        if iop in (0x03, 0x04):
            _schema_channel(iop, ibody, sch, chn)
        elif iop == 0x05:
            if len(ibody) < 22:
                raise _Torn("message record too short")
            n += 1
    return n, sch, chn, chunk


def _read_chunk_bytes(data, chunk):
    try:
        return DECOMPRESSORS[chunk.compression](bytes(data), chunk.uncompressed_size)
    except DECOMPRESS_ERRORS as err:
        raise _Torn(f"chunk does not decompress ({err})") from None


def _count_partial_chunk(body):
    """Complete message records in a cut, uncompressed chunk record."""
    try:
        compression, p = _string(body, 28)
    except (_Torn, struct.error, UnicodeDecodeError):
        return 0
    if compression:
        return 0
    return sum(1 for op, _ in _records(body[p + 8:], partial=True) if op == 0x05)


# --- sqlite3 ---------------------------------------------------------------------------

def _recover_sqlite(file):
    size = file.stat().st_size
    journal = file.with_name(file.name + "-journal")
    skipped = 0
    db = file
    if journal.exists() and journal.stat().st_size > 0:
        skipped = journal.stat().st_size
        tmp = Path(tempfile.mkdtemp(prefix="trajgen_recover_"))
        db = tmp / file.name
        shutil.copyfile(file, db)
        shutil.copyfile(journal, tmp / journal.name)
        conn = sqlite3.connect(str(db))            # rolls the hot journal back
        try:
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
        finally:
            conn.close()
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        defs = {row[0]: row[1] for row in conn.execute(
            "SELECT topic_type, encoded_message_definition FROM message_definitions")}
        topics = {}
        for tid, name, msgtype, fmt, qos, digest in conn.execute(
                "SELECT id, name, type, serialization_format, offered_qos_profiles, "
                "type_description_hash FROM topics"):
            topics[tid] = RecoveredTopic(tid, name, msgtype, defs.get(msgtype, ""), fmt,
                                         parse_qos(qos), digest)
        (count,) = conn.execute("SELECT count(*) FROM messages").fetchone()
    finally:
        conn.close()
    bag = RecoveredBag(file, "sqlite3", topics, Recovery(file, "sqlite3", size, skipped, 0,
                                                         count))
    bag._db = db
    return bag


# --- public ----------------------------------------------------------------------------

def storage_file(path, field="bag"):
    """
    The storage file of a bag folder (or the file itself): ``*.mcap`` or ``*.db3``.

    Raises
    ------
    InputError
        ``field``: no such path, no or several storage files.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(field, "no such bag", str(path))
    if path.is_file():
        files = [path]
    else:
        files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3")
                       and p.is_file())
    if len(files) != 1 or files[0].suffix not in (".mcap", ".db3"):
        raise InputError(field, "not a rosbag2 bag (no metadata.yaml and "
                         + ("no" if not files else "more than one")
                         + " .mcap / .db3 file)", str(path))
    return files[0]


_SPLIT_STEM = re.compile(r"^(?P<name>.+)_(?P<index>[0-9]+)$")


def storage_files(path, field="bag"):
    """
    The storage files of a bag folder, in order: its one ``*.mcap`` / ``*.db3`` file (as
    :func:`storage_file`), or the files of a split bag -- ``<name>_0.<ext>``,
    ``<name>_1.<ext>``, ... with no index missing.

    Raises
    ------
    InputError
        As :func:`storage_file`: no such path, no storage file, or several that are not the
        files of one split bag.
    """
    path = Path(path)
    if path.is_dir():
        files = [p for p in path.iterdir() if p.suffix in (".mcap", ".db3") and p.is_file()]
        if len(files) > 1 and len({p.suffix for p in files}) == 1:
            named = [(_SPLIT_STEM.match(p.stem), p) for p in files]
            if all(mt for mt, _ in named) and len({mt["name"] for mt, _ in named}) == 1:
                ordered = sorted((int(mt["index"]), p) for mt, p in named)
                if [i for i, _ in ordered] == list(range(len(ordered))):
                    return [p for _, p in ordered]
    return [storage_file(path, field)]


def _recover_file(file):
    if file.suffix == ".mcap":
        schemas, channels, chunks, rec = _scan_mcap(file)
        return RecoveredBag(file, "mcap", channels, rec, chunks)
    return _recover_sqlite(file)


def recover(path, *, field="bag"):
    """
    Read what is on disk of a bag, however it ended.

    Parameters
    ----------
    path : str or Path
        A bag folder or its storage file.
    field : str
        Field name for errors.

    Returns
    -------
    RecoveredBag or RecoveredSplitBag
        Call ``close()`` when done (it removes a private copy).  A split bag (several files,
        :func:`storage_files`) is a RecoveredSplitBag of one RecoveredBag per file.

    Raises
    ------
    InputError
        Not a bag, or nothing readable (a file that is not mcap / sqlite3).
    """
    files = storage_files(path, field)
    parts = []
    file = files[0]
    try:
        for file in files:
            parts.append(_recover_file(file))
        return parts[0] if len(files) == 1 else RecoveredSplitBag(Path(path), parts)
    except InputError as err:
        for part in parts:
            part.close()
        raise InputError(field, err.message if hasattr(err, "message") else str(err),
                         str(file)) from None
    except (OSError, sqlite3.Error, UnicodeDecodeError, struct.error, MemoryError) as err:
        for part in parts:
            part.close()
        raise InputError(field, "not a readable rosbag2 bag (" + type(err).__name__ + ": "
                         + " ".join(str(err).split()) + ")", str(file)) from None
