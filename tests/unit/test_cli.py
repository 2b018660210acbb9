"""The hybrid command line: JSON shapes and every bad-input class (exit 2, one line)."""

import json
import os

import pytest


@pytest.fixture
def hybrid(hybrid_main):
    return hybrid_main


def test_roots_json_shape(hybrid):
    p = hybrid('roots', '--mq', '-1', '--samples-per-cycle', '10', '--compensator', 'linear',
               '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert len(d['z']) == len(d['s']) == len(d['principal']) == 4
    assert sum(d['principal']) == 2
    assert all(len(v) == 2 for v in d['z'] + d['s'])
    assert d['stable'] is False          # 10 < 13.9 samples/cycle: unstable (model.md)


def test_limit_json_and_null_when_stable(hybrid):
    d = json.loads(hybrid('limit', '--mq', '-1', '-c', 'linear', '--json').stdout)
    assert 13.0 < d['samples_per_cycle'] < 14.5 and 2.5 < d['frequency'] < 2.9
    d = json.loads(hybrid('limit', '--mq', '-1', '-c', 'corrected', '--json').stdout)
    assert d['samples_per_cycle'] is None and d['frequency'] is None


def test_bound_and_text_outputs(hybrid):
    p = hybrid('bound', '--mq', '-1', '-c', 'ideal', '--json')
    assert p.returncode == 0
    assert 15 < json.loads(p.stdout)['samples_per_cycle'] < 25
    p = hybrid('roots', '--mq', '-0.2', '-T', '0.1', '-c', 'munroe:taps=3,degree=1')
    assert p.returncode == 0 and 'principal' in p.stdout and 'extra' in p.stdout


def test_locus_writes_png(hybrid, tmp_path):
    out = tmp_path / 'l.png'
    p = hybrid('locus', '-c', 'linear', '--out', str(out))
    assert p.returncode == 0, p.stderr
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_filter_json(hybrid):
    # linear predictor [2.5, -1.5]: noise gain 8.5, Nyquist gain 4 (hand computed)
    d = json.loads(hybrid('filter', '-c', 'linear', '--json').stdout)
    assert d['noise_gain'] == pytest.approx(8.5) and d['nyquist_gain'] == pytest.approx(4.0)
    assert d['gain'][0] == pytest.approx(1.0) and d['gain'][-1] == pytest.approx(4.0)


def test_compare_json(hybrid):
    d = json.loads(hybrid('compare', '--mqs', '-1.0', '--json').stdout)
    by = {r['name']: r for r in d}
    # case III limit as in test_paper; the exact corrected-inputs model is stable everywhere
    assert 13.0 < by['linear']['limit'] < 14.5
    assert by['corrected']['limit'] is None and not by['corrected']['unstable_everywhere']
    assert by['corrected']['accurate_everywhere']
    # Miura-Iwata and input compensation are the same loop under the sampling convention
    assert by['miura-iwata']['limit'] == pytest.approx(by['input']['limit'], abs=1e-6)


BAD = [
    (['compare', '--compensators', 'bogus'], 'bogus'),
    (['compare', '--mqs', 'x'], 'mqs'),
    (['filter', '-c', 'foh'], 'not an output filter'),
    (['filter', '-c', 'linear', '--points', '1'], 'points'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'bogus'], 'bogus'),
    (['roots', '--mq', '-1', '-T', '0'], 'period'),
    (['roots', '--mq', '-1', '-T', '-0.5'], 'period'),
    (['roots', '--mq', 'nan', '-N', '10'], 'mq'),
    (['roots', '--mq', '-1', '-N', 'inf'], 'samples-per-cycle'),
    (['roots', '--mq', '-1', '-N', '10', '--tau-over-t', '-1'], 'tau'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'munroe:taps=2,degree=2'], 'degree'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'munroe:taps=2'], 'munroe'),
    (['roots', '--mq', '-1', '-N', '10', '--ma', '0'], 'ma'),
    (['roots', '--mq', '-1', '-N', '10', '--ma', '1'], 'ma'),
    (['roots', '--mq', '0.5', '-N', '10'], 'mq'),
    (['roots', '--mq', '-1', '-N', '1'], 'samples per cycle'),
    (['roots', '--mq', '-1'], 'samples-per-cycle'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'coeffs:'], 'coeffs'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'coeffs:1,x'], 'coefficient'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'corrected:mq=abc'], 'corrected'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'ideal', '--tau-over-t', '1'], 'ideal'),
    (['limit', '--mq', '-1', '-c', 'linear', '-N', '10', '-T', '1'], 'not allowed'),
    (['locus', '--out', '/nonexistent/dir/x.png'], 'directory'),
    (['locus', '--out', 'x.jpg'], 'png'),
    (['bound', '--mq', '-1', '--tolerance', '2'], 'tolerance'),
    (['nosuchcommand'], 'invalid choice'),
    # values the nodes would refuse are refused here too (one table of allowed values)
    (['roots', '--mq', '-2000', '-N', '10'], 'mq'),
    (['roots', '--mq', '-1', '-N', '1e9'], 'period'),
    (['roots', '--mq', '-1', '-N', '10', '--alpha0', '1e300'], 'alpha0'),
    (['roots', '--mq', '-1', '-N', '10', '--ma=-1e-12'], 'period'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'corrected:mq=1e308'], 'corrected mq'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'coeffs:1e308,1e308'], 'coefficient'),
    (['roots', '--mq=-1e308', '-N', '10'], 'mq'),
    (['roots', '--mq', '-1', '--period', '1e300'], 'period'),
    (['roots', '--mq', '-1', '--period', '1e-300'], 'period'),
    (['roots', '--mq', '-1', '-N', '10', '-c', 'munroe:taps=3,degree=2,advance=1e308'], 'advance'),
    (['locus', '--out', '/proc/x.png'], 'cannot write'),
    (['paper', '--out', '/proc/hybrid-paper'], 'cannot be created'),
]


