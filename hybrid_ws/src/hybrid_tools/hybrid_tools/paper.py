"""The paper's claims regenerated from the exact discrete model."""

import os
import time

from compensators import LoopConfig, accuracy_bound, stability_limit

from .figures import locus_figure

__all__ = ['claims', 'paper_table', 'write_paper']


def _cfg(mq, comp, tau=None):
    return LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp, tau_over_t=tau)


def claims():
    """List of dicts: claim, paper figure, ours, relative tolerance, agrees."""
    rows = []

    def limit(text, mq, comp, paper, tol, freq_paper=None):
        r = stability_limit(_cfg(mq, comp))
        ours = r['samples_per_cycle']
        rows.append({'claim': text, 'kind': 'stability limit (samples/cycle)', 'paper': paper,
                     'ours': ours, 'tolerance': tol, 'frequency': r['frequency']})
        if freq_paper is not None:
            rows.append({'claim': text + ': frequency of the crossing roots', 'kind': 'rad/s',
                         'paper': freq_paper, 'ours': r['frequency'], 'tolerance': tol})

    def bound(text, mq, comp, paper, tol):
        r = accuracy_bound(_cfg(mq, comp))
        rows.append({'claim': text, 'kind': '10 % accuracy bound (samples/cycle)', 'paper': paper,
                     'ours': r['samples_per_cycle'], 'tolerance': tol})

    limit('Case III (linear prediction), M_Q = -1.0', -1.0, 'linear', 13, 0.10, 2.7)
    limit('Case IV (quadratic prediction), M_Q = -0.2', -0.2, 'quadratic', 10, 0.10)
    limit('Case IV (quadratic prediction), M_Q = -1.0', -1.0, 'quadratic', 28, 0.10)
    limit('Case III, unity damping M_Q = -2.0', -2.0, 'linear', 25, 0.10)
    bound('Case I (no delay), M_Q = -0.2', -0.2, 'ideal', 160, 0.15)
    bound('Case I (no delay), M_Q = -1.0', -1.0, 'ideal', 21, 0.15)
    bound('Case II (one-sample delay), M_Q = -0.2', -0.2, 'delay', 520, 0.15)
    bound('Case II (one-sample delay), M_Q = -1.0', -1.0, 'delay', 64, 0.15)
    bound('Case III, unity damping M_Q = -2.0 ("at least 30/cycle for adequate simulation")',
          -2.0, 'linear', 30, 0.15)
    heli = stability_limit(_cfg(-1.0, 'quadratic'))
    rows.append({'claim': 'Helicopter: quadratic prediction on the heavily damped airframe '
                          '(M_Q = -1.0) oscillates at about 8x the natural frequency',
                 'kind': 'crossing frequency / wn', 'paper': 8, 'ours': heli['frequency'] / 1.0,
                 'tolerance': 0.15})
    for r in rows:
        o, p = r['ours'], r['paper']
        r['agrees'] = o is not None and abs(o - p) <= r['tolerance'] * p
    return rows


def paper_table(rows):
    """Markdown table of the claims."""
    lines = ['| claim | quantity | paper | ours | agrees (tolerance) |',
             '|---|---|---:|---:|---|']
    for r in rows:
        ours = 'none' if r['ours'] is None else f"{r['ours']:.2f}"
        ok = 'yes' if r['agrees'] else 'no'
        lines.append(f"| {r['claim']} | {r['kind']} | {r['paper']:g} | {ours} | "
                     f"{ok} ({100 * r['tolerance']:.0f} %) |")
    return '\n'.join(lines)


FIGURES = (
    ('fig4_case1_no_delay.png', 'ideal', 's', 'Figure 4 style: case I, no computation delay'),
    ('fig5_case2_delay.png', 'delay', 's', 'Figure 5 style: case II, one-sample delay'),
    ('fig6_case3_linear.png', 'linear', 's', 'Figure 6 style: case III, linear prediction'),
    ('fig7_case4_quadratic.png', 'quadratic', 's', 'Figure 7 style: case IV, quadratic prediction'),
    ('fig8_case4_zplane.png', 'quadratic', 'z', 'Figure 8 style: case IV in the z-plane'),
)


