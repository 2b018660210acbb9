"""Reading a run's MCAP recording without ROS (mcap reader; CDR decoded here).

``sensor_msgs/JointState`` is decoded by a small direct CDR parser (the loop topics are
many and simple); the other topics go through ``mcap_ros2``'s generic decoder.
"""

import json
import struct
from dataclasses import dataclass, field

import numpy as np

from compensators import ConfigError, RunConfig

from .errors import ToolError

__all__ = ['Recording', 'RecordingError', 'read_recording', 'decode_joint_state']

STATE, APPLIED, OUTPUT = '/plant/state', '/plant/applied', '/computer/output'
DIAG, STATUS, CLOCK = '/diagnostics', '/run/status', '/clock'


class RecordingError(ToolError):
    """The file is missing, empty, not MCAP, or not a recording made by this project."""


def _align(off, n):
    return off + (-off % n)


def decode_joint_state(data):
    """(stamp_seconds, names, positions) from the CDR bytes of a sensor_msgs/JointState."""
    if len(data) < 4 or data[1] not in (0, 1):
        raise ValueError('not CDR')
    le = data[1] == 1
    e = '<' if le else '>'
    b = memoryview(data)[4:]
    sec, nsec = struct.unpack_from(e + 'iI', b, 0)
    off = 8
    (n,) = struct.unpack_from(e + 'I', b, off)
    off += 4 + n
    off = _align(off, 4)
    (cnt,) = struct.unpack_from(e + 'I', b, off)
    off += 4
    names = []
    for _ in range(cnt):
        off = _align(off, 4)
        (n,) = struct.unpack_from(e + 'I', b, off)
        off += 4
        names.append(bytes(b[off:off + n - 1]).decode())
        off += n
    off = _align(off, 4)
    (cnt,) = struct.unpack_from(e + 'I', b, off)
    off += 4
    if cnt:
        off = _align(off, 8)
    pos = struct.unpack_from(f'{e}{cnt}d', b, off)
    return sec + nsec * 1e-9, names, pos


@dataclass
class Recording:
    """Decoded content of one run.

    ``state``, ``output`` and ``applied`` are dicts of numpy arrays keyed by field name
    (see ``hybrid_common.topics``), plus ``log_time`` (wall receipt, s).
    """

    path: str
    config: RunConfig
    metadata: dict
    state: dict
    output: dict
    applied: dict
    diagnostics: list
    status: list
    counts: dict
    truncated: bool = False
    problems: list = field(default_factory=list)

    @property
    def messages_used(self):
        return int(sum(self.counts.values()))


def _columns(rows, names):
    if not rows:
        return {k: np.zeros(0) for k in names + ['log_time']}
    arr = np.array([r[1] for r in rows], dtype=float)
    out = {k: arr[:, i] for i, k in enumerate(names)}
    out['log_time'] = np.array([r[0] for r in rows]) * 1e-9
    return out


def read_recording(path):
    """Read and decode a recording; a truncated file yields what could be recovered.

    Raises
    ------
    RecordingError
        Missing, empty, not an MCAP file, or not made by this project.
    """
    import os
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message, Metadata, Schema

    if not os.path.exists(path):
        raise RecordingError(f'{path}: no such file')
    if os.path.isdir(path):
        raise RecordingError(f'{path}: is a directory, not an MCAP file')
    size = os.path.getsize(path)
    if size == 0:
        raise RecordingError(f'{path}: empty file')
    with open(path, 'rb') as fh:
        magic = fh.read(8)
    if magic != b'\x89MCAP0\r\n':
        raise RecordingError(f'{path}: not an MCAP file')

    channels, schemas, meta = {}, {}, {}
    rows = {STATE: [], OUTPUT: [], APPLIED: []}
    other = {DIAG: [], STATUS: []}
    counts = {}
    truncated, problems = False, []
    fields = {}
    with open(path, 'rb') as fh:
        reader = StreamReader(fh, skip_magic=False, emit_chunks=False, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Metadata):
                    meta[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    topic = ch.topic
                    counts[topic] = counts.get(topic, 0) + 1
                    if topic in rows:
                        try:
                            _, names, pos = decode_joint_state(rec.data)
                        except (ValueError, struct.error):
                            problems.append(f'undecodable message on {topic}')
                            counts[topic] -= 1
                            continue
                        if topic not in fields:
                            fields[topic] = names
                        rows[topic].append((rec.log_time, pos))
                    elif topic in other:
                        other[topic].append((rec, schemas.get(ch.schema_id)))
        except Exception as e:  # noqa: BLE001  (any damage: keep what was read before it)
            truncated = True
            problems.append(f'file ends early or is damaged ({type(e).__name__}): read what '
                            f'could be recovered')
    if 'hybrid_run' not in meta:
        if truncated and not any(counts.values()):
            raise RecordingError(f'{path}: damaged MCAP file, nothing could be recovered')
        raise RecordingError(f'{path}: not a recording made by this project (no hybrid_run metadata)')
    try:
        cfg = RunConfig.from_dict(json.loads(meta['hybrid_run']['config']))
    except (ValueError, KeyError, ConfigError) as e:
        raise RecordingError(f'{path}: run configuration in the metadata is unusable: {e}') from None

    from hybrid_common.topics import APPLIED_FIELDS, OUTPUT_FIELDS, STATE_FIELDS
    default = {STATE: list(STATE_FIELDS), OUTPUT: list(OUTPUT_FIELDS), APPLIED: list(APPLIED_FIELDS)}
    cols = {t: _columns(rows[t], fields.get(t, default[t])) for t in rows}
    diags, stats = [], []
    if other[DIAG] or other[STATUS]:
        from mcap_ros2.decoder import DecoderFactory
        fac = DecoderFactory()
        for rec, sch in other[DIAG]:
            try:
                msg = fac.decoder_for('cdr', sch)(rec.data)
                for st in msg.status:
                    diags.append({'name': st.name, 'level': int.from_bytes(st.level, 'little')
                                  if isinstance(st.level, bytes) else int(st.level),
                                  'message': st.message,
                                  'values': {kv.key: kv.value for kv in st.values}})
            except Exception:  # noqa: BLE001
                problems.append('undecodable diagnostics message')
        for rec, sch in other[STATUS]:
            try:
                stats.append(json.loads(fac.decoder_for('cdr', sch)(rec.data).data))
            except Exception:  # noqa: BLE001
                problems.append('undecodable status message')
    return Recording(path=path, config=cfg, metadata=meta['hybrid_run'], state=cols[STATE],
                     output=cols[OUTPUT], applied=cols[APPLIED], diagnostics=diags, status=stats,
                     counts=counts, truncated=truncated, problems=problems)
