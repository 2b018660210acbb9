"""
A delay that moves: its live estimate, and re-designs of the compensator that follow it.

The computer (and the reference simulation, fed the same instants) keeps the instants of its
samples and of its releases; :class:`DelayEstimator` turns the last ``window`` of them into the
realised period and delay with their standard errors.  Every ``window`` samples an adaptive
computer re-designs the law in use, within its family (the Munroe predictors ``linear``,
``quadratic``, ``munroe:taps=N,degree=Q``, whose free parameter is the advance in steps, and
input compensation, whose free parameter is the lead k, written here in nominal periods):

* ``match``: the field's rule, the advance follows the estimate: tau_hat / T_hat + 1/2 (input
  compensation: k = tau_hat + T_hat / 2);
* ``model``: the exact z-plane model at the estimated timing and the current gains picks the
  advance whose principal roots are nearest the continuous loop's (:func:`principal_error`)
  among those whose largest |z| stays below 1 - ``margin``; if none does, the most stable one.

Each family's loop matrix is a polynomial in its free parameter (a Munroe filter's taps are
polynomials of degree Q in the advance and the loop matrix is affine in the taps; input
compensation is affine in k), so :func:`family_roots` evaluates a whole grid of designs from
Q + 1 loop models: one re-design costs a few loop models and one batched eigenvalue solve.
"""

from collections import deque
from dataclasses import asdict, dataclass
import math

import numpy as np

from .compensator import ADVANCE_RANGE
from .loop import loop_model, z_to_s
from .params import ADAPT_MODES, param
from .validate import checked, ConfigError

__all__ = ['ADAPT_MODES', 'ADAPT_WINDOW', 'adaptable', 'Adaptation', 'ADAPTABLE_TEXT',
           'DelayEstimate', 'DelayEstimator', 'design_advance', 'Design', 'family_matrices',
           'family_roots',
           'MARGIN', 'principal_error', 'redesign', 'with_advance']

#: samples in the estimation window (and between re-designs) by default (the run parameter
#: ``adapt_window`` holds its range)
ADAPT_WINDOW = param('adapt_window').default
#: ``model`` keeps the largest |z| of the loop it designs below 1 minus this
MARGIN = 0.02
#: the laws that have a design advance
ADAPTABLE_TEXT = 'linear, quadratic, munroe:taps=N,degree=Q, input'
#: the ``model`` search: a grid over [0, tau_hat/T + _SPAN] in _STEP, then around the best in
#: _FINE (the advance of a stable, accurate design lies within a few periods of the delay)
_SPAN, _STEP, _FINE = 2.5, 0.05, 0.0025


def adaptable(comp):
    """Tell whether compensator ``comp`` has a design advance a re-design may move."""
    if comp.kind == 'input':
        return True
    return comp.kind == 'filter' and comp.preset in ('linear', 'quadratic', 'munroe')


@dataclass(frozen=True)
class Adaptation:
    """
    How a run's computer follows a moving delay (``--adapt``).

    Attributes
    ----------
    mode : {'none', 'match', 'model'}
    window : int
        Samples per estimation window, and between re-designs.
    margin : float
        ``model``: the largest |z| its designs keep below 1 - margin.

    """

    mode: str = 'none'
    window: int = ADAPT_WINDOW
    margin: float = MARGIN

    def __post_init__(self):
        if self.mode not in ADAPT_MODES:
            raise ConfigError(f'adapt must be one of {", ".join(ADAPT_MODES)}, got {self.mode!r}')
        object.__setattr__(self, 'window', checked('adapt_window', self.window, 'adapt window'))
        if not 0.0 <= float(self.margin) < 0.5:
            raise ConfigError(f'adapt margin must be in [0, 0.5), got {self.margin!r}')
        object.__setattr__(self, 'margin', float(self.margin))

    @property
    def active(self):
        """Tell whether the design follows the delay."""
        return self.mode != 'none'

    def check(self, comp):
        """Raise :class:`ConfigError` unless compensator ``comp`` can be adapted this way."""
        if self.active and not adaptable(comp):
            raise ConfigError(f'adapt {self.mode} needs a law with a design advance '
                              f'({ADAPTABLE_TEXT}); {comp.spec} has none')


