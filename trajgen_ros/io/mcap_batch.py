"""
Writing many serialized messages into the open mcap storage of a rosbags ``Writer`` at once,
the bytes exactly those of rosbags' own per-message ``Writer.write`` loop.

rosbags writes a message as one MCAP Message record (opcode 0x05) appended to the pending
chunk, and closes the chunk (Chunk record 0x06, then one Message Index record 0x07 per
channel, in the order the channels first appear in the chunk) once the chunk holds more than
:data:`CHUNK_BYTES` after a message.  Per message that is a few small ``BytesIO`` writes and
``int.to_bytes`` calls, which dominate a long run's time.  Here a batch's record headers are
packed as one numpy structured array, each chunk's bytes joined once, and the message indexes
packed as arrays; the chunk boundaries, offsets, statistics and time bounds are computed as
rosbags computes them, so the file is the same (``test/test_write_stream.py`` compares every
byte with rosbags' loop).  No rclpy.
"""

from collections import defaultdict
from io import BytesIO

import numpy as np
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import (McapWriter, PendingChunk, write_record, write_string,
                                          write_uint16, write_uint32, write_uint64)

#: rosbags closes the pending chunk once it holds more than this [bytes] after a message.
CHUNK_BYTES = 2 ** 20
#: A Message record's fixed part: opcode, record length, channel id, sequence, log time,
#: publish time (MCAP specification, "Message").
_HEAD = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                  ("log_time", "<u8"), ("publish_time", "<u8")])
_HEAD_SIZE = _HEAD.itemsize          # 31 bytes
_NO_TIME = 2 ** 63 - 1
_EMPTY = np.zeros(0, dtype=np.int64)


def supports(writer):
    """True if ``writer`` (an open rosbags ``Writer``) writes mcap without per-message
    compression, the case :func:`write_batch` reproduces."""
    return (isinstance(getattr(writer, "storage", None), McapWriter)
            and writer.compression_mode in (CompressionMode.NONE,))


def _close_chunk(storage):
    """rosbags' ``McapWriter.close_chunk`` for chunks whose message index is held as arrays
    (``chunk.msgs``: channel id -> list of (stamps, offsets) array pairs)."""
    chunk = storage.chunk
    rec = BytesIO()
    write_uint64(rec, chunk.message_start_time)
    write_uint64(rec, chunk.message_end_time)
    write_uint64(rec, chunk.bio.tell())
    write_uint32(rec, 0)
    compressed = storage.compressor(chunk.bio.getvalue())
    write_string(rec, storage.compression)
    write_uint64(rec, len(compressed))
    rec.write(compressed)

    bio = storage.bio
    chunk_start = bio.tell()
    write_record(bio, 0x06, rec)
    chunk_end = bio.tell()

    offsets = []
    for cid, pieces in chunk.msgs.items():
        offsets.append((cid, bio.tell()))
        n = sum(len(ts) for ts, _ in pieces)
        index = np.empty((n, 2), dtype="<u8")
        index[:, 0] = np.concatenate([_EMPTY] + [ts for ts, _ in pieces])
        index[:, 1] = np.concatenate([_EMPTY] + [off for _, off in pieces])
        rec = BytesIO()
        write_uint16(rec, cid)
        write_uint32(rec, n * 16)
        rec.write(index.tobytes())
        write_record(bio, 0x07, rec)

    rec = BytesIO()
    write_uint64(rec, chunk.message_start_time)
    write_uint64(rec, chunk.message_end_time)
    write_uint64(rec, chunk_start)
    write_uint64(rec, chunk_end - chunk_start)
    write_uint32(rec, len(offsets) * 10)
    for cid, offset in offsets:
        write_uint16(rec, cid)
        write_uint64(rec, offset)
    write_uint64(rec, bio.tell() - chunk_end)
    write_string(rec, storage.compression)
    write_uint64(rec, len(compressed))
    write_uint64(rec, chunk.bio.tell())
    storage.chunks.append(rec)
    storage.chunk = PendingChunk(_NO_TIME, 0, BytesIO(), defaultdict(list))


def _index_as_arrays(storage):
    """Switch ``storage`` to array-held message indexes (the pending chunk's converted)."""
    msgs = storage.chunk.msgs
    for cid, pairs in list(msgs.items()):
        msgs[cid] = [(np.array([ts for ts, _ in pairs], dtype=np.int64),
                      np.array([off for _, off in pairs], dtype=np.int64))] if pairs else []
    storage.close_chunk = lambda: _close_chunk(storage)
    storage._index_as_arrays = True


