"""
The two halves of the loop as step objects, the reference simulation, the ideal solution.

:class:`AnalogPlant` and :class:`DigitalComputer` are what the ROS nodes run; the
reference simulation composes the same objects in one process, event by event, so a
lockstep distributed run must reproduce it to rounding.
"""

from dataclasses import dataclass

import numpy as np

from .linalg import expm
from .loop import loop_model

__all__ = ['AnalogPlant', 'DigitalComputer', 'simulate', 'Trajectory', 'ideal_solution',
           'iterate_loop']


class AnalogPlant:
    """
    The analog side: exact integration of the plant for the input it holds.

    The input law follows the compensator: a staircase (zero-order hold), the first-order
    hold ramp through the last two releases, the corrected-inputs analog model in the
    plant's own feedback, or Miura-Iwata's modified integrator (Q reported as
    Q_int + k u).  A corrected-inputs model that follows a gain schedule takes the gains
    of each sample instant jT for the period [jT, (j+1)T).

    Parameters
    ----------
    cfg : LoopConfig

    """

    def __init__(self, cfg):
        comp = cfg.compensator
        self.cfg = cfg
        self.period = cfg.period
        self.foh = comp.kind == 'foh'
        self.k = cfg.k_comp if comp.kind == 'miura-iwata' else 0.0
        self.mhat = cfg.model_at(0.0)
        # the model changes at sample instants only when it follows a schedule
        self.follow = self.mhat is not None and cfg.schedule is not None
        self.j_model = 0
        self._set_model(self.mhat)
        self.b = np.array([1.0, self.k])
        self.x = np.array([cfg.q0, cfg.alpha0], dtype=float)   # [Q or Q_int, alpha]
        self.t = 0.0
        self.y_cur = 0.0
        self.y_prev = 0.0
        self.t_rel = 0.0
        self.releases = 0

    def _set_model(self, mhat):
        a = np.array([[0.0, 0.0], [1.0, 0.0]])
        if mhat is not None:
            a[0, 0], a[0, 1] = mhat
        self.mhat, self.a, self._cache = mhat, a, {}

    def _maps(self, h):
        m = self._cache.get(h)
        if m is None:
            aug = np.zeros((4, 4))
            aug[:2, :2] = self.a
            aug[:2, 2] = self.b
            aug[2, 3] = 1.0
            e = expm(aug * h)
            m = (e[:2, :2].copy(), e[:2, 2].copy(), e[:2, 3].copy())
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[h] = m
        return m

    def input_at(self, t=None):
        """Held input u(t) (for corrected inputs: the held correction)."""
        t = self.t if t is None else t
        if self.foh:
            return self.y_cur + (t - self.t_rel) * (self.y_cur - self.y_prev) / self.period
        return self.y_cur

    def advance_to(self, t_new):
        """Integrate exactly from the current time to ``t_new`` (no input change inside)."""
        if t_new < self.t:
            raise ValueError(f'time must not go backwards ({self.t} -> {t_new})')
        if self.follow:
            while True:
                t_next = self.cfg.sample_time(self.j_model + 1)
                if t_next > t_new:
                    break
                self._advance(t_next)
                self.j_model += 1
                self._set_model(self.cfg.model_at(t_next))
        self._advance(t_new)

    def _advance(self, t_new):
        h = t_new - self.t
        if h > 0:
            e, f0, f1 = self._maps(h)
            u0 = self.input_at()
            u1 = (self.y_cur - self.y_prev) / self.period if self.foh else 0.0
            self.x = e @ self.x + f0 * u0 + f1 * u1
        self.t = t_new

    def release(self, y):
        """Let a new digital output take effect now."""
        self.y_prev = self.y_cur
        self.y_cur = float(y)
        self.t_rel = self.t
        self.releases += 1

    def measured(self):
        """(Q, alpha) as the analog side reports them (Miura-Iwata: Q_int + k u)."""
        return float(self.x[0] + self.k * self.input_at()), float(self.x[1])

    def applied_moment(self):
        """Moment acting on the plant now (model plus correction for corrected inputs)."""
        u = self.input_at()
        if self.mhat is not None:
            q, al = self.x
            return float(self.mhat[0] * q + self.mhat[1] * al + u)
        return float(u)


