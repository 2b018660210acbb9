"""
The stability atlas and the design advisor: limits and bounds over a plant parameter.

A point of the atlas is one loop: a value of a named plant parameter (pitch: ``mq`` or ``ma``;
another plant: any of its document's parameters), a delay tau/T and a compensator.  At each
point the stability limit and the accuracy bound are found exactly as ``hybrid limit`` and
``hybrid bound`` find them (:func:`~compensators.rates.stability_limit`,
:func:`~compensators.rates.accuracy_bound`: every rate of the scan in one batched eigenvalue
call); points are independent, so a caller may spread them over processes.

The advisor turns a range of conditions into a rate: for every compensator, the lowest sample
rate at which the loop is stable at every point of the range, and the lowest at which it is
also accurate everywhere.  Rates are compared as sample periods (a parameter may move the
natural frequency); they are reported in samples per cycle of the reference loop's natural
frequency (the loop as given, before the range is applied).
"""

from dataclasses import asdict, dataclass
import math

import numpy as np

from .compensator import parse_compensator, standard_compensators, SWITCHABLE_KINDS
from .rates import accuracy_bound, N_MAX, N_MIN, stability_limit
from .validate import ConfigError

__all__ = ['AtlasPoint', 'advise', 'Advice', 'atlas_grid', 'evaluate_point', 'point_loop',
           'CompensatorAdvice', 'range_values']


@dataclass(frozen=True)
class AtlasPoint:
    """
    One point of the atlas.

    Attributes
    ----------
    compensator : str
    param : str
    value, tau_over_t : float
    wn : float
        The loop's natural frequency at this point (rad/s).
    limit : float or None
        Samples per cycle (of ``wn``) below which the loop is unstable; None if stable at every
        rate of the scan (``stable_everywhere``) or unstable at all (``unstable_everywhere``).
    unstable_above : float or None
        Samples per cycle above which the loop is unstable again up to the scan's top (its
        continuous loop unstable, say): then it is stable from no rate on.
    bound : float or None
        Samples per cycle from which on it is accurate; None if accurate everywhere or
        nowhere (``accurate_everywhere``, ``inaccurate_everywhere``).
    error : str or None
        Why the point has no loop (for example a delay the compensator cannot take).

    """

    compensator: str
    param: str
    value: float
    tau_over_t: float
    wn: float = None
    limit: float = None
    stable_everywhere: bool = False
    unstable_everywhere: bool = False
    unstable_above: float = None
    bound: float = None
    accurate_everywhere: bool = False
    inaccurate_everywhere: bool = False
    error: str = None

    def to_dict(self):
        """Plain dict (JSON-ready)."""
        return asdict(self)

    def stable_from(self):
        """Lowest samples per cycle (of ``wn``) from which on it is stable; inf if never."""
        if self.error or self.unstable_everywhere or self.unstable_above is not None:
            return math.inf
        return N_MIN if self.stable_everywhere else self.limit

    def accurate_from(self):
        """Lowest samples per cycle from which on it is accurate and stable; inf if never."""
        if self.error or self.inaccurate_everywhere:
            return math.inf
        return N_MIN if self.accurate_everywhere else self.bound


def point_loop(loop, param, value, tau_over_t, compensator):
    """Return the loop of one atlas point (:class:`ConfigError` if there is none)."""
    return loop.for_compensator(compensator, tau_over_t).with_plant_params(**{param: value})


def evaluate_point(loop, param, value, tau_over_t, compensator, tolerance=0.10):
    """Stability limit and accuracy bound of one point as an :class:`AtlasPoint`."""
    base = {'compensator': compensator, 'param': param, 'value': float(value),
            'tau_over_t': float(0.0 if compensator == 'ideal' else tau_over_t)}
    try:
        cfg = point_loop(loop, param, value, tau_over_t, compensator)
    except ConfigError as e:
        return AtlasPoint(error=str(e), **base)
    lim = stability_limit(cfg)
    bnd = accuracy_bound(cfg, tolerance=tolerance)
    return AtlasPoint(wn=cfg.wn, limit=lim.samples_per_cycle,
                      stable_everywhere=lim.stable_everywhere,
                      unstable_everywhere=lim.unstable_everywhere,
                      unstable_above=lim.unstable_above,
                      bound=bnd.samples_per_cycle, accurate_everywhere=bnd.accurate_everywhere,
                      inaccurate_everywhere=bnd.inaccurate_everywhere, **base)


def atlas_grid(loop, param, values, tau_over_ts, compensators=None):
    """Return the points of an atlas, (compensator, param, value, tau/T) in a stable order."""
    comps = standard_compensators(loop) if compensators is None else tuple(compensators)
    out = []
    for comp in comps:
        taus = (0.0,) if comp == 'ideal' else tuple(tau_over_ts)
        for tau in taus:
            for v in values:
                out.append((comp, param, float(v), float(tau)))
    return out


