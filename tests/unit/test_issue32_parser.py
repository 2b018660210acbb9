"""
Issue 32 item 17, the parser's part: run files, KEY=VALUE grammars, seeds, ``response``, YAML.

Each case was reproduced on main before its fix: a run file refused options the docs say are
its keys, or spliced a value's text into a grammar; a key given twice won silently; a seed
above 2**53 was rounded to its neighbour's; ``response`` ignored ``--points`` beside
``--freqs`` and printed a frequency given twice twice; a YAML merge key was a constructor
error.
"""

import json

from compensators import ConfigError, LoopConfig
from compensators.compensator import parse_compensator
from compensators.grammar import json_object, key_values, whole_number
from compensators.rig import parse_rig, RigError
from hybrid_tools.args import run_config_from_args
from hybrid_tools.cli import build_parser
from hybrid_tools.runfile import expand_config, file_options
from hybrid_tools.yamlfile import load_yaml, YamlRefused
import pytest

BENCH = ('rths-benchmark', ('xm', 'fm'))


def _err(p):
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, (p.returncode, p.stderr)
    assert lines[0].startswith('hybrid: error: '), lines
    return lines[0]


def _run(argv):
    p = build_parser()
    return run_config_from_args(p.parse_args(expand_config(argv, p)))


# ---- run files: every long option is a key, read from the parser -------------------------

def test_a_run_file_takes_the_run_options_it_refused(tmp_path):
    f = tmp_path / 'r.yaml'
    f.write_text('mq: -1\nsamples_per_cycle: 20\ncompensator: linear\nadapt: match\n'
                 'adapt_window: 40\nguard: warn\nguard_every: 2\nrelease: latched\n'
                 'late_output: newest\nclock: wall\n')
    run = _run(['run', '--config', str(f), '--out', 'x.mcap'])
    typed = _run(['run', '--mq', '-1', '-N', '20', '-c', 'linear', '--adapt', 'match',
                  '--adapt-window', '40', '--guard', 'warn', '--guard-every', '2',
                  '--release', 'latched', '--late-output', 'newest', '--clock', 'wall',
                  '--out', 'x.mcap'])
    assert run == typed
    assert (run.adapt, run.adapt_window, run.guard_every, run.release, run.late_output) == \
        ('match', 40, 2, 'latched', 'newest')


def test_the_keys_are_every_long_option_of_the_parser():
    p = build_parser()
    sub = p._subparsers._group_actions[0].choices['run']
    longs = {o[2:] for a in sub._actions for o in a.option_strings[:1] + a.option_strings
             if o.startswith('--')} - {'config', 'help'}
    keys = file_options(p, 'run')
    # one key per option (its first long name), and no long option left out
    assert set(keys) <= longs
    assert {a.dest for a in keys.values()} == {
        a.dest for a in sub._actions if any(o.startswith('--') for o in a.option_strings)
        and a.dest not in ('config', 'help')}


def test_a_switch_in_a_run_file_is_true_or_false(tmp_path, hybrid_main):
    f = tmp_path / 'r.yaml'
    f.write_text('mq: -1\nsamples_per_cycle: 20\njson: true\n')
    args = build_parser().parse_args(expand_config(['run', '--config', str(f), '--out', 'x'],
                                                   build_parser()))
    assert args.json is True
    f.write_text('mq: -1\nsamples_per_cycle: 20\njson: "yes please"\n')
    assert 'true or false' in _err(hybrid_main('run', '--config', f, '--out', tmp_path / 'x'))


@pytest.mark.parametrize('text,needle', [
    # the breakpoint "5" was spliced in: tau=0:1,5:2 (a schedule of two points)
    ('schedule: {tau: [["0:1,5", 2]]}\n', 'must be a number'),
    ('schedule: {"mq=0:-1;tau": [[0, 1]]}\n', 'not one of'),
    ('set: {"k2=1,k3": 2}\nplant: two-storey\n', 'not a parameter name'),
    ('set: {k2: "1,k3=5"}\nplant: two-storey\n', 'must be a number'),
    ('mq: "-1,-2"\n', 'must be a number'),
    ('fine_steps: 2.5\n', 'whole number'),
    ('clock: 3\n', 'must be one of'),
])
def test_a_run_file_value_is_of_its_option_s_own_kind(tmp_path, hybrid_main, text, needle):
    f = tmp_path / 'r.yaml'
    f.write_text('samples_per_cycle: 20\ncompensator: linear\n' + text)
    out = tmp_path / 'x.mcap'
    assert needle in _err(hybrid_main('run', '--config', f, '--out', out))
    assert not out.exists()


