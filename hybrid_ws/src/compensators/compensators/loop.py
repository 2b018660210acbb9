"""
Exact discrete closed-loop model of the hybrid loop, for every compensator and every tau.

Over one sample period [jT, (j+1)T) the held input changes at most once, at the
release instant of an output (tau = d T + f T, 0 <= f < 1):

* segment a, length f T: output y_{j-d-1} is held (released (1 - f) T before jT);
* segment b, length (1 - f) T: output y_{j-d} is held (released at jT + f T).

Each segment is integrated exactly (matrix exponential of the plant augmented with a
constant-plus-ramp input), which gives ``x_{j+1} = Phi x_j + sum_l G_l y_{j-l}``.  With
the digital side ``m_j = Kx x_j + h y_{j-d-1}`` and ``y_j = sum_k c_k m_{j-k}`` the loop is
a linear recursion on the state

    s_j = [Q_j, alpha_j, y_{j-1}, ..., y_{j-Ly}, m_{j-1}, ..., m_{j-n+1}]

whose matrix (the loop matrix) has the closed-loop roots as eigenvalues.  Only the
history actually used enters the state, so the loop matrix has no spurious zero roots.
For tau = T and a filter it reproduces the paper's polynomial
``(z-1)^2 z^3 - (a0 z^3 + a1 z^2 + a2 z + a3)(gamma z - xi)``.

All functions are batched over an array of sample periods (one tau/T), so a root-locus
sweep is a handful of numpy calls.
"""

from dataclasses import dataclass
import math

import numpy as np

from .linalg import expm

__all__ = ['LoopModel', 'loop_model', 'loop_matrix', 'eigenvalues', 'z_to_s', 'delay_split',
           'segment_maps', 'ZERO_TOL']

#: eigenvalues with modulus below this are treated as the structural zero roots
ZERO_TOL = 1e-8


def _plant_ab(cfg, periods):
    p = periods.shape[0]
    a = np.zeros((p, 2, 2))
    a[:, 1, 0] = 1.0
    comp = cfg.compensator
    if comp.kind == 'corrected':
        a[:, 0, 0] = comp.mq_hat
        a[:, 0, 1] = comp.ma_hat
    b = np.zeros((p, 2))
    b[:, 0] = 1.0
    if comp.kind == 'miura-iwata':
        b[:, 1] = periods * cfg.lead
    return a, b


def segment_maps(a, b, h):
    """
    Exact maps of one segment with input u(s) = u0 + u1 s over length h.

    Returns E, F0, F1 with x(h) = E x(0) + F0 u0 + F1 u1 (batched over the first axis).
    """
    p = a.shape[0]
    aug = np.zeros((p, 4, 4))
    aug[:, :2, :2] = a
    aug[:, :2, 2] = b
    aug[:, 2, 3] = 1.0
    e = expm(aug * h[:, None, None])
    return e[:, :2, :2], e[:, :2, 2], e[:, :2, 3]


def _digital_gains(cfg, periods):
    """Kx (P, 2) and the coefficient h (P,) of u_now = y_{j-d-1} in m_j."""
    comp = cfg.compensator
    p = periods.shape[0]
    k = periods * cfg.lead
    kx = np.empty((p, 2))
    kx[:, 0] = cfg.mq
    kx[:, 1] = cfg.ma
    h = np.zeros(p)
    if comp.kind == 'input':
        kx[:, 0] = cfg.mq + cfg.ma * k
        h = cfg.mq * k
    elif comp.kind == 'miura-iwata':
        h = cfg.mq * k                  # sampled Q is Q_int + k u_now
    elif comp.kind == 'corrected':
        kx[:, 0] = cfg.mq - comp.mq_hat
        kx[:, 1] = cfg.ma - comp.ma_hat
    return kx, h


def delay_split(tau_over_t):
    """(d, f) with tau/T = d + f, d integer, 0 <= f < 1."""
    d = int(math.floor(tau_over_t))
    return d, tau_over_t - d


@dataclass
class LoopModel:
    """
    Batched loop matrices and the maps to the measured quantities.

    Attributes
    ----------
    periods : ndarray (P,)
    matrix : ndarray (P, S, S)
        Loop matrix: s_{j+1} = matrix @ s_j.
    m_row, y_row : ndarray (P, S)
        m_j and y_j as rows on s_j.
    meas_rows : ndarray (P, 2, S)
        Sampled (Q, alpha) as seen by the digital side (Miura-Iwata reports Q_int + k u).
    ny, nm : int
        Lengths of the output and computed-value histories in the state.

    """

    periods: np.ndarray
    matrix: np.ndarray
    m_row: np.ndarray
    y_row: np.ndarray
    meas_rows: np.ndarray
    ny: int
    nm: int

    @property
    def size(self):
        return self.matrix.shape[-1]

    def initial_state(self, cfg):
        """s_0 for the configured initial state with all histories zero."""
        s0 = np.zeros(self.size)
        s0[0] = cfg.q0      # held input is zero before the first release, so Q_int = Q
        s0[1] = cfg.alpha0
        return s0


