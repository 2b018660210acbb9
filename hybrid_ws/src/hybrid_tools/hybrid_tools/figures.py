"""
Every figure the tools draw: root loci (the paper's Figures 4 to 8), a run, a sweep.

matplotlib is imported on first use (with the Agg backend), so the commands that draw
nothing start without it.
"""

import math
import textwrap

from compensators import locus, LoopConfig, stability_limit
from compensators.loop import eigenvalues
from compensators.sim import ideal_solution
from hybrid_common.files import write_result
import numpy as np

from .adaptreport import delay_track
from .campaign import interpolated_limit

__all__ = ['drift_figure', 'locus_figure', 'MARKS', 'measured_channel', 'run_figure',
           'scenario_figure', 'splane_panel', 'sweep_figure', 'tracking_panel']

#: samples per cycle annotated along each locus
MARKS = (4, 6, 8, 10, 13, 16, 20, 28, 40, 64, 100)
_COLORS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple')


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path, dpi):
    """Write ``fig`` to ``path`` as PNG, whole or not at all (the command checked ``path``)."""
    write_result(path, lambda fh: fig.savefig(fh, format='png', dpi=dpi), force=True)


def _s_window(root_lists):
    """Return s-plane limits (upper half) that hold every root given, with a margin."""
    pts = [p for roots in root_lists for p in roots]
    if not pts:
        return (-6.0, 2.0), (0.0, 9.0)
    a = np.array(pts, dtype=float).reshape(-1, 2)
    lo, hi = min(a[:, 0].min(), 0.0), max(a[:, 0].max(), 0.0)
    top = max(abs(a[:, 1]).max(), 1e-3 * max(abs(lo), abs(hi), 1.0))
    pad = 0.08 * max(hi - lo, top)
    return (lo - pad, hi + pad), (0.0, 1.08 * top + pad)


def locus_figure(base, mqs, out, n_min=3.0, n_max=1000.0, title=None, plane='both'):
    """
    Draw the root loci of ``base`` (a LoopConfig) over samples per cycle, on one sheet.

    Parameters
    ----------
    base : LoopConfig
        The loop: plant, tau/T and the compensator; T is swept.
    mqs : sequence of float or None
        The pitch plant: damping derivatives, one locus each (M_alpha from ``base``).  None:
        the one locus of ``base`` itself (any plant).
    out : str or path
        PNG file to write.
    n_min, n_max : float
        Samples per cycle the loci run over.
    title : str, optional
        Figure title (default: names the compensator and tau/T).
    plane : {'both', 's', 'z'}
        Which root planes to draw.

    The s-plane is drawn to the plant's scale: Re s from -6 to 2 and Im s up to 9 times the
    loop's natural frequency (the paper's axes for the pitch loop, wn = 1 rad/s).

    """
    plt = _plt()
    panels = {'both': ('s', 'z'), 's': ('s',), 'z': ('z',)}[plane]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.4 * len(panels), 5.6), squeeze=False)
    n = np.geomspace(n_max, n_min, 600)
    marks = [mk for mk in MARKS if n_min <= mk <= n_max]
    if mqs is None:
        loci = [(base.model.name if not base.is_pitch else f'M_Q = {base.mq:g}', base)]
    else:
        loci = [(f'M_Q = {mq:g}', LoopConfig.make(mq, base.ma, samples_per_cycle=20,
                                                  tau_over_t=base.tau_over_t,
                                                  compensator=base.compensator))
                for mq in mqs]
    wn = base.wn
    re_lo, re_hi, im_hi = -6.0 * wn, 2.0 * wn, 9.0 * wn
    for ci, (name, cfg) in enumerate(loci):
        col = _COLORS[ci % len(_COLORS)]
        loc = locus(cfg, np.concatenate([n, marks]))
        npts = n.size
        for ax, pl in zip(axes[0], panels):
            vals = loc.s if pl == 's' else loc.z
            pr = loc.principal
            v = vals[:npts]
            ax.plot(v[pr[:npts]].real, v[pr[:npts]].imag, '.', ms=2.0, color=col,
                    label=f'{name}, principal')
            ext = ~pr[:npts] & ~np.isnan(v)
            if ext.any():
                ax.plot(v[ext].real, v[ext].imag, '.', ms=1.2, color=col, alpha=0.35,
                        label=f'{name}, extra')
            vm = vals[npts:]
            for i, mk in enumerate(marks):
                for r in vm[i]:
                    if np.isnan(r) or r.imag < -1e-12:
                        continue
                    if pl == 's' and not (re_lo <= r.real <= re_hi and r.imag <= im_hi):
                        continue
                    ax.plot(r.real, r.imag, 'o', ms=3, mfc='none', color=col)
                    ax.annotate(str(mk), (r.real, r.imag), fontsize=6, color=col,
                                xytext=(3, 2), textcoords='offset points')
            if pl == 's':
                sc = cfg.continuous_roots()
                ax.plot(sc.real, sc.imag, 'x', ms=8, color=col)
    for ax, pl in zip(axes[0], panels):
        if pl == 's':
            ax.axvline(0.0, color='k', lw=0.8)
            ax.set_xlim(re_lo, re_hi)
            ax.set_ylim(0, im_hi)
            ax.set_xlabel('Re s (1/s)')
            ax.set_ylabel('Im s (rad/s)')
            ax.set_title('s-plane (upper half); numbers: samples/cycle; x: continuous roots')
        else:
            th = np.linspace(0, np.pi, 200)
            ax.plot(np.cos(th), np.sin(th), 'k', lw=0.8)
            ax.axhline(0.0, color='k', lw=0.5)
            ax.set_xlim(-1.6, 1.4)
            ax.set_ylim(0, 1.5)
            ax.set_aspect('equal')
            ax.set_xlabel('Re z')
            ax.set_ylabel('Im z')
            ax.set_title('z-plane (upper half) with the unit circle')
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc='upper left', markerscale=4)
    c = ', '.join(f'{v:.4g}' for v in base.coeffs)
    fig.suptitle(title or f'Root locus: {base.compensator.spec}, tau/T = {base.tau_over_t:g}, '
                 f'c = [{c}], ' + (f'M_alpha = {base.ma:g}' if base.is_pitch else
                                   base.plant_text), fontsize=10)
    fig.tight_layout()
    _save(fig, out, 110)
    plt.close(fig)
    return out


