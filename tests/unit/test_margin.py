"""
The delay margin (``compensators.rates.delay_margin``, ``hybrid margin``).

Independent references: the reference simulation (``compensators.sim.simulate``, step objects,
no eigenvalues) of the loop with the extra delay and the design kept, whose envelope decays
just below the margin and grows just above it; the identity that an undelayed loop (``ideal``)
has exactly one period more margin than the same plain loop delayed by one period (``delay``).
"""

import json

from compensators import LoopConfig, roots
from compensators.rates import delay_margin
from compensators.sim import simulate
import numpy as np
import pytest

COMPS = ['delay', 'linear', 'miura-iwata', 'foh', 'input', 'munroe:taps=4,degree=1',
         'corrected:mq=0,ma=-0.5']


def _growth(cfg, n=1500):
    tr = simulate(cfg, n)
    a = np.abs(tr.alpha)
    return a[-200:].max() / a[n // 2 - 200:n // 2].max()


@pytest.mark.parametrize('comp', COMPS)
def test_the_margin_is_where_the_simulated_loop_turns_unstable(comp):
    cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator=comp)
    m = delay_margin(cfg)
    assert m.nominal_stable and m.extra_delay_over_t is not None
    x = m.extra_delay_over_t
    assert m.extra_delay_s == pytest.approx(x * cfg.period, rel=1e-12)
    below = cfg.with_design_pinned(cfg.tau_over_t + x - 0.02)
    above = cfg.with_design_pinned(cfg.tau_over_t + x + 0.02)
    assert roots(below).stable and not roots(above).stable
    assert _growth(below) < 1.0 < _growth(above)


def test_ideal_has_one_period_more_than_delay():
    for mq in (-0.5, -1.0):
        ideal = delay_margin(LoopConfig.make(mq, -1.0, samples_per_cycle=25, compensator='ideal'))
        late = delay_margin(LoopConfig.make(mq, -1.0, samples_per_cycle=25, compensator='delay'))
        assert ideal.extra_delay_over_t == pytest.approx(late.extra_delay_over_t + 1.0, abs=1e-4)
        assert ideal.frequency == pytest.approx(late.frequency, rel=1e-3)


@pytest.mark.parametrize('comp', ['ideal', 'delay', 'linear', 'quadratic', 'miura-iwata', 'foh',
                                  'input', 'corrected', 'munroe:taps=3,degree=1'])
def test_the_pinned_design_at_the_nominal_delay_is_the_loop_itself(comp):
    cfg = LoopConfig.make(-0.6, -1.0, samples_per_cycle=18, compensator=comp)
    pinned = cfg.with_design_pinned(cfg.tau_over_t)
    np.testing.assert_allclose(np.sort_complex(roots(pinned).z), np.sort_complex(roots(cfg).z),
                               rtol=1e-10, atol=1e-12)
    # and its design does not follow a longer delay, while the named compensator's would
    longer = cfg.with_design_pinned(cfg.tau_over_t + 0.5)
    assert longer.coeffs.tolist() == cfg.coeffs.tolist()
    if cfg.compensator.kind in ('miura-iwata', 'input'):
        assert longer.k_comp == pytest.approx(cfg.k_comp, rel=1e-15)
        assert LoopConfig.make(-0.6, -1.0, samples_per_cycle=18, compensator=comp,
                               tau_over_t=1.5).k_comp > cfg.k_comp


def test_input_compensation_loses_stability_where_the_delay_reaches_a_whole_period():
    # the value held at the sample instant changes from y_{j-d-1} to y_{j-d-2} when the
    # release reaches the sample instant: a jump, not a crossing, seen by the simulation too
    cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='input')
    m = delay_margin(cfg)
    assert m.extra_delay_over_t == pytest.approx(2.0, abs=1e-4)
    assert _growth(cfg.with_design_pinned(2.999)) < 1.0 < _growth(cfg.with_design_pinned(3.0))


def test_unstable_or_never_unstable():
    unstable = delay_margin(LoopConfig.make(-1.0, -1.0, samples_per_cycle=16,
                                            compensator='quadratic'))
    assert not unstable.nominal_stable and unstable.extra_delay_over_t == 0.0
    robust = delay_margin(LoopConfig.make(-1.0, -1.0, samples_per_cycle=20,
                                          compensator='corrected'))
    assert robust.nominal_stable and robust.extra_delay_over_t is None
    assert robust.extra_delay_s is None


def test_margin_command_json(hybrid_main):
    p = hybrid_main('margin', '--mq', '-1', '-N', '20', '-c', 'linear', '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d['extra_delay_over_t'] == pytest.approx(1.5807, abs=1e-3)
    assert d['extra_delay_s'] == pytest.approx(d['extra_delay_over_t'] * d['period'])
    p = hybrid_main('margin', '--mq', '-1', '-N', '20', '--all', '--json')
    rows = json.loads(p.stdout)['margins']
    by = {r['compensator']: r for r in rows}
    assert by['quadratic']['extra_delay_over_t'] == 0.0 and not by['quadratic']['nominal_stable']
    assert by['corrected:mq=-1.0,ma=-1.0']['extra_delay_over_t'] is None
    bad = hybrid_main('margin', '--mq', '-1')
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
