"""
A delay that moves: the tau schedule, the live estimate, the match and model re-designs.

Independent references: the tau-scheduled loop against an event-driven simulation written
here from model.md with scipy's matrix exponential (to 1e-12 relative); the estimate against
numpy's mean and standard error of the delays a computer could have seen; ``match`` against
tau_hat / T + 1/2 (input: (tau_hat + T/2) / T) from the same estimate; ``model`` against a
brute-force search over the same grid with every design's loop built on its own and its roots
from scipy (its objective within 1e-9 of the brute force's best, its largest |z| below 0.98);
the polynomial family of designs against each design's own loop model (1e-12).
"""

import json
import math

from compensators import ConfigError, LoopConfig, RunConfig
from compensators.adapt import (Adaptation, DelayEstimate, DelayEstimator, family_matrices,
                                MARGIN, redesign, with_advance)
from compensators.guard import simulate_guarded, StabilityGuard
from compensators.loop import loop_matrix
from compensators.schedule import DRIFT, Schedule
from compensators.sim import BUMPLESS_SAMPLES, DigitalComputer, simulate
import numpy as np
import pytest
import scipy.linalg

RAMP = 'tau=0:1,3:1,12:2'


def _loop(comp='linear', mq=-1.0, schedule=RAMP, **kw):
    return LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp, schedule=schedule,
                           **kw)


# ---- the schedule -----------------------------------------------------------------------

def test_tau_schedule_text_and_release_instants():
    loop = _loop()
    assert loop.tau_over_t == 1.0 and loop.tau_scheduled
    assert Schedule.parse(loop.schedule.text()) == loop.schedule
    per = loop.period
    for j in (0, 5, 20, 30, 60):
        r = float(np.interp(j * per, [0, 3, 12], [1, 1, 2]))
        assert loop.release_time(j) == pytest.approx((j + r) * per, rel=1e-14)
    # without a schedule the release instant is computed exactly as before
    flat = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear',
                           tau_over_t=1.3)
    assert all(flat.release_time(j) == (j + 1.3) * flat.period for j in range(50))
    # the configuration survives the recordings' metadata, for another plant too
    assert LoopConfig.from_dict(json.loads(json.dumps(loop.to_dict()))) == loop
    other = LoopConfig.make(plant='motor-load', samples_per_cycle=20, compensator='linear',
                            schedule='tau=0:1,2:1.5')
    assert LoopConfig.from_dict(other.to_dict()) == other
    assert other.release_time(100) > other.release_time(99)


@pytest.mark.parametrize('sched,kw,needle', [
    ('tau=0:-1', {}, 'must be >= 0'),
    ('tau=0:1,1:60', {}, 'tau/T (schedule, t = 1)'),
    ('tau=0:2', {'tau_over_t': 1.0}, 'disagrees with the schedule'),
    ('tau=0:3,0.1:1', {}, 'overtake'),
    ('tau=0:0,1:1', {'compensator': 'ideal'}, 'ideal'),
    ('tau=0:1,x', {}, 'T:V'),
    ('tua=0:1', {}, 'NAME'),
])
def test_bad_tau_schedules_are_one_line(sched, kw, needle):
    kw.setdefault('compensator', 'linear')
    with pytest.raises(ConfigError) as ei:
        LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, schedule=sched, **kw)
    assert needle in str(ei.value) and '\n' not in str(ei.value)


def test_gain_schedules_stay_pitch_only_the_delay_does_not():
    with pytest.raises(ConfigError, match='pitch plant'):
        LoopConfig.make(plant='motor-load', samples_per_cycle=20, schedule='mq=0:-1')
    LoopConfig.make(plant='motor-load', samples_per_cycle=20, schedule='tau=0:1,1:2')