def run_figure(rec, result, path):
    """
    Draw a run's time histories (with the held-output staircase) and its s-plane.

    An excited run gets a panel of the actuator's target against what was measured (and the
    plant document's reference, if it has one: :func:`tracking_panel`), a run with windowed
    roots one of the largest |z| against time, a wall run one of where it lost real time
    (:func:`lateness_panel`).  ``result`` is :func:`~hybrid_tools.analysis.analyze`'s result
    for ``rec``.
    """
    plt = _plt()
    loop = rec.config.loop
    st = rec.state
    win = result.get('windows')
    wall = rec.config.clock == 'wall' and rec.output['j'].size > 0
    track = loop.excited and rec.output['j'].size > 0
    cols = 2 + track + bool(win) + wall
    fig = plt.figure(figsize=(6.5 * cols, 5.5))
    ax1 = fig.add_subplot(1, cols, 1)
    t = st['t']
    if loop.is_pitch:
        ax1.plot(t, st['alpha'], label='alpha (rad)')
        ax1.plot(t, st['Q'], label='Q (rad/s)')
        ax1.step(t, st['u'], where='post', lw=0.8, label='held input u')
        if t.size:
            ideal = ideal_solution(loop, t)
            ax1.plot(t, ideal[:, 1], 'k--', lw=0.8, label='ideal alpha')
    else:
        # every named state, each scaled to its largest magnitude; the first one's ideal
        model = loop.model
        for i, name in enumerate(model.states):
            scale = float(np.max(np.abs(st[name]))) if t.size else 1.0
            scale = scale if scale > 0 else 1.0
            ax1.plot(t, st[name] / scale, lw=0.9, label=f'{name} / {scale:.3g}')
            if i == 0 and t.size and not model.dynamic_law:
                ax1.plot(t, ideal_solution(loop, t)[:, 0] / scale, 'k--', lw=0.8,
                         label=f'ideal {name}')
    ax1.set_xlabel('problem time (s)')
    ax1.set_title(f'{loop.compensator.spec}, {loop.short_label}, '
                  f'N={loop.samples_per_cycle:.3g}, tau/T={loop.tau_over_t:g} '
                  f'({rec.config.clock})', fontsize=9)
    ax1.legend(fontsize=8)
    ax1.grid(True, lw=0.3)
    col = 2
    if track:
        tracking_panel(fig.add_subplot(1, cols, 2), rec)
        col = 3
    splane_panel(fig.add_subplot(1, cols, col), loop, result)
    if win:
        radius_panel(fig.add_subplot(1, cols, col + 1), rec, result)
    if wall:
        lateness_panel(fig.add_subplot(1, cols, cols), rec)
    fig.tight_layout()
    _save(fig, path, 100)
    plt.close(fig)


