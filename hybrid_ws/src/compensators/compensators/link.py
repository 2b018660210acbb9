"""
Link faults between the computer's host and the plant's host (``--link``), as run settings.

Text form: comma-separated ``key=value`` items, e.g. ``loss=5,outage=20:0.5,rate=2mbit``:

* ``loss=P``: drop P % of the packets (0 < P < 100, in steps of 0.0001 %) on the link, in the
  directions given;
* ``outage=T:D``: the link goes down at T wall seconds after the plant's first state, for D
  seconds;
* ``rate=R``: limit the link to R bits/s (``kbit``, ``mbit`` suffixes), a token bucket;
* ``delay=D``, ``jitter=J``, ``dist=normal|uniform``, ``seed=S``: every message between the
  two is held D wall seconds (``ms`` suffix allowed) plus a jitter of scale J (normal: standard
  deviation J; uniform: within +-J), never below zero and never out of order, drawn from a
  generator seeded with S (default 0) by the project's link emulator; a latency that drifts
  is ``delay=T0:D0/T1:D1/...``: piecewise linear in wall seconds after the first message the
  link carries (the plant's first state), the first value before ``T0`` and the last after
  the last breakpoint (``/`` between breakpoints, as ``,`` separates the faults);
* ``dir=both|to_plant|to_computer``: the directions that ``loss``, ``rate``, ``delay`` and
  ``jitter`` act in (default both; an outage takes the whole link down).

What applies them (namespaces, nftables, tc, the link emulator node) is the launcher's; this
module only says what is allowed, with one line for anything else.
"""

from dataclasses import dataclass
import math
import re

from .schedule import piecewise_linear

__all__ = ['DIRECTIONS', 'DISTRIBUTIONS', 'LinkFaults', 'LOSS_STEP', 'MAX_DELAY',
           'MAX_DELAY_POINTS']

#: the resolution of ``loss`` (percent): the drop rule counts packets in millionths
LOSS_STEP = 1e-4

#: the directions a fault may act in
DIRECTIONS = ('both', 'to_plant', 'to_computer')
#: jitter distributions of the link emulator
DISTRIBUTIONS = ('normal', 'uniform')
#: the largest added delay or jitter (wall seconds)
MAX_DELAY = 10.0
#: most breakpoints of a drifting delay
MAX_DELAY_POINTS = 1000
_RATE = re.compile(r'^\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*(bit|kbit|mbit|gbit)?\s*$')
_UNITS = {None: 1.0, 'bit': 1.0, 'kbit': 1e3, 'mbit': 1e6, 'gbit': 1e9}