def loop_model(cfg, periods=None):
    """
    Build the exact discrete loop for ``cfg`` at one or many sample periods.

    Parameters
    ----------
    cfg : LoopConfig
        The loop (plant, compensator, tau/T).
    periods : array_like, optional
        Sample periods T to evaluate (same tau/T); default ``cfg.period``.

    Returns
    -------
    LoopModel

    """
    periods = np.atleast_1d(np.asarray(cfg.period if periods is None else periods, dtype=float))
    p = periods.shape[0]
    d, f = delay_split(cfg.tau_over_t)
    a, b = _plant_ab(cfg, periods)
    foh = cfg.compensator.kind == 'foh'
    c = np.asarray(cfg.coeffs, dtype=float)

    # segments: (fraction of T, lag of the held output, time since its release / T)
    segs = []
    if f > 0:
        segs.append((f, d + 1, 1.0 - f))
    segs.append((1.0 - f, d, 0.0))

    phi = np.broadcast_to(np.eye(2), (p, 2, 2)).copy()
    g = {}                                            # lag -> (P, 2)
    for frac, lag, sigma0 in segs:
        e, f0, f1 = segment_maps(a, b, periods * frac)
        phi = e @ phi
        for key in g:
            g[key] = np.einsum('pij,pj->pi', e, g[key])
        if foh:
            # u(s) = y_lag + (sigma0 T + s) (y_lag - y_{lag+1}) / T
            u0 = {lag: 1.0 + sigma0, lag + 1: -sigma0}
            u1 = {lag: 1.0, lag + 1: -1.0}
        else:
            u0, u1 = {lag: 1.0}, {}
        for key, coef in u0.items():
            g[key] = g.get(key, 0.0) + f0 * coef
        for key, coef in u1.items():
            g[key] = g.get(key, 0.0) + f1 * (coef / periods)[:, None]

    kx, hcoef = _digital_gains(cfg, periods)
    lag_now = d + 1
    lags = [key for key in g if key >= 1]
    if np.any(hcoef != 0):
        lags.append(lag_now)
    ny = max(lags) if lags else 0
    nm = c.size - 1
    s = 2 + ny + nm

    def iy(i):                        # column of y_{j-i}, i >= 1
        return 1 + i

    def im(i):                        # column of m_{j-i}, i >= 1
        return 1 + ny + i

    m_row = np.zeros((p, s))
    m_row[:, :2] = kx
    if ny >= lag_now:
        m_row[:, iy(lag_now)] += hcoef
    y_row = c[0] * m_row
    for i in range(1, c.size):
        y_row[:, im(i)] += c[i]

    mat = np.zeros((p, s, s))
    mat[:, :2, :2] = phi
    for key, gl in g.items():
        if key == 0:
            mat[:, :2, :] += gl[:, :, None] * y_row[:, None, :]
        else:
            mat[:, :2, iy(key)] += gl
    if ny >= 1:
        mat[:, iy(1), :] = y_row
        for i in range(2, ny + 1):
            mat[:, iy(i), iy(i - 1)] = 1.0
    if nm >= 1:
        mat[:, im(1), :] = m_row
        for i in range(2, nm + 1):
            mat[:, im(i), im(i - 1)] = 1.0

    meas = np.zeros((p, 2, s))
    meas[:, 0, 0] = 1.0
    meas[:, 1, 1] = 1.0
    if cfg.compensator.kind == 'miura-iwata':
        meas[:, 0, iy(lag_now)] += periods * cfg.lead
    return LoopModel(periods=periods, matrix=mat, m_row=m_row, y_row=y_row, meas_rows=meas,
                     ny=ny, nm=nm)


def loop_matrix(cfg):
    """Return the loop matrix (S, S) at the configured period."""
    return loop_model(cfg).matrix[0]


def eigenvalues(cfg, periods):
    """All eigenvalues of the loop matrices, (P, S) complex, structural zeros as NaN."""
    z = np.linalg.eigvals(loop_model(cfg, periods).matrix)
    return np.where(np.abs(z) > ZERO_TOL, z, np.nan + 0j)


def z_to_s(z, period):
    """Map z-plane roots to s = ln(z) / T (principal branch); NaN passes through."""
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.log(z) / period
