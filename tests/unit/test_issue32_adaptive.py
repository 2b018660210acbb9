"""
Issue 32, items 1 and 7: every design-dependent figure of an adaptive run names its design.

Item 1: ``hybrid analyze`` of an ATS run gave the delay margin of ATS's starting taps beside
the roots of its final ones.  A recording is synthesised here from the reference simulation
(the lockstep run equals it to 1e-9: ``tests/integration/test_rig_runs.py``), analysed
in-process, and its final design's margin is checked against ``delay_margin`` of a loop
built here from the final taps and against an independent derivation: the sampled pitch
loop's transition matrix built in this file from the plant's equations (Q' = u,
alpha' = Q, the held input switching at the fractional release instant) with scipy's
``expm``, its largest |z| by numpy, the extra delay that brings it to 1 bisected here.

Item 7: the guard, fed by ``simulate_guarded``, raised WARN and ALARM when a delay ramp began
after the loop had decayed to ~1e-5: a window over the change identified |z| = 2.78 where
the model of the design in use said 0.823.  Its exact crossing is computed here from the
design each sample used (numpy eigenvalues of the loop matrix at the scheduled delay).
"""

import json

from compensators import LoopConfig, RunConfig
from compensators.adapt import with_advance
from compensators.ats import AtsEstimator
from compensators.guard import simulate_guarded
from compensators.loop import loop_matrix
from compensators.rates import delay_margin
from compensators.sim import simulate
from hybrid_common import topics as tp
from hybrid_tools.adaptreport import adapt_block, delay_track
from hybrid_tools.analysis import analyze
from hybrid_tools.recording import Recording
import numpy as np
import pytest
from scipy.linalg import expm

# a pitch loop whose ATS fit moves its taps a long way in 8 cycles (both designs stable)
ATS = 'ats:a1=0.05,a1max=0.5'


def _recording(run, n):
    """Return a lockstep recording of ``run``'s first ``n`` samples, as the nodes make it."""
    loop = run.loop
    tr = simulate(loop, n, compensators=run.compensators, adapt=run.adaptation)
    k = tr.t.size
    j = np.arange(k, dtype=float)
    zero = np.zeros(k)
    out = {'j': j, 'y': tr.y, 'm': tr.m, 'u_now': zero, 't_sample': tr.t, 'seq': j,
           'state_seq': j, 'compensator': zero, 'advance': tr.advance, 'lateness': zero,
           'log_time': tr.t}
    state = {'t': tr.t, 'u': zero, 'moment': zero, 'seq': j, 'sample': j, 'overload': zero,
             'held_j': j - 1, 'log_time': tr.t}
    for i, name in enumerate(loop.model.states):
        out[name] = tr.x[:, i]
        state[name] = tr.x[:, i]
    ja = j[:-1]
    applied = {'j': ja, 'y': tr.y[:-1], 'seq': ja, 'log_time': tr.t[:-1],
               't_applied': np.array([loop.release_time(int(v)) for v in ja])}
    status = [{'node': tp.PLANT, 'state': 'done', 't': float(tr.t[-1]), 'samples': k,
               'last_state_seq': k - 1, 'last_applied_seq': k - 2, 'clocks': k},
              {'node': tp.COMPUTER, 'state': 'final', 'outputs': k}]
    text = json.dumps(run.to_dict())
    return Recording(path='synth.mcap', config=run, metadata={'config': text}, state=state,
                     output=out, applied=applied, diagnostics=[], status=status,
                     counts={tp.STATE: k, tp.OUTPUT: k, tp.APPLIED: k - 1},
                     topics=tuple(sorted((tp.CLOCK, tp.STATE, tp.OUTPUT, tp.APPLIED))),
                     guard={}, excitation=None), tr


def _ats_taps(loop, tr):
    """Return ATS's taps after the run: its estimator fed the target, Q and the command."""
    est = AtsEstimator(loop.compensator.ats, loop.period)
    for m, x, y in zip(tr.m, tr.x, tr.y):
        est.note(m, x[0], y)
    return est.taps


