"""
Excitations: a known signal g(t) that drives the loop (ground motion, a test input).

The command line's ``--excite SPEC`` gives one of

* ``chirp:f0=HZ,f1=HZ,duration=S,amp=A``: ``amp sin(2 pi (f0 t + (f1 - f0) t^2 / (2 S)))`` for
  0 <= t <= S (a linear sweep), zero after;
* ``sine:f=HZ,amp=A``: ``amp sin(2 pi f t)`` for t >= 0;
* ``record:FILE.csv[,scale=S]``: a measured record, two columns (time in s, the signal, e.g.
  ground acceleration in m/s^2), linearly interpolated between its samples, zero outside them;
  carried by its samples and their SHA-256, so a recording needs no copy of the file;
* ``synthetic:seed=N,pga=G,duration=S[,wg=RAD_S,zg=Z,dt=S]``: a seeded ground motion, white
  noise through the Kanai-Tajimi soil filter (natural frequency ``wg``, default 15.6 rad/s;
  damping ``zg``, default 0.6: Tajimi's firm ground) under a Jennings-type envelope (a quadratic
  rise over the first 10 % of the duration, a plateau to 50 %, then an exponential decay,
  shifted to reach zero at the end), scaled so that its peak is ``pga`` in g (9.80665
  m/s^2); computed on steps of ``dt`` (default 0.005 s) and linearly interpolated.

Where the signal enters is the plant document's (``excitation:`` of :mod:`compensators.plant`):
the analog side's ``dx/dt = A x + B u + E g``, and the computer's law ``m = K y + F g`` (a
discrete law: its state takes ``B_e g`` and its output ``D_e g``).  The computer uses g at the
instant of the state it samples; the analog side integrates the linear interpolation of g's
values at the sample instants jT (a first-order hold, exact for a ramp), so the sampled loop
with its excitation is exactly ``s_{j+1} = M s_j + N0 g_j + N1 g_{j+1}``
(:func:`compensators.loop.loop_model`).
"""

from dataclasses import dataclass
import hashlib
import json
import math
import os

import numpy as np

from .params import finite_number
from .validate import ConfigError

__all__ = ['Excitation', 'ExcitationError', 'EXCITE_KINDS', 'EXCITE_HELP', 'parse_excitation',
           'MAX_RECORD_SAMPLES', 'STANDARD_GRAVITY']

#: the kinds of ``--excite``
EXCITE_KINDS = ('chirp', 'sine', 'record', 'synthetic')
#: the longest record (its samples travel in the run's parameters file)
MAX_RECORD_SAMPLES = 20000
#: the largest record file read
MAX_RECORD_BYTES = 4 << 20
#: g, for ``synthetic``'s ``pga``
STANDARD_GRAVITY = 9.80665
#: the longest synthetic motion (s)
MAX_SYNTHETIC_SECONDS = 600.0
EXCITE_HELP = ('an excitation: chirp:f0=HZ,f1=HZ,duration=S,amp=A | sine:f=HZ,amp=A | '
               'record:FILE.csv[,scale=S] | synthetic:seed=N,pga=G,duration=S[,wg=,zg=,dt=]')

_KEYS = {'chirp': (('f0', 'f1', 'duration', 'amp'), ()),
         'sine': (('f', 'amp'), ()),
         'record': ((), ('scale',)),
         'synthetic': (('seed', 'pga', 'duration'), ('wg', 'zg', 'dt'))}
_DEFAULTS = {'scale': 1.0, 'wg': 15.6, 'zg': 0.6, 'dt': 0.005}


class ExcitationError(ConfigError):
    """An excitation's text, its values or its record file are unusable; one line says why."""


def _number(kind, key, text):
    return finite_number(f'excitation {kind}: {key}', text, error=ExcitationError)


def _fields(kind, body):
    need, optional = _KEYS[kind]
    out = {}
    for item in [s for s in body.split(',') if s.strip()] if body else []:
        key, sep, val = item.partition('=')
        key = key.strip()
        if not sep:
            raise ExcitationError(f'excitation {kind}: expected KEY=VALUE, got {item.strip()!r}')
        if key not in need + optional:
            raise ExcitationError(f'excitation {kind}: unknown key {key!r} (keys: '
                                  f'{", ".join(need + optional)})')
        if key in out:
            raise ExcitationError(f'excitation {kind}: {key} is given twice')
        out[key] = _number(kind, key, val.strip())
    missing = [k for k in need if k not in out]
    if missing:
        raise ExcitationError(f'excitation {kind}: {", ".join(missing)} missing (give '
                              f'{",".join(k + "=" for k in need)})')
    for key in optional:
        out.setdefault(key, _DEFAULTS[key])
    return out


