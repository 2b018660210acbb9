"""
Input that must be refused in one line (exit 2) or honoured, never an internal error.

In-process through ``hybrid_tools.cli.main`` (the parser's entry point): each case is quick,
and the one-line, exit-2 promise is the same as for the real command (``test_cli.py`` covers
the subprocess path).
"""

from hybrid_tools.campaign import point_path
from hybrid_tools.cli import main
import pytest


def _one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert 'internal error' not in err[0] and 'Traceback' not in err[0], err
    return err[0]


def test_distinct_sweep_points_have_distinct_files():
    # n{n:08.3f} gave 10 and 10.0004 one file: a false 'another run is writing' or, with
    # --force, one point's recording under the other's row
    assert point_path('d', 10.0) == 'd/n0010.000.mcap'
    assert point_path('d', 13.5) == 'd/n0013.500.mcap'
    assert point_path('d', 10.0004) == 'd/n0010.0004.mcap'
    grid = [8.0 + k * 1e-4 for k in range(50)] + [2.0, 999.9999, 1000.0, 0.1 + 0.2 + 8]
    assert len({point_path('d', n) for n in grid}) == len(set(grid))


@pytest.mark.parametrize('grid,needle', [
    ('8:30:5e-324', 'more than 500 points'),                       # an OverflowError before
    (','.join(str(8 + k * 0.01) for k in range(3000)), '3000 points is more than 500'),
    ('10,10.0,12', 'a point is given twice'),
])
def test_a_sweep_grid_is_bounded(tmp_path, capsys, grid, needle):
    out = tmp_path / 's'
    assert main(['sweep', '--mq', '-1', '-c', 'linear', '-N', grid, '--out', str(out)]) == 2
    assert needle in _one_line(capsys)
    assert not out.exists()                                         # nothing started


@pytest.mark.parametrize('entry,needle', [
    ('"(-8)**(1/3)"', 'is not a real number'),                     # Python's ** is complex here
    ('"' + '-' * 200000 + '1"', 'at most 1000'),                    # a MemoryError before
    ('"' + '+'.join(['1'] * 100000) + '"', 'at most 1000'),         # a RecursionError before
    ('"' + '(' * 400 + '1' + ')' * 400 + '"', 'cannot read expression'),
    ('"sqrt(-1)"', 'cannot be evaluated'),
])
def test_a_plant_entry_that_is_no_real_number_is_one_line(tmp_path, capsys, entry, needle):
    f = tmp_path / 'p.yaml'
    f.write_text(f'name: p\nstates: [x]\ninput: u\nA: [[{entry}]]\nB: [1]\nK: [-1]\n'
                 'natural_frequency: 1\ninitial: [1]\n')
    assert main(['limit', '--plant', str(f), '-c', 'delay']) == 2
    assert needle in _one_line(capsys)


@pytest.mark.parametrize('text', ['', 'foo: 1\n', '/**:\n  ros__parameters:\n    mq: -1\n',
                                  '- 1\n'])
def test_start_node_refuses_a_file_that_is_not_a_run_at_once(tmp_path, capsys, text):
    # it ran the node with its defaults, which waited 60 s for peers and exited 4
    from hybrid_tools.startnode import main as start_node
    f = tmp_path / 'run.yaml'
    f.write_text(text)
    assert start_node(['plant', '--params', str(f), '--domain', '77']) == 2
    assert 'not the parameters file of a run' in _one_line(capsys)


def test_a_name_too_long_is_refused_before_anything_starts(tmp_path, capsys):
    out = tmp_path / ('a' * 250 + '.mcap')          # 255 bytes; 263 with .partial
    assert main(['run', '--mq', '-1', '-N', '20', '-c', 'linear', '--cycles', '1',
                 '--out', str(out)]) == 2
    assert 'is too long' in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('argv', [
    ['sweep', '--mq', '1', '-c', 'linear', '-N', '10,12'],
    ['sweep', '--mq', '-1', '-c', 'bogus', '-N', '10,12'],
    ['atlas', '--values=-2:-0.2:3', '--compensators', 'delay;bogus', '--measured'],
    ['scenario', 'helicopter', '--clock', 'lockstep', '--time-scale', '2'],
    ['run', '--mq', '1', '-N', '10'],
    ['params', '--mq', '1', '-N', '10', '--record', 'r.mcap'],
])
def test_a_refused_campaign_creates_nothing(tmp_path, capsys, argv):
    out = tmp_path / 'out'
    assert main(argv + ['--out', str(out)]) == 2
    _one_line(capsys)
    assert not out.exists()


def test_a_small_link_loss_is_honoured_or_refused_never_rounded_to_none():
    # loss=0.001 was rounded to 0 of 10 000 packets: a run 'with loss' that lost nothing
    from compensators.link import LinkFaults, LOSS_STEP
    f = LinkFaults.parse('loss=0.001')
    assert f.loss == 0.001 and round(f.loss / LOSS_STEP) == 10       # 10 in a million
    with pytest.raises(ValueError, match='steps of 0.0001 percent'):
        LinkFaults.parse('loss=0.00001')


@pytest.mark.parametrize('rng,needle', [('ta=0:0.008', 'at ta = 0 there is no loop'),
                                        ('ta=0.001:-1', 'at ta = -1 there is no loop')])
def test_advise_refuses_a_range_the_plant_refuses_at_an_end(capsys, monkeypatch, rng, needle):
    # it computed for 10-19 s, then said 'no compensator keeps the loop stable', exit 0
    from hybrid_tools.commands import design

    def never(*a, **k):
        raise AssertionError('the atlas points were computed before the range was refused')
    monkeypatch.setattr(design, 'evaluate_points', never)
    assert main(['advise', '--plant', 'sdof-actuator', '--range', rng, '--taus', '0.5,1']) == 2
    assert needle in _one_line(capsys)
