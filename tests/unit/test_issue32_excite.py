"""
Issue 32, items 11-13 (and a record path with a comma, item 17): every excitation is checked once.

Whichever way an excitation comes in (``--excite`` as text or as its canonical JSON, a run
file's ``excite:``, the nodes' ``excitation`` parameter through ``LoopConfig``), the same checks
refuse it before anything starts: exit 2, one line, no file or folder.  A record file is read
only if it is a regular file, and at most to the size limit plus one byte; its errors say where
(file, line, column), never what the file holds.  A synthetic motion's sample count is bounded
and every product that makes its samples must be finite.
"""

import json
import math
import os
import time

from compensators import excite
from compensators.excite import ExcitationError, parse_excitation, STANDARD_GRAVITY
from compensators.loopconfig import LoopConfig
from compensators.validate import ConfigError
import numpy as np
import pytest

LOOP = ('--plant', 'sdof-actuator', '-N', '20')


def _record_json(times, values, scale=1.0):
    return json.dumps({'kind': 'record', 'params': {'scale': scale}, 'times': times,
                       'values': values, 'source': 'r.csv', 'sha256': ''})


#: records that are bad whatever way they come in: (times, values, scale, what the line says)
BAD_RECORDS = [
    ([0.0, 2.0, 1.0], [0.0, 1.0, 2.0], 1.0, 'does not increase'),
    ([0.0, 1.0], [float('nan'), 1.0], 1.0, 'not finite'),
    ([0.0, 1.0], [float('inf'), 1.0], 1.0, 'not finite'),
    ([0.0, float('inf')], [0.0, 1.0], 1.0, 'not finite'),
    ([-1.0, 1.0], [0.0, 1.0], 1.0, 'start at >= 0'),
    ([0.0, 1.0], [1e308, 0.0], 10.0, 'overflows'),
    ([0.0], [0.0], 1.0, 'at least two'),
]


def _one_line_refusal(p, needle):
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert p.stderr.startswith('hybrid: error: '), p.stderr
    assert p.stderr.count('\n') == 1, p.stderr
    assert needle in p.stderr, p.stderr
    assert 'Traceback' not in p.stderr and 'internal error' not in p.stderr


# ---- item 11: one validation for every way in ----------------------------------------------
@pytest.mark.parametrize('times,values,scale,needle', BAD_RECORDS)
def test_a_json_record_is_checked_like_a_file(hybrid_main, times, values, scale, needle):
    p = hybrid_main('roots', *LOOP, '--excite', _record_json(times, values, scale))
    _one_line_refusal(p, needle)


@pytest.mark.parametrize('times,values,scale,needle', BAD_RECORDS)
def test_the_nodes_parameter_is_checked_too(times, values, scale, needle):
    """The nodes build their LoopConfig from the ``excitation`` parameter: the same checks."""
    with pytest.raises(ConfigError, match=needle) as e:
        LoopConfig.make(plant='sdof-actuator', samples_per_cycle=20,
                        excitation=_record_json(times, values, scale))
    assert '\n' not in str(e.value)
    with pytest.raises(ExcitationError, match=needle):
        excite.Excitation(kind='record', params=(('scale', scale),), times=tuple(times),
                          values=tuple(values))


@pytest.mark.parametrize('times,values,scale,needle', BAD_RECORDS[:3] + BAD_RECORDS[4:6])
def test_a_record_file_says_the_same(tmp_path, times, values, scale, needle):
    f = tmp_path / 'r.csv'
    f.write_text(''.join(f'{t!r},{v!r}\n' for t, v in zip(times, values)))
    with pytest.raises(ExcitationError, match=needle):
        parse_excitation(f'record:{f},scale={scale!r}')


@pytest.mark.parametrize('times,values,scale,needle', BAD_RECORDS[:3])
def test_a_run_files_excite_is_refused_before_anything_is_made(hybrid_main, tmp_path,
                                                               monkeypatch, times, values,
                                                               scale, needle):
    conf = tmp_path / 'conf'
    conf.mkdir()
    run_file = conf / 'run.yaml'
    run_file.write_text('plant: sdof-actuator\nsamples_per_cycle: 20\ncycles: 1\n'
                        f'excite: {json.dumps(_record_json(times, values, scale))}\n')
    work = tmp_path / 'work'
    work.mkdir()
    monkeypatch.chdir(work)
    p = hybrid_main('run', '--config', run_file, '--out', 'run.mcap')
    _one_line_refusal(p, needle)
    assert list(work.iterdir()) == []