def splane_panel(ax, loop, result):
    """
    Draw the s-plane of a run: the analytic roots at its T, the identified ones, a locus.

    The locus over samples per cycle is the loop's without its excitation and rig (neither
    moves a root; an excitation would refuse the slow rates at which it aliases).  A plant with
    a law of its own has no locus (its roots have no continuous counterparts to follow):
    the continuous loop's roots are marked instead.
    """
    bare = loop.replace(excitation=None, rig=None)
    if bare.model.dynamic_law:
        sc = bare.continuous_roots()
        ax.plot(sc.real, sc.imag, '+', ms=9, color='tab:blue',
                label='continuous loop (no sampling, no delay)')
    else:
        loc = locus(bare, np.geomspace(400, 3, 300))
        pr = loc.principal
        ax.plot(loc.s[pr].real, loc.s[pr].imag, '.', ms=1.5, color='tab:blue',
                label='analytic locus (principal)')
        ax.plot(loc.s[~pr].real, loc.s[~pr].imag, '.', ms=1.0, color='tab:blue', alpha=0.3,
                label='analytic locus (extra)')
    a = np.array(result['analytic']['s'])
    if a.size:
        ax.plot(a[:, 0], a[:, 1], 's', mfc='none', color='k', label='analytic roots, this T')
    i = np.array(result['identified']['s'])
    if i.size:
        ax.plot(i[:, 0], i[:, 1], 'x', color='tab:red', ms=8, label='identified from the run')
    ax.axvline(0, color='k', lw=0.8)
    # to the roots' scale, whatever the plant (real and imaginary parts alike)
    parts = [np.abs(v).ravel() for v in (a, i) if v.size]
    big = float(np.nanmax(np.concatenate(parts))) if parts else 0.0
    lim = 1.3 * big if big > 0 else 3.0
    ax.set_xlim(-lim, lim * 0.6)
    ax.set_ylim(-lim, lim)
    ax.set_xlabel('Re s (1/s)')
    ax.set_ylabel('Im s (rad/s)')
    none = '' if i.size else '; no roots identified'
    ax.set_title('s-plane: ' + ('stable' if result['stable'] else 'UNSTABLE') + none,
                 fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, lw=0.3)


def measured_channel(model):
    """
    Return (name, row) of what follows the plant's input, or None: ``row @ x`` is its value.

    With a reference, the plant's first output (what the RTHS criteria take as measured);
    otherwise the output, else the state, whose static gain from the input is nearest 1
    (within a factor of 2): the actuator's displacement or force that tracks its command.
    """
    if model.reference is not None:
        return model.outputs[0], model.c[0]
    try:
        x = -np.linalg.solve(model.a, model.b)      # the states per unit of steady input
    except np.linalg.LinAlgError:
        return None
    rows = [(name, row) for name, row in zip(model.outputs, model.c)]
    rows += [(name, np.eye(model.n)[i]) for i, name in enumerate(model.states)]
    best = None
    for name, row in rows:
        g = float(row @ x)
        if g > 0 and math.isfinite(g) and abs(math.log(g)) < math.log(2.0):
            if best is None or abs(math.log(g)) < best[0]:
                best = (abs(math.log(g)), name, row)
    return None if best is None else best[1:]


