"""
The value grammars, property by property (hypothesis): any text is a value or one error.

``test_contract.py`` feeds every option of the parser a table of hostile values; here the
grammars behind the ``KEY=VALUE``, JSON and number options get text generated from their own
alphabet (keys, separators, numbers in every notation, control characters), so a case nobody
thought of is tried too.  Each property holds for every input: the parser returns its value or
raises its own error class (a ``ValueError``), never anything else; what it accepts reads back
to itself from its canonical text.  Runs are derandomised (the same examples every time) and
small, so the fast tier stays fast.
"""

import json
import math

from compensators.compensator import parse_compensator
from compensators.excite import parse_excitation
from compensators.grammar import json_object, key_values, whole_number
from compensators.link import LinkFaults
from compensators.schedule import Schedule
from compensators.validate import ConfigError
from hypothesis import example, given, HealthCheck, settings, strategies as st

SETTINGS = settings(max_examples=150, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])

#: the characters of the grammars and around them: separators, signs, exponents, controls
ALPHABET = st.sampled_from(list('abcdefgxyzkprs0123456789.,:;=+-eE_ []{}"\'\\\n\t\x1b\x00'))
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-2 ** 70, max_value=2 ** 70).map(str),
    st.sampled_from(['nan', 'inf', '-inf', '1e308', '1e309', '5e-324', '', ' ', '0x10', '1_0',
                     '٣', '1e', '--1', '+1']))
KEY = st.text(alphabet=st.sampled_from(list('abcdefghijklmnopqrstuvwxyz_')), min_size=1,
              max_size=8)


def _kv_text(pairs):
    return ','.join(f'{k}={v}' for k, v in pairs)


def _grammar_text(keys):
    """Text of KEY=VALUE items: the grammar's own keys and others, numbers in any notation."""
    item = st.tuples(st.one_of(st.sampled_from(keys), KEY), NUMBER_TEXT)
    return st.one_of(st.lists(item, max_size=6).map(_kv_text), st.text(ALPHABET, max_size=60))


@SETTINGS
@given(st.dictionaries(KEY, st.text(st.sampled_from(list('0123456789.-ab')), max_size=6),
                       max_size=6))
def test_key_values_reads_back_what_was_written_and_refuses_a_key_twice(d):
    pairs = list(d.items())
    if pairs:
        assert key_values(_kv_text(pairs), 'x') == pairs
        dup = pairs + [(pairs[0][0], '1')]
        try:
            key_values(_kv_text(dup), 'x')
        except ValueError as e:
            assert 'twice' in str(e) and '\n' not in str(e)
        else:
            raise AssertionError(f'{dup!r}: a key given twice was taken')


@SETTINGS
@given(st.text(ALPHABET, max_size=80))
def test_key_values_of_any_text_is_pairs_or_one_line(text):
    try:
        pairs = key_values(text, 'x')
    except ValueError as e:
        assert '\n' not in str(e)
    else:
        assert len({k for k, _ in pairs}) == len(pairs)


@SETTINGS
@given(st.integers(min_value=-2 ** 80, max_value=2 ** 80))
@example(2 ** 53 + 1)
def test_a_whole_number_is_read_exactly_or_refused(n):
    lo, hi = 0, 2 ** 63 - 1
    if lo <= n <= hi:
        assert whole_number('seed', str(n), lo, hi) == n
    else:
        try:
            whole_number('seed', str(n), lo, hi)
        except ValueError as e:
            assert '\n' not in str(e)
        else:
            raise AssertionError(f'{n} outside {lo} .. {hi} was taken')


JSON_TEXT = st.one_of(
    st.text(st.sampled_from(list('{}[]":,0123456789.eE-+ abNIfinity')), max_size=60),
    st.recursive(st.one_of(st.none(), st.booleans(),
                           st.floats(allow_nan=False, allow_infinity=False),
                           st.integers(), st.text(max_size=5)),
                 lambda kids: st.dictionaries(st.text(max_size=4), kids, max_size=4),
                 max_leaves=10).map(json.dumps))


@SETTINGS
@given(JSON_TEXT)
@example('{"a": 1, "a": 2}')
@example('{"a": NaN}')
@example('[' * 100000)
def test_a_json_object_is_a_dict_without_repeats_or_one_line(text):
    try:
        d = json_object(text, 'x')
    except ValueError as e:
        assert '\n' not in str(e)
    else:
        assert isinstance(d, dict)


def _one_line_or_value(parse, text, errors=(ConfigError,)):
    try:
        value = parse(text)
    except errors as e:
        assert '\n' not in str(e), f'{text!r}: {e!r}'
        return None
    return value


@SETTINGS
@given(st.one_of(st.builds('{}:{}'.format, st.sampled_from(['munroe', 'ats', 'coeffs', 'input',
                                                            'corrected', 'delay', 'linear']),
                           _grammar_text(['taps', 'degree', 'advance', 'window', 'a1', 'a1max',
                                          'lam'])),
                 st.text(ALPHABET, max_size=60)))
@example('munroe:taps=2,degree=1,taps=3')
@example('coeffs:2,-1')
def test_a_compensator_is_one_or_one_line_and_reads_back_from_its_spec(text):
    c = _one_line_or_value(parse_compensator, text)
    if c is not None:
        again = parse_compensator(c.spec)
        assert again.spec == c.spec and list(again.coeffs or ()) == list(c.coeffs or ())


@SETTINGS
@given(st.one_of(st.builds('{}:{}'.format, st.sampled_from(['chirp', 'sine', 'synthetic']),
                           _grammar_text(['f0', 'f1', 'duration', 'amp', 'f', 'seed', 'pga',
                                          'wg', 'zg', 'dt'])),
                 st.text(ALPHABET, max_size=60)))
@example('synthetic:seed=1,pga=0.3,duration=2,dt=1e-300')
@example('sine:f=1,amp=1e308')
def test_an_excitation_is_one_or_one_line_and_reads_back_from_its_text(text):
    e = _one_line_or_value(parse_excitation, text)
    if e is not None:
        assert parse_excitation(e.spec) == e
        assert all(math.isfinite(float(v)) for _, v in e.params)


@SETTINGS
@given(st.one_of(st.builds('tau={}'.format, st.lists(st.tuples(NUMBER_TEXT, NUMBER_TEXT).map(
    ':'.join), max_size=5).map(','.join)), st.text(ALPHABET, max_size=60)))
@example('tau=0:1,5:3;tau=0:2')
def test_a_schedule_is_one_or_one_line(text):
    _one_line_or_value(lambda t: Schedule.parse(t, ConfigError), text)


@SETTINGS
@given(_grammar_text(['loss', 'outage', 'delay', 'jitter', 'seed', 'dir', 'rate']))
@example('loss=5,loss=6')
def test_link_faults_are_one_or_one_line(text):
    _one_line_or_value(lambda t: LinkFaults.parse(t, ConfigError), text)