class DigitalComputer:
    """
    The digital side: m_j from the sampled state, then the output filter.

    Parameters
    ----------
    cfg : LoopConfig

    """

    def __init__(self, cfg):
        comp = cfg.compensator
        self.cfg = cfg
        self.kind = comp.kind
        self.k = cfg.k_comp
        self.gq, self.ga = self._gains(0.0)
        self.c = np.asarray(cfg.coeffs, dtype=float)
        self.hist = np.zeros(self.c.size)        # m_j, m_{j-1}, ...
        self.samples = 0

    def _gains(self, t):
        mq, ma = self.cfg.gains_at(t)
        mhat = self.cfg.model_at(t)
        if mhat is not None:                       # corrected inputs: the correction only
            return mq - mhat[0], ma - mhat[1]
        return mq, ma

    def compute(self, q, alpha, u_now=0.0, t=0.0):
        """
        Return (m_j, y_j) for a sample taken at problem time ``t``.

        ``u_now`` is the output held at the sample instant; ``t`` matters only when the
        gains follow a schedule.
        """
        if self.cfg.schedule is not None:
            self.gq, self.ga = self._gains(t)
        if self.kind == 'input':
            q_in = q + self.k * u_now
            a_in = alpha + self.k * q
        else:
            q_in, a_in = q, alpha
        m = self.gq * q_in + self.ga * a_in
        self.hist = np.roll(self.hist, 1)
        self.hist[0] = m
        self.samples += 1
        return float(m), float(self.c @ self.hist)


@dataclass
class Trajectory:
    """
    Sampled trajectory of a loop run (index j = sample number).

    ``q``/``alpha`` are the sampled values the digital side used, ``m`` the computed values,
    ``y`` the released outputs (released at ``t + tau``).
    """

    t: np.ndarray
    q: np.ndarray
    alpha: np.ndarray
    m: np.ndarray
    y: np.ndarray
    overload_at: float = None


def simulate(cfg, n_samples, overload=None):
    """
    Simulate the sampled loop event by event (the reference the distributed runs must match).

    Samples at t_j = j T, releases at t_j + tau; where both fall on one instant the
    sample sees the value before the change.

    Parameters
    ----------
    cfg : LoopConfig
        The loop to simulate.
    n_samples : int
        Samples to take (fewer when an overload stops the run).
    overload : float, optional
        Stop when |Q| or |alpha| exceeds this (``overload_at`` gives the time).

    Returns
    -------
    Trajectory

    """
    plant = AnalogPlant(cfg)
    comp = DigitalComputer(cfg)
    r = cfg.tau_over_t
    ts, qs, als, ms, ys = [], [], [], [], []
    pending = []                                  # (time, y)
    over_at = None
    for j in range(n_samples):
        t_s = cfg.sample_time(j)
        while pending and pending[0][0] < t_s:
            tr, y = pending.pop(0)
            plant.advance_to(tr)
            plant.release(y)
        plant.advance_to(t_s)
        q, al = plant.measured()
        if overload is not None and (abs(q) > overload or abs(al) > overload):
            over_at = t_s
            break
        m, y = comp.compute(q, al, plant.input_at(), t_s)
        ts.append(t_s), qs.append(q), als.append(al), ms.append(m), ys.append(y)
        pending.append((cfg.release_time(j), y))
        if r == 0:
            tr, yv = pending.pop(0)
            plant.release(yv)
    return Trajectory(t=np.array(ts), q=np.array(qs), alpha=np.array(als), m=np.array(ms),
                      y=np.array(ys), overload_at=over_at)


def iterate_loop(cfg, n_samples):
    """
    Compute the sampled (Q, alpha, m, y) by iterating the loop matrix.

    An independent path to :func:`simulate`'s samples.
    """
    lm = loop_model(cfg)
    mat, meas = lm.matrix[0], lm.meas_rows[0]
    s = lm.initial_state(cfg)
    out = np.empty((n_samples, 4))
    for j in range(n_samples):
        out[j, :2] = meas @ s
        out[j, 2] = lm.m_row[0] @ s
        out[j, 3] = lm.y_row[0] @ s
        s = mat @ s
    return out


def ideal_solution(cfg, t, q0=None, alpha0=None):
    """
    Continuous solution x(t) = exp(A t) x0 of dQ/dt = M_Q Q + M_alpha alpha, dalpha/dt = Q.

    Returns an array (len(t), 2) of (Q, alpha).
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    a = np.array([[cfg.mq, cfg.ma], [1.0, 0.0]])
    x0 = np.array([cfg.q0 if q0 is None else q0, cfg.alpha0 if alpha0 is None else alpha0])
    e = expm(a[None, :, :] * t[:, None, None])
    return e @ x0
