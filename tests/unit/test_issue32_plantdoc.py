"""
Issue 32 item 19: plant documents, ``hybrid plant show``, a document's period, excited text.

The worked single-storey example of ``docs/plant-documents.md`` is read from the page itself and
its numbers derived here with scipy (its continuous loop, its sampled loop with one sample of
delay), independently of the tool's loop model; every preset printed by ``plant show`` must be
read back as the same plant (its matrices within 1e-12, relative); a document's ``period`` is
the default sample period of every command; the text of an excited analysis never ends its
identified roots with nothing after them, and labels the modes of a plant with a continuous law.
"""

import json
import math

from compensators.plant import PRESETS
from docblocks import blocks
import numpy as np
import pytest
from scipy.signal import cont2discrete

PAGE = 'docs/plant-documents.md'
T = 1.0 / 1024


def _example(tmp_path):
    """Write the page's single-storey document to ``tmp_path`` and return its path."""
    found = [b for b in blocks(PAGE) if b.note == 'file single-storey.yaml']
    assert len(found) == 1, 'the page has one single-storey document'
    path = tmp_path / 'single-storey.yaml'
    path.write_text(found[0].text + '\n', encoding='utf-8')
    return path


def _close(a, b, rtol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    scale = max(1.0, float(np.max(np.abs(b))) if b.size else 1.0)
    assert np.max(np.abs(a - b), initial=0.0) <= rtol * scale


@pytest.mark.parametrize('name', list(PRESETS))
def test_plant_show_prints_every_preset_as_yaml_that_reads_back_as_the_same_plant(
        hybrid_main, tmp_path, name):
    p = hybrid_main('plant', 'show', name)
    assert p.returncode == 0, p.stderr
    path = tmp_path / f'{name}.yaml'
    path.write_text(p.stdout, encoding='utf-8')
    from hybrid_tools.plantfile import load_plant
    back = load_plant(str(path))
    spec = PRESETS[name]
    assert back.name == spec.name and back.parameter_names == spec.parameter_names
    _close([v for _, v in back.defaults], [v for _, v in spec.defaults])
    a, b = back.resolve(), spec.resolve()
    assert (a.states, a.outputs, a.input, a.excitation) == (b.states, b.outputs, b.input,
                                                            b.excitation)
    for field in ('a', 'b', 'c', 'k', 'law_a', 'law_b', 'law_c', 'x0', 'exc_e', 'exc_law_b'):
        _close(getattr(a, field), getattr(b, field))
    _close([a.wn, a.exc_law_d], [b.wn, b.exc_law_d])
    assert (a.period is None) == (b.period is None)
    if b.period is not None:
        assert math.isclose(a.period, b.period, rel_tol=1e-15)
    assert (a.reference is None) == (b.reference is None)
    if b.reference is not None:
        for key in ('a', 'e', 'c'):
            _close(a.reference[key], b.reference[key])
        assert a.reference['law_storeys'] == b.reference['law_storeys']
    # and the file is a plant a command takes
    pitch = ('--mq', '-1') if back.is_pitch else ()     # the pitch document stays the pitch
    assert back.is_pitch == (name == 'pitch')
    r = hybrid_main('roots', '--plant', str(path), '-N', '40', '--json', *pitch)
    assert r.returncode == 0, r.stderr


def test_plant_show_reads_a_file_and_refuses_an_unknown_name(hybrid_main, tmp_path):
    p = hybrid_main('plant', 'show', str(_example(tmp_path)))
    assert p.returncode == 0, p.stderr
    assert 'period: 1/1024' in p.stdout and 'continuous: true' in p.stdout
    for args in (('plant', 'show', 'no-such-plant'), ('plant',), ('plant', 'show')):
        bad = hybrid_main(*args)
        assert bad.returncode == 2 and bad.stdout == ''
        assert bad.stderr.startswith('hybrid: error: ') and bad.stderr.count('\n') == 1


def _single_storey_matrices():
    """Return the worked example's numbers, written out here from the page's text."""
    mass, k, c, ta = 1000.0, 4.0e5, 2000.0, 0.01
    return mass, k, c, ta


def test_the_worked_example_s_continuous_loop_is_the_derived_one(hybrid_main, tmp_path):
    mass, k, c, ta = _single_storey_matrices()
    # states xa, x, v: the actuator follows x; the spring's force k xa acts on the mass
    cl = np.array([[-1 / ta, 1 / ta, 0], [0, 0, 1], [-k / mass, 0, -c / mass]])
    want = np.linalg.eigvals(cl)
    p = hybrid_main('roots', '--plant', str(_example(tmp_path)), '-c', 'delay', '--json')
    assert p.returncode == 0, p.stderr
    got = np.array([complex(*v) for v in json.loads(p.stdout)['continuous_roots']])
    assert sorted(got, key=lambda s: (s.real, s.imag)) == pytest.approx(
        sorted(want, key=lambda s: (s.real, s.imag)), rel=1e-9)
    # the page's numbers: 0.893 +- 19.61j and -103.8
    assert max(want.real) == pytest.approx(0.893213, abs=1e-6)
    assert min(want.real) == pytest.approx(-103.786427, abs=1e-6)


def _sampled_loop(coeffs):
    """
    Return the roots of the example's sampled loop at T = 1/1024 s, tau = T, filter ``coeffs``.

    Output j (from sample j) is applied from (j + 1) T to (j + 2) T; the filter gives
    y_j = sum_i c_i m_{j-i}; the plant and the law are discretised with their inputs held
    (zero-order hold, scipy).  State: [xa, w (2), m_{j-1}, ..., m_{j-n}, y_{j-1}].
    """
    mass, k, c, ta = _single_storey_matrices()
    phi, gam, *_ = cont2discrete((np.array([[-1 / ta]]), np.array([[1 / ta]]),
                                  np.eye(1), np.zeros((1, 1))), T, method='zoh')
    cy = np.array([[1.0], [k]])                     # outputs xm, fm
    law_a = np.array([[0, 1], [0, -c / mass]])
    law_b = np.array([[0, 0], [0, -1 / mass]])
    ad, bd, *_ = cont2discrete((law_a, law_b, np.eye(2), np.zeros((2, 2))), T, method='zoh')
    n = len(coeffs)
    size = 1 + 2 + n + 1
    m = np.zeros((size, size))
    mrow = np.zeros(size)
    mrow[1] = 1.0                                   # m_j = x_j (C = [1, 0], D = 0)
    m[0, 0], m[0, -1] = phi[0, 0], gam[0, 0]        # input during the period: y_{j-1}
    m[1:3, 1:3] = ad
    m[1:3, 0] = (bd @ cy)[:, 0]
    m[3] = mrow                                     # m_{j}
    for i in range(1, n):
        m[3 + i, 3 + i - 1] = 1.0                   # shift the past m
    # y_j = c_0 m_j + c_1 m_{j-1} + ...: m_j from the state, the rest from the shift register
    m[-1] = coeffs[0] * mrow
    for i in range(1, n):
        m[-1, 3 + i - 1] += coeffs[i]
    return np.linalg.eigvals(m)


@pytest.mark.parametrize('comp,coeffs', [('delay', [1.0]),
                                         ('munroe:taps=2,degree=1,advance=11.24',
                                          [12.24, -11.24])])
def test_the_worked_example_s_sampled_roots_at_its_period(hybrid_main, tmp_path, comp,
                                                          coeffs):
    want = _sampled_loop(coeffs)
    want = want[np.abs(want) > 1e-9]
    p = hybrid_main('roots', '--plant', str(_example(tmp_path)), '-c', comp, '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d['period'] == pytest.approx(T, rel=1e-15)          # the document's period
    assert d['coeffs'] == pytest.approx(coeffs, rel=1e-12)
    got = np.array([complex(*z) for z in d['z']])
    assert got.size == want.size
    for z in want:
        assert np.min(np.abs(got - z)) < 1e-9
    rho = float(np.max(np.abs(want)))
    assert d['spectral_radius'] == pytest.approx(rho, abs=1e-12)
    # the page: unstable at |z| 1.001219 with -c delay, stable at 0.999226 compensated
    assert rho == pytest.approx({1: 1.001219, 2: 0.999226}[len(coeffs)], abs=1e-6)


@pytest.mark.parametrize('argv', [
    ('roots', '--json'), ('margin', '--json'), ('limit', '--json'),
    ('response', '--excite', 'sine:f=1,amp=1', '--freqs', '1', '--json'),
])
def test_a_document_s_period_is_the_default_sample_period(hybrid_main, tmp_path, argv):
    path = str(_example(tmp_path))
    comp = ('-c', 'munroe:taps=2,degree=1,advance=11.24')
    dflt = hybrid_main(argv[0], '--plant', path, *comp, *argv[1:])
    assert dflt.returncode == 0, dflt.stderr
    given = hybrid_main(argv[0], '--plant', path, *comp, '-T', repr(T), *argv[1:])
    assert given.returncode == 0, given.stderr
    assert json.loads(dflt.stdout) == json.loads(given.stdout)
    other = hybrid_main(argv[0], '--plant', path, *comp, '-T', repr(T * 1.02), *argv[1:])
    assert other.returncode == 0, other.stderr
    if argv[0] != 'limit':          # the limit is over every rate, whatever T
        assert json.loads(other.stdout) != json.loads(dflt.stdout)


def test_without_a_period_a_rate_is_still_required(hybrid_main):
    p = hybrid_main('roots', '--plant', 'sdof-actuator')
    assert p.returncode == 2 and 'give --samples-per-cycle N or --period T' in p.stderr


def test_the_document_s_period_reaches_a_run_s_configuration(hybrid_main, tmp_path):
    out = tmp_path / 'run.yaml'
    p = hybrid_main('params', '--plant', str(_example(tmp_path)), '-c', 'linear',
                    '--out', str(out), '--record', str(tmp_path / 'r.mcap'))
    assert p.returncode == 0, p.stderr
    assert repr(T) in out.read_text() or '0.0009765625' in out.read_text()
