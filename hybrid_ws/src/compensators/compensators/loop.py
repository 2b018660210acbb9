"""
Exact discrete closed-loop model of the hybrid loop, for every compensator and every tau.

Over one sample period [jT, (j+1)T) the held input changes at most once, at the
release instant of an output (tau = d T + f T, 0 <= f < 1):

* segment a, length f T: output y_{j-d-1} is held (released (1 - f) T before jT);
* segment b, length (1 - f) T: output y_{j-d} is held (released at jT + f T).

Each segment is integrated exactly (matrix exponential of the plant augmented with a
constant-plus-ramp input), which gives ``x_{j+1} = Phi x_j + sum_l G_l y_{j-l}``.  With
the digital side ``m_j = Kx x_j + h y_{j-d-1} (+ the law's states)`` and
``y_j = sum_k c_k m_{j-k}`` the loop is a linear recursion on the state

    s_j = [x_j, w_j, y_{j-1}, ..., y_{j-Ly}, m_{j-1}, ..., m_{j-n+1}]

(x the plant state, w the digital law's own states if it has any; for the pitch plant
x = (Q, alpha)),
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
from .validate import ConfigError

__all__ = ['LoopModel', 'loop_model', 'loop_matrix', 'eigenvalues', 'z_to_s', 'delay_split',
           'segment_maps', 'ZERO_TOL', 'plant_ab', 'measurement', 'law_gains', 'analog_model',
           'ordered_sum', 'excitation_response']

#: eigenvalues with modulus below this are treated as the structural zero roots
ZERO_TOL = 1e-8


def analog_model(cfg):
    """
    Gains of the analog model of the law that ``corrected`` puts in the plant (p,), or None.

    The pitch plant's ``corrected:mq=,ma=`` give it; otherwise it is the plant's own law.
    """
    comp = cfg.compensator
    if comp.kind != 'corrected':
        return None
    if cfg.is_pitch:
        return np.array([comp.mq_hat, comp.ma_hat], dtype=float)
    return cfg.model.k.copy()


def plant_ab(cfg, periods):
    """
    Return (A, B) the analog side integrates, (P, n, n) and (P, n), for the compensator.

    ``corrected`` adds the analog model of the law, A + B K_hat C; Miura-Iwata's modified
    integrator takes B + k A B (its state is x + k A x, reported as C (x + k B u)).
    """
    model = cfg.model
    p = periods.shape[0]
    a = np.broadcast_to(model.a, (p,) + model.a.shape).copy()
    khat = analog_model(cfg)
    if khat is not None:
        a = a + np.outer(model.b, ordered_sum(khat, model.c))[None, :, :]
    b = np.broadcast_to(model.b, (p, model.n)).copy()
    if cfg.compensator.kind == 'miura-iwata':
        b = b + (periods * cfg.lead)[:, None] * (model.a @ model.b)[None, :]
    return a, b


def ordered_sum(weights, rows):
    """
    Return sum_i weights[i] * rows[i], term by term in order (rows: numbers or arrays).

    One rounding per term, the same whether the terms are Python floats (the computer's
    sample) or arrays (the batched model), so both give the pitch loop's old numbers.
    """
    out = weights[0] * rows[0]
    for i in range(1, len(weights)):
        out = out + weights[i] * rows[i]
    return out


#: segment maps already computed: (a, b, h as bytes and shapes) -> (E, F0, F1), read-only
_SEGMENTS = {}
_SEGMENTS_MAX = 1024


def segment_maps(a, b, h):
    """
    Exact maps of one segment with input u(s) = u0 + u1 s over length h.

    Returns E, F0, F1 with x(h) = E x(0) + F0 u0 + F1 u1 (batched over the first axis),
    read-only: the same segment (one plant, one period, one delay: every design an
    analysis or a scan evaluates there) is computed once per process.
    """
    a, b, h = np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(h, dtype=float)
    key = (a.shape, b.shape, h.shape, a.tobytes(), b.tobytes(), h.tobytes())
    got = _SEGMENTS.get(key)
    if got is not None:
        return got
    p, n = a.shape[0], a.shape[-1]
    aug = np.zeros((p, n + 2, n + 2))
    aug[:, :n, :n] = a
    aug[:, :n, n] = b
    aug[:, n, n + 1] = 1.0
    e = expm(aug * h[:, None, None])
    e.setflags(write=False)
    got = (e[:, :n, :n], e[:, :n, n], e[:, :n, n + 1])
    if len(_SEGMENTS) >= _SEGMENTS_MAX:
        _SEGMENTS.clear()
    _SEGMENTS[key] = got
    return got


def measurement(cfg, periods):
    """
    Return how the digital law sees the sampled outputs: y_j = Cm x_j + dm u_now.

    Returns Cm (P, p, n) and dm (P, p).  Input compensation extrapolates in the computer,
    y + k C (A x + B u); Miura-Iwata's plant reports C (x + k B u) of its modified state.
    """
    model = cfg.model
    p = periods.shape[0]
    k = periods * cfg.lead
    cm = np.broadcast_to(model.c, (p,) + model.c.shape).copy()
    dm = np.zeros((p, model.c.shape[0]))
    kind = cfg.compensator.kind
    if kind == 'input':
        cm = cm + k[:, None, None] * (model.c @ model.a)[None, :, :]
    if kind in ('input', 'miura-iwata'):
        dm = k[:, None] * (model.c @ model.b)[None, :]
    return cm, dm


def law_gains(cfg):
    """Gains of the digital law on the sampled outputs (corrected: the law less its model)."""
    khat = analog_model(cfg)
    k = cfg.model.k
    return k if khat is None else k - khat


def _digital_gains(cfg, periods):
    """Kx (P, n) and the coefficient h (P,) of u_now = y_{j-d-1} in m_j, and Cm, dm."""
    cm, dm = measurement(cfg, periods)
    kv = law_gains(cfg)
    kx = ordered_sum(kv, np.moveaxis(cm, 1, 0))
    h = ordered_sum(kv, dm.T)
    return kx, h, cm, dm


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
    meas_rows : ndarray (P, n, S)
        The plant state as the plant reports it at the sample (Miura-Iwata: x + k B u).
    ny, nm : int
        Lengths of the output and computed-value histories in the state.
    n, nw : int
        Plant states and the digital law's own states (the first n + nw entries of s).
    exc0, exc1 : ndarray (P, S) or None
        With an excitation: s_{j+1} = matrix @ s_j + exc0 g_j + exc1 g_{j+1} (g_j = g(jT)).
    m_exc, y_exc : ndarray (P,) or None
        With an excitation: m_j = m_row @ s_j + m_exc g_j, likewise y_j.

    """

    periods: np.ndarray
    matrix: np.ndarray
    m_row: np.ndarray
    y_row: np.ndarray
    meas_rows: np.ndarray
    ny: int
    nm: int
    n: int = 2
    nw: int = 0
    exc0: np.ndarray = None
    exc1: np.ndarray = None
    m_exc: np.ndarray = None
    y_exc: np.ndarray = None

    @property
    def size(self):
        return self.matrix.shape[-1]

    @property
    def excited(self):
        """Tell whether the model has the excitation's input columns."""
        return self.exc0 is not None

    def initial_state(self, cfg):
        """s_0 for the configured initial state with all histories zero."""
        s0 = np.zeros(self.size)
        s0[:self.n] = cfg.x0    # the held input is zero before the first release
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
    if cfg.model.law_continuous is not None and not (
            periods.shape[0] == 1 and periods[0] == cfg.period):
        # a continuous law is discretised at each period: one model per period, stacked
        return _stacked([loop_model(cfg.replace(period=float(t))) for t in periods])
    p = periods.shape[0]
    d, f = delay_split(cfg.tau_over_t)
    a, b = plant_ab(cfg, periods)
    n = a.shape[-1]
    foh = cfg.compensator.kind == 'foh'
    c = np.asarray(cfg.coeffs, dtype=float)

    # segments: (fraction of T, lag of the held output, time since its release / T)
    segs = []
    if f > 0:
        segs.append((f, d + 1, 1.0 - f))
    segs.append((1.0 - f, d, 0.0))

    phi = np.broadcast_to(np.eye(n), (p, n, n)).copy()
    g = {}                                            # lag -> (P, n)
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

    kx, hcoef, cm, dm = _digital_gains(cfg, periods)
    model = cfg.model
    nw = model.n_law
    lag_now = d + 1
    lags = [key for key in g if key >= 1]
    if np.any(hcoef != 0) or (nw and np.any(dm != 0)) or cfg.compensator.kind == 'miura-iwata':
        lags.append(lag_now)          # u_now enters m, the law's state or the report
    ny = max(lags) if lags else 0
    nm = c.size - 1
    nx = n + nw
    s = nx + ny + nm

    def iy(i):                        # column of y_{j-i}, i >= 1
        return nx - 1 + i

    def im(i):                        # column of m_{j-i}, i >= 1
        return nx - 1 + ny + i

    m_row = np.zeros((p, s))
    m_row[:, :n] = kx
    if nw:
        m_row[:, n:nx] = model.law_c
    if ny >= lag_now:
        m_row[:, iy(lag_now)] += hcoef
    y_row = c[0] * m_row
    for i in range(1, c.size):
        y_row[:, im(i)] += c[i]

    mat = np.zeros((p, s, s))
    mat[:, :n, :n] = phi
    for key, gl in g.items():
        if key == 0:
            mat[:, :n, :] += gl[:, :, None] * y_row[:, None, :]
        else:
            mat[:, :n, iy(key)] += gl
    if nw:                            # w_{j+1} = law_a w_j + law_b (Cm x_j + dm u_now)
        mat[:, n:nx, n:nx] = model.law_a
        mat[:, n:nx, :n] = np.einsum('wi,pin->pwn', model.law_b, cm)
        if ny >= lag_now:
            mat[:, n:nx, iy(lag_now)] += np.einsum('wi,pi->pw', model.law_b, dm)
    if ny >= 1:
        mat[:, iy(1), :] = y_row
        for i in range(2, ny + 1):
            mat[:, iy(i), iy(i - 1)] = 1.0
    if nm >= 1:
        mat[:, im(1), :] = m_row
        for i in range(2, nm + 1):
            mat[:, im(i), im(i - 1)] = 1.0

    meas = np.zeros((p, n, s))
    meas[:, :, :n] = np.eye(n)
    if cfg.compensator.kind == 'miura-iwata':
        meas[:, :, iy(lag_now)] += (periods * cfg.lead)[:, None] * model.b[None, :]
    if not np.all(np.isfinite(mat)):
        bad = float(np.asarray(periods, dtype=float).reshape(-1)[
            int(np.argmax(~np.all(np.isfinite(mat.reshape(mat.shape[0], -1)), axis=1)))])
        raise ConfigError(f'the loop grows beyond any number within one period (T = {bad:g} '
                          's): its sampled model is not finite; take a shorter period')
    exc = {}
    if getattr(cfg, 'excited', False):
        exc = _excitation_columns(cfg, a, periods, segs, g.get(0), s, nx, ny, nm, c[0])
    return LoopModel(periods=periods, matrix=mat, m_row=m_row, y_row=y_row, meas_rows=meas,
                     ny=ny, nm=nm, n=n, nw=nw, **exc)