@pytest.mark.parametrize('text,needle', [
    ('{"kind": "sine", "params": {"f": 1, "f": 2, "amp": 1}}', 'given twice'),
    ('{"kind": "sine", "params": {"f=1,amp": 1}}', 'unknown key'),
    ('{"kind": "sine", "params": {"f": "1", "amp": 1}}', 'must be a number'),
    ('{"kind": "sine", "params": {"f": 1, "amp": NaN}}', 'must be finite'),
    ('{"kind": "sine", "params": {"f": 1, "amp": true}}', 'must be a number'),
    ('{"kind": "record", "params": {"scale": 1}, "times": "01", "values": [0, 1]}',
     'list of numbers'),
    ('{"kind": "record", "params": {"scale": 1}, "times": [0, "1"], "values": [0, 1]}',
     'list of numbers'),
])
def test_the_json_form_takes_numbers_once_each(text, needle):
    with pytest.raises(ExcitationError, match=needle) as e:
        parse_excitation(text)
    assert '\n' not in str(e.value)


def test_a_good_json_record_is_the_same_excitation_as_its_file(tmp_path):
    f = tmp_path / 'r.csv'
    f.write_text('time,acc\n0,0\n0.5,2\n1.5,-1\n')
    ex = parse_excitation(f'record:{f},scale=2')
    again = parse_excitation(ex.to_text())
    assert again == ex
    # g(1.0) on the segment (0.5, 2) .. (1.5, -1), scaled by 2: 2 * (2 + 0.5 * (-3)) = 1
    assert abs(again.at(1.0) - 1.0) < 1e-15


# ---- item 12: only regular files, bounded reads, no content in errors ---------------------
@pytest.mark.timeout(20)
def test_a_fifo_is_refused_without_waiting_for_a_writer(hybrid_main, tmp_path):
    fifo = tmp_path / 'r.csv'
    os.mkfifo(fifo)
    p = hybrid_main('roots', *LOOP, '--excite', f'record:{fifo}')
    _one_line_refusal(p, 'not a regular file')


@pytest.mark.timeout(20)
@pytest.mark.parametrize('device', ['/dev/urandom', '/dev/zero', '/dev/null'])
def test_a_device_is_refused_unread(hybrid_main, monkeypatch, device):
    """The file is opened without blocking and its kind checked before a byte is read."""
    if not os.path.exists(device):
        pytest.skip(f'no {device}')
    reads = []
    real_read = os.read

    def read(fd, n):
        reads.append(n)
        return real_read(fd, n)
    monkeypatch.setattr(excite.os, 'read', read)
    p = hybrid_main('roots', *LOOP, '--excite', f'record:{device}')
    _one_line_refusal(p, 'not a regular file')
    assert reads == []


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(ExcitationError, match='is a directory'):
        parse_excitation(f'record:{tmp_path}')


def test_a_regular_file_is_read_to_the_limit_plus_one_byte(monkeypatch):
    """/proc files are regular with a size of 0: only a bounded read finds them too long."""
    monkeypatch.setattr(excite, 'MAX_RECORD_BYTES', 16)
    reads = []
    real_read = os.read

    def read(fd, n):
        reads.append(n)
        return real_read(fd, n)
    monkeypatch.setattr(excite.os, 'read', read)
    with pytest.raises(ExcitationError, match='more than 16 bytes'):
        parse_excitation('record:/proc/self/maps')
    assert sum(reads) <= 17


def test_a_big_sparse_file_is_refused_by_its_size(tmp_path):
    f = tmp_path / 'big.csv'
    with open(f, 'wb') as fh:
        fh.truncate(1 << 30)
    t0 = time.monotonic()
    with pytest.raises(ExcitationError, match='bytes'):
        parse_excitation(f'record:{f}')
    assert time.monotonic() - t0 < 5


SECRET = 'root:$6$s3cretHash:19000:0:99999:7:::'


@pytest.mark.parametrize('text,where', [
    (f'name,value\n{SECRET}\n', 'line 2, column 1'),
    (f'0,0\n1,{SECRET}\n', 'line 2, column 2'),
    ('0,0\n# c\n1,1.25e-3 7\n', 'line 3'),
    ('0,0\n12345.678,1\n9876.5,2\n', 'line 3, column 1'),
    ('0,0\n1,nan\n', 'line 2, column 2'),
])
def test_a_record_error_says_where_not_what(hybrid_main, tmp_path, text, where):
    secret = tmp_path / 'shadow'
    secret.write_text(text)
    link = tmp_path / 'r.csv'
    link.symlink_to(secret)
    p = hybrid_main('roots', *LOOP, '--excite', f'record:{link}')
    _one_line_refusal(p, where)
    assert str(link) in p.stderr
    for piece in ('s3cret', 'root', '12345', '9876', '1.25e-3', 'nan'):
        assert piece not in p.stderr.replace(str(tmp_path), ''), p.stderr


# ---- item 13: bounded samples, finite products, exit 2 before anything --------------------
SYNTH = 'synthetic:seed=1,pga=0.3,duration=3'


