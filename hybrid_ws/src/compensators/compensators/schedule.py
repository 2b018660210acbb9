"""
Schedules: M_Q(t), M_alpha(t) and the delay tau(t)/T, piecewise linear in problem time.

Text form (the ``--schedule`` option, the ``schedule`` run parameter and the recordings'
metadata): ``mq=T0:V0,T1:V1,...`` with further quantities after ``;``, e.g.
``mq=0:-0.2,40:-0.2,80:-1.0;ma=0:-1,80:-2`` or ``tau=0:1,10:1,60:2`` (tau/T rising from one
sample to two).  Times are problem seconds, strictly increasing from ``T0 >= 0``; before the
first breakpoint the first value holds, after the last the last.  Whether a value is allowed
is decided where the loop's rules live (:class:`~compensators.loopconfig.LoopConfig`), at
every breakpoint (a piecewise-linear schedule takes its extreme values there).
"""

from dataclasses import dataclass
import math

__all__ = ['DRIFT', 'GAINS', 'HELICOPTER', 'MAX_POINTS', 'piecewise_linear', 'QUANTITIES',
           'Schedule']

#: gains a schedule may drive (the pitch plant's), in canonical order
GAINS = ('mq', 'ma')
#: everything a schedule may drive, in canonical order: the gains and the delay tau/T
QUANTITIES = GAINS + ('tau',)
#: most breakpoints per gain
MAX_POINTS = 1000
#: the damping of a helicopter's pitch loop from hover (M_Q = -0.2) to top speed (M_Q = -1.0):
#: the schedule of the ``helicopter`` scenario, its tests and ``scripts/bench_guard``
HELICOPTER = 'mq=0:-0.2,40:-0.2,80:-1.0'
#: the delay of the ``drift`` scenario: one sample for 10 s, rising to two by 60 s
DRIFT = 'tau=0:1,10:1,60:2'


@dataclass(frozen=True)
class Schedule:
    """
    Piecewise-linear gains and delay in problem time.

    Attributes
    ----------
    gains : tuple of (str, tuple of (float, float))
        For each scheduled quantity (in :data:`QUANTITIES` order) its breakpoints
        (t, value).

    """

    gains: tuple

    @classmethod
    def parse(cls, text, error=ValueError):
        """
        Read the text form; ``error`` (a ValueError subclass) with one line if it is bad.

        Returns None for empty text (no schedule).
        """
        if not isinstance(text, str):
            raise error(f'schedule must be text, got {text!r}')
        if not text.strip():
            return None
        found = {}
        for part in text.split(';'):
            part = part.strip()
            if not part:
                continue
            name, sep, body = part.partition('=')
            name = name.strip()
            if not sep or name not in QUANTITIES:
                raise error(f'schedule {part!r}: expected NAME=T:V,T:V,... with NAME one of '
                            f'{", ".join(QUANTITIES)}')
            if name in found:
                raise error(f'schedule gives {name} twice')
            found[name] = _points(name, body, error)
        return cls(gains=tuple((g, found[g]) for g in QUANTITIES if g in found))

    @property
    def names(self):
        """Return the names of the scheduled quantities."""
        return tuple(g for g, _ in self.gains)

    @property
    def gain_names(self):
        """Return the names of the scheduled gains (not the delay)."""
        return tuple(g for g in self.names if g in GAINS)

    def without(self, name):
        """Return the schedule less quantity ``name`` (None if nothing is left)."""
        rest = tuple((g, pts) for g, pts in self.gains if g != name)
        return Schedule(gains=rest) if rest else None

    def points(self, name):
        """Return the breakpoints of gain ``name`` as (t, value) pairs (empty: not scheduled)."""
        return dict(self.gains).get(name, ())

    def value(self, name, t, default=None):
        """Quantity ``name`` at problem time ``t`` (``default`` if it is not scheduled)."""
        pts = self.points(name)
        return piecewise_linear(pts, t) if pts else default

    def text(self):
        """Canonical text form (parses back to an equal schedule)."""
        return ';'.join(f'{g}=' + ','.join(f'{t!r}:{v!r}' for t, v in pts)
                        for g, pts in self.gains)


def piecewise_linear(pts, t):
    """Value at ``t`` of breakpoints ``pts`` ((t, v), times increasing): held outside them."""
    if t <= pts[0][0]:
        return pts[0][1]
    for (t0, v0), (t1, v1) in zip(pts, pts[1:]):
        if t <= t1:
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    return pts[-1][1]


def _points(name, body, error):
    pts = []
    for item in body.split(','):
        t_text, sep, v_text = item.partition(':')
        try:
            t, v = float(t_text), float(v_text)
        except ValueError:
            raise error(f'schedule {name}: expected T:V pairs, got {item.strip()!r}') from None
        if not sep or not (math.isfinite(t) and math.isfinite(v)):
            raise error(f'schedule {name}: T and V must be finite numbers, got {item.strip()!r}')
        if t < 0:
            raise error(f'schedule {name}: times must be >= 0, got {t!r}')
        if pts and t <= pts[-1][0]:
            raise error(f'schedule {name}: times must increase, got {t!r} after {pts[-1][0]!r}')
        pts.append((t, v))
    if len(pts) > MAX_POINTS:
        raise error(f'schedule {name}: {len(pts)} breakpoints is more than {MAX_POINTS}')
    return tuple(pts)
