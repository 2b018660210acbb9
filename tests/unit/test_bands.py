"""
Unstable bands of sample rate (``compensators.rates.unstable_bands``, ``hybrid limit``).

The check is direct: the largest |z| of the loop matrix at the middle of every band is >= 1
and at the middle of every gap between bands < 1, and the top of the first band is the
stability limit (both bisected to 0.005 samples/cycle, so they agree to 0.01).
"""

import json

from compensators import LoopConfig, stability_limit, unstable_bands
from compensators.loop import eigenvalues
import numpy as np
import pytest


def _radius(cfg, n):
    t = 2 * np.pi / (cfg.wn * n)
    return float(np.nanmax(np.abs(eigenvalues(cfg, np.array([t]))[0])))


@pytest.mark.parametrize('plant,comp,tau,kw', [
    ('pitch', 'linear', 1.0, {'mq': -1.0}),
    ('motor-load', 'delay', 2.0, {}),
    ('motor-load', 'linear', 0.5, {}),
])
def test_bands_are_where_the_loop_is_unstable(plant, comp, tau, kw):
    cfg = LoopConfig.make(plant=plant, compensator=comp, tau_over_t=tau, samples_per_cycle=10,
                          **kw)
    bands = unstable_bands(cfg)
    assert bands, 'a loop with a limit has a band'
    assert abs(bands[0][1] - stability_limit(cfg).samples_per_cycle) < 0.01
    for lo, hi in bands:
        assert lo < hi and _radius(cfg, 0.5 * (lo + hi)) >= 1.0
    for (lo, _), (_, hi) in zip(bands, bands[1:]):
        assert hi < lo and _radius(cfg, 0.5 * (lo + hi)) < 1.0
    if plant == 'pitch':
        assert bands == [(2.0, pytest.approx(13.925, abs=0.01))]
    else:
        assert len(bands) > 1            # the 28 Hz shaft resonance aliases in and out


def test_limit_states_a_band_that_ends(hybrid_main):
    p = hybrid_main('limit', '--plant', 'motor-load', '-c', 'delay', '--tau-over-t', '2')
    assert p.returncode == 0, p.stderr
    assert 'not unstable at every lower rate: unstable in 88.05-289.48, ' in p.stdout
    q = hybrid_main('limit', '--mq', '-1', '-c', 'linear', '--json')
    d = json.loads(q.stdout)
    assert d['unstable_bands'][0][0] == 2.0 and abs(d['unstable_bands'][0][1] - 13.925) < 0.01


def test_the_sweep_figure_window_holds_any_plant_roots():
    # the sweep figure's s-plane was fixed to the pitch plant's (-6..2 x 0..9): a plant with
    # roots at 22 rad/s and -100 1/s drew an empty panel
    from hybrid_tools.figures import _s_window
    (x0, x1), (y0, y1) = _s_window([[[-100.0, 0.0], [0.5, 22.0]], [[0.4, 21.9]]])
    assert x0 < -100.0 and x1 > 0.5 and y0 == 0.0 and y1 > 22.0
    (x0, x1), (y0, y1) = _s_window([[[-0.02, 0.01]]])          # a slow plant: not swamped
    assert -1.0 < x0 < -0.02 and 0.01 < y1 < 1.0