def _pitch_radius(mq, ma, period, taps, tau_over_t):
    """Return the largest |z| of the sampled pitch loop, derived here (no project code)."""
    a = np.array([[0.0, 0.0], [1.0, 0.0]])           # Q' = u, alpha' = Q
    b = np.array([1.0, 0.0])
    k = np.array([mq, ma])                           # m = M_Q Q + M_alpha alpha

    def gamma(h):
        big = np.zeros((3, 3))
        big[:2, :2], big[:2, 2] = a, b
        return expm(big * h)[:2, 2]
    d = int(np.floor(tau_over_t + 1e-12))
    f = tau_over_t - d
    phi = expm(a * period)
    g_late = gamma(period * (1.0 - f))               # y_{j-d} from t_j + f T on
    g_early = gamma(period) - g_late                 # y_{j-d-1} before
    nt = len(taps)
    # X_j = [x_j (2), m_{j-1} .. m_{j-nt+1}, y_{j-1} .. y_{j-d-1}]
    nm, ny = nt - 1, d + 1
    size = 2 + nm + ny
    row_m = np.zeros(size)
    row_m[:2] = k                                    # m_j
    row_y = taps[0] * row_m                          # y_j = sum c_i m_{j-i}
    for i in range(1, nt):
        row_y[2 + i - 1] += taps[i]
    yrow = {0: row_y}
    for i in range(1, d + 2):                        # y_{j-i}
        e = np.zeros(size)
        e[2 + nm + i - 1] = 1.0
        yrow[i] = e
    m_new = np.zeros((size, size))
    m_new[:2, :2] = phi
    m_new[:2] += np.outer(g_early, yrow[d + 1]) + np.outer(g_late, yrow[d])
    if nm:
        m_new[2] = row_m
        for i in range(1, nm):
            m_new[2 + i, 2 + i - 1] = 1.0
    m_new[2 + nm] = row_y
    for i in range(1, ny):
        m_new[2 + nm + i, 2 + nm + i - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(m_new))))


def _margin_by_bisection(mq, ma, period, taps, tau_over_t):
    """Return the first extra delay (periods) at which the derived loop reaches |z| = 1."""
    lo, step = 0.0, 0.01
    assert _pitch_radius(mq, ma, period, taps, tau_over_t) < 1.0
    while _pitch_radius(mq, ma, period, taps, tau_over_t + lo + step) < 1.0:
        lo += step
        assert lo < 20.0
    hi = lo + step
    while hi - lo > 1e-10:
        mid = 0.5 * (lo + hi)
        if _pitch_radius(mq, ma, period, taps, tau_over_t + mid) >= 1.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def test_the_derived_pitch_loop_is_the_loop_matrix():
    # the independent derivation against the project's exact loop on a fixed filter
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='quadratic',
                           tau_over_t=1.3)
    want = np.max(np.abs(np.linalg.eigvals(loop_matrix(loop))))
    got = _pitch_radius(-1.0, -1.0, loop.period, loop.coeffs, 1.3)
    assert got == pytest.approx(want, rel=1e-10)


@pytest.fixture(scope='module')
def ats_run():
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=40, compensator=ATS)
    run = RunConfig(loop=loop, cycles=8.0)
    rec, tr = _recording(run, 320)
    return rec, tr, analyze(rec)