@pytest.mark.parametrize('args,needle', BAD)
def test_bad_input(hybrid, args, needle):
    p = hybrid(*args)
    assert p.returncode == 2, (p.stdout, p.stderr)
    err = p.stderr.strip()
    assert 'Traceback' not in p.stderr
    assert len(err.splitlines()) == 1, err
    assert needle.lower() in err.lower()
    assert p.stdout == ''


RUN_BAD = [
    (['run', '-N', '16', '--schedule', 'mq=0:-0.2,40:-0.2,30:-1', '--out', 'x.mcap'],
     'times must increase'),
    (['run', '-N', '16', '--schedule', 'mq=0:-0.2,40:0.3', '--out', 'x.mcap'],
     'mq (M_Q) (schedule, t = 40) must be <= 0'),
    (['run', '--mq', '-1', '-N', '16', '--schedule', 'mq=0:-0.2', '--out', 'x.mcap'],
     'disagrees with the schedule'),
    (['run', '-N', '16', '--out', 'x.mcap'], 'required: --mq'),
    (['run', '--mq', '-1', '-N', '16', '--guard', 'panic', '--out', 'x.mcap'], 'guard policy'),
    (['sweep', '--mq', '-1', '-N', '8:9', '--schedule', 'ma=0:-1,5:-1e9', '--out', 'sw'],
     'ma (M_alpha) (schedule, t = 5)'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.mcap', '--fine-steps', '0'], 'fine steps'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.mcap', '--cycles', '-2'], 'cycles'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.mcap', '--time-scale', '0'], 'time scale'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.mcap', '--overload', '-1'], 'overload'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.txt'], '.mcap'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.mcap', '--clock', 'sundial'], 'invalid choice'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.mcap', '-c', 'nope'], 'nope'),
    (['run', '--mq', '-1', '--out', 'x.mcap'], 'samples-per-cycle'),
    (['sweep', '--mq', '-1', '--samples-per-cycle', '30:8'], 'start'),
    (['sweep', '--mq', '-1', '--samples-per-cycle', '1:5:1'], '>= 2'),
    (['sweep', '--mq', '-1', '--samples-per-cycle', 'a:b'], 'samples-per-cycle'),
    (['replay', 'x.mcap', '--rate', '0'], 'rate'),
    (['analyze', 'no_such_file.mcap'], 'no such file'),
    (['run', '--mq', '-2000', '-N', '10', '--out', 'x.mcap'], 'mq'),
    (['run', '--mq', '-1', '-N', '10', '--out', '/proc/x.mcap'], 'cannot write'),
    (['run', '--mq', '-1', '-N', '20', '--cycles', '1e5', '--fine-steps', '1000',
      '--out', 'x.mcap'], 'run too large'),
    (['run', '--mq', '-1', '-N', '10', '--out', 'x.mcap', '--stall-timeout', '0'],
     'stall-timeout'),
    (['analyze', 'x.mcap', '--plot', '/proc/a.png'], 'cannot write'),
    (['sweep', '--mq', '-1', '--samples-per-cycle', '8:9', '--out', '/proc/sw'],
     'cannot be created'),
    (['replay', 'x.mcap', '--domain', '999'], 'domain'),
]