@dataclass(frozen=True)
class LinkFaults:
    """
    Faults of the computer-plant link.

    Attributes
    ----------
    loss : float
        Packets dropped, percent (0: none).
    outage_at, outage_for : float or None
        The link is down from ``outage_at`` wall seconds after the plant's first state, for
        ``outage_for`` seconds.
    rate : float or None
        Bits per second the link carries at most (None: unlimited).
    direction : str
        One of :data:`DIRECTIONS`, for ``loss``, ``rate``, ``delay`` and ``jitter``.
    delay, jitter : float
        Added delay and its jitter scale (wall seconds; 0: none).
    distribution : str
        One of :data:`DISTRIBUTIONS`.
    seed : int
        Seed of the jitter's generator.
    delay_schedule : tuple of (float, float)
        A drifting delay's breakpoints (wall seconds after the link's first message, delay in
        wall seconds); empty: ``delay`` holds throughout (with a schedule ``delay`` is its
        largest value).

    """

    loss: float = 0.0
    outage_at: float = None
    outage_for: float = None
    rate: float = None
    direction: str = 'both'
    delay: float = 0.0
    jitter: float = 0.0
    distribution: str = 'normal'
    seed: int = 0
    delay_schedule: tuple = ()

    def delay_at(self, t):
        """Return the added delay (wall seconds) ``t`` wall seconds after the first message."""
        pts = self.delay_schedule
        return piecewise_linear(pts, t) if pts else self.delay

    @property
    def emulated(self):
        """Tell whether the link emulator is needed (an added delay or jitter)."""
        return self.delay > 0 or self.jitter > 0

    @classmethod
    def parse(cls, text, error=ValueError):
        """Read the text form (None for ''); ``error`` with one line if it is bad."""
        if not isinstance(text, str):
            raise error(f'link faults must be text, got {text!r}')
        if not text.strip():
            return None
        kw = {}
        for item in text.split(','):
            key, sep, val = item.partition('=')
            key, val = key.strip(), val.strip()
            if not sep:
                raise error(f'link fault {item.strip()!r}: expected key=value (loss=P, '
                            'outage=T:D, rate=R, dir=D)')
            if key in kw or (key == 'outage' and 'outage_at' in kw) or (
                    key == 'dist' and 'distribution' in kw):
                raise error(f'link fault {key} given twice')
            if key == 'loss':
                v = _number(error, 'loss', val)
                if not 0.0 < v < 100.0:
                    raise error(f'link loss must be between 0 and 100 percent, got {val!r}')
                if abs(v / LOSS_STEP - round(v / LOSS_STEP)) > 1e-6 * v / LOSS_STEP:
                    raise error(f'link loss is set in steps of {LOSS_STEP:g} percent, got '
                                f'{val!r} (it would be rounded)')
                kw['loss'] = v
            elif key == 'outage':
                at, sep2, dur = val.partition(':')
                if not sep2:
                    raise error(f'link outage must be T:D (down at T s for D s), got {val!r}')
                kw['outage_at'] = _number(error, 'outage time', at)
                kw['outage_for'] = _number(error, 'outage duration', dur)
                if kw['outage_at'] < 0 or not 0 < kw['outage_for'] <= 3600:
                    raise error('link outage needs T >= 0 and 0 < D <= 3600 s, '
                                f'got {val!r}')
            elif key == 'rate':
                m = _RATE.match(val)
                if not m:
                    raise error(f'link rate must be a number of bits/s with an optional kbit, '
                                f'mbit or gbit suffix, got {val!r}')
                v = float(m.group(1)) * _UNITS[m.group(2)]
                if not math.isfinite(v) or not 8e3 <= v <= 1e11:
                    raise error(f'link rate must be 8kbit .. 100gbit, got {val!r}')
                kw['rate'] = v
            elif key == 'dir':
                if val not in DIRECTIONS:
                    raise error(f'link dir must be one of {", ".join(DIRECTIONS)}, got {val!r}')
                kw['direction'] = val
            elif key == 'delay' and ':' in val:
                kw['delay_schedule'] = pts = _delay_points(error, val)
                kw['delay'] = max(v for _, v in pts)
            elif key in ('delay', 'jitter'):
                kw[key] = _seconds(error, key, val)
            elif key == 'dist':
                if val not in DISTRIBUTIONS:
                    raise error(f'link dist must be one of {", ".join(DISTRIBUTIONS)}, '
                                f'got {val!r}')
                kw['distribution'] = val
            elif key == 'seed':
                try:
                    kw['seed'] = int(val)
                except ValueError:
                    raise error(f'link seed must be an integer, got {val!r}') from None
                if not 0 <= kw['seed'] < 2 ** 32:
                    raise error(f'link seed must be 0 .. 2^32 - 1, got {val!r}')
            else:
                raise error(f'unknown link fault {key!r} (allowed: loss, outage, rate, delay, '
                            'jitter, dist, seed, dir)')
        return cls(**kw)

    def text(self):
        """Canonical text form (parses back to an equal value)."""
        parts = []
        if self.loss:
            parts.append(f'loss={self.loss!r}')
        if self.outage_at is not None:
            parts.append(f'outage={self.outage_at!r}:{self.outage_for!r}')
        if self.rate is not None:
            parts.append(f'rate={self.rate!r}')
        if self.delay_schedule:
            parts.append('delay=' + '/'.join(f'{t!r}:{v!r}' for t, v in self.delay_schedule))
        elif self.delay:
            parts.append(f'delay={self.delay!r}')
        if self.jitter:
            parts.append(f'jitter={self.jitter!r}')
        if self.distribution != 'normal':
            parts.append(f'dist={self.distribution}')
        if self.seed:
            parts.append(f'seed={self.seed}')
        if self.direction != 'both':
            parts.append(f'dir={self.direction}')
        return ','.join(parts)


def _seconds(error, key, val):
    scale = 1e-3 if val.endswith('ms') else 1.0
    v = _number(error, key, val[:-2] if val.endswith('ms') else
                val[:-1] if val.endswith('s') else val) * scale
    if not 0 <= v <= MAX_DELAY:
        raise error(f'link {key} must be 0 .. {MAX_DELAY:g} s, got {val!r}')
    return v


def _delay_points(error, val):
    """Read a drifting delay, ``T:D/T:D/...`` (T in wall seconds, D with an optional ms)."""
    pts = []
    for item in val.split('/'):
        t_text, sep, d_text = item.partition(':')
        if not sep:
            raise error(f'link delay schedule: expected T:D/T:D/..., got {item.strip()!r}')
        t = _number(error, 'delay schedule time', t_text.strip())
        if t < 0 or (pts and t <= pts[-1][0]):
            raise error(f'link delay schedule: times must be >= 0 and increase, got {t!r}'
                        + (f' after {pts[-1][0]!r}' if pts else ''))
        pts.append((t, _seconds(error, 'delay', d_text.strip())))
    if len(pts) > MAX_DELAY_POINTS:
        raise error(f'link delay schedule: {len(pts)} breakpoints is more than '
                    f'{MAX_DELAY_POINTS}')
    return tuple(pts)


def _number(error, label, text):
    try:
        v = float(text)
    except ValueError:
        raise error(f'link {label} must be a number, got {text!r}') from None
    if not math.isfinite(v):
        raise error(f'link {label} must be finite, got {text!r}')
    return v
