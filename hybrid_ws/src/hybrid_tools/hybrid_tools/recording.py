"""
Reading a run's MCAP recording without ROS (mcap reader; CDR decoded in hybrid_common.cdr).

Every chunk is checked against its CRC and the data section against its CRC.  Damage is
never read as data: a chunk that fails its CRC (or has none, which this project's recorder
never writes) is skipped and counted; if the stream breaks off, the chunks after the break
are recovered through the summary's chunk index where it is intact.  What was found is in
:attr:`Recording.problems`; ``truncated`` says that messages are missing.
"""

from dataclasses import dataclass, field
import io
import json
import os
import stat
import struct

from compensators import ConfigError, RunConfig
from hybrid_common import topics as tp
from hybrid_common.cdr import (CdrError, decode_diagnostics, decode_joint_state, decode_string,
                               JointStateEncoder)
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, ChunkIndex, DataEnd, Footer, Message, Metadata, Schema, \
    Statistics
from mcap.stream_reader import breakup_chunk, CRCValidationError, StreamReader
import numpy as np
from zstandard import ZstdError

from .errors import ToolError

__all__ = ['LayoutDamage', 'McapScan', 'Recording', 'RecordingError', 'read_recording',
           'scan_messages']

MAGIC = b'\x89MCAP0\r\n'
#: no record of ours is near this large; a longer length field is damage
RECORD_LIMIT = 64 << 20


class LayoutDamage(McapError):
    """A length or offset in the file points outside it: the file's layout is damaged."""


#: what the file's CRCs and layout raise when its bytes are damaged: the mcap reader's own
#: errors (its CRC checks and :class:`LayoutDamage` included), short reads, malformed numbers
#: and text, I/O errors, and zstd's.  Nothing else: a ``KeyError`` or ``IndexError`` is a defect
#: of ours and must not be reported as a damaged recording.  lz4 reports damage as a
#: ``RuntimeError`` of its own (:func:`_lz4_damage` tells it from any other).
DAMAGE = (McapError, struct.error, ValueError, EOFError, OSError, UnicodeDecodeError,
          StopIteration, ZstdError)


def _lz4_damage(e):
    return isinstance(e, RuntimeError) and str(e).startswith('LZ4F_')


class _Bounded:
    """A binary stream that refuses a read past its end: a length field the file cannot hold."""

    def __init__(self, fh, size):
        self.fh, self.size = fh, size

    @classmethod
    def of_bytes(cls, data):
        return cls(io.BytesIO(data), len(data))

    def read(self, n=-1):
        pos = self.fh.tell()
        if n is not None and n > self.size - pos:
            raise LayoutDamage(f'a record of {n} bytes at byte {pos} runs past the end')
        return self.fh.read(n)

    def tell(self):
        return self.fh.tell()

    def seek(self, offset, whence=os.SEEK_SET):
        return self.fh.seek(offset, whence)


class RecordingError(ToolError):
    """The file is missing, empty, not MCAP, or not a recording made by this project."""


@dataclass
class RawMessage:
    """One message as stored: topic, receipt time (ns), per-topic sequence, CDR bytes, schema."""

    topic: str
    log_time: int
    sequence: int
    data: bytes
    schema: object


