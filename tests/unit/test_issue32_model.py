"""
Issue 32, items 2, 3 and 14: the exact-model commands on a loop of the user's own.

The loop is the issue's single-storey frame: a 1000 kg mass and a 2000 N s/m damper
integrated by the computer (a continuous law), a 4e5 N/m specimen spring driven through a
10 ms actuator lag, sampled at 1024 Hz, a two-tap Munroe filter with an advance of 11.24
samples.  The references are built here, not taken from the tool:

* the sampled loop's matrix from the scalar actuator's exact discretisation, the law's
  zero-order-hold discretisation (``scipy.linalg.expm`` of the augmented law matrix) and the
  filter's taps from the Munroe conditions (c0 + c1 = 1, -c1 = advance); its largest |z|;
* the continuous closed loop's matrix (plant with its law, no sampling or delay) and its
  eigenvalues, which are also the roots of m ta s^3 + (m + c ta) s^2 + c s + k.
"""

import json
import math

from frames import C, FRAME_YAML, K, MASS, TA
import numpy as np
import pytest
from scipy.linalg import expm

WN = math.sqrt(K / MASS)
ADVANCE = 11.24
COMP = f'munroe:taps=2,degree=1,advance={ADVANCE}'


@pytest.fixture
def frame(tmp_path):
    path = tmp_path / 'frame.yaml'
    path.write_text(FRAME_YAML)
    return str(path)


def _law():
    a = np.array([[0.0, 1.0], [0.0, -C / MASS]])
    b = np.array([[0.0], [-1.0 / MASS]])
    return a, b, np.array([1.0, 0.0])


def _radius(n, advance=ADVANCE):
    """Largest |z| of the sampled frame loop at n samples/cycle, tau = T (built here)."""
    t = 2.0 * math.pi / (WN * n)
    phi = math.exp(-t / TA)
    gam = 1.0 - phi                       # int_0^T exp(-s/ta) ds / ta
    la, lb, lc = _law()
    aug = np.zeros((4, 4))
    aug[:2, :2] = la
    aug[:2, 2:] = np.eye(2)
    e = expm(aug * t)
    ad, gl = e[:2, :2], e[:2, 2:] @ lb
    c0, c1 = 1.0 + advance, -advance
    # state [xa_j, w_j (2), y_{j-1} (the held output), m_{j-1}]
    m = np.zeros((5, 5))
    m[0, 0], m[0, 3] = phi, gam
    m[1:3, 0] = (gl * K)[:, 0]            # the law's input: the measured force k xa_j
    m[1:3, 1:3] = ad
    m[3, 1:3] = c0 * lc                   # y_j = c0 m_j + c1 m_{j-1}, m_j = lc w_j
    m[3, 4] = c1
    m[4, 1:3] = lc
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def _continuous_closed_loop():
    la, lb, lc = _law()
    a = np.zeros((3, 3))
    a[0, 0] = -1.0 / TA
    a[0, 1:] = lc / TA                    # target = m = lc w
    a[1:, 0] = lb[:, 0] * K               # the law integrates the measured force
    a[1:, 1:] = la
    return a


def test_the_reference_is_the_issues_loop():
    # the figures the issue quotes from `hybrid roots`: 0.984 at 100, 0.99989 at 500,
    # 1.00006 at 700 samples/cycle; and the continuous loop 0.893 +- 19.61j, -103.8
    assert _radius(100) == pytest.approx(0.984, abs=5e-4)
    assert _radius(500) == pytest.approx(0.99989, abs=1e-5)
    assert _radius(700) == pytest.approx(1.00006, abs=1e-5)
    s = np.sort_complex(np.linalg.eigvals(_continuous_closed_loop()))
    poly = np.sort_complex(np.roots([MASS * TA, MASS + C * TA, C, K]))
    assert np.allclose(s, poly, rtol=1e-9)
    assert s[0].real == pytest.approx(-103.8, abs=0.05)
    assert s[2].real == pytest.approx(0.893, abs=5e-3)
    assert s[2].imag == pytest.approx(19.61, abs=5e-3)


def _bands_of(d):
    return [tuple(b) for b in d['unstable_bands']], [tuple(b) for b in d['stable_bands']]


