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


def test_series_against_scipy_for_any_step():
    # ExpmSeries (a wall plant's maps for steps of any length) against scipy.linalg.expm:
    # 1e-12 relative, random 4 x 4 matrices and the stiff augmented pitch matrix at 1024 Hz
    from compensators.linalg import ExpmSeries
    rng = np.random.default_rng(7)
    w = 2 * np.pi / (20 / 1024)
    pitch = np.array([[-w, -w * w, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0, 0, 0, 1.0], [0, 0, 0, 0]])
    for a in [rng.normal(size=(4, 4)) * s for s in (0.01, 1.0, 30.0)] + [pitch]:
        series = ExpmSeries(a)
        for h in np.concatenate([[0.0], rng.uniform(0, 2e-3, 20), rng.uniform(0, 2, 5)]):
            ref = scipy.linalg.expm(a * h)
            assert np.max(np.abs(series(h) - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_series_of_zero_and_tiny_steps():
    from compensators.linalg import ExpmSeries
    np.testing.assert_array_equal(ExpmSeries(np.zeros((3, 3)))(0.5), np.eye(3))
    a = np.array([[0.0, 1.0], [-4.0, -0.2]])
    np.testing.assert_allclose(ExpmSeries(a)(1e-300), np.eye(2) + a * 1e-300, rtol=1e-15,
                               atol=0)