@pytest.mark.parametrize('args,needle', RUN_BAD)
def test_bad_run_sweep_replay_input(hybrid, args, needle):
    p = hybrid(*args)
    assert p.returncode in (1, 2), (p.stdout, p.stderr)
    err = p.stderr.strip()
    assert 'Traceback' not in p.stderr and len(err.splitlines()) == 1, err
    assert 'internal error' not in err and needle.lower() in err.lower()


def test_hosts_netns_without_root_is_one_line_exit_2(monkeypatch, capsys, tmp_path):
    from hybrid_tools.cli import main
    monkeypatch.setattr(os, 'geteuid', lambda: 1000)
    out = tmp_path / 'x.mcap'
    assert main(['run', '--mq', '-1', '-N', '12', '--hosts', 'netns', '--out', str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'needs root' in err
    assert not out.exists()


@pytest.mark.parametrize('link,needle', [('loss=150', 'between 0 and 100'),
                                         ('delay=20', '0 .. 10 s'),
                                         ('outage=3', 'T:D'), ('rate=fast', 'bits/s'),
                                         ('dir=up', 'link dir'), ('bogus=1', 'unknown link'),
                                         ('loss=1,loss=2', 'twice')])
def test_bad_link_faults(hybrid, link, needle):
    p = hybrid('run', '--mq', '-1', '-N', '12', '--hosts', 'netns', '--link', link, '--out',
               'x.mcap')
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    p = hybrid('run', '--mq', '-1', '-N', '12', '--link', 'loss=5', '--out', 'x.mcap')
    assert p.returncode == 2 and 'hosts netns' in p.stderr


@pytest.mark.parametrize('argv,dest,value', [
    (['locus', '--compensator', 'linear', '--mqs', '-0.2,-1.0', '--out', 'l.png'], 'mqs',
     '-0.2,-1.0'),
    (['compare', '--mqs', '-0.2,-1.0,-2.0'], 'mqs', '-0.2,-1.0,-2.0'),
    (['atlas', '--values', '-2:-0.2:4', '--out', 'a'], 'values', '-2:-0.2:4'),
    (['roots', '--mq', '-1e-1'], 'mq', -0.1),
    (['roots', '--mq', '-.5'], 'mq', -0.5),
])
def test_values_that_start_with_a_minus_are_values(argv, dest, value):
    # argparse alone takes '-0.2,-1.0' for an option ("expected one argument")
    from hybrid_tools.cli import build_parser
    assert getattr(build_parser().parse_args(argv), dest) == value


def test_an_unknown_option_is_still_an_option():
    from hybrid_tools.cli import build_parser
    from hybrid_tools.errors import UsageError
    with pytest.raises(UsageError, match='expected one argument'):
        build_parser().parse_args(['compare', '--mqs', '-x'])
    with pytest.raises(UsageError, match='unrecognized arguments: -q'):
        build_parser().parse_args(['compare', '-q'])


def test_a_negative_list_as_printed_in_the_readme(hybrid):
    p = hybrid('compare', '--mqs', '-0.2,-1.0,-2.0', '--json')
    assert p.returncode == 0, p.stderr
    assert {row['mq'] for row in json.loads(p.stdout)} == {-0.2, -1.0, -2.0}