def _stacked(models):
    """Stack single-period loop models into one batched :class:`LoopModel`."""
    first = models[0]

    def cat(name):
        v = getattr(first, name)
        return None if v is None else np.concatenate([getattr(m, name) for m in models])
    return LoopModel(periods=cat('periods'), matrix=cat('matrix'), m_row=cat('m_row'),
                     y_row=cat('y_row'), meas_rows=cat('meas_rows'), ny=first.ny, nm=first.nm,
                     n=first.n, nw=first.nw, exc0=cat('exc0'), exc1=cat('exc1'),
                     m_exc=cat('m_exc'), y_exc=cat('y_exc'))


def _excitation_columns(cfg, a, periods, segs, g_now, s, nx, ny, nm, c0):
    """
    Return the excitation's input columns of the loop (``exc0, exc1, m_exc, y_exc``).

    The analog side integrates g(jT + sigma T) = (1 - sigma) g_j + sigma g_{j+1}; the law
    takes ``F g_j`` (a discrete law's state ``B_e g_j``); a filter's output ``c_0 F g_j``.
    """
    model = cfg.model
    p, n = periods.shape[0], model.n
    e_vec = np.broadcast_to(model.exc_e, (p, n)).copy()
    cg0 = np.zeros((p, n))
    cg1 = np.zeros((p, n))
    start = 0.0
    for frac, _, _ in segs:
        e, f0, f1 = segment_maps(a, e_vec, periods * frac)
        cg0 = np.einsum('pij,pj->pi', e, cg0)
        cg1 = np.einsum('pij,pj->pi', e, cg1)
        # over this segment g = g_j + (g_{j+1} - g_j) (start + s/T): value and slope
        cg0 += f0 * (1.0 - start) - f1 / periods[:, None]
        cg1 += f0 * start + f1 / periods[:, None]
        start += frac
    m_exc = np.full(p, float(model.exc_law_d))
    y_exc = c0 * m_exc
    exc0 = np.zeros((p, s))
    exc1 = np.zeros((p, s))
    exc0[:, :n] = cg0
    exc1[:, :n] = cg1
    if g_now is not None:                 # y_j itself acts within period j (tau < T)
        exc0[:, :n] += g_now * y_exc[:, None]
    if nx > n:
        exc0[:, n:nx] = model.exc_law_b
    if ny >= 1:
        exc0[:, nx] = y_exc               # y_{j-1} of s_{j+1} is y_j
    if nm >= 1:
        exc0[:, nx + ny] = m_exc          # m_{j-1} of s_{j+1} is m_j
    return {'exc0': exc0, 'exc1': exc1, 'm_exc': m_exc, 'y_exc': y_exc}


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


