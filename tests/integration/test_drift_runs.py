"""
A delay that moves, through real node processes: lockstep against the reference, wall timing.

Lockstep runs with a tau schedule (and an adaptive computer) equal the reference simulation
with the guard in the loop (:func:`compensators.guard.simulate_guarded`) to 1e-9 relative,
design for design; the ``drift`` scenario's claims hold end to end; a wall run's realised
delay follows the schedule (within 0.2 T, loose enough for a loaded 2-core machine: its
frame thread's p99 lateness stays far below that at T = 31 ms wall) and the computer's live
estimate on /diagnostics follows it.
"""

import json
import os

from compensators import LoopConfig, RunConfig
from compensators.guard import simulate_guarded
from hybrid_tools.adaptreport import delay_track
from hybrid_tools.analysis import analyze
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np
import pytest

SHORT = 'tau=0:1,3:1,20:2'


@pytest.mark.usefixtures('nodes')
@pytest.mark.parametrize('comp,mq,mode', [('input', -1.0, 'match'),
                                          ('munroe:taps=3,degree=1', -0.5, 'model'),
                                          ('delay', -1.0, 'none')])
def test_lockstep_run_with_a_moving_delay_equals_the_reference(tmp_path, comp, mq, mode):
    loop = LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp, schedule=SHORT)
    run = RunConfig(loop=loop, cycles=4.0, fine_steps=5, guard='warn', adapt=mode,
                    adapt_window=10)
    s = run_loop(run, str(tmp_path / 'd.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    assert rec.config == run
    tr, reports = simulate_guarded(run)
    order = np.argsort(rec.output['j'], kind='stable')
    out = {k: v[order] for k, v in rec.output.items()}
    assert out['j'].size == tr.t.size == run.n_samples
    scale = max(np.max(np.abs(tr.x)), 1.0)
    for ours, theirs in ((out['Q'], tr.q), (out['alpha'], tr.alpha), (out['m'], tr.m),
                         (out['y'], tr.y)):
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * scale
    np.testing.assert_array_equal(out['advance'], tr.advance)
    # every output took effect at its scheduled instant
    ap = rec.applied
    want = np.array([loop.release_time(int(j)) for j in ap['j']])
    np.testing.assert_allclose(ap['t_applied'], want, rtol=1e-12)
    # the guard's verdicts are the reference's, on the design in use
    g = rec.guard
    go = np.argsort(g['j'], kind='stable')
    np.testing.assert_allclose(g['predicted_radius'][go], [r.predicted_radius for r in reports],
                               rtol=1e-9)
    res = analyze(rec)
    assert res['mismatch'] == [] and res['verdict'] in ('stable', 'UNSTABLE')
    ad = res['adapt']
    assert ad['mode'] == mode
    assert [(d['j'], d['advance']) for d in ad['designs']] == [(d.j, d.new) for d in tr.designs]
    assert [d['predicted_radius'] for d in ad['designs']] == pytest.approx(
        [d.predicted_radius for d in tr.designs], rel=1e-9)
    if mode != 'none':
        assert len(tr.designs) >= 3
    # the estimate lags the ramp by the window: within a quarter of a period here
    assert 0.0 < ad['estimate_error_max_over_t'] < 0.25


def _radius(comp, mq, advance):
    """
    Largest |z| of the pitch loop at tau = 2T, 20 samples/cycle, under a Munroe predictor.

    Written from the model alone (shared/reference/model.md): the plant advanced over one
    period by scipy's ``expm`` with the moment held; the moment in force over a period is
    the one computed two samples before; the predictor of degree Q extrapolates the sampled
    moment ``advance`` steps ahead with the Lagrange polynomial through its last Q + 1
    samples (linear: advance 1.5 by default, quadratic 2.5 ... here the design in use).
    """
    from scipy.linalg import expm
    deg = {'linear': 1, 'quadratic': 2}[comp]
    if advance is None:
        advance = 1.0 + 0.5             # tau/T = 1 at the design, plus half a period
    taps = []
    for i in range(deg + 1):           # Lagrange weights at x = advance on nodes 0, -1, ...
        w = 1.0
        for k in range(deg + 1):
            if k != i:
                w *= (advance + k) / (k - i)
        taps.append(w)
    period = 2 * np.pi / 20
    a = np.array([[0.0, 0.0], [1.0, 0.0]])       # states (Q, alpha): dQ/dt = m, dalpha/dt = Q
    b = np.array([1.0, 0.0])
    big = np.zeros((3, 3))
    big[:2, :2], big[:2, 2] = a, b
    e = expm(big * period)
    phi, gam = e[:2, :2], e[:2, 2]
    k = np.array([mq, -1.0])                     # the moment m = M_Q Q + M_alpha alpha
    # loop state: x_j, the computed moments m_{j-1}..m_{j-deg} (filter memory), the two
    # outputs not yet applied (y_{j-1}, y_{j-2}): y_j = sum taps_i m_{j-i}, applied over
    # [t_j, t_{j+1}) is y_{j-2}
    nm = deg
    n = 2 + nm + 2
    mat = np.zeros((n, n))
    # m_j = k x_j;  y_j = taps_0 k x_j + sum_{i>=1} taps_i m_{j-i}
    row_y = np.zeros(n)
    row_y[:2] = taps[0] * k
    for i in range(1, deg + 1):
        row_y[2 + i - 1] = taps[i]
    # x_{j+1} = phi x_j + gam y_{j-2}
    mat[:2, :2] = phi
    mat[:2, 2 + nm + 1] = gam
    # memory shifts: new m_{j} -> slot 0, slot i -> slot i+1
    mat[2, :2] = k
    for i in range(1, nm):
        mat[2 + i, 2 + i - 1] = 1.0
    mat[2 + nm] = row_y                    # y_j becomes y_{(j+1)-1}
    mat[2 + nm + 1, 2 + nm] = 1.0          # y_{j-1} becomes y_{(j+1)-2}
    return float(np.max(np.abs(np.linalg.eigvals(mat))))


@pytest.mark.usefixtures('nodes')
def test_drift_scenario_end_to_end(cli, tmp_path):
    out = tmp_path / 'sc'
    p = cli('scenario', 'drift', '--out', str(out), '--json', timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    summary = json.loads(p.stdout)
    runs = {(r['compensator'], r['adapt']): r for r in summary['runs']}
    assert len(runs) == 6
    for r in runs.values():
        assert r['outcome'] == 'done' and r['reference_max_relative'] <= 1e-9, r
        assert r['reference_advance_max_difference'] == 0.0
        if r['adapt'] == 'model':
            assert r['radius_max'] < 1.0 and r['first_alarm_t'] is None
            assert r['predicted_radius_max'] < 0.98
    for bad in (('linear', 'match'), ('quadratic', 'none')):
        r = runs[bad]
        assert r['radius_max'] >= 1.0
        # lockstep: the guard's timing is exact, so it alarms at the model's instant
        assert r['first_alarm_t'] == r['first_unstable_t']
    for good in (('linear', 'none'), ('quadratic', 'match')):
        assert runs[good]['radius_max'] < 1.0 and runs[good]['first_alarm_t'] is None
    # driven until 55 s, the loop is far from rest when the delay nears two samples: the
    # growth of an unstable design is in the recorded samples, identified from its free
    # samples, and equal to an independent model of that design: the loop matrix of the
    # last design built here from scipy's expm and numpy's eigenvalues (below)
    assert summary['excitation'].startswith('chirp:')
    for (comp, mode), r in runs.items():
        f = r['free']
        assert f['t0'] > 60.0 and f['samples'] >= 90 and f['residual'] < 1e-6, (comp, mode, f)
        last = r['advance_last'] if mode != 'none' else None
        want = _radius(comp, r['mq'], last)
        assert f['model_radius'] == pytest.approx(want, abs=1e-9)
        assert f['radius'] == pytest.approx(want, abs=1e-6), (comp, mode)
        unstable = (comp, mode) in (('linear', 'match'), ('quadratic', 'none'))
        assert (f['growth'] > 3.0) if unstable else (f['growth'] < 0.5), (comp, mode, f)
    assert os.path.getsize(summary['figure']) > 20_000
    again = cli('scenario', 'drift', '--out', str(out), timeout=60)
    assert again.returncode == 2 and 'exists' in again.stderr


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_wall_run_delay_follows_the_schedule(tmp_path):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear',
                           schedule='tau=0:1,8:1,16:2')
    run = RunConfig(loop=loop, clock='wall', time_scale=10.0, cycles=4.0, fine_steps=5,
                    adapt='match', adapt_window=10)
    s = run_loop(run, str(tmp_path / 'w.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    tr = delay_track(rec)
    ok = np.isfinite(tr['delay'])
    t, ratio = tr['t'][ok], tr['delay'][ok] / loop.period
    want = np.array([loop.tau_over_t_at(v) for v in t])
    for lo, hi in ((1.0, 7.5), (17.0, 25.0)):          # the flat stretches before and after
        sel = (t >= lo) & (t <= hi)
        assert sel.sum() >= 10
        assert abs(np.median(ratio[sel] - want[sel])) < 0.2
    # the computer's live estimate, as published on /diagnostics, reaches the new delay
    est = [float(d['values']['delay_estimate']) for d in rec.diagnostics
           if d['name'] == 'digital_computer' and 'delay_estimate' in d['values']]
    assert est and abs(est[-1] / loop.period - 2.0) < 0.3
    res = analyze(rec)
    assert res['mismatch'] == [] and res['adapt']['designs']