def test_an_ats_analysis_gives_its_final_design_s_margin(ats_run):
    rec, tr, res = ats_run
    loop = rec.config.loop
    taps = _ats_taps(loop, tr)
    first = loop.coeffs
    assert np.max(np.abs(np.asarray(taps) - first)) > 0.1      # the fit moved the taps
    spec = 'coeffs:' + ','.join(repr(float(c)) for c in taps)
    final = LoopConfig.make(-1.0, -1.0, samples_per_cycle=40, compensator=spec)
    want = delay_margin(final)
    dm = res['delay_margin']
    assert dm['design']['which'] == 'final'
    said = LoopConfig.make(-1.0, -1.0, samples_per_cycle=40,
                           compensator=dm['design']['compensator'])
    np.testing.assert_allclose(said.coeffs, taps, rtol=1e-12, atol=0)
    assert dm['extra_delay_over_t'] == pytest.approx(want.extra_delay_over_t, abs=1e-6)
    # independently: the derived loop's crossing (delay_margin bisects to 1e-5 T)
    x = _margin_by_bisection(-1.0, -1.0, loop.period, taps, 1.0)
    assert dm['extra_delay_over_t'] == pytest.approx(x, abs=1e-5)
    # the roots beside it are the same design's
    assert res['analytic']['design'] == dm['design']
    assert res['analytic']['spectral_radius'] == pytest.approx(
        _pitch_radius(-1.0, -1.0, loop.period, taps, 1.0), rel=1e-9)
    # and the initial design, labelled as such, is ATS's starting taps
    ini = res['initial']
    assert ini['design']['which'] == 'initial'
    assert ini['delay_margin']['design']['which'] == 'initial'
    x0 = _margin_by_bisection(-1.0, -1.0, loop.period, first, 1.0)
    assert ini['delay_margin']['extra_delay_over_t'] == pytest.approx(x0, abs=1e-5)
    assert ini['analytic']['spectral_radius'] == pytest.approx(
        _pitch_radius(-1.0, -1.0, loop.period, first, 1.0), rel=1e-9)
    assert abs(x - x0) > 0.1                           # the two designs differ


def test_the_printed_margin_is_the_final_design_s(ats_run, hybrid_main, monkeypatch):
    rec, tr, _ = ats_run
    monkeypatch.setattr('hybrid_tools.commands.recordings.read_recording', lambda path: rec)
    p = hybrid_main('analyze', 'synth.mcap')
    taps = _ats_taps(rec.config.loop, tr)
    x = _margin_by_bisection(-1.0, -1.0, rec.config.loop.period, taps, 1.0)
    x0 = _margin_by_bisection(-1.0, -1.0, rec.config.loop.period, rec.config.loop.coeffs, 1.0)
    lines = p.stdout.splitlines()
    (margin,) = [ln for ln in lines if ln.startswith('delay margin')]
    assert 'of the final design: the taps ATS ended with' in margin
    assert f'({x:.4f} T)' in margin
    (initial,) = [ln for ln in lines if ln.startswith('initial design')]
    assert "ATS's starting taps" in initial and f'({x0:.4f} T)' in initial
    (roots,) = [ln for ln in lines if ln.startswith('analytic roots')]
    assert 'of the final design' in roots


def test_an_adaptive_analysis_gives_its_final_design_s_margin():
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear',
                           schedule='tau=0:1,3:1,30:1.6')
    run = RunConfig(loop=loop, cycles=8.0, adapt='match')
    rec, tr = _recording(run, 160)
    assert len(set(tr.advance)) > 2                    # it re-designed
    res = analyze(rec)
    adv, tau = float(tr.advance[-1]), loop.tau_over_t_at(float(tr.t[-1]))
    dm = res['delay_margin']
    assert dm['design']['which'] == 'final'
    assert dm['design']['advance'] == pytest.approx(adv, rel=1e-12)
    assert dm['design']['tau_over_t'] == pytest.approx(tau, rel=1e-12)
    final = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, tau_over_t=tau,
                            compensator=f'munroe:taps=2,degree=1,advance={adv!r}')
    assert dm['extra_delay_over_t'] == pytest.approx(delay_margin(final).extra_delay_over_t,
                                                     abs=1e-6)
    taps = (1.0 + adv, -adv)                           # linear prediction at advance a
    x = _margin_by_bisection(-1.0, -1.0, loop.period, taps, tau)
    assert dm['extra_delay_over_t'] == pytest.approx(x, abs=1e-5)
    assert res['analytic']['spectral_radius'] == pytest.approx(
        _pitch_radius(-1.0, -1.0, loop.period, taps, tau), rel=1e-9)
    ini = res['initial']
    assert ini['design']['advance'] == pytest.approx(1.5) and ini['design']['j'] == 0
    x0 = _margin_by_bisection(-1.0, -1.0, loop.period, (2.5, -1.5), 1.0)
    assert ini['delay_margin']['extra_delay_over_t'] == pytest.approx(x0, abs=1e-5)


