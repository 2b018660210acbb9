"""
Root and error analysis of a recorded run (no ROS needed).

The closed-loop roots are identified from the recorded sampled signals alone with a
multi-channel matrix-pencil (Ho-Kalman) fit: after its initial disturbance the loop runs
free, so its sampled signals are sums of modes z_i^j.  The model order is where the
Hankel singular values drop most above a noise floor set by the clock (rounding for
lockstep, timing jitter for wall runs); the fit is never given the analytic roots.
"""

import json
import math

from compensators import ConfigError
from compensators.adapt import adaptable, with_advance
from compensators.guard import GuardSettings
from compensators.identify import (fit_residual, IdentificationError, identify_modes,
                                   scaled_channels)
from compensators.loop import z_to_s
from compensators.rates import (complex_pairs, delay_margin, roots as analytic_roots,
                                spectral_radius)
from compensators.runconfig import config_digest
from compensators.sim import BUMPLESS_SAMPLES, DigitalComputer, forced_response, ideal_solution
from hybrid_common import topics as tp
import numpy as np

from .adaptreport import adapt_block, delay_track
from .benchreport import criteria_block
from .errors import ToolError
from .integrity import sequence_check

__all__ = ['AnalysisError', 'analyze', 'clean_stretch', 'completeness', 'consistency',
           'final_reports', 'guard_events', 'guard_final', 'is_verdict', 'timing', 'timing_counts',
           'VERDICTS', 'windowed_roots', 'switches']

#: verdicts of an analysis: the loop's stability, or why it cannot be given for the whole run
VERDICTS = ('stable', 'UNSTABLE', 'INCOMPLETE', 'MISMATCH')


def is_verdict(verdict):
    """Return True for a verdict on the whole run (``stable`` or ``UNSTABLE``)."""
    return verdict in VERDICTS[:2]


#: an excited run whose free response is below this share of its samples started at rest:
#: there is nothing free to identify roots from
FREE_SHARE_MIN = 1e-9
#: relative tolerance of the lockstep self-consistency checks (rounding is ~1e-15)
CONSISTENCY_TOL = 1e-9


class AnalysisError(ToolError):
    """The recording does not hold enough of a run to analyse."""


def _stats(v):
    v = np.asarray(v, dtype=float)
    if v.size == 0:
        return None
    return {'mean': float(v.mean()), 'p50': float(np.percentile(v, 50)),
            'p99': float(np.percentile(v, 99)), 'max': float(v.max()), 'min': float(v.min()),
            'std': float(v.std()), 'n': int(v.size)}


def final_reports(rec):
    """(plant's done/overload status, computer's final report) from the recording, or None."""
    plant = next((s for s in reversed(rec.status) if tp.is_plant_final(s)), None)
    comp = next((s for s in reversed(rec.status) if tp.is_computer_final(s)), None)
    return plant, comp


def guard_final(rec):
    """Return the stability guard's final report from the recording, or None."""
    return next((s for s in reversed(rec.status) if tp.is_guard_final(s)), None)


def _unapplied(out, ap, loop, t_state):
    """Count the outputs never applied: due inside the run, and due after its end."""
    applied = set(ap['j'].astype(int).tolist())
    end = float(np.max(t_state)) if np.size(t_state) else -np.inf
    inside = after = 0
    for j, ts in zip(out['j'].astype(int).tolist(), out['t_sample'].tolist()):
        if j not in applied:
            if ts + loop.tau_over_t_at(ts) * loop.period > end:
                after += 1
            else:
                inside += 1
    return {'not_applied': inside, 'due_after_end': after}


def timing_counts(t):
    """
    Return the line of a run's timing and integrity counts, as summaries print it.

    ``not applied`` counts outputs due inside the run that the plant never applied; the
    outputs of the last samples, due after the plant's last step, are told apart.
    """
    after = t.get('due_after_end', 0)
    late = f' (and {after} due after the last step)' if after else ''
    line = (f'overruns {t.get("overruns", 0)}, missed {t.get("missed", 0)}, '
            f'stale {t.get("stale", 0)}, late holds {t.get("late_holds", 0)}, '
            f'not applied {t.get("not_applied", 0)}{late}, messages lost {t.get("lost", 0)}, '
            f'reordered {t.get("reordered", 0)}')
    if t.get('skipped_stale'):
        line += f', stale outputs skipped {t["skipped_stale"]} (newest-output policy)'
    return line