def test_a_run_file_number_may_be_yaml_1_1_text(tmp_path):
    # PyYAML reads 2.0e7 (no sign in the exponent) as text: still one number, taken as typed
    f = tmp_path / 'r.yaml'
    f.write_text('plant: two-storey\nset: {k2: 2.0e7}\nsamples_per_cycle: 40\n'
                 'schedule: {tau: [[0, 1], [1.0e1, 2]]}\n')
    run = _run(['run', '--config', str(f), '--out', 'x.mcap'])
    assert dict(run.loop.plant_params)['k2'] == 2.0e7
    assert run.loop.schedule.points('tau') == ((0.0, 1.0), (10.0, 2.0))


@pytest.mark.timeout(20)
def test_a_fifo_is_not_read_as_a_run_file(tmp_path, hybrid_main):
    import os
    fifo = tmp_path / 'r.yaml'
    os.mkfifo(fifo)         # open() blocked until a writer came: the command hung
    assert 'not a regular file' in _err(hybrid_main('run', '--config', fifo, '--out',
                                                    tmp_path / 'x.mcap'))


# ---- a key given twice, in every KEY=VALUE and JSON form ----------------------------------

@pytest.mark.parametrize('spec', ['ats:window=1,window=2', 'munroe:taps=2,degree=1,taps=3',
                                  'input:lead=0.5,lead=0.6', 'corrected:mq=-1,mq=-2'])
def test_a_compensator_key_given_twice_is_refused(spec):
    with pytest.raises(ConfigError, match='given twice'):
        parse_compensator(spec)


@pytest.mark.parametrize('spec', ['benchmark,seed=3,seed=4', 'bits=8,bits=9',
                                  '{"seed": 3, "seed": 4}', '{"bits": 8, "bits": 8}'])
def test_a_rig_key_given_twice_is_refused(spec):
    with pytest.raises(RigError, match='given twice'):
        parse_rig(spec, *BENCH)


def test_a_rig_twice_on_the_command_line_is_one_line(hybrid_main):
    p = hybrid_main('roots', '--plant', 'rths-benchmark', '-N', '40', '--rig',
                    'benchmark,seed=3,seed=4')
    assert 'given twice' in _err(p)


def test_the_one_grammar_refuses_what_it_must():
    assert key_values('a=1, b = x=y', 'L') == [('a', '1'), ('b', 'x=y')]
    for text, needle in (('a=1,a=2', 'given twice'), ('a=1,,b=2', 'key=value'),
                         ('=1', 'key=value'), ('a', 'key=value')):
        with pytest.raises(ValueError, match=needle):
            key_values(text, 'L')
    assert json_object('{"a": {"b": 1}}', 'J') == {'a': {'b': 1}}
    for text, needle in (('{"a": 1, "a": 1}', 'given twice'),
                         ('{"a": {"b": 1, "b": 2}}', 'given twice'),
                         ('{"a": NaN}', 'not a number'), ('{"a": Infinity}', 'not a number'),
                         ('[1]', 'JSON object'), ('{', 'not JSON')):
        with pytest.raises(ValueError, match=needle):
            json_object(text, 'J')


# ---- seeds are whole numbers, read exactly ------------------------------------------------

def test_two_seeds_above_2_53_are_two_rigs():
    a, b = 2 ** 53 + 1, 2 ** 53 + 2
    # float(2**53 + 1) == float(2**53): the two seeds were one
    ra, rb = (parse_rig(f'benchmark,seed={s}', *BENCH) for s in (a, b))
    assert (ra.seed, rb.seed) == (a, b)
    assert parse_rig(f'{{"seed": {a}}}', *BENCH).seed == a
    assert parse_rig(f'benchmark,seed={2 ** 63 - 1}', *BENCH).seed == 2 ** 63 - 1


@pytest.mark.parametrize('text,needle', [
    (str(2 ** 63), 'must be in'), ('-1', 'must be in'), ('1.5', 'whole number'),
    ('1e300', 'written out in digits'), ('nan', 'whole number'), ('9' * 5000, 'whole number'),
    ('0x10', 'whole number'),
])
def test_a_bad_seed_is_one_line(text, needle):
    with pytest.raises(RigError, match=needle):
        parse_rig(f'benchmark,seed={text}', *BENCH)