def test_a_fixed_design_s_figures_say_so():
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    rec, _ = _recording(RunConfig(loop=loop, cycles=4.0), 80)
    res = analyze(rec)
    assert res['initial'] is None
    assert res['delay_margin']['design']['which'] == 'configured'
    assert res['analytic']['design']['compensator'] == 'linear'
    x = _margin_by_bisection(-1.0, -1.0, loop.period, (2.5, -1.5), 1.0)   # advance 1.5
    assert res['delay_margin']['extra_delay_over_t'] == pytest.approx(x, abs=1e-5)


# ---- item 7: the guard when the delay starts to move after the loop has settled ------------

def _design_radius(run, tr):
    """Return the largest |z| of the design each sample used, at its scheduled delay."""
    loop = run.loop
    out = []
    for t, a in zip(tr.t, tr.advance):
        here = with_advance(loop.held_gains(t), a).with_design_pinned(loop.tau_over_t_at(t))
        out.append(np.max(np.abs(np.linalg.eigvals(loop_matrix(here)))))
    return np.array(out)


def test_a_delay_that_moves_after_the_loop_settled_raises_no_false_alarm():
    # the ramp begins at 20 s, when the state has decayed to ~5e-6 of its start
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear',
                           schedule='tau=0:1,20:1,70:2')
    run = RunConfig(loop=loop, cycles=13.0, guard='warn', adapt='match')
    tr, reports = simulate_guarded(run)
    start = int(np.argmax(tr.t >= 20.0))
    decay = np.max(np.abs(tr.x[start])) / np.max(np.abs(tr.x[0]))
    assert 1e-6 < decay < 1e-4
    rad = _design_radius(run, tr)
    assert rad.max() >= 1.0
    cross = int(np.argmax(rad >= 1.0))               # the design's exact crossing
    t_cross = float(tr.t[cross])
    assert t_cross > 40.0
    early = [r for r in reports if r.t < t_cross]
    assert [r for r in early if r.level == 'ALARM'] == []
    # a WARN before the crossing is the model's margin only, never the identification's
    assert [r for r in early if r.level == 'WARN' and
            not all(s.startswith('margin') for s in r.reasons)] == []
    alarms = [r for r in reports if r.level == 'ALARM']
    assert alarms and alarms[0].t == t_cross         # the model alarms at that very sample
    # the windows over the change are said to be unidentifiable: judged by the model
    over = [r for r in reports if start <= r.j < start + 32]
    assert over and all(r.identified_radius is None for r in over)
    assert all('changed within the window' in r.identification for r in over)
    before = [r for r in reports if 40 <= r.j < start]
    assert before and all(r.identification is None and r.identified_radius is not None
                          for r in before)
    assert analyzed_crossing(run, tr) == pytest.approx(t_cross, abs=1e-12)


def analyzed_crossing(run, tr):
    """Return the crossing ``analyze`` reports (``adapt.first_unstable_t``) of the run."""
    rec, _ = _recording(run, tr.t.size)
    return adapt_block(rec, delay_track(rec))['first_unstable_t']


def test_a_window_too_small_against_its_rounding_is_judged_by_the_model():
    # a loop that has decayed by 1e-14 of its start: its windows are rounding
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    run = RunConfig(loop=loop, cycles=60.0, guard='warn')
    tr, reports = simulate_guarded(run)
    small = [r for r in reports if r.j >= 31 and np.max(np.abs(tr.x[r.j - 31:r.j + 1])) <
             1e-12 * np.max(np.abs(tr.x[:r.j + 1]))]
    assert small and all(r.identified_radius is None and 'too small' in r.identification
                         for r in small)
    assert all(r.level == 'OK' for r in reports)
