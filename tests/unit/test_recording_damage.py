"""
What counts as damage to a recording: what the file's CRCs and layout say, nothing else.

A file written here with mcap's own writer (zstd chunks, as the recorder writes them) is
damaged at chosen bytes; the reader must report each as damage, and a defect of our own
decoder (a ``KeyError``) must surface as itself, not as a damaged recording.
"""

import struct

from hybrid_tools import recording
from hybrid_tools.recording import McapScan
from mcap.writer import CompressionType, Writer
import pytest


def _file(path, messages=50):
    with open(path, 'wb') as fh:
        w = Writer(fh, compression=CompressionType.ZSTD, chunk_size=256)
        w.start()
        schema = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        ch = w.register_channel('/run/status', 'cdr', schema)
        for k in range(messages):
            w.add_message(ch, log_time=k, data=b'\x00\x01\x00\x00' + bytes(8), publish_time=k,
                          sequence=k)
        w.finish()
    return path.read_bytes()


def _first_chunk(data):
    """Offset of the first chunk record and of its records' length field."""
    at = data.index(b'\x06', 8)               # opcode of Chunk, after the magic and header
    while True:
        (length,) = struct.unpack_from('<Q', data, at + 1)
        if data[at] == 0x06:
            (clen,) = struct.unpack_from('<I', data, at + 9 + 28)
            return at, at + 9 + 28 + 4 + clen
        at += 9 + length


def test_an_intact_file_reads_whole(tmp_path):
    _file(tmp_path / 'ok.mcap')
    scan = McapScan(str(tmp_path / 'ok.mcap'))
    assert len(scan.messages) == 50 and not scan.problems and not scan.truncated


@pytest.mark.parametrize('length', [2 ** 63 - 1, 2 ** 40])
def test_a_length_past_the_end_is_layout_damage(tmp_path, length):
    # an index-sized overflow once escaped as an internal error (found by flipping bits)
    data = bytearray(_file(tmp_path / 'ok.mcap'))
    _, field = _first_chunk(bytes(data))
    struct.pack_into('<Q', data, field, length)
    (tmp_path / 'bad.mcap').write_bytes(bytes(data))
    scan = McapScan(str(tmp_path / 'bad.mcap'))
    assert scan.problems and len(scan.messages) < 50 + 1
    assert any('LayoutDamage' in p or 'recovered' in p for p in scan.problems), scan.problems


def test_a_flipped_byte_inside_a_chunk_is_its_crc(tmp_path):
    data = bytearray(_file(tmp_path / 'ok.mcap'))
    _, field = _first_chunk(bytes(data))
    data[field + 12] ^= 0xFF                      # inside the compressed records
    (tmp_path / 'bad.mcap').write_bytes(bytes(data))
    scan = McapScan(str(tmp_path / 'bad.mcap'))
    assert scan.truncated and any('chunk' in p for p in scan.problems), scan.problems


def test_a_defect_of_ours_is_not_called_damage(tmp_path, monkeypatch):
    _file(tmp_path / 'ok.mcap')

    def broken(self, rec):
        raise KeyError('a defect in our decoder')
    monkeypatch.setattr(McapScan, '_message', broken)
    with pytest.raises(KeyError, match='defect'):
        McapScan(str(tmp_path / 'ok.mcap'))


def test_the_damage_classes_are_the_files_own():
    for ours in (KeyError, IndexError, RuntimeError, MemoryError, AttributeError, TypeError):
        assert not issubclass(ours, recording.DAMAGE), ours