def timing(rec, stretch=None):
    """
    Realised sample period and release delay (problem seconds) and message integrity.

    ``stretch`` (a boolean mask over the outputs sorted by j) limits the timing to the clean
    samples; the integrity counts always cover the whole recording, from sequence number 0
    to the publishers' final counters where the recording has them.
    """
    out, ap = rec.output, rec.applied
    order = np.argsort(out['j'], kind='stable')
    j_s, t_s = out['j'][order], out['t_sample'][order]
    if stretch is not None:
        j_s, t_s = j_s[stretch], t_s[stretch]
    period = np.diff(t_s)
    delay, behind = [], []
    loop = rec.config.loop
    if ap['j'].size and j_s.size:
        ts_by_j = dict(zip(j_s.astype(int), t_s))
        pairs = [(ta, ts_by_j[int(j)]) for j, ta in zip(ap['j'], ap['t_applied'])
                 if int(j) in ts_by_j]
        delay = [ta - ts for ta, ts in pairs]
        # how long after its due instant (the scheduled delay's) each output took effect
        behind = [ta - ts - loop.tau_over_t_at(ts) * loop.period for ta, ts in pairs]
    res = {'period': _stats(period), 'delay': _stats(delay),
           # each applied output's delay less the scheduled one at its sample
           'delay_beyond_scheduled': _stats(behind),
           'nominal_period': loop.period, 'nominal_delay': loop.tau,
           # outputs that took effect more than half a period after their due instant: the
           # plant held the one before for that long (a late or lost-and-resent output)
           'late_holds': int(np.sum(np.asarray(behind) > 0.5 * loop.period))
           if rec.config.clock == 'wall' else 0,
           # outputs the plant never applied (a best-effort reader does not wait for a resend)
           # among those due inside the run; the last samples' outputs fall due after the
           # plant's last step and are counted apart, as nothing went wrong with them
           **_unapplied(out, ap, loop, rec.state['t'])}
    plant, comp = final_reports(rec)
    sent = tp.sent_counts(plant, comp, rec.config.clock, guard_final(rec))
    integrity = {}
    topics = [(tp.STATE, rec.state), (tp.OUTPUT, rec.output), (tp.APPLIED, rec.applied)]
    if rec.config.guard:
        topics.append((tp.GUARD_STATUS, rec.guard))
    for name, cols in topics:
        chk = sequence_check(cols['seq'], expected=sent.get(name))
        integrity[name] = dict(chk.to_dict(), sent=sent.get(name))
    res['messages'] = integrity
    res['lost'] = sum(v['lost'] for v in integrity.values())
    res['reordered'] = sum(v['reordered'] for v in integrity.values())
    src = comp or {}
    if not src:
        for d in reversed(rec.diagnostics):
            if d['name'] == tp.COMPUTER:
                src = {k: float(v) for k, v in d['values'].items()
                       if k in ('overruns', 'missed', 'stale', 'late_releases')}
                break
    for k in ('overruns', 'missed', 'stale', 'late_releases'):
        if k in src:
            res[k] = int(src[k])
    for k in ('late_outputs', 'skipped_stale', 'arrived_late'):   # the plant's (wall runs)
        if plant is not None and k in plant:
            res[k] = int(plant[k])
    if rec.config.clock == 'wall' and out['lateness'].size:
        # each frame's lateness after its deadline (problem seconds), from the outputs
        res['lateness'] = _stats(out['lateness'])
    return res


def clean_stretch(rec):
    """
    Find the longest run of samples fit to identify roots from.

    Returns ``(mask, reasons)``: ``mask`` over the outputs sorted by j marks the longest run
    of consecutive j whose sample instants and sampled states both move forward (no gap, no
    stale or repeated sample); ``reasons`` lists what breaks the run elsewhere.
    """
    out = rec.output
    n = out['j'].size
    if n == 0:
        return np.zeros(0, dtype=bool), ['no digital samples recorded']
    order = np.argsort(out['j'], kind='stable')
    j = out['j'][order]
    ts = out['t_sample'][order]
    ss = out['state_seq'][order] if 'state_seq' in out else None
    dj = np.diff(j)
    moved = np.diff(ts) > 0                 # the sample instant and the sampled state move on
    if ss is not None:
        moved &= np.diff(ss) > 0
    ok_step = (dj == 1) & moved
    reasons = []
    gaps = int(np.sum(dj > 1))
    if gaps:
        reasons.append(f'{int(np.sum(dj[dj > 1] - 1))} samples missing in {gaps} gap(s)')
    if j[0] > 0:
        reasons.append(f'samples 0..{int(j[0]) - 1} missing at the start')
    dup = int(np.sum(dj == 0))
    if dup:
        reasons.append(f'{dup} repeated sample index(es)')
    stale = int(np.sum((dj >= 1) & ~moved))
    if stale:
        reasons.append(f'{stale} stale sample(s) (the sampled state did not move on)')
    # the longest run of good steps: segments between the breaks
    bounds = np.r_[-1, np.flatnonzero(~ok_step), n - 1]
    k = int(np.argmax(np.diff(bounds)))
    best_a, best = int(bounds[k] + 1), int(bounds[k + 1] - bounds[k])
    mask = np.zeros(n, dtype=bool)
    mask[best_a:best_a + best] = True
    return mask, reasons


def completeness(rec, tm):
    """List what keeps a verdict from covering the whole run (one-line reasons)."""
    reasons = list(rec.damage)
    if rec.truncated and not any('TRUNCATED' in r for r in reasons):
        reasons.append(f'TRUNCATED recording: {rec.messages_used} messages recovered')
    plant, comp = final_reports(rec)
    if plant is None:
        reasons.append('no done/overload status: the run did not finish or its end was not '
                       'recorded')
    for topic, v in tm['messages'].items():
        what = [f'{v[k]} {k}' for k in ('lost', 'reordered', 'duplicated', 'extra', 'invalid')
                if v[k]]
        if what:
            reasons.append(f'{topic}: ' + ', '.join(what) + f' of {v["sent"] or v["received"]}')
    if plant is not None and comp is not None and rec.config.clock == 'lockstep' \
            and comp.get('outputs') != plant.get('samples'):
        reasons.append(f'the computer answered {comp.get("outputs")} of {plant.get("samples")} '
                       'samples')
    # missed frames and stale samples show as gaps and stale steps in clean_stretch
    return reasons