def read_record(path):
    """
    Read a record file: (times, values) as tuples of floats; :class:`ExcitationError` if bad.

    Two columns separated by a comma, a semicolon or blanks; blank lines and lines starting
    with ``#`` are skipped, and a first line that is not numbers is taken as a header.  Times
    must start at >= 0 and increase; every value must be finite.
    """
    try:
        if os.path.isdir(path):
            raise ExcitationError(f'excitation record: {path} is a directory, not a CSV file')
        size = os.path.getsize(path)
        if size > MAX_RECORD_BYTES:
            raise ExcitationError(f'excitation record: {path} is {size} bytes; at most '
                                  f'{MAX_RECORD_BYTES}')
        with open(path, 'rb') as fh:
            raw = fh.read()
    except OSError as e:
        raise ExcitationError(f'excitation record: cannot read {path}: '
                              f'{e.strerror or e}') from None
    try:
        text = raw.decode('utf-8-sig')
    except UnicodeDecodeError:
        raise ExcitationError(f'excitation record: {path} is not text (UTF-8 CSV)') from None
    times, values = [], []
    first = True
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith('#'):
            continue
        cols = s.replace(';', ',').replace(',', ' ').split()
        try:
            nums = [float(c) for c in cols]
        except ValueError:
            if first:
                first = False
                continue                            # a header
            raise ExcitationError(f'excitation record: {path} line {lineno}: not numbers: '
                                  f'{s[:60]!r}') from None
        first = False
        if len(nums) != 2:
            raise ExcitationError(f'excitation record: {path} line {lineno}: expected two '
                                  f'columns (time, value), got {len(nums)}')
        if not all(math.isfinite(v) for v in nums):
            raise ExcitationError(f'excitation record: {path} line {lineno}: a value is not '
                                  'finite')
        if times and nums[0] <= times[-1]:
            raise ExcitationError(f'excitation record: {path} line {lineno}: time '
                                  f'{nums[0]:g} does not increase (previous {times[-1]:g})')
        if not times and nums[0] < 0:
            raise ExcitationError(f'excitation record: {path} line {lineno}: time must start '
                                  f'at >= 0, got {nums[0]:g}')
        times.append(nums[0])
        values.append(nums[1])
        if len(times) > MAX_RECORD_SAMPLES:
            raise ExcitationError(f'excitation record: {path} has more than '
                                  f'{MAX_RECORD_SAMPLES} samples')
    if len(times) < 2:
        raise ExcitationError(f'excitation record: {path} has {len(times)} sample(s); at '
                              'least two are needed')
    return tuple(times), tuple(values)


def _digest(times, values):
    h = hashlib.sha256()
    h.update(np.asarray(times, dtype='<f8').tobytes())
    h.update(np.asarray(values, dtype='<f8').tobytes())
    return h.hexdigest()


def synthetic_motion(seed, pga, duration, wg=15.6, zg=0.6, dt=0.005):
    """
    Return (times, values) of the seeded synthetic ground motion (m/s^2), peak ``pga`` g.

    White noise (``numpy.random.default_rng(seed)``, standard normal, held over each step)
    drives the Kanai-Tajimi filter ``x'' + 2 zg wg x' + wg^2 x = -w``, whose absolute
    acceleration ``-(2 zg wg x' + wg^2 x)`` is the motion, integrated exactly per step; an
    envelope shapes it and it is scaled to the peak.
    """
    n = int(math.floor(duration / dt + 1e-9)) + 1
    rng = np.random.default_rng(int(seed))
    noise = rng.standard_normal(n)
    # the exact step of the filter for a held input (a 2 x 2 system: closed form)
    a = np.array([[0.0, 1.0], [-wg * wg, -2.0 * zg * wg]])
    from .linalg import expm
    aug = np.zeros((3, 3))
    aug[:2, :2] = a
    aug[1, 2] = -1.0
    e = expm(aug[None, :, :] * dt)[0]
    p00, p01, p10, p11, g0, g1 = e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2]
    x = v = 0.0
    out = np.empty(n)
    for k in range(n):
        out[k] = -(2.0 * zg * wg * v + wg * wg * x)
        w = float(noise[k])
        x, v = p00 * x + p01 * v + g0 * w, p10 * x + p11 * v + g1 * w
    t = np.arange(n) * dt
    t1, t2 = 0.1 * duration, 0.5 * duration
    c = math.log(20.0) / max(duration - t2, dt)
    # the decay shifted so that it reaches zero at the end: the motion does not stop on a step
    decay = (np.exp(-c * (t - t2)) - 0.05) / 0.95
    env = np.where(t < t1, (t / t1) ** 2, np.where(t <= t2, 1.0, np.maximum(decay, 0.0)))
    out = out * env
    peak = float(np.max(np.abs(out)))
    out = out * (pga * STANDARD_GRAVITY / peak) if peak > 0 else out
    return tuple(float(v) for v in t), tuple(float(v) for v in out)


