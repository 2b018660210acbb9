"""
What the hostile-user review of issue 32's surfaces found, each refused in one line, exit 2.

A plant file ``plant show`` accepted but every other command then refused or crashed on (a
continuous law that overflows within a period, a period out of every command's range, an
empty ``limits:`` or ``period:``); a path that exists but is no file; a loop that grows
beyond any number within one period (an internal error); ``--live`` forms that ``int()``
or the socket layer read otherwise than they look (an IPv4-mapped IPv6 host failed after
the nodes had started); ``--live-wait`` without ``--live``, silently ignored.
"""

import os

from frames import FRAME_YAML
import pytest


def _doc(tmp_path, text, name='p.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _refused(p, *words):
    assert p.returncode == 2, (p.stdout, p.stderr)
    err = p.stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith('hybrid: error: '), err
    assert 'internal error' not in err and 'Warning' not in p.stderr
    for w in words:
        assert w in err, err


def test_a_continuous_law_that_overflows_within_a_period_is_one_line(hybrid_main, tmp_path):
    bad = _doc(tmp_path, FRAME_YAML.replace("A: [[0, 1], [0, '-c/mass']]",
                                            'A: [[0, 1], [0, 1e6]]'))
    _refused(hybrid_main('plant', 'show', bad), 'not finite')
    _refused(hybrid_main('roots', '--plant', bad, '-c', 'delay'), 'not finite')
    # the document's own period is its default: with a period of its own it is a plant
    fine = _doc(tmp_path, FRAME_YAML.replace("A: [[0, 1], [0, '-c/mass']]", 'A: [[0, 1], '
                                             '[0, 1e6]]').replace('1/1024', '1e-6'), 'q.yaml')
    assert hybrid_main('roots', '--plant', fine, '-c', 'delay').returncode == 0


@pytest.mark.parametrize('period', ['1e-300', '1e308', '1e-9', '2000'])
def test_a_document_period_outside_every_command_s_range_is_refused_by_show(
        hybrid_main, tmp_path, period):
    bad = _doc(tmp_path, FRAME_YAML.replace('period: 1/1024', f'period: {period}'))
    _refused(hybrid_main('plant', 'show', bad), 'period must be in 1e-06 .. 1000')


@pytest.mark.parametrize('key,line', [('limits', 'limits:'), ('period', 'period:')])
def test_an_empty_optional_key_is_refused_not_kept(hybrid_main, tmp_path, key, line):
    text = FRAME_YAML.replace('period: 1/1024\n', '') if key == 'period' else FRAME_YAML
    bad = _doc(tmp_path, text + line + '\n')
    _refused(hybrid_main('plant', 'show', bad), f'{key}: is empty')


def test_a_path_that_is_no_file_says_so(hybrid_main, tmp_path):
    os.mkfifo(tmp_path / 'fifo.yaml')
    for path in (str(tmp_path), str(tmp_path / 'fifo.yaml'), '/dev/zero'):
        _refused(hybrid_main('plant', 'show', path), 'is not a regular file')
    _refused(hybrid_main('plant', 'show', str(tmp_path / 'none.yaml')), 'no plant file')


def test_a_loop_that_grows_beyond_any_number_within_a_period_is_one_line(hybrid_main, tmp_path):
    runaway = _doc(tmp_path, 'name: runaway\nparameters: {a: 100}\nstates: [x]\ninput: u\n'
                             "A: [[a]]\nB: [1]\nK: [-200]\nnatural_frequency: '100'\n"
                             'allow_unstable: true\ninitial: [1]\n')
    _refused(hybrid_main('roots', '--plant', runaway, '-T', '100', '-c', 'delay'),
             'beyond any number within one period')
    assert hybrid_main('roots', '--plant', runaway, '-T', '0.001', '-c', 'delay').returncode == 0


@pytest.mark.parametrize('address', ['[::ffff:127.0.0.1]:18712', '1_8706', '1 8706',
                                     '\uff11\uff18\uff17\uff10\uff17', '127.0.0.1:+8765',
                                     '127.0.0.1:08765x'])
def test_a_live_address_is_read_as_it_looks_or_refused(hybrid_main, tmp_path, address):
    out = tmp_path / 'l.mcap'
    _refused(hybrid_main('run', '--mq', '-1', '-N', '10', '--cycles', '2', '--out', str(out),
                         '--live', address), '--live')
    assert os.listdir(tmp_path) == []


def test_live_wait_without_live_is_refused(hybrid_main, tmp_path):
    out = tmp_path / 'l.mcap'
    _refused(hybrid_main('run', '--mq', '-1', '-N', '10', '--cycles', '2', '--out', str(out),
                         '--live-wait', '5'), '--live-wait is for --live')
    assert os.listdir(tmp_path) == []