def tracking_panel(ax, rec):
    """
    Draw an excited run's target against what was measured, and the reference if any.

    The target is the law's output m at each sample (the actuator's command before the
    compensator), the held command the plant's input as applied; the measured channel is
    :func:`measured_channel`'s at every recorded state; the reference is the plant
    document's all-numerical system under the same excitation, from rest (its first output).
    """
    from compensators.sim import reference_response
    loop = rec.config.loop
    model = loop.model
    o = rec.output
    order = np.argsort(o['j'], kind='stable')
    ts, m = o['t_sample'][order], o['m'][order]
    st = rec.state
    ax.plot(ts, m, '-', lw=1.0, color='k', label="target m (the law's output)")
    if st['t'].size:
        ax.step(st['t'], st['u'], where='post', lw=0.6, color='tab:gray', alpha=0.8,
                label=f'held command {model.input}')
    ch = measured_channel(model)
    if ch is not None and st['t'].size:
        x = np.c_[tuple(st[k] for k in model.states)]
        ax.plot(st['t'], x @ ch[1], lw=0.9, color='tab:red', label=f'measured {ch[0]}')
    if model.reference is not None and ts.size:
        ref = reference_response(loop, ts)[:, 0]
        ax.plot(ts, ref, '--', lw=0.9, color='tab:green',
                label=f'reference {model.reference["outputs"][0]} (all numerical)')
    ex = model.excitation
    ax.set_xlabel('problem time (s)')
    ax.set_title(f'target against measured under {loop.excitation.kind} {ex[0]}', fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, lw=0.3)


def lateness_panel(ax, rec):
    """
    Where a wall run lost real time, in sample periods against problem time.

    Each frame's lateness after its deadline (the outputs' ``lateness``), each output's delay
    beyond its due instant (applied minus due), and the missed frames (the samples no output
    has) as marks at their instants.
    """
    loop = rec.config.loop
    per = loop.period
    o = rec.output
    order = np.argsort(o['j'], kind='stable')
    j, ts = o['j'][order].astype(int), o['t_sample'][order]
    ax.plot(ts, o['lateness'][order] / per, '.', ms=1.5, color='tab:blue',
            label='frame lateness')
    t_of = dict(zip(j.tolist(), ts.tolist()))
    ap = rec.applied
    pairs = [(t_of[int(k)], ta) for k, ta in zip(ap['j'], ap['t_applied']) if int(k) in t_of]
    if pairs:
        t_s, t_a = np.array(pairs).T
        due = t_s + np.array([loop.tau_over_t_at(v) for v in t_s]) * per
        ax.plot(t_s, (t_a - due) / per, '.', ms=1.5, color='tab:orange',
                label='applied after its due instant')
    missed = sorted(set(range(int(j.min()), int(j.max()) + 1)) - set(j.tolist())) if j.size else []
    if missed:
        ax.plot(np.array(missed) * per, np.zeros(len(missed)), 'x', color='tab:red', ms=6,
                label=f'missed frames ({len(missed)})')
    ax.set_xlabel('problem time (s)')
    ax.set_ylabel('T')
    ax.set_title('where the run lost real time', fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, lw=0.3)


def radius_panel(ax, rec, result):
    """Largest |z| against time: predicted, identified over windows, the guard's; M_Q(t)."""
    win = result['windows']
    ax.plot(win['t'], win['predicted_radius'], '-', color='k', lw=1.0,
            label='predicted (exact model, gains now)')
    ident = np.array([np.nan if v is None else v for v in win['identified_radius']], float)
    ax.plot(win['t'], ident, '.', ms=3, color='tab:red',
            label=f'identified ({win["window"]}-sample windows)')
    g = rec.guard
    if g is not None and g['t'].size:
        live = np.where(g['identified_radius'] >= 0, g['identified_radius'], np.nan)
        ax.plot(g['t'], live, '-', lw=0.6, color='tab:orange', alpha=0.8,
                label='identified live by the guard')
    ax.axhline(1.0, color='tab:gray', lw=0.8, ls=':')
    events = result.get('guard') or {}
    for key, style in (('first_warn_t', ('tab:olive', 'first WARN')),
                       ('first_alarm_t', ('tab:red', 'first ALARM')),
                       ('fallback_t', ('tab:green', 'fallback')), ('stop_t', ('k', 'stop'))):
        if events.get(key) is not None:
            ax.axvline(events[key], color=style[0], lw=0.9, ls='--', label=style[1])
    top = max(1.2, float(np.nanmax(np.r_[win['predicted_radius'], ident, 0.0])) * 1.05)
    ax.set_ylim(0.0, min(top, 3.0))
    ax.set_xlabel('problem time (s)')
    ax.set_ylabel('largest |z|')
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc='lower left')
    loop = rec.config.loop
    if loop.schedule is not None:
        tw = ax.twinx()
        t = np.linspace(0.0, rec.config.t_end, 400)
        tw.plot(t, [loop.gains_at(v)[0] for v in t], color='tab:purple', lw=0.8)
        tw.set_ylabel('M_Q(t)', color='tab:purple')
    ax.set_title('largest root against time', fontsize=9)