def consistency(rec, mask):
    """
    Check a recording against its own configuration (list of one-line mismatches).

    Lockstep: every sample instant is j T and every output took effect at its release
    instant (j + tau/T) T.  Both clocks: the computed m and the released y are recomputed
    from the recorded sampled values with the configured compensator (``DigitalComputer``,
    the code the node runs), and the /clock topic is there exactly when the clock is lockstep.
    """
    run, loop = rec.config, rec.config.loop
    bad = []
    # the plant reports the digest of the configuration it ran (recordings since it did):
    # metadata edited after the run no longer matches, whatever the field
    said = next((s for s in rec.status if s.get('node') == tp.PLANT and
                 s.get('state') == 'started' and 'config' in s), None)
    if said is not None and config_digest(rec.metadata.get('config', '')) != said['config']:
        bad.append('the run configuration in the metadata is not the one the plant ran '
                   "(its digest differs from the plant's start report: edited after the run?)")
    has_clock = tp.CLOCK in rec.topics
    if has_clock != (run.clock == 'lockstep'):
        bad.append(f'the configuration says clock {run.clock} but the recording '
                   f'{"has" if has_clock else "has no"} {tp.CLOCK} topic')
    out = rec.output
    order = np.argsort(out['j'], kind='stable')
    o = {k: v[order][mask] for k, v in out.items()}
    if o['j'].size == 0:
        return bad
    j = o['j']
    if run.clock == 'lockstep':
        want = np.array([loop.sample_time(int(v)) for v in j])
        err = np.max(np.abs(o['t_sample'] - want)) / max(np.max(np.abs(want)), loop.period)
        if err > CONSISTENCY_TOL:
            k = int(np.argmax(np.abs(o['t_sample'] - want)))
            bad.append(f'sample instants are not j T for the configured T = {loop.period:.6g} s '
                       f'(sample {int(j[k])} at {o["t_sample"][k]:.6g} s)')
        ap = rec.applied
        if ap['j'].size:
            want = np.array([loop.release_time(int(v)) for v in ap['j']])
            err = np.max(np.abs(ap['t_applied'] - want)) / max(np.max(np.abs(want)), loop.period)
            if err > CONSISTENCY_TOL:
                bad.append(f'outputs did not take effect at (j + tau/T) T for the configured '
                           f'tau/T = {loop.tau_over_t:g}')
    else:
        per = np.diff(o['t_sample'])
        if per.size and not 0.5 * loop.period <= np.median(per) <= 2.0 * loop.period:
            bad.append(f'the realised sample period {np.median(per):.4g} s is far from the '
                       f'configured T = {loop.period:.4g} s')
    ex = rec.excitation
    if loop.excited and ex is not None and ex['t'].size:
        want = loop.excitation_at(ex['t'])
        if np.max(np.abs(ex['g'] - want)) > CONSISTENCY_TOL * max(np.max(np.abs(want)), 1e-300):
            bad.append(f'the recorded {tp.EXCITATION} is not the configured excitation '
                       f'({loop.excitation.spec})')
    comp = DigitalComputer(loop, run.compensators, run.adaptation)
    adaptive = run.adaptation.active
    ms, ys = [], []
    laws = o['compensator'].astype(int)
    if laws.size and (laws.min() < 0 or laws.max() >= len(run.compensators)):
        bad.append(f'outputs name compensator {int(laws.max())}, which the run does not have')
        return bad
    xs = np.c_[tuple(o[k] for k in loop.model.states)]
    for x, u, t, law, adv, jj in zip(xs, o['u_now'], o['t_sample'], laws, o['advance'],
                                     o['j'].astype(int)):
        comp.switch(law)          # the law the output says computed it (a fallback's switch)
        if adaptive and law == 0 and adv != comp.advance:
            comp.use_design(adv)  # and the design it says it used (an adaptive computer's)
        m, y = comp.compute(x, u, t, int(jj))
        ms.append(m)
        ys.append(y)
    ms, ys = np.array(ms), np.array(ys)
    skip = 0 if j[0] == 0 else len(loop.coeffs) - 1      # the filter history before the stretch
    scale = max(np.max(np.abs(o['m'])), np.max(np.abs(o['y'])), 1e-300)
    if np.max(np.abs(ms - o['m'])) > CONSISTENCY_TOL * scale:
        if loop.is_pitch:
            gains = f'gains M_Q = {loop.mq:g}, M_alpha = {loop.ma:g}'
        else:
            gains = f'law of plant {loop.model.name} ({_params_text(loop)})'
        bad.append(f'the recorded m is not what the configured {gains} '
                   f'({loop.compensator.spec}) give')
    elif ys.size > skip and np.max(np.abs(ys[skip:] - o['y'][skip:])) > CONSISTENCY_TOL * scale:
        bad.append(f'the recorded outputs are not what the configured compensator '
                   f'{loop.compensator.spec} gives')
    return bad


