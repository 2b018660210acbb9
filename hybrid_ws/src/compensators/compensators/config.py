"""
Validated description of one hybrid loop: plant, sample period, delay, compensator.

The same object is used by the analysis, the reference simulation and (serialised
with :meth:`LoopConfig.to_dict`) the ROS nodes and the MCAP recordings, so that what
is simulated is exactly what is analysed.
"""

from dataclasses import dataclass, field
import hashlib
import json
import math

import numpy as np

from .design import munroe, PRESETS
from .link import LinkFaults
from .params import (check_value, CLOCKS, finite_number, GUARD_POLICIES, MAX_STATES,
                     MAX_WALL_SECONDS, param, STATE_MESSAGE_BYTES)
from .plant import PITCH, plant_spec, PlantError
from .schedule import Schedule

__all__ = ['ConfigError', 'Compensator', 'LoopConfig', 'RunConfig', 'CLOCKS', 'parse_compensator',
           'COMPENSATOR_HELP', 'KINDS', 'GuardPolicy', 'SWITCHABLE_KINDS', 'AUTO_FALLBACKS',
           'STANDARD_COMPENSATORS', 'standard_compensators', 'config_digest']


class ConfigError(ValueError):
    """A configuration value is out of range; the message names it and what is allowed."""


COMPENSATOR_HELP = ('ideal, delay, linear, quadratic, munroe:taps=N,degree=Q[,advance=A], '
                    'coeffs:C0,C1,..., miura-iwata[:lead=L], foh, input[:lead=L], '
                    'corrected:mq=X,ma=Y')

#: compensator kinds: where the compensation acts
KINDS = ('filter', 'miura-iwata', 'foh', 'input', 'corrected')
#: kinds that act in the digital computer alone (the plant holds a plain staircase), so that a
#: running loop can switch between them at a sample instant without touching the plant
SWITCHABLE_KINDS = ('filter', 'input')
#: what ``fallback:auto`` chooses from (those of them the run's delay allows)
AUTO_FALLBACKS = ('delay', 'linear', 'quadratic', 'input', 'munroe:taps=3,degree=1',
                  'munroe:taps=4,degree=1', 'munroe:taps=4,degree=2')


#: the compensators a side-by-side comparison (compare, margin --all, atlas, advise) covers
STANDARD_COMPENSATORS = ('ideal', 'delay', 'linear', 'quadratic', 'miura-iwata', 'foh', 'input',
                         'corrected', 'corrected:mq=0,ma=-0.5')


def standard_compensators(loop):
    """Those of :data:`STANDARD_COMPENSATORS` the loop's plant takes (canonical names)."""
    out = []
    for spec in STANDARD_COMPENSATORS:
        try:
            loop.for_compensator(spec)
        except ConfigError:
            continue
        out.append(spec)
    return tuple(out)


def _finite(name, value, lo=None, hi=None):
    return finite_number(name, value, lo, hi, error=ConfigError)


def _check(name, value, label=None):
    return check_value(name, value, label=label, error=ConfigError)


def _gain(name, value, where=''):
    """Check a gain (``mq`` <= 0, ``ma`` < 0, both within the table's range)."""
    v = _finite(name + where, value)
    if name == 'ma' and v >= 0:
        raise ConfigError(f'ma (M_alpha){where} must be < 0 for an oscillatory plant, got {v!r}')
    if name == 'mq' and v > 0:
        raise ConfigError(f'mq (M_Q){where} must be <= 0 (a stable or undamped plant), '
                          f'got {v!r}')
    label = {'mq': 'mq (M_Q)', 'ma': 'ma (M_alpha)'}[name]
    return _check(name, v, label + where)


#: a Munroe advance is in steps; coefficients and analog-model values are bounded so that a
#: loop's values stay finite up to the overload limit
ADVANCE_RANGE = (-10.0, 100.0)
#: a Miura-Iwata or input-compensation lead, in sample periods
LEAD_RANGE = (0.0, 100.0)
COEFF_LIMIT = 1.0e6


@dataclass(frozen=True)
class Compensator:
    """
    A compensator choice, as parsed from its name.

    Attributes
    ----------
    spec : str
        Canonical name (``linear``, ``munroe:taps=3,degree=1``, ...).
    kind : str
        One of :data:`KINDS`.
    preset : str or None
        ``ideal``, ``delay``, ``linear``, ``quadratic`` or ``munroe`` for Munroe designs
        whose coefficients follow tau/T; None for explicit ``coeffs``.
    taps, degree : int
        Munroe design size (when ``preset`` is a Munroe design).
    advance : float or None
        Munroe advance in steps; None means tau/T + 1/2.
    coeffs : tuple of float or None
        Explicit filter taps for ``coeffs:``.
    mq_hat, ma_hat : float or None
        Analog model of ``corrected`` (None: the plant's own value).
    lead : float or None
        The lead k / T of ``miura-iwata`` and ``input`` in sample periods; None means
        tau/T + 1/2 (the design for the configured delay).

    """

    spec: str
    kind: str = 'filter'
    preset: str = None
    taps: int = 1
    degree: int = 0
    advance: float = None
    coeffs: tuple = None
    mq_hat: float = None
    ma_hat: float = None
    lead: float = None

    def filter_coeffs(self, tau_over_t):
        """Filter taps for a given tau/T (the output filter of the digital side)."""
        if self.kind != 'filter':
            return np.array([1.0])
        if self.coeffs is not None:
            return np.array(self.coeffs, dtype=float)
        adv = self.advance if self.advance is not None else tau_over_t + 0.5
        if self.preset == 'ideal':
            return np.array([1.0])
        return munroe(self.taps, self.degree, adv)


