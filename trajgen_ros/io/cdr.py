"""
Vectorized CDR packing of fixed-layout ROS 2 messages with numpy structured arrays.

A ROS 2 message is serialized as CDR (XCDR1, the encoding rmw_fastrtps and rosbag2 use): a
4-byte encapsulation header (``00 01 00 00`` little endian, ``00 00 00 00`` big endian) and then
the fields in declaration order, each primitive aligned to its own size counted from the end
of the header; a string is a uint32 length (including the terminating NUL), the bytes and the
NUL.  A message whose only variable-length parts are strings that are the same for every
sample (the frame ids) therefore has one byte layout for the whole stream: the layout is
computed once and N messages are packed (or unpacked) as one ``(N,)`` structured array.

``test/test_io.py`` proves the packed bytes identical to ``rosbags`` ``serialize_cdr``.
"""

import numpy as np

#: CDR encapsulation headers.
CDR_LE = b"\x00\x01\x00\x00"
CDR_BE = b"\x00\x00\x00\x00"
_HEADER = 4


class CdrLayoutError(ValueError):
    """Raised when bytes do not fit the expected message layout."""


class Layout:
    """
    Byte layout of one CDR message whose strings are fixed.

    Build it field by field in declaration order (:meth:`field`, :meth:`string`,
    :meth:`header`).  With ``sample`` (the bytes of one serialized message), :meth:`string`
    reads each string from the sample instead of taking it as an argument, so a decoder can
    derive the layout of the messages it reads.

    Parameters
    ----------
    sample : bytes, optional
        One serialized message (encapsulation header included).
    little_endian : bool
        Byte order (ignored with ``sample``, which says it in its header).
    """

    def __init__(self, sample=None, *, little_endian=True):
        self.sample = None if sample is None else bytes(sample)
        if self.sample is not None:
            if len(self.sample) < _HEADER or self.sample[:2] not in (CDR_LE[:2], CDR_BE[:2]):
                raise CdrLayoutError("not a plain CDR message (bad encapsulation header)")
            little_endian = self.sample[1] == 1
        self.little_endian = little_endian
        self._bo = "<" if little_endian else ">"
        self._pos = 0                       # offset from the end of the encapsulation header
        self.names, self.formats, self.offsets = [], [], []
        self.strings = []                   # (offset of the length word, encoded bytes)

    def _align(self, n):
        self._pos += (-self._pos) % n

    def field(self, name, fmt, count=None):
        """Append a primitive field (``fmt`` a numpy code like ``"f8"``) or a fixed array."""
        dt = np.dtype(self._bo + fmt)
        self._align(dt.itemsize)
        self.names.append(name)
        self.formats.append(dt if count is None else (dt, (count,)))
        self.offsets.append(_HEADER + self._pos)
        self._pos += dt.itemsize * (1 if count is None else count)

    def string(self, text=None):
        """Append a string (from ``text`` or, with a sample, read from the sample)."""
        self._align(4)
        off = _HEADER + self._pos
        if self.sample is not None:
            if off + 4 > len(self.sample):
                raise CdrLayoutError("message too short for its string field")
            n = int.from_bytes(self.sample[off:off + 4], "little" if self.little_endian else "big")
            raw = self.sample[off + 4:off + 4 + n]
            if n < 1 or len(raw) != n or raw[-1:] != b"\x00":
                raise CdrLayoutError("malformed string field")
            data = raw[:-1]
        else:
            data = text.encode("utf-8")
        self.strings.append((off, data))
        self._pos += 4 + len(data) + 1
        return data.decode("utf-8", errors="replace")

    def header(self, frame_id=None):
        """Append a std_msgs/Header (stamp sec int32, nanosec uint32, frame_id)."""
        self.field("sec", "i4")
        self.field("nanosec", "u4")
        return self.string(frame_id)

    @property
    def itemsize(self):
        """Serialized size of one message [bytes], encapsulation header included."""
        return _HEADER + self._pos

    def dtype(self):
        """The structured dtype that views one serialized message."""
        return np.dtype({"names": self.names, "formats": self.formats,
                         "offsets": self.offsets, "itemsize": self.itemsize})

    def empty(self, n):
        """
        ``(n,)`` records with the header, the string fields and zeros everywhere else.

        Returns
        -------
        rec : ndarray, shape (n,), dtype :meth:`dtype`
            Assign the fields, then :func:`to_bytes_list`.
        """
        row = np.zeros(self.itemsize, dtype=np.uint8)
        row[:_HEADER] = np.frombuffer(CDR_LE if self.little_endian else CDR_BE, np.uint8)
        order = "little" if self.little_endian else "big"
        for off, data in self.strings:
            row[off:off + 4] = np.frombuffer((len(data) + 1).to_bytes(4, order), np.uint8)
            row[off + 4:off + 4 + len(data)] = np.frombuffer(data, np.uint8)
        rows = np.empty((n, self.itemsize), dtype=np.uint8)
        rows[...] = row
        return rows.reshape(-1).view(self.dtype())

    def view(self, blobs):
        """
        View equal-length serialized messages as records.

        Parameters
        ----------
        blobs : sequence of bytes
            Messages of :attr:`itemsize` bytes each, or up to 3 bytes longer: a message that
            crossed a process boundary through Fast DDS arrives padded to a multiple of 4
            bytes, and those trailing bytes are not part of the message.
        """
        size = self.itemsize
        if any(not size <= len(b) <= size + 3 for b in blobs):
            raise CdrLayoutError(f"message size differs from the layout's {size} bytes")
        buf = np.frombuffer(b"".join(bytes(b[:size]) for b in blobs), dtype=np.uint8)
        return buf.view(self.dtype())


#: Records turned into bytes at a time by :func:`to_bytes_list` (bounds its transient copy).
_BYTES_ROWS = 4096


def to_bytes_list(rec):
    """Split packed records into one ``bytes`` object per message (a few thousand records
    at a time: no transient copy of the whole array)."""
    size = rec.dtype.itemsize
    out = []
    for a in range(0, len(rec), _BYTES_ROWS):
        buf = rec[a:a + _BYTES_ROWS].tobytes()
        out += [buf[i:i + size] for i in range(0, len(buf), size)]
    return out
