"""
The stability guard's judgement (compensators.guard), fed from the reference simulation.

Independent references: the margin against ``stability_limit`` (its own scan and bisection
over 2..1000 samples/cycle) to 2 %; the predicted crossing instant of a damping schedule
located by bisection on ``roots(loop.at(t)).stable``; trajectories from
``compensators.sim.simulate``.  Integration: the guard node in real runs (lockstep: part of
the barrier, deterministic, equal to the offline guard; wall: beside the loop).
"""

import json
import math

from compensators import LoopConfig, roots, RunConfig, stability_limit
from compensators.guard import GuardSettings, StabilityGuard
from compensators.sim import simulate
from hybrid_tools.analysis import analyze, guard_events
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np
import pytest

HELICOPTER = 'mq=0:-0.2,40:-0.2,80:-1.0'
COMPENSATORS = [('delay', 1.0), ('linear', 1.0), ('quadratic', 1.0), ('miura-iwata', 1.0),
                ('foh', 1.0), ('input', 1.0), ('munroe:taps=4,degree=2', 2.0),
                ('corrected:mq=0,ma=-0.5', 1.0)]


def _run_guard(loop, n, **kw):
    tr = simulate(loop, n, overload=1e4)
    g = StabilityGuard(loop, nominal_timing=True, **kw)
    reports = []
    for j in range(tr.t.size):
        k = j - int(math.ceil(loop.tau_over_t))
        if k >= 0:
            g.add_applied(k, loop.release_time(k))
        reports.append(g.add_sample(j, tr.t[j], tr.q[j], tr.alpha[j], tr.m[j]))
    return tr, reports


def _crossing(loop, t_lo, t_hi):
    """Problem time at which the exact model at the scheduled gains turns unstable."""
    assert roots(loop.at(t_lo)).stable and not roots(loop.at(t_hi)).stable
    for _ in range(50):
        mid = 0.5 * (t_lo + t_hi)
        if roots(loop.at(mid)).stable:
            t_lo = mid
        else:
            t_hi = mid
    return 0.5 * (t_lo + t_hi)


def test_helicopter_warns_before_and_alarms_at_the_crossing():
    loop = LoopConfig.make(samples_per_cycle=16, compensator='quadratic', schedule=HELICOPTER)
    tr, reports = _run_guard(loop, 16 * 20)
    t_cross = _crossing(loop, 40.0, 80.0)
    first = {lvl: next(r for r in reports if r.level == lvl) for lvl in ('WARN', 'ALARM')}
    assert first['WARN'].t < t_cross
    assert t_cross <= first['ALARM'].t <= t_cross + 2 * loop.period
    assert first['WARN'].t < first['ALARM'].t
    # both come before the envelope (largest |alpha| over the cycle before) has doubled
    per_cycle = int(round(loop.samples_per_cycle))

    def envelope(t):
        j = int(np.searchsorted(tr.t, t))
        return np.max(np.abs(tr.alpha[max(0, j - per_cycle):j + 1]))
    assert envelope(first['ALARM'].t) < 2 * envelope(t_cross)
    assert tr.overload_at is not None and tr.overload_at > first['ALARM'].t
    json.dumps(first['ALARM'].to_dict())


@pytest.mark.parametrize('comp,tau', COMPENSATORS)
@pytest.mark.parametrize('mq', [-0.2, -1.0])
def test_no_false_warning_at_one_and_a_half_times_the_limit(comp, tau, mq):
    base = LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp, tau_over_t=tau)
    lim = stability_limit(base).samples_per_cycle
    n = 1.5 * lim if lim else 20.0
    loop = base.with_samples_per_cycle(n)
    _, reports = _run_guard(loop, int(12 * n))
    assert [r for r in reports if r.level != 'OK'] == []


@pytest.mark.parametrize('comp,n', [('linear', 15.0), ('quadratic', 30.0), ('delay', 14.0),
                                    ('foh', 12.0), ('linear', 40.0)])
def test_margin_matches_the_stability_limit(comp, n):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=n, compensator=comp)
    g = StabilityGuard(loop, nominal_timing=True)
    r = g.add_sample(0, 0.0, 0.0, 1.0, -1.0)
    want = n / stability_limit(loop).samples_per_cycle
    assert r.margin == pytest.approx(want, rel=0.02)
    assert r.predicted_radius == pytest.approx(roots(loop).spectral_radius, rel=1e-9)


def test_realised_timing_is_estimated_from_the_messages():
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='delay')
    g = StabilityGuard(loop, GuardSettings(window=16))
    rng = np.random.default_rng(5)
    t = np.cumsum(loop.period * (1 + 0.01 * rng.standard_normal(40)))
    for j, tj in enumerate(t):
        g.add_applied(j, tj + 1.1 * loop.tau)
        r = g.add_sample(j, tj, 0.0, 1.0, -1.0)
    assert r.period == pytest.approx(np.mean(np.diff(t[-17:])), rel=1e-12)
    assert r.delay == pytest.approx(1.1 * loop.tau, rel=1e-9)
    assert r.delay_spread == pytest.approx(0.0, abs=1e-12)
    # the model uses the realised timing: an uncompensated 10 % longer delay lowers the margin
    nominal = StabilityGuard(loop, nominal_timing=True).add_sample(0, 0.0, 0.0, 1.0, -1.0)
    assert r.margin < nominal.margin