def write_paper(out_dir, figures=True, measured=False):
    """Compute the claims, write ``paper.md`` and the figures into ``out_dir``.

    With ``measured`` the stability limits are also located by distributed lockstep runs.
    Returns (markdown text, rows, seconds).
    """
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    rows = claims()
    if measured:
        add_measured(rows, out_dir)
        md = paper_table_measured(rows)
    else:
        md = paper_table(rows)
    if figures:
        for name, comp, plane, title in FIGURES:
            base = _cfg(-1.0, comp)
            locus_figure(base, (-0.2, -1.0), os.path.join(out_dir, name), title=title, plane=plane)
    with open(os.path.join(out_dir, 'paper.md'), 'w') as fh:
        fh.write(md + '\n')
    return md, rows, time.perf_counter() - t0


def _measure_limit(mq, comp, paper, out_dir, resolution=0.25):
    """Stability limit located by distributed lockstep runs alone (bracket, then bisect).

    The first grid spans the paper's own figure +-40 %; every verdict comes from a
    recording's identified roots (and overload), never from the model.
    """
    import numpy as np
    from compensators import RunConfig
    from .sweep import run_sweep
    base = RunConfig(loop=_cfg(mq, comp), clock='lockstep', cycles=12.0, fine_steps=10)
    grid = sorted({round(v * 4) / 4 for v in np.linspace(0.6 * paper, 1.4 * paper, 5)})
    res, _ = run_sweep(base, grid, out_dir, progress=False, force=True)
    seen = {r['n']: r for r in res if r.get('stable') is not None}

    def bracket():
        ns = sorted(seen)
        uns = [n for n in ns if not seen[n]['stable']]
        if not uns:
            return None, None
        u = max(uns)
        st = [n for n in ns if n > u and seen[n]['stable']]
        return u, (min(st) if st else None)
    u, s = bracket()
    while u is not None and s is not None and s - u > resolution:
        mid = 0.5 * (u + s)
        r, _ = run_sweep(base, [mid], out_dir, progress=False, force=True)
        if r[0].get('stable') is None:
            break
        seen[r[0]['n']] = r[0]
        u, s = bracket()
    if u is None or s is None:
        return None, None, len(seen)
    dom = seen[u].get('dominant') or {}
    freq = abs(dom['identified'][1]) if dom else None
    return 0.5 * (u + s), freq, len(seen)


def add_measured(rows, out_dir):
    """Fill ``measured`` for the stability-limit rows from distributed runs."""
    specs = {
        'Case III (linear prediction), M_Q = -1.0': (-1.0, 'linear', 13),
        'Case IV (quadratic prediction), M_Q = -0.2': (-0.2, 'quadratic', 10),
        'Case IV (quadratic prediction), M_Q = -1.0': (-1.0, 'quadratic', 28),
        'Case III, unity damping M_Q = -2.0': (-2.0, 'linear', 25),
    }
    cache, runs = {}, 0
    for key, (mq, comp, paper) in specs.items():
        sub = os.path.join(out_dir, 'measured', f'{comp}_{-mq:g}')
        cache[key] = _measure_limit(mq, comp, paper, sub)
        runs += cache[key][2]
    for r in rows:
        c = r['claim']
        if c in cache and r['kind'].startswith('stability'):
            r['measured'] = cache[c][0]
        elif c.endswith(': frequency of the crossing roots') and c[:-33] in cache:
            r['measured'] = cache[c[:-33]][1]
        elif c.startswith('Helicopter'):
            r['measured'] = cache['Case IV (quadratic prediction), M_Q = -1.0'][1]
        else:
            r['measured'] = None
    return runs


def paper_table_measured(rows):
    lines = ['| claim | quantity | paper | ours (model) | measured (distributed runs) | agrees (tolerance) |',
             '|---|---|---:|---:|---:|---|']
    for r in rows:
        ours = 'none' if r['ours'] is None else f"{r['ours']:.2f}"
        m = r.get('measured')
        ms = 'model only' if m is None else f'{m:.2f}'
        ok = 'yes' if r['agrees'] else 'no'
        lines.append(f"| {r['claim']} | {r['kind']} | {r['paper']:g} | {ours} | {ms} | "
                     f"{ok} ({100 * r['tolerance']:.0f} %) |")
    return '\n'.join(lines)
