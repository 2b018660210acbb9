"""Distributed sweeps over samples per cycle: several runs at once, each on its own domain."""

import math
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

import numpy as np

from compensators import RunConfig, stability_limit

from .analysis import analyze
from .errors import ToolError
from .run import STALL_TIMEOUT, run_loop

__all__ = ['parse_grid', 'point_path', 'run_sweep', 'measured_limit', 'interpolated_limit', 'sweep_table',
           'sweep_figure']


def parse_grid(text):
    """'8:30:1' -> [8, 9, ..., 30]; '10,12.5,20' -> list; raises ValueError."""
    if ':' in text:
        parts = text.split(':')
        if len(parts) not in (2, 3):
            raise ValueError(f'grid {text!r}: use START:STOP[:STEP]')
        a, b = float(parts[0]), float(parts[1])
        st = float(parts[2]) if len(parts) == 3 else 1.0
        if not all(math.isfinite(v) for v in (a, b, st)) or st <= 0 or b < a:
            raise ValueError(f'grid {text!r}: need START <= STOP and STEP > 0')
        n = int(math.floor((b - a) / st + 1e-9)) + 1
        if n > 500:
            raise ValueError(f'grid {text!r}: {n} points is more than 500')
        vals = [a + i * st for i in range(n)]
    else:
        vals = [float(v) for v in text.split(',') if v.strip()]
    if not vals or any(not math.isfinite(v) or v < 2 for v in vals):
        raise ValueError(f'grid {text!r}: samples per cycle must be finite and >= 2')
    return vals


def point_path(out_dir, n):
    """The recording of the sweep point at ``n`` samples per cycle."""
    return os.path.join(out_dir, f'n{n:08.3f}.mcap')


def _one(run, path, force, stall_timeout):
    s = run_loop(run, path, force=force, stall_timeout=stall_timeout)
    a = analyze(s['recording'])
    if a['verdict'] not in ('stable', 'UNSTABLE'):
        raise ToolError(f'analysis: {a["verdict"]}: ' + '; '.join(a['mismatch'] + a['incomplete']))
    return {'n': run.loop.samples_per_cycle, 'file': path, 'outcome': s['outcome'],
            'wall_seconds': s['wall_seconds'], 'stable': a['stable'], 'verdict': a['verdict'],
            'identified_radius': a['identified']['spectral_radius'],
            'analytic_radius': a['analytic']['spectral_radius'],
            'analytic_stable': a['analytic']['stable'],
            'dominant': a.get('dominant'), 'identified_s': a['identified']['s'],
            'analytic_s': a['analytic']['s']}


def run_sweep(base: RunConfig, grid, out_dir, jobs=None, progress=True, force=False,
              stall_timeout=STALL_TIMEOUT):
    """Run the distributed loop at every samples-per-cycle value of ``grid``.

    A point whose run or analysis fails is reported in its result (``error``) and the sweep
    goes on; the caller decides what a failed point means.
    """
    os.makedirs(out_dir, exist_ok=True)
    jobs = jobs or max(1, min(len(grid), (os.cpu_count() or 2)))
    runs = []
    for n in grid:
        loop = base.loop.with_samples_per_cycle(n)
        runs.append(RunConfig(loop=loop, clock=base.clock, time_scale=base.time_scale,
                              cycles=base.cycles, fine_steps=base.fine_steps, overload=base.overload))
    results = [None] * len(runs)
    t0 = time.monotonic()
    done = 0

    def bar():
        if not progress:
            return
        w = 30
        k = int(w * done / len(runs))
        el = time.monotonic() - t0
        sys.stderr.write(f'\rsweep [{"#" * k}{"." * (w - k)}] {done}/{len(runs)} {el:5.1f} s')
        sys.stderr.flush()

    bar()
    with ThreadPoolExecutor(max_workers=jobs) as ex:
        futs = {ex.submit(_one, r, point_path(out_dir, r.loop.samples_per_cycle), force,
                          stall_timeout): i
                for i, r in enumerate(runs)}
        for f in as_completed(futs):
            i = futs[f]
            try:
                results[i] = f.result()
            except ToolError as e:
                results[i] = {'n': runs[i].loop.samples_per_cycle, 'error': str(e), 'stable': None}
            except Exception as e:  # noqa: BLE001  (one point's defect must not lose the rest)
                results[i] = {'n': runs[i].loop.samples_per_cycle, 'stable': None,
                              'error': f'internal error: {type(e).__name__}: {e}'}
            done += 1
            bar()
    if progress:
        sys.stderr.write('\n')
    return results, time.monotonic() - t0