def design_advance(cfg):
    """
    Return the design parameter of ``cfg``'s compensator in use.

    The Munroe advance in steps (given, or tau/T + 1/2), or input compensation's lead k in
    periods of ``cfg.period``.
    """
    comp = cfg.compensator
    if comp.kind == 'input':
        return float(cfg.lead)
    return float(comp.advance if comp.advance is not None else cfg.tau_over_t + 0.5)


def with_advance(cfg, advance):
    """Return ``cfg`` with its compensator re-designed at ``advance`` (same family)."""
    comp = cfg.compensator
    if comp.kind == 'input':
        return cfg.replace(compensator=f'input:lead={float(advance)!r}')
    return cfg.replace(compensator=f'munroe:taps={comp.taps},degree={comp.degree},'
                                   f'advance={float(advance)!r}')


@dataclass(frozen=True)
class DelayEstimate:
    """
    The realised timing over a window, problem seconds, with standard errors of the means.

    Attributes
    ----------
    delays : int
        Releases in the window.
    delay, delay_se : float
    period, period_se : float

    """

    delays: int
    delay: float
    delay_se: float
    period: float
    period_se: float

    @property
    def ratio(self):
        """Return the estimated tau/T."""
        return self.delay / self.period

    def to_dict(self):
        """Plain dict of the fields (JSON-ready)."""
        return asdict(self)


def _mean_se(v):
    v = np.asarray(v, dtype=float)
    if v.size < 2:
        return float(v.mean()), math.inf
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size))


class DelayEstimator:
    """
    Realised period and delay from the instants of the last ``window`` samples and releases.

    A release counts once it has happened (its instant is at or before the time asked about):
    a computer knows only the delays it has already realised.
    """

    def __init__(self, window=ADAPT_WINDOW):
        self.window = int(window)
        self.samples = deque(maxlen=self.window + 1)
        self.delays = deque(maxlen=self.window)
        self.waiting = deque()                   # (release instant, delay), in release order

    def sampled(self, t):
        """Note a sample taken at ``t``."""
        self.samples.append(float(t))

    def released(self, t_sample, t_release):
        """Note that the output of the sample of ``t_sample`` takes effect at ``t_release``."""
        self.waiting.append((float(t_release), float(t_release) - float(t_sample)))

    def advance(self, now):
        """Count the releases that have happened by ``now`` (what :meth:`estimate` does first)."""
        while self.waiting and self.waiting[0][0] <= now:
            self.delays.append(self.waiting.popleft()[1])

    def estimate(self, now):
        """Return the :class:`DelayEstimate` at ``now`` (None before two samples and a release)."""
        self.advance(now)
        if len(self.samples) < 2 or not self.delays:
            return None
        d, d_se = _mean_se(self.delays)
        p, p_se = _mean_se(np.diff(np.asarray(self.samples)))
        return DelayEstimate(delays=len(self.delays), delay=d, delay_se=d_se, period=p,
                             period_se=p_se)


@dataclass(frozen=True)
class Design:
    """
    One change of design: at sample ``j`` (time ``t``) the advance went ``old`` -> ``new``.

    ``predicted_radius`` and ``error`` are the new design's largest |z| and principal-root
    error at the estimated timing ``delay``, ``period`` (and the gains of ``t``).
    """

    j: int
    t: float
    old: float
    new: float
    predicted_radius: float
    error: float
    delay: float
    period: float

    def to_dict(self):
        """Plain dict of the fields (JSON-ready)."""
        return asdict(self)


