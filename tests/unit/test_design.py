"""
Munroe predictor design and filter frequency response.

Reference values: the paper's case III/IV coefficients (model.md table) and hand
derivations written out in each test.
"""

from compensators import frequency_response, munroe, noise_gain, nyquist_gain
import numpy as np
import pytest


def test_paper_linear_and_quadratic():
    # model.md: n=2, q=1, a=1.5 -> [2.5, -1.5]; n=3, q=2, a=1.5 -> [4.375, -5.25, 1.875]
    np.testing.assert_allclose(munroe(2, 1, 1.5), [2.5, -1.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(munroe(3, 2, 1.5), [4.375, -5.25, 1.875], rtol=0, atol=1e-12)


def test_single_tap_is_unity():
    np.testing.assert_allclose(munroe(1, 0, 3.7), [1.0], atol=1e-15)


def test_lagrange_cubic_by_hand():
    # 4 taps, degree 3, advance 1: extrapolating a cubic one step ahead from values at
    # 0, -1, -2, -3 gives the classical [4, -6, 4, -1] (binomial backward difference).
    np.testing.assert_allclose(munroe(4, 3, 1.0), [4, -6, 4, -1], atol=1e-12)


def test_least_norm_by_hand():
    # 3 taps, degree 1, advance a: constraints c0+c1+c2 = 1, -c1-2c2 = a.
    # Minimum norm: c = V^T (V V^T)^-1 b with V = [[1,1,1],[0,-1,-2]]:
    # V V^T = [[3,-3],[-3,5]], inverse = [[5,3],[3,3]]/6, so
    # c_k = (5 + 3a)/6 - k (3 + 3a)/6  ->  a = 1.5: [19/12, 1/3, -11/12].
    c = munroe(3, 1, 1.5)
    np.testing.assert_allclose(c, [19 / 12, 1 / 3, -11 / 12], atol=1e-12)
    # and it is the least-norm member: adding the null-space vector [1,-2,1] grows the norm
    for eps in (1e-3, -1e-3):
        assert noise_gain(c + eps * np.array([1, -2, 1])) > noise_gain(c)


@pytest.mark.parametrize('taps,degree,adv', [(2, 1, 0.7), (3, 2, 2.5), (5, 2, 1.5), (6, 4, -0.5)])
def test_polynomials_pass_undistorted(taps, degree, adv):
    c = munroe(taps, degree, adv)
    k = np.arange(taps)
    for p in range(degree + 1):
        # a polynomial t**p sampled at t = -k is extrapolated to t = adv exactly
        assert np.dot(c, (-k.astype(float)) ** p) == pytest.approx(adv ** p, abs=1e-9)


@pytest.mark.parametrize('taps,degree', [(0, 0), (2, 2), (3, -1)])
def test_bad_design_rejected(taps, degree):
    with pytest.raises(ValueError):
        munroe(taps, degree, 1.5)


def test_frequency_response_linear():
    # H(w) = 2.5 - 1.5 exp(-j w): at w = 0 gain 1, at Nyquist gain 4 (2.5 + 1.5)
    r = frequency_response([2.5, -1.5], [0.0, np.pi], advance=1.5)
    np.testing.assert_allclose(r['gain'], [1.0, 4.0], atol=1e-12)
    assert nyquist_gain([2.5, -1.5]) == pytest.approx(4.0)
    assert noise_gain([2.5, -1.5]) == pytest.approx(8.5)
    # low-frequency phase follows the ideal advance to second order in w
    w = 1e-3
    r = frequency_response([2.5, -1.5], [w], advance=1.5)
    assert abs(r['phase_error'][0]) < 1e-6
