"""
Results (tables, JSON, figures, exports) are written the way recordings are.

Never over a file without ``--force``, whole or not at all, never through a planted name or
over a device.
``hybrid_common.files.write_result`` is the one path; the commands check their files before
they compute (in-process through ``hybrid_tools.cli.main``: quick, exit 2 and one line).
"""

import os

from hybrid_common.files import write_result
from hybrid_tools.cli import main
import pytest


def _one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'internal error' not in err[0], err
    return err[0]


@pytest.mark.parametrize('argv,name', [
    (['sweep', '--mq', '-1', '-c', 'linear', '-N', '12,14'], 'sweep.json'),
    (['sweep', '--mq', '-1', '-c', 'linear', '-N', '12,14'], 'sweep.png'),
    (['atlas', '--values=-2:-0.2:3', '--compensators', 'delay'], 'atlas.json'),
    (['atlas', '--values=-2:-0.2:3', '--compensators', 'delay'], 'atlas_map.png'),
    (['paper', '--no-figures'], 'paper.md'),
])
def test_a_result_is_not_replaced_without_force(tmp_path, capsys, argv, name):
    out = tmp_path / 'out'
    out.mkdir()
    (out / name).write_text('precious')
    assert main(argv + ['--out', str(out)]) == 2
    assert 'already exists' in _one_line(capsys)
    assert (out / name).read_text() == 'precious'
    assert sorted(p.name for p in out.iterdir()) == [name]          # nothing ran


def test_atlas_with_force_replaces_its_files_whole(tmp_path, capsys):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'atlas.json').write_text('old')
    assert main(['atlas', '--values=-2:-0.2:3', '--compensators', 'delay', '--jobs', '1',
                 '--force', '--out', str(out)]) == 0
    assert (out / 'atlas.json').read_text().startswith('{')
    assert not [p for p in out.iterdir() if p.name.endswith('.part')]


def test_export_never_writes_through_a_planted_name(tmp_path, capsys):
    victim = tmp_path / 'victim.txt'
    victim.write_text('unrelated')
    out = tmp_path / 'loop.py'
    os.symlink(victim, str(out) + '.part')              # the old export wrote OUT.part
    (tmp_path / 'other.part').write_text('someone else')
    assert main(['export', '--mq', '-1', '-N', '20', '-c', 'linear', '--out', str(out)]) == 0
    assert victim.read_text() == 'unrelated' and out.read_text().startswith('"""')
    assert (tmp_path / 'other.part').read_text() == 'someone else'
    # a symlink at OUT itself is replaced with --force, its target kept
    os.unlink(out)
    os.symlink(victim, out)
    assert main(['export', '--mq', '-1', '-N', '20', '-c', 'linear', '--out', str(out),
                 '--force']) == 0
    assert not os.path.islink(out) and victim.read_text() == 'unrelated'


@pytest.mark.parametrize('target', ['/dev/null', 'fifo'])
def test_force_never_replaces_what_is_not_a_file(tmp_path, capsys, target):
    if target == 'fifo':
        target = str(tmp_path / 'fifo')
        os.mkfifo(target)
    assert main(['export', '--mq', '-1', '-N', '20', '-c', 'linear', '--out', target,
                 '--force']) == 2
    assert 'is not a regular file' in _one_line(capsys)
    assert os.path.exists(target) and not os.path.isfile(target)


def test_a_failed_writer_leaves_nothing(tmp_path):
    def boom(fh):
        fh.write(b'half')
        raise RuntimeError('the figure failed')
    with pytest.raises(RuntimeError):
        write_result(str(tmp_path / 'f.png'), boom)
    assert list(tmp_path.iterdir()) == []