def principal_error(cfg, z):
    """
    Return the principal-root error of roots ``z`` (rows: designs) of the loop ``cfg``.

    For every root s_c of the continuous loop, the root of ``z`` nearest it in the s-plane
    (s = ln z / T): the largest of their relative distances |s - s_c| / |s_c|.
    """
    z = np.atleast_2d(np.asarray(z, dtype=complex))
    s = z_to_s(z, cfg.period)
    sc = np.asarray(cfg.continuous_roots(), dtype=complex)
    d = np.abs(s[:, :, None] - sc[None, None, :])
    d = np.where(np.isnan(d), np.inf, d)
    return np.max(np.min(d, axis=1) / np.maximum(np.abs(sc), 1e-300), axis=1)


def family_matrices(cfg, advances):
    """
    Return the loop matrices (stacked) of ``cfg``'s loop re-designed at each of ``advances``.

    Exact to rounding: the loop matrix is interpolated in the advance from degree + 1 loop
    models at Chebyshev nodes over the range asked (degree 1 for input compensation).
    """
    adv = np.asarray(advances, dtype=float)
    comp = cfg.compensator
    q = 1 if comp.kind == 'input' else comp.degree
    lo, hi = float(adv.min()), float(adv.max())
    if q == 0 or hi == lo:
        mats = np.repeat(loop_model(with_advance(cfg, lo)).matrix[0][None], adv.size, axis=0)
    else:
        k = np.arange(q + 1)
        nodes = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.cos((2 * k + 1) * math.pi / (2 * q + 2))
        basis = np.array([loop_model(with_advance(cfg, a)).matrix[0] for a in nodes])
        weights = np.ones((adv.size, q + 1))
        for i in range(q + 1):
            for m in range(q + 1):
                if m != i:
                    weights[:, i] *= (adv - nodes[m]) / (nodes[i] - nodes[m])
        mats = np.einsum('gk,kab->gab', weights, basis)
    return mats


def family_roots(cfg, advances):
    """Return the roots (rows) of ``cfg``'s loop re-designed at each of ``advances``."""
    return np.linalg.eigvals(family_matrices(cfg, advances))


def _evaluate(cfg, advances):
    z = family_roots(cfg, advances)
    radius = np.max(np.abs(z), axis=1)
    return radius, principal_error(cfg, z)


def redesign(mode, loop, estimate, margin=MARGIN):
    """
    Return (advance, largest |z|, principal-root error) of the design for ``estimate``.

    Parameters
    ----------
    mode : {'match', 'model'}
        The rule of the re-design.
    loop : LoopConfig
        The loop at the current gains, with the design in use (its period the nominal one).
    estimate : DelayEstimate
        The realised timing to design for.
    margin : float
        ``model``: keep the largest |z| below 1 - margin if any design can.

    """
    per, ratio = estimate.period, max(estimate.delay, 0.0) / estimate.period
    lo_adv, hi_adv = ADVANCE_RANGE
    at = loop.replace(period=per, tau_over_t=ratio)
    scale = 1.0
    if loop.compensator.kind == 'input':
        scale = per / loop.period       # the lead in nominal periods from that in T_hat
    if mode == 'match':
        if loop.compensator.kind == 'input':       # k = tau_hat + T_hat / 2
            adv = (max(estimate.delay, 0.0) + 0.5 * per) / loop.period
        else:
            adv = ratio + 0.5
        adv = min(max(adv, lo_adv), hi_adv)
        radius, err = _evaluate(at, [adv / scale])
        return float(adv), float(radius[0]), float(err[0])
    if mode != 'model':
        raise ValueError(f'no re-design for adapt mode {mode!r}')
    grid = np.arange(0.0, ratio + _SPAN + _STEP / 2, _STEP)
    best = _pick(*_evaluate(at, grid), margin)
    fine = np.clip(grid[best] + np.arange(-_STEP, _STEP + _FINE / 2, _FINE), lo_adv, hi_adv)
    radius, err = _evaluate(at, fine)
    i = _pick(radius, err, margin)
    return float(fine[i] * scale), float(radius[i]), float(err[i])


def _pick(radius, err, margin):
    """Index of the most accurate design below 1 - margin, else of the most stable."""
    ok = radius < 1.0 - margin
    if ok.any():
        return int(np.argmin(np.where(ok, err, np.inf)))
    return int(np.argmin(radius))
