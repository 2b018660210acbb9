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
import stat

import numpy as np

from .grammar import whole_number
from .params import finite_number
from .validate import ConfigError

__all__ = ['Excitation', 'ExcitationError', 'EXCITE_KINDS', 'EXCITE_HELP', 'parse_excitation',
           'check_record', 'read_record', 'MAX_RECORD_SAMPLES', 'MAX_SYNTHETIC_SAMPLES',
           'STANDARD_GRAVITY']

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
#: the largest seed of a synthetic motion (numpy's generators take any whole number >= 0)
MAX_SEED = 2 ** 63 - 1
#: the most samples of a synthetic motion.  It is made again from its seed in every process
#: that uses it (the check here, each node at start, the analysis), at about 1.5 us and 170
#: bytes a step (measured on an idle core: 120 001 steps in 0.15 s, 1.2 million in 1.8 s and
#: 200 MB), so this bound keeps that near a third of a second and 35 MB a process (dt = 1e-6
#: asked 4.47 GiB of every node).  The longest motion at the default step (600 s at 5 ms:
#: 120 001 samples) is inside it; a finer step is for a shorter motion (60 s at 0.5 ms)
MAX_SYNTHETIC_SAMPLES = 200000
EXCITE_HELP = ('an excitation: chirp:f0=HZ,f1=HZ,duration=S,amp=A | sine:f=HZ,amp=A | '
               'record:FILE.csv[,scale=S] | synthetic:seed=N,pga=G,duration=S[,wg=,zg=,dt=]')

_KEYS = {'chirp': (('f0', 'f1', 'duration', 'amp'), ()),
         'sine': (('f', 'amp'), ()),
         'record': ((), ('scale',)),
         'synthetic': (('seed', 'pga', 'duration'), ('wg', 'zg', 'dt'))}
_DEFAULTS = {'scale': 1.0, 'wg': 15.6, 'zg': 0.6, 'dt': 0.005}
#: the fields of an excitation's canonical JSON text (:meth:`Excitation.to_text`)
_JSON_FIELDS = ('kind', 'params', 'times', 'values', 'source', 'sha256')


class ExcitationError(ConfigError):
    """An excitation's text, its values or its record file are unusable; one line says why."""


def _number(kind, key, value):
    return finite_number(f'excitation {kind}: {key}', value, error=ExcitationError)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _as_float(v):
    """Return a JSON number as a float (an integer too large for one: inf, refused later)."""
    try:
        return float(v)
    except OverflowError:
        return math.inf


def _pairs(kind, body):
    """Split ``KEY=VALUE,...`` text into (key, value text) pairs."""
    out = []
    for item in [s for s in body.split(',') if s.strip()] if body else []:
        key, sep, val = item.partition('=')
        if not sep:
            raise ExcitationError(f'excitation {kind}: expected KEY=VALUE, got {item.strip()!r}')
        out.append((key.strip(), val.strip()))
    return out


def _fields(kind, pairs, numbers_only=False):
    """
    Return the checked values of ``pairs`` with the optional ones' defaults filled in.

    Every key is one of the kind's, given once; every value is a finite number (with
    ``numbers_only``, a number already, not text: the JSON form).
    """
    need, optional = _KEYS[kind]
    out = {}
    for key, val in pairs:
        if key not in need + optional:
            raise ExcitationError(f'excitation {kind}: unknown key {key!r} (keys: '
                                  f'{", ".join(need + optional)})')
        if key in out:
            raise ExcitationError(f'excitation {kind}: {key} is given twice')
        if numbers_only and not _is_number(val):
            raise ExcitationError(f'excitation {kind}: {key} must be a number, got '
                                  f'{str(val)[:40]!r}')
        if key == 'seed':           # an exact whole number: 2**53 + 1 is not 2**53
            out[key] = whole_number(f'excitation {kind}: seed', val, 0, MAX_SEED,
                                    error=ExcitationError)
            continue
        out[key] = _number(kind, key, _as_float(val) if _is_number(val) else val)
    missing = [k for k in need if k not in out]
    if missing:
        raise ExcitationError(f'excitation {kind}: {", ".join(missing)} missing (give '
                              f'{",".join(k + "=" for k in need)})')
    for key in optional:
        out.setdefault(key, _DEFAULTS[key])
    return out


def _record_body(body):
    """
    Split a record's ``FILE[,scale=S]`` into the file and its options.

    The options are the trailing ``KEY=VALUE`` items whose key is a record's; what is before
    them is the file, which may hold commas (``record:el centro, 1940.csv,scale=2``).
    """
    items = body.split(',')
    keys = _KEYS['record'][0] + _KEYS['record'][1]
    opts = []
    while len(items) > 1:
        key, sep, _ = items[-1].partition('=')
        if not sep or key.strip() not in keys:
            break
        opts.insert(0, items.pop())
    return ','.join(items).strip(), ','.join(opts)


