"""
Direct CDR decoding of the loop's messages, and encoding of the plant's states (no ROS import).

The loop topics are many and simple, so the recorder (for de-duplication) and the analysis
decode them here instead of through a generic decoder, and the recorder writes the rows of the
lockstep state blocks as single states with :class:`JointStateEncoder`;
``tests/unit/test_cdr.py`` checks every decoder and the encoder against rclpy's own serializer.
"""

import math
import struct

__all__ = ['CdrError', 'decode_clock', 'decode_diagnostics', 'decode_joint_state', 'decode_string',
           'JointStateEncoder', 'PositionReader']


class CdrError(ValueError):
    """The bytes are not a message of the expected layout."""


def _align(off, n):
    return off + (-off % n)


def _endian(data):
    if len(data) < 8 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError('not a CDR message')
    return '<' if data[1] == 1 else '>'


_U32 = {'<': struct.Struct('<I'), '>': struct.Struct('>I')}


class _Cursor:
    """Sequential reads of CDR fields (alignment relative to the end of the 4-byte header)."""

    def __init__(self, data):
        self.e = _endian(data)
        self.b = memoryview(data)[4:]
        self.off = 0
        self._u32 = _U32[self.e].unpack_from

    def _take(self, fmt, size):
        self.off = _align(self.off, size)
        try:
            v = struct.unpack_from(self.e + fmt, self.b, self.off)[0]
        except struct.error:
            raise CdrError('truncated message') from None
        self.off += size
        return v

    def u8(self):
        return self._take('B', 1)

    def u32(self):
        off = self.off + (-self.off % 4)
        try:
            (v,) = self._u32(self.b, off)
        except struct.error:
            raise CdrError('truncated message') from None
        self.off = off + 4
        return v

    def i32(self):
        return self._take('i', 4)

    def count(self):
        n = self.u32()
        if n > len(self.b) - self.off:
            raise CdrError('sequence runs past the end')
        return n

    def string(self):
        n = self.u32()
        off = self.off
        if n < 1 or off + n > len(self.b):
            raise CdrError('string runs past the end')
        try:
            text = bytes(self.b[off:off + n - 1]).decode()
        except UnicodeDecodeError:
            raise CdrError('a string is not UTF-8') from None
        self.off = off + n
        return text


def decode_joint_state(data):
    """
    (stamp_seconds, names, positions) of a serialized ``sensor_msgs/msg/JointState``.

    Raises
    ------
    CdrError
        Bytes too short, lengths that run past the end, or names that are not text.

    """
    t, names, pos, _ = _decode(data)
    return t, names, pos


class PositionReader:
    """
    One entry of ``position`` from messages of one fixed layout, without a full decode.

    The first message is decoded in full to learn where ``position`` starts; later messages
    of the same length and byte order (a fixed set of names) are read there directly, any
    other one is decoded in full again.
    """

    def __init__(self, index):
        self.index = index
        self._key = None
        self._offset = None

    def read(self, data):
        key = (len(data), bytes(data[:2]))
        if key != self._key:
            _, _, pos, off = _decode(data)
            if self.index >= len(pos):
                raise CdrError(f'no position entry {self.index}')
            self._key, self._offset = key, off + 4 + 8 * self.index
        e = '<' if data[1] == 1 else '>'
        return struct.unpack_from(e + 'd', data, self._offset)[0]


class JointStateEncoder:
    """
    Serialize ``sensor_msgs/msg/JointState`` messages of one fixed layout (little-endian CDR).

    The bytes are those rclpy gives for a message with the stamp, ``frame_id``, ``name`` and
    ``position`` given and ``velocity`` and ``effort`` empty: everything after the stamp up
    to the positions is the same for every message of the layout and is built once.
    """

    def __init__(self, names, frame_id):
        self.n = len(names)
        body = bytearray()
        pads = []                              # (offset in the message, length) of padding

        def pad(k):
            if k:
                pads.append((4 + len(body), k))
                body.extend(b'\0' * k)

        def string(text):
            raw = text.encode() + b'\0'
            pad(-len(body) % 4)
            body.extend(struct.pack('<I', len(raw)) + raw)

        body.extend(bytes(8))                  # the stamp, filled per message
        string(frame_id)
        pad(-len(body) % 4)
        body.extend(struct.pack('<I', len(names)))
        for name in names:
            string(name)
        pad(-len(body) % 4)
        body.extend(struct.pack('<I', self.n))
        if self.n:
            pad(-len(body) % 8)
        self._middle = bytes(body[8:])
        #: where the positions start in a message (bytes from its first byte)
        self.values_at = 4 + len(body)
        # velocity and effort: empty sequences (a count each, 4-aligned after 8-byte values)
        k = -(len(body) + 8 * self.n) % 4
        if k:
            pads.append((self.values_at + 8 * self.n, k))
        self._tail = bytes(k) + bytes(8)
        self._pads = tuple(pads)
        self._stamp = struct.Struct('<iI')
        self._values = struct.Struct(f'<{self.n}d')

    @property
    def size(self):
        """Length in bytes of every message of this layout."""
        return self.values_at + 8 * self.n + len(self._tail)

    def fixed(self):
        """
        Return the bytes every message of the layout shares, as ``[(offset, bytes), ...]``.

        That is all of a message but its stamp, its positions and its padding (which the
        middleware may leave as it finds it): a message of :attr:`size` bytes that has these
        is one of this layout, its positions the :attr:`n` doubles at :attr:`values_at`.
        """
        msg = self.encode(0, 0, [0.0] * self.n)
        skip = [(4, 8), (self.values_at, 8 * self.n)] + list(self._pads)
        out, at = [], 0
        for start, length in sorted(skip):
            if start > at:
                out.append((at, msg[at:start]))
            at = max(at, start + length)
        if at < len(msg):
            out.append((at, msg[at:]))
        return out

    def encode(self, sec, nanosec, values):
        """Return the serialized message with stamp ``(sec, nanosec)`` and these positions."""
        return b''.join((b'\0\1\0\0', self._stamp.pack(sec, nanosec), self._middle,
                         self._values.pack(*values), self._tail))