@dataclass(frozen=True)
class Excitation:
    """
    A validated excitation: what drives the loop, as one canonical description.

    Attributes
    ----------
    kind : {'chirp', 'sine', 'record', 'synthetic'}
    params : tuple of (name, value)
        Sorted by name (the record's ``scale``; the synthetic's model parameters).
    times, values : tuple of float
        A record's samples (as read, before ``scale``); empty for the other kinds (a synthetic
        motion is generated again from its seed).
    source : str
        The record file's name as given (for the reader; not part of the signal).
    sha256 : str
        The record's digest over its samples (little-endian doubles, times then values).

    """

    kind: str
    params: tuple
    times: tuple = ()
    values: tuple = ()
    source: str = ''
    sha256: str = ''

    def __post_init__(self):
        p = dict(self.params)
        if self.kind not in EXCITE_KINDS:
            raise ExcitationError(f'excitation must be one of {", ".join(EXCITE_KINDS)}, got '
                                  f'{self.kind!r}')
        if self.kind == 'chirp':
            if p['f0'] < 0 or p['f1'] <= 0:
                raise ExcitationError('excitation chirp: f0 must be >= 0 and f1 > 0 (Hz)')
            if p['duration'] <= 0:
                raise ExcitationError('excitation chirp: duration must be > 0 (s)')
        if self.kind == 'sine' and p['f'] <= 0:
            raise ExcitationError('excitation sine: f must be > 0 (Hz)')
        if self.kind == 'synthetic':
            if p['seed'] < 0 or not float(p['seed']).is_integer() or p['seed'] >= 2 ** 63:
                raise ExcitationError('excitation synthetic: seed must be a whole number >= 0')
            if p['pga'] <= 0:
                raise ExcitationError('excitation synthetic: pga must be > 0 (g)')
            if not 0 < p['duration'] <= MAX_SYNTHETIC_SECONDS:
                raise ExcitationError('excitation synthetic: duration must be in (0, '
                                      f'{MAX_SYNTHETIC_SECONDS:g}] s')
            if p['wg'] <= 0 or p['zg'] <= 0 or not 0 < p['dt'] <= 0.1 * p['duration']:
                raise ExcitationError('excitation synthetic: wg and zg must be > 0 and dt in '
                                      '(0, duration/10]')
        if self.kind == 'record':
            if len(self.times) != len(self.values) or len(self.times) < 2:
                raise ExcitationError('excitation record: needs at least two samples')
            if self.sha256 and self.sha256 != _digest(self.times, self.values):
                raise ExcitationError('excitation record: its samples do not match their '
                                      'SHA-256 (the configuration was altered)')
            object.__setattr__(self, 'sha256', _digest(self.times, self.values))
        object.__setattr__(self, '_cache', None)

    # ---- the signal --------------------------------------------------------------------------
    @property
    def spec(self):
        """Return the short text form (a record by its digest and length)."""
        p = dict(self.params)
        if self.kind == 'record':
            return (f'record:{os.path.basename(self.source) or "?"},scale={p["scale"]!r}'
                    f' ({len(self.times)} samples, sha256 {self.sha256[:12]})')
        return self.kind + ':' + ','.join(f'{k}={v!r}' for k, v in self.params)

    def _samples(self):
        c = self._cache
        if c is None:
            p = dict(self.params)
            if self.kind == 'record':
                c = (np.asarray(self.times, dtype=float),
                     np.asarray(self.values, dtype=float) * p['scale'])
            else:
                t, v = synthetic_motion(p['seed'], p['pga'], p['duration'], p['wg'], p['zg'],
                                        p['dt'])
                c = (np.asarray(t), np.asarray(v))
            object.__setattr__(self, '_cache', c)
        return c

    @property
    def duration(self):
        """Return the time after which the signal is zero (inf for a sine)."""
        p = dict(self.params)
        if self.kind == 'sine':
            return math.inf
        if self.kind in ('chirp', 'synthetic'):
            return p['duration']
        return float(self.times[-1])

    @property
    def highest_frequency(self):
        """Return the highest frequency the signal is made of (Hz; None: a broadband one)."""
        p = dict(self.params)
        if self.kind == 'chirp':
            return max(p['f0'], p['f1'])
        if self.kind == 'sine':
            return p['f']
        return None

    def at(self, t):
        """Return g at problem time(s) ``t`` (a float for a float, else an array)."""
        scalar = np.ndim(t) == 0
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p = dict(self.params)
        if self.kind == 'sine':
            g = np.where(t >= 0, p['amp'] * np.sin(2.0 * math.pi * p['f'] * t), 0.0)
        elif self.kind == 'chirp':
            d = p['duration']
            ph = p['f0'] * t + (p['f1'] - p['f0']) * t * t / (2.0 * d)
            g = np.where((t >= 0) & (t <= d), p['amp'] * np.sin(2.0 * math.pi * ph), 0.0)
        else:
            ts, vs = self._samples()
            g = np.where((t >= ts[0]) & (t <= ts[-1]), np.interp(t, ts, vs), 0.0)
        return float(g[0]) if scalar else g

    def check_period(self, period):
        """Refuse a sample period whose Nyquist frequency is below the signal's content."""
        f = self.highest_frequency
        if f is not None and f >= 0.5 / period:
            raise ExcitationError(f'excitation {self.kind}: {f:g} Hz is at or above the Nyquist '
                                  f'frequency of T = {period:g} s ({0.5 / period:g} Hz): the '
                                  'loop would see an alias')

    # ---- the text a configuration carries -----------------------------------------------------
    def to_text(self):
        """Return the canonical JSON text (a record with its samples)."""
        d = {'kind': self.kind, 'params': dict(self.params)}
        if self.kind == 'record':
            d.update(times=list(self.times), values=list(self.values),
                     source=os.path.basename(self.source), sha256=self.sha256)
        return json.dumps(d, sort_keys=True, separators=(',', ':'))

    @classmethod
    def from_text(cls, text):
        """Inverse of :meth:`to_text`; :class:`ExcitationError` if it is not one."""
        try:
            d = json.loads(text)
            params = d['params']
            kind = d['kind']
            if not isinstance(params, dict) or kind not in EXCITE_KINDS:
                raise ValueError('bad fields')
            checked = _fields(kind, ','.join(f'{k}={v!r}' for k, v in params.items()))
            return cls(kind=kind, params=tuple(sorted(checked.items())),
                       times=tuple(float(v) for v in d.get('times', ())),
                       values=tuple(float(v) for v in d.get('values', ())),
                       source=str(d.get('source', '')), sha256=str(d.get('sha256', '')))
        except ExcitationError:
            raise
        except (TypeError, ValueError, KeyError, AttributeError):
            raise ExcitationError('excitation: the configuration text is not an excitation '
                                  f'({str(text)[:60]!r})') from None