def _shown(path):
    """Return a file name as an error line shows it (one line: escaped if not printable)."""
    path = str(path)
    return path if path.isprintable() else repr(path)


def check_record(times, values, scale, whole='its samples', where=None):
    """
    Refuse a record that cannot drive a loop: the one check of every record, however given.

    At least two and at most :data:`MAX_RECORD_SAMPLES` samples, every time and value finite,
    times from >= 0 and increasing, every value times ``scale`` finite.  An error says where
    (``where(i, column)``: column 1 the time, 2 the value of sample i), never what is there:
    a file's content is not echoed.

    Parameters
    ----------
    times, values : sequence of float
        The samples: time (s) and value.
    scale : float
        The factor the values are used with.
    whole : str
        The record as a whole, for the messages about its length.
    where : callable, optional
        ``where(i, column)``: the place of sample ``i``'s column; default ``sample i+1``'s
        time or value.

    """
    if where is None:
        def where(i, col):
            return f'sample {i + 1} ({("time", "value")[col - 1]})'
    n = len(times)
    if n != len(values):
        raise ExcitationError(f'excitation record: {whole}: {n} times but {len(values)} values')
    if n < 2:
        raise ExcitationError(f'excitation record: {whole} has {n} sample(s); at least two are '
                              'needed')
    if n > MAX_RECORD_SAMPLES:
        raise ExcitationError(f'excitation record: {whole} has more than {MAX_RECORD_SAMPLES} '
                              'samples')
    prev = None
    for i, (t, v) in enumerate(zip(times, values)):
        for col, x in ((1, t), (2, v)):
            if not math.isfinite(x):
                raise ExcitationError(f'excitation record: {where(i, col)}: not finite')
        if prev is None and t < 0:
            raise ExcitationError(f'excitation record: {where(i, 1)}: the time must start at '
                                  '>= 0')
        if prev is not None and t <= prev:
            raise ExcitationError(f'excitation record: {where(i, 1)}: the time does not '
                                  'increase')
        if not math.isfinite(v * scale):
            raise ExcitationError(f'excitation record: {where(i, 2)}: the value times scale = '
                                  f'{scale!r} overflows')
        prev = t


