"""
The exact discrete loop model.

* For tau = T and a filter, the loop's characteristic polynomial equals the paper's
  (z-1)^2 z^3 - (a0 z^3 + a1 z^2 + a2 z + a3)(gamma z - xi) (docs/model.md), up to the
  structural factor z^p.  Tolerance 1e-11 absolute on the coefficients (1e-12 for the
  delay-free polynomial).
* For every compensator and several tau, the sampled trajectory of the loop matrix
  equals an independent RK4 fine simulation of the continuous plant with its held input
  (tests/reference_sim.py, 64 RK4 steps per period: truncation error ~1e-9, so the
  tolerance is 1e-7 relative to the trajectory's largest value), and the growth rate
  of that independent trajectory matches the largest root's modulus.
"""

from cases import LOOP_LAWS
from compensators import loop_matrix, LoopConfig, roots
from compensators.sim import iterate_loop, simulate
import numpy as np
import pytest
from reference_sim import simulate_rk4


def paper_poly(a, t, mq, ma):
    a0, a1, a2, a3 = (list(a) + [0, 0, 0, 0])[:4]
    g = t * (mq + ma * t / 2)
    x = t * (mq - ma * t / 2)
    return np.array([1.0, -a0 * g - 2, -a1 * g + a0 * x + 1, -a2 * g + a1 * x,
                     -a3 * g + a2 * x, a3 * x])


@pytest.mark.parametrize('comp,a', [('delay', [0, 1]), ('linear', [0, 2.5, -1.5]),
                                    ('quadratic', [0, 4.375, -5.25, 1.875]),
                                    ('coeffs:0.5,0.3,0.2', [0, 0.5, 0.3, 0.2])])
@pytest.mark.parametrize('mq', [-0.2, -1.0, -2.0])
@pytest.mark.parametrize('n', [3.0, 8.0, 13.0, 40.0, 300.0])
def test_paper_polynomial(comp, a, mq, n):
    cfg = LoopConfig.make(mq, -1.0, samples_per_cycle=n, compensator=comp, tau_over_t=1.0)
    ours = np.poly(loop_matrix(cfg))
    ours = np.concatenate([ours, np.zeros(6 - ours.size)])   # times z^(5 - order)
    np.testing.assert_allclose(ours, paper_poly(a, cfg.period, mq, -1.0), rtol=0, atol=1e-11)


def test_ideal_case_is_second_order_with_a0():
    cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=12, compensator='ideal')
    ours = np.poly(loop_matrix(cfg))
    ref = paper_poly([1, 0, 0, 0], cfg.period, -1.0, -1.0)
    np.testing.assert_allclose(np.concatenate([ours, [0, 0, 0]]), ref, atol=1e-12)


CASES = LOOP_LAWS


def _rk4(cfg, n):
    comp = cfg.compensator
    return simulate_rk4(cfg.mq, cfg.ma, cfg.period, cfg.tau, comp.kind, list(cfg.coeffs), n,
                        mq_hat=comp.mq_hat or 0.0, ma_hat=comp.ma_hat or 0.0,
                        q0=cfg.q0, alpha0=cfg.alpha0)


@pytest.mark.parametrize('comp', CASES)
@pytest.mark.parametrize('tau', [0.0, 0.4, 1.0, 2.3])
def test_discrete_model_matches_fine_simulation(comp, tau):
    if comp == 'ideal' and tau != 0:
        pytest.skip('ideal has no delay')
    cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=15, compensator=comp, tau_over_t=tau)
    n = 60
    ref = _rk4(cfg, n)
    it = iterate_loop(cfg, n)[:, :2]
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(it - ref)) <= 1e-7 * scale
    ev = simulate(cfg, n)
    assert np.max(np.abs(np.c_[ev.q, ev.alpha] - ref)) <= 1e-7 * scale


def _growth_per_sample(x, a, b, w):
    r1 = np.sqrt(np.mean(np.sum(x[a:a + w] ** 2, axis=1)))
    r2 = np.sqrt(np.mean(np.sum(x[b:b + w] ** 2, axis=1)))
    return np.log(r2 / r1) / (b - a)


@pytest.mark.parametrize('comp,mq,n', [('linear', -1.0, 10.0), ('quadratic', -1.0, 20.0),
                                       ('delay', -0.2, 30.0), ('miura-iwata', -1.0, 12.0),
                                       ('input', -2.0, 20.0), ('foh', -1.0, 9.0),
                                       ('corrected:mq=-0.3,ma=-0.6', -1.0, 6.0),
                                       ('ideal', -1.0, 3.0), ('coeffs:1.8,-0.8', -1.0, 8.0),
                                       ('munroe:taps=4,degree=2', -1.0, 40.0)])
def test_growth_rate_matches_largest_root(comp, mq, n):
    # growth of the independent trajectory over many samples vs ln(max |z|) per sample;
    # windows of one oscillation period average out the phase (tolerance 3 %).
    cfg = LoopConfig.make(mq, -1.0, samples_per_cycle=n, compensator=comp)
    r = roots(cfg)
    zmax = r.z[np.argmax(np.abs(r.z))]
    per = 2 * np.pi / max(abs(np.angle(zmax)), 1e-3)
    w = int(min(max(round(per * 3), 6), 40))
    x = _rk4(cfg, 400)
    g = _growth_per_sample(x, 150, 300, w)
    assert g == pytest.approx(np.log(r.spectral_radius), rel=0.03, abs=2e-4)


def test_principal_roots_continue_the_continuous_ones():
    # at 1000 samples/cycle the principal pair is within 1 % of the continuous roots
    for comp in CASES:
        cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=1000, compensator=comp)
        r = roots(cfg)
        assert r.principal.sum() == 2
        sc = np.sort_complex(cfg.continuous_roots())
        sp = np.sort_complex(r.s[r.principal])
        np.testing.assert_allclose(sp, sc, rtol=0.01, atol=0.01)


def test_corrected_with_exact_model_is_continuous():
    # model.md: with M_hat = M the loop is exactly continuous: the samples equal the ideal
    from compensators.sim import ideal_solution
    cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=6, compensator='corrected', tau_over_t=1.0)
    tr = simulate(cfg, 30)
    ideal = ideal_solution(cfg, tr.t)
    np.testing.assert_allclose(np.c_[tr.q, tr.alpha], ideal, atol=1e-12)


@pytest.mark.parametrize('tau_over_t', [12.0, 40.0])
def test_roots_of_a_long_delay_are_found_in_bounded_memory(tau_over_t, monkeypatch):
    # A delay of tau/T samples adds as many roots; the pair tracker once tabulated s**4
    # choices per step and needed 5 GB at tau/T = 32.  The step-by-step walk must pick the
    # same pair as the table (same sums, same first minimum), and the roots must be the loop
    # matrix's eigenvalues (numpy's eig on loop_matrix, independent of the batched solver).
    from compensators import rates
    cfg = LoopConfig.make(-1.0, -25.0, samples_per_cycle=20, compensator='delay',
                          tau_over_t=tau_over_t)
    r = roots(cfg)
    ev = np.linalg.eigvals(loop_matrix(cfg))
    assert r.z.size == ev.size > tau_over_t
    assert r.spectral_radius == pytest.approx(np.abs(ev).max(), rel=1e-9)
    assert r.principal.sum() == 2
    if tau_over_t < 20:            # small enough to tabulate: both ways, the same pair
        monkeypatch.setattr(rates, '_TRACK_TABLE_ROOTS', r.z.size)
        tab = roots(cfg)
        np.testing.assert_array_equal(tab.principal, r.principal)