@pytest.mark.timeout(20)
@pytest.mark.parametrize('spec,needle', [
    (SYNTH + ',dt=1e-6', 'samples'),
    (SYNTH + ',dt=1e-300', 'samples'),
    (SYNTH + ',dt=5e-324', 'samples'),
    ('synthetic:seed=1,pga=1e308,duration=3', 'pga'),
    (SYNTH + ',wg=1e200', 'wg'),
    (SYNTH + ',zg=1e308', 'zg'),
])
def test_a_synthetic_motion_too_fine_or_too_large_is_refused_up_front(hybrid_main, tmp_path,
                                                                      monkeypatch, spec,
                                                                      needle):
    t0 = time.monotonic()
    p = hybrid_main('roots', *LOOP, '--excite', spec)
    _one_line_refusal(p, needle)
    assert time.monotonic() - t0 < 5
    monkeypatch.chdir(tmp_path)
    p = hybrid_main('run', *LOOP, '--cycles', '1', '--out', 'run.mcap', '--excite', spec)
    _one_line_refusal(p, needle)
    assert list(tmp_path.iterdir()) == []


def test_record_values_whose_scaled_size_overflows_are_refused(hybrid_main, tmp_path,
                                                               monkeypatch):
    f = tmp_path / 'r.csv'
    f.write_text('0,0\n1,1e308\n2,0\n')
    work = tmp_path / 'work'
    work.mkdir()
    monkeypatch.chdir(work)
    p = hybrid_main('run', *LOOP, '--cycles', '1', '--out', 'run.mcap', '--excite',
                    f'record:{f},scale=10')
    _one_line_refusal(p, 'overflows')
    assert list(work.iterdir()) == []
    # the same values unscaled are a record (1e308 is a float); only the product overflows
    assert parse_excitation(f'record:{f}').values[1] == 1e308


def test_the_sample_bound_is_the_longest_motion_at_its_default_step_and_more():
    """600 s at the default 5 ms is 120 001 samples: inside; one sample past the bound: not."""
    bound = excite.MAX_SYNTHETIC_SAMPLES
    steps = int(round(excite.MAX_SYNTHETIC_SECONDS / excite._DEFAULTS['dt'])) + 1
    assert steps == 120001 < bound
    ok = parse_excitation('synthetic:seed=2,pga=0.2,duration=600')
    assert len(ok._samples()[0]) == steps
    dt = 10.0 / bound          # 10 s on this step: one sample too many
    with pytest.raises(ExcitationError, match=f'at most {bound} samples'):
        parse_excitation(f'synthetic:seed=2,pga=0.2,duration=10,dt={dt!r}')


@pytest.mark.parametrize('extra', [',wg=1e150', ',wg=1e-300', ',zg=1e-300', ',zg=1e100',
                                   ',wg=1e5,zg=1e5'])
def test_extreme_finite_soil_parameters_give_finite_samples_or_a_refusal(extra):
    """Whatever is accepted has finite samples, peak pga g (checked before anything starts)."""
    try:
        ex = parse_excitation(SYNTH + extra)
    except ExcitationError as e:
        assert '\n' not in str(e)
        return
    t, g = ex._samples()
    assert np.all(np.isfinite(g))
    peak = float(np.max(np.abs(g)))
    assert peak == 0 or abs(peak - 0.3 * STANDARD_GRAVITY) < 1e-12 * STANDARD_GRAVITY


# ---- item 17: a record path with a comma -----------------------------------------------------
def test_a_record_path_may_hold_a_comma(tmp_path):
    f = tmp_path / 'el centro, 1940.csv'
    f.write_text('0,0\n1,2\n3,0\n')
    ex = parse_excitation(f'record:{f}')
    assert ex.times == (0.0, 1.0, 3.0)
    scaled = parse_excitation(f'record:{f},scale=0.5')
    # linear between (1, 2) and (3, 0) at t = 2: 1, times 0.5
    assert math.isclose(scaled.at(2.0), 0.5, rel_tol=1e-15)
    with pytest.raises(ExcitationError, match='cannot read'):
        parse_excitation(f'record:{tmp_path}/no such, file.csv')


def test_a_synthetic_seed_is_read_exactly_above_two_to_the_53():
    # 2**53 + 1 is not a float: read as one it was the seed 2**53, two seeds made one motion
    from compensators.excite import Excitation
    a = parse_excitation(f'synthetic:seed={2 ** 53 + 1},pga=0.3,duration=2')
    b = parse_excitation(f'synthetic:seed={2 ** 53},pga=0.3,duration=2')
    assert dict(a.params)['seed'] == 2 ** 53 + 1 and a != b
    assert Excitation.from_text(a.to_text()) == a
    for bad in ('-1', '1.5', '1e300', 'nan', str(2 ** 63)):
        with pytest.raises(ExcitationError, match='seed'):
            parse_excitation(f'synthetic:seed={bad},pga=0.3,duration=2')