def write_batch(writer, channel_ids, stamps, data, *, max_ns=None, max_bytes=None):
    """
    Write messages, in the order given, into the open mcap storage of ``writer``.

    Every later message of this writer must come through this function (its pending chunk
    keeps its index as arrays); the storage's ``close_chunk`` is replaced to match.

    Parameters
    ----------
    writer : rosbags.rosbag2.Writer
        Open, mcap, no compression (:func:`supports`); the connections added.
    channel_ids : int array (M,)
        ``Connection.id`` of each message.
    stamps : int64 array (M,)
        Log (= publish) time of each message [ns], >= 0.
    data : list of bytes (M,)
        The serialized messages.
    max_ns, max_bytes : int, optional
        File bounds of a split bag (``io.writer.BagWriter``): stop before the first message
        that finds the file holding messages and its first stamp ``max_ns`` or more before
        the message's, or the file (written and pending bytes) ``max_bytes`` or larger.

    Returns
    -------
    int
        Messages written: ``M``, or fewer when a bound stops the batch (the caller starts
        the next file and writes the rest).
    """
    storage = writer.storage
    if not getattr(storage, "_index_as_arrays", False):
        _index_as_arrays(storage)
    m = len(data)
    if m == 0:
        return 0
    channel_ids = np.asarray(channel_ids, dtype=np.int64)
    stamps = np.asarray(stamps, dtype=np.int64)
    lengths = np.fromiter(map(len, data), dtype=np.int64, count=m)
    head = np.empty(m, dtype=_HEAD)
    head["op"] = 0x05
    head["length"] = lengths + (_HEAD_SIZE - 9)        # the record after opcode and length
    head["channel"] = channel_ids
    head["sequence"] = 0
    head["log_time"] = stamps
    head["publish_time"] = stamps
    sizes = lengths + _HEAD_SIZE
    ends = np.cumsum(sizes)                         # end of each record from the batch start
    bounded = max_ns is not None or max_bytes is not None

    a = 0
    while a < m:
        chunk = storage.chunk
        pos = chunk.bio.tell()
        before = int(ends[a - 1]) if a else 0
        # first message after which the chunk holds more than CHUNK_BYTES: it closes there
        k = max(a, int(np.searchsorted(ends, CHUNK_BYTES - pos + before, side="right")))
        b = min(k + 1, m)
        stop = False
        if bounded:
            # the state the per-message writer checks before each message m of a .. b-1
            held = sum(writer.counts.values()) + np.arange(b - a) > 0
            due = np.zeros(b - a, dtype=bool)
            if max_ns is not None:
                first_ts = np.minimum.accumulate(np.concatenate(
                    ([writer.min_timestamp], stamps[a:b - 1])))
                due |= stamps[a:b] - first_ts >= max_ns
            if max_bytes is not None:
                size = storage.bio.tell() + pos + np.concatenate(
                    ([0], ends[a:b - 1] - before))
                due |= size >= max_bytes
            hit = np.flatnonzero(held & due)
            if hit.size:
                b, stop = a + int(hit[0]), True
        if b > a:
            _append(writer, storage, chunk, head, data, channel_ids, stamps, sizes, ends,
                    a, b, pos, before)
            if not stop and b == k + 1:             # the last message crossed the limit
                storage.close_chunk()
        if stop:
            return b
        a = b
    return m


def _append(writer, storage, chunk, head, data, channel_ids, stamps, sizes, ends, a, b, pos,
            before):
    """Messages ``a .. b-1`` of a batch into the pending chunk (and the statistics)."""
    parts = [None] * (2 * (b - a))
    heads = head[a:b].tobytes()                     # bytes slices: cheaper than memoryviews
    parts[0::2] = [heads[i:i + _HEAD_SIZE] for i in range(0, len(heads), _HEAD_SIZE)]
    parts[1::2] = data[a:b]
    chunk.bio.write(b"".join(parts))
    ids, ts = channel_ids[a:b], stamps[a:b]
    offsets = pos + (ends[a:b] - sizes[a:b] - before)
    cids, first, counts = np.unique(ids, return_index=True, return_counts=True)
    for j in np.argsort(first).tolist():
        cid = int(cids[j])
        sel = ids == cid
        chunk.msgs[cid].append((ts[sel], offsets[sel]))
        storage.channel_stats[cid] += int(counts[j])
        writer.counts[cid] += int(counts[j])
    lo, hi = int(ts.min()), int(ts.max())
    chunk.message_start_time = min(lo, chunk.message_start_time)
    chunk.message_end_time = max(hi, chunk.message_end_time)
    storage.message_start_time = min(lo, storage.message_start_time)
    storage.message_end_time = max(hi, storage.message_end_time)
    writer.min_timestamp = min(lo, writer.min_timestamp)
    writer.max_timestamp = max(hi, writer.max_timestamp)
