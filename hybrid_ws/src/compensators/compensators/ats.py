"""
The adaptive time series (ATS) compensator of Chae, Kazemibidokhti and Ricles (2013).

The command sent to the actuator is ``u = a0 x + a1 v + a2 a`` of the target displacement x
(the law's output m), with v and a its backward differences over the sample period; with
``a0 = 1`` the command leads the target by about ``a1`` seconds, ``a0`` corrects the
amplitude.  Every ``every`` samples the coefficients are fitted again by least squares, with
their bounds, over the last ``window`` seconds of the commands sent against the measured
displacement x_m and its differences (``u ~ a0 x_m + a1 v_m + a2 a_m``: the inverse of what
the actuator did), and each moves at most its rate limit times the time since the last fit.

The published values are the defaults (Chae et al. 2013, Table 1, and their public code):
a window of 1 s, a fit every 16 samples, ``a0`` in [0.9, 1.1], ``a1`` in [0, 0.06] s, ``a2`` in
[0, 0.0032] s^2, rates 2, 0.05 and 0.001 per second, a start at a0 = 1, a1 = 0.02 s,
a2 = a1^2/2, and no fit while the target's range over the window is below the threshold
(0.01 in, 0.254 mm).  ``a1max`` scales the bounds and rates of a1 and a2 together (a slower
loop than a servo-hydraulic actuator's).  The filter it makes at any moment is the 3-tap
``y_j = c0 m_j + c1 m_{j-1} + c2 m_{j-2}`` (:func:`ats_taps`), so the exact loop model of
its current coefficients is a ``coeffs:`` loop.
"""

from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ['AtsSettings', 'AtsEstimator', 'ats_taps', 'ATS_DEFAULTS']

#: the published defaults (s, samples, s^2, per second, m)
ATS_DEFAULTS = {'window': 1.0, 'every': 16, 'a1': 0.02, 'a1max': 0.06, 'threshold': 2.54e-4}
_A0_RANGE = (0.9, 1.1)
_A2_MAX = 0.0032            # at a1max = 0.06 s
_RATES = (2.0, 0.05, 0.001)  # per second, at a1max = 0.06 s


def ats_taps(a, period):
    """Return the filter taps (c0, c1, c2) of coefficients ``a = (a0, a1, a2)`` at ``period``."""
    a0, a1, a2 = (float(v) for v in a)
    t = float(period)
    return (a0 + a1 / t + a2 / (t * t), -a1 / t - 2.0 * a2 / (t * t), a2 / (t * t))


@dataclass(frozen=True)
class AtsSettings:
    """
    An ATS compensator's settings (``ats:window=S,every=N,a1=S,a1max=S,threshold=M``).

    Attributes
    ----------
    window : float
        Seconds of history each fit uses.
    every : int
        Samples between fits.
    a1 : float
        The starting a1 (s); a0 starts at 1 and a2 at a1^2/2.
    a1max : float
        The upper bound of a1 (s); a2's bound and the a1, a2 rates scale with it.
    threshold : float
        No fit while the target's range over the window is below this (its unit).

    """

    window: float = ATS_DEFAULTS['window']
    every: int = ATS_DEFAULTS['every']
    a1: float = ATS_DEFAULTS['a1']
    a1max: float = ATS_DEFAULTS['a1max']
    threshold: float = ATS_DEFAULTS['threshold']

    @property
    def initial(self):
        """Return the starting (a0, a1, a2)."""
        return (1.0, self.a1, 0.5 * self.a1 * self.a1)

    @property
    def bounds(self):
        """Return the (lower, upper) bounds of (a0, a1, a2)."""
        s = self.a1max / ATS_DEFAULTS['a1max']
        return ((_A0_RANGE[0], 0.0, 0.0), (_A0_RANGE[1], self.a1max, _A2_MAX * s * s))

    @property
    def rates(self):
        """Return the largest change of (a0, a1, a2) per second."""
        s = self.a1max / ATS_DEFAULTS['a1max']
        return (_RATES[0], _RATES[1] * s, _RATES[2] * s * s)


class AtsEstimator:
    """
    The moving-window bounded least-squares fit of ATS, sample by sample.

    Parameters
    ----------
    settings : AtsSettings
    period : float
        The sample period (s).

    """

    def __init__(self, settings, period):
        self.s = settings
        self.period = float(period)
        self.n = max(8, int(round(settings.window / self.period)))
        self.a = tuple(float(v) for v in settings.initial)
        self.xm = deque(maxlen=self.n + 2)
        self.u = deque(maxlen=self.n + 2)
        self.target = deque(maxlen=self.n)
        self.samples = 0
        self.fits = 0
        self.last_fit = 0

    @property
    def taps(self):
        """Return the filter taps of the current coefficients."""
        return ats_taps(self.a, self.period)

    @property
    def delay(self):
        """Return the command's lead a1 / a0 (s): ATS's estimate of the delay it compensates."""
        return self.a[1] / self.a[0]

    def note(self, target, measured, command):
        """
        Note one sample's target, measured displacement and the command sent for it.

        Returns True when the coefficients changed (they take effect from the next sample).
        """
        self.target.append(float(target))
        self.xm.append(float(measured))
        self.u.append(float(command))
        self.samples += 1
        if self.samples % self.s.every or len(self.xm) < self.n + 2:
            return False
        tg = np.asarray(self.target)
        if float(tg.max() - tg.min()) < self.s.threshold:
            return False
        return self._fit()

    def _fit(self):
        # imported here: scipy.optimize is large, and a loop without ATS (every wall run's
        # frame thread) should not carry its objects through each garbage collection
        from scipy.optimize import lsq_linear
        t = self.period
        x = np.asarray(self.xm)
        v = (x[1:] - x[:-1]) / t
        acc = (v[1:] - v[:-1]) / t
        rows = np.c_[x[2:], v[1:], acc]
        u = np.asarray(self.u)[2:]
        # columns scaled to unit norm so that the solver sees a well-posed problem
        norm = np.linalg.norm(rows, axis=0)
        norm[norm == 0] = 1.0
        lo, hi = (np.asarray(b, dtype=float) * norm for b in self.s.bounds)
        sol = lsq_linear(rows / norm, u, bounds=(lo, hi), method='bvls')
        want = sol.x / norm
        dt = (self.samples - self.last_fit) * t if self.fits else self.s.every * t
        step = np.asarray(self.s.rates) * dt
        old = np.asarray(self.a)
        new = old + np.clip(want - old, -step, step)
        lo, hi = (np.asarray(b, dtype=float) for b in self.s.bounds)
        new = np.clip(new, lo, hi)
        self.fits += 1
        self.last_fit = self.samples
        changed = bool(np.any(new != old))
        self.a = tuple(float(v) for v in new)
        return changed
