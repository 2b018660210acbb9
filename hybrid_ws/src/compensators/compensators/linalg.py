"""Small dense linear-algebra helpers (numpy only, batched over leading axes)."""

import numpy as np

__all__ = ['expm', 'ExpmSeries']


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


class ExpmSeries:
    """
    exp(a h) of one small matrix ``a`` for any step ``h >= 0``, cheaply, call after call.

    The same scaling and squaring as :func:`expm` (Taylor degree 18, scaled norm at most
    1/2), with the powers of ``a`` (normalised by its norm) worked out once: a call is one
    weighted sum of them and the squarings, about a fifth of :func:`expm`'s cost on the
    4 x 4 augmented matrices of a plant.  For a wall-clock plant, whose every step has its
    own length (the instants are read off the clock), so that no cache of maps helps.

    Parameters
    ----------
    a : array_like, shape (n, n)

    """

    DEGREE = 18

    def __init__(self, a):
        a = np.asarray(a, dtype=float)
        self.n = a.shape[0]
        self.norm = float(np.abs(a).sum(axis=-1).max()) if a.size else 0.0
        nu = self.norm if self.norm > 0 else 1.0
        x = a / nu
        powers = [np.eye(self.n)]
        for k in range(1, self.DEGREE + 1):
            powers.append(powers[-1] @ x / k)
        self.nu = nu
        self.powers = np.stack(powers).reshape(len(powers), -1)   # one row per power
        self.k = np.arange(self.DEGREE + 1, dtype=float)

    def __call__(self, h):
        """Return exp(a h) (h a non-negative float)."""
        th = self.norm * h
        s = max(0, int(np.ceil(np.log2(th / 0.5)))) if th > 0.5 else 0
        hs = h * 2.0 ** -s
        e = (((self.nu * hs) ** self.k) @ self.powers).reshape(self.n, self.n)
        for _ in range(s):
            e = e @ e
        return e