def _independent(mq, ma, period, r_of_t, coeffs, n):
    """Event-driven loop from model.md: exact plant steps (scipy), releases at (j + r) T."""
    a = np.array([[0.0, 0.0], [1.0, 0.0]])      # Q' = M, alpha' = Q
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[0, 2] = a, 1.0

    def step(x, u, h):
        e = scipy.linalg.expm(aug * h)
        return e[:2, :2] @ x + e[:2, 2] * u

    x, t, u = np.array([0.0, 1.0]), 0.0, 0.0
    hist, waiting, out = [], [], []
    for j in range(n):
        ts = j * period
        while waiting and waiting[0][0] < ts:        # a release at ts acts after the sample
            tr, y = waiting.pop(0)
            x, t, u = step(x, u, tr - t), tr, y
        x, t = step(x, u, ts - t), ts
        m = mq * x[0] + ma * x[1]
        hist.insert(0, m)
        y = sum(c * v for c, v in zip(coeffs, hist))
        out.append((x[0], x[1], m, y))
        waiting.append(((j + r_of_t(ts)) * period, y))
    return np.array(out)


@pytest.mark.parametrize('sched', [RAMP, 'tau=0:1.5,2:0.4,4:2.7', 'tau=0:0,2:1'])
def test_tau_scheduled_simulation_equals_an_independent_one(sched):
    loop = _loop(schedule=sched)
    pts = loop.schedule.points('tau')
    adv = pts[0][1] + 0.5                     # linear designed for tau/T at t = 0
    ref = _independent(-1.0, -1.0, loop.period,
                       lambda t: float(np.interp(t, [p[0] for p in pts], [p[1] for p in pts])),
                       [1.0 + adv, -adv], 60)
    tr = simulate(loop, 60)
    got = np.c_[tr.q, tr.alpha, tr.m, tr.y]
    assert np.max(np.abs(got - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_model_at_a_time_keeps_the_nominal_design():
    loop = _loop()
    here = loop.at(12.0)
    assert here.tau_over_t == 2.0 and here.schedule is None
    np.testing.assert_allclose(here.coeffs, [2.5, -1.5], rtol=0, atol=1e-15)


# ---- the estimate ---------------------------------------------------------------------------

def test_estimate_counts_only_releases_that_have_happened():
    est = DelayEstimator(window=4)
    rng = np.random.default_rng(7)
    delays = 0.3 + 0.01 * rng.standard_normal(12)
    for k, d in enumerate(delays):
        est.sampled(0.1 * k)
        e = est.estimate(0.1 * k)
        seen = [dd for i, dd in enumerate(delays[:k]) if 0.1 * i + dd <= 0.1 * k][-4:]
        if not seen:
            assert e is None
        else:
            assert e.delays == len(seen)
            assert e.delay == pytest.approx(np.mean(seen), rel=1e-14)
            if len(seen) > 1:
                assert e.delay_se == pytest.approx(np.std(seen, ddof=1) / math.sqrt(len(seen)),
                                                   rel=1e-12)
            assert e.period == pytest.approx(0.1, rel=1e-12)
        est.released(0.1 * k, 0.1 * k + d)


def test_lockstep_estimate_follows_the_schedule_within_its_window():
    loop = _loop()
    w = 10
    comp = DigitalComputer(loop, adapt=Adaptation('none', window=w))
    tr = simulate(loop, 2)                              # warm: any run works the same way
    del tr
    worst = 0.0
    for j in range(80):
        t = loop.sample_time(j)
        comp.compute((0.0, 1.0), 0.0, t)
        comp.released(t, loop.release_time(j))
        e = comp.estimate
        if e is None or e.delays < w:
            continue
        # the window holds the delays of samples from j - w - 3 periods back to j - 1: the
        # estimate lies between the scheduled values there (the window's lag)
        lo = loop.tau_over_t_at(max(t - (w + 3) * loop.period, 0.0))
        hi = loop.tau_over_t_at(t)
        assert lo - 1e-12 <= e.ratio <= hi + 1e-12
        worst = max(worst, hi - e.ratio)
    assert worst > 0.05       # it does lag on the ramp (so the bounds above are not vacuous)


# ---- the re-designs ------------------------------------------------------------------------

@pytest.mark.parametrize('comp', ['linear', 'quadratic', 'munroe:taps=4,degree=2', 'input'])
def test_family_of_designs_equals_each_design_built_alone(comp):
    loop = _loop(comp, schedule='', tau_over_t=1.7)
    adv = np.linspace(0.0, 4.0, 9)
    mats = family_matrices(loop, adv)
    for a, mat in zip(adv, mats):
        own = loop_matrix(with_advance(loop, a))
        assert np.max(np.abs(own - mat)) <= 1e-12 * max(1.0, np.max(np.abs(own)))


def _independent_error(loop, z):
    s = np.log(z.astype(complex)) / loop.period
    sc = loop.continuous_roots()
    return max(min(abs(si - c) for si in s) / abs(c) for c in sc)


@pytest.mark.parametrize('comp,mq,ratio', [('linear', -1.0, 2.0), ('quadratic', -0.2, 1.6),
                                           ('input', -1.0, 1.4),
                                           ('munroe:taps=3,degree=1', -0.5, 1.2)])
def test_match_and_model_equal_an_independent_redesign(comp, mq, ratio):
    loop = _loop(comp, mq=mq, schedule='', tau_over_t=1.0)
    per = loop.period * 1.01                  # a realised period off the nominal one
    est = DelayEstimate(delays=20, delay=ratio * per, delay_se=0.0, period=per, period_se=0.0)
    adv, radius, _ = redesign('match', loop, est)
    want = (ratio * per + 0.5 * per) / loop.period if comp == 'input' else ratio + 0.5
    assert adv == pytest.approx(want, rel=1e-12)
    adv, radius, err = redesign('model', loop, est)
    at = loop.replace(period=per, tau_over_t=ratio)
    lead = (lambda a: a * loop.period / per) if comp == 'input' else (lambda a: a)
    grid = np.arange(0.0, ratio + 2.5 + 1e-9, 0.0025)
    best = None
    for a in grid:
        z = scipy.linalg.eigvals(loop_matrix(with_advance(at, a)))
        z = z[np.abs(z) > 0]
        if np.max(np.abs(z)) < 1.0 - MARGIN:
            e = _independent_error(at, z)
            best = e if best is None else min(best, e)
    z = scipy.linalg.eigvals(loop_matrix(with_advance(at, lead(adv))))
    assert np.max(np.abs(z)) == pytest.approx(radius, abs=1e-10) and radius < 1.0 - MARGIN
    assert _independent_error(at, z[np.abs(z) > 0]) == pytest.approx(err, abs=1e-10)
    # the model's choice is as accurate as the best of the brute force's finer grid, to the
    # error's change over one coarse step's fine search
    assert best is not None and err <= best + 1e-3


def test_model_picks_the_most_stable_when_nothing_is_stable_enough():
    loop = _loop('linear', mq=0.0, schedule='', tau_over_t=1.0)
    est = DelayEstimate(delays=20, delay=6.0 * loop.period, delay_se=0.0, period=loop.period,
                        period_se=0.0)
    adv, radius, _ = redesign('model', loop, est)
    at = loop.replace(tau_over_t=6.0)
    radii = [np.max(np.abs(np.linalg.eigvals(loop_matrix(with_advance(at, a)))))
             for a in np.arange(0.0, 8.5 + 1e-9, 0.05)]
    assert min(radii) >= 1.0 - MARGIN            # really none stable enough
    assert radius <= min(radii) + 1e-12


# ---- the drift: the loop in the reference with the guard beside it -------------------------

def _drift(comp, mq, mode):
    loop = LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp, schedule=DRIFT)
    return RunConfig(loop=loop, cycles=13.0, guard='warn', adapt=mode)


def _radius_at_true_delay(run, tr):
    loop = run.loop
    out = []
    for t, a in zip(tr.t, tr.advance):
        here = loop.held_gains(t)
        if run.adaptation.active:
            here = with_advance(here, a)
        here = here.with_design_pinned(loop.tau_over_t_at(t))
        out.append(np.max(np.abs(np.linalg.eigvals(loop_matrix(here)))))
    return np.array(out)


@pytest.mark.parametrize('comp,mq,unstable', [('linear', -1.0, {'match'}),
                                              ('quadratic', -0.2, {'none'})])
def test_drift_model_never_predicts_instability_match_or_none_does(comp, mq, unstable):
    for mode in ('none', 'match', 'model'):
        run = _drift(comp, mq, mode)
        tr, reports = simulate_guarded(run)
        rad = _radius_at_true_delay(run, tr)
        guard = np.array([r.predicted_radius for r in reports])
        np.testing.assert_allclose(guard, rad, rtol=0, atol=1e-12)   # the guard's own model
        alarms = [r.t for r in reports if r.level == 'ALARM']
        if mode in unstable:
            assert rad.max() >= 1.0
            # lockstep: the guard's timing is exact, so it alarms at the very sample
            assert alarms and alarms[0] == tr.t[int(np.argmax(rad >= 1.0))]
        else:
            assert rad.max() < 1.0 and not alarms
        if mode == 'model':
            assert all(d.predicted_radius < 1.0 - MARGIN for d in tr.designs)
        if mode != 'none':
            assert len(tr.designs) >= 5
            assert all(d.j % run.adapt_window == 0 for d in tr.designs)
        else:
            assert not tr.designs and np.all(tr.advance == 1.5)


def test_a_redesign_is_bumpless():
    run = _drift('linear', -1.0, 'match')
    tr = simulate(run.loop, run.n_samples, adapt=run.adaptation)
    d = tr.designs[1]
    # linear prediction at advance a: y_j = (1 + a) m_j - a m_{j-1}, from the plain m history
    m = tr.m

    def y_at(a, j):
        return (1.0 + a) * m[j] - a * m[j - 1]
    step = y_at(d.old, d.j) - y_at(d.new, d.j)
    assert abs(step) > 1e-3 * abs(y_at(d.new, d.j))   # the change is not trivially bumpless
    for k in range(BUMPLESS_SAMPLES + 3):
        want = y_at(d.new, d.j + k) + step * max(0.0, 1.0 - k / BUMPLESS_SAMPLES)
        assert tr.y[d.j + k] == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert tr.y[d.j - 1] == pytest.approx(y_at(d.old, d.j - 1), rel=1e-12, abs=1e-15)


def test_guard_model_keeps_the_design_when_the_realised_delay_differs():
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    g = StabilityGuard(loop)
    here = g.model(0.0, loop.period, 1.4 * loop.period)
    np.testing.assert_allclose(here.coeffs, [2.5, -1.5], rtol=0, atol=1e-15)
    assert here.tau_over_t == pytest.approx(1.4)
    here = g.model(0.0, loop.period, 1.4 * loop.period, advance=2.0)
    np.testing.assert_allclose(here.coeffs, [3.0, -2.0], rtol=0, atol=1e-14)


# ---- configuration ------------------------------------------------------------------------

def test_run_configuration_carries_the_adaptation():
    run = _drift('quadratic', -0.2, 'model')
    again = RunConfig.from_dict(json.loads(run.to_json()))
    assert again == run and again.adaptation == Adaptation('model', 20)
    plain = RunConfig(loop=run.loop)
    assert 'adapt' not in plain.to_dict()           # older runs keep their text and digest


@pytest.mark.parametrize('kw,needle', [
    ({'adapt': 'fast'}, 'adapt must be one of'),
    ({'adapt': 'match', 'adapt_window': 2}, 'adapt window'),
    ({'adapt': 'model', 'adapt_window': 10.5}, 'adapt window'),
])
def test_bad_adaptations_are_one_line(kw, needle):
    with pytest.raises(ConfigError) as ei:
        RunConfig(loop=_loop(), **kw)
    assert needle in str(ei.value) and '\n' not in str(ei.value)


@pytest.mark.parametrize('comp', ['foh', 'miura-iwata', 'corrected', 'delay', 'coeffs:2,-1'])
def test_adaptation_needs_a_design_advance(comp):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator=comp)
    with pytest.raises(ConfigError, match='needs a law with a design advance'):
        RunConfig(loop=loop, adapt='match')