def _kv(body, allowed, spec):
    out = {}
    for part in body.split(','):
        if '=' not in part:
            raise ConfigError(f'compensator {spec!r}: expected key=value, got {part!r}')
        k, v = part.split('=', 1)
        k = k.strip()
        if k not in allowed:
            raise ConfigError(f'compensator {spec!r}: unknown key {k!r} '
                              f'(allowed: {", ".join(allowed)})')
        out[k] = v.strip()
    return out


def parse_compensator(spec):
    """
    Parse a compensator name into a :class:`Compensator`.

    Raises
    ------
    ConfigError
        For an unknown name or a bad parameter.

    """
    if isinstance(spec, Compensator):
        return spec
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f'compensator must be one of: {COMPENSATOR_HELP}; got {spec!r}')
    s = spec.strip()
    name, _, body = s.partition(':')
    name = name.strip().lower()
    if name in ('ideal', 'delay', 'linear', 'quadratic') and not body:
        taps, degree = PRESETS.get(name, (1, 0))
        return Compensator(spec=name, preset=name, taps=taps, degree=degree)
    if name == 'munroe':
        kv = _kv(body, ('taps', 'degree', 'advance'), s) if body else {}
        if 'taps' not in kv or 'degree' not in kv:
            raise ConfigError(f'compensator {s!r}: munroe needs taps=N,degree=Q[,advance=A]')
        try:
            taps, degree = int(kv['taps']), int(kv['degree'])
        except ValueError:
            raise ConfigError(f'compensator {s!r}: taps and degree must be integers') from None
        if taps < 1 or taps > 12:
            raise ConfigError(f'compensator {s!r}: taps must be 1..12, got {taps}')
        if not 0 <= degree <= taps - 1:
            raise ConfigError(f'compensator {s!r}: degree must be 0..taps-1 = {taps - 1}, '
                              f'got {degree}')
        adv = None
        canon = f'munroe:taps={taps},degree={degree}'
        if 'advance' in kv:
            adv = _finite('munroe advance', kv['advance'], *ADVANCE_RANGE)
            canon += f',advance={adv!r}'
        return Compensator(spec=canon, preset='munroe', taps=taps, degree=degree, advance=adv)
    if name == 'coeffs':
        parts = [p for p in body.split(',') if p.strip()]
        if not parts:
            raise ConfigError(f'compensator {s!r}: coeffs needs at least one number, '
                              'e.g. coeffs:2.5,-1.5')
        if len(parts) > 12:
            raise ConfigError(f'compensator {s!r}: at most 12 coefficients, got {len(parts)}')
        c = [_finite(f'coefficient {i}', p, -COEFF_LIMIT, COEFF_LIMIT)
             for i, p in enumerate(parts)]
        while len(c) > 1 and c[-1] == 0.0:
            c.pop()
        if all(v == 0.0 for v in c):
            raise ConfigError(f'compensator {s!r}: coefficients must not all be zero')
        return Compensator(spec='coeffs:' + ','.join(repr(v) for v in c), coeffs=tuple(c))
    if name == 'foh' and not body:
        return Compensator(spec=name, kind=name)
    if name in ('miura-iwata', 'input'):
        if not body:
            return Compensator(spec=name, kind=name)
        kv = _kv(body, ('lead',), s)
        if 'lead' not in kv:
            raise ConfigError(f'compensator {s!r}: {name} takes lead=L')
        lead = _finite(f'{name} lead', kv['lead'], *LEAD_RANGE)
        return Compensator(spec=f'{name}:lead={lead!r}', kind=name, lead=lead)
    if name == 'corrected':
        kv = _kv(body, ('mq', 'ma'), s) if body else {}
        mq_p, ma_p = param('mq'), param('ma')
        mqh = _finite('corrected mq', kv['mq'], mq_p.lo, mq_p.hi) if 'mq' in kv else None
        mah = _finite('corrected ma', kv['ma'], ma_p.lo, 0.0) if 'ma' in kv else None
        canon = 'corrected'
        if kv:
            canon += ':' + ','.join(f'{k}={v!r}' for k, v in (('mq', mqh), ('ma', mah))
                                    if v is not None)
        return Compensator(spec=canon, kind='corrected', mq_hat=mqh, ma_hat=mah)
    raise ConfigError(f'unknown compensator {spec!r}; allowed: {COMPENSATOR_HELP}')