@dataclass(frozen=True)
class CompensatorAdvice:
    """
    One compensator over the whole range.

    ``stable_from`` and ``accurate_from`` are samples per cycle of the reference natural
    frequency (None: at no rate up to the scan's top, ``n_max``); ``worst`` the point that
    sets ``accurate_from`` (else ``stable_from``); ``unusable`` why the compensator cannot run
    the loop somewhere in the range.
    """

    name: str
    stable_from: float = None
    accurate_from: float = None
    worst: dict = None
    unusable: str = None

    def to_dict(self):
        """Plain dict (JSON-ready)."""
        return asdict(self)


@dataclass(frozen=True)
class Advice:
    """
    What the advisor found: every compensator, and the recommendation.

    ``recommended`` is the compensator accurate everywhere at the lowest rate (ties: the
    lower stable rate), with ``samples_per_cycle`` and ``period``; if none is accurate
    everywhere, the one stable everywhere at the lowest rate (``accurate`` False); None if
    no compensator keeps the loop stable over the range.  ``ideal`` (no delay: the reference)
    and corrected inputs (an analog model of the law in the plant; with the exact model the
    whole law) are listed but never recommended; on a tie a digital-side law wins.
    """

    param: str
    low: float
    high: float
    tau_over_t: tuple
    reference_wn: float
    compensators: tuple
    recommended: dict = None
    points: tuple = ()

    def to_dict(self):
        """Plain dict (JSON-ready)."""
        return {'param': self.param, 'range': [self.low, self.high],
                'tau_over_t': list(self.tau_over_t), 'reference_wn': self.reference_wn,
                'compensators': [c.to_dict() for c in self.compensators],
                'recommended': self.recommended}


def _to_reference(n, wn, wn_ref):
    """Convert samples per cycle of ``wn`` to those of ``wn_ref`` (the same period)."""
    return n * wn / wn_ref


def advise(loop, param, low, high, tau_over_ts, points, compensators=None, n_values=13,
           tolerance=0.10):
    """
    Summarise atlas points over a range into :class:`Advice`.

    ``points`` are :class:`AtlasPoint` of :func:`atlas_grid` over ``np.linspace(low, high,
    n_values)`` (the caller computes them, in parallel if it likes).
    """
    wn_ref = loop.wn
    comps = standard_compensators(loop) if compensators is None else tuple(compensators)
    results = []
    for comp in comps:
        mine = [p for p in points if p.compensator == comp]
        bad = [p for p in mine if p.error]
        if bad:
            results.append(CompensatorAdvice(name=comp, unusable=bad[0].error))
            continue
        st = [(_to_reference(p.stable_from(), p.wn, wn_ref), p) for p in mine]
        ac = [(_to_reference(p.accurate_from(), p.wn, wn_ref), p) for p in mine]
        s_val, s_pt = max(st, key=lambda v: v[0])
        a_val, a_pt = max(ac, key=lambda v: v[0])
        # the point that decides: never stable there, else where accuracy needs the most
        worst = s_pt if not math.isfinite(s_val) else a_pt
        results.append(CompensatorAdvice(
            name=comp, stable_from=_finite_or_none(s_val, N_MAX),
            accurate_from=_finite_or_none(a_val, N_MAX),
            worst={'value': worst.value, 'tau_over_t': worst.tau_over_t, 'wn': worst.wn}))
    rec = None
    # ideal (no delay) is the reference, not a choice; corrected inputs move the law (or a
    # model of it) into the analog side: both reported, never recommended
    usable = [c for c in results if c.unusable is None and c.name != 'ideal' and
              parse_compensator(c.name).kind != 'corrected']
    accurate = [c for c in usable if c.accurate_from is not None]
    stable = [c for c in usable if c.stable_from is not None]

    def digital_first(c):               # on a tie, the law that needs nothing of the plant
        return 0 if parse_compensator(c.name).kind in SWITCHABLE_KINDS else 1
    if accurate:
        best = min(accurate, key=lambda c: (c.accurate_from, c.stable_from, digital_first(c)))
        n, ok = best.accurate_from, True
    elif stable:
        best = min(stable, key=lambda c: (c.stable_from, digital_first(c)))
        n, ok = best.stable_from, False
    else:
        best = None
    if best is not None:
        rec = {'name': best.name, 'samples_per_cycle': n, 'accurate': ok,
               'period': 2.0 * math.pi / (wn_ref * n), 'worst': best.worst}
    return Advice(param=param, low=float(low), high=float(high),
                  tau_over_t=tuple(float(v) for v in tau_over_ts), reference_wn=wn_ref,
                  compensators=tuple(results), recommended=rec, points=tuple(points))


def _finite_or_none(v, top):
    return float(v) if math.isfinite(v) and v <= top else None


def range_values(low, high, n_values):
    """Return the parameter values the advisor evaluates (both ends included)."""
    return [float(v) for v in np.linspace(low, high, n_values)]