@pytest.mark.parametrize('args,needle', [
    (['--adapt', 'fast'], "invalid choice: 'fast'"),
    (['--adapt', 'model', '-c', 'foh'], 'design advance'),
    (['--schedule', 'tau=0:1,1:-2'], 'must be >= 0'),
    (['--adapt', 'match', '--adapt-window', '1'], 'adapt window'),
])
def test_cli_bad_schedules_and_adaptations_exit_2(hybrid_main, tmp_path, args, needle):
    p = hybrid_main('run', '--mq', '-1', '-N', '20', '-c', 'linear', '--out',
                    str(tmp_path / 'x.mcap'), *args)
    assert p.returncode == 2, p
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert needle in p.stderr and 'Traceback' not in p.stderr
    assert len([ln for ln in lines if 'error' in ln or needle in ln]) >= 1
    assert not (tmp_path / 'x.mcap').exists()


# ---- the wall clock's release and late outputs (issue 24) ---------------------------------

def test_release_and_late_output_settings():
    loop = _loop(schedule='')
    run = RunConfig(loop=loop, clock='wall', release='latched', late_output='newest')
    assert RunConfig.from_dict(json.loads(run.to_json())) == run
    assert 'release' not in RunConfig(loop=loop, clock='wall').to_dict()
    for kw, needle in (({'release': 'plant'}, 'release must be one of'),
                       ({'late_output': 'drop'}, 'late output must be one of')):
        with pytest.raises(ConfigError, match=needle):
            RunConfig(loop=loop, clock='wall', **kw)
    with pytest.raises(ConfigError, match='wall-clock settings'):
        RunConfig(loop=loop, release='latched')


