"""Small dense linear-algebra helpers (numpy only, batched over leading axes)."""

import numpy as np

__all__ = ['expm']


def expm(a):
    """
    Compute the matrix exponential of a square matrix or a stack of them.

    Scaling and squaring with a Taylor polynomial of degree 18, which reaches
    double precision once the scaled norm is below 1/2.  Intended for the small
    (2 to 4 dimensional) augmented plant matrices of this package, batched over
    any leading axes, so that a whole root-locus sweep is one call.

    Parameters
    ----------
    a : array_like, shape (..., n, n)
        The matrices.

    Returns
    -------
    ndarray, shape (..., n, n)

    """
    a = np.asarray(a, dtype=float)
    n = a.shape[-1]
    norm = np.abs(a).sum(axis=-1).max(axis=-1)          # infinity norm per matrix
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))).astype(int)
    scale = np.ldexp(1.0, -s)[..., None, None]
    x = a * scale
    eye = np.broadcast_to(np.eye(n), a.shape)
    result = eye.copy()
    term = eye.copy()
    for k in range(1, 19):
        term = term @ x / k
        result = result + term
    smax = int(s.max()) if s.size else 0
    with np.errstate(over='ignore', invalid='ignore'):    # beyond any number: inf, said later
        for i in range(smax):
            sq = result @ result
            mask = (s > i)[..., None, None]
            result = np.where(mask, sq, result)
    return result