def parse_excitation(value):
    """
    Return the :class:`Excitation` of a ``--excite`` text, its JSON text, or None for ''.

    A record's file is read here (:func:`read_record`); everything else is checked as text.
    """
    if value is None or isinstance(value, Excitation):
        return value
    if not isinstance(value, str):
        raise ExcitationError(f'excitation must be text ({EXCITE_HELP}), got {value!r}')
    s = value.strip()
    if not s:
        return None
    if s.startswith('{'):
        return Excitation.from_text(s)
    kind, sep, body = s.partition(':')
    kind = kind.strip()
    if kind not in EXCITE_KINDS:
        raise ExcitationError(f'excitation must be one of {", ".join(EXCITE_KINDS)}, got '
                              f'{kind!r} ({EXCITE_HELP})')
    if kind == 'record':
        path, _, rest = body.partition(',')
        path = path.strip()
        if not path:
            raise ExcitationError('excitation record: give the file, record:FILE.csv')
        fields = _fields(kind, rest)
        times, values = read_record(path)
        return Excitation(kind=kind, params=tuple(sorted(fields.items())), times=times,
                          values=values, source=os.path.basename(path))
    if not sep:
        raise ExcitationError(f'excitation {kind}: give its values ({EXCITE_HELP})')
    fields = _fields(kind, body)
    return Excitation(kind=kind, params=tuple(sorted(fields.items())))