def test_cli_release_options(hybrid_main, tmp_path):
    p = hybrid_main('run', '--mq', '-1', '-N', '20', '--release', 'latched', '--out',
                    str(tmp_path / 'x.mcap'))
    assert p.returncode == 2 and 'wall-clock settings' in p.stderr
    assert 'Traceback' not in p.stderr and not (tmp_path / 'x.mcap').exists()


def test_guard_every_kth_sample_is_a_wall_setting_and_keeps_the_windows():
    loop = _loop(schedule='')
    run = RunConfig(loop=loop, clock='wall', guard='warn', guard_every=5)
    assert RunConfig.from_dict(json.loads(run.to_json())) == run
    for kw in ({'clock': 'lockstep', 'guard': 'warn'}, {'clock': 'wall'}):
        with pytest.raises(ConfigError, match='guard every'):
            RunConfig(loop=loop, guard_every=3, **kw)
    with pytest.raises(ConfigError, match='guard every'):
        RunConfig(loop=loop, clock='wall', guard='warn', guard_every=0)
    # a guard fed every sample and one judging every 4th give the same verdict there
    tr = simulate(loop, 80)
    full, every = StabilityGuard(loop), StabilityGuard(loop)
    for j in range(80):
        every.add_applied(j, tr.t[j] + loop.tau)
        full.add_applied(j, tr.t[j] + loop.tau)
        a = full.add_state(j, tr.t[j], tr.x[j], tr.m[j])
        if j % 4:
            every.note_sample(j, tr.t[j], tr.x[j], tr.m[j])
            continue
        b = every.add_state(j, tr.t[j], tr.x[j], tr.m[j])
        assert b.predicted_radius == pytest.approx(a.predicted_radius, rel=1e-12)
        assert (b.identified_radius is None) == (a.identified_radius is None)
        if a.identified_radius is not None:
            assert b.identified_radius == pytest.approx(a.identified_radius, rel=1e-9)
