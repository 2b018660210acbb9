"""
The direct CDR decoders and the state encoder of hybrid_common.cdr against rclpy (no DDS).

Every decoder is fed what ``rclpy.serialization.serialize_message`` writes for messages
built with the ROS message classes; values must come back exactly (stamps to 1 ns).
Damaged bytes (empty, cut at any byte, garbage) must raise CdrError and nothing else.  What
the encoder writes (the lockstep recorder's single states) must be read back by rclpy's own
deserializer as the message it stands for.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hybrid_common import topics as tp
from hybrid_common.cdr import (CdrError, decode_clock, decode_diagnostics, decode_joint_state,
                               decode_string, JointStateEncoder, PositionReader)
from hybrid_common.ros import pack
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

STATE = (1.25, -3.5e-7, 2.0, 1e300, 0.0, 7.0, -1.0, 0.0, 3.0)


def _diagnostics():
    arr = DiagnosticArray()
    arr.header.stamp.sec, arr.header.stamp.nanosec = 7, 5
    arr.header.frame_id = 'frame é'
    for level, name, kv in ((b'\x00', 'digital_computer', {'overruns': '0', 'p99': '1e-3'}),
                            (b'\x02', 'analog_plant', {}),
                            (b'\x01', '', {'k' * 17: 'v' * 3})):
        st = DiagnosticStatus(level=level, name=name, message=f'{name} says hi',
                              hardware_id='hw-' + name)
        st.values = [KeyValue(key=k, value=v) for k, v in kv.items()]
        arr.status.append(st)
    return arr


def test_joint_state_round_trip():
    data = serialize_message(pack(tp.STATE_FIELDS, STATE, 12.345678901))
    t, names, pos = decode_joint_state(data)
    assert tuple(names) == tp.STATE_FIELDS and pos == STATE
    assert t == pytest.approx(12.345678901, abs=1e-9)
    m = JointState()
    m.name = ['é', 'b' * 13]
    assert decode_joint_state(serialize_message(m))[1:] == (['é', 'b' * 13], ())


@pytest.mark.parametrize('names', [tp.STATE_FIELDS, tp.OUTPUT_FIELDS, ('a',), ('abc', 'de')])
def test_position_reader_equals_the_full_decode(names):
    rng = np.random.default_rng(3)
    for i, name in enumerate(names):
        reader = PositionReader(i)
        for _ in range(5):
            vals = tuple(float(v) for v in rng.normal(size=len(names)) * 1e3)
            data = serialize_message(pack(names, vals, float(rng.uniform(0, 100))))
            assert reader.read(data) == vals[i] == decode_joint_state(data)[2][i]


def test_clock_and_string():
    c = Clock()
    c.clock.sec, c.clock.nanosec = tp.to_stamp(41.999999999)
    assert decode_clock(serialize_message(c)) == pytest.approx(41.999999999, abs=1e-9)
    for text in ('{"a": 1}', '', 'é' * 100):
        assert decode_string(serialize_message(String(data=text))) == text


def test_diagnostics_round_trip():
    arr = _diagnostics()
    got = decode_diagnostics(serialize_message(arr))
    assert [(d['name'], d['level'], d['message'], d['hardware_id'], d['values']) for d in got] == \
        [(s.name, s.level[0], s.message, s.hardware_id, {kv.key: kv.value for kv in s.values})
         for s in arr.status]
    assert decode_diagnostics(serialize_message(DiagnosticArray())) == []


@pytest.mark.parametrize('decode,message', [
    (decode_joint_state, pack(tp.STATE_FIELDS, STATE, 1.0)),
    (decode_diagnostics, _diagnostics()),
    (decode_string, String(data='some status text')),
    (decode_clock, Clock())])
def test_damaged_bytes_raise_cdr_error_only(decode, message):
    data = serialize_message(message)
    # the serializer may pad its buffer to a multiple of 8 bytes: cut within the message
    cuts = [data[:n] for n in range(0, len(data) - 8)]
    garbage = [b'\x07' * 40, b'\0\1\0\0' + b'\xff' * 60]
    for bad in cuts + garbage:
        with pytest.raises(CdrError):
            decode(bad)


@pytest.mark.parametrize('states', [(), ('x',), ('Q', 'alpha'), ('x1', 'v1', 'x2', 'v2'),
                                    ('a' * 7, 'bb', 'ccc')])
@pytest.mark.parametrize('frame_id', ['', 'p', 'problem_time'])
def test_the_state_encoder_writes_what_rclpy_reads(states, frame_id):
    rng = np.random.default_rng(len(states) * 7 + len(frame_id))
    layout = tp.state_fields(states)
    enc = JointStateEncoder(layout, frame_id)
    for k in range(25):
        t = float(rng.uniform(0, 1e4))
        values = [t] + [float(v) for v in rng.normal(0, 1e3, len(layout) - 1)]
        sec, nsec = tp.to_stamp(t)
        data = enc.encode(sec, nsec, values)
        m = deserialize_message(data, JointState)
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (sec, nsec)
        assert m.header.frame_id == frame_id and list(m.name) == list(layout)
        assert list(m.position) == values and not len(m.velocity) and not len(m.effort)
        # the project's own reader sees the same as in what rclpy serializes
        ref = pack(layout, values, t)
        ref.header.frame_id = frame_id
        assert decode_joint_state(data) == decode_joint_state(serialize_message(ref))
        assert PositionReader(layout.index('seq')).read(data) == values[layout.index('seq')]


def test_the_state_encoder_with_no_names():
    data = JointStateEncoder((), 'problem_time').encode(3, 4, [])
    m = deserialize_message(data, JointState)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, list(m.name), list(m.position)) == (
        3, 4, [], [])
