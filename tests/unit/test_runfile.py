"""Run files (``hybrid run --config RUN.yaml``): the same run as typed options, and bad files."""

from hybrid_tools.args import run_config_from_args
from hybrid_tools.cli import build_parser, main
from hybrid_tools.runfile import expand_config, file_options
import pytest

HELI = """\
samples_per_cycle: 16
compensator: quadratic
schedule:
  mq: [[0, -0.2], [40, -0.2], [80, -1.0]]
guard: fallback:auto
cycles: 20
fine-steps: 5
"""


def _run(argv):
    p = build_parser()
    return run_config_from_args(p.parse_args(expand_config(argv, p)))


def test_a_run_file_is_the_same_run_as_the_typed_options(tmp_path):
    f = tmp_path / 'heli.yaml'
    f.write_text(HELI)
    from_file = _run(['run', '--config', str(f), '--out', 'x.mcap'])
    typed = _run(['run', '-N', '16', '-c', 'quadratic', '--schedule',
                  'mq=0:-0.2,40:-0.2,80:-1.0', '--guard', 'fallback:auto', '--cycles', '20',
                  '--fine-steps', '5', '--out', 'x.mcap'])
    assert from_file == typed
    assert from_file.loop.schedule is not None and from_file.guard == 'fallback:auto'
    # an option on the command line wins over the file's
    over = _run(['run', f'--config={f}', '--guard', 'stop', '-c', 'linear', '--out', 'x.mcap'])
    assert over.guard == 'stop' and over.loop.compensator.spec == 'linear'
    assert over.loop.schedule == from_file.loop.schedule


def test_every_file_key_is_an_option_of_run_and_sweep():
    p = build_parser()
    for cmd in ('run', 'sweep'):
        opts = p._subparsers._group_actions[0].choices[cmd]._option_string_actions
        for key in file_options(p, cmd):
            assert f'--{key}' in opts, (cmd, key)


@pytest.mark.parametrize('text,needle', [
    ('bogus: 1\n', "unknown key 'bogus'"),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('[1, 2\n', 'not valid YAML'),
    ('mq: [1, 2]\n', 'must be a number'),
    ('mq: true\n', 'must be a number'),
    ('mq: .nan\n', 'must be finite'),
    ('schedule: {mq: [[0, -0.2, 3]]}\n', 'pairs'),
    ('schedule: [1]\n', 'schedule must be text or a mapping'),
    ('schedule: {mq: [[0, -0.2], [40, 0.5]]}\nsamples_per_cycle: 16\n', 'must be <= 0'),
    ('guard: fallback:foh\nmq: -1\nsamples_per_cycle: 16\ncompensator: quadratic\n',
     'acts in the analog plant'),
    ('clock: sundial\nmq: -1\nsamples_per_cycle: 16\n', 'invalid choice'),
])
def test_bad_run_files_exit_2_with_one_line(tmp_path, capsys, text, needle):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    out = tmp_path / 'x.mcap'
    assert main(['run', '--config', str(f), '--out', str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle.lower() in err.lower(), err
    assert not out.exists()


def test_missing_or_repeated_config(tmp_path, capsys):
    assert main(['run', '--config', str(tmp_path / 'none.yaml'), '--out', 'x.mcap']) == 2
    assert 'no such file' in capsys.readouterr().err.lower()
    f = tmp_path / 'a.yaml'
    f.write_text('mq: -1\n')
    assert main(['run', '--config', str(f), '--config', str(f), '--out', 'x.mcap']) == 2
    assert 'once' in capsys.readouterr().err
    assert main(['run', '--out', 'x.mcap', '--config']) == 2
    assert 'needs a file' in capsys.readouterr().err
    # other commands do not take a run file
    assert main(['roots', '--config', str(f), '--mq', '-1', '-N', '10']) == 2


BOMB = ('a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n' +
        ''.join(f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * 10) + ']\n' for k in range(1, 10)))


@pytest.mark.parametrize('text,needle', [
    (BOMB + 'mq: *a9\n', 'more than 100000 values'),             # billions of values
    ('mq: ' + '[' * 5000 + ']' * 5000 + '\n', 'nested deeper than 64'),
    ('mq: -1\nmq: -2\n', "the key 'mq' is given twice at line 2"),
    ('samples-per-cycle: 10\nsamples_per_cycle: 12\n', 'are the same option'),
])
def test_a_hostile_run_file_is_one_line_at_once(tmp_path, capsys, text, needle):
    import resource
    f = tmp_path / 'r.yaml'
    f.write_text(text)
    mem0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert main(['run', '--config', str(f), '--out', str(tmp_path / 'x.mcap')]) == 2
    # the bomb stands for 1e10 values: refused before anything is built from it (built, it
    # took gigabytes); its time is scripts' business, not a test's
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - mem0 < 200_000      # KB
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / 'x.mcap').exists()


def test_a_plant_file_bomb_is_one_line(tmp_path, capsys):
    f = tmp_path / 'p.yaml'
    f.write_text('name: bomb\n' + BOMB + 'description: *a9\nstates: [x]\n')
    assert main(['limit', '--plant', str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'more than 100000 values' in err[0], err


def test_every_command_that_offers_config_honours_it(tmp_path):
    from hybrid_tools.runfile import config_commands
    p = build_parser()
    offering = {name for name, sub in p._subparsers._group_actions[0].choices.items()
                if '--config' in sub._option_string_actions}
    assert offering == set(config_commands(p)) == {'run', 'sweep', 'ensemble', 'params'}
    f = tmp_path / 'heli.yaml'
    f.write_text(HELI)
    out = tmp_path / 'p.yaml'
    assert main(['params', '--config', str(f), '--out', str(out), '--record',
                 str(tmp_path / 'r.mcap')]) == 0
    text = out.read_text()
    assert 'compensator: "quadratic"' in text and 'guard: "fallback:auto"' in text


@pytest.mark.parametrize('argv', [
    ['run', '--conf', 'heli.yaml', '--out', 'x.mcap'],
    ['run', '--compens', 'linear', '--mq', '-1', '-N', '10', '--out', 'x.mcap'],
    ['limit', '--comp', 'linear', '--mq', '-1'],
])
def test_no_option_is_abbreviated(argv):
    from hybrid_tools.errors import UsageError
    with pytest.raises(UsageError, match='unrecognized arguments'):
        build_parser().parse_args(argv)


def test_the_command_line_wins_over_an_exclusive_file_option(tmp_path):
    f = tmp_path / 'f.yaml'
    f.write_text('samples_per_cycle: 16\ncycles: 2\ncompensator: linear\nmq: -1\n')
    r = _run(['run', '--config', str(f), '--period', '0.3', '--out', 'x.mcap'])
    assert r.loop.period == 0.3
    r = _run(['run', '--config', str(f), '-T', '0.25', '--problem-time', '5', '--out', 'x.mcap'])
    assert r.loop.period == 0.25 and abs(r.cycles * 2 * 3.141592653589793 / r.loop.wn - 5) < 1e-6
    r = _run(['run', '--config', str(f), '-N', '12', '--out', 'x.mcap'])
    assert r.loop.samples_per_cycle == 12