def _mq_at(loop, t):
    """M_Q at ``t`` (the pitch plant's scheduled gain; None for another plant)."""
    return float(loop.gains_at(t)[0]) if loop.is_pitch else None


def _params_text(loop):
    return ', '.join(f'{k} = {v:g}' for k, v in loop.model.params.items())


def state_signals(o, loop):
    """
    Return the sampled states as identification channels (K, n).

    The pitch plant's (Q, alpha) as recorded; another plant's states each scaled to its largest
    magnitude, so that a state in metres and one in newtons weigh alike in the fit.
    """
    sig = np.c_[tuple(o[k] for k in loop.model.states)]
    return sig if loop.is_pitch else scaled_channels(sig)


def _root_info(z, period):
    s = z_to_s(z, period)
    info = []
    for zi, si in zip(z, s):
        wn = abs(si)
        info.append({'z': [float(zi.real), float(zi.imag)], 's': [float(si.real), float(si.imag)],
                     'abs_z': float(abs(zi)), 'wn': float(wn),
                     'zeta': float(-si.real / wn) if wn > 0 else None,
                     'growth_rate': float(si.real)})
    return s, info


def _match(ident_s, anal_s):
    """For each identified root the nearest analytic root and the relative distance."""
    out = []
    for si in ident_s:
        d = np.abs(anal_s - si)
        k = int(np.argmin(d))
        out.append({'identified': [float(si.real), float(si.imag)],
                    'analytic': [float(anal_s[k].real), float(anal_s[k].imag)],
                    'distance': float(d[k]), 'relative': float(d[k] / max(abs(anal_s[k]), 1e-12))})
    return out