def _f64_seq(e, b, off, what):
    """Read a float64 sequence at ``off``: (start of its values, values, offset after it)."""
    off = _align(off, 4)
    (n,) = struct.unpack_from(e + 'I', b, off)
    off += 4
    if n:
        off = _align(off, 8)
    if off + 8 * n > len(b):
        raise CdrError(f'{what} runs past the end')
    return off, struct.unpack_from(f'{e}{n}d', b, off), off + 8 * n


def _decode(data):
    # the hot path of the analysis: plain offsets rather than the cursor's method calls
    e = _endian(data)
    b = memoryview(data)[4:]
    u32 = _U32[e].unpack_from
    try:
        sec, nsec = struct.unpack_from(e + 'iI', b, 0)
        (n,) = u32(b, 8)
        off = _align(12 + n, 4)
        (cnt,) = u32(b, off)
        off += 4
        if cnt > len(b):
            raise CdrError('name count runs past the end')
        names = []
        for _ in range(cnt):
            off = _align(off, 4)
            (n,) = u32(b, off)
            off += 4
            if n < 1 or off + n > len(b):
                raise CdrError('name runs past the end')
            names.append(bytes(b[off:off + n - 1]).decode())
            off += n
        start, pos, off = _f64_seq(e, b, off, 'positions')
        _, _, off = _f64_seq(e, b, off, 'velocity')      # present, empty in this loop
        _f64_seq(e, b, off, 'effort')
    except struct.error as ex:
        raise CdrError(f'truncated message ({ex})') from None
    except UnicodeDecodeError:
        raise CdrError('a name is not UTF-8') from None
    return sec + nsec * 1e-9, names, pos, start


def decode_clock(data):
    """Seconds of a serialized ``rosgraph_msgs/msg/Clock``."""
    e = _endian(data)
    try:
        sec, nsec = struct.unpack_from(e + 'iI', data, 4)
    except struct.error:
        raise CdrError('truncated clock message') from None
    t = sec + nsec * 1e-9
    if not math.isfinite(t) or nsec >= 1_000_000_000:
        raise CdrError('clock stamp out of range')
    return t


def decode_string(data):
    """Text of a serialized ``std_msgs/msg/String``."""
    e = _endian(data)
    try:
        (n,) = struct.unpack_from(e + 'I', data, 4)
    except struct.error:
        raise CdrError('truncated string message') from None
    if n < 1 or 8 + n > len(data):
        raise CdrError('string runs past the end')
    try:
        return bytes(data[8:8 + n - 1]).decode()
    except UnicodeDecodeError:
        raise CdrError('string is not UTF-8') from None


def decode_diagnostics(data):
    """
    Decode a serialized ``diagnostic_msgs/msg/DiagnosticArray``.

    Returns
    -------
    list of dict
        One per status: ``name``, ``level`` (int), ``message``, ``hardware_id`` and
        ``values`` (dict key -> value).

    Raises
    ------
    CdrError
        Bytes too short, lengths that run past the end, or text that is not UTF-8.

    """
    c = _Cursor(data)
    c.i32()
    c.u32()                                   # header stamp
    c.string()                                # header frame_id
    out = []
    for _ in range(c.count()):
        level = c.u8()
        name, message, hardware_id = c.string(), c.string(), c.string()
        values = {}
        for _ in range(c.count()):
            key = c.string()
            values[key] = c.string()
        out.append({'name': name, 'level': level, 'message': message,
                    'hardware_id': hardware_id, 'values': values})
    return out