@dataclass(frozen=True)
class LoopConfig:
    """
    One hybrid loop.

    Parameters
    ----------
    mq : float
        Damping derivative M_Q (1/s), ``<= 0`` (the pitch plant's; None for another plant).
    ma : float
        Stiffness derivative M_alpha (1/s^2), ``< 0`` (the pitch plant's; default -1).
    period : float
        Sample period T (problem seconds), ``> 0``.
    tau_over_t : float
        Computation delay as a multiple of T, ``>= 0`` (fractional and several samples allowed).
    compensator : Compensator or str
    q0, alpha0 : float
        Initial state of the pitch plant (defaults Q = 0, alpha = 1, as in the paper-style
        runs); another plant starts from its document's ``initial``.
    schedule : Schedule or str, optional
        Gains that change with problem time (:mod:`compensators.schedule`); ``mq``/``ma``
        must then equal the schedule's values at t = 0.  Every breakpoint is checked like
        ``mq``/``ma``.  With a schedule, ``corrected`` without an explicit analog model
        follows the scheduled gains.  Pitch plant only.
    plant : PlantSpec or str, optional
        The plant (:mod:`compensators.plant`): None or ``pitch`` for the paper's loop, whose
        parameters are ``mq`` and ``ma``; a preset name, a document or its canonical text
        otherwise.
    plant_params : mapping or tuple of (name, value), optional
        Values of the plant document's parameters (another plant than pitch).

    """

    mq: float = None
    ma: float = None
    period: float = None
    tau_over_t: float = 1.0
    compensator: Compensator = field(default_factory=lambda: parse_compensator('delay'))
    q0: float = None
    alpha0: float = None
    schedule: Schedule = None
    plant: object = None
    plant_params: tuple = ()

    def __post_init__(self):
        comp = parse_compensator(self.compensator)
        object.__setattr__(self, 'compensator', comp)
        try:
            spec = plant_spec(self.plant)
        except PlantError as e:
            raise ConfigError(str(e)) from None
        object.__setattr__(self, 'plant', spec)
        if not spec.is_pitch:
            self._init_general(spec, comp)
            return
        if self.plant_params:
            raise ConfigError("the pitch plant's parameters are mq (M_Q) and ma (M_alpha)")
        if self.mq is None:
            raise ConfigError('mq (M_Q) must be given')
        object.__setattr__(self, 'ma', -1.0 if self.ma is None else self.ma)
        object.__setattr__(self, 'q0', 0.0 if self.q0 is None else self.q0)
        object.__setattr__(self, 'alpha0', 1.0 if self.alpha0 is None else self.alpha0)
        ma, mq = _gain('ma', self.ma), _gain('mq', self.mq)
        sched = self.schedule
        if not isinstance(sched, Schedule):
            sched = Schedule.parse('' if sched is None else sched, error=ConfigError)
        if sched is not None:
            for name, pts in sched.gains:
                for t, v in pts:
                    _gain(name, v, f' (schedule, t = {t:g})')
                at0, own = sched.value(name, 0.0), {'mq': mq, 'ma': ma}[name]
                if at0 != own:
                    raise ConfigError(f'{name} = {own!r} disagrees with the schedule, which '
                                      f'gives {at0!r} at t = 0')
        object.__setattr__(self, 'schedule', sched)
        t, r = self._timing(comp)
        object.__setattr__(self, 'mq', mq)
        object.__setattr__(self, 'ma', ma)
        object.__setattr__(self, 'period', t)
        object.__setattr__(self, 'tau_over_t', r)
        object.__setattr__(self, 'q0', float(_check('q0', self.q0)))
        object.__setattr__(self, 'alpha0', float(_check('alpha0', self.alpha0)))
        if comp.kind == 'corrected':
            # an omitted analog-model gain is the plant's own; a scheduled one follows the
            # schedule (left None, resolved at each sample by model_at)
            follow = sched.names if sched is not None else ()
            mqh = comp.mq_hat if comp.mq_hat is not None or 'mq' in follow else mq
            mah = comp.ma_hat if comp.ma_hat is not None or 'ma' in follow else ma
            kv = ','.join(f'{k}={v!r}' for k, v in (('mq', mqh), ('ma', mah)) if v is not None)
            object.__setattr__(self, 'compensator', Compensator(
                spec='corrected' + (':' + kv if kv else ''), kind='corrected', mq_hat=mqh,
                ma_hat=mah))

    def _init_general(self, spec, comp):
        """Validate a loop of a plant other than pitch (its parameters, no pitch fields)."""
        name = spec.name
        for field_name in ('mq', 'ma', 'q0', 'alpha0'):
            if getattr(self, field_name) is not None:
                raise ConfigError(f'{field_name} belongs to the pitch plant; plant {name} takes '
                                  f'its own parameters ({", ".join(spec.parameter_names)})')
        if self.schedule:
            raise ConfigError(f'gain schedules are for the pitch plant; plant {name} has none')
        object.__setattr__(self, 'schedule', None)
        raw = self.plant_params
        pairs = raw.items() if isinstance(raw, dict) else raw
        try:
            params = spec.params(dict(pairs))
            model = spec.resolve(params)
        except (PlantError, TypeError, ValueError) as e:
            raise ConfigError(str(e)) from None
        object.__setattr__(self, 'plant_params', tuple(
            (k, v) for k, v in params.items() if v != dict(spec.defaults)[k]))
        object.__setattr__(self, '_model', model)
        if comp.kind == 'corrected' and (comp.mq_hat is not None or comp.ma_hat is not None):
            raise ConfigError(f"corrected:mq=,ma= name the pitch plant's gains; plant {name} "
                              'takes plain corrected (its analog model is its own law)')
        if comp.kind == 'corrected' and model.dynamic_law:
            raise ConfigError(f'corrected needs a static law m = K y; plant {name} has a '
                              'discrete law with states of its own')
        t, r = self._timing(comp)
        object.__setattr__(self, 'period', t)
        object.__setattr__(self, 'tau_over_t', r)

    def _timing(self, comp):
        """Return the checked (period, tau/T) for compensator ``comp``."""
        if self.period is None:
            raise ConfigError('period T (or samples per cycle) must be given')
        t = _finite('period', self.period)
        if t <= 0:
            raise ConfigError(f'period T must be > 0, got {t!r}')
        t = _check('period', t, 'period T')
        r = _finite('tau/T', self.tau_over_t)
        if r < 0:
            raise ConfigError(f'tau/T must be >= 0, got {r!r}')
        r = _check('tau_over_t', r, 'tau/T')
        if comp.preset == 'ideal' and r != 0:
            raise ConfigError('compensator ideal means no computation delay; tau/T must be 0, '
                              f'got {r!r}')
        return t, r

    @property
    def model(self):
        """Return the plant at this loop's parameters (:class:`~compensators.plant.Plant`)."""
        m = getattr(self, '_model', None)
        if m is None:
            m = PITCH.resolve({'mq': self.mq, 'ma': self.ma})
            object.__setattr__(self, '_model', m)
        return m

    @property
    def is_pitch(self):
        """Tell whether the plant is the paper's pitch loop."""
        return self.plant.is_pitch

    @property
    def plant_text(self):
        """Short label of the plant and its parameters (pitch: 'M_Q=-1 M_alpha=-1')."""
        if self.is_pitch:
            return f'M_Q={self.mq:g} M_alpha={self.ma:g}'
        changed = ', '.join(f'{k}={v:g}' for k, v in self.plant_params)
        return f'plant {self.plant.name}' + (f' ({changed})' if changed else '')

    @property
    def short_label(self):
        """Return the plant in a few characters (pitch: 'M_Q=-1'; else :attr:`plant_text`)."""
        return f'M_Q={self.mq:g}' if self.is_pitch else self.plant_text

    @property
    def x0(self):
        """Return the initial plant state (pitch: (q0, alpha0))."""
        if self.is_pitch:
            return np.array([self.q0, self.alpha0], dtype=float)
        return self.model.x0.copy()

    def replace(self, **changes):
        """Return the same loop with some constructor fields changed."""
        kw = {'mq': self.mq, 'ma': self.ma, 'period': self.period,
              'tau_over_t': self.tau_over_t, 'compensator': self.compensator, 'q0': self.q0,
              'alpha0': self.alpha0, 'schedule': self.schedule, 'plant': self.plant,
              'plant_params': self.plant_params}
        kw.update(changes)
        new = LoopConfig(**kw)
        m = getattr(self, '_model', None)
        if m is not None and getattr(new, '_model', None) is None and all(
                kw[k] == getattr(self, k) for k in ('mq', 'ma', 'plant', 'plant_params')):
            object.__setattr__(new, '_model', m)      # the same plant: resolved once
        return new

    # ---- the schedule ---------------------------------------------------------------------
    def gains_at(self, t):
        """(M_Q, M_alpha) at problem time ``t`` (constant without a schedule)."""
        if self.schedule is None:
            return self.mq, self.ma
        return (self.schedule.value('mq', t, self.mq), self.schedule.value('ma', t, self.ma))

    def model_at(self, t):
        """Analog model (M_Q_hat, M_alpha_hat) of ``corrected`` at ``t``; None otherwise."""
        comp = self.compensator
        if comp.kind != 'corrected':
            return None
        mq, ma = self.gains_at(t)
        return (mq if comp.mq_hat is None else comp.mq_hat,
                ma if comp.ma_hat is None else comp.ma_hat)

    def at(self, t):
        """Return the loop with the gains of time ``t`` held (no schedule): the model there."""
        if self.schedule is None:
            return self
        mq, ma = self.gains_at(t)
        comp = self.compensator
        if comp.kind == 'corrected':
            mqh, mah = self.model_at(t)
            comp = f'corrected:mq={mqh!r},ma={mah!r}'
        return LoopConfig(mq=mq, ma=ma, period=self.period, tau_over_t=self.tau_over_t,
                          compensator=comp, q0=self.q0, alpha0=self.alpha0)

    def for_compensator(self, compensator, tau_over_t=None):
        """
        Return the loop under another compensator for a comparison of compensators.

        The delay is ``tau_over_t`` (default this loop's; 0 for ``ideal``, the no-delay
        reference) and the gain schedule is left out (the gains of t = 0).
        """
        comp = parse_compensator(compensator)
        tau = self.tau_over_t if tau_over_t is None else tau_over_t
        return self.replace(compensator=comp, schedule=None,
                            tau_over_t=0.0 if comp.preset == 'ideal' else tau)

    def with_compensator(self, compensator):
        """Return the same loop (gains, schedule, timing, initial state), another compensator."""
        return self.replace(compensator=compensator)

    # ---- derived quantities -------------------------------------------------------------
    @property
    def wn(self):
        """Natural frequency samples per cycle count: sqrt(-M_alpha) for pitch (rad/s)."""
        if self.is_pitch:
            return math.sqrt(-self.ma)
        return self.model.wn

    @property
    def zeta(self):
        """Continuous damping ratio -M_Q / (2 wn) (pitch plant)."""
        return -self.mq / (2.0 * self.wn)

    @property
    def samples_per_cycle(self):
        """N = 2 pi / (wn T)."""
        return 2.0 * math.pi / (self.wn * self.period)

    @property
    def tau(self):
        """Return the computation delay tau in problem seconds."""
        return self.tau_over_t * self.period

    @property
    def lead(self):
        """Lead k / T of Miura-Iwata and input compensation: as given, or tau/T + 1/2."""
        lead = self.compensator.lead
        return self.tau_over_t + 0.5 if lead is None else lead

    @property
    def k_comp(self):
        """Compensation lead k = lead T (tau + T/2 unless the compensator pins it)."""
        return self.lead * self.period

    def with_design_pinned(self, tau_over_t, period=None):
        """
        Return the loop with another delay (and period) and the compensator as designed here.

        A filter keeps its taps (``coeffs:``), Miura-Iwata and input compensation their lead
        k in seconds; ``ideal`` (no delay) becomes the plain ``c = [1]``.  What a link's extra
        delay, or a realised timing, does to a loop designed for the nominal one.
        """
        comp = self.compensator
        period = self.period if period is None else period
        if comp.kind == 'filter':
            spec = 'coeffs:' + ','.join(repr(float(v)) for v in self.coeffs)
        elif comp.kind in ('miura-iwata', 'input'):
            spec = f'{comp.kind}:lead={self.k_comp / period!r}'
        else:
            spec = comp
        return self.replace(period=period, tau_over_t=tau_over_t, compensator=spec)

    def sample_time(self, j):
        """Problem time of sample j, j T."""
        return j * self.period

    def release_time(self, j):
        """
        Problem time at which output j takes effect, (j + tau/T) T.

        Computed this one way everywhere, so that a release and a sample that fall on the
        same instant (tau a multiple of T) compare equal and the tie rule applies.
        """
        return (j + self.tau_over_t) * self.period

    @property
    def coeffs(self):
        """Output filter taps c_0..c_{n-1} of the digital side."""
        return self.compensator.filter_coeffs(self.tau_over_t)

    def continuous_roots(self):
        """
        Roots of the ideal continuous loop (complex array).

        Pitch: M_Q/2 +- sqrt(M_alpha + M_Q^2/4); another plant: the eigenvalues of A + B K C.
        """
        if not self.is_pitch:
            return self.model.continuous_roots()
        disc = complex(self.ma + self.mq * self.mq / 4.0)
        r = np.sqrt(disc)
        return np.array([self.mq / 2.0 + r, self.mq / 2.0 - r])

    def with_samples_per_cycle(self, n):
        """Copy at another sample rate (same tau/T)."""
        if not self.is_pitch:
            return self.replace(period=_period_for(self.wn, n))
        return LoopConfig.make(self.mq, self.ma, samples_per_cycle=n, tau_over_t=self.tau_over_t,
                               compensator=self.compensator, q0=self.q0, alpha0=self.alpha0,
                               schedule=self.schedule)

    def with_plant_params(self, **params):
        """Copy with plant parameters changed (pitch: mq, ma), the period kept."""
        if self.is_pitch:
            return self.replace(**params)
        return self.replace(plant_params=dict(self.plant_params, **params))

    @classmethod
    def make(cls, mq=None, ma=None, samples_per_cycle=None, period=None, tau_over_t=None,
             compensator='delay', q0=None, alpha0=None, schedule=None, plant=None,
             plant_params=None):
        """
        Build from either a period or samples per cycle; tau/T defaults to 1 (0 for ideal).

        ``mq`` may be omitted when the schedule drives it (its value at t = 0 is taken);
        ``ma`` likewise, and defaults to -1 otherwise.  Another plant than pitch takes its
        parameters in ``plant_params``; without a period or samples per cycle it runs at its
        document's period, if it gives one.
        """
        comp = parse_compensator(compensator)
        try:
            spec = plant_spec(plant)
        except PlantError as e:
            raise ConfigError(str(e)) from None
        if not spec.is_pitch:
            if (samples_per_cycle is not None) and (period is not None):
                raise ConfigError('give exactly one of period T or samples per cycle')
            cfg_t = cls(plant=spec, plant_params=plant_params or (), mq=mq, ma=ma,
                        compensator=comp, q0=q0, alpha0=alpha0, schedule=schedule,
                        period=1.0 if period is None else period,
                        tau_over_t=0.0 if comp.preset == 'ideal' else 1.0)
            if samples_per_cycle is not None:
                n = _finite('samples per cycle', samples_per_cycle)
                if n < 2:
                    raise ConfigError(f'samples per cycle must be >= 2, got {n!r}')
                period = _period_for(cfg_t.wn, n)
            elif period is None:
                period = cfg_t.model.period
                if period is None:
                    raise ConfigError('give exactly one of period T or samples per cycle')
            if tau_over_t is None:
                tau_over_t = 0.0 if comp.preset == 'ideal' else 1.0
            return cfg_t.replace(period=period, tau_over_t=tau_over_t)
        if plant_params:
            raise ConfigError("the pitch plant's parameters are mq (M_Q) and ma (M_alpha)")
        q0 = 0.0 if q0 is None else q0
        alpha0 = 1.0 if alpha0 is None else alpha0
        if not isinstance(schedule, Schedule):
            schedule = Schedule.parse(schedule or '', error=ConfigError)
        if mq is None:
            if schedule is None or 'mq' not in schedule.names:
                raise ConfigError('mq (M_Q) must be given (or scheduled)')
            mq = schedule.value('mq', 0.0)
        if ma is None:
            ma = -1.0 if schedule is None else schedule.value('ma', 0.0, -1.0)
        if (samples_per_cycle is None) == (period is None):
            raise ConfigError('give exactly one of period T or samples per cycle')
        ma_f = _finite('ma', ma)
        if samples_per_cycle is not None:
            n = _finite('samples per cycle', samples_per_cycle)
            if n < 2:
                raise ConfigError(f'samples per cycle must be >= 2, got {n!r}')
            if ma_f >= 0:
                raise ConfigError('ma (M_alpha) must be < 0 for an oscillatory plant, '
                                  f'got {ma_f!r}')
            period = 2.0 * math.pi / (math.sqrt(-ma_f) * n)
            p = param('period')
            if not p.lo <= period <= p.hi:
                raise ConfigError(f'samples per cycle {n:g} gives T = {period:.3g} s, outside the '
                                  f'allowed period {p.describe_range()} s')
        if tau_over_t is None:
            tau_over_t = 0.0 if comp.preset == 'ideal' else 1.0
        return cls(mq=mq, ma=ma_f, period=period, tau_over_t=tau_over_t, compensator=comp,
                   q0=q0, alpha0=alpha0, schedule=schedule)

    def to_dict(self):
        """
        Plain-JSON form (what recordings and node parameters carry).

        The pitch plant is written as before (``plant`` ''); another plant carries its
        document's canonical text and its parameters, and no pitch fields.
        """
        if not self.is_pitch:
            return {'plant': self.plant.text, 'plant_params': json.dumps(
                        dict(self.plant_params), sort_keys=True) if self.plant_params else '',
                    'period': self.period, 'tau_over_t': self.tau_over_t,
                    'compensator': self.compensator.spec, 'schedule': ''}
        return {'mq': self.mq, 'ma': self.ma, 'period': self.period,
                'tau_over_t': self.tau_over_t, 'compensator': self.compensator.spec,
                'q0': self.q0, 'alpha0': self.alpha0,
                'schedule': '' if self.schedule is None else self.schedule.text(),
                'plant': '', 'plant_params': ''}

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`; raises :class:`ConfigError` on a missing or bad field."""
        try:
            plant = d.get('plant', '')
            if plant:
                raw = d.get('plant_params', '')
                try:
                    params = json.loads(raw) if raw else {}
                except ValueError:
                    raise ConfigError(f'plant parameters are not JSON: {raw!r}') from None
                if not isinstance(params, dict):
                    raise ConfigError(f'plant parameters must be a mapping, got {raw!r}')
                return cls(plant=plant, plant_params=params, period=d['period'],
                           tau_over_t=d['tau_over_t'], compensator=d['compensator'])
            return cls(mq=d['mq'], ma=d['ma'], period=d['period'], tau_over_t=d['tau_over_t'],
                       compensator=d['compensator'], q0=d.get('q0', 0.0),
                       alpha0=d.get('alpha0', 1.0), schedule=d.get('schedule', ''))
        except KeyError as e:
            raise ConfigError(f'loop configuration lacks field {e.args[0]!r}') from None
        except TypeError as e:
            raise ConfigError(f'loop configuration is malformed: {e}') from None


@dataclass(frozen=True)
class GuardPolicy:
    """
    What the stability guard does on ALARM, as parsed from the ``guard`` run parameter.

    Attributes
    ----------
    action : {'warn', 'stop', 'fallback'}
    target : Compensator or None
        The compensator of ``fallback:COMPENSATOR``; None for ``fallback:auto`` (and for
        ``warn``/``stop``).

    """

    action: str
    target: Compensator = None

    @property
    def auto(self):
        """Tell whether the fallback is chosen by the model (``fallback:auto``)."""
        return self.action == 'fallback' and self.target is None

    @property
    def text(self):
        """Canonical text form."""
        if self.action != 'fallback':
            return self.action
        return 'fallback:' + ('auto' if self.target is None else self.target.spec)

    @classmethod
    def parse(cls, text):
        """Read the text form; None for '' (no guard); :class:`ConfigError` if it is bad."""
        allowed = ', '.join(p for p in GUARD_POLICIES if p)
        if not isinstance(text, str):
            raise ConfigError(f'guard policy must be text ({allowed}), got {text!r}')
        t = text.strip()
        if not t:
            return None
        if t in ('warn', 'stop'):
            return cls(action=t)
        head, sep, body = t.partition(':')
        if head.strip() != 'fallback' or not sep:
            raise ConfigError(f'guard policy must be one of {allowed} (or empty for no guard), '
                              f'got {text!r}')
        if not body.strip():
            raise ConfigError('guard policy fallback needs a compensator or auto, e.g. '
                              'fallback:linear')
        if body.strip() == 'auto':
            return cls(action='fallback')
        try:
            comp = parse_compensator(body)
        except ConfigError as e:
            raise ConfigError(f'guard fallback: {e}') from None
        return cls(action='fallback', target=comp)


def config_digest(text):
    """Return the digest of a run configuration's JSON text (16 hex digits of its SHA-256)."""
    return hashlib.sha256(text.encode('utf-8')).hexdigest()[:16]


@dataclass(frozen=True)
class RunConfig:
    """
    One distributed run: the loop plus how it is run and for how long.

    Parameters
    ----------
    loop : LoopConfig
    clock : {'lockstep', 'wall'}
        ``lockstep``: simulated time, the plant advances only when every output due has
        arrived (deterministic); ``wall``: real timers, time-scaled.
    time_scale : float
        Problem seconds per wall second (wall clock only), > 0.
    cycles : float
        Run length in cycles of the continuous natural frequency, > 0.
    fine_steps : int
        Plant state publications per sample period (the plant's problem-time step is T/fine_steps).
    overload : float
        Overload limit on |Q| and |alpha|; the plant stops when it is exceeded.
    guard : str
        The stability guard's policy on ALARM (:class:`GuardPolicy`; canonical text kept);
        '' runs no guard.  A fallback needs the run's compensator and the fallback to act in
        the digital computer alone (:data:`SWITCHABLE_KINDS`).
    hosts : {'local', 'netns'}
        Every node on this host, or each in a network namespace of its own.
    link : str
        Faults of the computer-plant link (:class:`~compensators.link.LinkFaults`; canonical
        text kept); needs ``hosts='netns'``.
    loop_reader : {'reliable', 'reliable_newest', 'best_effort'}
        How the plant reads the outputs and the computer the states in a wall run (lockstep
        needs ``reliable``: it waits for every message).

    """

    loop: LoopConfig
    clock: str = 'lockstep'
    time_scale: float = 1.0
    cycles: float = 12.0
    fine_steps: int = 50
    overload: float = 1.0e4
    guard: str = ''
    hosts: str = 'local'
    link: str = ''
    loop_reader: str = 'reliable'

    def __post_init__(self):
        if not isinstance(self.loop, LoopConfig):
            raise ConfigError('run configuration needs a loop configuration')
        policy = GuardPolicy.parse(self.guard)
        object.__setattr__(self, 'guard', '' if policy is None else policy.text)
        _check('hosts', self.hosts, 'hosts')
        faults = LinkFaults.parse(self.link, error=ConfigError)
        if faults is not None and self.hosts != 'netns':
            raise ConfigError('link faults need the nodes on separate hosts (hosts netns)')
        object.__setattr__(self, 'link', '' if faults is None else faults.text())
        _check('loop_reader', self.loop_reader, 'loop reader')
        if self.loop_reader != 'reliable' and self.clock == 'lockstep':
            raise ConfigError('a lockstep run waits for every message: its loop readers must be '
                              'reliable (best_effort is for wall runs)')
        if policy is not None and policy.action == 'fallback':
            _check_fallback(self.loop, policy)
        if self.clock not in CLOCKS:
            raise ConfigError(f'clock must be one of {", ".join(CLOCKS)}, got {self.clock!r}')
        ts = _check('time_scale', self.time_scale, 'time scale')
        cy = _check('cycles', self.cycles)
        if isinstance(self.fine_steps, float) and not self.fine_steps.is_integer():
            raise ConfigError(f'fine steps must be an integer 1..1000, got {self.fine_steps!r}')
        fs = _check('fine_steps', self.fine_steps, 'fine steps')
        ov = _check('overload', self.overload, 'overload limit')
        object.__setattr__(self, 'time_scale', float(ts))
        object.__setattr__(self, 'cycles', float(cy))
        object.__setattr__(self, 'fine_steps', fs)
        object.__setattr__(self, 'overload', float(ov))
        states = self.n_states
        if states > MAX_STATES:
            raise ConfigError(
                f'run too large: {states:.3g} plant states (about '
                f'{states * STATE_MESSAGE_BYTES / 1e9:.3g} GB of recording) is beyond the '
                f'limit of {MAX_STATES:.0e}; use fewer cycles or fine steps')
        if self.clock == 'wall' and self.wall_seconds > MAX_WALL_SECONDS:
            raise ConfigError(f'run too long: {self.wall_seconds:.3g} wall seconds is beyond '
                              f'the limit of {MAX_WALL_SECONDS:.0f}; use fewer cycles or a '
                              'larger time scale')

    @property
    def link_faults(self):
        """Return the :class:`~compensators.link.LinkFaults` (None: a clean link)."""
        return LinkFaults.parse(self.link, error=ConfigError)

    @property
    def guard_policy(self):
        """Return the :class:`GuardPolicy` (None: no guard)."""
        return GuardPolicy.parse(self.guard)

    @property
    def compensators(self):
        """
        Compensators the run may use, the configured one first (index 0).

        A fallback switches the computer to another entry; the computer's outputs carry the
        index in effect, so a recording says which law produced every sample.
        """
        own = self.loop.compensator
        policy = self.guard_policy
        if policy is None or policy.action != 'fallback':
            return (own,)
        if policy.target is not None:
            return (own, policy.target)
        out = [own]
        for spec in AUTO_FALLBACKS:
            comp = parse_compensator(spec)
            if comp.spec != own.spec and _usable(self.loop, comp):
                out.append(comp)
        return tuple(out)

    @property
    def n_states(self):
        """Plant state messages the run publishes (about; lockstep exactly)."""
        return (self.n_samples - 1) * self.fine_steps + 1

    @property
    def wall_seconds(self):
        """Wall duration of a wall-clock run (problem time / time scale)."""
        return self.t_end / self.time_scale

    @property
    def t_end(self):
        """Problem time at which the run ends."""
        return self.cycles * 2.0 * math.pi / self.loop.wn

    def fine_time(self, i):
        """Problem time of the plant's i-th fine step; i = j * fine_steps is exactly j T."""
        return (i / self.fine_steps) * self.loop.period

    @property
    def n_samples(self):
        """Return the number of samples taken in [0, t_end]."""
        return int(math.floor(self.t_end / self.loop.period + 1e-9)) + 1

    def to_dict(self):
        d = dict(self.loop.to_dict())
        d.update(clock=self.clock, time_scale=self.time_scale, cycles=self.cycles,
                 fine_steps=self.fine_steps, overload=self.overload, guard=self.guard,
                 hosts=self.hosts, link=self.link, loop_reader=self.loop_reader)
        return d

    def to_json(self):
        """Return the run as the JSON text a recording's metadata holds (sorted keys)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    def digest(self):
        """
        Return a short digest of :meth:`to_json`: what a node says it ran.

        A recording's metadata holds the configuration text and the plant's start report this
        digest, so metadata edited after the run no longer matches (:func:`config_digest`).
        """
        return config_digest(self.to_json())

    @classmethod
    def from_dict(cls, d):
        loop = LoopConfig.from_dict(d)
        try:
            return cls(loop=loop, clock=d['clock'], time_scale=d['time_scale'], cycles=d['cycles'],
                       fine_steps=d['fine_steps'], overload=d['overload'],
                       guard=d.get('guard', ''), hosts=d.get('hosts', 'local'),
                       link=d.get('link', ''), loop_reader=d.get('loop_reader', 'reliable'))
        except KeyError as e:
            raise ConfigError(f'run configuration lacks field {e.args[0]!r}') from None


def _period_for(wn, n):
    """Sample period of ``n`` samples per cycle of ``wn``, checked against the table."""
    period = 2.0 * math.pi / (wn * n)
    p = param('period')
    if not p.lo <= period <= p.hi:
        raise ConfigError(f'samples per cycle {n:g} gives T = {period:.3g} s, outside the '
                          f'allowed period {p.describe_range()} s')
    return period


def _usable(loop, comp):
    try:
        loop.with_compensator(comp)
    except ConfigError:
        return False
    return True


def _check_fallback(loop, policy):
    own = loop.compensator
    if own.kind not in SWITCHABLE_KINDS:
        raise ConfigError(f'guard fallback needs a compensator that acts in the digital computer '
                          f'alone ({_switchable_text()}); {own.spec} acts in the analog plant')
    target = policy.target
    if target is None:
        return
    if target.kind not in SWITCHABLE_KINDS:
        raise ConfigError(f'guard fallback {target.spec} acts in the analog plant; a fallback '
                          f'must act in the digital computer alone ({_switchable_text()})')
    if target.spec == own.spec:
        raise ConfigError(f'guard fallback {target.spec} is the compensator the run already uses')
    try:
        loop.with_compensator(target)
    except ConfigError as e:
        raise ConfigError(f'guard fallback {target.spec}: {e}') from None


def _switchable_text():
    return 'filters such as delay, linear, quadratic, munroe, coeffs; or input'