def test_bad_settings():
    for kw in ({'window': 3}, {'warn_margin': 0.5}):
        with pytest.raises(ValueError):
            GuardSettings(**kw)


def _guarded(tmp_path, name, loop, **kw):
    run = RunConfig(loop=loop, guard='warn', **kw)
    s = run_loop(run, str(tmp_path / name))
    return s, read_recording(s['file'])


@pytest.mark.integration
def test_guarded_lockstep_helicopter_is_deterministic_and_matches_the_offline_guard(tmp_path):
    loop = LoopConfig.make(samples_per_cycle=16, compensator='quadratic', schedule=HELICOPTER)
    runs = [_guarded(tmp_path, f'h{i}.mcap', loop, clock='lockstep', cycles=20.0, fine_steps=5)
            for i in range(2)]
    (s, rec), (_, rec2) = runs
    assert s['outcome'] == 'overload'               # the guard warns; it does not intervene
    g = rec.guard
    assert g['j'].size == rec.output['j'].size > 100   # one verdict per sample, all recorded
    for k in g:
        if k != 'log_time':
            assert np.array_equal(g[k], rec2.guard[k]), k
    # the live verdicts are the offline guard's on the same samples
    _, offline = _run_guard(loop, g['j'].size)
    assert [int(v) for v in g['level']] == [('OK', 'WARN', 'ALARM').index(r.level)
                                            for r in offline]
    np.testing.assert_allclose(g['margin'], [r.margin for r in offline], rtol=1e-12)
    t_cross = _crossing(loop, 40.0, 80.0)
    first_warn = g['t'][np.argmax(g['level'] >= 1)]
    first_alarm = g['t'][np.argmax(g['level'] >= 2)]
    assert first_warn < t_cross <= first_alarm <= t_cross + 2 * loop.period
    # and hybrid analyze reports the same events
    ev = analyze(rec)['guard']
    assert (ev['first_warn_t'], ev['first_alarm_t']) == (first_warn, first_alarm)
    assert ev['stop_t'] is None and ev['fallback_t'] is None
    assert ev['verdicts'] == g['j'].size and sum(ev['levels'].values()) == g['j'].size


@pytest.mark.integration
def test_guarded_wall_run_at_a_safe_rate_raises_nothing(tmp_path):
    base = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    loop = base.with_samples_per_cycle(1.5 * stability_limit(base).samples_per_cycle)
    # time scale 1 (T = 0.3 s of wall time) rides out the machine's stalls of up to 0.2 s
    s, rec = _guarded(tmp_path, 'w.mcap', loop, clock='wall', cycles=2.0, fine_steps=10,
                      time_scale=1.0)
    assert s['outcome'] == 'done'
    assert rec.guard['j'].size == rec.output['j'].size > 20
    assert np.all(rec.guard['level'] == 0), rec.guard['level']
    # realised timing was used: the period is the measured one, not exactly T
    assert np.all(np.abs(rec.guard['period'] / loop.period - 1) < 0.2)


@pytest.mark.integration
def test_stop_policy_ends_the_run_cleanly_at_the_first_alarm(tmp_path):
    loop = LoopConfig.make(samples_per_cycle=16, compensator='quadratic', schedule=HELICOPTER)
    run = RunConfig(loop=loop, clock='lockstep', cycles=20.0, fine_steps=5, guard='stop')
    s = run_loop(run, str(tmp_path / 'stop.mcap'))      # verified: the recording is whole
    assert s['outcome'] == 'guard_stop' and 'overload_at' not in s
    rec = read_recording(s['file'])
    g = rec.guard
    alarm = int(np.argmax(g['level'] >= 2))
    assert g['level'][alarm] == 2 and alarm == g['j'].size - 1   # it stops at the first ALARM
    assert rec.output['j'].size == alarm + 1
    ev = analyze(rec)['guard']
    assert ev['first_alarm_t'] == g['t'][alarm]
    assert ev['stop_t'] == pytest.approx(loop.sample_time(alarm + 1), abs=1e-12)


@pytest.mark.integration
def test_stop_policy_in_a_wall_run(tmp_path):
    # unstable from the start (quadratic at 16 samples/cycle on M_Q = -1): the model's ALARM
    # comes with the first sample, and the wall-clock run ends soon after, cleanly
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=16, compensator='quadratic')
    run = RunConfig(loop=loop, clock='wall', cycles=4.0, fine_steps=10, time_scale=4.0,
                    guard='stop')
    s = run_loop(run, str(tmp_path / 'ws.mcap'))
    assert s['outcome'] == 'guard_stop'
    rec = read_recording(s['file'])
    assert rec.guard['level'][0] == 2
    assert guard_events(rec)['stop_t'] < run.t_end / 2     # (too short for analyze's fit)
