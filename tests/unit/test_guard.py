"""
The stability guard's judgement (compensators.guard), fed from the reference simulation.

Independent references: the margin against ``stability_limit`` (its own scan and bisection
over 2..1000 samples/cycle) to 2 %; the predicted crossing instant of a damping schedule
located by bisection on ``roots(loop.at(t)).stable``; trajectories from
``compensators.sim.simulate``.  Integration: the guard node in real runs (lockstep: part of
the barrier, deterministic, equal to the offline guard; wall: beside the loop).
"""

import json

from cases import GUARDED
from compensators import LoopConfig, roots, stability_limit
from compensators.guard import GuardSettings, StabilityGuard
from compensators.schedule import HELICOPTER
from guardtrace import crossing, run_guard
import numpy as np
import pytest

COMPENSATORS = GUARDED


def test_helicopter_warns_before_and_alarms_at_the_crossing():
    loop = LoopConfig.make(samples_per_cycle=16, compensator='quadratic', schedule=HELICOPTER)
    tr, reports = run_guard(loop, 16 * 20)
    t_cross = crossing(loop, 40.0, 80.0)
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
    _, reports = run_guard(loop, int(12 * n))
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


def test_a_realised_delay_beyond_every_model_is_an_alarm_not_a_crash():
    # a stalled 2 ms wall run realised 142 T of delay: the guard exited with "tau/T must be
    # in 0 .. 50" and the run failed; it now judges at the model's edge and says so
    from compensators.guard import TAU_OVER_T_MAX
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=200, compensator='delay')
    g = StabilityGuard(loop, GuardSettings(window=16))
    for j in range(40):
        tj = j * loop.period
        g.add_applied(j, tj + 142.0 * loop.period)
        r = g.add_sample(j, tj, 0.0, 1.0, -1.0)
    assert r.level == 'ALARM' and r.delay == pytest.approx(142.0 * loop.period, rel=1e-9)
    assert any('beyond the model range' in why for why in r.reasons), r.reasons
    edge = loop.with_design_pinned(TAU_OVER_T_MAX)
    assert r.predicted_radius == pytest.approx(roots(edge).spectral_radius, rel=1e-9)