def measured_limit(results):
    """Boundary between the highest unstable and the lowest stable rate above it."""
    ok = sorted((r for r in results if r.get('stable') is not None), key=lambda r: r['n'])
    unstable = [r['n'] for r in ok if not r['stable']]
    if not unstable:
        return None
    top = max(unstable)
    above = [r['n'] for r in ok if r['n'] > top and r['stable']]
    if not above:
        return None
    return 0.5 * (top + min(above))


def interpolated_limit(results):
    """Where the identified largest |z| crosses 1 between the two bracketing runs (linear)."""
    mid = measured_limit(results)
    if mid is None:
        return None
    ok = sorted((r for r in results if r.get('stable') is not None), key=lambda r: r['n'])
    top = max(r['n'] for r in ok if not r['stable'])
    lo = next(r for r in ok if r['n'] == top)
    hi = min((r for r in ok if r['n'] > top and r['stable']), key=lambda r: r['n'])
    a, b = lo['identified_radius'], hi['identified_radius']
    if not (a >= 1.0 > b):
        return mid
    return lo['n'] + (a - 1.0) / (a - b) * (hi['n'] - lo['n'])


def sweep_table(base, results):
    lim = stability_limit(base.loop)
    meas = measured_limit(results)
    lines = [f'Sweep: {base.loop.compensator.spec}, M_Q = {base.loop.mq:g}, tau/T = '
             f'{base.loop.tau_over_t:g}, clock {base.clock}', '',
             '| samples/cycle | measured | analytic | identified max abs z | analytic max abs z | dominant root rel. error |',
             '|---:|---|---|---:|---:|---:|']
    for r in sorted(results, key=lambda r: r['n']):
        if r.get('error'):
            lines.append(f"| {r['n']:.2f} | run failed | | | | |")
            continue
        dom = r.get('dominant') or {}
        lines.append(f"| {r['n']:.2f} | {'stable' if r['stable'] else 'UNSTABLE'} | "
                     f"{'stable' if r['analytic_stable'] else 'UNSTABLE'} | {r['identified_radius']:.6f} | "
                     f"{r['analytic_radius']:.6f} | {dom.get('relative', float('nan')):.2e} |")
    al = lim['samples_per_cycle']
    lines += ['', f"analytic stability limit: {al:.2f} samples/cycle" if al else
              'analytic: no stability limit in 2..1000',
              f'measured stability limit: {meas:.2f} samples/cycle (midpoint of the bracketing runs), '
              f'{interpolated_limit(results):.2f} (identified |z| = 1, interpolated between them)'
              if meas else 'measured: no boundary inside the grid']
    return '\n'.join(lines), meas, al


def sweep_figure(base, results, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from compensators.loop import eigenvalues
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
    a1.plot([r['n'] for r in ok], [r['identified_radius'] for r in ok], 'o', mfc='none', color='tab:red',
            label='identified from each run')
    a1.axhline(1.0, color='gray', lw=0.8)
    lim = stability_limit(base.loop)['samples_per_cycle']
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
    for r in ok:
        an = np.array(r['analytic_s'])
        idn = np.array(r['identified_s'])
        a2.plot(an[:, 0], an[:, 1], 's', mfc='none', ms=5, color='k')
        if idn.size:
            a2.plot(idn[:, 0], idn[:, 1], 'x', ms=5, color='tab:red')
    a2.plot([], [], 's', mfc='none', color='k', label='analytic roots')
    a2.plot([], [], 'x', color='tab:red', label='identified roots')
    a2.axvline(0, color='k', lw=0.8)
    a2.set_xlim(-6, 2)
    a2.set_ylim(0, 9)
    a2.set_xlabel('Re s')
    a2.set_ylabel('Im s')
    a2.legend(fontsize=8)
    a2.grid(True, lw=0.3)
    fig.suptitle(f'Measured vs analytic: {base.loop.compensator.spec}, M_Q = {base.loop.mq:g}, '
                 f'{base.clock}', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True
