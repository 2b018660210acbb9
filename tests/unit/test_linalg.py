"""Batched matrix exponential against scipy.linalg.expm (1e-12 relative, norms up to ~10)."""

from compensators.linalg import expm
import numpy as np
import scipy.linalg


def test_against_scipy_random_batch():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(50, 4, 4)) * rng.uniform(0.01, 3, size=(50, 1, 1))
    ours = expm(a)
    for i in range(a.shape[0]):
        ref = scipy.linalg.expm(a[i])
        assert np.max(np.abs(ours[i] - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_defective_and_nilpotent():
    # Jordan block: exp([[l,1],[0,l]] t) = e^{lt} [[1,t],[0,1]]
    t, lam = 0.7, -1.3
    e = expm(np.array([[lam, 1.0], [0.0, lam]]) * t)
    np.testing.assert_allclose(e, np.exp(lam * t) * np.array([[1, t], [0, 1]]), rtol=1e-14)
    # double integrator: exp([[0,0],[1,0]] T) = [[1,0],[T,1]]
    np.testing.assert_allclose(expm(np.array([[0.0, 0.0], [2.0, 0.0]])), [[1, 0], [2, 1]],
                               atol=1e-15)