def test_whole_number_takes_exact_ints_only():
    assert whole_number('s', '1e3', 0, 10 ** 6) == 1000
    assert whole_number('s', 3.0, 0, 9) == 3
    assert whole_number('s', ' 12 ', 0, 99) == 12
    for v in (True, 2.0 ** 60, '', None, [1]):
        with pytest.raises(ValueError):
            whole_number('s', v, 0, 2 ** 64)


# ---- response: --freqs or --points, each frequency once ------------------------------------

RESPONSE = ('response', '--plant', 'sdof-actuator', '-N', '40', '-c', 'linear', '--excite',
            'sine:f=1,amp=1')


def test_response_refuses_freqs_with_points(hybrid_main):
    # --points 3 was ignored: 1 row printed
    assert 'not both' in _err(hybrid_main(*RESPONSE, '--freqs', '1', '--points', '3'))


def test_response_refuses_a_frequency_given_twice(hybrid_main):
    # the row of 1 Hz was printed twice
    assert '1 Hz twice' in _err(hybrid_main(*RESPONSE, '--freqs', '0.5,1,1.0'))


def test_response_points_still_has_its_default_and_its_rows(hybrid_main):
    d = json.loads(hybrid_main(*RESPONSE, '--json').stdout)
    assert len(d['freqs_hz']) == 12
    d = json.loads(hybrid_main(*RESPONSE, '--points', '3', '--json').stdout)
    assert len(d['freqs_hz']) == 3
    d = json.loads(hybrid_main(*RESPONSE, '--freqs', '0.5,1', '--json').stdout)
    assert d['freqs_hz'] == [0.5, 1.0]


# ---- YAML: a merge key is refused in one clear line -----------------------------------------

def test_a_merge_key_is_refused_clearly():
    with pytest.raises(YamlRefused, match=r'merge key \(<<\) at line 3'):
        load_yaml('a: &x {mq: -1}\nb:\n  <<: *x\n  c: 2\n')


def test_a_run_file_with_a_merge_key_is_one_line(tmp_path, hybrid_main):
    f = tmp_path / 'r.yaml'
    f.write_text('base: &b {mq: -1}\n<<: *b\nsamples_per_cycle: 20\n')
    line = _err(hybrid_main('run', '--config', f, '--out', tmp_path / 'x.mcap'))
    assert 'merge key' in line and 'constructor' not in line


def test_the_model_is_unchanged_by_the_new_grammar():
    # the canonical text of a compensator and a rig is what it was
    assert LoopConfig.make(-1, compensator='munroe:taps=3, degree=1',
                           samples_per_cycle=20).compensator.spec == 'munroe:taps=3,degree=1'
    r = parse_rig('benchmark,seed=7', *BENCH)
    assert r.seed == 7 and r == parse_rig(r.to_text(), *BENCH)


# ---- found by the contract test: the campaign options, the error line ----------------------

@pytest.mark.parametrize('cmd,opt', [
    (['sweep', '--mq', '-1', '-N', '10,12', '-c', 'linear'], '--stall-timeout=0'),
    (['sweep', '--mq', '-1', '-N', '10,12', '-c', 'linear'], '--scheduler=tcp://a:' + '9' * 5000),
    (['ensemble', '--plant', 'rths-benchmark', '-c', 'linear', '--excite', 'sine:f=1,amp=1'],
     '--stall-timeout=1e308'),
    (['ensemble', '--plant', 'rths-benchmark', '-c', 'linear', '--excite', 'sine:f=1,amp=1'],
     '--scheduler='),
])
def test_a_refused_campaign_option_makes_no_folder(tmp_path, hybrid_main, cmd, opt):
    # campaign_out made OUT/runs before --stall-timeout and --scheduler were checked
    out = tmp_path / 'c'
    line = _err(hybrid_main(*cmd, '--out', out, opt))
    assert 'internal error' not in line
    assert not out.exists()


def test_an_error_line_prints_no_control_character_and_is_bounded(hybrid_main):
    # argparse echoed an unknown word raw: a newline made a second 'hybrid: error:' line and
    # escapes coloured the terminal; a 200 000-character value was printed whole
    p = hybrid_main('roots', 'x\nhybrid: error: fake \x1b[31mred')
    line = _err(p)
    assert '\x1b' not in p.stderr and '\\x1b' in line and '\\n' in line
    p = hybrid_main('roots', '--mq', 'y' * 200_000)
    assert len(_err(p)) <= 1000 + len('hybrid: error: ')