def sweep_figure(base, results, path):
    """
    Draw a sweep: identified against analytic largest |z|, and every run's roots.

    Returns False (and draws nothing) when no run of the sweep succeeded.
    """
    plt = _plt()
    ok = sorted((r for r in results if not r.get('error')), key=lambda r: r['n'])
    if not ok:
        return False
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.8))
    lo = min(r['n'] for r in ok) * 0.9
    hi = max(r['n'] for r in ok) * 1.1
    grid = np.geomspace(hi, lo, 400)
    per = 2 * math.pi / (base.loop.wn * grid)
    rad = np.nanmax(np.abs(eigenvalues(base.loop, per)), axis=1)
    a1.plot(grid, rad, 'k-', lw=1, label='analytic largest |z|')
    a1.plot([r['n'] for r in ok], [r['identified_radius'] for r in ok], 'o', mfc='none',
            color='tab:red',
            label='identified from each run')
    a1.axhline(1.0, color='gray', lw=0.8)
    lim = stability_limit(base.loop).samples_per_cycle
    if lim:
        a1.axvline(lim, color='tab:blue', ls='--', lw=0.8, label=f'analytic limit {lim:.2f}')
    meas = interpolated_limit(results)
    if meas:
        a1.axvline(meas, color='tab:red', ls=':', lw=1,
                   label=f'measured limit {meas:.2f} (identified |z| = 1)')
    a1.set_xlabel('samples per cycle')
    a1.set_ylabel('largest |z|')
    a1.legend(fontsize=8)
    a1.grid(True, lw=0.3)
    xlim, ylim = _s_window([r['analytic_s'] for r in ok] + [r['identified_s'] for r in ok])
    for r in ok:
        an = np.array(r['analytic_s'])
        idn = np.array(r['identified_s'])
        a2.plot(an[:, 0], an[:, 1], 's', mfc='none', ms=5, color='k')
        if idn.size:
            a2.plot(idn[:, 0], idn[:, 1], 'x', ms=5, color='tab:red')
    a2.plot([], [], 's', mfc='none', color='k', label='analytic roots')
    a2.plot([], [], 'x', color='tab:red', label='identified roots')
    a2.axvline(0, color='k', lw=0.8)
    a2.set_xlim(*xlim)
    a2.set_ylim(*ylim)
    a2.set_xlabel('Re s (1/s)')
    a2.set_ylabel('Im s (rad/s)')
    a2.legend(fontsize=8)
    a2.grid(True, lw=0.3)
    fig.suptitle(f'Measured vs analytic: {base.loop.compensator.spec}, '
                 f'{base.loop.short_label}, {base.clock}', fontsize=10)
    fig.tight_layout()
    _save(fig, path, 100)
    plt.close(fig)
    return True


