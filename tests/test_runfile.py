"""Run files (``hybrid run --config RUN.yaml``): the same run as typed options, and bad files."""

from hybrid_tools.args import run_config_from_args
from hybrid_tools.cli import build_parser, main
from hybrid_tools.runfile import expand_config, FILE_OPTIONS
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
    return run_config_from_args(build_parser().parse_args(expand_config(argv)))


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
        for key in FILE_OPTIONS:
            if cmd == 'sweep' and key in ('samples-per-cycle', 'period'):
                continue
            opts = p._subparsers._group_actions[0].choices[cmd]._option_string_actions
            assert f'--{key}' in opts, (cmd, key)


@pytest.mark.parametrize('text,needle', [
    ('bogus: 1\n', "unknown key 'bogus'"),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('[1, 2\n', 'not valid YAML'),
    ('mq: [1, 2]\n', 'must be a number or text'),
    ('mq: true\n', 'must be a number or text'),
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