def excitation_response(cfg, freqs):
    """
    Frequency response of the sampled loop from its excitation to every sampled quantity.

    For g_j = exp(i w j T) the loop settles to s_j = S exp(i w j T) with
    ``S = (z I - M)^-1 (N0 + N1 z)``, z = exp(i w T) (:class:`LoopModel`'s excitation
    columns): the response of each plant state at the samples (as the plant reports them), of
    the computed value m and of the held output y, per unit of excitation.  Meaningful for a
    stable loop (the largest |z| of ``M`` below 1).

    Parameters
    ----------
    cfg : LoopConfig
        An excited loop (its excitation's kind does not matter, only where it enters).
    freqs : array_like
        Frequencies in Hz, each below the Nyquist frequency 1/(2T).

    Returns
    -------
    dict
        name -> complex ndarray (len(freqs),): the plant's states by name, ``'m'``, ``'y'``.

    """
    lm = loop_model(cfg)
    if not lm.excited:
        raise ValueError('the loop has no excitation (--excite, and a plant that declares one)')
    f = np.atleast_1d(np.asarray(freqs, dtype=float))
    if f.size and (np.any(f < 0) or np.any(f >= 0.5 / cfg.period)):
        raise ValueError(f'frequencies must be in [0, {0.5 / cfg.period:g}) Hz (below the '
                         'Nyquist frequency of T)')
    z = np.exp(2j * math.pi * f * cfg.period)
    mat = lm.matrix[0]
    size = mat.shape[0]
    rhs = lm.exc0[0][None, :] + z[:, None] * lm.exc1[0][None, :]
    sys = z[:, None, None] * np.eye(size)[None, :, :] - mat[None, :, :]
    big = np.linalg.solve(sys, rhs[:, :, None])[:, :, 0]          # (F, S)
    out = {}
    meas = lm.meas_rows[0]
    for i, name in enumerate(cfg.model.states):
        out[name] = big @ meas[i]
    out['m'] = big @ lm.m_row[0] + lm.m_exc[0]
    out['y'] = big @ lm.y_row[0] + lm.y_exc[0]
    return out