def scenario_figure(scenario, results, path):
    """
    Draw a scenario's runs side by side (one column each).

    Rows: alpha with the ideal solution, M_Q(t), the guard's level, the largest |z|
    (predicted by the exact model at the gains and law in use, identified over windows).
    ``results`` holds (label, RunConfig, summary, Recording, analysis) per run; ``free`` each
    run's free-sample block (:func:`hybrid_tools.scenario.free_growth`), if given.
    """
    plt = _plt()
    cols = len(results)
    fig, axes = plt.subplots(4, cols, figsize=(5.2 * cols, 10.5), sharex=True,
                             gridspec_kw={'height_ratios': [3, 1.2, 1, 2.2]}, squeeze=False)
    for c, (label, run, summary, rec, res) in enumerate(results):
        loop = run.loop
        st = rec.state
        ax = axes[0, c]
        if st['t'].size:
            order = np.argsort(st['t'], kind='stable')
            t = st['t'][order]
            ax.plot(t, st['alpha'][order], lw=0.9, label='alpha (run)')
            ax.plot(t, ideal_solution(loop, t)[:, 1], 'k--', lw=0.7, label='ideal alpha')
        ax.set_yscale('symlog', linthresh=1e-3)
        ax.set_title(f'{label}: {summary["outcome"]}', fontsize=10)
        ax.set_ylabel('alpha (rad, symlog)')
        ax.legend(fontsize=7, loc='upper left')
        ax.grid(True, lw=0.3)
        t_all = np.linspace(0.0, run.t_end, 400)
        axes[1, c].plot(t_all, [loop.gains_at(v)[0] for v in t_all], color='tab:purple')
        axes[1, c].set_ylabel('M_Q(t)')
        axes[1, c].grid(True, lw=0.3)
        ax = axes[2, c]
        g = rec.guard
        if run.guard and g['t'].size:
            order = np.argsort(g['j'], kind='stable')
            ax.step(g['t'][order], g['level'][order], where='post', color='tab:red', lw=0.9)
        else:
            ax.text(0.5, 0.5, 'no guard', transform=ax.transAxes, ha='center', va='center',
                    fontsize=9, color='tab:gray')
        ax.set_yticks([0, 1, 2])
        ax.set_yticklabels(['OK', 'WARN', 'ALARM'], fontsize=7)
        ax.set_ylim(-0.3, 2.3)
        ax.grid(True, lw=0.3)
        ax = axes[3, c]
        win = res.get('windows') or {}
        if win.get('t'):
            ax.plot(win['t'], win['predicted_radius'], 'k-', lw=1.0, label='predicted')
            ident = np.array([np.nan if v is None else v for v in win['identified_radius']],
                             float)
            ax.plot(win['t'], ident, '.', ms=2.5, color='tab:red', label='identified')
        ax.axhline(1.0, color='tab:gray', lw=0.8, ls=':')
        ev = res.get('guard') or {}
        for key, colour in (('first_warn_t', 'tab:olive'), ('first_alarm_t', 'tab:red'),
                            ('fallback_t', 'tab:green')):
            if ev.get(key) is not None:
                for row in range(4):
                    axes[row, c].axvline(ev[key], color=colour, lw=0.8, ls='--')
        if ev.get('fallback_to'):
            ax.text(ev['fallback_t'], 0.05, f' -> {ev["fallback_to"]}', fontsize=7,
                    color='tab:green')
        ax.set_ylim(0.0, 1.6)
        ax.set_ylabel('largest |z|')
        ax.set_xlabel('problem time (s)')
        ax.legend(fontsize=7, loc='lower left')
        ax.grid(True, lw=0.3)
    fig.suptitle(f'{scenario.name}: {scenario.text}\n(dashed: first WARN olive, first ALARM '
                 'red, fallback green)', fontsize=10)
    fig.tight_layout()
    _save(fig, path, 90)
    plt.close(fig)
    return path


_MODE_STYLE = {'none': ('tab:blue', '-'), 'match': ('tab:orange', '-'),
               'model': ('tab:green', '-')}