def analyze(rec, rel_tol=None):
    """
    Full analysis of a :class:`~hybrid_tools.recording.Recording` as a JSON-ready dict.

    The roots are identified from the longest clean stretch of samples only (never across a
    gap or a stale sample).  ``verdict`` is ``stable`` or ``UNSTABLE`` for a whole, consistent
    run; ``INCOMPLETE`` (with ``incomplete``: what is missing) when the recording lacks part of
    the run; ``MISMATCH`` (with ``mismatch``) when the data contradict the recorded
    configuration.  ``stable`` always gives the identified stretch's answer.
    """
    run = rec.config
    loop = run.loop
    mask, stretch_reasons = clean_stretch(rec)
    n_all = int(rec.output['j'].size)
    n = int(mask.sum())
    if n < 8:
        extra = (f' (truncated file: {rec.messages_used} messages recovered)'
                 if rec.truncated else '')
        why = f'; {"; ".join(stretch_reasons)}' if stretch_reasons and n_all >= 8 else ''
        raise AnalysisError(f'{rec.path}: only {n} consecutive clean digital samples recorded '
                            f'(of {n_all}); at least 8 are needed{extra}{why}')
    order = np.argsort(rec.output['j'], kind='stable')
    o = {k: v[order][mask] for k, v in rec.output.items()}
    free, excitation = _free_part(o, run)
    sig = np.c_[state_signals(free, loop), free['m'], free['y']]
    if not loop.is_pitch:
        sig[:, -2:] /= max(np.max(np.abs(sig[:, -2:])), 1e-300)
    tm = timing(rec, stretch=mask)
    incomplete = completeness(rec, tm) + stretch_reasons
    mismatch = consistency(rec, mask)
    t_real = tm['period']['mean'] if tm['period'] else loop.period
    if rel_tol is None:         # a rig's noise and converters are not exact either
        rel_tol = 1e-8 if run.clock == 'lockstep' and loop.rig is None else 3e-3
    at_rest = excitation is not None and excitation.get('free_share', 1.0) < FREE_SHARE_MIN
    try:
        if at_rest:        # nothing free to identify: the verdict is the exact model's
            z_id, sv = np.zeros(0, dtype=complex), np.zeros(0)
        else:
            z_id, sv = identify_modes(sig, rel_tol=rel_tol)
    except IdentificationError as e:
        raise AnalysisError(f'{rec.path}: {e}') from None
    # drop modes that carry no measurable energy (|z| tiny: decayed within a sample or two)
    z_id = z_id[np.abs(z_id) > 1e-3]
    s_id, id_info = _root_info(z_id, t_real)

    designs = design_history(rec, o)
    final, label = designs['final']
    an = analytic_roots(final)
    an_info = _roots_block(an, loop.period)
    j0, j1 = int(o['j'][0]), int(o['j'][-1])
    result = {
        'file': rec.path, 'config': run.to_dict(), 'samples': n, 'samples_recorded': n_all,
        'stretch': {'first_j': j0, 'last_j': j1, 'samples': n, 'whole': n == n_all and j0 == 0},
        'messages_used': rec.messages_used, 'truncated': rec.truncated,
        'index_damaged': rec.index_damaged, 'problems': rec.problems,
        'incomplete': incomplete, 'mismatch': mismatch,
        'timing': tm, 'excitation': excitation,
        'rig': None if loop.rig is None else {
            'spec': loop.rig.spec, 'parts': json.loads(loop.rig.to_text()),
            'note': "the analytic roots are the loop's without the rig's noise, converters "
                    'and limits; the outputs were recomputed with them'},
        'identified': {'z': complex_pairs(z_id), 's': complex_pairs(s_id), 'roots': id_info,
                       'order': int(z_id.size), 'singular_values': [float(v) for v in sv[:20]],
                       'rel_tol': rel_tol, 'period_used': t_real},
        'analytic': dict(an_info, design=label),
        'design': label,
    }
    # the analytic model at the realised timing
    real = None
    if run.clock == 'wall' and tm['period'] and tm['delay']:
        try:
            # the realised timing, the compensator as designed for the nominal one (the
            # computer's taps and lead do not follow the realised delay)
            base = loop.at(0.0) if label['which'] == 'configured' else final
            real = base.with_design_pinned(max(tm['delay']['mean'], 0.0) / t_real,
                                           period=t_real)
        except ConfigError as e:
            result['realised_model_error'] = f'no analytic model at the realised timing: {e}'
    if real is not None:
        ar = analytic_roots(real)
        result['analytic_realised'] = {'z': complex_pairs(ar.z), 's': complex_pairs(ar.s),
                                       'period': t_real,
                                       'tau': real.tau, 'stable': bool(ar.stable),
                                       'spectral_radius': ar.spectral_radius,
                                       'design': label}
        ref_s = ar.s
    else:
        ref_s = an.s
    result['distance'] = _match(s_id, ref_s) if s_id.size else []
    if s_id.size:
        dom_i = s_id[int(np.argmax(np.abs(z_id)))]
        dom_a = ref_s[int(np.argmax(np.real(ref_s)))]
        result['dominant'] = {'identified': [float(dom_i.real), float(dom_i.imag)],
                              'analytic': [float(dom_a.real), float(dom_a.imag)],
                              'relative': float(abs(dom_i - dom_a) / max(abs(dom_a), 1e-12))}
    overloaded = any(st.get('state') == 'overload' for st in rec.status) or \
        bool(rec.state['overload'].size and rec.state['overload'].max() > 0)
    rho = float(np.max(np.abs(z_id))) if z_id.size else 0.0
    result['identified']['spectral_radius'] = rho
    result['overload'] = overloaded
    result['switches'] = switches(rec)
    result['adapt'] = None
    if run.adaptation.active or loop.tau_scheduled:
        whole = n == n_all                    # ATS's taps are the stretch's
        result['adapt'] = adapt_block(rec, delay_track(
            rec, taps=designs['taps'] if whole else None))
    varying = (loop.schedule is not None or bool(result['switches']) or
               run.adaptation.active)
    result['windows'] = (windowed_roots(rec, o, t_real, rel_tol, taps=designs['taps'])
                         if varying else None)
    if varying:
        # the gains or the law changed: the loop's state at the end is in the last windows
        last = [r for r, e in zip(result['windows']['identified_radius'],
                                  result['windows']['residual'])
                if r is not None and e is not None and e <= 1e-3][-4:]
        rho_end = max(last) if last else rho
        result['stable'] = bool(rho_end < 1.0 + 1e-6 and not overloaded)
    elif at_rest:
        result['stable'] = bool(an.stable and not overloaded)
    else:
        result['stable'] = bool(rho < 1.0 and not overloaded)
    result['complete'] = not incomplete
    if mismatch:
        result['verdict'] = 'MISMATCH'
    elif incomplete:
        result['verdict'] = 'INCOMPLETE'
    else:
        result['verdict'] = 'stable' if result['stable'] else 'UNSTABLE'
    # error against the ideal continuous solution from the same initial state
    st = rec.state
    result['error'] = None
    if st['t'].size and not loop.model.dynamic_law:
        ideal = ideal_solution(loop, np.sort(st['t']))[np.argsort(np.argsort(st['t']))]
        err = {}
        for i, name in enumerate(loop.model.states):
            e = st[name] - ideal[:, i]
            err[f'rms_{name}'] = float(np.sqrt(np.mean(e ** 2)))
            err[f'max_{name}'] = float(np.max(np.abs(e)))
        result['error'] = dict(err, states=int(st['t'].size), t_end=float(st['t'].max()))
    result['guard'] = guard_events(rec)
    result['delay_margin'] = _delay_margin(rec, o, tm, final, label)
    result['initial'] = None
    if designs['initial'] is not None:       # an adaptive run: its first design, labelled
        first, first_label = designs['initial']
        result['initial'] = {
            'design': first_label,
            'analytic': dict(_roots_block(analytic_roots(first), loop.period),
                             design=first_label),
            'delay_margin': _delay_margin(rec, o, tm, first, first_label)}
    result['criteria'] = criteria_block(rec, o)
    return result


def _roots_block(r, period):
    """Return the JSON block of the exact roots ``r`` (a :class:`~compensators.rates.Roots`)."""
    info = _root_info(r.z, period)[1]
    for d, p in zip(info, r.principal):
        d['principal'] = bool(p)
    return {'z': complex_pairs(r.z), 's': complex_pairs(r.s), 'roots': info,
            'stable': bool(r.stable), 'spectral_radius': r.spectral_radius}


def _coeffs(taps):
    return 'coeffs:' + ','.join(repr(float(c)) for c in taps)