def _read_bounded(path):
    """
    Return the bytes of a regular file of at most :data:`MAX_RECORD_BYTES`.

    It is opened without blocking (a FIFO without a writer does not hold it), its kind checked
    before a byte is read (no FIFO, device or socket is read: /dev/zero would never end), and
    read to at most the limit plus one byte (a file whose size says 0, as in /proc, too).
    """
    name = _shown(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_NOCTTY', 0) | getattr(os, 'O_CLOEXEC', 0)
    try:
        fd = os.open(path, flags)
    except OSError as e:
        hint = (" (a record's options follow the file: FILE,scale=S)"
                if ',' in str(path) and e.errno == 2 else '')
        raise ExcitationError(f'excitation record: cannot read {name}: '
                              f'{e.strerror or e}{hint}') from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ExcitationError(f'excitation record: {name} is a directory, not a CSV file')
        if not stat.S_ISREG(st.st_mode):
            raise ExcitationError(f'excitation record: {name} is not a regular file (a FIFO, '
                                  'device or socket is not read)')
        if st.st_size > MAX_RECORD_BYTES:
            raise ExcitationError(f'excitation record: {name} is {st.st_size} bytes; at most '
                                  f'{MAX_RECORD_BYTES}')
        chunks, total = [], 0
        while total <= MAX_RECORD_BYTES:
            b = os.read(fd, MAX_RECORD_BYTES + 1 - total)
            if not b:
                break
            chunks.append(b)
            total += len(b)
        if total > MAX_RECORD_BYTES:
            raise ExcitationError(f'excitation record: {name} has more than '
                                  f'{MAX_RECORD_BYTES} bytes')
        return b''.join(chunks)
    except OSError as e:
        raise ExcitationError(f'excitation record: cannot read {name}: '
                              f'{e.strerror or e}') from None
    finally:
        os.close(fd)


def read_record(path, scale=1.0):
    """
    Read a record file: (times, values) as tuples of floats; :class:`ExcitationError` if bad.

    Two columns separated by a comma, a semicolon or blanks; blank lines and lines starting
    with ``#`` are skipped, and a first line that is not numbers is taken as a header.  Only a
    regular file is read, and at most :data:`MAX_RECORD_BYTES`.  The samples pass
    :func:`check_record` (with ``scale``); an error names the file, line and column, never
    what is written there.
    """
    name = _shown(path)
    raw = _read_bounded(path)
    try:
        text = raw.decode('utf-8-sig')
    except UnicodeDecodeError:
        raise ExcitationError(f'excitation record: {name} is not text (UTF-8 CSV)') from None
    times, values, lines = [], [], []
    first = True
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith('#'):
            continue
        cols = s.replace(';', ',').replace(',', ' ').split()
        nums = []
        for col, c in enumerate(cols, 1):
            try:
                nums.append(float(c))
            except ValueError:
                break
        if len(nums) < len(cols):
            if first:
                first = False
                continue                            # a header
            raise ExcitationError(f'excitation record: {name} line {lineno}, column '
                                  f'{len(nums) + 1}: not a number')
        first = False
        if len(nums) != 2:
            raise ExcitationError(f'excitation record: {name} line {lineno}: expected two '
                                  f'columns (time, value), got {len(nums)}')
        times.append(nums[0])
        values.append(nums[1])
        lines.append(lineno)
        if len(times) > MAX_RECORD_SAMPLES:
            raise ExcitationError(f'excitation record: {name} has more than '
                                  f'{MAX_RECORD_SAMPLES} samples')
    check_record(times, values, scale, whole=name,
                 where=lambda i, col: f'{name} line {lines[i]}, column {col}')
    return tuple(times), tuple(values)


def _digest(times, values):
    h = hashlib.sha256()
    h.update(np.asarray(times, dtype='<f8').tobytes())
    h.update(np.asarray(values, dtype='<f8').tobytes())
    return h.hexdigest()


def synthetic_steps(duration, dt):
    """Return the number of samples of a synthetic motion (inf if it is not a count)."""
    q = duration / dt
    return int(math.floor(q + 1e-9)) + 1 if q < MAX_SYNTHETIC_SAMPLES else math.inf


def synthetic_motion(seed, pga, duration, wg=15.6, zg=0.6, dt=0.005):
    """
    Return (times, values) of the seeded synthetic ground motion (m/s^2), peak ``pga`` g.

    White noise (``numpy.random.default_rng(seed)``, standard normal, held over each step)
    drives the Kanai-Tajimi filter ``x'' + 2 zg wg x' + wg^2 x = -w``, whose absolute
    acceleration ``-(2 zg wg x' + wg^2 x)`` is the motion, integrated exactly per step; an
    envelope shapes it and it is scaled to the peak.
    """
    n = synthetic_steps(duration, dt)
    if n > MAX_SYNTHETIC_SAMPLES:
        raise ExcitationError(f'excitation synthetic: at most {MAX_SYNTHETIC_SAMPLES} samples '
                              f'(duration/dt + 1); duration = {duration!r} s on dt = {dt!r} s '
                              'is more')
    with np.errstate(all='ignore'):      # extreme values: checked finite by Excitation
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
        if self.kind not in EXCITE_KINDS:
            raise ExcitationError(f'excitation must be one of {", ".join(EXCITE_KINDS)}, got '
                                  f'{str(self.kind)[:40]!r}')
        p = _fields(self.kind, list(self.params))
        object.__setattr__(self, 'params', tuple(sorted(p.items())))
        object.__setattr__(self, '_cache', None)
        if self.kind == 'chirp':
            if p['f0'] < 0 or p['f1'] <= 0:
                raise ExcitationError('excitation chirp: f0 must be >= 0 and f1 > 0 (Hz)')
            if p['duration'] <= 0:
                raise ExcitationError('excitation chirp: duration must be > 0 (s)')
        if self.kind == 'sine' and p['f'] <= 0:
            raise ExcitationError('excitation sine: f must be > 0 (Hz)')
        if self.kind == 'synthetic':
            self._check_synthetic(p)
        if self.kind != 'record':
            if self.times or self.values:
                raise ExcitationError(f'excitation {self.kind}: has no samples (a record has)')
            return
        times = tuple(float(v) for v in self.times)
        values = tuple(float(v) for v in self.values)
        check_record(times, values, p['scale'])
        object.__setattr__(self, 'times', times)
        object.__setattr__(self, 'values', values)
        if self.sha256 and self.sha256 != _digest(times, values):
            raise ExcitationError('excitation record: its samples do not match their '
                                  'SHA-256 (the configuration was altered)')
        object.__setattr__(self, 'sha256', _digest(times, values))

    def _check_synthetic(self, p):
        """Refuse a synthetic motion whose samples would be too many or not finite."""
        whole_number('excitation synthetic: seed', p['seed'], 0, MAX_SEED, error=ExcitationError)
        if p['pga'] <= 0:
            raise ExcitationError('excitation synthetic: pga must be > 0 (g)')
        if not math.isfinite(p['pga'] * STANDARD_GRAVITY):
            raise ExcitationError(f'excitation synthetic: pga = {p["pga"]!r} g overflows in '
                                  'm/s^2')
        if not 0 < p['duration'] <= MAX_SYNTHETIC_SECONDS:
            raise ExcitationError('excitation synthetic: duration must be in (0, '
                                  f'{MAX_SYNTHETIC_SECONDS:g}] s')
        if p['wg'] <= 0 or p['zg'] <= 0 or not 0 < p['dt'] <= 0.1 * p['duration']:
            raise ExcitationError('excitation synthetic: wg and zg must be > 0 and dt in '
                                  '(0, duration/10]')
        if not (math.isfinite(p['wg'] * p['wg']) and math.isfinite(2.0 * p['zg'] * p['wg'])):
            raise ExcitationError(f'excitation synthetic: wg = {p["wg"]!r} rad/s, zg = '
                                  f'{p["zg"]!r}: the soil filter\'s wg^2 or 2 zg wg overflows')
        if synthetic_steps(p['duration'], p['dt']) > MAX_SYNTHETIC_SAMPLES:
            raise ExcitationError(f'excitation synthetic: at most {MAX_SYNTHETIC_SAMPLES} '
                                  f'samples (duration/dt + 1); duration = {p["duration"]!r} s '
                                  f'on dt = {p["dt"]!r} s is more')
        # made here, once (bounded above), so that a motion that is not finite is refused now
        # and not in every node after the start
        t, g = self._samples()
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(t))):
            raise ExcitationError('excitation synthetic: its samples are not finite with these '
                                  'values of wg, zg and dt')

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
        """
        Inverse of :meth:`to_text`; :class:`ExcitationError` if it is not one.

        The same checks as the short text form's and a record file's (:func:`check_record`):
        numbers as JSON numbers, each key once.
        """
        def once(pairs):
            d = {}
            for k, v in pairs:
                if k in d:
                    raise ExcitationError(f'excitation: {str(k)[:40]!r} is given twice in its '
                                          'JSON text')
                d[k] = v
            return d
        try:
            d = json.loads(text, object_pairs_hook=once)
        except (json.JSONDecodeError, RecursionError):
            d = None
        if not isinstance(d, dict) or not isinstance(d.get('params'), dict):
            raise ExcitationError('excitation: the configuration text is not an excitation '
                                  f'({str(text)[:60]!r})')
        unknown = [k for k in d if k not in _JSON_FIELDS]
        if unknown:
            raise ExcitationError(f'excitation: unknown field {str(unknown[0])[:40]!r} in its '
                                  f'JSON text (fields: {", ".join(_JSON_FIELDS)})')
        kind = d.get('kind')
        if kind not in EXCITE_KINDS:
            raise ExcitationError(f'excitation must be one of {", ".join(EXCITE_KINDS)}, got '
                                  f'{str(kind)[:40]!r}')
        checked = _fields(kind, list(d['params'].items()), numbers_only=True)
        samples = []
        for name in ('times', 'values'):
            col = d.get(name, [])
            if not isinstance(col, list) or not all(_is_number(v) for v in col):
                raise ExcitationError(f'excitation {kind}: {name} must be a list of numbers')
            samples.append(tuple(_as_float(v) for v in col))
        for name in ('source', 'sha256'):
            if not isinstance(d.get(name, ''), str):
                raise ExcitationError(f'excitation {kind}: {name} must be text')
        return cls(kind=kind, params=tuple(sorted(checked.items())), times=samples[0],
                   values=samples[1], source=d.get('source', ''), sha256=d.get('sha256', ''))


def parse_excitation(value):
    """
    Return the :class:`Excitation` of a ``--excite`` text, its JSON text, or None for ''.

    A record's file is read here (:func:`read_record`; its name may hold commas: the options
    are the trailing ``scale=`` item); every form passes the same checks (:class:`Excitation`).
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
        path, rest = _record_body(body)
        if not path:
            raise ExcitationError('excitation record: give the file, record:FILE.csv')
        fields = _fields(kind, _pairs(kind, rest))
        times, values = read_record(path, fields['scale'])
        return Excitation(kind=kind, params=tuple(sorted(fields.items())), times=times,
                          values=values, source=os.path.basename(path))
    if not sep:
        raise ExcitationError(f'excitation {kind}: give its values ({EXCITE_HELP})')
    fields = _fields(kind, _pairs(kind, body))
    return Excitation(kind=kind, params=tuple(sorted(fields.items())))