def drift_figure(scenario, results, path, free=None):
    """
    Draw the ``drift`` scenario: one column per compensator, its three adaptations overlaid.

    Rows: tau/T (scheduled, and each run's live estimate), the design advance in use, the
    largest |z| of the design in use at the realised delay (exact model; a dotted line where
    the guard first raised ALARM), the recorded |alpha| (log scale; a grey line where the
    excitation ends and one where each run's free samples start, from which its largest mode
    is identified), and the error |alpha - ideal alpha| (log scale).
    ``results`` holds (label, RunConfig, summary, Recording, analysis) per run.
    """
    plt = _plt()
    comps = []
    for _, run, *_ in results:
        if run.loop.compensator.spec not in comps:
            comps.append(run.loop.compensator.spec)
    fig, axes = plt.subplots(5, len(comps), figsize=(6.0 * len(comps), 13.0), sharex=True,
                             squeeze=False)
    for i, (label, run, summary, rec, res) in enumerate(results):
        loop = run.loop
        c = comps.index(loop.compensator.spec)
        colour, ls = _MODE_STYLE.get(run.adapt, ('k', '-'))
        tr = delay_track(rec)
        t = tr['t']
        if run.adapt == 'none':
            grid = np.linspace(0.0, run.t_end, 400)
            axes[0, c].plot(grid, [loop.tau_over_t_at(v) for v in grid], 'k-', lw=1.2,
                            label='tau/T (scheduled)')
        axes[0, c].plot(t, tr['estimate'] / loop.period, color=colour, ls='--', lw=0.9,
                        label=f'estimate ({run.adapt})')
        axes[1, c].step(t, tr['advance'], where='post', color=colour, lw=1.0, label=run.adapt)
        ok = np.isfinite(tr['radius'])
        axes[2, c].plot(t[ok], tr['radius'][ok], color=colour, lw=1.0, label=run.adapt)
        alarm = (res.get('guard') or {}).get('first_alarm_t')
        if alarm is not None:
            axes[2, c].axvline(alarm, color=colour, lw=0.8, ls=':')
        st = rec.state
        here = (free[i] if free else None) or {}
        if st['t'].size:
            order = np.argsort(st['t'], kind='stable')
            ts = st['t'][order]
            a = np.abs(st['alpha'][order])
            axes[3, c].semilogy(ts[a > 0], a[a > 0], color=colour, lw=0.8, label=run.adapt)
            err = np.abs(st['alpha'][order] - ideal_solution(loop, ts)[:, 1])
            keep = err > 0.0                      # the exact start has no error to show
            axes[4, c].semilogy(ts[keep], err[keep], color=colour, lw=0.8, label=run.adapt)
        if here.get('t0') is not None:
            axes[3, c].axvline(here['t0'], color=colour, lw=0.8, ls='--')
        if loop.excitation is not None and math.isfinite(loop.excitation.duration):
            axes[3, c].axvline(loop.excitation.duration, color='tab:gray', lw=0.8)
        axes[0, c].set_title(f'{loop.compensator.spec}, {loop.short_label}, '
                             f'{loop.samples_per_cycle:.3g} samples/cycle', fontsize=10)
    for c in range(len(comps)):
        axes[0, c].set_ylabel('tau / T')
        axes[1, c].set_ylabel('advance in use (steps)')
        axes[2, c].axhline(1.0, color='tab:gray', lw=0.8)
        axes[2, c].set_ylabel('largest |z|, design in use')
        axes[3, c].set_ylabel('|alpha| recorded (rad)')
        axes[4, c].set_ylabel('|alpha - ideal| (rad)')
        axes[4, c].set_xlabel('problem time (s)')
        for r in range(5):
            axes[r, c].grid(True, lw=0.3)
            axes[r, c].legend(fontsize=7, loc='upper left')
    text = textwrap.fill(f'{scenario.name}: {scenario.text}', 110)
    ex = results[0][1].loop.excitation
    drive = '' if ex is None else f'; driven by {ex.spec} (grey: its end)'
    fig.suptitle(f"{textwrap.fill(text + drive, 110)}\n(dotted: the guard's first ALARM; "
                 "dashed: each run's free samples start)", fontsize=10)
    fig.tight_layout()
    _save(fig, path, 90)
    plt.close(fig)
    return path


def _limit_value(p, what):
    """Return a point's limit or bound for plotting: N, the scan's ends, or NaN where undefined."""
    if p.get('error'):
        return math.nan
    if what == 'limit':
        if p['unstable_everywhere'] or p.get('unstable_above') is not None:
            return 1000.0                      # stable from no rate on, up to the scan's top
        return 2.0 if p['stable_everywhere'] else p['limit']
    if p['inaccurate_everywhere']:
        return 1000.0
    return 2.0 if p['accurate_everywhere'] else p['bound']