def _label(which, loop, j, t, source, advance=None, tau_over_t=None):
    """Return the label of a design: which one, its compensator, where it was in use."""
    return {'which': which, 'compensator': loop.compensator.spec, 'source': source,
            'j': None if j is None else int(j), 't': None if t is None else float(t),
            'tau_over_t': float(loop.tau_over_t if tau_over_t is None else tau_over_t),
            'advance': None if advance is None else float(advance)}


def design_history(rec, o):
    """
    Return the designs a run used: its final one, its initial one and ATS's taps in use.

    A dict: ``final`` and ``initial``, each ``(LoopConfig, label)`` (``initial`` None for a
    run whose design does not adapt; ``final`` then the configured loop, labelled
    ``configured``), and ``taps`` (ATS: the taps in use at each sample of ``o``, an (n, 3)
    array; None otherwise).  ATS re-fits its taps as it runs (deterministically from the
    samples): its taps are recomputed here with the computer's code, and its final design is
    that of the taps it ended with.  An adaptive computer's outputs carry the advance of the
    design that computed them: its final design is the last sample's, at that sample's gains
    and scheduled delay.  A run that ended on a fallback's law ends on that law.
    """
    run = rec.config
    loop = run.loop
    n = o['j'].size
    res = {'final': (loop, _label('configured', loop, None, None, 'as configured')),
           'initial': None, 'taps': None}
    ats = loop.compensator.preset == 'ats'
    adaptive = run.adaptation.active and adaptable(loop.compensator)
    if n == 0 or not (ats or adaptive):
        return res
    t0, t1 = float(o['t_sample'][0]), float(o['t_sample'][-1])
    j0, j1 = int(o['j'][0]), int(o['j'][-1])
    laws = o['compensator'].astype(int)
    if ats:
        comp = DigitalComputer(loop, run.compensators, run.adaptation)
        xs = np.c_[tuple(o[k] for k in loop.model.states)]
        taps = np.zeros((n, 3))
        for k, (x, u, t, law, jj) in enumerate(zip(xs, o['u_now'], o['t_sample'], laws,
                                                   o['j'].astype(int))):
            comp.switch(law)
            taps[k] = comp.ats.taps           # the taps that compute this sample
            comp.compute(x, u, t, int(jj))
        res['taps'] = taps
        start = loop.held_gains(t0).replace(compensator=_coeffs(taps[0]))
        end = loop.held_gains(t1).replace(compensator=_coeffs(comp.ats.taps))
        res['initial'] = (start.with_design_pinned(loop.tau_over_t_at(t0)),
                          _label('initial', start, j0, t0, f"ATS's starting taps "
                                 f'({loop.compensator.spec})',
                                 tau_over_t=loop.tau_over_t_at(t0)))
        res['final'] = (end.with_design_pinned(loop.tau_over_t_at(t1)),
                        _label('final', end, j1, t1, 'the taps ATS ended with',
                               tau_over_t=loop.tau_over_t_at(t1)))
    else:
        adv = o['advance'].astype(float)
        for key, k, j, t in (('initial', 0, j0, t0), ('final', -1, j1, t1)):
            here = with_advance(loop.held_gains(t), adv[k])
            res[key] = (here.with_design_pinned(loop.tau_over_t_at(t)),
                        _label(key, here, j, t, f'the design in use at sample {j} '
                               f'(adapt {run.adapt})', adv[k], loop.tau_over_t_at(t)))
    if laws[-1] != 0 and 0 <= laws[-1] < len(run.compensators):
        end = loop.with_compensator(run.compensators[laws[-1]]).at(t1)
        res['final'] = (end, _label('final', end, j1, t1, "the fallback's law in use at the "
                                    'end', tau_over_t=loop.tau_over_t_at(t1)))
    return res


#: samples skipped after the last change before the free samples count (outputs still held
#: from before it, a law's bumpless transition)
SETTLE_SAMPLES = 6


def free_start(loop, o):
    """
    Return where a recording's free samples start: (index into ``o``, time of the change).

    ``o``: the outputs sorted by j.  The free samples are those after the excitation's last
    non-zero sample, the schedule's last breakpoint, and the last change of the law or the
    design in use (an ATS run's taps move at every sample: it has none), less
    :data:`SETTLE_SAMPLES`; from there the loop is one fixed design running free.
    """
    t = o['t_sample'].astype(float)
    if not t.size:
        return 0, 0.0
    start = 0.0
    if loop.excited:
        g = np.array([loop.excitation_at(v) for v in t])
        nz = np.flatnonzero(g != 0.0)
        if nz.size:
            start = max(start, float(t[nz[-1]]))
    if loop.schedule is not None:
        start = max([start] + [float(loop.schedule.points(k)[-1][0])
                               for k in loop.schedule.names if loop.schedule.points(k)])
    if loop.compensator.preset == 'ats':
        return t.size, float(t[-1])
    for key in ('compensator', 'advance'):
        v = o[key].astype(float)
        moved = np.flatnonzero(v[1:] != v[:-1])
        if moved.size:
            start = max(start, float(t[moved[-1] + 1]))
    return int(np.searchsorted(t, start, side='right')) + SETTLE_SAMPLES, start


