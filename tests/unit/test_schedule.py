"""
Gain schedules: M_Q(t), M_alpha(t) piecewise linear in problem time (issue 9, part 1).

Independent reference: iterating, sample by sample, the exact loop matrix of the gains of
each sample instant (``loop_model(cfg.at(j T))``, compensators/loop.py) instead of the
event-by-event simulation (compensators/sim.py); the two must agree to 1e-9 relative to
the trajectory's largest value.  Hand-worked values for the interpolation.  Integration:
a lockstep run with a schedule equals the reference simulation to 1e-9 for every
compensator, and the schedule travels through the recording's metadata.
"""

from cases import SCHEDULED
from compensators import ConfigError, LoopConfig
from compensators.loop import loop_model
from compensators.schedule import Schedule
from compensators.sim import simulate
import numpy as np
import pytest

RISE = 'mq=0:-0.2,3:-0.2,8:-1.0;ma=0:-1,6:-1.5'
CASES = SCHEDULED


def test_values_and_text():
    s = Schedule.parse('mq=0:-0.2, 40:-0.2, 80:-1.0 ; ma=10:-1,20:-3')
    assert s.names == ('mq', 'ma')
    assert s.value('mq', 0) == -0.2 and s.value('mq', 40) == -0.2
    assert s.value('mq', 60) == pytest.approx(-0.6) and s.value('mq', 500) == -1.0
    assert s.value('ma', 0) == -1 and s.value('ma', 15) == pytest.approx(-2.0)
    assert s.value('ma', 25) == -3 and s.value('xx', 1.0, 7.0) == 7.0
    assert Schedule.parse(s.text()) == s and Schedule.parse('  ') is None


@pytest.mark.parametrize('text,needle', [
    ('mq=0:-0.2,40:-0.2,30:-1', 'times must increase'),
    ('mq=0:-0.2,0:-1', 'times must increase'),
    ('mq=-1:-0.2', '>= 0'),
    ('mq=0:-0.2,10:0.5', 'mq (M_Q) (schedule, t = 10) must be <= 0'),
    ('mq=0:-0.2,10:-5000', 'mq (M_Q) (schedule, t = 10)'),
    ('mq=0:-1;ma=0:-1,5:0', 'ma (M_alpha) (schedule, t = 5) must be < 0'),
    ('mq=0:nan', 'finite'), ('mq=0:-1,2', 'T:V'), ('kq=0:1', 'NAME'), ('mq', 'NAME'),
    ('mq=0:-1;mq=1:-1', 'twice')])
def test_bad_schedules_are_one_line(text, needle):
    with pytest.raises(ConfigError) as ei:
        LoopConfig.make(samples_per_cycle=16, schedule=text)
    assert needle in str(ei.value) and '\n' not in str(ei.value)


def test_gains_must_agree_with_the_schedule_at_zero():
    with pytest.raises(ConfigError, match='disagrees with the schedule'):
        LoopConfig.make(-1.0, samples_per_cycle=16, schedule='mq=0:-0.2,5:-1')
    cfg = LoopConfig.make(samples_per_cycle=16, schedule='mq=0:-0.2,5:-1')
    assert (cfg.mq, cfg.ma) == (-0.2, -1.0)
    assert LoopConfig.from_dict(cfg.to_dict()) == cfg


def _iterate_per_sample(cfg, n):
    """(Q, alpha, m, y) from the loop matrix of each sample instant's gains."""
    s = loop_model(cfg.at(0.0)).initial_state(cfg)
    out = np.empty((n, 4))
    for j in range(n):
        lm = loop_model(cfg.at(cfg.sample_time(j)))
        out[j] = [*(lm.meas_rows[0] @ s), lm.m_row[0] @ s, lm.y_row[0] @ s]
        s = lm.matrix[0] @ s
    return out


@pytest.mark.parametrize('comp,tau', CASES)
def test_simulation_follows_the_schedule(comp, tau):
    cfg = LoopConfig.make(samples_per_cycle=16, compensator=comp, tau_over_t=tau, schedule=RISE)
    n = 40
    tr = simulate(cfg, n)
    ref = _iterate_per_sample(cfg, n)
    ours = np.c_[tr.q, tr.alpha, tr.m, tr.y]
    assert np.max(np.abs(ours - ref)) <= 1e-9 * np.max(np.abs(ref))
    # and the schedule matters: with the gains of t = 0 held, the samples after 3 s differ
    held = simulate(cfg.at(0.0), n)
    k = int(np.searchsorted(tr.t, 4.0))
    assert np.max(np.abs(held.alpha[k:] - tr.alpha[k:])) > 1e-6


def test_a_constant_schedule_is_no_schedule():
    plain = LoopConfig.make(-0.5, -1.0, samples_per_cycle=12, compensator='linear')
    flat = LoopConfig.make(samples_per_cycle=12, compensator='linear',
                           schedule='mq=0:-0.5,50:-0.5;ma=0:-1')
    a, b = simulate(plain, 60), simulate(flat, 60)
    for f in ('q', 'alpha', 'm', 'y'):
        assert np.array_equal(getattr(a, f), getattr(b, f))
