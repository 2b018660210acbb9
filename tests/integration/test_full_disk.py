"""A result on a file system that fills up: the old file survives and nothing partial is left."""

from hybrid_common.files import OutputError, write_text
import pytest
from tinyfs import tiny_filesystem


def test_a_full_disk_keeps_the_old_result(spawn, tmp_path):
    # a 64 KiB file system of our own: the new result does not fit, the old one must survive
    with tiny_filesystem(tmp_path / 'tiny', '64k') as mnt:
        out = mnt / 'atlas.json'
        write_text(str(out), '{"valid": "old"}\n')
        with pytest.raises(OutputError, match='No space left on device.*the old file is kept'):
            write_text(str(out), 'x' * 200_000, force=True)
        assert out.read_text() == '{"valid": "old"}\n'
        assert sorted(p.name for p in mnt.iterdir()) == ['atlas.json']    # no partial left
