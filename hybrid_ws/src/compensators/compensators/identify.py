"""
Identification of a linear system's modes from its sampled free response (no model given).

The matrix-pencil (Ho-Kalman) fit that ``hybrid analyze`` runs over a whole recording and the
stability guard over a sliding window: after its initial disturbance the loop runs free, so
its sampled signals are sums of modes z_i^j.  The order is where the Hankel singular values
drop most above a noise floor.
"""

import numpy as np

__all__ = ['fit_residual', 'IdentificationError', 'identify_modes', 'scaled_channels']


class IdentificationError(ValueError):
    """Too few samples (or no signal) to identify modes from."""


def scaled_channels(signals):
    """
    Return the channels (columns) each divided by its largest magnitude (all-zero ones kept).

    Channels of different units (metres and newtons, say) then weigh alike in the fit; the
    modes, common to every channel, do not change.
    """
    sig = np.asarray(signals, dtype=float)
    scale = np.max(np.abs(sig), axis=0)
    return sig / np.where(scale > 0, scale, 1.0)


def identify_modes(signals, rel_tol=1e-8, max_order=16):
    """
    Identify the modes z_i of a multi-channel free response (matrix-pencil method).

    Parameters
    ----------
    signals : ndarray (K, C)
        Equally spaced samples of C channels.
    rel_tol : float
        Noise floor: singular values below ``rel_tol`` times the largest are noise.  The
        model order is where the singular values drop most (largest ratio of neighbours)
        above that floor.
    max_order : int
        Largest model order considered.

    Returns
    -------
    z : ndarray of complex
        Identified modes, sorted by decreasing modulus.
    sv : ndarray
        Normalised Hankel singular values (for the order decision).

    """
    x = np.asarray(signals, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    scale = np.sqrt(np.mean(x * x, axis=0))
    keep = scale > 0
    x = x[:, keep] / scale[keep]
    k, c = x.shape
    if k < 8 or c == 0:
        raise IdentificationError(f'too few samples to identify roots ({k})')
    rows = min(max(k // 2, 4), 60)
    cols = k - rows
    if cols < 4:
        raise IdentificationError(f'too few samples to identify roots ({k})')
    idx = np.arange(rows)[:, None] + np.arange(cols - 1)[None, :]
    h0 = x[idx].transpose(0, 2, 1).reshape(rows * c, cols - 1)
    h1 = x[idx + 1].transpose(0, 2, 1).reshape(rows * c, cols - 1)
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    sv = s / s[0]
    # order: the largest gap in the singular values, looking only down to the noise floor
    top = min(max_order, sv.size - 1)
    floor_n = int(np.sum(sv > rel_tol))
    span = max(1, min(top, floor_n))
    with np.errstate(divide='ignore'):
        gaps = sv[:span] / np.maximum(sv[1:span + 1], 1e-300)
    r = int(np.argmax(gaps)) + 1
    r = max(1, min(r, rows * c, cols - 1))
    a = (u[:, :r].T @ h1 @ vt[:r].T) / s[:r][None, :]
    z = np.linalg.eigvals(a)
    return z[np.argsort(-np.abs(z), kind='stable')], sv


def fit_residual(signals, z):
    """
    Relative residual of the best fit of ``signals`` by the modes ``z`` (0: exact).

    Each channel is fitted by least squares as ``sum_i a_i z_i^j``; the result is the norm of
    what the fit leaves divided by the norm of the signals (1.0 for no signal).
    """
    x = np.asarray(signals, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    norm = np.linalg.norm(x)
    if norm == 0 or len(z) == 0:
        return 1.0
    j = np.arange(x.shape[0])[:, None]
    with np.errstate(over='ignore', invalid='ignore'):
        v = np.asarray(z, dtype=complex)[None, :] ** j
    if not np.all(np.isfinite(v)):
        return 1.0
    coef, *_ = np.linalg.lstsq(v, x.astype(complex), rcond=None)
    return float(np.linalg.norm(x - (v @ coef).real) / norm)
