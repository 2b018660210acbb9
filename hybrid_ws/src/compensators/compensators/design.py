"""
Predictor design (Munroe) and frequency response of compensating filters.

A compensating filter is the sequence ``c`` in ``y_j = sum_k c[k] * m[j-k]``.
"""

import numpy as np

__all__ = ['munroe', 'frequency_response', 'noise_gain', 'nyquist_gain', 'PRESETS']


def munroe(taps, degree, advance):
    """
    Coefficients of the Munroe polynomial extrapolation filter.

    Solves ``sum_k c_k (-k)**i = advance**i`` for ``i = 0..degree``.  With
    ``degree == taps - 1`` the solution is unique (Lagrange extrapolation);
    with a lower degree the least-norm solution (minimum ``sum c_k**2``, the
    filter's noise amplification) is returned.

    Parameters
    ----------
    taps : int
        Number of coefficients n (at least 1).
    degree : int
        Highest polynomial degree q passed undistorted, ``0 <= q <= n - 1``.
    advance : float
        Steps extrapolated ahead of the newest value (negative interpolates).

    Returns
    -------
    ndarray, shape (taps,)

    Examples
    --------
    >>> munroe(2, 1, 1.5)
    array([ 2.5, -1.5])

    """
    taps, degree = int(taps), int(degree)
    if taps < 1:
        raise ValueError(f'taps must be >= 1, got {taps}')
    if not 0 <= degree <= taps - 1:
        raise ValueError(f'degree must be between 0 and taps-1 = {taps - 1}, got {degree}')
    advance = float(advance)
    if not np.isfinite(advance):
        raise ValueError(f'advance must be finite, got {advance}')
    k = np.arange(taps, dtype=float)
    i = np.arange(degree + 1)
    v = (-k[None, :]) ** i[:, None]
    v[0, :] = 1.0
    b = advance ** i.astype(float)
    b[0] = 1.0
    if degree == taps - 1:
        return np.linalg.solve(v, b)
    # least-norm solution of the under-determined system
    return v.T @ np.linalg.solve(v @ v.T, b)


def frequency_response(coeffs, omega_t, advance=None):
    """
    Gain and phase of a filter against normalised frequency omega*T.

    Parameters
    ----------
    coeffs : array_like
        Filter taps c_0..c_{n-1}.
    omega_t : array_like
        Normalised frequencies omega*T in radians per sample.
    advance : float, optional
        If given, the phase error against an ideal advance of that many steps
        (``angle(H) - advance*omega*T``) is also returned.

    Returns
    -------
    dict
        ``gain`` (|H|), ``phase`` (rad), and ``phase_error`` (rad) when
        ``advance`` is given.

    """
    c = np.asarray(coeffs, dtype=float)
    w = np.asarray(omega_t, dtype=float)
    h = np.exp(-1j * np.multiply.outer(w, np.arange(c.size))) @ c
    out = {'gain': np.abs(h), 'phase': np.angle(h)}
    if advance is not None:
        err = np.angle(h * np.exp(-1j * advance * w))
        out['phase_error'] = err
    return out


def noise_gain(coeffs):
    """Noise amplification of a filter, ``sum c_k**2``."""
    c = np.asarray(coeffs, dtype=float)
    return float(np.sum(c * c))


def nyquist_gain(coeffs):
    """Gain at the Nyquist frequency (omega*T = pi), ``|sum c_k (-1)**k|``."""
    c = np.asarray(coeffs, dtype=float)
    return float(abs(np.sum(c * (-1.0) ** np.arange(c.size))))


#: Paper's cases as Munroe designs: name -> (taps, degree); advance is tau/T + 1/2.
PRESETS = {
    'delay': (1, 0),
    'linear': (2, 1),
    'quadratic': (3, 2),
}