class McapScan:
    """
    All messages of an MCAP file whose CRCs hold, and an account of any damage.

    Attributes
    ----------
    messages : list of RawMessage
        In file order of their chunks, recovered chunks after the others.
    metadata : dict
        Metadata records by name.
    problems : list of str
        Damage found (one line each).
    truncated : bool
        True when messages are known or likely to be missing.
    index_damaged : bool
        The index or summary is damaged but every chunk was read.

    """

    def __init__(self, path):
        self.path = path
        self.messages, self.metadata, self.problems = [], {}, []
        self.schemas, self.channels = {}, {}
        self.truncated = False
        self.index_damaged = False
        self._chunks_read = set()
        self._bad_chunks = 0
        self._check_file()
        with open(path, 'rb') as fh:
            self._stream(_Bounded(fh, os.fstat(fh.fileno()).st_size))

    def _check_file(self):
        path = self.path
        if not os.path.lexists(path):
            raise RecordingError(f'{path}: no such file')
        if not os.path.exists(path):
            raise RecordingError(f'{path}: a symbolic link to nothing (no such file)')
        if os.path.isdir(path):
            raise RecordingError(f'{path}: is a directory, not an MCAP file')
        try:                    # never wait for a FIFO's writer nor read a device without end
            fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        except OSError as e:
            raise RecordingError(f'{path}: cannot open: {e.strerror or e}') from None
        with open(fd, 'rb') as fh:
            st = os.fstat(fh.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise RecordingError(f'{path}: not a regular file (a FIFO, device or socket), '
                                     'not an MCAP file')
            if st.st_size == 0:
                raise RecordingError(f'{path}: empty file')
            if fh.read(8) != MAGIC:
                raise RecordingError(f'{path}: not an MCAP file')

    # ---- the stream pass --------------------------------------------------------------
    def _stream(self, fh):
        reader = StreamReader(fh, skip_magic=False, emit_chunks=True, validate_crcs=True,
                              record_size_limit=RECORD_LIMIT)
        saw_end = False
        try:
            for rec in reader.records:
                if isinstance(rec, DataEnd):
                    saw_end = True
                elif isinstance(rec, Footer):
                    return
                else:
                    self._record(rec)
        except CRCValidationError as e:
            if isinstance(getattr(e, 'record', None), DataEnd):
                # every chunk held its own CRC, so the damage is outside the messages
                if self._bad_chunks == 0:
                    self.index_damaged = True
                    self.problems.append('index damaged (data-section CRC mismatch outside the '
                                         f'chunks): all {len(self.messages)} messages read')
                return
            self.problems.append(f'damaged record ({e})')
        except DAMAGE as e:
            if saw_end:
                # the summary after the data is damaged: every chunk was read
                self.index_damaged = True
                self.problems.append(f'index damaged ({type(e).__name__} in the summary): all '
                                     f'{len(self.messages)} messages read')
                return
            where = f'at byte {fh.tell()}'
            self.problems.append(f'file ends early or is damaged {where} '
                                 f'({type(e).__name__})'.replace('  ', ' '))
        self._recover(fh)

    def _record(self, rec):
        if isinstance(rec, Schema):
            self.schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Channel):
            self.channels.setdefault(rec.id, rec)
        elif isinstance(rec, Metadata):
            self.metadata.setdefault(rec.name, dict(rec.metadata))
        elif isinstance(rec, Chunk):
            self._chunk(rec)
        elif isinstance(rec, Message):
            self._message(rec)

    def _chunk(self, chunk):
        key = (chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size)
        if key in self._chunks_read:
            return
        self._chunks_read.add(key)
        if chunk.uncompressed_crc == 0:
            self._bad_chunks += 1
            self.truncated = True
            self.problems.append('a chunk has no CRC (this recorder always writes one): damaged, '
                                 'its messages were skipped')
            return
        try:
            records = breakup_chunk(chunk, validate_crc=True)
        except CRCValidationError:
            self._bad_chunks += 1
            self.truncated = True
            self.problems.append('a chunk fails its CRC: its messages were skipped')
            return
        except (*DAMAGE, RuntimeError) as e:
            if not isinstance(e, DAMAGE) and not _lz4_damage(e):
                raise
            self._bad_chunks += 1
            self.truncated = True
            self.problems.append(f'a chunk cannot be decompressed ({type(e).__name__}): its '
                                 'messages were skipped')
            return
        for r in records:
            self._record(r)

    def _message(self, rec):
        ch = self.channels.get(rec.channel_id)
        if ch is None:
            self.problems.append('a message on an unknown channel was skipped')
            return
        sch = self.schemas.get(ch.schema_id)
        self.messages.append(RawMessage(ch.topic, rec.log_time, rec.sequence, rec.data, sch))

    # ---- recovery through the summary -----------------------------------------------------
    def _recover(self, fh):
        """Read the chunks the stream pass did not reach, through the summary's chunk index."""
        try:
            fh.seek(-(8 + 29), os.SEEK_END)
            tail = fh.read(8 + 29)
            if tail[-8:] != MAGIC or tail[0] != 0x02:
                raise ValueError('no footer')
            reader = StreamReader(_Bounded.of_bytes(tail[:-8] + MAGIC), skip_magic=True)
            footer = next(iter(reader.records))
            if not isinstance(footer, Footer) or footer.summary_start == 0:
                raise ValueError('no summary')
            if not 0 < footer.summary_start < fh.size - 8:
                raise LayoutDamage(f'the summary starts at byte {footer.summary_start}')
            fh.seek(footer.summary_start)
            summary = fh.read(fh.size - footer.summary_start - 8) + MAGIC
            idx, stats = [], None
            for r in StreamReader(_Bounded.of_bytes(summary), skip_magic=True,
                                  record_size_limit=RECORD_LIMIT).records:
                if isinstance(r, ChunkIndex):
                    idx.append(r)
                elif isinstance(r, Statistics):
                    stats = r
                elif isinstance(r, Footer):
                    break
                else:
                    self._record(r)        # schemas, channels and metadata repeated there
        except DAMAGE:                     # any damage in the tail: no summary to use
            self.truncated = True
            return
        missing = 0
        for ci in idx:
            key = (ci.message_start_time, ci.message_end_time, ci.uncompressed_size)
            if key in self._chunks_read:
                continue
            try:
                if not 0 < ci.chunk_start_offset < fh.size:
                    raise LayoutDamage(f'a chunk indexed at byte {ci.chunk_start_offset}')
                fh.seek(ci.chunk_start_offset)
                raw = fh.read(ci.chunk_length)
                rec = next(iter(StreamReader(_Bounded.of_bytes(raw + _FOOTER_STUB),
                                             skip_magic=True,
                                             emit_chunks=True,
                                             record_size_limit=RECORD_LIMIT).records))
                self._chunk(rec)
            except DAMAGE:                 # that chunk is damaged too
                missing += 1
        expected = stats.message_count if stats is not None else None
        if missing or self._bad_chunks or (expected is not None and len(self.messages) < expected):
            self.truncated = True
            got = len(self.messages)
            self.problems.append(f'recovered {got} messages through the index'
                                 + (f' of {expected}' if expected is not None else ''))
        else:
            self.index_damaged = True
            self.problems.append(f'index damaged: all {len(self.messages)} messages read '
                                 '(recovered through the chunk index)')


