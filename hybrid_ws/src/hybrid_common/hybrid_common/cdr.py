"""Direct CDR decoding of the loop's messages (no ROS import).

The loop topics are many and simple, so the recorder (for de-duplication) and the analysis
decode them here instead of through a generic decoder; ``tests/test_cdr.py`` checks this
against rclpy's own serializer.
"""

import math
import struct

__all__ = ['CdrError', 'decode_joint_state', 'decode_clock', 'decode_string', 'PositionReader']


class CdrError(ValueError):
    """The bytes are not a message of the expected layout."""


def _align(off, n):
    return off + (-off % n)


def _endian(data):
    if len(data) < 8 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError('not a CDR message')
    return '<' if data[1] == 1 else '>'


def decode_joint_state(data):
    """(stamp_seconds, names, positions) of a serialized ``sensor_msgs/msg/JointState``.

    Raises
    ------
    CdrError
        Bytes too short, lengths that run past the end, or names that are not text.
    """
    t, names, pos, _ = _decode(data)
    return t, names, pos


class PositionReader:
    """One entry of ``position`` from messages of one fixed layout, without a full decode.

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


def _decode(data):
    e = _endian(data)
    b = memoryview(data)[4:]
    try:
        sec, nsec = struct.unpack_from(e + 'iI', b, 0)
        off = 8
        (n,) = struct.unpack_from(e + 'I', b, off)
        off += 4 + n
        off = _align(off, 4)
        (cnt,) = struct.unpack_from(e + 'I', b, off)
        off += 4
        if cnt > len(b):
            raise CdrError('name count runs past the end')
        names = []
        for _ in range(cnt):
            off = _align(off, 4)
            (n,) = struct.unpack_from(e + 'I', b, off)
            off += 4
            if n < 1 or off + n > len(b):
                raise CdrError('name runs past the end')
            names.append(bytes(b[off:off + n - 1]).decode())
            off += n
        off = _align(off, 4)
        (cnt,) = struct.unpack_from(e + 'I', b, off)
        off += 4
        if cnt:
            off = _align(off, 8)
        if off + 8 * cnt > len(b):
            raise CdrError('positions run past the end')
        pos = struct.unpack_from(f'{e}{cnt}d', b, off)
    except struct.error as ex:
        raise CdrError(f'truncated message ({ex})') from None
    except UnicodeDecodeError:
        raise CdrError('a name is not UTF-8') from None
    return sec + nsec * 1e-9, names, pos, off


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
