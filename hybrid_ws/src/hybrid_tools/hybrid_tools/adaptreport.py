"""
A moving delay in a recording: the realised delay, its live estimate, the designs in use.

The estimate is made again from the recorded instants (each output's sample instant and the
instant the plant applied it) by the computer's own estimator
(:class:`compensators.adapt.DelayEstimator`), so in lockstep it is the computer's estimate
exactly.  The design in use at each sample is the advance its output carries; its largest
|z| is that of the exact model at the sample's gains and realised delay.
"""

from compensators.adapt import adaptable, DelayEstimator, with_advance
from compensators.loop import eigenvalues
import numpy as np

__all__ = ['adapt_block', 'delay_track']

#: at most this many samples of a long run are evaluated by the exact model
_MAX_EVALUATIONS = 2000


def _design_loop(loop, adaptive, t, advance, ratio, taps=None):
    """Return the loop at ``t``'s gains, the design in use, the delay ``ratio`` (tau/T)."""
    here = loop.held_gains(t)
    if adaptive:
        here = with_advance(here, advance)
    elif taps is not None:                  # ATS: the taps in use
        here = here.replace(compensator='coeffs:' + ','.join(repr(float(c)) for c in taps))
    return here.with_design_pinned(ratio)


def delay_track(rec, o=None, taps=None):
    """
    Return the per-sample delay track of a recording (a dict of numpy arrays, sorted by j).

    ``j``, ``t``; ``delay`` (realised: applied minus sample instant, problem seconds; NaN for
    an output never applied), ``estimate`` and ``estimate_se`` (the computer's window
    estimate at that sample; NaN before it has one), ``advance`` (the design in use) and
    ``radius`` (the exact model's largest |z| for that design at the realised delay, the
    scheduled one where the output was not applied; NaN between evaluated samples of a long
    run).  ``taps`` (ATS: the taps in use at each sample, an (n, 3) array) makes the design
    in use those taps; without it an ATS loop is judged at its starting taps.
    """
    run, loop = rec.config, rec.config.loop
    if o is None:
        order = np.argsort(rec.output['j'], kind='stable')
        o = {k: v[order] for k, v in rec.output.items()}
    j = o['j'].astype(int)
    t = o['t_sample'].astype(float)
    applied = dict(zip(rec.applied['j'].astype(int).tolist(),
                       rec.applied['t_applied'].tolist()))
    est = DelayEstimator(run.adapt_window)
    n = j.size
    delay = np.full(n, np.nan)
    e_d, e_se = np.full(n, np.nan), np.full(n, np.nan)
    for k in range(n):
        est.sampled(t[k])
        e = est.estimate(t[k])
        if e is not None:
            e_d[k], e_se[k] = e.delay, e.delay_se
        ta = applied.get(int(j[k]))
        if ta is not None:
            delay[k] = ta - t[k]
            est.released(t[k], ta)
    adaptive = run.adaptation.active and adaptable(loop.compensator)
    adv = o['advance'].astype(float)
    laws = o['compensator'].astype(int)
    radius = np.full(n, np.nan)
    step = max(1, n // _MAX_EVALUATIONS)
    seen = {}
    for k in range(0, n, step):
        if laws[k] != 0:
            continue                      # a fallback's law: the guard's report says
        d = delay[k] if np.isfinite(delay[k]) else loop.tau_over_t_at(t[k]) * loop.period
        tap = tuple(taps[k]) if taps is not None else None
        key = (float(adv[k]) if adaptive else None, loop.gains_at(t[k]),
               round(d / loop.period, 12), tap)
        if key not in seen:
            z = eigenvalues(_design_loop(loop, adaptive, t[k], adv[k], key[2], tap),
                            np.array([loop.period]))[0]
            z = z[~np.isnan(z)]
            seen[key] = float(np.max(np.abs(z))) if z.size else 0.0
        radius[k] = seen[key]
    return {'j': j, 't': t, 'delay': delay, 'estimate': e_d, 'estimate_se': e_se,
            'advance': adv, 'radius': radius}


def adapt_block(rec, track):
    """
    Return the ``adapt`` block of ``hybrid analyze --json`` from a :func:`delay_track`.

    ``mode``, ``window``; ``estimate_error_max_over_t`` (the largest |estimate - realised
    delay| over T); ``designs``: each change of the advance the outputs carry (``j``, ``t``,
    ``advance``, and ``predicted_radius``, the largest |z| the computer predicted for it at
    its estimate, from its ``redesign`` report); ``min_margin`` (1 minus the largest |z| of
    the design in use at the realised delay, its smallest over the run), ``radius_max`` and
    ``first_unstable_t`` (where that largest |z| first reached 1; None if never).
    """
    run, loop = rec.config, rec.config.loop
    ok = np.isfinite(track['estimate']) & np.isfinite(track['delay'])
    err = (float(np.max(np.abs(track['estimate'][ok] - track['delay'][ok])) / loop.period)
           if ok.any() else None)
    said = {int(s['j']): s for s in rec.status
            if s.get('state') == 'redesign' and 'j' in s}
    adv, j, t = track['advance'], track['j'], track['t']
    designs = []
    for k in np.nonzero(np.diff(adv))[0] + 1:
        s = said.get(int(j[k]))
        designs.append({'j': int(j[k]), 't': float(t[k]), 'advance': float(adv[k]),
                        'predicted_radius': (None if s is None else
                                             float(s['predicted_radius']))})
    rad = track['radius']
    fin = np.isfinite(rad)
    hit = np.nonzero(fin & (rad >= 1.0))[0]
    return {'mode': run.adapt, 'window': run.adapt_window, 'tau_scheduled': loop.tau_scheduled,
            'estimate_error_max_over_t': err, 'designs': designs,
            'designs_reported': len(said),
            'min_margin': float(1.0 - np.max(rad[fin])) if fin.any() else None,
            'radius_max': float(np.max(rad[fin])) if fin.any() else None,
            'first_unstable_t': float(t[hit[0]]) if hit.size else None}