def _free_part(o, run):
    """
    Return the samples to identify the loop's roots from, and the ``excitation`` block.

    An excited loop's samples are its free response plus its response to the excitation; the
    latter (the exact model's, from rest: :func:`~compensators.sim.forced_response`, at the
    nominal timing and design) is taken away, so that the modes found are the loop's and not
    the excitation's.  Where the law changes during the run (a schedule, a switch, an
    adaptation) the forced response of one design does not apply: nothing is taken away.
    """
    loop = run.loop
    if not loop.excited:
        return o, None
    ex = loop.excitation
    name, unit = loop.model.excitation
    block = {'spec': ex.spec, 'kind': ex.kind, 'name': name, 'unit': unit,
             'duration': None if math.isinf(ex.duration) else ex.duration,
             'identified_from': 'samples'}
    if not np.any(loop.x0):
        # from rest, a linear loop's free response is zero whatever its law does
        block.update(free_share=0.0, identified_from=(
            'nothing: the run starts at rest, so all of it is the response to the excitation; '
            "the verdict is the exact model's"))
        return o, block
    varying = (loop.schedule is not None or run.adaptation.active or len(run.compensators) > 1
               or loop.compensator.preset == 'ats')
    if o['j'].size == 0:
        return o, block
    if varying:
        # no one design's forced response to take away: the free samples at the end, where
        # the excitation has ended and the loop no longer changes, are a sum of its modes
        k0, start = free_start(loop, o)
        need = 2 * max(2, int(round(loop.samples_per_cycle)))
        if o['j'].size - k0 < need:
            block.update(free_share=0.0, identified_from=(
                f'nothing: the loop is driven or changes until t = {start:.6g} s, and '
                f'{max(o["j"].size - k0, 0)} samples after it are fewer than two natural '
                f"periods ({need}); the verdict is the exact model's"))
            return o, block
        block.update(identified_from=(
            f'free samples from t = {float(o["t_sample"][k0]):.6g} s (after the excitation, '
            f'the last change of the delay, law or design, and {SETTLE_SAMPLES} samples '
            'more)'), free_from_t=float(o['t_sample'][k0]), free_samples=int(o['j'].size - k0))
        return {k: v[k0:] for k, v in o.items()}, block
    j = o['j'].astype(int)
    forced = forced_response(loop, int(j.max()) + 1)[j]
    free = dict(o)
    names = loop.model.states + ('m', 'y')
    total = 0.0
    part = 0.0
    for i, k in enumerate(names):
        free[k] = o[k] - forced[:, i]
        scale = max(float(np.max(np.abs(o[k]))), 1e-300)
        total += float(np.sum((o[k] / scale) ** 2))
        part += float(np.sum((forced[:, i] / scale) ** 2))
    free_sq = sum(float(np.sum((free[k] / max(float(np.max(np.abs(o[k]))), 1e-300)) ** 2))
                  for k in names)
    block.update(identified_from="free response (the samples less the exact model's "
                                 'response to the excitation from rest)',
                 forced_share=math.sqrt(part / total) if total > 0 else 0.0,
                 free_share=math.sqrt(free_sq / total) if total > 0 else 0.0)
    return free, block


def _delay_margin(rec, o, tm, design, label):
    """
    Return the delay margin of ``design`` and whether the realised delay used it up.

    ``design`` is a loop of :func:`design_history` (the configured one: the gains of t = 0),
    ``label`` its label, given with the margin.  The realised extra delay is the mean
    realised delay less the mean scheduled one over the same samples.
    """
    loop = rec.config.loop
    if label['which'] == 'configured':
        design = loop.at(0.0)
    m = delay_margin(design).to_dict()
    extra = 0.0
    if tm.get('delay_beyond_scheduled'):
        extra = tm['delay_beyond_scheduled']['mean']
    m['realised_extra_s'] = float(extra)
    m['design'] = label
    m['exceeded'] = bool(m['nominal_stable'] and m['extra_delay_s'] is not None and
                         extra >= m['extra_delay_s'])
    return m


def switches(rec):
    """
    List the compensator switches in a recording, from the laws its outputs name.

    Returns a list of dicts: ``j`` and ``t`` (the first sample computed by the new law),
    ``from``/``to`` (compensator names), ``mq`` (the scheduled M_Q then).
    """
    out = rec.output
    if not out['j'].size:
        return []
    order = np.argsort(out['j'], kind='stable')
    laws = out['compensator'][order].astype(int)
    table = rec.config.compensators
    where = np.nonzero(np.diff(laws))[0] + 1
    res = []
    for k in where:
        a, b = int(laws[k - 1]), int(laws[k])
        if not (0 <= a < len(table) and 0 <= b < len(table)):
            continue               # a mismatch (reported by the consistency check)
        t = float(out['t_sample'][order][k])
        res.append({'j': int(out['j'][order][k]), 't': t, 'from': table[a].spec,
                    'to': table[b].spec, 'mq': _mq_at(rec.config.loop, t)})
    return res