def atlas_figures(loop, table, out_dir):
    """
    Draw an atlas: limit and bound against the parameter, and a map over parameter x tau/T.

    Returns the paths written (``atlas_limits.png``; ``atlas_map.png`` when there are several
    delays).  Values off the scan are drawn at its ends (2 and 1000 samples per cycle).
    """
    plt = _plt()
    param, taus, comps = table['param'], table['taus'], table['compensators']
    pts = table['points']
    paths = []
    tau0 = taus[0]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    for comp in comps:
        tau = 0.0 if comp == 'ideal' else tau0
        mine = sorted((p for p in pts if p['compensator'] == comp and p['tau_over_t'] == tau),
                      key=lambda p: p['value'])
        if not mine:
            continue
        x = [p['value'] for p in mine]
        axes[0].plot(x, [_limit_value(p, 'limit') for p in mine], marker='.', label=comp)
        axes[1].plot(x, [_limit_value(p, 'bound') for p in mine], marker='.', label=comp)
    for ax, what in zip(axes, ('stability limit', 'accuracy bound (10 %)')):
        ax.set_yscale('log')
        ax.set_xlabel(param)
        ax.set_title(f'{what}, tau/T = {tau0:g} (ideal: 0)')
        ax.grid(True, which='both', alpha=0.3)
    axes[0].set_ylabel('samples per cycle')
    axes[1].legend(fontsize=7, loc='best')
    fig.suptitle(f'Atlas: {loop.plant_text}')
    fig.tight_layout()
    path = f'{out_dir}/atlas_limits.png'
    _save(fig, path, 110)
    plt.close(fig)
    paths.append(path)
    shown = [c for c in comps if c != 'ideal']
    if len(taus) > 1 and shown:
        cols = min(4, len(shown))
        rows = int(math.ceil(len(shown) / cols))
        fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols + 1.2, 3.2 * rows),
                                 squeeze=False, constrained_layout=True)
        values = sorted({p['value'] for p in pts})
        im = None
        for ax, comp in zip(axes.ravel(), shown):
            grid = np.full((len(taus), len(values)), math.nan)
            for p in pts:
                if p['compensator'] == comp and p['tau_over_t'] in taus:
                    grid[taus.index(p['tau_over_t']), values.index(p['value'])] = math.log10(
                        _limit_value(p, 'limit'))
            im = ax.pcolormesh(values, taus, grid, shading='nearest', vmin=math.log10(2.0),
                               vmax=3.0, cmap='viridis')
            ax.set_title(comp, fontsize=9)
            ax.set_xlabel(param, fontsize=8)
            ax.set_ylabel('tau/T', fontsize=8)
        for ax in axes.ravel()[len(shown):]:
            ax.axis('off')
        if im is not None:
            fig.colorbar(im, ax=axes, label='log10 stability limit (samples per cycle)')
        fig.suptitle(f'Stability limit over {param} x tau/T: {loop.plant_text}')
        path = f'{out_dir}/atlas_map.png'
        _save(fig, path, 110)
        plt.close(fig)
        paths.append(path)
    return paths


def rths_figure(scenario, results, path):
    """
    Draw the ``rths-benchmark`` scenario: one column per excitation.

    Rows: the first storey's displacement, all-numerical reference against each run's
    measured displacement (mm), and each run's tracking error, measured less target (mm).
    ``results`` holds (label, RunConfig, summary, Recording, analysis) per run.
    """
    from compensators.sim import reference_response
    plt = _plt()
    excs = []
    for label, run, *_ in results:
        e = label.split(', ')[0]
        if e not in excs:
            excs.append(e)
    fig, axes = plt.subplots(2, len(excs), figsize=(6.5 * len(excs), 6.5), squeeze=False)
    for col, exc in enumerate(excs):
        ax0, ax1 = axes[0, col], axes[1, col]
        drawn = False
        for label, run, s, rec, res in results:
            if not label.startswith(exc + ','):
                continue
            loop = run.loop
            order = np.argsort(rec.output['j'], kind='stable')
            o = {k: v[order] for k, v in rec.output.items()}
            t = o['t_sample']
            xm = np.c_[tuple(o[k] for k in loop.model.states)] @ loop.model.c[0]
            if not drawn:
                ref = reference_response(loop, t)[:, 0]
                ax0.plot(t, 1e3 * ref, color='black', lw=1.6, label='all-numerical reference')
                drawn = True
            comp = label.split(', ')[1]
            cr = res.get('criteria') or {}
            tag = f'{comp} (J2 {cr.get("J2", float("nan")):.3g} %)'
            ax0.plot(t, np.clip(1e3 * xm, -50, 50), lw=0.9, label=tag)
            ax1.plot(t, np.clip(1e3 * (xm - o['m']), -20, 20), lw=0.8, label=comp)
        ax0.set_title(f'{exc}: storey 1 displacement (mm, clipped at 50)')
        ax0.set_ylim(-1.3 * max(abs(x) for x in ax0.get_ylim()) / 1.3,
                     1.3 * max(abs(x) for x in ax0.get_ylim()) / 1.3)
        ax1.set_title('tracking error, measured - target (mm, clipped at 20)')
        ax1.set_xlabel('problem time (s)')
        for ax in (ax0, ax1):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc='upper right')
    fig.suptitle(scenario.text, fontsize=9)
    fig.tight_layout()
    _save(fig, path, 100)
