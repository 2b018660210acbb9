"""
The paper's stability-limit and accuracy figures (docs/model.md, 'headline figures').

The paper reads them off hand-drawn loci, so each is checked to about the paper's own
resolution: case III's limit in [13.0, 14.5] (the paper's "13"; the exact model gives
13.93) with its crossing frequency within 0.15 rad/s of 2.7, case IV's limits within
1 sample/cycle, unity damping within 1.5 of 25, and the accuracy bounds (read off plots)
within 15 %.
"""

from compensators import accuracy_bound, LoopConfig, stability_limit
import pytest


def lim(mq, comp):
    return stability_limit(LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp))


def test_case3_heavy_damping_13_samples_2p7_rad():
    r = lim(-1.0, 'linear')
    assert 13.0 <= r.samples_per_cycle <= 14.5
    assert r.frequency == pytest.approx(2.7, abs=0.15)


@pytest.mark.parametrize('mq,paper', [(-0.2, 10.0), (-1.0, 28.0)])
def test_case4_limits(mq, paper):
    assert lim(mq, 'quadratic').samples_per_cycle == pytest.approx(paper, abs=1.0)


def test_unity_damping_linear_about_25():
    assert lim(-2.0, 'linear').samples_per_cycle == pytest.approx(25.0, abs=1.5)


def test_limit_is_a_sign_change_of_stability():
    # just above the limit stable, just below unstable (largest |z| crosses 1)
    from compensators import roots
    n = lim(-1.0, 'linear').samples_per_cycle
    above = LoopConfig.make(-1.0, -1.0, samples_per_cycle=n + 0.02, compensator='linear')
    below = LoopConfig.make(-1.0, -1.0, samples_per_cycle=n - 0.02, compensator='linear')
    assert roots(above).stable and not roots(below).stable


def test_no_delay_is_stable_over_the_range_for_corrected_exact_model():
    r = lim(-1.0, 'corrected')
    assert r.samples_per_cycle is None and not r.unstable_everywhere


@pytest.mark.parametrize('mq,comp,paper', [(-0.2, 'ideal', 160), (-1.0, 'ideal', 21),
                                           (-0.2, 'delay', 520), (-1.0, 'delay', 64)])
def test_accuracy_bounds_near_paper(mq, comp, paper):
    # approximate figures in the paper (hand plots): within 15 %
    cfg = LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp)
    assert accuracy_bound(cfg).samples_per_cycle == pytest.approx(paper, rel=0.15)
