"""
The recorder's block writer (:mod:`hybrid_recorder.batch`) against the one-message-at-a-time path.

Reference: ``JointStateEncoder.encode`` (itself checked against rclpy's serializer in
``test_cdr.py``) and ``mcap.writer.Writer.add_message``.  The two ways of writing the same
messages must give the same file, byte for byte, with chunk boundaries falling inside blocks.
"""

import io

from hybrid_common import topics as tp
from hybrid_common.cdr import JointStateEncoder
from hybrid_recorder.batch import BlockWriter, stamps
from mcap.writer import CompressionType, Writer
import numpy as np
import pytest

LAYOUT = tp.layouts(('alpha', 'q'))[tp.STATE]


def rows_at(t, rng):
    rows = rng.normal(size=(len(t), len(LAYOUT)))
    rows[:, 0] = t
    return rows


def test_stamps_are_to_stamp():
    t = np.concatenate([np.linspace(0.0, 50.0, 20001), [0.9999999995, 0.99999999949,
                                                        1.0000000005, 2.5e-10, 7.5e-10,
                                                        12345.678901234, 3.0 - 1e-12]])
    sec, nsec = stamps(t)
    want = np.array([tp.to_stamp(float(v)) for v in t])
    assert np.array_equal(sec, want[:, 0]) and np.array_equal(nsec, want[:, 1])
    assert np.all(nsec < 1_000_000_000)


def test_serialized_rows_are_the_encoders():
    rng = np.random.default_rng(7)
    enc = JointStateEncoder(LAYOUT, tp.FRAME_ID)
    rows = rows_at(np.sort(rng.uniform(0.0, 100.0, 300)), rng)
    rows[3, 1:] = [np.inf, -np.inf] + [0.0] * (len(LAYOUT) - 3)
    got = BlockWriter(Writer(io.BytesIO()), 1, enc).serialize(rows)
    for i, row in enumerate(rows):
        assert got[i].tobytes() == enc.encode(*tp.to_stamp(row[0]), row)


def _write(batched, fast=True, chunk_size=4096):
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=True,
               enable_data_crcs=True)
    w.start(profile='ros2', library='test')
    sid = w.register_schema(name='sensor_msgs/msg/JointState', encoding='ros2msg', data=b'x')
    cid = w.register_channel(topic=tp.STATE, message_encoding='cdr', schema_id=sid)
    other = w.register_channel(topic=tp.CLOCK, message_encoding='cdr', schema_id=sid)
    enc = JointStateEncoder(LAYOUT, tp.FRAME_ID)
    block = BlockWriter(w, cid, enc)
    if not fast:
        block.fast = False
    rng = np.random.default_rng(3)
    seq, t0 = 0, 0.0
    for b in range(60):
        k = int(rng.integers(1, 40))
        rows = rows_at(t0 + np.arange(k) * 0.01, rng)
        t0 += k * 0.01
        # log times that go back and forth, as a wall run's do across blocks
        when = 10**15 + b * 10**7 - (np.arange(k)[::-1] * 10**5) + int(rng.integers(-5, 5)) * 10**6
        if batched:
            block.write(rows, when, seq)
        else:
            for i, row in enumerate(rows):
                w.add_message(channel_id=cid, log_time=int(when[i]), publish_time=int(when[i]),
                              data=enc.encode(*tp.to_stamp(row[0]), row), sequence=seq + i)
        seq += k
        w.add_message(channel_id=other, log_time=10**15 + b, publish_time=10**15 + b,
                      data=b'clock', sequence=b)
    w.finish()
    return buf.getvalue()


@pytest.mark.parametrize('chunk_size', [1, 777, 4096, 1 << 20])
def test_a_block_writes_the_file_add_message_writes(chunk_size):
    one_by_one = _write(False, chunk_size=chunk_size)
    assert _write(True, chunk_size=chunk_size) == one_by_one
    assert _write(True, fast=False, chunk_size=chunk_size) == one_by_one


def test_the_file_reads_back_with_every_message():
    from mcap.reader import make_reader
    data = _write(True, chunk_size=777)
    reader = make_reader(io.BytesIO(data))
    msgs = [(ch.topic, m.sequence) for _, ch, m in reader.iter_messages(log_time_order=False)]
    states = [q for topic, q in msgs if topic == tp.STATE]
    assert states == list(range(len(states))) and len(states) > 60
    stats = reader.get_summary().statistics
    assert stats.message_count == len(msgs)