def test_limit_reports_every_band_though_the_top_of_the_range_is_unstable(hybrid_main, frame):
    p = hybrid_main('limit', '--plant', frame, '-c', COMP, '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert not d['unstable_everywhere'] and not d['stable_everywhere']
    unstable, stable = _bands_of(d)
    lo_n, hi_n = d['n_min'], d['n_max']
    assert unstable and stable
    # the two lists tile the range searched, from the top down, alternating
    edges = sorted(unstable + stable, key=lambda b: -b[1])
    assert edges[0][1] == hi_n and edges[-1][0] == lo_n
    for (a_lo, _), (_, b_hi) in zip(edges, edges[1:]):
        assert a_lo == b_hi
    assert (hi_n, hi_n) != edges[0] and unstable[0][1] == hi_n      # unstable at the top
    # the stable band the issue's roots show: about 33.2 .. 600.2 samples/cycle
    top_stable = stable[0]
    assert top_stable[0] == pytest.approx(33.2, abs=0.1)
    assert top_stable[1] == pytest.approx(600.2, abs=0.1)
    assert d['unstable_above'] == pytest.approx(top_stable[1], abs=1e-9)
    assert d['samples_per_cycle'] == pytest.approx(top_stable[0], abs=1e-9)
    # every edge against the independent loop matrix, either side (bisected to 0.005)
    for lo, hi in unstable:
        for edge, inside in ((lo, 1.0), (hi, -1.0)):
            if edge in (lo_n, hi_n):
                continue
            step = max(0.02, 1e-4 * edge)
            assert _radius(edge + inside * step) >= 1.0, (lo, hi)
            assert _radius(edge - inside * step) < 1.0, (lo, hi)
    # and every band's membership against an independent scan of the range
    for n in np.geomspace(lo_n, hi_n, 400):
        if any(abs(n - e) < max(0.02, 1e-4 * n) for b in edges for e in b):
            continue
        want = _radius(n) >= 1.0
        assert any(lo < n < hi for lo, hi in (unstable if want else stable)), n


def test_limit_text_names_the_stable_band_and_the_unstable_top(hybrid_main, frame):
    p = hybrid_main('limit', '--plant', frame, '-c', COMP)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    assert 'unstable even' not in out and 'unstable at every rate' not in out
    assert 'unstable above 600.2' in out
    assert 'unstable below 33.2' in out
    assert 'stable in 33.2' in out and '-600.2' in out
    assert 'UNSTABLE continuous loop' in out.splitlines()[0]         # its cause, said first


def test_a_loop_unstable_at_every_rate_says_so_exactly(hybrid_main, frame):
    # no advance: the lag and the delay together are unstable at every rate of the range
    # (checked here on a grid with the independent matrix, at the filter c = [1])
    p = hybrid_main('limit', '--plant', frame, '-c', 'delay', '--json')
    d = json.loads(p.stdout)
    worst = min(_radius(n, advance=0.0) for n in np.geomspace(2.0, 1000.0, 300))
    assert (worst >= 1.0) == d['unstable_everywhere']
    if d['unstable_everywhere']:
        assert d['unstable_bands'] == [[2.0, 1000.0]] and d['stable_bands'] == []
        q = hybrid_main('limit', '--plant', frame, '-c', 'delay')
        assert 'unstable at every rate from 2 to 1000' in q.stdout


def test_the_pitch_limit_is_unchanged(hybrid_main):
    p = hybrid_main('limit', '--mq', '-1', '-c', 'linear', '--json')
    d = json.loads(p.stdout)
    assert d['unstable_above'] is None and not d['unstable_everywhere']
    assert d['stable_bands'] == [[pytest.approx(13.925, abs=0.01), 1000.0]]
    q = hybrid_main('limit', '--mq', '-1', '-c', 'linear')
    assert q.stdout.startswith('linear (M_Q=-1, tau/T=1): unstable below 13.92 samples/cycle')
    assert len(q.stdout.splitlines()) == 1


def _pitch_linear_radius(n, mq=-1.0):
    """
    Largest |z| of the pitch loop under linear prediction at tau = T, n samples/cycle.

    From shared/reference/model.md alone: dQ/dt = m, dalpha/dt = Q, m = M_Q Q - alpha
    (M_alpha = -1, w_n = 1); the output computed at sample j is y_j = 2.5 m_j - 1.5 m_{j-1}
    (linear extrapolation 1.5 steps ahead: the delay plus half a period) and is held over
    [t_{j+1}, t_{j+2}).  Loop state (x_j, m_{j-1}, y_{j-1}); the plant over one period by
    scipy's ``expm`` of the augmented matrix.
    """
    from scipy.linalg import expm
    t = 2 * np.pi / n
    big = np.zeros((3, 3))
    big[1, 0] = 1.0
    big[0, 2] = 1.0
    e = expm(big * t)
    phi, gam = e[:2, :2], e[:2, 2]
    k = np.array([mq, -1.0])
    mat = np.zeros((4, 4))
    mat[:2, :2], mat[:2, 3] = phi, gam            # x_{j+1} = phi x_j + gam y_{j-1}
    mat[2, :2] = k                                # m_j becomes m_{(j+1)-1}
    mat[3, :2], mat[3, 2] = 2.5 * k, -1.5         # y_j becomes y_{(j+1)-1}
    return float(np.max(np.abs(np.linalg.eigvals(mat))))


def test_the_limit_is_the_exact_crossing_to_1e_5():
    # issue 32 (new-user review): the crossing was bisected to 0.005 samples/cycle only, so
    # 13.9242 printed as 13.93; here against scipy's brentq on an independent loop matrix
    from scipy.optimize import brentq
    from compensators import LoopConfig
    from compensators.rates import stability_limit
    exact = brentq(lambda n: _pitch_linear_radius(n) - 1.0, 12.0, 16.0, xtol=1e-12)
    assert 13.920 < exact < 13.925            # it prints 13.92, not 13.93
    got = stability_limit(LoopConfig.make(-1.0, -1.0, samples_per_cycle=20,
                                          compensator='linear')).samples_per_cycle
    assert got == pytest.approx(exact, abs=1e-5)


def test_roots_print_the_continuous_loop_and_say_first_it_is_unstable(hybrid_main, frame):
    p = hybrid_main('roots', '--plant', frame, '-c', COMP, '-N', '100')
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert 'UNSTABLE' in lines[0] and 'continuous loop' in lines[0]
    want = np.sort_complex(np.linalg.eigvals(_continuous_closed_loop()))
    q = hybrid_main('roots', '--plant', frame, '-c', COMP, '-N', '100', '--json')
    d = json.loads(q.stdout)
    got = np.sort_complex(np.array([complex(a, b) for a, b in d['continuous_roots']]))
    assert got.size == 3 and np.allclose(got, want, rtol=1e-9, atol=1e-9)
    assert d['continuous_stable'] is False
    assert d['stable'] is True and d['spectral_radius'] == pytest.approx(_radius(100), abs=1e-9)
    # the printed roots: 0.893 +- 19.61j and -103.8, not the actuator's -100 alone
    line = next(ln for ln in lines if ln.startswith('continuous loop roots'))
    for v in want:
        assert f'{v.real:.6f}{v.imag:+.6f}j' in line
    assert '-100.000000' not in line
    assert 'sampled loop stable' in line


def test_continuous_roots_of_a_static_law_and_the_pitch_are_unchanged(hybrid_main):
    from compensators import LoopConfig
    cfg = LoopConfig.make(plant='sdof-actuator', samples_per_cycle=20)
    m = cfg.model
    want = np.sort_complex(np.linalg.eigvals(m.a + np.outer(m.b, m.k @ m.c)))
    assert np.allclose(np.sort_complex(cfg.continuous_roots()), want, rtol=1e-12)
    p = hybrid_main('roots', '--mq', '-1', '-N', '10', '-c', 'linear')
    assert p.stdout.splitlines()[-1] == (
        'continuous loop roots: -0.500000+0.866025j, -0.500000-0.866025j (stable); '
        'sampled loop UNSTABLE (largest |z| = 1.309726)')


MODEL_COMMANDS = [
    ('roots', '-N', '20'), ('limit',), ('bound',), ('margin', '-N', '20'), ('filter',),
    ('export', '-N', '20'),
]


@pytest.mark.parametrize('cmd', MODEL_COMMANDS, ids=lambda c: c[0])
def test_model_commands_refuse_a_rig(hybrid_main, cmd):
    p = hybrid_main(*cmd, '--plant', 'rths-benchmark', '-c', 'linear', '--rig',
                    'saturation=0.001')
    assert p.returncode == 2, p
    assert p.stdout == '' and len(p.stderr.strip().splitlines()) == 1
    assert p.stderr.startswith('hybrid: error: --rig') and cmd[0] in p.stderr


def test_response_refuses_a_rig(hybrid_main):
    p = hybrid_main('response', '--plant', 'sdof-actuator', '-N', '20', '--excite',
                    'sine:f=1,amp=1', '--rig', 'saturation=0.001')
    assert p.returncode == 2 and p.stdout == ''
    assert p.stderr.startswith('hybrid: error: --rig') and len(p.stderr.splitlines()) == 1


@pytest.mark.parametrize('cmd', MODEL_COMMANDS, ids=lambda c: c[0])
def test_model_commands_refuse_a_schedule(hybrid_main, cmd, tmp_path):
    out = tmp_path / 'loop.json'
    extra = ('--out', str(out), '--format', 'json') if cmd[0] == 'export' else ()
    p = hybrid_main(*cmd, '--mq', '-0.2', '-c', 'linear', '--schedule',
                    'mq=0:-0.2,40:-1.0', *extra)
    assert p.returncode == 2, p
    assert p.stdout == '' and len(p.stderr.strip().splitlines()) == 1
    assert p.stderr.startswith('hybrid: error: --schedule') and cmd[0] in p.stderr
    assert not out.exists()
    q = hybrid_main(*cmd, '--mq', '-1', '-c', 'linear', '--schedule', 'tau=0:1,10:2', *extra)
    assert q.returncode == 2 and q.stderr.startswith('hybrid: error: --schedule')
    assert not out.exists()