#: a minimal footer + magic so that StreamReader stops after one record
_FOOTER_STUB = bytes([0x02]) + (20).to_bytes(8, 'little') + bytes(20) + MAGIC


def scan_messages(path):
    """:class:`McapScan` of ``path`` (raises RecordingError for a file that is not MCAP)."""
    return McapScan(path)


@dataclass
class Recording:
    """
    Decoded content of one run.

    ``state``, ``output``, ``applied`` and ``guard`` (the stability guard's verdicts, empty
    without a guard) are dicts of numpy arrays keyed by field name (see
    ``hybrid_common.topics``), plus ``log_time`` (wall receipt, s).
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
    topics: tuple = ()
    guard: dict = None
    excitation: dict = None
    truncated: bool = False
    index_damaged: bool = False
    problems: list = field(default_factory=list)

    @property
    def messages_used(self):
        return int(sum(self.counts.values()))

    @property
    def damage(self):
        """Problems that mean some of what was written is not here (empty when whole)."""
        return [p for p in self.problems if not p.startswith('index damaged')]


def _columns(path, topic, msgs, layout, bad):
    """
    Decode the JointState messages of one topic into columns (``log_time`` too), in order.

    Messages that are byte for byte this project's layout (apart from the stamp, the padding
    and the values: :meth:`~hybrid_common.cdr.JointStateEncoder.fixed`) are read all at once
    as arrays; any other one is decoded on its own.  Undecodable and non-finite messages are
    skipped and counted in ``bad``; a layout this project does not write is an error.
    """
    n = len(layout)
    values = np.full((len(msgs), n), np.nan)
    fast = _matching_rows(msgs, layout, values)
    keep = np.ones(len(msgs), dtype=bool)
    for i in np.flatnonzero(~fast):
        m = msgs[i]
        try:
            _, names, pos = decode_joint_state(m.data)
        except CdrError:
            keep[i] = False
            bad[(topic, 'undecodable')] = bad.get((topic, 'undecodable'), 0) + 1
            continue
        if tuple(names) != layout or len(pos) != n:
            if len(names) != len(pos) or not set(layout) <= set(names) | set(tp.FIELD_DEFAULTS):
                raise RecordingError(
                    f'{path}: {topic} has a layout this project does not write '
                    f'(fields {list(names)[:12]}, {len(pos)} values; expected {list(layout)})')
            d = dict(tp.FIELD_DEFAULTS, **dict(zip(names, pos)))
            pos = [d[k] for k in layout]
        values[i] = pos
    finite = np.all(np.isfinite(values), axis=1)
    nonfinite = int(np.sum(keep & ~finite))
    if nonfinite:
        bad[(topic, 'non-finite values')] = bad.get((topic, 'non-finite values'), 0) + nonfinite
    keep &= finite
    values = values[keep]
    out = {k: values[:, i] for i, k in enumerate(layout)}
    out['log_time'] = np.array([m.log_time for m, k in zip(msgs, keep) if k],
                               dtype=float) * 1e-9
    return out


def _matching_rows(msgs, layout, values):
    """Fill ``values`` for the messages of the exact layout (all at once); return their mask."""
    enc = JointStateEncoder(layout, tp.FRAME_ID)
    fixed = enc.fixed()
    ok = np.zeros(len(msgs), dtype=bool)
    by_len = {}
    for i, m in enumerate(msgs):
        if len(m.data) >= enc.size:
            by_len.setdefault(len(m.data), []).append(i)
    for size, idx in by_len.items():
        arr = np.frombuffer(b''.join(msgs[i].data for i in idx), dtype=np.uint8)
        arr = arr.reshape(len(idx), size)
        match = np.ones(len(idx), dtype=bool)
        for at, want in fixed:
            match &= np.all(arr[:, at:at + len(want)] == np.frombuffer(want, np.uint8), axis=1)
        rows = np.asarray(idx)[match]
        v = arr[match, enc.values_at:enc.values_at + 8 * enc.n]
        values[rows] = np.ascontiguousarray(v).view('<f8').reshape(len(rows), enc.n)
        ok[rows] = True
    return ok


def read_recording(path, scan=None):
    """
    Read and decode a recording; a damaged or truncated file yields what is sound.

    ``scan`` is the file's :class:`McapScan` when the caller has one already.

    Raises
    ------
    RecordingError
        Missing, empty, not an MCAP file, not made by this project, or nothing recoverable.

    """
    scan = McapScan(path) if scan is None else scan
    if 'hybrid_run' not in scan.metadata:
        if scan.problems and not scan.messages:
            raise RecordingError(f'{path}: damaged MCAP file, nothing could be recovered')
        raise RecordingError(f'{path}: not a recording made by this project '
                             '(no hybrid_run metadata)')
    try:
        doc = json.loads(scan.metadata['hybrid_run']['config'])
        if not isinstance(doc, dict):
            raise TypeError(f'a JSON {type(doc).__name__}, not an object')
        cfg = RunConfig.from_dict(doc)
    except (ValueError, KeyError, TypeError, AttributeError, ConfigError) as e:
        raise RecordingError(f'{path}: run configuration in the metadata is unusable: '
                             f'{" ".join(str(e).split())}') from None
    problems = list(scan.problems)
    layouts = tp.layouts(cfg.loop.model.states)
    rows = {t: [] for t in layouts}
    other = {tp.DIAGNOSTICS: [], tp.STATUS: []}
    counts = {}
    bad = {}
    msgs = sorted(scan.messages, key=lambda m: (m.topic, m.sequence))
    for m in msgs:
        counts[m.topic] = counts.get(m.topic, 0) + 1
        if m.topic in rows:
            rows[m.topic].append(m)
        elif m.topic in other:
            other[m.topic].append(m)
    cols = {t: _columns(path, t, rows[t], layouts[t], bad) for t in rows}
    for (topic, what), n in sorted(bad.items()):
        problems.append(f'{n} {what} message(s) on {topic} skipped')
        counts[topic] -= n
    t_state = cols[tp.STATE]['t']
    if t_state.size > 1 and np.any(np.diff(t_state) <= 0):
        problems.append(f'{tp.STATE}: problem time does not increase at '
                        f'{int(np.sum(np.diff(t_state) <= 0))} place(s)')
    diags, stats = _decode_other(other, problems)
    return Recording(path=path, config=cfg, metadata=scan.metadata['hybrid_run'],
                     state=cols[tp.STATE], output=cols[tp.OUTPUT], applied=cols[tp.APPLIED],
                     guard=cols[tp.GUARD_STATUS], excitation=cols[tp.EXCITATION],
                     diagnostics=diags, status=stats, counts=counts,
                     topics=tuple(sorted({c.topic for c in scan.channels.values()})),
                     truncated=scan.truncated or bool(bad), index_damaged=scan.index_damaged,
                     problems=problems)


def _decode_other(other, problems):
    diags, stats = [], []
    n_bad = 0
    for m in other[tp.DIAGNOSTICS]:
        try:
            diags += decode_diagnostics(m.data)
        except CdrError:
            n_bad += 1
    if n_bad:
        problems.append(f'{n_bad} undecodable diagnostics message(s) skipped')
    n_bad = 0
    for m in other[tp.STATUS]:
        try:
            st = json.loads(decode_string(m.data))
            if not isinstance(st, dict):
                raise ValueError('not an object')
            stats.append(st)
        except (CdrError, ValueError):
            n_bad += 1
    if n_bad:
        problems.append(f'{n_bad} undecodable status message(s) skipped')
    return diags, stats
