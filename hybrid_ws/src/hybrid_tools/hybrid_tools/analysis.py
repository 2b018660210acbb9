"""Root and error analysis of a recorded run (no ROS needed).

The closed-loop roots are identified from the recorded sampled signals alone with a
multi-channel matrix-pencil (Ho-Kalman) fit: after its initial disturbance the loop runs
free, so its sampled signals are sums of modes z_i^j.  The model order is where the
Hankel singular values drop most above a noise floor set by the clock (rounding for lockstep, timing
jitter for wall runs); the fit is never given the analytic roots.
"""

import math

import numpy as np

from compensators import LoopConfig
from compensators.loop import z_to_s
from compensators.sim import ideal_solution

from .errors import ToolError

__all__ = ['analyze', 'identify_modes', 'AnalysisError', 'sequence_check']


class AnalysisError(ToolError):
    """The recording does not hold enough of a run to analyse."""


def identify_modes(signals, rel_tol=1e-8, max_order=16):
    """Modes z_i of a multi-channel free response by the matrix-pencil method.

    Parameters
    ----------
    signals : ndarray (K, C)
        Equally spaced samples of C channels.
    rel_tol : float
        Noise floor: singular values below ``rel_tol`` times the largest are noise.  The
        model order is where the singular values drop most (largest ratio of neighbours)
        above that floor.
    max_order : int

    Returns
    -------
    z : ndarray of complex
        Identified modes, sorted by decreasing modulus.
    sv : ndarray
        Normalised Hankel singular values (for the order decision).
    """
    x = np.asarray(signals, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    scale = np.sqrt(np.mean(x * x, axis=0))
    keep = scale > 0
    x = x[:, keep] / scale[keep]
    k, c = x.shape
    if k < 8 or c == 0:
        raise AnalysisError(f'too few samples to identify roots ({k})')
    rows = min(max(k // 2, 4), 60)
    cols = k - rows
    if cols < 4:
        raise AnalysisError(f'too few samples to identify roots ({k})')
    idx = np.arange(rows)[:, None] + np.arange(cols - 1)[None, :]
    h0 = x[idx].transpose(0, 2, 1).reshape(rows * c, cols - 1)
    h1 = x[idx + 1].transpose(0, 2, 1).reshape(rows * c, cols - 1)
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    sv = s / s[0]
    # order: the largest gap in the singular values, looking only down to the noise floor
    top = min(max_order, sv.size - 1)
    floor_n = int(np.sum(sv > rel_tol))
    span = max(1, min(top, floor_n))
    with np.errstate(divide='ignore'):
        gaps = sv[:span] / np.maximum(sv[1:span + 1], 1e-300)
    r = int(np.argmax(gaps)) + 1
    r = max(1, min(r, rows * c, cols - 1))
    a = (u[:, :r].T @ h1 @ vt[:r].T) / s[:r][None, :]
    z = np.linalg.eigvals(a)
    return z[np.argsort(-np.abs(z), kind='stable')], sv


def sequence_check(seq):
    """(lost, reordered) from a publisher's sequence counters as received."""
    seq = np.asarray(seq, dtype=float)
    if seq.size == 0:
        return 0, 0
    reordered = int(np.sum(np.diff(seq) < 0))
    expected = int(seq.max() - seq.min() + 1)
    lost = expected - np.unique(seq).size
    return int(lost), reordered


def _stats(v):
    v = np.asarray(v, dtype=float)
    if v.size == 0:
        return None
    return {'mean': float(v.mean()), 'p50': float(np.percentile(v, 50)),
            'p99': float(np.percentile(v, 99)), 'max': float(v.max()), 'min': float(v.min()),
            'std': float(v.std()), 'n': int(v.size)}


def timing(rec):
    """Realised sample period and release delay (problem seconds) and message integrity."""
    out, ap = rec.output, rec.applied
    t_s = out['t_sample']
    period = np.diff(t_s)
    # release delay: when the plant applied output j, minus its sample instant
    delay = []
    if ap['j'].size and out['j'].size:
        ts_by_j = dict(zip(out['j'].astype(int), t_s))
        delay = [ta - ts_by_j[int(j)] for j, ta in zip(ap['j'], ap['t_applied']) if int(j) in ts_by_j]
    res = {'period': _stats(period), 'delay': _stats(delay),
           'nominal_period': rec.config.loop.period, 'nominal_delay': rec.config.loop.tau}
    integrity = {}
    for name, cols in (('/plant/state', rec.state), ('/computer/output', rec.output),
                       ('/plant/applied', rec.applied)):
        lost, reord = sequence_check(cols['seq'])
        integrity[name] = {'received': int(cols['seq'].size), 'lost': lost, 'reordered': reord}
    res['messages'] = integrity
    res['lost'] = sum(v['lost'] for v in integrity.values())
    res['reordered'] = sum(v['reordered'] for v in integrity.values())
    for d in reversed(rec.diagnostics):
        if d['name'] == 'digital_computer':
            for k in ('overruns', 'missed', 'stale', 'late_releases'):
                if k in d['values']:
                    res[k] = int(float(d['values'][k]))
            break
    return res


def _pairs(a):
    return [[float(v.real), float(v.imag)] for v in a]


def _root_info(z, period):
    s = z_to_s(z, period)
    info = []
    for zi, si in zip(z, s):
        wn = abs(si)
        info.append({'z': [float(zi.real), float(zi.imag)], 's': [float(si.real), float(si.imag)],
                     'abs_z': float(abs(zi)), 'frequency': float(abs(si.imag)),
                     'damping': float(-si.real / wn) if wn > 0 else None,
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
    """Full analysis of a :class:`~hybrid_tools.recording.Recording` as a JSON-ready dict."""
    from compensators import roots as analytic_roots
    run = rec.config
    loop = run.loop
    out = rec.output
    n = out['j'].size
    if n < 8:
        extra = (f' (truncated file: {rec.messages_used} messages recovered)' if rec.truncated else '')
        raise AnalysisError(f'{rec.path}: only {n} digital samples recorded; at least 8 are '
                            f'needed{extra}')
    order = np.argsort(out['j'], kind='stable')
    sig = np.c_[out['Q'][order], out['alpha'][order], out['m'][order], out['y'][order]]
    tm = timing(rec)
    t_real = tm['period']['mean'] if tm['period'] else loop.period
    if rel_tol is None:
        rel_tol = 1e-8 if run.clock == 'lockstep' else 3e-3
    z_id, sv = identify_modes(sig, rel_tol=rel_tol)
    # drop modes that carry no measurable energy (|z| tiny: decayed within a sample or two)
    z_id = z_id[np.abs(z_id) > 1e-3]
    s_id, id_info = _root_info(z_id, t_real)

    an = analytic_roots(loop)
    an_info = _root_info(an.z, loop.period)[1]
    for d, p in zip(an_info, an.principal):
        d['principal'] = bool(p)
    result = {
        'file': rec.path, 'config': run.to_dict(), 'samples': int(n),
        'messages_used': rec.messages_used, 'truncated': rec.truncated, 'problems': rec.problems,
        'timing': tm,
        'identified': {'z': _pairs(z_id), 's': _pairs(s_id), 'roots': id_info,
                       'order': int(z_id.size), 'singular_values': [float(v) for v in sv[:20]],
                       'rel_tol': rel_tol, 'period_used': t_real},
        'analytic': {'z': _pairs(an.z), 's': _pairs(an.s), 'roots': an_info,
                     'stable': bool(an.stable), 'spectral_radius': an.spectral_radius},
    }
    # the analytic model at the realised timing
    if run.clock == 'wall' and tm['period'] and tm['delay']:
        real = LoopConfig(mq=loop.mq, ma=loop.ma, period=t_real,
                          tau_over_t=max(tm['delay']['mean'], 0.0) / t_real,
                          compensator=loop.compensator.spec, q0=loop.q0, alpha0=loop.alpha0)
        ar = analytic_roots(real)
        result['analytic_realised'] = {'z': _pairs(ar.z), 's': _pairs(ar.s), 'period': t_real,
                                       'tau': real.tau, 'stable': bool(ar.stable),
                                       'spectral_radius': ar.spectral_radius}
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
    result['stable'] = bool(rho < 1.0 and not overloaded)
    # error against the ideal continuous solution from the same initial state
    st = rec.state
    if st['t'].size:
        ideal = ideal_solution(loop, st['t'])
        eq, ea = st['Q'] - ideal[:, 0], st['alpha'] - ideal[:, 1]
        result['error'] = {'rms_alpha': float(np.sqrt(np.mean(ea ** 2))),
                           'max_alpha': float(np.max(np.abs(ea))),
                           'rms_Q': float(np.sqrt(np.mean(eq ** 2))),
                           'max_Q': float(np.max(np.abs(eq))),
                           'states': int(st['t'].size), 't_end': float(st['t'].max())}
    else:
        result['error'] = None
    return result


def plot(rec, result, path):
    """Time histories (with the held-output staircase) and the s-plane, one figure."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from compensators import locus
    loop = rec.config.loop
    st = rec.state
    fig = plt.figure(figsize=(13, 5.5))
    ax1 = fig.add_subplot(1, 2, 1)
    t = st['t']
    ax1.plot(t, st['alpha'], label='alpha (rad)')
    ax1.plot(t, st['Q'], label='Q (rad/s)')
    ax1.step(t, st['u'], where='post', lw=0.8, label='held input u')
    if t.size:
        ideal = ideal_solution(loop, t)
        ax1.plot(t, ideal[:, 1], 'k--', lw=0.8, label='ideal alpha')
    ax1.set_xlabel('problem time (s)')
    ax1.set_title(f'{loop.compensator.spec}, M_Q={loop.mq:g}, N={loop.samples_per_cycle:.3g}, '
                  f'tau/T={loop.tau_over_t:g} ({rec.config.clock})', fontsize=9)
    ax1.legend(fontsize=8)
    ax1.grid(True, lw=0.3)
    ax2 = fig.add_subplot(1, 2, 2)
    ns = np.geomspace(400, 3, 300)
    loc = locus(loop, ns)
    pr = loc.principal
    ax2.plot(loc.s[pr].real, loc.s[pr].imag, '.', ms=1.5, color='tab:blue', label='analytic locus (principal)')
    ax2.plot(loc.s[~pr].real, loc.s[~pr].imag, '.', ms=1.0, color='tab:blue', alpha=0.3,
             label='analytic locus (extra)')
    a = np.array(result['analytic']['s'])
    if a.size:
        ax2.plot(a[:, 0], a[:, 1], 's', mfc='none', color='k', label='analytic roots, this T')
    i = np.array(result['identified']['s'])
    if i.size:
        ax2.plot(i[:, 0], i[:, 1], 'x', color='tab:red', ms=8, label='identified from the run')
    ax2.axvline(0, color='k', lw=0.8)
    lim = max(3.0, float(np.nanmax(np.abs(a[:, 1]))) * 1.3 if a.size else 3.0)
    ax2.set_xlim(-lim, lim * 0.6)
    ax2.set_ylim(-lim, lim)
    ax2.set_xlabel('Re s')
    ax2.set_ylabel('Im s')
    ax2.set_title('s-plane: ' + ('stable' if result['stable'] else 'UNSTABLE'), fontsize=9)
    ax2.legend(fontsize=7)
    ax2.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
