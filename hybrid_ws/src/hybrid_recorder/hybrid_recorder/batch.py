"""
A block of plant states written as single MCAP messages in one step (:class:`BlockWriter`).

A lockstep sample brings a block of 50 states (the default fine rate), each recorded as its own
``/plant/state`` message.  One at a time (serialize the row, ``Writer.add_message``) that cost
the recorder about 20 us a state, 1.1 ms of CPU a sample; here the rows are serialized and
framed as MCAP message records with numpy, all of them at once, and appended to the writer's
open chunk with its index and statistics updated as ``add_message`` would: the file is the
same, byte for byte (``tests/unit/test_recorder_batch.py`` writes both ways and compares).
This relies on the internals of the pinned ``mcap`` version; where they are not there, the
block is written one message at a time through the public API.
"""

from mcap.records import MessageIndex
import numpy as np

__all__ = ['BlockWriter', 'stamps']

#: MCAP's opcode of a Message record
_MESSAGE = 0x05
#: bytes of a Message record before its data: opcode, length, channel, sequence, two times
_HEAD = 1 + 8 + 2 + 4 + 8 + 8


def stamps(t):
    """``(sec, nanosec)`` arrays of problem times ``t``: :func:`hybrid_common.topics.to_stamp`."""
    t = np.asarray(t, dtype=float)
    sec = np.floor(t)
    nsec = np.round((t - sec) * 1e9)
    over = nsec >= 1e9
    sec, nsec = np.where(over, sec + 1, sec), np.where(over, nsec - 1e9, nsec)
    return sec.astype(np.int64), nsec.astype(np.int64)


class BlockWriter:
    """
    Write blocks of states of one layout to one channel of an open ``mcap.writer.Writer``.

    ``encoder`` is the layout's :class:`~hybrid_common.cdr.JointStateEncoder`; each state is
    serialized as it would serialize it.
    """

    def __init__(self, writer, channel_id, encoder):
        self.writer, self.channel_id, self.encoder = writer, channel_id, encoder
        size, n = encoder.size, encoder.n
        self.template = np.frombuffer(encoder.encode(0, 0, [0.0] * n), dtype=np.uint8)
        self.record = np.dtype({
            'names': ['opcode', 'length', 'channel', 'sequence', 'log_time', 'publish_time',
                      'data'],
            'formats': ['u1', '<u8', '<u2', '<u4', '<u8', '<u8', ('u1', size)],
            'offsets': [0, 1, 9, 11, 15, 23, _HEAD], 'itemsize': _HEAD + size})
        self.cdr = np.dtype({'names': ['sec', 'nanosec', 'values'],
                             'formats': ['<i4', '<u4', ('<f8', n)],
                             'offsets': [4, 8, encoder.values_at], 'itemsize': size})
        self.fast = all(hasattr(writer, a) for a in (
            '_Writer__chunk_builder', '_Writer__statistics', '_Writer__maybe_finalize_chunk',
            '_Writer__chunk_size'))
        self.fast = self.fast and writer._Writer__chunk_builder is not None

    def serialize(self, rows):
        """Return the serialized states of ``rows`` (k x n, time first) as a k x size array."""
        rows = np.asarray(rows, dtype=float).reshape(-1, self.encoder.n)
        k = len(rows)
        out = np.empty(k, dtype=self.cdr)
        raw = out.view(np.uint8).reshape(k, self.encoder.size)
        raw[:] = self.template
        sec, nsec = stamps(rows[:, 0])
        out['sec'], out['nanosec'] = sec, nsec
        out['values'] = rows
        return raw

    def write(self, rows, log_times, first_sequence):
        """
        Append one message per row of ``rows``; return the serialized states.

        Each message's log and publish time is its entry of ``log_times`` (ns); the sequence
        numbers are ``first_sequence``, ``first_sequence + 1``, ...
        """
        data = self.serialize(rows)
        k = len(data)
        log_times = np.asarray(log_times, dtype=np.int64).reshape(-1)
        if not k:
            return data
        if not self.fast:
            for i in range(k):
                t = int(log_times[i])
                self.writer.add_message(channel_id=self.channel_id, log_time=t, publish_time=t,
                                        data=data[i].tobytes(), sequence=first_sequence + i)
            return data
        rec = np.empty(k, dtype=self.record)
        rec['opcode'] = _MESSAGE
        rec['length'] = _HEAD - 9 + self.encoder.size
        rec['channel'] = self.channel_id
        rec['sequence'] = first_sequence + np.arange(k)
        rec['log_time'] = log_times
        rec['publish_time'] = log_times
        rec['data'] = data
        # add_message closes the chunk after the first message that takes it past the chunk
        # size: the same pieces here
        size, limit, i = self.record.itemsize, self.writer._Writer__chunk_size, 0
        while i < k:
            left = limit - self.writer._Writer__chunk_builder.count
            take = min(k - i, left // size + 1) if left >= 0 else 1
            self._append(rec[i:i + take], log_times[i:i + take])
            i += take
        return data

    def _append(self, rec, log_times):
        w = self.writer
        chunk, stats = w._Writer__chunk_builder, w._Writer__statistics
        k = len(rec)
        lo, hi = int(log_times.min()), int(log_times.max())
        # the statistics and the chunk's times, as add_message keeps them one message at a time
        if stats.message_count == 0:
            stats.message_start_time = lo
        else:
            stats.message_start_time = min(lo, stats.message_start_time)
        stats.message_end_time = max(hi, stats.message_end_time)
        stats.channel_message_counts[self.channel_id] += k
        stats.message_count += k
        if chunk.num_messages == 0:
            chunk.message_start_time = lo
        else:
            chunk.message_start_time = min(chunk.message_start_time, lo)
        chunk.message_end_time = max(chunk.message_end_time, hi)
        index = chunk.message_indices.get(self.channel_id)
        if not index:
            index = chunk.message_indices[self.channel_id] = MessageIndex(
                channel_id=self.channel_id, records=[])
        at = chunk.count + np.arange(k, dtype=np.int64) * self.record.itemsize
        index.records.extend(zip(log_times.tolist(), at.tolist()))
        chunk.num_messages += k
        chunk.record_writer.write(rec.tobytes())
        w._Writer__maybe_finalize_chunk()
