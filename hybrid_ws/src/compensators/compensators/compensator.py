"""
Compensators: their names, their grammar and where each kind acts.

The text form is ``munroe:taps=4,degree=2``, ``corrected:mq=X``, ...; a kind acts in the
digital computer alone or on the analog side too.

:func:`parse_compensator` is the one reader of the text form; :data:`KINDS` the kinds every
table of the tests covers (``tests/unit/test_cases.py``).
"""

from dataclasses import dataclass

import numpy as np

from .ats import ats_taps, AtsSettings
from .design import munroe, PRESETS
from .grammar import key_values
from .params import param
from .validate import ConfigError, finite

__all__ = ['AUTO_FALLBACKS', 'Compensator', 'COMPENSATOR_HELP', 'KINDS', 'parse_compensator',
           'STANDARD_COMPENSATORS', 'standard_compensators', 'SWITCHABLE_KINDS']


COMPENSATOR_HELP = ('ideal, delay, linear, quadratic, munroe:taps=N,degree=Q[,advance=A], '
                    'coeffs:C0,C1,..., miura-iwata[:lead=L], foh, input[:lead=L], '
                    'corrected:mq=X,ma=Y, ats[:window=S,every=N,a1=S,a1max=S,threshold=X]')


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
    ats : AtsSettings or None
        The settings of the adaptive time series compensator (``preset`` 'ats', a filter
        whose three taps follow its fit: :mod:`compensators.ats`).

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
    ats: AtsSettings = None

    def filter_coeffs(self, tau_over_t, period=None):
        """Filter taps for a given tau/T (ATS: its starting taps at ``period``)."""
        if self.kind != 'filter':
            return np.array([1.0])
        if self.preset == 'ats':
            if period is None:
                raise ValueError('ats taps depend on the sample period')
            return np.array(ats_taps(self.ats.initial, period))
        if self.coeffs is not None:
            return np.array(self.coeffs, dtype=float)
        adv = self.advance if self.advance is not None else tau_over_t + 0.5
        if self.preset == 'ideal':
            return np.array([1.0])
        return munroe(self.taps, self.degree, adv)


def _kv(body, allowed, spec):
    out = {}
    for k, v in key_values(body, f'compensator {spec!r}', ConfigError):
        if k not in allowed:
            raise ConfigError(f'compensator {spec!r}: unknown key {k!r} '
                              f'(allowed: {", ".join(allowed)})')
        out[k] = v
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
            adv = finite('munroe advance', kv['advance'], *ADVANCE_RANGE)
            canon += f',advance={adv!r}'
        return Compensator(spec=canon, preset='munroe', taps=taps, degree=degree, advance=adv)
    if name == 'coeffs':
        parts = [p for p in body.split(',') if p.strip()]
        if not parts:
            raise ConfigError(f'compensator {s!r}: coeffs needs at least one number, '
                              'e.g. coeffs:2.5,-1.5')
        if len(parts) > 12:
            raise ConfigError(f'compensator {s!r}: at most 12 coefficients, got {len(parts)}')
        c = [finite(f'coefficient {i}', p, -COEFF_LIMIT, COEFF_LIMIT)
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
        lead = finite(f'{name} lead', kv['lead'], *LEAD_RANGE)
        return Compensator(spec=f'{name}:lead={lead!r}', kind=name, lead=lead)
    if name == 'ats':
        return _parse_ats(body, s)
    if name == 'corrected':
        kv = _kv(body, ('mq', 'ma'), s) if body else {}
        mq_p, ma_p = param('mq'), param('ma')
        mqh = finite('corrected mq', kv['mq'], mq_p.lo, mq_p.hi) if 'mq' in kv else None
        mah = finite('corrected ma', kv['ma'], ma_p.lo, 0.0) if 'ma' in kv else None
        canon = 'corrected'
        if kv:
            canon += ':' + ','.join(f'{k}={v!r}' for k, v in (('mq', mqh), ('ma', mah))
                                    if v is not None)
        return Compensator(spec=canon, kind='corrected', mq_hat=mqh, ma_hat=mah)
    raise ConfigError(f'unknown compensator {spec!r}; allowed: {COMPENSATOR_HELP}')


#: ranges of the ATS settings
_ATS_RANGES = {'window': (0.01, 100.0), 'every': (1, 10000), 'a1': (0.0, 10.0),
               'a1max': (1e-6, 10.0), 'threshold': (0.0, 1e6)}


def _parse_ats(body, spec):
    """Parse ``ats[:window=S,every=N,a1=S,a1max=S,threshold=X]``."""
    kv = _kv(body, tuple(_ATS_RANGES), spec) if body.strip() else {}
    vals = {}
    for key, (lo, hi) in _ATS_RANGES.items():
        if key not in kv:
            continue
        v = finite(f'ats {key}', kv[key], lo, hi)
        if key == 'every':
            if not float(v).is_integer():
                raise ConfigError(f'compensator {spec!r}: every must be a whole number of '
                                  'samples')
            v = int(v)
        vals[key] = v
    st = AtsSettings(**vals)
    if st.a1 > st.a1max:
        raise ConfigError(f'compensator {spec!r}: a1 = {st.a1!r} is above a1max = {st.a1max!r}')
    canon = 'ats' + (':' + ','.join(f'{k}={vals[k]!r}' for k in _ATS_RANGES if k in vals)
                     if vals else '')
    return Compensator(spec=canon, preset='ats', taps=3, degree=2, ats=st)