def windowed_roots(rec, o, period, rel_tol, window=None, taps=None):
    """
    Largest identified and predicted |z| over sliding windows of the clean stretch.

    For a run whose gains or delay follow a schedule, whose compensator switched or whose
    design adapted: each window of ``window`` samples (default the guard's) is identified on
    its own (the same matrix-pencil fit as the whole run, on Q and alpha), and compared with
    the exact model at the gains, delay, law and design in use of its last sample.  Windows
    over a switch's transient are left out; one in which the excitation is not zero is not
    identified (a forced response is no sum of the loop's modes).  Returns a dict
    of lists: ``j``, ``t`` (the window's last sample), ``mq``, ``compensator``,
    ``identified_radius`` and ``residual`` (None where the window could not be identified),
    ``predicted_radius`` (of the design in use at the window's last sample: ``design``
    says so; ATS's taps then are ``taps``, one row per sample of ``o``, from
    :func:`design_history`).
    """
    w = window or GuardSettings().window
    run, loop = rec.config, rec.config.loop
    n = o['j'].size
    out = {k: [] for k in ('j', 't', 'mq', 'compensator', 'identified_radius', 'residual',
                           'predicted_radius')}
    out['window'] = w
    out['design'] = "the design in use at each window's last sample"
    if n < w:
        return out
    sig = state_signals(o, loop)
    laws = o['compensator'].astype(int)
    advs = o['advance'].astype(float)
    adaptive = run.adaptation.active
    # a window the excitation drives is no free response: not identified (as the guard)
    driven = (np.array([loop.excitation_at(float(v)) != 0.0 for v in o['t_sample']])
              if loop.excited else np.zeros(n, dtype=bool))
    last_driven = np.maximum.accumulate(np.where(driven, np.arange(n), -1))
    floor = 0
    step = max(1, (n - w + 1) // 2000)
    models = {}
    for k in range(w - 1, n, step):
        if k and laws[k] != laws[k - 1]:
            floor = k + BUMPLESS_SAMPLES
        if k - w + 1 < floor:
            continue
        t = float(o['t_sample'][k])
        mq, ma = loop.gains_at(t)
        adv = float(advs[k]) if adaptive and laws[k] == 0 else None
        tap = tuple(taps[k]) if taps is not None and laws[k] == 0 else None
        key = (int(laws[k]), mq, ma, adv, loop.tau_over_t_at(t), tap)
        if key not in models:
            here = loop.with_compensator(run.compensators[key[0]]).at(t)
            if adv is not None:            # the design the output says it used
                here = with_advance(loop.held_gains(t), adv).with_design_pinned(
                    loop.tau_over_t_at(t))
            elif tap is not None:          # ATS: the taps that computed the sample
                here = loop.held_gains(t).replace(compensator=_coeffs(tap)).with_design_pinned(
                    loop.tau_over_t_at(t))
            if period != loop.period:      # the realised period, the design kept
                here = here.with_design_pinned(here.tau_over_t, period=period)
            models[key] = spectral_radius(here)
        seg = sig[k - w + 1:k + 1]
        try:
            if last_driven[k] >= k - w + 1:
                raise IdentificationError('driven by the excitation')
            z, _ = identify_modes(seg, rel_tol=rel_tol)
            rad = float(np.max(np.abs(z))) if z.size else None
            res = float(fit_residual(seg, z)) if z.size else None
        except IdentificationError:
            rad = res = None
        for name, v in (('j', int(o['j'][k])), ('t', t), ('mq', _mq_at(loop, t)),
                        ('compensator', int(laws[k])), ('identified_radius', rad),
                        ('residual', res), ('predicted_radius', float(models[key]))):
            out[name].append(v)
    return out


def guard_events(rec):
    """
    Collect the stability guard's events in a recording (None: a run without a guard).

    Returns a dict: ``first_warn_t``, ``first_alarm_t`` (problem time of the first verdict at
    that level or above; None where it never happened), ``mq_at_warn``, ``mq_at_alarm`` (the
    scheduled M_Q then), ``stop_t`` (where the ``stop`` policy ended the run; None
    otherwise), ``fallback_t`` and ``fallback_to`` (the first sample a fallback's law
    computed, and that law; None without a switch), ``verdicts`` and ``levels`` (counts).
    """
    if not rec.config.guard:
        return None
    g = rec.guard
    order = np.argsort(g['j'], kind='stable')
    lv, t, mq = g['level'][order], g['t'][order], g['mq'][order]
    out = {'policy': rec.config.guard, 'verdicts': int(lv.size),
           'levels': {name: int(np.sum(lv == i)) for i, name in enumerate(('OK', 'WARN',
                                                                           'ALARM'))},
           'fallback_t': None, 'fallback_to': None, 'mq_at_fallback': None, 'stop_t': None}
    sw = switches(rec)
    if sw:
        out.update(fallback_t=sw[0]['t'], fallback_to=sw[0]['to'], mq_at_fallback=sw[0]['mq'])
    plant, _ = final_reports(rec)
    if plant is not None and plant.get('state') == 'guard_stop':
        out['stop_t'] = plant.get('t')
    for key, level in (('warn', 1), ('alarm', 2)):
        hit = np.nonzero(lv >= level)[0]
        out[f'first_{key}_t'] = float(t[hit[0]]) if hit.size else None
        pitch = rec.config.loop.is_pitch
        out[f'mq_at_{key}'] = float(mq[hit[0]]) if hit.size and pitch else None
    return out
